// epoxy first (see gl_context.cpp).
#include <epoxy/gl.h>

#include "speculum/node/renderer.h"

#include "speculum/common/check.h"
#include "speculum/common/mesh.h"

#include "env_map.h"
#include "gl_handle.h"
#include "gl_program.h"

#include <spdlog/spdlog.h>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <optional>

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
    kUniformColor = 5,
    kUniformColor2 = 6,
    kUniformCheckerScale = 7,
    kUniformEnvCost = 11,
};
constexpr GLint kSkyUniformEnvCost = 1;
constexpr GLuint kEnvUnit = 3;
constexpr GLuint kFrameBinding = 0;
constexpr GLuint kProbeUnit = 1;
constexpr GLuint kDiffuseUnit = 2;
constexpr std::size_t kNone = static_cast<std::size_t>(-1);

// Positive remainder: the checker's phase for an object origin anywhere, even at -1e5.
double positiveMod(double x, double period) {
    double r = std::fmod(x, period);
    return r < 0.0 ? r + period : r;
}

struct GpuMesh {
    gl::VertexArray vao;
    gl::Buffer vbo;
    gl::Buffer ibo;
    GLsizei indexCount = 0;
};

struct GpuMaterial {
    MaterialType type = MaterialType::Diffuse;
    glm::vec3 color{0.8f};
    glm::vec3 color2{0.2f};
    float checkerScale = 1.0f;
    gl::Texture texture; // empty: untextured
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

// What a draw writes: the display colour (tiles), linear radiance (environment maps), depth
// only (the mirrors' depth before the region pass) or region marks (region_mark.frag).
enum class Shading { Display, Linear, DepthOnly, RegionMark };

// Which objects a draw includes.
enum class DrawFilter { All, Mirrors, NonMirrors };

struct DrawOptions {
    Shading shading = Shading::Display;
    DrawFilter filter = DrawFilter::All;
    std::size_t exclude = kNone; // the mirror whose map is being made
    std::size_t only = kNone;    // draw just this object
    // Mirrors sample their own map where it exists (the mirror pass); otherwise they show the
    // sky (mirrors inside another mirror's map: one bounce).
    bool envMaps = false;
};

// One mesh.frag program per combination a scene can draw (see mesh.frag's defines).
struct MeshVariant {
    MaterialType material = MaterialType::Diffuse;
    bool textured = false;
    bool envMap = false; // a mirror sampling its own map
    bool linear = false; // environment-map radiance
    std::size_t index() const {
        return ((static_cast<std::size_t>(material) * 2 + textured) * 2 + envMap) * 2 + linear;
    }
};
constexpr std::size_t kMeshVariantCount = 3 * 2 * 2 * 2;

std::vector<std::string> meshDefines(const MeshVariant& v, bool probeSky, bool envCost) {
    std::vector<std::string> d;
    switch (v.material) {
    case MaterialType::Diffuse:
        d.emplace_back("MATERIAL_DIFFUSE");
        break;
    case MaterialType::Checker:
        d.emplace_back("MATERIAL_CHECKER");
        break;
    case MaterialType::Mirror:
        d.emplace_back("MATERIAL_MIRROR");
        break;
    }
    if (v.textured) {
        d.emplace_back("HAS_TEXTURE");
    }
    if (v.envMap) {
        d.emplace_back("MIRROR_ENV_MAP");
    }
    if (v.linear) {
        d.emplace_back("OUTPUT_LINEAR");
        if (envCost) {
            d.emplace_back("ENV_COST");
        }
    }
    if (probeSky) {
        d.emplace_back("SKY_PROBE");
    }
    return d;
}

std::vector<std::string> skyDefines(bool linear, bool probeSky, bool envCost) {
    std::vector<std::string> d;
    if (linear) {
        d.emplace_back("OUTPUT_LINEAR");
        if (envCost) {
            d.emplace_back("ENV_COST");
        }
    }
    if (probeSky) {
        d.emplace_back("SKY_PROBE");
    }
    return d;
}

// A float as a GLSL literal that parses back to the same float (9 significant digits).
std::string glslFloat(float v) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.9g", static_cast<double>(v));
    std::string out(buf);
    if (out.find_first_of(".en") == std::string::npos) {
        out += ".0";
    }
    return out;
}

std::string glslVec3(const glm::vec3& v) {
    return "vec3(" + glslFloat(v.x) + ", " + glslFloat(v.y) + ", " + glslFloat(v.z) + ")";
}

