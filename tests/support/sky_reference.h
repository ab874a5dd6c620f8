#pragma once
// What GL tests compare the sky and mirrors against: the one CPU port of sky.glsl and
// output.glsl (speculum/raytrace/sky.h) and the direction through a pixel.

#include "speculum/common/frustum.h"
#include "speculum/raytrace/sky.h"

#include <glm/glm.hpp>

namespace speculum::test {

using raytrace::displayByte;
using raytrace::proceduralSky;
// World direction through the centre of pixel (x, y), y counted from the top.
glm::dvec3 pixelDirection(const Frustum& f, int x, int y, int width, int height);

} // namespace speculum::test
