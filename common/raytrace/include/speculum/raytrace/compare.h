#pragma once
// Error of a rendered image against the ray-traced reference over a pixel mask: what the tests'
// tolerances and the accuracy benchmark measure. 8-bit display images (sRGB), as read back.

#include "speculum/common/image.h"
#include "speculum/raytrace/reference.h"

#include <cstdint>
#include <vector>

namespace speculum::raytrace {

// Pixel masks, one byte per pixel (1 = in), width x height of the reference.
using PixelMask = std::vector<std::uint8_t>;
PixelMask mirrorMask(const ReferenceImage& ref);
// Pixels whose 3x3 neighbourhood holds another object (or sky): silhouettes, where the
// rasteriser's coverage and one ray per centre may pick different objects.
PixelMask silhouetteMask(const ReferenceImage& ref);
// a AND NOT b.
PixelMask maskMinus(const PixelMask& a, const PixelMask& b);
// Non-mirror pixels that are not on a silhouette.
PixelMask interiorNonMirrorMask(const ReferenceImage& ref);

struct MaskedDiff {
    long pixels = 0;        // pixels in the mask
    long overThreshold = 0; // pixels whose largest channel difference exceeds the threshold
    int maxChannelDiff = 0; // 8-bit levels
    double meanAbsDiff = 0; // per channel, levels
    double psnr = 0;        // dB over the mask's RGB channels; +inf when identical
    double deltaEMean = 0;  // CIELAB Delta E 1976 (see deltaE76), mean over the mask
    double deltaEP99 = 0;   // its 99th percentile
    double deltaEMax = 0;   // and maximum
};
// Contract: both images and the mask are the same size.
MaskedDiff compareMasked(const ImageRGBA8& actual, const ImageRGBA8& expected,
                         const PixelMask& mask, int threshold);

// Perceptual difference of two sRGB bytes triples: the Euclidean distance in CIELAB (D65
// white, sRGB primaries), Delta E 1976. About 2.3 is a just-noticeable difference; a simple,
// documented stand-in for a perceptual metric (not NVIDIA's FLIP: no spatial filtering).
double deltaE76(const std::uint8_t* a, const std::uint8_t* b);

// |actual - expected| x `gain` per channel, for diff images written on failure.
ImageRGBA8 diffImage(const ImageRGBA8& actual, const ImageRGBA8& expected, int gain = 8);

} // namespace speculum::raytrace
