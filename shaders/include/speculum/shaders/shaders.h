#pragma once
// GLSL 4.50 core sources, embedded at build time from shaders/glsl/ (no run-time file lookups).
// Names are file names, e.g. "sky.frag". `#include "x.glsl"` lines are already expanded, so a
// source is complete and can go straight to glShaderSource.

#include <string>
#include <string_view>
#include <vector>

namespace speculum::shaders {

// Contract: `name` is one of shaderNames().
std::string_view shaderSource(std::string_view name);
// The source with `#define <d>` lines for each of `defines` right after its `#version` line:
// one program per variant, so a shader holds only the code its variant needs (an untaken
// uniform branch costs as much as a taken one on llvmpipe). Contract: `name` is one of
// shaderNames() and starts with a `#version` line; each define is a GLSL identifier,
// optionally followed by a space and a value.
std::string shaderVariant(std::string_view name, const std::vector<std::string>& defines);
std::vector<std::string_view> shaderNames();

} // namespace speculum::shaders