GpuMesh uploadMesh(const Mesh& mesh) {
    GpuMesh g;
    g.indexCount = static_cast<GLsizei>(mesh.indices.size());
    if (mesh.vertices.empty() || mesh.indices.empty()) {
        return g; // nothing to draw; render() skips it
    }
    g.vbo = gl::createBuffer();
    glNamedBufferStorage(g.vbo.get(),
                         static_cast<GLsizeiptr>(mesh.vertices.size() * sizeof(Vertex)),
                         mesh.vertices.data(), 0);
    g.ibo = gl::createBuffer();
    glNamedBufferStorage(g.ibo.get(),
                         static_cast<GLsizeiptr>(mesh.indices.size() * sizeof(std::uint32_t)),
                         mesh.indices.data(), 0);
    g.vao = gl::createVertexArray();
    const GLuint vao = g.vao.get();
    glVertexArrayVertexBuffer(vao, 0, g.vbo.get(), 0, sizeof(Vertex));
    glVertexArrayElementBuffer(vao, g.ibo.get());
    const GLuint offsets[3] = {offsetof(Vertex, position), offsetof(Vertex, normal),
                               offsetof(Vertex, uv)};
    const GLint sizes[3] = {3, 3, 2};
    for (GLuint a = 0; a < 3; ++a) {
        glEnableVertexArrayAttrib(vao, a);
        glVertexArrayAttribFormat(vao, a, sizes[a], GL_FLOAT, GL_FALSE, offsets[a]);
        glVertexArrayAttribBinding(vao, a, 0);
    }
    return g;
}

