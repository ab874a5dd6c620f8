#pragma once
// The CPU port of the shaders' sky and display transform: shaders/glsl/sky.glsl (procedural sky
// and the lat-long probe lookup) and output.glsl (tone map, sRGB encode, magenta for non-finite
// colours). The one CPU copy, for the ray-traced reference and the tests; change it together
// with the shaders. Computed in double: the GPU's float agrees to within one 8-bit step outside
// the sun disk's antialiased rim (RendererGLTest measures it).

#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/scene.h"

#include <glm/glm.hpp>

#include <array>
#include <cstdint>
#include <memory>

namespace speculum::raytrace {

// GLSL's smoothstep.
double smoothstep(double edge0, double edge1, double x);

// sky.glsl's proceduralSky along `dir` (any length): linear radiance. `cosRadius` is the cosine
// of the sun disk's angular radius, `cosOuter` that of the radius plus the antialiasing band
// (the renderer widens it by 1.5 pixels: sunCosOuter).
glm::dvec3 proceduralSky(const Sky& sky, glm::dvec3 dir, double cosRadius, double cosOuter);
// cos(sun radius) and cos(radius + 1.5 pixelAngle), as the renderer's frame block has them.
double sunCosRadius(const Sky& sky);
double sunCosOuter(const Sky& sky, double pixelAngle);

// output.glsl's toneMap (identity below 0.8, exponential shoulder above), per channel.
double toneMap(double linear);
// output.glsl's displayColor: tone map, sRGB encode, 8-bit rounding (speculum/common/color.h's
// curve); NaN or infinite input gives magenta (255, 0, 255), as the shader writes.
std::array<std::uint8_t, 3> displayColor(const glm::dvec3& linear);
// One channel of displayColor for finite input.
int displayByte(double linear);

// The scene's sky as the renderer draws it: procedural, or the HDR probe (lat-long, row 0 =
// zenith, longitude 0 down -Z growing towards +X, sampled bilinearly with longitude repeating
// and latitude clamped, as the GL_LINEAR / REPEAT / CLAMP_TO_EDGE texture is).
class SkyModel {
public:
    // Loads the probe for a probe sky; errors name SkyModel::create and the file.
    static Expected<SkyModel> create(const Sky& sky);
    // Linear radiance along `dir` (any length); `cosOuter` as proceduralSky (unused by probes).
    glm::dvec3 radiance(glm::dvec3 dir, double cosOuter) const;
    const Sky& sky() const { return mSky; }

private:
    Sky mSky;
    double mCosRadius = 1.0;
    std::shared_ptr<const ImageRGBF> mProbe; // shared: copies of a model share one image
};

} // namespace speculum::raytrace
