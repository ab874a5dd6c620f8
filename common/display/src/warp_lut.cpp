#include "speculum/display/warp_lut.h"

#include "speculum/common/check.h"
#include "speculum/common/pfm.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

namespace speculum::display {

WarpLut WarpLut::identity(int width, int height) {
    SPECULUM_CHECK(width > 0 && height > 0) << "WarpLut::identity: " << width << "x" << height;
    WarpLut lut{width, height, std::vector<float>(static_cast<size_t>(width) * height * 3)};
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            float* p = lut.at(x, y);
            p[0] = (static_cast<float>(x) + 0.5f) / static_cast<float>(width);
            p[1] = (static_cast<float>(y) + 0.5f) / static_cast<float>(height);
            p[2] = 1.0f;
        }
    }
    return lut;
}

bool WarpLut::isIdentity() const {
    // A millionth of a pixel: far below anything the bilinear lookup could show.
    constexpr double kTolerancePx = 1e-6;
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            const float* p = at(x, y);
            if (!(std::abs(p[0] * width - (x + 0.5)) < kTolerancePx * 16 &&
                  std::abs(p[1] * height - (y + 0.5)) < kTolerancePx * 16 && p[2] == 1.0f)) {
                return false;
            }
        }
    }
    return true;
}

Status writePfm(const WarpLut& lut, const std::filesystem::path& file) {
    SPECULUM_CHECK(lut.width > 0 && lut.height > 0 &&
                   lut.data.size() == static_cast<size_t>(lut.width) * lut.height * 3)
        << "writePfm: data does not match " << lut.width << "x" << lut.height;
    static_assert(std::endian::native == std::endian::little,
                  "writePfm writes the host's floats as little-endian PFM");
    // The format is three text lines and a raster: written here, per the format, as readPfmFile
    // reads it.
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    if (!out) {
        return makeError("writePfm: cannot create '" + file.string() + "'");
    }
    out << "PF\n" << lut.width << " " << lut.height << "\n-1.0\n";
    const size_t row = static_cast<size_t>(lut.width) * 3;
    for (int y = lut.height - 1; y >= 0; --y) {
        out.write(reinterpret_cast<const char*>(lut.data.data() + static_cast<size_t>(y) * row),
                  static_cast<std::streamsize>(row * sizeof(float)));
    }
    if (!out) {
        return makeError("writePfm: cannot write '" + file.string() + "'");
    }
    return {};
}

Expected<WarpLut> readPfm(const std::filesystem::path& file, RowOrder order, int expectedWidth,
                          int expectedHeight) {
    const std::string name = file.string();
    if (!std::filesystem::is_regular_file(file)) {
        return makeError("readPfm: cannot open warp file '" + name + "' (no such file)");
    }
    // Channels are checked from the header: a grey or huge table is refused before its raster
    // is allocated.
    PfmRead r = readPfmFile(file, 3, expectedWidth, expectedHeight);
    switch (r.failure) {
    case PfmFailure::None:
        break;
    case PfmFailure::Open:
        return makeError("readPfm: cannot open warp file '" + name + "': " + r.reason);
    case PfmFailure::Header:
        return makeError("readPfm: '" + name +
                         "' is not a colour PFM warp (expected 'PF' with 3 float channels and a "
                         "size up to 16384: " +
                         r.reason + ")");
    case PfmFailure::WrongSize:
        return makeError("readPfm: warp '" + name + "' has the wrong " + r.reason +
                         " (the projector's resolution)");
    case PfmFailure::Truncated:
        return makeError("readPfm: '" + name + "' is truncated: " + r.reason);
    }
    // readPfmFile returns rows top first, as the format's bottom-up order means.
    WarpLut lut{r.image.width, r.image.height, std::move(r.image.data)};
    if (order == RowOrder::TopDown) {
        const size_t row = static_cast<size_t>(lut.width) * 3;
        for (int y = 0; y < lut.height / 2; ++y) {
            std::swap_ranges(
                lut.data.begin() + static_cast<std::ptrdiff_t>(static_cast<size_t>(y) * row),
                lut.data.begin() + static_cast<std::ptrdiff_t>(static_cast<size_t>(y + 1) * row),
                lut.data.begin() +
                    static_cast<std::ptrdiff_t>(static_cast<size_t>(lut.height - 1 - y) * row));
        }
    }
    for (size_t i = 0; i < lut.data.size(); i += 3) {
        for (size_t k = 0; k < 2; ++k) {
            const float t = lut.data[i + k];
            if (!std::isnan(t) && !(std::abs(t) <= kMaxWarpCoordinate)) {
                const size_t pixel = i / 3;
                return makeError("readPfm: '" + name + "' has tile coordinate " +
                                 (k == 0 ? "u = " : "v = ") + std::to_string(t) + " at pixel (" +
                                 std::to_string(pixel % static_cast<size_t>(lut.width)) + ", " +
                                 std::to_string(pixel / static_cast<size_t>(lut.width)) +
                                 "): not NaN (off the screen) and not a finite value within " +
                                 std::to_string(static_cast<int>(kMaxWarpCoordinate)) + " tiles");
            }
        }
        float c = lut.data[i + 2];
        if (!(c >= 0.0f && c <= 1.0f)) {
            return makeError("readPfm: '" + name + "' has confidence " + std::to_string(c) +
                             " outside [0, 1] at pixel " + std::to_string(i / 3));
        }
    }
    return lut;
}

