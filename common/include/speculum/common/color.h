#pragma once
// sRGB <-> linear light: the one CPU definition (IEC 61966-2-1 piecewise curve) for the
// preview, the eye view, the simulator and the tests. The GPU's copy is
// shaders/glsl/output.glsl's encodeSrgb (and the driver's SRGB8 decode), which must agree
// with these to within one 8-bit step. 8-bit images are sRGB-encoded; linear values are 0..1.

#include "speculum/common/image.h"

#include <array>
#include <cstdint>

namespace speculum {

// Decode table: linear light in [0, 1] for every sRGB byte.
const std::array<float, 256>& srgb8ToLinearTable();
inline float linearFromSrgb8(std::uint8_t v) {
    return srgb8ToLinearTable()[v];
}
// Encode: clamps to [0, 1] (NaN gives 0: no light computed is black), rounds to nearest.
std::uint8_t srgb8FromLinear(double linear);

// Whole images, linear light scaled to 0..`white` (255 for the simulator's "one projector's full
// white", 1 for plain linear). Alpha is ignored on decode and 255 on encode.
ImageRGBF linearImageFromSrgb8(const ImageRGBA8& image, float white = 255.0f);
ImageRGBA8 srgb8ImageFromLinear(const ImageRGBF& image, float white = 255.0f);

} // namespace speculum
