#pragma once
// 8-bit RGBA and float RGB images on the CPU, and their files: PNG, JPEG, Radiance HDR, PFM and
// OpenEXR read (by content, not by name), PNG and OpenEXR written.

#include "speculum/common/expected.h"

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace speculum {

// Rows top to bottom (file order). GL readbacks are flipped into this order on the node.
struct ImageRGBA8 {
    int width = 0;
    int height = 0;
    std::vector<std::uint8_t> pixels; // width*height*4
    std::uint8_t* at(int x, int y) { return &pixels[(static_cast<size_t>(y) * width + x) * 4]; }
    const std::uint8_t* at(int x, int y) const {
        return &pixels[(static_cast<size_t>(y) * width + x) * 4];
    }
};

struct ImageRGBF {
    int width = 0;
    int height = 0;
    std::vector<float> pixels; // width*height*3, linear
};

// Row-major grey image; projector patterns (0..255) and camera captures (DN).
struct GreyImage {
    int width = 0;
    int height = 0;
    std::vector<float> pixels;

    float at(int x, int y) const {
        return pixels[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)];
    }
};

// Bilinear between pixel centres (at integers), black outside: how a projector's pixels
// spread light, shared by the eye-view preview and the wall simulator. `channels` interleaved
// values per pixel, channel `c` sampled. Contract: pixels.size() == w * h * channels.
double bilinearBlackOutside(const std::vector<float>& pixels, int width, int height, int channels,
                            int c, double x, double y);

// 16-bit grey maps (MPCDI alpha and beta maps), rows top to bottom.
struct GreyImage16 {
    int width = 0;
    int height = 0;
    std::vector<std::uint16_t> pixels; // width*height
};
// The bytes of a 16-bit grey PNG of `image`. Contract: pixels.size() == width * height > 0.
Expected<std::string> encodePngGrey16(const GreyImage16& image);
// A grey PNG from memory (1..16 bits per sample; fewer than 16 widened so that the format's
// maximum stays the maximum, 255 -> 65535); colour, palette and alpha PNGs, sides beyond 16384
// and corrupt or truncated data are refused, the error naming `function` and `name`.
Expected<GreyImage16> decodePngGrey16(std::string_view bytes, const std::string& name,
                                      const char* function);

Status writeImage(const ImageRGBA8& image, const std::filesystem::path& file); // .png/.exr
Expected<ImageRGBA8> readImageRGBA8(const std::filesystem::path& file);
Expected<ImageRGBF> readImageRGBF(const std::filesystem::path& file); // HDR probes

struct ImageDiff {
    int width = 0, height = 0;
    int maxChannelDiff = 0;
    double meanAbsDiff = 0.0;     // over all channels of all pixels
    long pixelsOverThreshold = 0; // pixels whose max channel diff exceeds `threshold`
    ImageRGBA8 diffImage;         // |a-b| amplified x8, alpha 255
};
// Contract: same size.
ImageDiff compareImages(const ImageRGBA8& a, const ImageRGBA8& b, int threshold);
// Fraction of pixels that differ from the image's most common colour by more than 8 levels:
// what "not blank" means in tests.
double nonUniformFraction(const ImageRGBA8& image);

} // namespace speculum