namespace {

bool knownEntry(const float* e) {
    return !std::isnan(e[0]) && !std::isnan(e[1]) && e[2] > 0.0f;
}

} // namespace

void sampleWarp(const WarpLut& lut, double x, double y, float* out) {
    SPECULUM_CHECK(lut.width > 0 && lut.height > 0) << "sampleWarp: empty table";
    // The cell's corners; within half a pixel beyond the outer entry centres (the outer half
    // of the border pixels) the cell's bilinear form is extrapolated when its four entries are
    // known, so a table resampled to a finer grid keeps its slope to the edge instead of
    // repeating the border entry.
    const int x0 = std::clamp(static_cast<int>(std::floor(x)), 0, std::max(0, lut.width - 2));
    const int y0 = std::clamp(static_cast<int>(std::floor(y)), 0, std::max(0, lut.height - 2));
    const int x1 = std::min(x0 + 1, lut.width - 1);
    const int y1 = std::min(y0 + 1, lut.height - 1);
    const double fx = x1 > x0 ? x - x0 : 0.0, fy = y1 > y0 ? y - y0 : 0.0;
    const int xs[2] = {x0, x1};
    const int ys[2] = {y0, y1};
    bool allKnown = true;
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 2; ++i) {
            allKnown = allKnown && knownEntry(lut.at(xs[i], ys[j]));
        }
    }
    // Extrapolated weights where all are known, clamped ones (no extrapolation) otherwise.
    const double ex = allKnown ? fx : std::clamp(fx, 0.0, 1.0);
    const double ey = allKnown ? fy : std::clamp(fy, 0.0, 1.0);
    double known = 0.0, u = 0.0, v = 0.0, confidence = 0.0;
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 2; ++i) {
            const double w = (i ? ex : 1.0 - ex) * (j ? ey : 1.0 - ey);
            const float* e = lut.at(xs[i], ys[j]);
            if (w == 0.0 || !knownEntry(e)) {
                continue;
            }
            known += w;
            u += w * e[0];
            v += w * e[1];
            confidence += w * e[2];
        }
    }
    // Half the weight: the sample is nearer known entries than unknown ones.
    constexpr double kMinKnownWeight = 0.5;
    if (known < kMinKnownWeight) {
        out[0] = out[1] = std::numeric_limits<float>::quiet_NaN();
        out[2] = 0.0f;
        return;
    }
    out[0] = static_cast<float>(u / known);
    out[1] = static_cast<float>(v / known);
    out[2] = static_cast<float>(std::clamp(confidence, 0.0, 1.0));
}

