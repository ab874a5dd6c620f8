// epoxy first (see gl_context.cpp).
#include <epoxy/gl.h>

#include "speculum/node/renderer.h"

#include "speculum/common/check.h"
#include "speculum/common/mesh.h"
#include "speculum/shaders/shaders.h"

#include "env_map.h"

#include <spdlog/spdlog.h>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <numbers>

namespace speculum::node {

namespace {

using Clock = std::chrono::steady_clock;

std::uint64_t microsSince(Clock::time_point start) {
    return static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start).count());
}

// std140 image of the `Frame` block in shaders/glsl/frame.glsl.
struct FrameBlock {
    glm::mat4 invViewProjRot;
    glm::vec4 zenith;
    glm::vec4 horizon;
    glm::vec4 ground;
    glm::vec4 sunDirection;
    glm::vec4 sunColor;
    glm::vec4 probe;
    glm::vec4 pixel;
};
static_assert(sizeof(FrameBlock) == 64 + 7 * 16, "FrameBlock must match std140 Frame");

// Explicit uniform locations of mesh.vert / mesh.frag.
enum MeshUniform : GLint {
    kUniformMvp = 0,
    kUniformModelRelative = 1,
    kUniformNormalMatrix = 2,
    kUniformCheckerOffset = 3,
    kUniformMaterialType = 4,
    kUniformColor = 5,
    kUniformColor2 = 6,
    kUniformCheckerScale = 7,
    kUniformHasTexture = 8,
    kUniformMode = 9,
    kUniformMirrorSlot = 10,
    kUniformEnvCost = 11,
};
constexpr GLint kSkyUniformLinear = 0;
constexpr GLint kSkyUniformEnvCost = 1;
constexpr GLuint kEnvUnit = 3;
constexpr GLuint kFrameBinding = 0;
constexpr GLuint kProbeUnit = 1;
constexpr GLuint kDiffuseUnit = 2;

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

Expected<GLuint> compileShader(GLenum stage, std::string_view name) {
    std::string_view source = shaders::shaderSource(name);
    GLuint shader = glCreateShader(stage);
    const GLchar* text = source.data();
    auto length = static_cast<GLint>(source.size());
    glShaderSource(shader, 1, &text, &length);
    glCompileShader(shader);
    GLint ok = GL_FALSE;
    glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        std::string log = shaderLog(shader);
        glDeleteShader(shader);
        return makeError("Renderer::create: compiling " + std::string(name) + " failed:\n" + log);
    }
    return shader;
}

Expected<GLuint> linkProgram(std::string_view vertName, std::string_view fragName) {
    auto vert = compileShader(GL_VERTEX_SHADER, vertName);
    if (!vert) {
        return vert.error();
    }
    auto frag = compileShader(GL_FRAGMENT_SHADER, fragName);
    if (!frag) {
        glDeleteShader(*vert);
        return frag.error();
    }
    GLuint program = glCreateProgram();
    glAttachShader(program, *vert);
    glAttachShader(program, *frag);
    glLinkProgram(program);
    glDeleteShader(*vert);
    glDeleteShader(*frag);
    GLint ok = GL_FALSE;
    glGetProgramiv(program, GL_LINK_STATUS, &ok);
    if (!ok) {
        std::string log = programLog(program);
        glDeleteProgram(program);
        return makeError("Renderer::create: linking " + std::string(vertName) + " + " +
                         std::string(fragName) + " failed:\n" + log);
    }
    return program;
}

// Positive remainder: the checker's phase for an object origin anywhere, even at -1e5.
double positiveMod(double x, double period) {
    double r = std::fmod(x, period);
    return r < 0.0 ? r + period : r;
}

struct GpuMesh {
    GLuint vao = 0;
    GLuint vbo = 0;
    GLuint ibo = 0;
    GLsizei indexCount = 0;
};

struct GpuMaterial {
    MaterialType type = MaterialType::Diffuse;
    glm::vec3 color{0.8f};
    glm::vec3 color2{0.2f};
    float checkerScale = 1.0f;
    GLuint texture = 0;
};

struct GpuObject {
    std::string name;
    GpuMesh mesh;
    std::size_t material = 0;
    glm::dmat4 model{1.0};
    glm::dvec3 boundsCenter{0.0}; // object space
    double boundsRadius = 0.0;    // object space
    int mirrorSlot = 0;           // 1-based index of its environment map; 0: none
};

// Which objects a draw includes and how it shades them.
enum class DrawFilter { All, Mirrors, NonMirrors };

struct DrawOptions {
    int mode = 0;                                       // mesh.frag uMode
    std::size_t exclude = static_cast<std::size_t>(-1); // the mirror whose map is being made
    const std::vector<EnvProbe*>* probes = nullptr;     // bound for mirrors in mode 0
    GLuint program = 0;                                 // another fragment stage over mesh.vert
    std::size_t only = static_cast<std::size_t>(-1);    // draw just this object
    DrawFilter filter = DrawFilter::All;
};

void releaseMesh(GpuMesh& m) {
    if (m.vao) {
        glDeleteVertexArrays(1, &m.vao);
    }
    if (m.vbo) {
        glDeleteBuffers(1, &m.vbo);
    }
    if (m.ibo) {
        glDeleteBuffers(1, &m.ibo);
    }
    m = GpuMesh{};
}