// sRGB-encoded 8-bit texture, rows flipped so GL's t = 0 is the image's bottom row (OBJ UVs).
gl::Texture uploadDiffuseTexture(const ImageRGBA8& image) {
    gl::Texture tex = gl::createTexture(GL_TEXTURE_2D);
    int levels = 1;
    for (int s = std::max(image.width, image.height); s > 1; s /= 2) {
        ++levels;
    }
    glTextureStorage2D(tex.get(), levels, GL_SRGB8_ALPHA8, image.width, image.height);
    std::vector<std::uint8_t> flipped(image.pixels.size());
    const std::size_t row = static_cast<std::size_t>(image.width) * 4;
    for (int y = 0; y < image.height; ++y) {
        std::memcpy(&flipped[static_cast<std::size_t>(y) * row],
                    &image.pixels[static_cast<std::size_t>(image.height - 1 - y) * row], row);
    }
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage2D(tex.get(), 0, 0, 0, image.width, image.height, GL_RGBA, GL_UNSIGNED_BYTE,
                        flipped.data());
    glGenerateTextureMipmap(tex.get());
    glTextureParameteri(tex.get(), GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    glTextureParameteri(tex.get(), GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTextureParameteri(tex.get(), GL_TEXTURE_WRAP_S, GL_REPEAT);
    glTextureParameteri(tex.get(), GL_TEXTURE_WRAP_T, GL_REPEAT);
    return tex;
}

// Linear float lat-long probe, row 0 = zenith. No mipmaps: the lookup uses LOD 0 anyway.
gl::Texture uploadProbe(const ImageRGBF& image) {
    gl::Texture tex = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(tex.get(), 1, GL_RGB32F, image.width, image.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage2D(tex.get(), 0, 0, 0, image.width, image.height, GL_RGB, GL_FLOAT,
                        image.pixels.data());
    glTextureParameteri(tex.get(), GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTextureParameteri(tex.get(), GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTextureParameteri(tex.get(), GL_TEXTURE_WRAP_S, GL_REPEAT);        // longitude wraps
    glTextureParameteri(tex.get(), GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE); // poles do not
    return tex;
}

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

// Owns the render target of the tile: colour (RGBA8, sRGB-encoded by the shaders), an sRGB
// view of the same storage for the warp's linear-light filtering, depth + stencil.
struct TileTarget {
    gl::Framebuffer fbo;
    gl::Texture color;
    gl::Texture srgbView;
    gl::Renderbuffer depthStencil;
    int width = 0;
    int height = 0;
};

// The warp stage's table and output framebuffer (projector resolution).
struct WarpTarget {
    gl::Texture lut;
    gl::Texture color;
    gl::Framebuffer fbo;
    int width = 0;
    int height = 0;
    bool rendered = false;
};

} // namespace

struct Renderer::Impl {
    Sky sky;
    RenderSettings settings;
    std::vector<GpuMaterial> materials;
    std::vector<GpuObject> objects;
    std::vector<std::unique_ptr<EnvProbe>> probes; // one per mirror object
    std::vector<EnvProbe*> probeBySlot;            // index slot - 1

    // Programs: mesh.frag per variant the scene uses (empty where unused), the sky per output,
    // the mirrors' depth, the region passes' and the warp.
    std::array<gl::Program, kMeshVariantCount> meshPrograms;
    std::array<gl::Program, 2> skyPrograms; // [linear]
    gl::Program depthProgram;
    gl::Program markProgram;
    gl::Program stencilProgram;
    gl::Program warpProgram;
    EnvPrograms envPrograms; // names of markProgram / stencilProgram / emptyVao for EnvProbe

    gl::VertexArray emptyVao; // full-screen triangles come from gl_VertexID
    gl::Buffer frameUbo;
    gl::Texture probeTexture;
    gl::Texture blackTexture; // bound to unused samplers so no unit is ever incomplete
    gl::Sampler linearSampler;

    TileTarget tile;
    WarpTarget warp;
    bool rendered = false;
    // Set by Renderer::setEnvMapsSupplied (env_exchange.cpp): the maps are complete for this
    // frame, made outside render(); the region and env passes do not run, and say why.
    std::string envSupplied;

    // One frame's inputs and what the passes hand on to each other.
    struct FrameState {
        const Frustum& frustum;
        int width;
        int height;
        RenderStats& stats;
        std::uint64_t envKey = 0;       // every object's transform: what a map depends on
        std::uint64_t regionKey = 0;    // plus the view: what a region depends on
        std::vector<EnvProbe*> visible; // mirrors whose bounds reach into the view
        std::vector<EnvProbe*> regionNeeded;
        std::size_t indexOf(const EnvProbe* p) const {
            return static_cast<std::size_t>(std::find(visible.begin(), visible.end(), p) -
                                            visible.begin());
        }
    };

    // A named step of render(): `skipReason` says why it does not run this frame (empty: it
    // runs). `timedAs` folds a step into the previous pass's timing: the stats (the master's
    // table, the tests) know six passes, and the mirrors' depth is part of "opaque".
    struct Pass {
        const char* name;
        const char* timedAs; // nullptr: a stats entry of its own
        std::string (Impl::*skipReason)(const FrameState&) const;
        void (Impl::*run)(FrameState&);
    };
    static const std::array<Pass, 7> kPasses;

    const gl::Program& meshProgram(const MeshVariant& v) const { return meshPrograms[v.index()]; }

    void releaseFramebuffer() { tile = TileTarget{}; }

    void ensureFramebuffer(int width, int height) {
        if (tile.fbo && width == tile.width && height == tile.height) {
            return;
        }
        releaseFramebuffer();
        tile.color = gl::createTexture(GL_TEXTURE_2D);
        // Plain RGBA8 (not SRGB8): the shader writes sRGB-encoded values itself.
        glTextureStorage2D(tile.color.get(), 1, GL_RGBA8, width, height);
        glTextureParameteri(tile.color.get(), GL_TEXTURE_MIN_FILTER, GL_NEAREST);
        glTextureParameteri(tile.color.get(), GL_TEXTURE_MAG_FILTER, GL_NEAREST);
        // The same bytes read as sRGB: the sampler decodes to linear before it filters.
        tile.srgbView = gl::genTexture();
        glTextureView(tile.srgbView.get(), GL_TEXTURE_2D, tile.color.get(), GL_SRGB8_ALPHA8, 0, 1,
                      0, 1);
        tile.depthStencil = gl::createRenderbuffer();
        // Stencil kept: the region method marks reflected cube-map texels with it.
        glNamedRenderbufferStorage(tile.depthStencil.get(), GL_DEPTH24_STENCIL8, width, height);
        tile.fbo = gl::createFramebuffer();
        glNamedFramebufferTexture(tile.fbo.get(), GL_COLOR_ATTACHMENT0, tile.color.get(), 0);
        glNamedFramebufferRenderbuffer(tile.fbo.get(), GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER,
                                       tile.depthStencil.get());
        GLenum status = glCheckNamedFramebufferStatus(tile.fbo.get(), GL_FRAMEBUFFER);
        SPECULUM_CHECK(status == GL_FRAMEBUFFER_COMPLETE)
            << "Renderer::render: framebuffer " << width << "x" << height
            << " incomplete, status 0x" << std::hex << status;
        tile.width = width;
        tile.height = height;
    }

    void releaseWarp() { warp = WarpTarget{}; }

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

    // The sun direction the frame block and the baked programs share: normalised in double.
    glm::vec3 sunDirection() const {
        glm::dvec3 sunDir = glm::dvec3(sky.sunDirection);
        sunDir = glm::length(sunDir) > 0.0 ? glm::normalize(sunDir) : glm::dvec3(0.0, 1.0, 0.0);
        return glm::vec3(sunDir);
    }
    float sunCosRadius() const {
        return static_cast<float>(
            std::cos(glm::radians(static_cast<double>(sky.sunSizeDeg)) * 0.5));
    }
    // The scene constants frame.glsl takes as literals instead of block reads.
    std::vector<std::string> skyConstantDefines() const {
        return {
            "SKY_ZENITH " + glslVec3(sky.zenith),  "SKY_HORIZON " + glslVec3(sky.horizon),
            "SKY_GROUND " + glslVec3(sky.ground),  "SUN_DIRECTION " + glslVec3(sunDirection()),
            "SUN_COLOR " + glslVec3(sky.sunColor), "SUN_COS_RADIUS " + glslFloat(sunCosRadius())};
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
        f.sunDirection = glm::vec4(sunDirection(), sunCosRadius());
        f.sunColor =
            glm::vec4(sky.sunColor, static_cast<float>(std::cos(radius + 1.5 * pixelAngle)));
        f.probe = glm::vec4(sky.exposure, glm::radians(sky.rotationDeg), probeTexture ? 1.0f : 0.0f,
                            0.0f);
        f.pixel = glm::vec4(static_cast<float>(pixelAngle), 0.0f, 0.0f, 0.0f);
        glNamedBufferSubData(frameUbo.get(), 0, sizeof(FrameBlock), &f);
    }

    // The tile's framebuffer with this frame's uniforms: the environment pass renders
    // elsewhere with the faces' frusta in between.
    void bindTile(const FrameState& frame) {
        glBindFramebuffer(GL_FRAMEBUFFER, tile.fbo.get());
        glViewport(0, 0, frame.width, frame.height);
        const GLenum mainBuffers[1] = {GL_COLOR_ATTACHMENT0};
        glNamedFramebufferDrawBuffers(tile.fbo.get(), 1, mainBuffers);
        glDisable(GL_SCISSOR_TEST);
        glDisable(GL_STENCIL_TEST);
        glBindBufferBase(GL_UNIFORM_BUFFER, kFrameBinding, frameUbo.get());
        updateFrame(frame.frustum, frame.height);
    }

    Expected<void> compilePrograms(const Scene& scene);
    FrameState beginFrame(const Frustum& frustum, int width, int height, RenderStats& stats);
    void drawObjects(const Frustum& frustum, RenderStats& stats, const DrawOptions& opt);
    void drawSky(RenderStats& stats, bool linear);

    // The passes, in kPasses order, each with its run condition.
    std::string always(const FrameState&) const { return {}; }
    std::string noMirrorHere(const FrameState& frame) const {
        if (frame.visible.empty()) {
            return probes.empty() ? "scene has no mirror" : "no mirror in this tile";
        }
        return {};
    }
    std::string noMirrorInScene(const FrameState&) const {
        return probes.empty() ? "scene has no mirror" : "";
    }
    std::string regionSkipReason(const FrameState& frame) const;
    std::string envSkipReason(const FrameState& frame) const;
    std::string warpSkipReason(const FrameState&) const {
        return warp.fbo ? "" : "identity: planar wall, ideal projector";
    }
    void runOpaque(FrameState& frame);
    void runMirrorDepth(FrameState& frame);
    void runRegion(FrameState& frame);
    void runEnv(FrameState& frame);
    void runMirror(FrameState& frame);
    void runSky(FrameState& frame);
    void runWarp(FrameState& frame);
};

const std::array<Renderer::Impl::Pass, 7> Renderer::Impl::kPasses = {{
    {"opaque", nullptr, &Impl::always, &Impl::runOpaque},
    {"mirror depth", "opaque", &Impl::noMirrorInScene, &Impl::runMirrorDepth},
    {"region", nullptr, &Impl::regionSkipReason, &Impl::runRegion},
    {"env", nullptr, &Impl::envSkipReason, &Impl::runEnv},
    {"mirror", nullptr, &Impl::noMirrorHere, &Impl::runMirror},
    {"sky", nullptr, &Impl::always, &Impl::runSky},
    {"warp", nullptr, &Impl::warpSkipReason, &Impl::runWarp},
}};

void Renderer::Impl::drawObjects(const Frustum& frustum, RenderStats& stats,
                                 const DrawOptions& opt) {
    const bool shaded = opt.shading == Shading::Display || opt.shading == Shading::Linear;
    const bool envCost = opt.shading == Shading::Linear && settings.envShaderCost > 0;
    GLuint current = 0;
    auto use = [&](GLuint program) {
        if (program != current) {
            glUseProgram(program);
            current = program;
            if (envCost) {
                glUniform1i(kUniformEnvCost, settings.envShaderCost);
            }
        }
    };
    const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
    for (std::size_t i = 0; i < objects.size(); ++i) {
        const GpuObject& o = objects[i];
        if (o.mesh.indexCount == 0 || i == opt.exclude || (opt.only != kNone && i != opt.only) ||
            (opt.filter == DrawFilter::Mirrors && o.mirrorSlot == 0) ||
            (opt.filter == DrawFilter::NonMirrors && o.mirrorSlot != 0)) {
            continue;
        }
        const GpuMaterial& mat = materials[o.material];
        if (opt.shading == Shading::DepthOnly) {
            use(depthProgram.get());
        } else if (opt.shading == Shading::RegionMark) {
            // region_mark.frag shares only mesh.vert's uniforms (locations 0-3).
            use(markProgram.get());
        } else {
            MeshVariant v{mat.type, static_cast<bool>(mat.texture), false,
                          opt.shading == Shading::Linear};
            // The mirror's map is bound only where it exists and is wanted; inside another
            // map the mirror shows the sky (one bounce).
            if (o.mirrorSlot > 0 && opt.envMaps) {
                EnvProbe* p = probeBySlot[static_cast<std::size_t>(o.mirrorSlot - 1)];
                if (p && p->hasMap()) {
                    v.envMap = true;
                    glBindTextureUnit(kEnvUnit, p->cubeTexture());
                }
            }
            const gl::Program& program = meshProgram(v);
            SPECULUM_CHECK(program) << "Renderer::render: no program compiled for object '"
                                    << o.name << "' (variant " << v.index() << ")";
            use(program.get());
        }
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
        const double period = 2.0 / static_cast<double>(mat.checkerScale);
        const glm::vec3 checkerOffset(positiveMod(o.model[3].x, period),
                                      positiveMod(o.model[3].y, period),
                                      positiveMod(o.model[3].z, period));
        glUniformMatrix4fv(kUniformMvp, 1, GL_FALSE, glm::value_ptr(mvp));
        glUniformMatrix4fv(kUniformModelRelative, 1, GL_FALSE, glm::value_ptr(relF));
        glUniformMatrix3fv(kUniformNormalMatrix, 1, GL_FALSE, glm::value_ptr(normalF));
        glUniform3fv(kUniformCheckerOffset, 1, glm::value_ptr(checkerOffset));
        if (shaded) {
            glUniform3fv(kUniformColor, 1, glm::value_ptr(mat.color));
            glUniform3fv(kUniformColor2, 1, glm::value_ptr(mat.color2));
            glUniform1f(kUniformCheckerScale, mat.checkerScale);
            if (mat.texture) {
                glBindTextureUnit(kDiffuseUnit, mat.texture.get());
            }
        }
        glBindVertexArray(o.mesh.vao.get());
        glDrawElements(GL_TRIANGLES, o.mesh.indexCount, GL_UNSIGNED_INT, nullptr);
        ++stats.drawCalls;
        stats.triangles += static_cast<std::uint64_t>(o.mesh.indexCount / 3);
    }
    glBindVertexArray(0);
}

void Renderer::Impl::drawSky(RenderStats& stats, bool linear) {
    // sky.vert puts the triangle at depth 1.0 exactly, equal to the cleared depth.
    glDepthFunc(GL_LEQUAL);
    glDepthMask(GL_FALSE);
    glUseProgram(skyPrograms[linear ? 1 : 0].get());
    if (linear && settings.envShaderCost > 0) {
        glUniform1i(kSkyUniformEnvCost, settings.envShaderCost);
    }
    glBindVertexArray(emptyVao.get());
    glDrawArrays(GL_TRIANGLES, 0, 3);
    ++stats.drawCalls;
    stats.triangles += 1;
    glBindVertexArray(0);
    glDepthMask(GL_TRUE);
    glDepthFunc(GL_LESS);
}

// Only the variants the scene can draw: its materials' kinds in display colour, and, when it
// has mirrors, in linear radiance for the environment maps; mirrors also without their map
// (seen before it exists, or inside another mirror's map).
Expected<void> Renderer::Impl::compilePrograms(const Scene& scene) {
    const bool probeSky = scene.sky.type == SkyType::Probe;
    const bool envCost = settings.envShaderCost > 0;
    const std::string who = "Renderer::create";
    const bool anyMirror = !probes.empty();
    std::vector<MeshVariant> wanted;
    for (const GpuObject& o : objects) {
        const GpuMaterial& m = materials[o.material];
        const bool textured = static_cast<bool>(m.texture);
        wanted.push_back({m.type, textured, false, false});
        if (m.type == MaterialType::Mirror) {
            wanted.push_back({m.type, textured, true, false});
        }
        if (anyMirror) {
            wanted.push_back({m.type, textured, false, true});
        }
    }
    for (const MeshVariant& v : wanted) {
        if (meshPrograms[v.index()]) {
            continue;
        }
        std::vector<std::string> defines = meshDefines(v, probeSky, envCost);
        const std::vector<std::string> constants = skyConstantDefines();
        defines.insert(defines.end(), constants.begin(), constants.end());
        auto program = linkProgram(who, {"mesh.vert", {}}, {"mesh.frag", std::move(defines)});
        if (!program) {
            return program.error();
        }
        meshPrograms[v.index()] = std::move(program.value());
    }
    for (int linear = 0; linear < 2; ++linear) {
        if (linear == 1 && !anyMirror) {
            continue;
        }
        std::vector<std::string> defines = skyDefines(linear == 1, probeSky, envCost);
        const std::vector<std::string> constants = skyConstantDefines();
        defines.insert(defines.end(), constants.begin(), constants.end());
        auto program = linkProgram(who, {"sky.vert", {}}, {"sky.frag", std::move(defines)});
        if (!program) {
            return program.error();
        }
        skyPrograms[static_cast<std::size_t>(linear)] = std::move(program.value());
    }
    struct Fixed {
        gl::Program* target;
        const char* vert;
        const char* frag;
    };
    const Fixed fixed[] = {{&depthProgram, "mesh.vert", "depth_only.frag"},
                           {&markProgram, "mesh.vert", "region_mark.frag"},
                           {&stencilProgram, "region_stencil.vert", "region_stencil.frag"},
                           {&warpProgram, "fullscreen.vert", "warp.frag"}};
    for (const Fixed& f : fixed) {
        auto program = linkProgram(who, {f.vert, {}}, {f.frag, {}});
        if (!program) {
            return program.error();
        }
        *f.target = std::move(program.value());
    }
    envPrograms.mark = markProgram.get();
    envPrograms.stencil = stencilProgram.get();
    envPrograms.emptyVao = emptyVao.get();
    return {};
}

static_assert(static_cast<int>(MaterialType::Diffuse) == 0 &&
                  static_cast<int>(MaterialType::Checker) == 1 &&
                  static_cast<int>(MaterialType::Mirror) == 2,
              "MeshVariant::index counts three material kinds");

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
    d.linearSampler = gl::createSampler();
    glSamplerParameteri(d.linearSampler.get(), GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glSamplerParameteri(d.linearSampler.get(), GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glSamplerParameteri(d.linearSampler.get(), GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glSamplerParameteri(d.linearSampler.get(), GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);

    d.emptyVao = gl::createVertexArray();
    d.frameUbo = gl::createBuffer();
    glNamedBufferStorage(d.frameUbo.get(), sizeof(FrameBlock), nullptr, GL_DYNAMIC_STORAGE_BIT);
    d.blackTexture = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(d.blackTexture.get(), 1, GL_RGBA8, 1, 1);
    const std::uint8_t black[4] = {0, 0, 0, 255};
    glTextureSubImage2D(d.blackTexture.get(), 0, 0, 0, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, black);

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
        d.materials.push_back(std::move(g));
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

    if (auto compiled = d.compilePrograms(scene); !compiled) {
        return compiled.error();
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
    mImpl->objects[index].mesh = uploadMesh(mesh);
}

// Which mirrors this tile shows, and what changed since their region and map were made.
Renderer::Impl::FrameState Renderer::Impl::beginFrame(const Frustum& frustum, int width, int height,
                                                      RenderStats& stats) {
    FrameState frame{frustum, width, height, stats};
    const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
    KeyHasher everything;
    for (const GpuObject& o : objects) {
        everything.add(o.model);
    }
    KeyHasher viewKey = everything; // the region also depends on what occludes the mirror
    viewKey.add(frustum.projection);
    viewKey.add(frustum.view);
    frame.envKey = everything.h;
    frame.regionKey = viewKey.h;
    for (const auto& probe : probes) {
        const GpuObject& o = objects[probe->object()];
        glm::dvec3 c = glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0)) - frustum.eyeWorld;
        double scale =
            std::max({glm::length(glm::dvec3(o.model[0])), glm::length(glm::dvec3(o.model[1])),
                      glm::length(glm::dvec3(o.model[2]))});
        if (o.mesh.indexCount == 0 || !sphereVisible(viewProjRot, c, o.boundsRadius * scale)) {
            continue;
        }
        frame.visible.push_back(probe.get());
        if (probe->regionWanted(frame.regionKey, settings.forceEnvUpdate)) {
            frame.regionNeeded.push_back(probe.get());
        }
    }
    stats.env.resize(frame.visible.size());

    glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
    glDisable(GL_BLEND);
    glDisable(GL_CULL_FACE); // OBJs with inconsistent winding; the shader lights both sides
    glDisable(GL_FRAMEBUFFER_SRGB);
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glDepthMask(GL_TRUE);
    glStencilMask(0xFF);
    glBindTextureUnit(kProbeUnit, probeTexture ? probeTexture.get() : blackTexture.get());
    bindTile(frame);
    glClearColor(0.0f, 0.0f, 0.0f, 1.0f);
    glClearDepth(1.0);
    glClearStencil(0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);
    return frame;
}

// Everything but the mirrors, shaded. With the mirrors' depth (next) the depth buffer is the
// tile's final visibility, which the region pass tests against.
void Renderer::Impl::runOpaque(FrameState& frame) {
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_TRUE);
    DrawOptions nonMirrors;
    nonMirrors.filter = DrawFilter::NonMirrors;
    drawObjects(frame.frustum, frame.stats, nonMirrors);
}

// The mirrors' depth only; their colour comes in the mirror pass, which overwrites these
// pixels at equal depth.
void Renderer::Impl::runMirrorDepth(FrameState& frame) {
    glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
    DrawOptions mirrorDepth;
    mirrorDepth.shading = Shading::DepthOnly;
    mirrorDepth.filter = DrawFilter::Mirrors;
    drawObjects(frame.frustum, frame.stats, mirrorDepth);
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
}

std::string Renderer::Impl::regionSkipReason(const FrameState& frame) const {
    if (std::string why = noMirrorHere(frame); !why.empty()) {
        return why;
    }
    if (!envSupplied.empty()) {
        return envSupplied;
    }
    if (frame.regionNeeded.empty()) {
        return settings.region == RegionMode::Full ? "region mode full: whole map"
                                                   : "view and objects unchanged";
    }
    return {};
}

// Region pass (paper steps 1-3): each mirror whose region is out of date is drawn again with
// depth test EQUAL and early fragment tests, so exactly its front-most fragments mark the
// texels they reflect. Only mirror pixels cost anything here: the depth came with the opaque
// pass.
void Renderer::Impl::runRegion(FrameState& frame) {
    const GLenum none[1] = {GL_NONE};
    glNamedFramebufferDrawBuffers(tile.fbo.get(), 1, none);
    glDepthFunc(GL_EQUAL);
    glDepthMask(GL_FALSE);
    for (EnvProbe* p : frame.regionNeeded) {
        p->beginMarking(envPrograms);
        DrawOptions mark;
        mark.shading = Shading::RegionMark;
        mark.only = p->object();
        drawObjects(frame.frustum, frame.stats, mark);
        p->endMarking(frame.regionKey, frame.stats.env[frame.indexOf(p)]);
    }
    glDepthMask(GL_TRUE);
    glDepthFunc(GL_LESS);
    const GLenum color[1] = {GL_COLOR_ATTACHMENT0};
    glNamedFramebufferDrawBuffers(tile.fbo.get(), 1, color);
}

std::string Renderer::Impl::envSkipReason(const FrameState& frame) const {
    if (std::string why = noMirrorHere(frame); !why.empty()) {
        return why;
    }
    if (!envSupplied.empty()) {
        return envSupplied;
    }
    for (const EnvProbe* p : frame.visible) {
        if (p->mapWanted(frame.envKey, settings.forceEnvUpdate)) {
            return {};
        }
    }
    return "region and environment unchanged";
}

// Generation (step 4): only faces and texels in the region, only where something changed.
void Renderer::Impl::runEnv(FrameState& frame) {
    for (std::size_t i = 0; i < frame.visible.size(); ++i) {
        EnvProbe* p = frame.visible[i];
        if (!p->mapWanted(frame.envKey, settings.forceEnvUpdate)) {
            continue;
        }
        const GpuObject& o = objects[p->object()];
        const glm::dvec3 center = glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0));
        RenderStats envDraw;
        p->generate(
            envPrograms, center, frame.frustum.nearPlane, frame.frustum.farPlane, frame.envKey,
            [&](const Frustum& face) {
                updateFrame(face, settings.envResolution);
                glEnable(GL_DEPTH_TEST);
                glDepthFunc(GL_LESS);
                DrawOptions opt;
                opt.shading = Shading::Linear;
                opt.exclude = p->object();
                drawObjects(face, envDraw, opt);
                drawSky(envDraw, true);
            },
            frame.stats.env[i]);
    }
}

// Mirrors, shaded from their maps (step 5), where they won the depth test.
void Renderer::Impl::runMirror(FrameState& frame) {
    bindTile(frame);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LEQUAL);
    glDepthMask(GL_FALSE);
    DrawOptions mirrors;
    mirrors.filter = DrawFilter::Mirrors;
    mirrors.envMaps = true;
    drawObjects(frame.frustum, frame.stats, mirrors);
    glDepthMask(GL_TRUE);
    glDepthFunc(GL_LESS);
}

// The sky only where nothing was drawn (depth still at the clear value): early depth testing
// skips the sky shader under objects.
void Renderer::Impl::runSky(FrameState& frame) {
    bindTile(frame);
    glEnable(GL_DEPTH_TEST);
    drawSky(frame.stats, false);
}

// Warp stage (PA99): projector pixels fetch from the tile through the table.
void Renderer::Impl::runWarp(FrameState&) {
    glBindFramebuffer(GL_FRAMEBUFFER, warp.fbo.get());
    glViewport(0, 0, warp.width, warp.height);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_STENCIL_TEST);
    glUseProgram(warpProgram.get());
    glBindTextureUnit(0, tile.srgbView.get());
    glBindSampler(0, linearSampler.get());
    glBindTextureUnit(1, warp.lut.get());
    glBindVertexArray(emptyVao.get());
    glDrawArrays(GL_TRIANGLES, 0, 3);
    glBindVertexArray(0);
    glBindSampler(0, 0);
    glEnable(GL_DEPTH_TEST);
    warp.rendered = true;
}