WarpLut resampleWarp(const WarpLut& lut, int width, int height) {
    SPECULUM_CHECK(width > 0 && height > 0) << "resampleWarp: " << width << "x" << height;
    if (lut.width == width && lut.height == height) {
        return lut;
    }
    WarpLut out{width, height, std::vector<float>(static_cast<size_t>(width) * height * 3)};
    const double sx = static_cast<double>(lut.width) / width;
    const double sy = static_cast<double>(lut.height) / height;
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            sampleWarp(lut, (x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5, out.at(x, y));
        }
    }
    return out;
}

bool isScaledSide(int nativeSide, int side, int divisor) {
    return divisor >= 1 && side == std::max(1, (nativeSide + divisor / 2) / divisor);
}

int scaleDivisorBetween(int nativeWidth, int nativeHeight, int scaledWidth, int scaledHeight) {
    // --scale's range (speculum-master, speculum-calibrate).
    constexpr int kMaxDivisor = 64;
    for (int d = 1; d <= kMaxDivisor; ++d) {
        if (isScaledSide(nativeWidth, scaledWidth, d) &&
            isScaledSide(nativeHeight, scaledHeight, d)) {
            return d;
        }
    }
    return 0;
}

Expected<WarpLut> readPfmForProjector(const std::filesystem::path& file, RowOrder order, int width,
                                      int height) {
    PfmRead header = readPfmHeader(file);
    if (header.failure != PfmFailure::None ||
        (header.image.width == width && header.image.height == height)) {
        // readPfm words every failure (and reads the projector-sized table).
        return readPfm(file, order, width, height);
    }
    const int w = header.image.width, h = header.image.height;
    if (scaleDivisorBetween(w, h, width, height) == 0 &&
        scaleDivisorBetween(width, height, w, h) == 0) {
        return makeError("readPfm: warp '" + file.string() + "' has the wrong size " +
                         std::to_string(w) + "x" + std::to_string(h) + ", " +
                         std::to_string(width) + "x" + std::to_string(height) +
                         " needed (the projector's resolution, or the resolution a --scale run "
                         "divides it from)");
    }
    auto lut = readPfm(file, order, w, h);
    if (!lut) {
        return lut.error();
    }
    return resampleWarp(lut.value(), width, height);
}

} // namespace speculum::display

