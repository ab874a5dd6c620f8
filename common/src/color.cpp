#include "speculum/common/color.h"

#include "speculum/common/check.h"

#include <algorithm>
#include <cmath>

namespace speculum {

namespace {
// Double precision, so a scaled decode (white * linear) rounds once, to float.
const std::array<double, 256>& decodeTable() {
    static const std::array<double, 256> table = [] {
        std::array<double, 256> t{};
        for (int i = 0; i < 256; ++i) {
            const double c = i / 255.0;
            t[static_cast<size_t>(i)] =
                c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
        }
        return t;
    }();
    return table;
}
} // namespace

const std::array<float, 256>& srgb8ToLinearTable() {
    static const std::array<float, 256> table = [] {
        std::array<float, 256> t{};
        for (size_t i = 0; i < t.size(); ++i) {
            t[i] = static_cast<float>(decodeTable()[i]);
        }
        return t;
    }();
    return table;
}

std::uint8_t srgb8FromLinear(double linear) {
    const double l = linear > 0.0 ? std::min(linear, 1.0) : 0.0;
    const double c = l <= 0.0031308 ? l * 12.92 : 1.055 * std::pow(l, 1.0 / 2.4) - 0.055;
    return static_cast<std::uint8_t>(std::lround(c * 255.0));
}

ImageRGBF linearImageFromSrgb8(const ImageRGBA8& image, float white) {
    const std::array<double, 256>& table = decodeTable();
    const size_t n = static_cast<size_t>(image.width) * static_cast<size_t>(image.height);
    SPECULUM_CHECK(image.pixels.size() == n * 4)
        << "linearImageFromSrgb8: " << image.pixels.size() << " bytes for " << image.width << "x"
        << image.height << " RGBA";
    ImageRGBF out{image.width, image.height, std::vector<float>(n * 3)};
    for (size_t i = 0; i < n; ++i) {
        for (size_t c = 0; c < 3; ++c) {
            out.pixels[i * 3 + c] =
                static_cast<float>(static_cast<double>(white) * table[image.pixels[i * 4 + c]]);
        }
    }
    return out;
}

ImageRGBA8 srgb8ImageFromLinear(const ImageRGBF& image, float white) {
    SPECULUM_CHECK(white > 0.0f) << "srgb8ImageFromLinear: white " << white;
    const size_t n = static_cast<size_t>(image.width) * static_cast<size_t>(image.height);
    SPECULUM_CHECK(image.pixels.size() == n * 3)
        << "srgb8ImageFromLinear: " << image.pixels.size() << " values for " << image.width << "x"
        << image.height << " RGB";
    ImageRGBA8 out{image.width, image.height, std::vector<std::uint8_t>(n * 4, 255)};
    for (size_t i = 0; i < n; ++i) {
        for (size_t c = 0; c < 3; ++c) {
            out.pixels[i * 4 + c] =
                srgb8FromLinear(static_cast<double>(image.pixels[i * 3 + c]) / white);
        }
    }
    return out;
}

} // namespace speculum