GpuMesh uploadMesh(const Mesh& mesh) {
    GpuMesh g;
    g.indexCount = static_cast<GLsizei>(mesh.indices.size());
    if (mesh.vertices.empty() || mesh.indices.empty()) {
        return g; // nothing to draw; render() skips it
    }
    glCreateBuffers(1, &g.vbo);
    glNamedBufferStorage(g.vbo, static_cast<GLsizeiptr>(mesh.vertices.size() * sizeof(Vertex)),
                         mesh.vertices.data(), 0);
    glCreateBuffers(1, &g.ibo);
    glNamedBufferStorage(g.ibo,
                         static_cast<GLsizeiptr>(mesh.indices.size() * sizeof(std::uint32_t)),
                         mesh.indices.data(), 0);
    glCreateVertexArrays(1, &g.vao);
    glVertexArrayVertexBuffer(g.vao, 0, g.vbo, 0, sizeof(Vertex));
    glVertexArrayElementBuffer(g.vao, g.ibo);
    const GLuint offsets[3] = {offsetof(Vertex, position), offsetof(Vertex, normal),
                               offsetof(Vertex, uv)};
    const GLint sizes[3] = {3, 3, 2};
    for (GLuint a = 0; a < 3; ++a) {
        glEnableVertexArrayAttrib(g.vao, a);
        glVertexArrayAttribFormat(g.vao, a, sizes[a], GL_FLOAT, GL_FALSE, offsets[a]);
        glVertexArrayAttribBinding(g.vao, a, 0);
    }
    return g;
}