RenderStats Renderer::render(const Frustum& frustum, int width, int height) {
    SPECULUM_CHECK(width > 0 && height > 0) << "Renderer::render: size " << width << "x" << height;
    Impl& d = *mImpl;
    const auto renderStart = Clock::now();
    RenderStats stats;
    d.ensureFramebuffer(width, height);
    Impl::FrameState frame = d.beginFrame(frustum, width, height, stats);

    // Each pass either runs (timed to glFinish, so the times are final) or says why not; a
    // folded step runs inside its parent's timing and reports nothing when skipped.
    std::optional<PassClock> open;
    auto close = [&] {
        if (open) {
            stats.passes.push_back(open->finish());
            open.reset();
        }
    };
    for (const Impl::Pass& pass : Impl::kPasses) {
        const std::string why = (d.*pass.skipReason)(frame);
        if (pass.timedAs == nullptr) {
            close();
            if (!why.empty()) {
                stats.passes.push_back(skipped(pass.name, why));
                continue;
            }
            open.emplace(pass.name);
        } else if (!why.empty()) {
            continue;
        } else if (!open) {
            open.emplace(pass.timedAs);
        }
        (d.*pass.run)(frame);
    }
    close();
    for (std::size_t i = 0; i < frame.visible.size(); ++i) {
        frame.visible[i]->fillStats(stats.env[i]);
    }
    d.rendered = true;
    stats.totalCpuMicros = microsSince(renderStart);
    return stats;
}

