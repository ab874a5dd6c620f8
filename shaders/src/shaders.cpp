#include "speculum/shaders/shaders.h"

#include "embedded_shaders.h"
#include "speculum/common/check.h"

namespace speculum::shaders {

namespace {
const detail::EmbeddedShader* find(std::string_view name) {
    for (std::size_t i = 0; i < detail::kEmbeddedShaderCount; ++i) {
        if (detail::kEmbeddedShaders[i].name == name) {
            return &detail::kEmbeddedShaders[i];
        }
    }
    return nullptr;
}
} // namespace

std::string_view shaderSource(std::string_view name) {
    const auto* shader = find(name);
    SPECULUM_CHECK(shader != nullptr) << "shaderSource: no embedded shader named '" << name << "'";
    return shader->source;
}

bool hasShader(std::string_view name) {
    return find(name) != nullptr;
}

std::vector<std::string_view> shaderNames() {
    std::vector<std::string_view> names;
    names.reserve(detail::kEmbeddedShaderCount);
    for (std::size_t i = 0; i < detail::kEmbeddedShaderCount; ++i) {
        names.push_back(detail::kEmbeddedShaders[i].name);
    }
    return names;
}

} // namespace speculum::shaders