namespace speculum::display {

std::vector<int> warpMeshPositions(int size, int step) {
    SPECULUM_CHECK(size >= 1 && step >= 1)
        << "warpMeshPositions: size " << size << ", step " << step;
    std::vector<int> v;
    for (int p = 0; p < size; p += step) {
        v.push_back(p);
    }
    if (v.back() != size - 1) {
        v.push_back(size - 1);
    }
    return v;
}

namespace {

// Known and usable as a vertex: infinite coordinates (never in a file readPfm accepted) would
// poison the interpolation as NaN does.
bool knownVertex(const float* e) {
    return knownEntry(e) && std::isfinite(e[0]) && std::isfinite(e[1]);
}

// Unknown vertices take tile coordinates extrapolated, ring by ring, from the vertices already
// filled around them (linearly where two filled vertices line up towards it, else the nearest
// one's), and keep confidence 0. One ring per pass, decided from the previous ring only, so the
// result does not depend on the scan order.
void fillUnknownVertices(WarpMesh& mesh) {
    const int nx = mesh.columns(), ny = mesh.rows();
    std::vector<std::uint8_t> filled(static_cast<size_t>(nx) * ny);
    for (int j = 0; j < ny; ++j) {
        for (int i = 0; i < nx; ++i) {
            filled[static_cast<size_t>(j) * nx + i] = knownVertex(mesh.at(i, j));
        }
    }
    auto isFilled = [&](int i, int j) {
        return i >= 0 && j >= 0 && i < nx && j < ny && filled[static_cast<size_t>(j) * nx + i];
    };
    auto entry = [&](int i, int j) { return &mesh.entries[(static_cast<size_t>(j) * nx + i) * 3]; };
    for (bool changed = true; changed;) {
        changed = false;
        std::vector<std::pair<size_t, std::array<double, 2>>> ring;
        for (int j = 0; j < ny; ++j) {
            for (int i = 0; i < nx; ++i) {
                if (isFilled(i, j)) {
                    continue;
                }
                std::array<double, 2> sum{0.0, 0.0};
                int n = 0;
                for (int dj = -1; dj <= 1; ++dj) {
                    for (int di = -1; di <= 1; ++di) {
                        if ((di == 0 && dj == 0) || !isFilled(i + di, j + dj)) {
                            continue;
                        }
                        const float* a = entry(i + di, j + dj);
                        const bool line = isFilled(i + 2 * di, j + 2 * dj);
                        const float* b = line ? entry(i + 2 * di, j + 2 * dj) : a;
                        for (int c = 0; c < 2; ++c) {
                            sum[static_cast<size_t>(c)] += 2.0 * a[c] - b[c];
                        }
                        ++n;
                    }
                }
                if (n > 0) {
                    ring.push_back({static_cast<size_t>(j) * nx + i, {sum[0] / n, sum[1] / n}});
                }
            }
        }
        for (const auto& [k, uv] : ring) {
            float* e = &mesh.entries[k * 3];
            e[0] = static_cast<float>(uv[0]);
            e[1] = static_cast<float>(uv[1]);
            e[2] = 0.0f;
            filled[k] = 1;
            changed = true;
        }
    }
    // Nothing known at all: every vertex black, at a finite place.
    for (int j = 0; j < ny; ++j) {
        for (int i = 0; i < nx; ++i) {
            if (!isFilled(i, j)) {
                float* e = entry(i, j);
                e[0] = e[1] = e[2] = 0.0f;
            }
        }
    }
}

// Pixel-centre position of mesh coordinate k along an axis whose vertices sit at `at`, with the
// outermost at the image's edges (0 and size).
float vertexPosition(const std::vector<int>& at, int k, int size) {
    if (k == 0) {
        return 0.0f;
    }
    if (k + 1 == static_cast<int>(at.size())) {
        return static_cast<float>(size);
    }
    return static_cast<float>(at[static_cast<size_t>(k)]) + 0.5f;
}

} // namespace

float warpMeshVertexX(const WarpMesh& mesh, int i, int width) {
    return vertexPosition(mesh.xs, i, width);
}

float warpMeshVertexY(const WarpMesh& mesh, int j, int height) {
    return vertexPosition(mesh.ys, j, height);
}

WarpMesh warpMesh(const WarpLut& lut, int step) {
    SPECULUM_CHECK(lut.width >= 2 && lut.height >= 2 && step >= 1)
        << "warpMesh: table " << lut.width << "x" << lut.height << ", step " << step;
    WarpMesh mesh;
    mesh.step = step;
    mesh.xs = warpMeshPositions(lut.width, step);
    mesh.ys = warpMeshPositions(lut.height, step);
    const int nx = mesh.columns(), ny = mesh.rows();
    mesh.entries.resize(static_cast<size_t>(nx) * ny * 3);
    for (int j = 0; j < ny; ++j) {
        for (int i = 0; i < nx; ++i) {
            const float* e =
                lut.at(mesh.xs[static_cast<size_t>(i)], mesh.ys[static_cast<size_t>(j)]);
            float* v = &mesh.entries[(static_cast<size_t>(j) * nx + i) * 3];
            std::memcpy(v, e, 3 * sizeof(float));
            if (!knownVertex(e)) {
                v[0] = v[1] = std::numeric_limits<float>::quiet_NaN();
                v[2] = 0.0f;
            }
        }
    }
    fillUnknownVertices(mesh);
    // The outermost vertices move from their pixel's centre to the image's edge, half a pixel
    // out: their tile coordinates follow the cell's linear form that far, so the border cells
    // interpolate as if the vertex had stayed at the centre.
    auto extrapolate = [&](int i, int j, int ni, int nj, double t) {
        float* e = &mesh.entries[(static_cast<size_t>(j) * nx + i) * 3];
        const float* n = &mesh.entries[(static_cast<size_t>(nj) * nx + ni) * 3];
        for (int c = 0; c < 2; ++c) {
            e[c] = static_cast<float>(e[c] + t * (double(e[c]) - n[c]));
        }
    };
    const double outX = 0.5 / (mesh.xs[1] - mesh.xs[0]);
    const double outXEnd =
        0.5 / (mesh.xs[static_cast<size_t>(nx - 1)] - mesh.xs[static_cast<size_t>(nx - 2)]);
    const double outY = 0.5 / (mesh.ys[1] - mesh.ys[0]);
    const double outYEnd =
        0.5 / (mesh.ys[static_cast<size_t>(ny - 1)] - mesh.ys[static_cast<size_t>(ny - 2)]);
    for (int j = 0; j < ny; ++j) {
        extrapolate(0, j, 1, j, outX);
        extrapolate(nx - 1, j, nx - 2, j, outXEnd);
    }
    for (int i = 0; i < nx; ++i) {
        extrapolate(i, 0, i, 1, outY);
        extrapolate(i, ny - 1, i, ny - 2, outYEnd);
    }
    return mesh;
}

WarpLut rasteriseWarpMesh(const WarpMesh& mesh, int width, int height) {
    SPECULUM_CHECK(mesh.columns() >= 2 && mesh.rows() >= 2 && mesh.xs.back() == width - 1 &&
                   mesh.ys.back() == height - 1)
        << "rasteriseWarpMesh: a " << mesh.columns() << "x" << mesh.rows() << " mesh for a "
        << width << "x" << height << " projector";
    std::vector<float> vx, vy;
    for (int i = 0; i < mesh.columns(); ++i) {
        vx.push_back(warpMeshVertexX(mesh, i, width));
    }
    for (int j = 0; j < mesh.rows(); ++j) {
        vy.push_back(warpMeshVertexY(mesh, j, height));
    }
    // The cell whose [from, to) holds centre c.
    auto cellOf = [](const std::vector<float>& at, double c) {
        auto it = std::upper_bound(at.begin(), at.end(), static_cast<float>(c));
        return std::clamp(static_cast<int>(it - at.begin()) - 1, 0,
                          static_cast<int>(at.size()) - 2);
    };
    WarpLut out{width, height, std::vector<float>(static_cast<size_t>(width) * height * 3)};
    for (int y = 0; y < height; ++y) {
        const double cy = y + 0.5;
        const int j = cellOf(vy, cy);
        const double t = (cy - vy[static_cast<size_t>(j)]) /
                         (double(vy[static_cast<size_t>(j) + 1]) - vy[static_cast<size_t>(j)]);
        for (int x = 0; x < width; ++x) {
            const double cx = x + 0.5;
            const int i = cellOf(vx, cx);
            const double s = (cx - vx[static_cast<size_t>(i)]) /
                             (double(vx[static_cast<size_t>(i) + 1]) - vx[static_cast<size_t>(i)]);
            const float* a = mesh.at(i, j);
            const float* b = mesh.at(i + 1, j);
            const float* c = mesh.at(i, j + 1);
            const float* d = mesh.at(i + 1, j + 1);
            float* o = out.at(x, y);
            for (int k = 0; k < 3; ++k) {
                // Upper-right triangle (a, b, d) where s >= t, lower-left (a, d, c) below.
                const double v = s >= t
                                     ? a[k] + s * (double(b[k]) - a[k]) + t * (double(d[k]) - b[k])
                                     : a[k] + t * (double(c[k]) - a[k]) + s * (double(d[k]) - c[k]);
                o[k] = static_cast<float>(v);
            }
            if (!(o[2] > 0.0f)) {
                o[0] = o[1] = std::numeric_limits<float>::quiet_NaN();
                o[2] = 0.0f;
            }
            o[2] = std::min(o[2], 1.0f);
        }
    }
    return out;
}

} // namespace speculum::display