// What env_exchange.cpp needs of the renderer's internals, which it cannot see: the probes and
// the very environment draw and visibility test render() uses, so that a face made there is
// the face runEnv would make.
Renderer::EnvBridge Renderer::envBridge() {
    Impl& d = *mImpl;
    EnvBridge b;
    for (const auto& p : d.probes) {
        b.probes.push_back(p.get());
    }
    b.programs = &d.envPrograms;
    KeyHasher everything; // as beginFrame's envKey
    for (const GpuObject& o : d.objects) {
        everything.add(o.model);
    }
    b.envKey = everything.h;
    b.center = [&d](const EnvProbe& p) {
        const GpuObject& o = d.objects[p.object()];
        return glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0));
    };
    b.inView = [&d](const EnvProbe& p, const Frustum& frustum) { // as beginFrame
        const GpuObject& o = d.objects[p.object()];
        const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
        glm::dvec3 c = glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0)) - frustum.eyeWorld;
        double scale =
            std::max({glm::length(glm::dvec3(o.model[0])), glm::length(glm::dvec3(o.model[1])),
                      glm::length(glm::dvec3(o.model[2]))});
        return o.mesh.indexCount != 0 && sphereVisible(viewProjRot, c, o.boundsRadius * scale);
    };
    b.drawEnvironment = [&d](const EnvProbe& p, const Frustum& face) { // as runEnv
        // The state beginFrame and bindTile leave for runEnv.
        glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
        glDisable(GL_BLEND);
        glDisable(GL_CULL_FACE);
        glDisable(GL_FRAMEBUFFER_SRGB);
        glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
        glDepthMask(GL_TRUE);
        glBindTextureUnit(kProbeUnit, d.probeTexture ? d.probeTexture.get() : d.blackTexture.get());
        glBindBufferBase(GL_UNIFORM_BUFFER, kFrameBinding, d.frameUbo.get());
        RenderStats envDraw;
        d.updateFrame(face, d.settings.envResolution);
        glEnable(GL_DEPTH_TEST);
        glDepthFunc(GL_LESS);
        DrawOptions opt;
        opt.shading = Shading::Linear;
        opt.exclude = p.object();
        d.drawObjects(face, envDraw, opt);
        d.drawSky(envDraw, true);
    };
    b.supplied = &d.envSupplied;
    return b;
}

