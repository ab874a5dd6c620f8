// epoxy first (see gl_context.cpp).
#include <epoxy/gl.h>

#include "gl_program.h"

#include "speculum/shaders/shaders.h"

#include <algorithm>

namespace speculum::node {

namespace {

std::string shaderLog(GLuint shader) {
    GLint length = 0;
    glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
    std::string log(static_cast<std::size_t>(std::max(length, 1)), '\0');
    glGetShaderInfoLog(shader, length, nullptr, log.data());
    return log;
}

std::string programLog(GLuint program) {
    GLint length = 0;
    glGetProgramiv(program, GL_INFO_LOG_LENGTH, &length);
    std::string log(static_cast<std::size_t>(std::max(length, 1)), '\0');
    glGetProgramInfoLog(program, length, nullptr, log.data());
    return log;
}

std::string describe(const ShaderStage& stage) {
    std::string s(stage.name);
    for (std::size_t i = 0; i < stage.defines.size(); ++i) {
        s += (i == 0 ? " [" : ", ") + stage.defines[i];
    }
    return stage.defines.empty() ? s : s + "]";
}

Expected<gl::Shader> compileShader(const std::string& who, GLenum type, const ShaderStage& stage) {
    const std::string source = stage.defines.empty()
                                   ? std::string(shaders::shaderSource(stage.name))
                                   : shaders::shaderVariant(stage.name, stage.defines);
    gl::Shader shader = gl::createShader(type);
    const GLchar* text = source.data();
    auto length = static_cast<GLint>(source.size());
    glShaderSource(shader.get(), 1, &text, &length);
    glCompileShader(shader.get());
    GLint ok = GL_FALSE;
    glGetShaderiv(shader.get(), GL_COMPILE_STATUS, &ok);
    if (!ok) {
        return makeError(who + ": compiling " + describe(stage) + " failed:\n" +
                         shaderLog(shader.get()));
    }
    return shader;
}

} // namespace

Expected<gl::Program> linkProgram(const std::string& who, const ShaderStage& vertex,
                                  const ShaderStage& fragment) {
    auto vert = compileShader(who, GL_VERTEX_SHADER, vertex);
    if (!vert) {
        return vert.error();
    }
    auto frag = compileShader(who, GL_FRAGMENT_SHADER, fragment);
    if (!frag) {
        return frag.error();
    }
    gl::Program program = gl::createProgram();
    glAttachShader(program.get(), vert->get());
    glAttachShader(program.get(), frag->get());
    glLinkProgram(program.get());
    // The linked program keeps its code; the shader objects go when the handles do.
    glDetachShader(program.get(), vert->get());
    glDetachShader(program.get(), frag->get());
    GLint ok = GL_FALSE;
    glGetProgramiv(program.get(), GL_LINK_STATUS, &ok);
    if (!ok) {
        return makeError(who + ": linking " + describe(vertex) + " + " + describe(fragment) +
                         " failed:\n" + programLog(program.get()));
    }
    return program;
}

} // namespace speculum::node
