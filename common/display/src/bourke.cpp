#include "speculum/display/bourke.h"

#include "speculum/common/bounded_read.h"
#include "speculum/common/check.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>

namespace speculum::display {

namespace {

// A full-resolution mesh of a 4k projector is 8 Mnodes of ~60 characters: 512 MiB bounds that,
// 16 Mnodes bounds what a header may make us reserve.
constexpr std::uintmax_t kMaxMeshBytes = 512 * kMiB;
constexpr std::int64_t kMaxNodes = std::int64_t{1} << 24;
// A mesh spanning a little beyond the image (rounding in the writing tool) is still that
// projector's.
constexpr double kAspectSlack = 0.01;

// Node positions (pixel units) along one axis, made increasing; the index map if reversed.
struct Axis {
    std::vector<double> px; // increasing
    bool reversed = false;
};

bool makeAxis(std::vector<double> px, Axis& axis) {
    if (px.size() >= 2 && px.front() > px.back()) {
        std::reverse(px.begin(), px.end());
        axis.reversed = true;
    }
    for (size_t i = 1; i < px.size(); ++i) {
        if (!(px[i] > px[i - 1])) {
            return false;
        }
    }
    axis.px = std::move(px);
    return true;
}

// Continuous node index of pixel position p (clamped to the grid).
double indexOf(const Axis& a, double p) {
    const auto n = static_cast<double>(a.px.size());
    double f = 0.0;
    if (p <= a.px.front()) {
        f = 0.0;
    } else if (p >= a.px.back()) {
        f = n - 1.0;
    } else {
        const auto it = std::upper_bound(a.px.begin(), a.px.end(), p);
        const auto i = static_cast<size_t>(it - a.px.begin()) - 1;
        f = static_cast<double>(i) + (p - a.px[i]) / (a.px[i + 1] - a.px[i]);
    }
    return a.reversed ? n - 1.0 - f : f;
}

} // namespace

Expected<BourkeMesh> readBourkeMesh(const std::filesystem::path& file) {
    auto text = readFileBounded(file, kMaxMeshBytes, "readBourkeMesh", "warp mesh");
    SPECULUM_TRY(text);
    const std::string name = "readBourkeMesh: '" + file.string() + "'";
    const char* p = text->c_str();
    const char* end = p + text->size();
    long line = 1;
    auto skipSpace = [&] {
        while (p < end && (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')) {
            line += *p == '\n';
            ++p;
        }
    };
    auto number = [&](double& v) {
        skipSpace();
        if (p >= end) {
            return false;
        }
        char* after = nullptr;
        v = std::strtod(p, &after);
        if (after == p || !std::isfinite(v)) {
            return false;
        }
        p = after;
        return true;
    };
    double type = 0, nx = 0, ny = 0;
    if (!number(type) || type != 2.0) {
        return makeError(name + " line 1: mesh type must be 2 (rectangular)");
    }
    if (!number(nx) || !number(ny) || nx != std::floor(nx) || ny != std::floor(ny) || nx < 2 ||
        ny < 2 || nx > 16384 || ny > 16384 ||
        static_cast<std::int64_t>(nx) * static_cast<std::int64_t>(ny) > kMaxNodes) {
        return makeError(name + " line 2: 'nx ny' must be two whole numbers 2..16384 with at " +
                         "most " + std::to_string(kMaxNodes) + " nodes");
    }
    BourkeMesh mesh;
    mesh.nx = static_cast<int>(nx);
    mesh.ny = static_cast<int>(ny);
    const auto n = static_cast<size_t>(mesh.nx) * static_cast<size_t>(mesh.ny);
    mesh.nodes.resize(n);
    for (size_t k = 0; k < n; ++k) {
        for (double& v : mesh.nodes[k]) {
            if (!number(v)) {
                return makeError(name + " line " + std::to_string(line) + ": node " +
                                 std::to_string(k) + " of " + std::to_string(n) +
                                 " is not five finite numbers 'x y u v i'");
            }
        }
    }
    skipSpace();
    if (p != end) {
        return makeError(name + " line " + std::to_string(line) + ": more values than the " +
                         std::to_string(n) + " nodes 'nx ny' announces");
    }
    return mesh;
}

Status writeBourkeMesh(const BourkeMesh& mesh, const std::filesystem::path& file) {
    std::ofstream out(file);
    if (!out) {
        return makeError("writeBourkeMesh: cannot create '" + file.string() + "'");
    }
    out << "2\n" << mesh.nx << " " << mesh.ny << "\n";
    char buf[160];
    for (const auto& n : mesh.nodes) {
        // 9 significant digits: a float's worth, so a read-back table is the written one.
        std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g %.9g %.9g\n", n[0], n[1], n[2], n[3], n[4]);
        out << buf;
    }
    if (!out) {
        return makeError("writeBourkeMesh: cannot write '" + file.string() + "'");
    }
    return {};
}

BourkeMesh bourkeFromTable(const WarpLut& table, const ColourCorrection* colour, int step) {
    SPECULUM_CHECK(step >= 1 && table.width > 0 && table.height > 0)
        << "bourkeFromTable: step " << step << ", table " << table.width << "x" << table.height;
    SPECULUM_CHECK(colour == nullptr ||
                   (colour->width == table.width && colour->height == table.height))
        << "bourkeFromTable: colour correction of another size";
    const std::vector<int> xs = warpMeshPositions(table.width, step),
                           ys = warpMeshPositions(table.height, step);
    const double aspect = double(table.width) / table.height;
    BourkeMesh mesh;
    mesh.nx = static_cast<int>(xs.size());
    mesh.ny = static_cast<int>(ys.size());
    for (auto yi = ys.rbegin(); yi != ys.rend(); ++yi) { // bottom row first
        for (int x : xs) {
            const int y = *yi;
            const float* e = table.at(x, y);
            const double nodeX = ((x + 0.5) / table.width * 2.0 - 1.0) * aspect;
            const double nodeY = 1.0 - (y + 0.5) / table.height * 2.0;
            const bool known = !std::isnan(e[0]) && !std::isnan(e[1]) && e[2] > 0.0f;
            double i = -1.0;
            if (known) {
                const size_t k = static_cast<size_t>(y) * table.width + x;
                i = e[2] * (colour && !colour->alpha.empty() ? colour->alpha[k] : 1.0);
            }
            mesh.nodes.push_back({nodeX, nodeY, known ? e[0] : 0.0, known ? 1.0 - e[1] : 0.0, i});
        }
    }
    return mesh;
}

Expected<BourkeTable> tableFromBourke(const BourkeMesh& mesh, int width, int height) {
    SPECULUM_CHECK(width > 0 && height > 0 && mesh.nx >= 2 && mesh.ny >= 2 &&
                   mesh.nodes.size() == static_cast<size_t>(mesh.nx) * mesh.ny)
        << "tableFromBourke: mesh " << mesh.nx << "x" << mesh.ny << ", projector " << width << "x"
        << height;
    const double aspect = double(width) / height;
    std::vector<double> cols, rows;
    for (int i = 0; i < mesh.nx; ++i) {
        cols.push_back((mesh.nodes[static_cast<size_t>(i)][0] / aspect + 1.0) / 2.0 * width - 0.5);
    }
    for (int j = 0; j < mesh.ny; ++j) {
        const double y = mesh.nodes[static_cast<size_t>(j) * mesh.nx][1];
        rows.push_back((1.0 - y) / 2.0 * height - 0.5);
    }
    for (const auto& n : mesh.nodes) {
        if (std::abs(n[0]) > aspect * (1.0 + kAspectSlack) || std::abs(n[1]) > 1.0 + kAspectSlack) {
            return makeError("tableFromBourke: node (" + std::to_string(n[0]) + ", " +
                             std::to_string(n[1]) + ") is outside the " + std::to_string(width) +
                             "x" + std::to_string(height) + " projector's [-" +
                             std::to_string(aspect) + ", " + std::to_string(aspect) +
                             "] x [-1, 1]");
        }
    }
    Axis ax, ay;
    if (!makeAxis(cols, ax) || !makeAxis(rows, ay)) {
        return makeError("tableFromBourke: the mesh's node columns or rows are not in order "
                         "(a rectangular mesh of " +
                         std::to_string(mesh.nx) + "x" + std::to_string(mesh.ny) + " is needed)");
    }
    WarpLut grid{mesh.nx, mesh.ny, std::vector<float>(mesh.nodes.size() * 3)};
    WarpLut intensity = grid;
    bool allOne = true;
    for (size_t k = 0; k < mesh.nodes.size(); ++k) {
        const auto& n = mesh.nodes[k];
        float* g = &grid.data[k * 3];
        float* in = &intensity.data[k * 3];
        if (n[4] < 0.0) {
            g[0] = g[1] = in[0] = in[1] = std::numeric_limits<float>::quiet_NaN();
            g[2] = in[2] = 0.0f;
            continue;
        }
        g[0] = static_cast<float>(n[2]);
        g[1] = static_cast<float>(1.0 - n[3]);
        g[2] = 1.0f;
        in[0] = static_cast<float>(std::clamp(n[4], 0.0, 1.0));
        in[1] = 0.0f;
        in[2] = 1.0f;
        allOne = allOne && n[4] == 1.0;
    }
    BourkeTable out;
    out.table = WarpLut{width, height, std::vector<float>(static_cast<size_t>(width) * height * 3)};
    std::vector<float> alpha(static_cast<size_t>(width) * height, 1.0f);
    for (int y = 0; y < height; ++y) {
        const double fy = indexOf(ay, y);
        for (int x = 0; x < width; ++x) {
            const double fx = indexOf(ax, x);
            sampleWarp(grid, fx, fy, out.table.at(x, y));
            float i[3];
            sampleWarp(intensity, fx, fy, i);
            if (!std::isnan(i[0])) {
                alpha[static_cast<size_t>(y) * width + x] = i[0];
            }
        }
    }
    if (!allOne) {
        ColourCorrection c;
        c.width = width;
        c.height = height;
        c.alpha = std::move(alpha);
        out.colour = std::move(c);
    }
    return out;
}

} // namespace speculum::display