const RenderSettings& Renderer::settings() const {
    return mImpl->settings;
}

ImageRGBA8 Renderer::readback() {
    Impl& d = *mImpl;
    SPECULUM_CHECK(d.rendered) << "Renderer::readback: nothing rendered yet";
    if (d.warp.fbo && d.warp.rendered) {
        return d.readPixels(d.warp.fbo.get(), d.warp.width, d.warp.height);
    }
    return d.readPixels(d.tile.fbo.get(), d.tile.width, d.tile.height);
}

ImageRGBA8 Renderer::readbackTile() {
    Impl& d = *mImpl;
    SPECULUM_CHECK(d.rendered) << "Renderer::readbackTile: nothing rendered yet";
    return d.readPixels(d.tile.fbo.get(), d.tile.width, d.tile.height);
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
    // RGBA32F, not RGB32F: llvmpipe fetches a 16-byte texel faster than a 12-byte one, and the
    // table is fetched once per projector pixel per frame.
    std::vector<float> rgba(static_cast<std::size_t>(lut.width) * lut.height * 4, 0.0f);
    for (std::size_t i = 0; i < rgba.size() / 4; ++i) {
        std::memcpy(&rgba[i * 4], &lut.data[i * 3], 3 * sizeof(float));
    }
    WarpTarget& w = d.warp;
    w.lut = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(w.lut.get(), 1, GL_RGBA32F, lut.width, lut.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTextureSubImage2D(w.lut.get(), 0, 0, 0, lut.width, lut.height, GL_RGBA, GL_FLOAT,
                        rgba.data());
    glTextureParameteri(w.lut.get(), GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTextureParameteri(w.lut.get(), GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    w.color = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(w.color.get(), 1, GL_RGBA8, lut.width, lut.height);
    w.fbo = gl::createFramebuffer();
    glNamedFramebufferTexture(w.fbo.get(), GL_COLOR_ATTACHMENT0, w.color.get(), 0);
    w.width = lut.width;
    w.height = lut.height;
}

void Renderer::clearWarp() {
    mImpl->releaseWarp();
}

bool Renderer::warpActive() const {
    return static_cast<bool>(mImpl->warp.fbo);
}

void Renderer::present(int windowWidth, int windowHeight) {
    Impl& d = *mImpl;
    if (!d.rendered) {
        return;
    }
    const bool warped = d.warp.fbo && d.warp.rendered;
    const int srcW = warped ? d.warp.width : d.tile.width;
    const int srcH = warped ? d.warp.height : d.tile.height;
    glBindFramebuffer(GL_READ_FRAMEBUFFER, warped ? d.warp.fbo.get() : d.tile.fbo.get());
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
