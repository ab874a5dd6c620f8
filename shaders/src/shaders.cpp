#include "speculum/shaders/shaders.h"

#include "embedded_shaders.h"
#include "speculum/common/check.h"

#include <cctype>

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

std::string shaderVariant(std::string_view name, const std::vector<std::string>& defines) {
    const std::string_view source = shaderSource(name);
    SPECULUM_CHECK(source.starts_with("#version"))
        << "shaderVariant: '" << name << "' does not start with #version";
    // GLSL wants #version first; the defines go on the lines right after it.
    const std::size_t eol = source.find('\n');
    SPECULUM_CHECK(eol != std::string_view::npos) << "shaderVariant: '" << name << "' is one line";
    std::string out(source.substr(0, eol + 1));
    for (const std::string& d : defines) {
        const bool identifier = !d.empty() &&
                                (std::isalpha(static_cast<unsigned char>(d[0])) || d[0] == '_') &&
                                d.find('\n') == std::string::npos;
        SPECULUM_CHECK(identifier) << "shaderVariant: bad define '" << d << "' for " << name;
        out += "#define " + d + "\n";
    }
    out += source.substr(eol + 1);
    return out;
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
