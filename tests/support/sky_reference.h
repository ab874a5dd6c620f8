#pragma once
// CPU ports of shaders/glsl/sky.glsl (procedural branch) and output.glsl, and the direction
// through a pixel: the references GL tests compare the sky and mirrors against. Keep in step
// with the shaders.

#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"

#include <glm/glm.hpp>

namespace speculum::test {

// Linear radiance of the procedural sky along `dir`; the sun disk's antialiased rim runs from
// cosOuter (0) to cosRadius (full).
glm::dvec3 proceduralSky(const Sky& sky, glm::dvec3 dir, double cosRadius, double cosOuter);
// The display byte output.glsl writes for one linear channel (tone map, sRGB encode).
int displayByte(double linear);
// World direction through the centre of pixel (x, y), y counted from the top.
glm::dvec3 pixelDirection(const Frustum& f, int x, int y, int width, int height);

} // namespace speculum::test
