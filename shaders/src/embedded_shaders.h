#pragma once
// The table the build generates from shaders/glsl/ (see cmake/EmbedShaders.cmake).

#include <cstddef>
#include <string_view>

namespace speculum::shaders::detail {

struct EmbeddedShader {
    std::string_view name;
    std::string_view source;
};

extern const EmbeddedShader kEmbeddedShaders[];
extern const std::size_t kEmbeddedShaderCount;

} // namespace speculum::shaders::detail
