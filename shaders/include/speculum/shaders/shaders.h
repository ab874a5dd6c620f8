#pragma once
// GLSL 4.50 core sources, embedded at build time from shaders/glsl/ (no run-time file lookups).
// Names are file names, e.g. "sky.frag". `#include "x.glsl"` lines are already expanded, so a
// source is complete and can go straight to glShaderSource.

#include <string_view>
#include <vector>

namespace speculum::shaders {

// Contract: `name` is one of shaderNames().
std::string_view shaderSource(std::string_view name);
bool hasShader(std::string_view name);
std::vector<std::string_view> shaderNames();

} // namespace speculum::shaders
