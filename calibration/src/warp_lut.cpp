#include "speculum/calibration/warp_lut.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace speculum::calibration {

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
    SPECULUM_CHECK(lut.data.size() == static_cast<size_t>(lut.width) * lut.height * 3)
        << "writePfm: data does not match " << lut.width << "x" << lut.height;
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    if (!out) {
        return makeError("writePfm: cannot create '" + file.string() + "'");
    }
    out << "PF\n" << lut.width << " " << lut.height << "\n-1.0\n";
    out.write(reinterpret_cast<const char*>(lut.data.data()),
              static_cast<std::streamsize>(lut.data.size() * sizeof(float)));
    if (!out) {
        return makeError("writePfm: cannot write '" + file.string() + "'");
    }
    return {};
}

Expected<WarpLut> readPfm(const std::filesystem::path& file, bool bottomUp) {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
        return makeError("readPfm: cannot open warp file '" + file.string() + "'");
    }
    std::string magic;
    int width = 0, height = 0;
    double scale = 0.0;
    in >> magic >> width >> height >> scale;
    in.get(); // the single whitespace byte before the raster
    // 16k per side: beyond any projector; a larger header is corrupt, not a big projector.
    constexpr int kMaxSide = 16384;
    if (!in || magic != "PF" || width <= 0 || height <= 0 || width > kMaxSide ||
        height > kMaxSide || !std::isfinite(scale) || scale == 0.0) {
        return makeError("readPfm: '" + file.string() +
                         "' is not a colour PFM warp (expected 'PF', a size up to 16384 and a "
                         "non-zero scale)");
    }
    if (scale > 0.0) {
        return makeError("readPfm: '" + file.string() +
                         "' is big-endian (positive scale); only little-endian PFM is supported");
    }
    WarpLut lut{width, height, std::vector<float>(static_cast<size_t>(width) * height * 3)};
    in.read(reinterpret_cast<char*>(lut.data.data()),
            static_cast<std::streamsize>(lut.data.size() * sizeof(float)));
    if (in.gcount() != static_cast<std::streamsize>(lut.data.size() * sizeof(float))) {
        return makeError("readPfm: '" + file.string() +
                         "' is truncated: " + std::to_string(in.gcount()) + " of " +
                         std::to_string(lut.data.size() * sizeof(float)) + " raster bytes");
    }
    if (bottomUp) {
        const size_t row = static_cast<size_t>(width) * 3;
        for (int y = 0; y < height / 2; ++y) {
            std::swap_ranges(lut.data.begin() + static_cast<std::ptrdiff_t>(y * row),
                             lut.data.begin() + static_cast<std::ptrdiff_t>((y + 1) * row),
                             lut.data.begin() +
                                 static_cast<std::ptrdiff_t>((height - 1 - y) * row));
        }
    }
    for (size_t i = 0; i < lut.data.size(); i += 3) {
        float c = lut.data[i + 2];
        if (!(c >= 0.0f && c <= 1.0f)) {
            return makeError("readPfm: '" + file.string() + "' has confidence " +
                             std::to_string(c) + " outside [0, 1] at pixel " +
                             std::to_string(i / 3));
        }
    }
    return lut;
}

} // namespace speculum::calibration
