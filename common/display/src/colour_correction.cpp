#include "speculum/common/bounded_read.h"
#include "speculum/display/colour_correction.h"

#include "speculum/common/check.h"
#include "speculum/common/pfm.h"
#include "speculum/common/toml_reader.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <fstream>
#include <sstream>

namespace speculum::display {

namespace {

Status writeFloatPfm(const std::vector<float>& data, int width, int height, int channels,
                     const std::filesystem::path& file) {
    static_assert(std::endian::native == std::endian::little,
                  "writeColourCorrection writes the host's floats as little-endian PFM");
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    if (!out) {
        return makeError("writeColourCorrection: cannot create '" + file.string() + "'");
    }
    out << (channels == 3 ? "PF\n" : "Pf\n") << width << " " << height << "\n-1.0\n";
    const size_t row = static_cast<size_t>(width) * static_cast<size_t>(channels);
    // Bottom row first, per the format (as the warp tables).
    for (int y = height - 1; y >= 0; --y) {
        out.write(reinterpret_cast<const char*>(data.data() + static_cast<size_t>(y) * row),
                  static_cast<std::streamsize>(row * sizeof(float)));
    }
    if (!out) {
        return makeError("writeColourCorrection: cannot write '" + file.string() + "'");
    }
    return {};
}

Expected<std::vector<float>> readFloatPfm(const std::filesystem::path& file, int width, int height,
                                          int channels) {
    const std::string name = file.string();
    PfmRead r = readPfmFile(file, channels);
    if (r.failure != PfmFailure::None) {
        return makeError("readColourCorrection: '" + name + "': " + r.reason);
    }
    if (r.image.width != width || r.image.height != height) {
        return makeError("readColourCorrection: '" + name + "' is " +
                         std::to_string(r.image.width) + "x" + std::to_string(r.image.height) +
                         ", expected " + std::to_string(width) + "x" + std::to_string(height));
    }
    for (size_t i = 0; i < r.image.data.size(); ++i) {
        const float v = r.image.data[i];
        if (!(v >= 0.0f && v <= 1.0f)) {
            return makeError("readColourCorrection: '" + name + "' has " + std::to_string(v) +
                             " outside [0, 1] at value " + std::to_string(i));
        }
    }
    return std::move(r.image.data);
}

std::string fileName(const std::filesystem::path& toml, const char* suffix) {
    std::string stem = toml.filename().string();
    const std::string tail = "-colour.toml";
    if (stem.size() > tail.size() &&
        stem.compare(stem.size() - tail.size(), tail.size(), tail) == 0) {
        stem.resize(stem.size() - tail.size());
    }
    return stem + suffix;
}

double srgbEncode(double l) {
    l = std::clamp(l, 0.0, 1.0);
    return l <= 0.0031308 ? l * 12.92 : 1.055 * std::pow(l, 1.0 / 2.4) - 0.055;
}

} // namespace

bool ColourCorrection::isIdentity() const {
    for (int i = 0; i < 9; ++i) {
        if (matrix[static_cast<size_t>(i)] != (i % 4 == 0 ? 1.0f : 0.0f)) {
            return false;
        }
    }
    for (const auto& lut : inverseTransfer) {
        if (!lut.empty()) {
            return false;
        }
    }
    return std::all_of(alpha.begin(), alpha.end(), [](float a) { return a == 1.0f; }) &&
           std::all_of(beta.begin(), beta.end(), [](float b) { return b == 0.0f; });
}

void ColourCorrection::checkValid() const {
    const size_t n = static_cast<size_t>(width) * static_cast<size_t>(height);
    SPECULUM_CHECK(width > 0 && height > 0) << "ColourCorrection: size " << width << "x" << height;
    SPECULUM_CHECK(alpha.empty() || alpha.size() == n)
        << "ColourCorrection: alpha has " << alpha.size() << " values for " << n << " pixels";
    SPECULUM_CHECK(beta.empty() || beta.size() == n)
        << "ColourCorrection: beta has " << beta.size() << " values for " << n << " pixels";
    for (const auto& lut : inverseTransfer) {
        SPECULUM_CHECK(lut.empty() || lut.size() == static_cast<size_t>(kTransferSize))
            << "ColourCorrection: inverse transfer of " << lut.size() << " entries";
    }
    for (float m : matrix) {
        SPECULUM_CHECK(std::isfinite(m)) << "ColourCorrection: non-finite matrix entry";
    }
}

std::filesystem::path colourFileFor(const std::filesystem::path& warpTable) {
    std::filesystem::path p = warpTable;
    return p.replace_filename(warpTable.stem().string() + "-colour.toml");
}

Status writeColourCorrection(const ColourCorrection& c, const std::filesystem::path& tomlFile) {
    c.checkValid();
    const std::filesystem::path dir = tomlFile.parent_path();
    std::ostringstream t;
    t.precision(9);
    t << "# Photometric correction of one projector (speculum/display/colour_correction.h)\n";
    t << "[colour]\nwidth = " << c.width << "\nheight = " << c.height << "\n";
    t << "matrix = [";
    for (int r = 0; r < 3; ++r) {
        t << (r ? ", " : "") << "[" << c.matrix[static_cast<size_t>(r * 3)] << ", "
          << c.matrix[static_cast<size_t>(r * 3 + 1)] << ", "
          << c.matrix[static_cast<size_t>(r * 3 + 2)] << "]";
    }
    t << "]\ngamma = [" << c.gamma[0] << ", " << c.gamma[1] << ", " << c.gamma[2] << "]\n";
    if (!c.alpha.empty()) {
        const std::string f = fileName(tomlFile, "-alpha.pfm");
        SPECULUM_TRY(writeFloatPfm(c.alpha, c.width, c.height, 1, dir / f));
        t << "alpha = \"" << f << "\"\n";
    }
    if (!c.beta.empty()) {
        const std::string f = fileName(tomlFile, "-beta.pfm");
        SPECULUM_TRY(writeFloatPfm(c.beta, c.width, c.height, 1, dir / f));
        t << "beta = \"" << f << "\"\n";
    }
    if (!c.inverseTransfer[0].empty()) {
        std::vector<float> rgb(static_cast<size_t>(ColourCorrection::kTransferSize) * 3);
        for (size_t i = 0; i < static_cast<size_t>(ColourCorrection::kTransferSize); ++i) {
            for (size_t ch = 0; ch < 3; ++ch) {
                rgb[i * 3 + ch] = c.inverseTransfer[ch][i];
            }
        }
        const std::string f = fileName(tomlFile, "-transfer.pfm");
        SPECULUM_TRY(writeFloatPfm(rgb, ColourCorrection::kTransferSize, 1, 3, dir / f));
        t << "inverse_transfer = \"" << f << "\"\n";
    }
    std::ofstream out(tomlFile, std::ios::trunc);
    out << t.str();
    if (!out) {
        return makeError("writeColourCorrection: cannot write '" + tomlFile.string() + "'");
    }
    return {};
}

Expected<ColourCorrection> readColourCorrection(const std::filesystem::path& tomlFile, int width,
                                                int height) {
    // A colour file is a few dozen lines; its maps live in files of their own.
    Expected<std::string> text =
        readFileBounded(tomlFile, kMiB, "readColourCorrection", "colour file");
    SPECULUM_TRY(text);
    Expected<TomlTable> root = TomlTable::parse(*text, "readColourCorrection", tomlFile.string());
    SPECULUM_TRY(root);
    SPECULUM_TRY(root->allowOnly({"colour"}));
    Expected<TomlTable> t = root->table("colour", TomlNeed::Required);
    SPECULUM_TRY(t);
    SPECULUM_TRY(
        t->allowOnly({"width", "height", "matrix", "gamma", "alpha", "beta", "inverse_transfer"}));
    ColourCorrection c;
    SPECULUM_TRY(t->getInt("width", c.width, 1, 16384, TomlNeed::Required));
    SPECULUM_TRY(t->getInt("height", c.height, 1, 16384, TomlNeed::Required));
    if (c.width != width || c.height != height) {
        return t->error("is for a " + std::to_string(c.width) + "x" + std::to_string(c.height) +
                        " projector, this one is " + std::to_string(width) + "x" +
                        std::to_string(height));
    }
    std::array<glm::dvec3, 3> rows{glm::dvec3(1, 0, 0), glm::dvec3(0, 1, 0), glm::dvec3(0, 0, 1)};
    SPECULUM_TRY(t->getRows3("matrix", rows));
    for (int r = 0; r < 3; ++r) {
        for (int k = 0; k < 3; ++k) {
            c.matrix[static_cast<size_t>(r * 3 + k)] =
                static_cast<float>(rows[static_cast<size_t>(r)][k]);
        }
    }
    glm::dvec3 gamma(2.2);
    // Outside this range it is no display's gamma; a typo is more likely.
    SPECULUM_TRY(t->getVec3("gamma", gamma, TomlRange::closed(0.5, 5.0)));
    c.gamma = {static_cast<float>(gamma.x), static_cast<float>(gamma.y),
               static_cast<float>(gamma.z)};
    const std::filesystem::path dir = tomlFile.parent_path();
    std::string file;
    SPECULUM_TRY(t->getNonEmptyString("alpha", file));
    if (!file.empty()) {
        auto a = readFloatPfm(dir / file, width, height, 1);
        SPECULUM_TRY(a);
        c.alpha = std::move(a.value());
    }
    file.clear();
    SPECULUM_TRY(t->getNonEmptyString("beta", file));
    if (!file.empty()) {
        auto b = readFloatPfm(dir / file, width, height, 1);
        SPECULUM_TRY(b);
        c.beta = std::move(b.value());
    }
    file.clear();
    SPECULUM_TRY(t->getNonEmptyString("inverse_transfer", file));
    if (!file.empty()) {
        auto lut = readFloatPfm(dir / file, ColourCorrection::kTransferSize, 1, 3);
        SPECULUM_TRY(lut);
        for (size_t ch = 0; ch < 3; ++ch) {
            std::vector<float>& l = c.inverseTransfer[ch];
            l.resize(static_cast<size_t>(ColourCorrection::kTransferSize));
            for (size_t i = 0; i < l.size(); ++i) {
                l[i] = (*lut)[i * 3 + ch];
                if (i > 0 && l[i] < l[i - 1]) {
                    return makeError("readColourCorrection: '" + (dir / file).string() +
                                     "': channel " + std::to_string(ch) +
                                     " is not monotone at entry " + std::to_string(i));
                }
            }
        }
    }
    return c;
}

double driveOf(const ColourCorrection& c, int channel, double linear) {
    SPECULUM_CHECK(channel >= 0 && channel < 3) << "driveOf: channel " << channel;
    const std::vector<float>& lut = c.inverseTransfer[static_cast<size_t>(channel)];
    const double l = std::isfinite(linear) ? std::clamp(linear, 0.0, 1.0) : 0.0;
    if (lut.empty()) {
        return srgbEncode(l);
    }
    // Entries sit at i / (n - 1), as a texture lookup at texel centres (warp.frag) reads them.
    const double x = l * (static_cast<double>(lut.size()) - 1.0);
    const size_t i = std::min(static_cast<size_t>(x), lut.size() - 2);
    const double f = x - static_cast<double>(i);
    return (1.0 - f) * lut[i] + f * lut[i + 1];
}

std::array<double, 3> correctedDrive(const ColourCorrection& c, size_t index,
                                     const std::array<double, 3>& linear) {
    SPECULUM_CHECK(index < static_cast<size_t>(c.width) * static_cast<size_t>(c.height))
        << "correctedDrive: pixel " << index << " of " << c.width << "x" << c.height;
    const double a = c.alpha.empty() ? 1.0 : c.alpha[index];
    const double b = c.beta.empty() ? 0.0 : c.beta[index];
    std::array<double, 3> out{};
    for (int r = 0; r < 3; ++r) {
        double l = 0.0;
        for (int k = 0; k < 3; ++k) {
            l += c.matrix[static_cast<size_t>(r * 3 + k)] * linear[static_cast<size_t>(k)];
        }
        l = std::clamp(l, 0.0, 1.0) * a * (1.0 - b) + b;
        out[static_cast<size_t>(r)] = driveOf(c, r, l);
    }
    return out;
}

namespace {

std::vector<float> resampleMap(const std::vector<float>& map, int w, int h, int width, int height) {
    if (map.empty()) {
        return {};
    }
    // resampleWarp's mapping: pixel centres, the border cell's bilinear form extrapolated over
    // the outer half pixel (so a map taken to a finer grid and back is the map again where it
    // is linear, the steep ramps at a blend map's edge included), clamped to [0, 1].
    auto cell = [](double f, int n, int& i0, int& i1, double& a) {
        i0 = std::clamp(static_cast<int>(std::floor(f)), 0, std::max(0, n - 2));
        i1 = std::min(i0 + 1, n - 1);
        a = i1 > i0 ? f - i0 : 0.0;
    };
    std::vector<float> out(static_cast<size_t>(width) * height);
    const double sx = static_cast<double>(w) / width, sy = static_cast<double>(h) / height;
    auto at = [&](int px, int py) {
        return static_cast<double>(map[static_cast<size_t>(py) * w + px]);
    };
    for (int y = 0; y < height; ++y) {
        int y0 = 0, y1 = 0;
        double ay = 0.0;
        cell((y + 0.5) * sy - 0.5, h, y0, y1, ay);
        for (int x = 0; x < width; ++x) {
            int x0 = 0, x1 = 0;
            double ax = 0.0;
            cell((x + 0.5) * sx - 0.5, w, x0, x1, ax);
            const double top = at(x0, y0) * (1 - ax) + at(x1, y0) * ax;
            const double bottom = at(x0, y1) * (1 - ax) + at(x1, y1) * ax;
            out[static_cast<size_t>(y) * width + x] =
                static_cast<float>(std::clamp(top * (1 - ay) + bottom * ay, 0.0, 1.0));
        }
    }
    return out;
}

} // namespace

ColourCorrection resampleColourCorrection(const ColourCorrection& c, int width, int height) {
    c.checkValid();
    SPECULUM_CHECK(width > 0 && height > 0)
        << "resampleColourCorrection: " << width << "x" << height;
    ColourCorrection out = c;
    out.width = width;
    out.height = height;
    out.alpha = resampleMap(c.alpha, c.width, c.height, width, height);
    out.beta = resampleMap(c.beta, c.width, c.height, width, height);
    return out;
}

} // namespace speculum::display