// sRGB-encoded 8-bit texture, rows flipped so GL's t = 0 is the image's bottom row (OBJ UVs).
GLuint uploadDiffuseTexture(const ImageRGBA8& image) {
    GLuint tex = 0;
    glCreateTextures(GL_TEXTURE_2D, 1, &tex);
    int levels = 1;
    for (int s = std::max(image.width, image.height); s > 1; s /= 2) {
        ++levels;
    }
    glTextureStorage2D(tex, levels, GL_SRGB8_ALPHA8, image.width, image.height);
    std::vector<std::uint8_t> flipped(image.pixels.size());
    const std::size_t row = static_cast<std::size_t>(image.width) * 4;
    for (int y = 0; y < image.height; ++y) {
        std::memcpy(&flipped[static_cast<std::size_t>(y) * row],
                    &image.pixels[static_cast<std::size_t>(image.height - 1 - y) * row], row);
    }
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage2D(tex, 0, 0, 0, image.width, image.height, GL_RGBA, GL_UNSIGNED_BYTE,
                        flipped.data());
    glGenerateTextureMipmap(tex);
    glTextureParameteri(tex, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    glTextureParameteri(tex, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTextureParameteri(tex, GL_TEXTURE_WRAP_S, GL_REPEAT);
    glTextureParameteri(tex, GL_TEXTURE_WRAP_T, GL_REPEAT);
    return tex;
}

// Linear float lat-long probe, row 0 = zenith. No mipmaps: the lookup uses LOD 0 anyway.
GLuint uploadProbe(const ImageRGBF& image) {
    GLuint tex = 0;
    glCreateTextures(GL_TEXTURE_2D, 1, &tex);
    glTextureStorage2D(tex, 1, GL_RGB32F, image.width, image.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage2D(tex, 0, 0, 0, image.width, image.height, GL_RGB, GL_FLOAT,
                        image.pixels.data());
    glTextureParameteri(tex, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTextureParameteri(tex, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTextureParameteri(tex, GL_TEXTURE_WRAP_S, GL_REPEAT);        // longitude wraps
    glTextureParameteri(tex, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE); // poles do not
    return tex;
}

} // namespace

struct Renderer::Impl {
    Sky sky;
    RenderSettings settings;
    std::vector<GpuMaterial> materials;
    std::vector<GpuObject> objects;
    std::vector<std::unique_ptr<EnvProbe>> probes; // one per mirror object
    std::vector<EnvProbe*> probeBySlot;            // index slot - 1
    EnvPrograms envPrograms;
    // Warp stage: table, program, output framebuffer (projector resolution).
    GLuint warpProgram = 0;
    GLuint warpLut = 0;
    GLuint warpFbo = 0;
    GLuint warpColor = 0;
    GLuint linearSampler = 0;
    int warpWidth = 0;
    int warpHeight = 0;
    bool warpRendered = false;

    GLuint skyProgram = 0;
    GLuint meshProgram = 0;
    GLuint emptyVao = 0; // the sky's full-screen triangle comes from gl_VertexID
    GLuint frameUbo = 0;
    GLuint probeTexture = 0;
    GLuint blackTexture = 0; // bound to unused samplers so no unit is ever incomplete

    GLuint fbo = 0;
    GLuint colorTexture = 0;
    GLuint depthStencil = 0;
    int fbWidth = 0;
    int fbHeight = 0;
    bool rendered = false;

    ~Impl() {
        for (auto& o : objects) {
            releaseMesh(o.mesh);
        }
        for (auto& m : materials) {
            if (m.texture) {
                glDeleteTextures(1, &m.texture);
            }
        }
        probes.clear();
        releaseFramebuffer();
        releaseWarp();
        glDeleteProgram(warpProgram);
        glDeleteSamplers(1, &linearSampler);
        glDeleteProgram(envPrograms.mark);
        glDeleteProgram(envPrograms.stencil);
        GLuint textures[2] = {probeTexture, blackTexture};
        glDeleteTextures(2, textures);
        glDeleteBuffers(1, &frameUbo);
        glDeleteVertexArrays(1, &emptyVao);
        glDeleteProgram(skyProgram);
        glDeleteProgram(meshProgram);
    }

    void releaseWarp() {
        if (warpFbo) {
            glDeleteFramebuffers(1, &warpFbo);
            glDeleteTextures(1, &warpColor);
            glDeleteTextures(1, &warpLut);
        }
        warpFbo = warpColor = warpLut = 0;
        warpWidth = warpHeight = 0;
        warpRendered = false;
    }

    ImageRGBA8 readPixels(GLuint framebuffer, int w, int h) {
        ImageRGBA8 image;
        image.width = w;
        image.height = h;
        const std::size_t row = static_cast<std::size_t>(w) * 4;
        std::vector<std::uint8_t> bottomUp(row * static_cast<std::size_t>(h));
        glBindFramebuffer(GL_READ_FRAMEBUFFER, framebuffer);
        glReadBuffer(GL_COLOR_ATTACHMENT0);
        glPixelStorei(GL_PACK_ALIGNMENT, 1);
        glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, bottomUp.data());
        image.pixels.resize(bottomUp.size());
        // GL's row 0 is the bottom; images here go top to bottom.
        for (int y = 0; y < h; ++y) {
            std::memcpy(&image.pixels[static_cast<std::size_t>(y) * row],
                        &bottomUp[static_cast<std::size_t>(h - 1 - y) * row], row);
        }
        return image;
    }

    void releaseFramebuffer() {
        if (fbo) {
            glDeleteFramebuffers(1, &fbo);
            glDeleteTextures(1, &colorTexture);
            glDeleteRenderbuffers(1, &depthStencil);
        }
        fbo = colorTexture = depthStencil = 0;
        fbWidth = fbHeight = 0;
    }

    void ensureFramebuffer(int width, int height) {
        if (fbo && width == fbWidth && height == fbHeight) {
            return;
        }
        releaseFramebuffer();
        glCreateTextures(GL_TEXTURE_2D, 1, &colorTexture);
        // Plain RGBA8 (not SRGB8): the shader writes sRGB-encoded values itself.
        glTextureStorage2D(colorTexture, 1, GL_RGBA8, width, height);
        glTextureParameteri(colorTexture, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
        glTextureParameteri(colorTexture, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
        glCreateRenderbuffers(1, &depthStencil);
        // Stencil kept: the region method marks reflected cube-map texels with it.
        glNamedRenderbufferStorage(depthStencil, GL_DEPTH24_STENCIL8, width, height);
        glCreateFramebuffers(1, &fbo);
        glNamedFramebufferTexture(fbo, GL_COLOR_ATTACHMENT0, colorTexture, 0);
        glNamedFramebufferRenderbuffer(fbo, GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER,
                                       depthStencil);
        GLenum status = glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER);
        SPECULUM_CHECK(status == GL_FRAMEBUFFER_COMPLETE)
            << "Renderer::render: framebuffer " << width << "x" << height
            << " incomplete, status 0x" << std::hex << status;
        fbWidth = width;
        fbHeight = height;
    }

    void updateFrame(const Frustum& frustum, int height) {
        FrameBlock f{};
        f.invViewProjRot = glm::mat4(glm::inverse(frustum.projection * frustum.viewRotation));
        f.zenith = glm::vec4(sky.zenith, 0.0f);
        f.horizon = glm::vec4(sky.horizon, 0.0f);
        f.ground = glm::vec4(sky.ground, 0.0f);
        // Angular size of a pixel at the view centre: drives the checker filter and the sun's
        // antialiased rim. Tiles and the whole wall share it (same pixels per metre of screen).
        const double pixelAngle = (frustum.top - frustum.bottom) / frustum.nearPlane / height;
        const double radius = glm::radians(static_cast<double>(sky.sunSizeDeg)) * 0.5;
        glm::dvec3 sunDir = glm::dvec3(sky.sunDirection);
        sunDir = glm::length(sunDir) > 0.0 ? glm::normalize(sunDir) : glm::dvec3(0.0, 1.0, 0.0);
        f.sunDirection = glm::vec4(glm::vec3(sunDir), static_cast<float>(std::cos(radius)));
        f.sunColor =
            glm::vec4(sky.sunColor, static_cast<float>(std::cos(radius + 1.5 * pixelAngle)));
        f.probe = glm::vec4(sky.exposure, glm::radians(sky.rotationDeg),
                            probeTexture != 0 ? 1.0f : 0.0f, 0.0f);
        f.pixel = glm::vec4(static_cast<float>(pixelAngle), 0.0f, 0.0f, 0.0f);
        glNamedBufferSubData(frameUbo, 0, sizeof(FrameBlock), &f);
    }

    void drawSky(RenderStats& stats, bool linear);

    void drawObjects(const Frustum& frustum, RenderStats& stats, const DrawOptions& opt = {}) {
        // Another program shares only mesh.vert's uniforms (locations 0-3).
        const bool meshFragment = opt.program == 0;
        glUseProgram(meshFragment ? meshProgram : opt.program);
        if (meshFragment) {
            glUniform1i(kUniformMode, opt.mode);
            glUniform1i(kUniformEnvCost, settings.envShaderCost);
        }
        const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
        for (std::size_t i = 0; i < objects.size(); ++i) {
            const GpuObject& o = objects[i];
            if (o.mesh.indexCount == 0 || i == opt.exclude ||
                (opt.only != static_cast<std::size_t>(-1) && i != opt.only) ||
                (opt.filter == DrawFilter::Mirrors && o.mirrorSlot == 0) ||
                (opt.filter == DrawFilter::NonMirrors && o.mirrorSlot != 0)) {
                continue;
            }
            // The mirror's map is bound only where it exists and is wanted: in the region pass
            // the slot tags its pixels; inside another map the mirror shows the sky (one bounce).
            int slot = 0;
            if (o.mirrorSlot > 0 && opt.mode == 0 && opt.probes) {
                EnvProbe* p = (*opt.probes)[static_cast<std::size_t>(o.mirrorSlot - 1)];
                if (p && p->hasMap()) {
                    slot = o.mirrorSlot;
                    glBindTextureUnit(kEnvUnit, p->cubeTexture());
                }
            }
            // (set with the material uniforms below)
            // Eye subtracted in double before anything becomes float (large world coordinates).
            glm::dmat4 rel = o.model;
            rel[3] -= glm::dvec4(frustum.eyeWorld, 0.0);
            const glm::mat4 mvp(viewProjRot * rel);
            const glm::mat4 relF(rel);
            glm::dmat3 linear(o.model);
            // A singular model (zero scale) has no inverse; its normals are then meaningless
            // anyway and the shader falls back to the face normal.
            glm::dmat3 normalMatrix = std::abs(glm::determinant(linear)) > 1e-300
                                          ? glm::transpose(glm::inverse(linear))
                                          : linear;
            const glm::mat3 normalF(normalMatrix);
            const GpuMaterial& mat = materials[o.material];
            const double period = 2.0 / static_cast<double>(mat.checkerScale);
            const glm::vec3 checkerOffset(positiveMod(o.model[3].x, period),
                                          positiveMod(o.model[3].y, period),
                                          positiveMod(o.model[3].z, period));
            glUniformMatrix4fv(kUniformMvp, 1, GL_FALSE, glm::value_ptr(mvp));
            glUniformMatrix4fv(kUniformModelRelative, 1, GL_FALSE, glm::value_ptr(relF));
            glUniformMatrix3fv(kUniformNormalMatrix, 1, GL_FALSE, glm::value_ptr(normalF));
            glUniform3fv(kUniformCheckerOffset, 1, glm::value_ptr(checkerOffset));
            if (!meshFragment) {
                glBindVertexArray(o.mesh.vao);
                glDrawElements(GL_TRIANGLES, o.mesh.indexCount, GL_UNSIGNED_INT, nullptr);
                ++stats.drawCalls;
                stats.triangles += static_cast<std::uint64_t>(o.mesh.indexCount / 3);
                continue;
            }
            glUniform1i(kUniformMirrorSlot, slot);
            glUniform1i(kUniformMaterialType, static_cast<GLint>(mat.type));
            glUniform3fv(kUniformColor, 1, glm::value_ptr(mat.color));
            glUniform3fv(kUniformColor2, 1, glm::value_ptr(mat.color2));
            glUniform1f(kUniformCheckerScale, mat.checkerScale);
            glUniform1i(kUniformHasTexture, mat.texture != 0 ? 1 : 0);
            glBindTextureUnit(kDiffuseUnit, mat.texture != 0 ? mat.texture : blackTexture);
            glBindVertexArray(o.mesh.vao);
            glDrawElements(GL_TRIANGLES, o.mesh.indexCount, GL_UNSIGNED_INT, nullptr);
            ++stats.drawCalls;
            stats.triangles += static_cast<std::uint64_t>(o.mesh.indexCount / 3);
        }
        glBindVertexArray(0);
    }
};

void Renderer::Impl::drawSky(RenderStats& stats, bool linear) {
    // sky.vert puts the triangle at depth 1.0 exactly, equal to the cleared depth.
    glDepthFunc(GL_LEQUAL);
    glDepthMask(GL_FALSE);
    glUseProgram(skyProgram);
    glUniform1i(kSkyUniformLinear, linear ? 1 : 0);
    glUniform1i(kSkyUniformEnvCost, settings.envShaderCost);
    glBindVertexArray(emptyVao);
    glDrawArrays(GL_TRIANGLES, 0, 3);
    ++stats.drawCalls;
    stats.triangles += 1;
    glBindVertexArray(0);
    glDepthMask(GL_TRUE);
    glDepthFunc(GL_LESS);
}

static_assert(static_cast<int>(MaterialType::Diffuse) == 0 &&
                  static_cast<int>(MaterialType::Checker) == 1 &&
                  static_cast<int>(MaterialType::Mirror) == 2,
              "mesh.frag's uMaterialType codes");

Renderer::Renderer() : mImpl(std::make_unique<Impl>()) {}
Renderer::~Renderer() = default;

Expected<std::unique_ptr<Renderer>> Renderer::create(const Scene& scene,
                                                     const RenderSettings& settings) {
    std::unique_ptr<Renderer> r(new Renderer());
    Impl& d = *r->mImpl;
    d.sky = scene.sky;
    d.settings = settings;
    GLint maxCube = 0;
    glGetIntegerv(GL_MAX_CUBE_MAP_TEXTURE_SIZE, &maxCube);
    if (settings.envResolution < 1 || settings.envResolution > maxCube) {
        return makeError("Renderer::create: env_resolution " +
                         std::to_string(settings.envResolution) + " outside 1.." +
                         std::to_string(maxCube) + " (GL_MAX_CUBE_MAP_TEXTURE_SIZE)");
    }
    auto mark = linkProgram("mesh.vert", "region_mark.frag");
    if (!mark) {
        return mark.error();
    }
    d.envPrograms.mark = *mark;
    auto warp = linkProgram("fullscreen.vert", "warp.frag");
    if (!warp) {
        return warp.error();
    }
    d.warpProgram = *warp;
    glCreateSamplers(1, &d.linearSampler);
    glSamplerParameteri(d.linearSampler, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glSamplerParameteri(d.linearSampler, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glSamplerParameteri(d.linearSampler, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glSamplerParameteri(d.linearSampler, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    auto stencil = linkProgram("region_stencil.vert", "region_stencil.frag");
    if (!stencil) {
        return stencil.error();
    }
    d.envPrograms.stencil = *stencil;

    auto sky = linkProgram("sky.vert", "sky.frag");
    if (!sky) {
        return sky.error();
    }
    d.skyProgram = *sky;
    auto mesh = linkProgram("mesh.vert", "mesh.frag");
    if (!mesh) {
        return mesh.error();
    }
    d.meshProgram = *mesh;

    glCreateVertexArrays(1, &d.emptyVao);
    d.envPrograms.emptyVao = d.emptyVao;
    glCreateBuffers(1, &d.frameUbo);
    glNamedBufferStorage(d.frameUbo, sizeof(FrameBlock), nullptr, GL_DYNAMIC_STORAGE_BIT);
    glCreateTextures(GL_TEXTURE_2D, 1, &d.blackTexture);
    glTextureStorage2D(d.blackTexture, 1, GL_RGBA8, 1, 1);
    const std::uint8_t black[4] = {0, 0, 0, 255};
    glTextureSubImage2D(d.blackTexture, 0, 0, 0, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, black);

    if (scene.sky.type == SkyType::Probe) {
        auto probe = readImageRGBF(scene.sky.probe);
        if (!probe) {
            return makeError("Renderer::create: sky probe '" + scene.sky.probe.string() +
                             "': " + probe.error().message);
        }
        d.probeTexture = uploadProbe(*probe);
    }

    for (const Material& m : scene.materials) {
        GpuMaterial g;
        g.type = m.type;
        g.color = m.color;
        g.color2 = m.color2;
        SPECULUM_CHECK(m.checkerScale > 0.0f && std::isfinite(m.checkerScale))
            << "Renderer::create: material '" << m.name << "' checker scale " << m.checkerScale;
        g.checkerScale = m.checkerScale;
        if (!m.texture.empty()) {
            auto image = readImageRGBA8(m.texture);
            if (!image) {
                return makeError("Renderer::create: texture of material '" + m.name + "' ('" +
                                 m.texture.string() + "'): " + image.error().message);
            }
            g.texture = uploadDiffuseTexture(*image);
        }
        d.materials.push_back(g);
    }

    for (const SceneObject& obj : scene.objects) {
        std::size_t material = d.materials.size();
        for (std::size_t i = 0; i < scene.materials.size(); ++i) {
            if (scene.materials[i].name == obj.material) {
                material = i;
                break;
            }
        }
        if (material == d.materials.size()) {
            return makeError("Renderer::create: object '" + obj.name + "' uses unknown material '" +
                             obj.material + "'");
        }
        auto built = buildMesh(obj.mesh);
        if (!built) {
            return makeError("Renderer::create: object '" + obj.name +
                             "': " + built.error().message);
        }
        GpuObject g;
        g.name = obj.name;
        g.mesh = uploadMesh(*built);
        g.material = material;
        g.model = obj.modelAt(0.0);
        g.boundsCenter = 0.5 * (glm::dvec3(built->boundsMin) + glm::dvec3(built->boundsMax));
        for (const Vertex& v : built->vertices) {
            g.boundsRadius =
                std::max(g.boundsRadius, glm::length(glm::dvec3(v.position) - g.boundsCenter));
        }
        if (d.materials[material].type == MaterialType::Mirror) {
            g.mirrorSlot = static_cast<int>(d.probes.size()) + 1;
            d.probes.push_back(
                std::make_unique<EnvProbe>(d.objects.size(), g.mirrorSlot, obj.name, settings));
            d.probeBySlot.push_back(d.probes.back().get());
        }
        d.objects.push_back(std::move(g));
    }

    if (GLenum err = glGetError(); err != GL_NO_ERROR) {
        return makeError("Renderer::create: GL error 0x" + std::to_string(err) +
                         " while uploading the scene");
    }
    spdlog::debug("Renderer: {} objects, {} materials uploaded", d.objects.size(),
                  d.materials.size());
    return r;
}

std::size_t Renderer::objectCount() const {
    return mImpl->objects.size();
}

void Renderer::setModelMatrix(std::size_t index, const glm::dmat4& model) {
    SPECULUM_CHECK(index < mImpl->objects.size())
        << "Renderer::setModelMatrix: object " << index << " of " << mImpl->objects.size();
    mImpl->objects[index].model = model;
}

void Renderer::setMesh(std::size_t index, const Mesh& mesh) {
    SPECULUM_CHECK(index < mImpl->objects.size())
        << "Renderer::setMesh: object " << index << " of " << mImpl->objects.size();
    releaseMesh(mImpl->objects[index].mesh);
    mImpl->objects[index].mesh = uploadMesh(mesh);
}

namespace {

// FNV-1a over raw bytes: the update policy's keys. A change anywhere changes the key; equal
// inputs (a static scene) give equal keys, so nothing is redone.
struct KeyHasher {
    std::uint64_t h = 1469598103934665603ull;
    void add(const void* data, std::size_t n) {
        const auto* b = static_cast<const std::uint8_t*>(data);
        for (std::size_t i = 0; i < n; ++i) {
            h = (h ^ b[i]) * 1099511628211ull;
        }
    }
    void add(const glm::dmat4& m) { add(&m[0][0], sizeof(m)); }
};

// Bounding sphere against the six planes of a (camera-relative) clip transform.
bool sphereVisible(const glm::dmat4& viewProjRot, const glm::dvec3& centerRel, double radius) {
    const glm::dmat4 t = glm::transpose(viewProjRot);
    const glm::dvec4 planes[6] = {t[3] + t[0], t[3] - t[0], t[3] + t[1],
                                  t[3] - t[1], t[3] + t[2], t[3] - t[2]};
    for (const glm::dvec4& p : planes) {
        double len = glm::length(glm::dvec3(p));
        if (glm::dot(glm::dvec3(p), centerRel) + p.w < -radius * len) {
            return false;
        }
    }
    return true;
}

// Per-pass time: CPU wall time up to glFinish. On llvmpipe the timer queries cover only part of
// the rasterisation, this is exact; on a real GPU it serialises the passes, which is what a
// per-pass breakdown wants.
class PassClock {
public:
    explicit PassClock(std::string name) : mName(std::move(name)), mStart(Clock::now()) {}
    PassTiming finish() {
        glFinish();
        PassTiming p{mName};
        p.cpuMicros = microsSince(mStart);
        p.gpuMicros = std::max<std::uint64_t>(p.cpuMicros, 1);
        return p;
    }

private:
    std::string mName;
    Clock::time_point mStart;
};

PassTiming skipped(const std::string& name, const std::string& why) {
    PassTiming p{name};
    p.ran = false;
    p.note = why;
    return p;
}

} // namespace

RenderStats Renderer::render(const Frustum& frustum, int width, int height) {
    SPECULUM_CHECK(width > 0 && height > 0) << "Renderer::render: size " << width << "x" << height;
    Impl& d = *mImpl;
    const auto renderStart = Clock::now();
    RenderStats stats;
    d.ensureFramebuffer(width, height);

    glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
    glDisable(GL_SCISSOR_TEST);
    glDisable(GL_STENCIL_TEST);
    glDisable(GL_BLEND);
    glDisable(GL_CULL_FACE); // OBJs with inconsistent winding; the shader lights both sides
    glDisable(GL_FRAMEBUFFER_SRGB);
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glDepthMask(GL_TRUE);
    glStencilMask(0xFF);
    glBindBufferBase(GL_UNIFORM_BUFFER, kFrameBinding, d.frameUbo);
    glBindTextureUnit(kProbeUnit, d.probeTexture != 0 ? d.probeTexture : d.blackTexture);

    // Which mirrors this tile shows, and what changed since their region and map were made.
    const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
    KeyHasher everything;
    for (const GpuObject& o : d.objects) {
        everything.add(o.model);
    }
    KeyHasher viewKey = everything; // the region also depends on what occludes the mirror
    viewKey.add(frustum.projection);
    viewKey.add(frustum.view);
    std::vector<EnvProbe*> visible;
    std::vector<EnvProbe*> regionNeeded;
    for (const auto& probe : d.probes) {
        const GpuObject& o = d.objects[probe->object()];
        glm::dvec3 c = glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0)) - frustum.eyeWorld;
        double scale =
            std::max({glm::length(glm::dvec3(o.model[0])), glm::length(glm::dvec3(o.model[1])),
                      glm::length(glm::dvec3(o.model[2]))});
        if (o.mesh.indexCount == 0 || !sphereVisible(viewProjRot, c, o.boundsRadius * scale)) {
            continue;
        }
        visible.push_back(probe.get());
        if (probe->regionWanted(viewKey.h, d.settings.forceEnvUpdate)) {
            regionNeeded.push_back(probe.get());
        }
    }
    stats.env.resize(visible.size());

    auto bindMain = [&] {
        glBindFramebuffer(GL_FRAMEBUFFER, d.fbo);
        glViewport(0, 0, width, height);
        const GLenum mainBuffers[1] = {GL_COLOR_ATTACHMENT0};
        glNamedFramebufferDrawBuffers(d.fbo, 1, mainBuffers);
        glDisable(GL_SCISSOR_TEST);
        glDisable(GL_STENCIL_TEST);
        glBindBufferBase(GL_UNIFORM_BUFFER, kFrameBinding, d.frameUbo);
        d.updateFrame(frustum, height);
    };
    bindMain();
    glClearColor(0.0f, 0.0f, 0.0f, 1.0f);
    glClearDepth(1.0);
    glClearStencil(0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);

    // Opaque pass: everything but the mirrors, shaded; then the mirrors' depth only. The
    // depth buffer is then the tile's final visibility, which the region pass tests against.
    PassClock opaqueClock("opaque");
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_TRUE);
    DrawOptions nonMirrors;
    nonMirrors.filter = DrawFilter::NonMirrors;
    d.drawObjects(frustum, stats, nonMirrors);
    DrawOptions mirrorDepth;
    mirrorDepth.mode = 1;
    mirrorDepth.filter = DrawFilter::Mirrors;
    d.drawObjects(frustum, stats, mirrorDepth);
    stats.passes.push_back(opaqueClock.finish());

    // Region pass (paper steps 1-3): each visible mirror drawn again with depth test EQUAL and
    // early fragment tests, so exactly its front-most fragments mark the texels they reflect.
    // Only mirror pixels cost anything here: the depth came free with the opaque pass.
    if (visible.empty()) {
        stats.passes.push_back(
            skipped("region", d.probes.empty() ? "scene has no mirror" : "no mirror in this tile"));
    } else if (regionNeeded.empty()) {
        stats.passes.push_back(skipped("region", d.settings.region == RegionMode::Full
                                                     ? "region mode full: whole map"
                                                     : "view and objects unchanged"));
    } else {
        PassClock clock("region");
        const GLenum none[1] = {GL_NONE};
        glNamedFramebufferDrawBuffers(d.fbo, 1, none);
        glDepthFunc(GL_EQUAL);
        glDepthMask(GL_FALSE);
        for (EnvProbe* p : regionNeeded) {
            auto it = std::find(visible.begin(), visible.end(), p);
            p->beginMarking(d.envPrograms);
            DrawOptions mark;
            mark.program = d.envPrograms.mark;
            mark.only = p->object();
            d.drawObjects(frustum, stats, mark);
            p->endMarking(viewKey.h, stats.env[static_cast<std::size_t>(it - visible.begin())]);
        }
        glDepthMask(GL_TRUE);
        glDepthFunc(GL_LESS);
        stats.passes.push_back(clock.finish());
    }

    // Generation (step 4): only faces and texels in the region, only when something changed.
    bool anyGenerated = false;
    PassClock envClock("env");
    for (std::size_t i = 0; i < visible.size(); ++i) {
        EnvProbe* p = visible[i];
        const GpuObject& o = d.objects[p->object()];
        if (!p->mapWanted(everything.h, d.settings.forceEnvUpdate)) {
            continue;
        }
        const glm::dvec3 center = glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0));
        RenderStats envDraw;
        p->generate(
            d.envPrograms, center, frustum.nearPlane, frustum.farPlane, everything.h,
            [&](const Frustum& face) {
                d.updateFrame(face, d.settings.envResolution);
                glEnable(GL_DEPTH_TEST);
                glDepthFunc(GL_LESS);
                DrawOptions opt{2, p->object(), nullptr};
                d.drawObjects(face, envDraw, opt);
                d.drawSky(envDraw, true);
            },
            stats.env[i]);
        anyGenerated = true;
    }
    if (anyGenerated) {
        stats.passes.push_back(envClock.finish());
    } else {
        stats.passes.push_back(skipped(
            "env", visible.empty()
                       ? (d.probes.empty() ? "scene has no mirror" : "no mirror in this tile")
                       : "region and environment unchanged"));
    }
    for (std::size_t i = 0; i < visible.size(); ++i) {
        visible[i]->fillStats(stats.env[i]);
    }

    // Mirrors, shaded from their maps (step 5), where they won the depth test.
    bindMain();
    if (visible.empty()) {
        stats.passes.push_back(
            skipped("mirror", d.probes.empty() ? "scene has no mirror" : "no mirror in this tile"));
    } else {
        PassClock mirrorClock("mirror");
        glEnable(GL_DEPTH_TEST);
        glDepthFunc(GL_LEQUAL);
        glDepthMask(GL_FALSE);
        DrawOptions mirrors{0, static_cast<std::size_t>(-1), &d.probeBySlot};
        mirrors.filter = DrawFilter::Mirrors;
        d.drawObjects(frustum, stats, mirrors);
        glDepthMask(GL_TRUE);
        glDepthFunc(GL_LESS);
        stats.passes.push_back(mirrorClock.finish());
    }

    // The sky only where nothing was drawn (depth still at the clear value): early depth
    // testing skips the sky shader under objects.
    PassClock skyClock("sky");
    d.drawSky(stats, false);
    stats.passes.push_back(skyClock.finish());

    // Warp stage (PA99): projector pixels fetch from the tile through the table.
    if (d.warpFbo == 0) {
        stats.passes.push_back(skipped("warp", "identity: planar wall, ideal projector"));
    } else {
        PassClock warpClock("warp");
        glBindFramebuffer(GL_FRAMEBUFFER, d.warpFbo);
        glViewport(0, 0, d.warpWidth, d.warpHeight);
        glDisable(GL_DEPTH_TEST);
        glDisable(GL_STENCIL_TEST);
        glUseProgram(d.warpProgram);
        glBindTextureUnit(0, d.colorTexture);
        glBindSampler(0, d.linearSampler);
        glBindTextureUnit(1, d.warpLut);
        glBindVertexArray(d.emptyVao);
        glDrawArrays(GL_TRIANGLES, 0, 3);
        glBindVertexArray(0);
        glBindSampler(0, 0);
        glEnable(GL_DEPTH_TEST);
        d.warpRendered = true;
        stats.passes.push_back(warpClock.finish());
    }
    d.rendered = true;
    stats.totalCpuMicros = microsSince(renderStart);
    return stats;
}

const RenderSettings& Renderer::settings() const {
    return mImpl->settings;
}

ImageRGBA8 Renderer::readback() {
    Impl& d = *mImpl;
    SPECULUM_CHECK(d.rendered) << "Renderer::readback: nothing rendered yet";
    if (d.warpFbo && d.warpRendered) {
        return d.readPixels(d.warpFbo, d.warpWidth, d.warpHeight);
    }
    return d.readPixels(d.fbo, d.fbWidth, d.fbHeight);
}

ImageRGBA8 Renderer::readbackTile() {
    Impl& d = *mImpl;
    SPECULUM_CHECK(d.rendered) << "Renderer::readbackTile: nothing rendered yet";
    return d.readPixels(d.fbo, d.fbWidth, d.fbHeight);
}

void Renderer::setWarp(const display::WarpLut& lut) {
    Impl& d = *mImpl;
    SPECULUM_CHECK(lut.width > 0 && lut.height > 0 &&
                   lut.data.size() == static_cast<std::size_t>(lut.width) * lut.height * 3)
        << "Renderer::setWarp: table " << lut.width << "x" << lut.height << " with "
        << lut.data.size() << " values";
    d.releaseWarp();
    if (lut.isIdentity()) {
        return; // nothing to do: the pass is skipped
    }
    glCreateTextures(GL_TEXTURE_2D, 1, &d.warpLut);
    glTextureStorage2D(d.warpLut, 1, GL_RGB32F, lut.width, lut.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTextureSubImage2D(d.warpLut, 0, 0, 0, lut.width, lut.height, GL_RGB, GL_FLOAT,
                        lut.data.data());
    glTextureParameteri(d.warpLut, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTextureParameteri(d.warpLut, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glCreateTextures(GL_TEXTURE_2D, 1, &d.warpColor);
    glTextureStorage2D(d.warpColor, 1, GL_RGBA8, lut.width, lut.height);
    glCreateFramebuffers(1, &d.warpFbo);
    glNamedFramebufferTexture(d.warpFbo, GL_COLOR_ATTACHMENT0, d.warpColor, 0);
    d.warpWidth = lut.width;
    d.warpHeight = lut.height;
}

void Renderer::clearWarp() {
    mImpl->releaseWarp();
}

bool Renderer::warpActive() const {
    return mImpl->warpFbo != 0;
}

void Renderer::present(int windowWidth, int windowHeight) {
    Impl& d = *mImpl;
    if (!d.rendered) {
        return;
    }
    const bool warped = d.warpFbo && d.warpRendered;
    const int srcW = warped ? d.warpWidth : d.fbWidth;
    const int srcH = warped ? d.warpHeight : d.fbHeight;
    glBindFramebuffer(GL_READ_FRAMEBUFFER, warped ? d.warpFbo : d.fbo);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
    glDisable(GL_SCISSOR_TEST);
    glClearColor(0.0f, 0.0f, 0.0f, 1.0f);
    glClear(GL_COLOR_BUFFER_BIT);
    // 1:1, top-left aligned: the projector's pixel grid is the render's; never scale.
    const int w = std::min(windowWidth, srcW);
    const int h = std::min(windowHeight, srcH);
    glBlitFramebuffer(0, srcH - h, w, srcH, 0, windowHeight - h, w, windowHeight,
                      GL_COLOR_BUFFER_BIT, GL_NEAREST);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
}

} // namespace speculum::node
