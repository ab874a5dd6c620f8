#include "speculum/display/warp_lut.h"

#include "speculum/common/pfm.h"

#include <algorithm>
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
