#pragma once
// Move-only owners of GL object names: each deletes its object exactly once, when it is
// destroyed or assigned over, so no pass or early return can leak or double-free a name.
// Private to the renderer. Like every GL call, creating, resetting or destroying a handle needs
// the context that made the object current on the calling thread; a handle must not outlive
// its context (destroy renderers before the GlContext).

#include <epoxy/gl.h>

#include <utility>

namespace speculum::node::gl {

// `Deleter::destroy(GLuint)` frees one non-zero name. Handles of different object kinds are
// different types, so a texture can never be passed where a buffer is meant.
template <typename Deleter> class Handle {
public:
    Handle() = default;
    // Takes ownership of `name` (0 = empty).
    explicit Handle(GLuint name) : mName(name) {}
    ~Handle() { reset(); }

    Handle(const Handle&) = delete;
    Handle& operator=(const Handle&) = delete;
    Handle(Handle&& other) noexcept : mName(std::exchange(other.mName, 0)) {}
    Handle& operator=(Handle&& other) noexcept {
        if (this != &other) {
            reset(std::exchange(other.mName, 0));
        }
        return *this;
    }

    GLuint get() const { return mName; }
    explicit operator bool() const { return mName != 0; }
    // Deletes the object held now (if any) and holds `name` instead.
    void reset(GLuint name = 0) {
        const GLuint old = std::exchange(mName, name);
        if (old != 0) {
            Deleter::destroy(old);
        }
    }
    // Gives up ownership without deleting: the caller now owns the name.
    [[nodiscard]] GLuint release() { return std::exchange(mName, 0); }

private:
    GLuint mName = 0;
};

struct TextureDeleter {
    static void destroy(GLuint n) { glDeleteTextures(1, &n); }
};
struct BufferDeleter {
    static void destroy(GLuint n) { glDeleteBuffers(1, &n); }
};
struct VertexArrayDeleter {
    static void destroy(GLuint n) { glDeleteVertexArrays(1, &n); }
};
struct FramebufferDeleter {
    static void destroy(GLuint n) { glDeleteFramebuffers(1, &n); }
};
struct RenderbufferDeleter {
    static void destroy(GLuint n) { glDeleteRenderbuffers(1, &n); }
};
struct SamplerDeleter {
    static void destroy(GLuint n) { glDeleteSamplers(1, &n); }
};
struct QueryDeleter {
    static void destroy(GLuint n) { glDeleteQueries(1, &n); }
};
struct ProgramDeleter {
    static void destroy(GLuint n) { glDeleteProgram(n); }
};
struct ShaderDeleter {
    static void destroy(GLuint n) { glDeleteShader(n); }
};

using Texture = Handle<TextureDeleter>;
using Buffer = Handle<BufferDeleter>;
using VertexArray = Handle<VertexArrayDeleter>;
using Framebuffer = Handle<FramebufferDeleter>;
using Renderbuffer = Handle<RenderbufferDeleter>;
using Sampler = Handle<SamplerDeleter>;
using Query = Handle<QueryDeleter>;
using Program = Handle<ProgramDeleter>;
using Shader = Handle<ShaderDeleter>;

// Direct-state-access creation: the object exists (and is of its kind) as soon as it is made,
// so glIs* is true before any bind.
inline Texture createTexture(GLenum target) {
    GLuint n = 0;
    glCreateTextures(target, 1, &n);
    return Texture(n);
}
inline Buffer createBuffer() {
    GLuint n = 0;
    glCreateBuffers(1, &n);
    return Buffer(n);
}
inline VertexArray createVertexArray() {
    GLuint n = 0;
    glCreateVertexArrays(1, &n);
    return VertexArray(n);
}
inline Framebuffer createFramebuffer() {
    GLuint n = 0;
    glCreateFramebuffers(1, &n);
    return Framebuffer(n);
}
inline Renderbuffer createRenderbuffer() {
    GLuint n = 0;
    glCreateRenderbuffers(1, &n);
    return Renderbuffer(n);
}
inline Sampler createSampler() {
    GLuint n = 0;
    glCreateSamplers(1, &n);
    return Sampler(n);
}
inline Query createQuery(GLenum target) {
    GLuint n = 0;
    glCreateQueries(target, 1, &n);
    return Query(n);
}
inline Program createProgram() {
    return Program(glCreateProgram());
}
inline Shader createShader(GLenum stage) {
    return Shader(glCreateShader(stage));
}
// A name for glTextureView, which wants one that was generated but never bound (so not from
// glCreateTextures, which already gives it a target).
inline Texture genTexture() {
    GLuint n = 0;
    glGenTextures(1, &n);
    return Texture(n);
}

} // namespace speculum::node::gl
