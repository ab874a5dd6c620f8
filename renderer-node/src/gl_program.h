#pragma once
// Compiling and linking the embedded GLSL (shaders/glsl) into programs, optionally as a variant
// with #defines (shaders::shaderVariant). Private to the renderer; needs the GL context current.

#include "gl_handle.h"

#include "speculum/common/expected.h"

#include <string>
#include <string_view>
#include <vector>

namespace speculum::node {

struct ShaderStage {
    std::string_view name;            // embedded file, e.g. "mesh.frag"
    std::vector<std::string> defines; // the variant; empty: the file as it is
};

// Errors name `who` (the Class::method creating it), the stages, the defines and GL's log.
Expected<gl::Program> linkProgram(const std::string& who, const ShaderStage& vertex,
                                  const ShaderStage& fragment);

} // namespace speculum::node
