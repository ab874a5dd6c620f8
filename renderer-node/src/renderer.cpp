// epoxy first (see gl_context.cpp).
#include <epoxy/gl.h>

#include "speculum/node/renderer.h"

#include "speculum/common/check.h"
#include "speculum/common/mesh.h"

#include "cpu_clock.h"
#include "env_map.h"
#include "gl_handle.h"
#include "gl_program.h"

#include <spdlog/spdlog.h>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <array>
#include <bit>
#include <cmath>
#include <ctime>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <limits>
#include <map>
#include <optional>

namespace speculum::node {

namespace {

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
    kUniformMirrorSlot = 12, // region_texel.frag
    kUniformEnvSize = 13,
};
constexpr GLint kSkyUniformEnvCost = 1;
constexpr GLuint kEnvUnit = 3;
constexpr GLuint kFrameBinding = 0;
constexpr GLuint kProbeUnit = 1;
constexpr GLuint kDiffuseUnit = 2;
constexpr std::size_t kNone = static_cast<std::size_t>(-1);
// How far the eye may move, as seen from a mirror, before its reduced-rate guess is drawn
// again (EnvProbe::guessDue): half a texel at a face's centre (2 / res radians a texel there).
// The guess needs no bound (the shading checks every lookup); this only keeps the repairs a
// moving eye costs rare.
constexpr double kGuessDriftTexels = 0.5;
// How far the camera may turn before a mirror that crosses the tile's edge is guessed again
// (EnvProbe::guessDue): while the view's corners stay within the guess's tile grown by this
// many sample blocks on every side. The mirror's points the turn brings into view were not
// sampled; their lookups mostly fall in what the guess's boxes hold (on the dome's sphere none
// missed in 32 walk frames, at 256 and 512), and the shading's check repairs any that do not.
// Drawing the guess over that band instead grew the region wherever a mirror crosses a tile's
// edge, and saved no repair. On the planar wall's edge tiles, where the sphere enters at the
// tile's edge, such a turn missed every other frame: the turn is allowed only to a guess drawn
// with the mirror's centre in view, and a mirror whose turned check has missed is not allowed
// it again (EnvProbe::noteMiss).
constexpr int kGuessTurnBlocks = 8;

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
    // Hard edges (the normals of the two sides differ) and open borders, as lines with each
    // side's own vertices: the reduced-rate region guess draws them so that a band thinner
    // than its samples (a disk's rim) is seen at all.
    gl::VertexArray creaseVao;
    gl::Buffer creaseIbo;
    GLsizei creaseCount = 0;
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
    std::uint64_t meshVersion = 0; // bumped by setMesh: environment maps it shows in go stale
    std::size_t material = 0;
    glm::dmat4 model{1.0};
    glm::dvec3 boundsCenter{0.0};              // object space
    double boundsRadius = 0.0;                 // object space
    glm::dvec3 boundsMin{0.0}, boundsMax{0.0}; // object space box
    int mirrorSlot = 0;                        // 1-based index of its environment map; 0: none
};

void setBounds(GpuObject& g, const Mesh& mesh) {
    g.boundsCenter = 0.5 * (glm::dvec3(mesh.boundsMin) + glm::dvec3(mesh.boundsMax));
    g.boundsMin = glm::dvec3(mesh.boundsMin);
    g.boundsMax = glm::dvec3(mesh.boundsMax);
    g.boundsRadius = 0.0;
    for (const Vertex& v : mesh.vertices) {
        g.boundsRadius =
            std::max(g.boundsRadius, glm::length(glm::dvec3(v.position) - g.boundsCenter));
    }
}

glm::dvec3 worldBoundsCenter(const GpuObject& o) {
    return glm::dvec3(o.model * glm::dvec4(o.boundsCenter, 1.0));
}

double worldBoundsRadius(const GpuObject& o) {
    const double scale =
        std::max({glm::length(glm::dvec3(o.model[0])), glm::length(glm::dvec3(o.model[1])),
                  glm::length(glm::dvec3(o.model[2]))});
    return o.boundsRadius * scale;
}

// What a draw writes: the display colour (tiles), linear radiance (environment maps), depth
// only (the mirrors' depth before the region pass) or reflection vectors (region_texel.frag).
enum class Shading { Display, Linear, DepthOnly, RegionDirections, RegionSamples };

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
    // Mirrors drawn with their map also write their lookups' texels (attachment 1).
    bool regionTexels = false;
    // Mirrors drawn with their map check their lookups against the valid texels (REGION_CHECK),
    // each mirror counted by the query of its slot (index slot - 1).
    const std::vector<gl::Query>* regionCheck = nullptr;
    // Objects whose bounding sphere lies outside this frustum are not drawn (null: the draw's
    // own frustum). Culling by bounds changes no pixel; it saves the vertex and binning work.
    const Frustum* cull = nullptr;
    bool creases = false; // draw the meshes' hard edges as lines, not their triangles
};

// One mesh.frag program per combination a scene can draw (see mesh.frag's defines).
struct MeshVariant {
    MaterialType material = MaterialType::Diffuse;
    bool textured = false;
    bool envMap = false; // a mirror sampling its own map
    bool linear = false; // environment-map radiance
    bool texels = false; // with envMap: also the lookups' texels (region verified after shading)
    bool check = false;  // with envMap: the lookups checked against the valid texels
    std::size_t index() const {
        return ((((static_cast<std::size_t>(material) * 2 + textured) * 2 + envMap) * 2 + linear) *
                    2 +
                texels) *
                   2 +
               check;
    }
};
constexpr std::size_t kMeshVariantCount = 3 * 2 * 2 * 2 * 2 * 2;

std::vector<std::string> meshDefines(const MeshVariant& v, bool probeSky, bool envCost,
                                     bool envMipmap) {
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
        if (envMipmap) {
            d.emplace_back("ENV_MIPMAP");
        }
    }
    if (v.texels) {
        d.emplace_back("REGION_TEXELS");
    }
    if (v.check) {
        d.emplace_back("REGION_CHECK");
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

// Triangle edges whose two sides' vertices differ in normal, or that have not exactly two sides,
// each side's edge with its own vertex indices (line pairs). Edges are matched by their end
// positions welded to kWeldFraction of the mesh's size: a UV sphere's seam (sin 2pi is not 0
// in float) and poles are then one smooth surface, not open borders drawn as lines in every
// guess. Welding only decides which lines the guess draws, never a pixel.
std::vector<std::uint32_t> creaseEdges(const Mesh& mesh) {
    // 2^-20 of the mesh's extent: far above float's rounding of a closed seam's positions
    // (~1e-7 of the radius), far below any real feature's size.
    constexpr double kWeldFraction = 1.0 / 1048576.0;
    // Normals closer than this are one smooth surface: a kink of 0.1 degrees turns the
    // reflection by 0.2, under a texel of a 256 face.
    const double kSmoothCos = std::cos(0.1 * std::numbers::pi / 180.0);
    struct Side {
        std::uint32_t a, b; // vertex indices, in the order of the edge's key
    };
    glm::vec3 lo(std::numeric_limits<float>::max()), hi(-std::numeric_limits<float>::max());
    for (const Vertex& v : mesh.vertices) {
        lo = glm::min(lo, v.position);
        hi = glm::max(hi, v.position);
    }
    const double extent = std::max(1e-30, static_cast<double>(glm::length(hi - lo)));
    const double weld = 1.0 / (extent * kWeldFraction);
    auto key = [&](std::uint32_t i) {
        const glm::vec3& p = mesh.vertices[i].position;
        return std::array<std::int64_t, 3>{std::llround(p.x * weld), std::llround(p.y * weld),
                                           std::llround(p.z * weld)};
    };
    auto smooth = [&](const glm::vec3& n0, const glm::vec3& n1) {
        const double l = static_cast<double>(glm::length(n0)) * glm::length(n1);
        return l > 0.0 && glm::dot(glm::dvec3(n0), glm::dvec3(n1)) >= kSmoothCos * l;
    };
    std::map<std::pair<std::array<std::int64_t, 3>, std::array<std::int64_t, 3>>, std::vector<Side>>
        edges;
    for (std::size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
        for (int e = 0; e < 3; ++e) {
            std::uint32_t a = mesh.indices[t + e], b = mesh.indices[t + (e + 1) % 3];
            auto ka = key(a), kb = key(b);
            if (ka == kb) {
                continue; // no length (a pole's fan): no band to miss
            }
            if (kb < ka) {
                std::swap(a, b);
                std::swap(ka, kb);
            }
            edges[{ka, kb}].push_back({a, b});
        }
    }
    std::vector<std::uint32_t> lines;
    for (const auto& [k, sides] : edges) {
        bool crease = sides.size() != 2;
        if (!crease) {
            const Vertex& a0 = mesh.vertices[sides[0].a];
            const Vertex& a1 = mesh.vertices[sides[1].a];
            const Vertex& b0 = mesh.vertices[sides[0].b];
            const Vertex& b1 = mesh.vertices[sides[1].b];
            crease = !smooth(a0.normal, a1.normal) || !smooth(b0.normal, b1.normal);
        }
        if (crease) {
            for (const Side& side : sides) {
                lines.insert(lines.end(), {side.a, side.b});
            }
        }
    }
    return lines;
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
    const std::vector<std::uint32_t> creases = creaseEdges(mesh);
    g.creaseCount = static_cast<GLsizei>(creases.size());
    if (!creases.empty()) {
        g.creaseIbo = gl::createBuffer();
        glNamedBufferStorage(g.creaseIbo.get(),
                             static_cast<GLsizeiptr>(creases.size() * sizeof(std::uint32_t)),
                             creases.data(), 0);
        g.creaseVao = gl::createVertexArray();
        const GLuint lines = g.creaseVao.get();
        glVertexArrayVertexBuffer(lines, 0, g.vbo.get(), 0, sizeof(Vertex));
        glVertexArrayElementBuffer(lines, g.creaseIbo.get());
        for (GLuint a = 0; a < 3; ++a) {
            glEnableVertexArrayAttrib(lines, a);
            glVertexArrayAttribFormat(lines, a, sizes[a], GL_FLOAT, GL_FALSE, offsets[a]);
            glVertexArrayAttribBinding(lines, a, 0);
        }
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

// The least distance of a (camera-relative) point inside the six planes of a clip transform
// (negative: outside one of them), in the point's units.
double planeClearance(const glm::dmat4& viewProjRot, const glm::dvec3& centerRel) {
    const glm::dmat4 t = glm::transpose(viewProjRot);
    const glm::dvec4 planes[6] = {t[3] + t[0], t[3] - t[0], t[3] + t[1],
                                  t[3] - t[1], t[3] + t[2], t[3] - t[2]};
    double least = std::numeric_limits<double>::infinity();
    for (const glm::dvec4& p : planes) {
        least = std::min(least,
                         (glm::dot(glm::dvec3(p), centerRel) + p.w) / glm::length(glm::dvec3(p)));
    }
    return least;
}

// Bounding sphere against the six planes: some of it inside.
bool sphereVisible(const glm::dmat4& viewProjRot, const glm::dvec3& centerRel, double radius) {
    return planeClearance(viewProjRot, centerRel) >= -radius;
}

// `frustum` (drawn at width x height) grown by `margin` pixels on every side, the pixels the same
// (EnvProbe::guessDue's allowance for a turning camera).
Frustum guessFrustum(const Frustum& frustum, int width, int height, int margin) {
    Frustum wide = frustum;
    glm::dmat4 shrink(1.0);
    shrink[0][0] = static_cast<double>(width) / (width + 2 * margin);
    shrink[1][1] = static_cast<double>(height) / (height + 2 * margin);
    wide.projection = shrink * frustum.projection;
    return wide;
}

// The directions (camera-relative, not normalised) of the four corner rays of a frustum.
std::array<glm::dvec3, 4> cornerRays(const Frustum& frustum) {
    const glm::dmat4 inv = glm::inverse(frustum.projection * frustum.viewRotation);
    std::array<glm::dvec3, 4> out;
    for (int k = 0; k < 4; ++k) {
        const glm::dvec4 p = inv * glm::dvec4(k & 1 ? 1.0 : -1.0, k & 2 ? 1.0 : -1.0, 1.0, 1.0);
        out[static_cast<std::size_t>(k)] = glm::dvec3(p) / p.w;
    }
    return out;
}

// Per-pass time (see PassTiming): process CPU time up to glFinish, and GL_TIME_ELAPSED where
// the timer queries time a real GPU. glFinish serialises the passes, which is what a per-pass
// breakdown wants.
class PassClock {
public:
    PassClock(std::string name, GLuint timerQuery)
        : mName(std::move(name)), mQuery(timerQuery), mStart(processCpuMicros()),
          mWallStart(std::chrono::steady_clock::now()) {
        if (mQuery) {
            glBeginQuery(GL_TIME_ELAPSED, mQuery);
        }
    }
    PassTiming finish() {
        if (mQuery) {
            glEndQuery(GL_TIME_ELAPSED);
        }
        glFinish();
        PassTiming p{mName};
        p.cpuMicros = processCpuMicros() - mStart;
        p.wallStart = mWallStart;
        p.wallEnd = std::chrono::steady_clock::now();
        if (mQuery) {
            GLuint64 ns = 0;
            glGetQueryObjectui64v(mQuery, GL_QUERY_RESULT, &ns);
            p.gpuMicros = std::max<std::uint64_t>(ns / 1000u, 1);
        }
        return p;
    }

private:
    std::string mName;
    GLuint mQuery;
    std::uint64_t mStart;
    std::chrono::steady_clock::time_point mWallStart;
};

// llvmpipe and softpipe answer timer queries, but with the time to process the command stream,
// not the rasterisation: their figures would mislead.
bool timerQueriesTimeTheGpu() {
    const auto* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    const std::string name = renderer ? renderer : "";
    return name.find("llvmpipe") == std::string::npos &&
           name.find("softpipe") == std::string::npos && name.find("swrast") == std::string::npos;
}

// Pixel rectangle (a pixel of margin) holding the projections of view-space points that all lie
// in front of the near plane.
glm::ivec4 projectedRect(const Frustum& frustum, const glm::dvec3* viewPoints, int count, int width,
                         int height) {
    glm::dvec2 lo(1e300), hi(-1e300);
    for (int k = 0; k < count; ++k) {
        const glm::dvec4 clip = frustum.projection * glm::dvec4(viewPoints[k], 1.0);
        const glm::dvec2 ndc = glm::dvec2(clip) / clip.w;
        lo = glm::min(lo, ndc);
        hi = glm::max(hi, ndc);
    }
    auto px = [](double ndc, int size) {
        return static_cast<int>(std::floor((ndc + 1.0) * 0.5 * size));
    };
    glm::ivec4 r(std::max(0, px(lo.x, width) - 1), std::max(0, px(lo.y, height) - 1),
                 std::min(width - 1, px(hi.x, width) + 1),
                 std::min(height - 1, px(hi.y, height) + 1));
    return r;
}

// Conservative pixel rectangle (x0, y0, x1, y1 inclusive, GL's bottom-up rows) of a bounding
// sphere in a width x height view: the projected corners of its bounding cube, or the whole
// view when the sphere reaches the near plane.
glm::ivec4 screenRect(const Frustum& frustum, const glm::dvec3& centerRel, double radius, int width,
                      int height) {
    const glm::ivec4 whole(0, 0, width - 1, height - 1);
    const glm::dvec3 c = glm::dvec3(frustum.viewRotation * glm::dvec4(centerRel, 0.0));
    if (!std::isfinite(c.x + c.y + c.z + radius) || c.z + radius > -frustum.nearPlane) {
        return whole;
    }
    glm::dvec3 corners[8];
    for (int k = 0; k < 8; ++k) {
        corners[k] = c + radius * glm::dvec3(k & 1 ? 1 : -1, k & 2 ? 1 : -1, k & 4 ? 1 : -1);
    }
    return projectedRect(frustum, corners, 8, width, height);
}

// The same for an object: its bounding sphere's rectangle cut down to its box's projected
// corners (a thin disk seen aslant covers far less of the screen than its sphere). The box's
// corners, not the sphere's cube, where all of them lie in front of the near plane.
glm::ivec4 objectScreenRect(const Frustum& frustum, const GpuObject& o, int width, int height) {
    const glm::ivec4 sphere = screenRect(frustum, worldBoundsCenter(o) - frustum.eyeWorld,
                                         worldBoundsRadius(o), width, height);
    glm::dvec3 corners[8];
    for (int k = 0; k < 8; ++k) {
        const glm::dvec3 p(k & 1 ? o.boundsMax.x : o.boundsMin.x,
                           k & 2 ? o.boundsMax.y : o.boundsMin.y,
                           k & 4 ? o.boundsMax.z : o.boundsMin.z);
        const glm::dvec3 rel = glm::dvec3(o.model * glm::dvec4(p, 1.0)) - frustum.eyeWorld;
        corners[k] = glm::dvec3(frustum.viewRotation * glm::dvec4(rel, 0.0));
        if (!std::isfinite(corners[k].x + corners[k].y + corners[k].z) ||
            corners[k].z > -frustum.nearPlane) {
            return sphere;
        }
    }
    const glm::ivec4 box = projectedRect(frustum, corners, 8, width, height);
    return glm::ivec4(std::max(sphere.x, box.x), std::max(sphere.y, box.y),
                      std::min(sphere.z, box.z), std::min(sphere.w, box.w));
}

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
    // Attachment 1, only in scenes with mirrors: the region pass's reflection vectors.
    gl::Texture directions;
    int width = 0;
    int height = 0;
};

// The warp stage's table and output framebuffer (projector resolution).
struct WarpTarget {
    gl::Texture lut; // per-pixel table (warp_mesh = 0)
    // warp_mesh = N: the table's mesh (display::warpMesh) instead of `lut`.
    gl::VertexArray meshVao;
    gl::Buffer meshVbo;
    gl::Buffer meshIbo;
    GLsizei meshIndexCount = 0;
    gl::Texture color;
    gl::Framebuffer fbo;
    int width = 0;
    int height = 0;
    bool rendered = false;
};

// The projector's photometric correction, applied inside the warp pass (warp.frag's COLOUR
// variant); absent for an identity correction, which then costs nothing.
struct ColourTarget {
    gl::Program program;
    gl::Texture blend;    // rg32f alpha, beta at projector size
    gl::Texture transfer; // rgba32f N x 1, only with an inverse transfer
    std::array<float, 9> matrix{};
};

} // namespace

struct Renderer::Impl {
    Sky sky;
    RenderSettings settings; // as run: region full where mipmapFallback
    // env_filter mipmap with a region: the region covers each lookup's LOD footprint, found
    // by the full-rate region pass (mipRegion); or, at a face size that is not a power of two,
    // the whole map is made instead (mipmapFallback).
    bool mipRegion = false;
    bool mipmapFallback = false;
    std::vector<GpuMaterial> materials;
    std::vector<GpuObject> objects;
    std::vector<std::unique_ptr<EnvProbe>> probes; // one per mirror object
    std::vector<EnvProbe*> probeBySlot;            // index slot - 1

    // Programs: mesh.frag per variant the scene uses (empty where unused), the sky per output,
    // the mirrors' depth, the region passes' and the warp.
    std::array<gl::Program, kMeshVariantCount> meshPrograms;
    std::array<gl::Program, 2> skyPrograms; // [linear]
    gl::Program depthProgram;
    gl::Program directionProgram; // mesh.vert + region_texel.frag
    gl::Program sampleProgram;    // the same with SAMPLE_RADIUS: the reduced-rate guess
    gl::Program warpProgram;
    gl::Program warpMeshProgram;                // warp_mesh.vert + warp.frag's MESH variant
    gl::Query timerQuery;                       // pass timings, where timer queries time a real GPU
    std::vector<std::uint32_t> directionPixels; // the region pass's read-back
    // The shading's own check (regionChecked()): a flag per mirror slot (mesh.frag,
    // REGION_CHECK) and a samples query per mirror (its pixels, for the stats).
    gl::Buffer regionMiss;
    std::vector<gl::Query> checkQueries;

    gl::VertexArray emptyVao; // full-screen triangles come from gl_VertexID
    gl::Buffer frameUbo;
    gl::Texture probeTexture;
    gl::Texture blackTexture; // bound to unused samplers so no unit is ever incomplete
    gl::Sampler linearSampler;

    TileTarget tile;
    // The reduced-rate guess's frame: 1/step of the tile each way, its own depth (mirrors only).
    struct SampleTarget {
        gl::Framebuffer fbo;
        gl::Texture texels;
        gl::Renderbuffer depth;
        int width = 0;
        int height = 0;
    } samples;
    WarpTarget warp;
    std::optional<ColourTarget> colour;
    bool rendered = false;
    // Set by Renderer::setEnvMapsSupplied (env_exchange.cpp): the maps are complete for this
    // frame, made outside render(); the region and env passes do not run, and say why.
    std::string envSupplied;
    // Non-empty: a board after the graphics card applies warp and colour; the note says which.
    std::string warpElsewhere;

    // One frame's inputs and what the passes hand on to each other.
    struct FrameState {
        const Frustum& frustum;
        int width;
        int height;
        RenderStats& stats;
        std::uint64_t envKey = 0;            // every object's transform: what a map depends on
        std::uint64_t regionKey = 0;         // plus the view: what a region depends on
        std::vector<EnvProbe*> visible;      // mirrors whose bounds reach into the view
        std::vector<EnvProbe*> regionNeeded; // identified before the map (no usable region yet)
        std::vector<EnvProbe*> verify;       // last region used as the guess, verified after
        std::uint64_t verifyMicros = 0;      // CPU of the verification (region work)
        std::uint64_t repairMicros = 0;      // CPU of maps and mirrors redone after a miss
        bool guessKept = false; // a mirror's guess stood: only objects it leaves out moved
        std::size_t indexOf(const EnvProbe* p) const {
            return static_cast<std::size_t>(std::find(visible.begin(), visible.end(), p) -
                                            visible.begin());
        }
    };

    // A named step of render(): `skipReason` says why it does not run this frame (empty: it
    // runs). Each is a stats entry of its own (the master's table and the tests know six).
    struct Pass {
        const char* name;
        std::string (Impl::*skipReason)(const FrameState&) const;
        void (Impl::*run)(FrameState&);
    };
    static const std::array<Pass, 6> kPasses;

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
        glNamedRenderbufferStorage(tile.depthStencil.get(), GL_DEPTH24_STENCIL8, width, height);
        tile.fbo = gl::createFramebuffer();
        glNamedFramebufferTexture(tile.fbo.get(), GL_COLOR_ATTACHMENT0, tile.color.get(), 0);
        glNamedFramebufferRenderbuffer(tile.fbo.get(), GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER,
                                       tile.depthStencil.get());
        if (!probes.empty()) {
            tile.directions = gl::createTexture(GL_TEXTURE_2D);
            // One integer per pixel: texel and slot packed (region.glsl); under mipmap the pair
            // with the lookup's level (region_texel.frag, ENV_MIPMAP).
            glTextureStorage2D(tile.directions.get(), 1, mipRegion ? GL_RG32UI : GL_R32UI, width,
                               height);
            glNamedFramebufferTexture(tile.fbo.get(), GL_COLOR_ATTACHMENT1, tile.directions.get(),
                                      0);
        }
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
    void drawEnvironment(const EnvProbe& p, const Frustum& face, const Frustum& cull);
    std::vector<EnvOccupant> occupants() const;
    glm::ivec4 mirrorRects(const FrameState& frame, const std::vector<EnvProbe*>& which,
                           std::vector<glm::ivec4>& rects) const;
    // components: 1 for the tile's packed texels, 2 for the guess's (DirectionView).
    void readTexels(const glm::ivec4& all, int components);
    DirectionView texelView(const EnvProbe& p, const glm::ivec4& r, const glm::ivec4& all,
                            int components) const;
    std::uint64_t environmentKey() const;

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
        if (!warpElsewhere.empty()) {
            return warpElsewhere;
        }
        return warp.fbo ? "" : "identity: planar wall, ideal projector";
    }
    void runOpaque(FrameState& frame);
    void runRegion(FrameState& frame);
    void runRegionSamples(FrameState& frame, int step);
    // The guess packs the mirror's slot in 8 bits (region_texel.frag): past 255 mirrors the
    // region is identified at the full rate.
    // Under mipmap only the full-rate pass knows each lookup's LOD (region_texel.frag).
    // Integers per pixel the full-rate region pass writes (region_texel.frag): the packed
    // texel, or under mipmap the pair carrying the lookup's level.
    int texelComponents() const { return mipRegion ? 2 : 1; }
    // The guess is checked by the mirrors' shading itself (mesh.frag, REGION_CHECK), not read
    // back: with the identify-first method the exact region feeds the next frame's guess.
    bool regionChecked() const { return sampleStep() > 1 && !settings.regionVerifyTexels; }
    // The full-rate texels of the mirrors in frame.verify, into attachment 1 (cleared over
    // `all` first): the verification's input when the shading did not write it.
    void drawVerifyTexels(FrameState& frame, const glm::ivec4& all);
    int sampleStep() const {
        return probes.size() <= 255 && !mipRegion ? settings.regionSampleStep : 1;
    }
    void ensureSampleTarget(int width, int height) {
        if (samples.fbo && samples.width == width && samples.height == height) {
            return;
        }
        samples = SampleTarget{};
        samples.texels = gl::createTexture(GL_TEXTURE_2D);
        glTextureStorage2D(samples.texels.get(), 1, GL_RG32UI, width, height);
        samples.depth = gl::createRenderbuffer();
        glNamedRenderbufferStorage(samples.depth.get(), GL_DEPTH_COMPONENT24, width, height);
        samples.fbo = gl::createFramebuffer();
        glNamedFramebufferTexture(samples.fbo.get(), GL_COLOR_ATTACHMENT1, samples.texels.get(), 0);
        glNamedFramebufferRenderbuffer(samples.fbo.get(), GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER,
                                       samples.depth.get());
        const GLenum buffers[2] = {GL_NONE, GL_COLOR_ATTACHMENT1};
        glNamedFramebufferDrawBuffers(samples.fbo.get(), 2, buffers);
        glNamedFramebufferReadBuffer(samples.fbo.get(), GL_COLOR_ATTACHMENT1);
        const GLenum status = glCheckNamedFramebufferStatus(samples.fbo.get(), GL_FRAMEBUFFER);
        SPECULUM_CHECK(status == GL_FRAMEBUFFER_COMPLETE)
            << "Renderer::render: sample framebuffer " << width << "x" << height
            << " incomplete, status 0x" << std::hex << status;
        samples.width = width;
        samples.height = height;
    }
    void runEnv(FrameState& frame);
    void runMirror(FrameState& frame);
    void runSky(FrameState& frame);
    void runWarp(FrameState& frame);
    void uploadWarpMesh(const display::WarpLut& lut);
    void createWarpOutput(int width, int height);
};

const std::array<Renderer::Impl::Pass, 6> Renderer::Impl::kPasses = {{
    {"opaque", &Impl::always, &Impl::runOpaque},
    {"region", &Impl::regionSkipReason, &Impl::runRegion},
    {"env", &Impl::envSkipReason, &Impl::runEnv},
    {"mirror", &Impl::noMirrorHere, &Impl::runMirror},
    {"sky", &Impl::always, &Impl::runSky},
    {"warp", &Impl::warpSkipReason, &Impl::runWarp},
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
    const Frustum& cullBy = opt.cull ? *opt.cull : frustum;
    const glm::dmat4 cullProjRot = cullBy.projection * cullBy.viewRotation;
    for (std::size_t i = 0; i < objects.size(); ++i) {
        const GpuObject& o = objects[i];
        bool checking = false; // drawn with REGION_CHECK
        if (o.mesh.indexCount == 0 || i == opt.exclude || (opt.only != kNone && i != opt.only) ||
            (opt.filter == DrawFilter::Mirrors && o.mirrorSlot == 0) ||
            (opt.filter == DrawFilter::NonMirrors && o.mirrorSlot != 0)) {
            continue;
        }
        if (!sphereVisible(cullProjRot, worldBoundsCenter(o) - cullBy.eyeWorld,
                           worldBoundsRadius(o))) {
            continue;
        }
        const GpuMaterial& mat = materials[o.material];
        if (opt.shading == Shading::DepthOnly) {
            use(depthProgram.get());
        } else if (opt.shading == Shading::RegionDirections) {
            // region_texel.frag shares only mesh.vert's uniforms (locations 0-3).
            use(directionProgram.get());
            if (mipRegion && o.mirrorSlot > 0) {
                // Its LOD query reads the map's size and levels (not its texels).
                EnvProbe* p = probeBySlot[static_cast<std::size_t>(o.mirrorSlot - 1)];
                glBindTextureUnit(kEnvUnit, p->cubeTexture());
            }
        } else if (opt.shading == Shading::RegionSamples) {
            use(sampleProgram.get());
        } else {
            MeshVariant v{mat.type, static_cast<bool>(mat.texture), false,
                          opt.shading == Shading::Linear, false};
            // The mirror's map is bound only where it exists and is wanted; inside another
            // map the mirror shows the sky (one bounce).
            if (o.mirrorSlot > 0 && opt.envMaps) {
                EnvProbe* p = probeBySlot[static_cast<std::size_t>(o.mirrorSlot - 1)];
                if (p && p->hasMap()) {
                    v.envMap = true;
                    v.texels = opt.regionTexels;
                    v.check = opt.regionCheck != nullptr;
                    checking = v.check;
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
        if (opt.shading == Shading::RegionDirections || opt.shading == Shading::RegionSamples ||
            (opt.regionTexels && o.mirrorSlot > 0)) {
            glUniform1ui(kUniformMirrorSlot, static_cast<GLuint>(o.mirrorSlot));
            glUniform1i(kUniformEnvSize, settings.envResolution);
        }
        const GLuint checkQuery =
            checking ? (*opt.regionCheck)[static_cast<std::size_t>(o.mirrorSlot - 1)].get() : 0;
        if (checkQuery != 0) {
            glUniform1ui(kUniformMirrorSlot, static_cast<GLuint>(o.mirrorSlot));
            glBeginQuery(GL_SAMPLES_PASSED, checkQuery);
        }
        if (shaded) {
            glUniform3fv(kUniformColor, 1, glm::value_ptr(mat.color));
            glUniform3fv(kUniformColor2, 1, glm::value_ptr(mat.color2));
            glUniform1f(kUniformCheckerScale, mat.checkerScale);
            if (mat.texture) {
                glBindTextureUnit(kDiffuseUnit, mat.texture.get());
            }
        }
        if (opt.creases) {
            if (o.mesh.creaseCount > 0) {
                glBindVertexArray(o.mesh.creaseVao.get());
                glDrawElements(GL_LINES, o.mesh.creaseCount, GL_UNSIGNED_INT, nullptr);
                ++stats.drawCalls;
            }
            continue;
        }
        glBindVertexArray(o.mesh.vao.get());
        glDrawElements(GL_TRIANGLES, o.mesh.indexCount, GL_UNSIGNED_INT, nullptr);
        if (checkQuery != 0) {
            glEndQuery(GL_SAMPLES_PASSED);
        }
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
        wanted.push_back({m.type, textured, false, false, false});
        if (m.type == MaterialType::Mirror) {
            wanted.push_back({m.type, textured, true, false, false});
            if (settings.region != RegionMode::Full) {
                wanted.push_back({m.type, textured, true, false, true});
                wanted.push_back({m.type, textured, true, false, false, true});
            }
        }
        if (anyMirror) {
            wanted.push_back({m.type, textured, false, true, false});
        }
    }
    for (const MeshVariant& v : wanted) {
        if (meshPrograms[v.index()]) {
            continue;
        }
        std::vector<std::string> defines =
            meshDefines(v, probeSky, envCost, settings.envFilter == EnvFilter::Mipmap);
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

                           {&directionProgram, "mesh.vert", "region_texel.frag"},
                           {&warpProgram, "fullscreen.vert", "warp.frag"}};
    for (const Fixed& f : fixed) {
        std::vector<std::string> defines;
        if (f.target == &directionProgram && mipRegion) {
            defines.emplace_back("ENV_MIPMAP");
        }
        auto program = linkProgram(who, {f.vert, {}}, {f.frag, std::move(defines)});
        if (!program) {
            return program.error();
        }
        *f.target = std::move(program.value());
    }
    if (settings.warpMesh > 0) {
        auto program = linkProgram(who, {"warp_mesh.vert", {}}, {"warp.frag", {"MESH"}});
        if (!program) {
            return program.error();
        }
        warpMeshProgram = std::move(program.value());
    }
    if (anyMirror) {
        auto program =
            linkProgram(who, {"mesh.vert", {}}, {"region_texel.frag", {"SAMPLE_RADIUS"}});
        if (!program) {
            return program.error();
        }
        sampleProgram = std::move(program.value());
    }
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
    if (settings.envFilter == EnvFilter::Mipmap && settings.region != RegionMode::Full) {
        const int res = settings.envResolution;
        if ((res & (res - 1)) == 0) {
            // Each lookup's LOD footprint is marked (EnvProbe::markRegion): identified first,
            // at the full rate, where the shading's LOD is known (region_texel.frag).
            d.mipRegion = true;
        } else {
            // A level of a face whose size is not a power of two filters level-0 texels in a
            // driver's own pattern: no footprint to mark, so the region method makes the whole
            // map (strategy 3) and says so.
            d.settings.region = RegionMode::Full;
            d.mipmapFallback = true;
            spdlog::warn("Renderer: env_filter mipmap at env_resolution {} (not a power of two): "
                         "the region method (region {}) falls back to the full map",
                         res, display::regionModeName(settings.region));
        }
    }
    GLint maxCube = 0;
    glGetIntegerv(GL_MAX_CUBE_MAP_TEXTURE_SIZE, &maxCube);
    if (settings.envResolution < 1 || settings.envResolution > maxCube) {
        return makeError("Renderer::create: env_resolution " +
                         std::to_string(settings.envResolution) + " outside 1.." +
                         std::to_string(maxCube) + " (GL_MAX_CUBE_MAP_TEXTURE_SIZE)");
    }
    if (auto st = display::checkWarpMesh(settings.warpMesh); !st) {
        return makeError("Renderer::create: " + st.error().message);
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

    {
        // The verification packs texel and slot in one 32-bit integer (region.glsl): 2b + 3 bits
        // name a texel of a face of 2^b texels, the rest the mirror.
        std::size_t mirrors = 0;
        for (const SceneObject& obj : scene.objects) {
            for (const auto& m : scene.materials) {
                mirrors += m.name == obj.material && m.type == MaterialType::Mirror;
            }
        }
        const int b =
            std::bit_width(static_cast<unsigned>(std::max(1, settings.envResolution) - 1));
        const std::size_t slots = (std::size_t{1} << std::max(0, 32 - 2 * b - 3)) - 1;
        if (mirrors > slots) {
            return makeError(
                "Renderer::create: " + std::to_string(mirrors) + " mirrors, but with env-res " +
                std::to_string(settings.envResolution) + " the region pass tells at most " +
                std::to_string(slots) + " apart (fewer mirrors or a smaller env-res)");
        }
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
        setBounds(g, *built);
        if (d.materials[material].type == MaterialType::Mirror) {
            g.mirrorSlot = static_cast<int>(d.probes.size()) + 1;
            d.probes.push_back(
                std::make_unique<EnvProbe>(d.objects.size(), g.mirrorSlot, obj.name, d.settings));
            d.probeBySlot.push_back(d.probes.back().get());
        }
        d.objects.push_back(std::move(g));
    }

    if (auto compiled = d.compilePrograms(scene); !compiled) {
        return compiled.error();
    }
    if (!d.probes.empty() && d.regionChecked()) {
        for (const auto& p : d.probes) {
            p->setZeroInvalidTexels(true);
            d.checkQueries.push_back(gl::createQuery(GL_SAMPLES_PASSED));
        }
        d.regionMiss = gl::createBuffer();
        glNamedBufferStorage(d.regionMiss.get(),
                             static_cast<GLsizeiptr>((d.probes.size() + 1) * sizeof(GLuint)),
                             nullptr, GL_DYNAMIC_STORAGE_BIT);
    }
    if (timerQueriesTimeTheGpu()) {
        d.timerQuery = gl::createQuery(GL_TIME_ELAPSED);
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
    GpuObject& o = mImpl->objects[index];
    o.mesh = uploadMesh(mesh);
    setBounds(o, mesh);
    ++o.meshVersion;
}

// Which mirrors this tile shows, and what changed since their region and map were made.
Renderer::Impl::FrameState Renderer::Impl::beginFrame(const Frustum& frustum, int width, int height,
                                                      RenderStats& stats) {
    FrameState frame{frustum, width, height, stats};
    const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
    frame.envKey = environmentKey();
    KeyHasher viewKey; // the region also depends on what occludes the mirror
    viewKey.add(&frame.envKey, sizeof(frame.envKey));
    viewKey.add(frustum.projection);
    viewKey.add(frustum.view);
    frame.regionKey = viewKey.h;
    GuessView guess; // the reduced-rate guess sees the mirrors alone (runRegionSamples)
    {
        KeyHasher base;
        for (const GpuObject& o : objects) {
            if (o.mirrorSlot > 0) {
                base.add(o.model);
                base.add(&o.meshVersion, sizeof(o.meshVersion));
            }
        }
        KeyHasher key = base;
        key.add(frustum.projection);
        key.add(frustum.view);
        guess.base = base.h;
        guess.key = key.h;
        guess.eye = frustum.eyeWorld;
        guess.corners = cornerRays(frustum);
        guess.viewProjRot = viewProjRot;
        if (sampleStep() > 1) {
            const Frustum wide =
                guessFrustum(frustum, width, height, kGuessTurnBlocks * sampleStep());
            guess.wideViewProjRot = wide.projection * wide.viewRotation;
        }
    }
    const std::vector<EnvOccupant> objectStates = occupants();
    for (const auto& probe : probes) {
        const GpuObject& o = objects[probe->object()];
        const glm::dvec3 c = worldBoundsCenter(o) - frustum.eyeWorld;
        if (o.mesh.indexCount == 0 || !sphereVisible(viewProjRot, c, worldBoundsRadius(o))) {
            continue;
        }
        frame.visible.push_back(probe.get());
        if (!envSupplied.empty()) {
            continue; // another strategy made the maps: nothing to identify or render
        }
        // Validity first: what moved since the map was made, whatever the region turns out to be.
        probe->invalidate(worldBoundsCenter(o), objectStates, settings.forceEnvUpdate);
        if (probe->regionWanted(frame.regionKey, settings.forceEnvUpdate)) {
            if (sampleStep() > 1) {
                guess.distance = glm::length(c) - worldBoundsRadius(o);
                const double clearance = planeClearance(viewProjRot, c);
                guess.mirrorInside = clearance >= worldBoundsRadius(o);
                guess.centreInside = clearance >= 0.0;
                const GuessDue due =
                    settings.forceEnvUpdate
                        ? GuessDue::Draw
                        : probe->guessDue(guess, kGuessDriftTexels * 2.0 / settings.envResolution);
                if (due == GuessDue::Keep) {
                    // Only objects the guess leaves out moved: validity redoes their texels.
                    probe->keepRegion(frame.regionKey);
                    frame.guessKept = true;
                    continue;
                }
                // Guessed from a reduced-rate pass (runRegionSamples), or the last guess kept;
                // either verified after shading.
                probe->setGuessView(guess, due == GuessDue::Draw);
                if (due == GuessDue::Draw) {
                    frame.regionNeeded.push_back(probe.get());
                }
                frame.verify.push_back(probe.get());
            } else if (probe->hasRegion() && !settings.forceEnvUpdate && !mipRegion) {
                // A known region is a good guess for the next view: the map is brought up to
                // date for it, and the mirror pass checks every lookup against what is valid.
                frame.verify.push_back(probe.get());
                probe->guessAhead();
            } else {
                frame.regionNeeded.push_back(probe.get());
            }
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
    // The mirrors' depth, unless the full-rate region pass draws it: their shading (and its
    // lookups' texels) then runs once per pixel, not once per overlapping fragment.
    const bool regionDrawsDepth = !frame.regionNeeded.empty() && sampleStep() == 1;
    if (!frame.visible.empty() && !regionDrawsDepth) {
        glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
        DrawOptions depth;
        depth.shading = Shading::DepthOnly;
        depth.filter = DrawFilter::Mirrors;
        drawObjects(frame.frustum, frame.stats, depth);
        glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    }
}

std::string Renderer::Impl::regionSkipReason(const FrameState& frame) const {
    if (std::string why = noMirrorHere(frame); !why.empty()) {
        return why;
    }
    if (!envSupplied.empty()) {
        return envSupplied;
    }
    if (frame.regionNeeded.empty()) {
        if (!frame.verify.empty()) {
            return "verified after shading"; // its time is added to this pass (render())
        }
        if (mipmapFallback) {
            return "env_filter mipmap: region method falls back to the full map";
        }
        if (settings.region == RegionMode::Full) {
            return "region mode full: whole map";
        }
        return frame.guessKept ? "view and mirrors unchanged (the guess leaves the rest out)"
                               : "view and objects unchanged";
    }
    return {};
}

// Screen rectangles of the mirrors' bounds (one per probe, in order) and their union.
glm::ivec4 Renderer::Impl::mirrorRects(const FrameState& frame, const std::vector<EnvProbe*>& which,
                                       std::vector<glm::ivec4>& rects) const {
    glm::ivec4 all(frame.width, frame.height, -1, -1);
    rects.clear();
    for (const EnvProbe* p : which) {
        const GpuObject& o = objects[p->object()];
        rects.push_back(objectScreenRect(frame.frustum, o, frame.width, frame.height));
        all = glm::ivec4(
            glm::min(glm::ivec2(all), glm::ivec2(rects.back())),
            glm::max(glm::ivec2(all.z, all.w), glm::ivec2(rects.back().z, rects.back().w)));
    }
    return all;
}

// The region's texels of the tile pixels in `all` (attachment 1, bound for reading), into
// directionPixels.
void Renderer::Impl::readTexels(const glm::ivec4& all, int components) {
    const int w = all.z - all.x + 1, h = all.w - all.y + 1;
    directionPixels.resize(static_cast<std::size_t>(w) * h * components);
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    glReadPixels(all.x, all.y, w, h, components == 1 ? GL_RED_INTEGER : GL_RG_INTEGER,
                 GL_UNSIGNED_INT, directionPixels.data());
}

// Probe p's rectangle `r` of what readTexels(all, components) read (empty when r is).
DirectionView Renderer::Impl::texelView(const EnvProbe& p, const glm::ivec4& r,
                                        const glm::ivec4& all, int components) const {
    DirectionView view;
    const int w = all.z - all.x + 1;
    if (r.z >= r.x && r.w >= r.y && w > 0) {
        view.pixels = directionPixels.data() +
                      components * (static_cast<std::size_t>(r.y - all.y) * w + (r.x - all.x));
        view.width = r.z - r.x + 1;
        view.height = r.w - r.y + 1;
        view.stride = w;
    }
    view.slot = static_cast<std::uint32_t>(p.slot());
    return view;
}

// Region pass (paper steps 1-3), in one draw of the mirrors: their depth (depth test LEQUAL, as
// the mirrors' shading tests) and, in attachment 1, each fragment's lookup texel with the
// mirror's slot, so the fragment the shading will keep is the one whose texel stays. The mirrors'
// screen rectangles are read back and the CPU marks the texels (EnvProbe::markRegion). The pass
// therefore also carries the mirrors' depth, which without a region is part of "opaque".
void Renderer::Impl::runRegion(FrameState& frame) {
    if (const int step = sampleStep(); step > 1) {
        runRegionSamples(frame, step);
        return;
    }
    std::vector<glm::ivec4> rects;
    const glm::ivec4 all = mirrorRects(frame, frame.visible, rects);
    const int w = all.z - all.x + 1, h = all.w - all.y + 1;
    const GLenum directionsOnly[2] = {GL_NONE, GL_COLOR_ATTACHMENT1};
    glNamedFramebufferDrawBuffers(tile.fbo.get(), 2, directionsOnly);
    glNamedFramebufferReadBuffer(tile.fbo.get(), GL_COLOR_ATTACHMENT1);
    if (w > 0 && h > 0) {
        // Every fragment of a visible mirror lies in its rectangle: the scissor loses none.
        glEnable(GL_SCISSOR_TEST);
        glScissor(all.x, all.y, w, h);
        const GLuint none[4] = {0, 0, 0, 0};
        glClearBufferuiv(GL_COLOR, 1, none);
        glEnable(GL_DEPTH_TEST);
        // LEQUAL, as the shading (runMirror): of fragments at the same depth (a thin disk's two
        // faces where they meet at its rim) both passes keep the last drawn, so the texel
        // marked here is the one the shading reads. With LESS this pass kept the first.
        glDepthFunc(GL_LEQUAL);
        glDepthMask(GL_TRUE);
        DrawOptions mark;
        mark.shading = Shading::RegionDirections;
        mark.filter = DrawFilter::Mirrors;
        drawObjects(frame.frustum, frame.stats, mark);
        glDisable(GL_SCISSOR_TEST);
        readTexels(all, texelComponents());
    }
    for (EnvProbe* p : frame.regionNeeded) {
        const glm::ivec4 r = rects[static_cast<std::size_t>(
            std::find(frame.visible.begin(), frame.visible.end(), p) - frame.visible.begin())];
        p->markRegion(texelView(*p, r, all, texelComponents()), frame.regionKey,
                      frame.stats.env[frame.indexOf(p)]);
    }
    const GLenum color[1] = {GL_COLOR_ATTACHMENT0};
    glNamedFramebufferDrawBuffers(tile.fbo.get(), 1, color);
    glNamedFramebufferReadBuffer(tile.fbo.get(), GL_COLOR_ATTACHMENT0);
}

// The reduced-rate guess: the mirrors alone (their own depth, LESS) drawn into a frame 1/step of
// the tile each way, every fragment a block of step x step tile pixels with its lookup's texel and
// the radius its block's lookups may reach (region_texel.frag, SAMPLE_RADIUS). Occluders are
// left out: they would hide a block's sample but not all of its pixels. What it misses, the
// mirror's shading finds and repairs (runMirror).
void Renderer::Impl::runRegionSamples(FrameState& frame, int step) {
    std::vector<glm::ivec4> rects;
    const glm::ivec4 all = mirrorRects(frame, frame.visible, rects);
    const int sw = (frame.width + step - 1) / step, sh = (frame.height + step - 1) / step;
    ensureSampleTarget(sw, sh);
    auto down = [&](const glm::ivec4& r) {
        if (r.z < r.x || r.w < r.y) {
            return r;
        }
        return glm::ivec4(r.x / step, r.y / step, std::min(sw - 1, r.z / step),
                          std::min(sh - 1, r.w / step));
    };
    const glm::ivec4 low = down(all);
    auto rectOf = [&](const EnvProbe* p) {
        return rects[static_cast<std::size_t>(
            std::find(frame.visible.begin(), frame.visible.end(), p) - frame.visible.begin())];
    };
    const int w = low.z - low.x + 1, h = low.w - low.y + 1;
    if (w > 0 && h > 0) {
        glBindFramebuffer(GL_FRAMEBUFFER, samples.fbo.get());
        // A float viewport keeps sample (i, j) at the centre of tile pixels step i .. step i +
        // step - 1 whatever the tile's size.
        glViewportIndexedf(0, 0.0f, 0.0f, static_cast<float>(frame.width) / step,
                           static_cast<float>(frame.height) / step);
        glEnable(GL_SCISSOR_TEST);
        glScissor(low.x, low.y, w, h);
        const GLuint none[4] = {0, 0, 0, 0};
        glClearBufferuiv(GL_COLOR, 1, none);
        glDepthMask(GL_TRUE);
        const GLfloat far = 1.0f;
        glClearBufferfv(GL_DEPTH, 0, &far);
        glEnable(GL_DEPTH_TEST);
        glDepthFunc(GL_LESS);
        DrawOptions mark;
        mark.shading = Shading::RegionSamples;
        mark.filter = DrawFilter::Mirrors;
        // Back faces culled: they lie behind front faces of the same closed mesh, and their
        // set-up is most of this draw. A mesh wound the other way loses its samples here and
        // costs repairs, never a pixel.
        glEnable(GL_CULL_FACE);
        drawObjects(frame.frustum, frame.stats, mark);
        glDisable(GL_CULL_FACE);
        glDisable(GL_SCISSOR_TEST);
        readTexels(low, 2);
    }
    for (EnvProbe* p : frame.regionNeeded) {
        frame.stats.env[frame.indexOf(p)].guessDrawn = true;
        p->beginSamples();
        p->addSamples(texelView(*p, down(rectOf(p)), low, 2));
    }
    bool anyCrease = false;
    for (EnvProbe* p : frame.regionNeeded) {
        anyCrease = anyCrease || objects[p->object()].mesh.creaseCount > 0;
    }
    if (anyCrease && w > 0 && h > 0) {
        // The hard edges, unoccluded (a line's pixel may be hidden at the sample but not all of
        // its block): a second, sparse frame of samples.
        glEnable(GL_SCISSOR_TEST);
        const GLuint none[4] = {0, 0, 0, 0};
        glClearBufferuiv(GL_COLOR, 1, none);
        glDisable(GL_DEPTH_TEST);
        DrawOptions lines;
        lines.shading = Shading::RegionSamples;
        lines.filter = DrawFilter::Mirrors;
        lines.creases = true;
        drawObjects(frame.frustum, frame.stats, lines);
        glEnable(GL_DEPTH_TEST);
        glDisable(GL_SCISSOR_TEST);
        readTexels(low, 2);
        for (EnvProbe* p : frame.regionNeeded) {
            p->addSamples(texelView(*p, down(rectOf(p)), low, 2));
        }
    }
    for (EnvProbe* p : frame.regionNeeded) {
        p->finishSamples();
    }
    bindTile(frame);
}

void Renderer::Impl::drawVerifyTexels(FrameState& frame, const glm::ivec4& all) {
    const GLenum directionsOnly[2] = {GL_NONE, GL_COLOR_ATTACHMENT1};
    glNamedFramebufferDrawBuffers(tile.fbo.get(), 2, directionsOnly);
    glEnable(GL_SCISSOR_TEST);
    glScissor(all.x, all.y, all.z - all.x + 1, all.w - all.y + 1);
    const GLuint none[4] = {0, 0, 0, 0};
    glClearBufferuiv(GL_COLOR, 1, none);
    // The depth the shading left, LEQUAL and not written: of fragments at one depth the last
    // drawn stays, the one the shading kept (runRegion).
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LEQUAL);
    glDepthMask(GL_FALSE);
    for (EnvProbe* p : frame.verify) {
        DrawOptions mark;
        mark.shading = Shading::RegionDirections;
        mark.filter = DrawFilter::Mirrors;
        mark.only = p->object();
        drawObjects(frame.frustum, frame.stats, mark);
    }
    glDepthMask(GL_TRUE);
    glDisable(GL_SCISSOR_TEST);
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
        if (p->mapWanted()) {
            return {};
        }
    }
    return "region and environment unchanged";
}

// Everything but the mirror `p`, plus the sky, in linear radiance, into the bound face: the one
// environment draw of the region method and of whole faces made for other strategies, so their
// texels are the same bits. `cull` may be narrower than `face` (a scissored part of it).
void Renderer::Impl::drawEnvironment(const EnvProbe& p, const Frustum& face, const Frustum& cull) {
    RenderStats envDraw;
    updateFrame(face, settings.envResolution);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    DrawOptions opt;
    opt.shading = Shading::Linear;
    opt.exclude = p.object();
    opt.cull = &cull;
    drawObjects(face, envDraw, opt);
    drawSky(envDraw, true);
}

std::vector<EnvOccupant> Renderer::Impl::occupants() const {
    std::vector<EnvOccupant> out;
    out.reserve(objects.size());
    for (const GpuObject& o : objects) {
        out.push_back({o.model, worldBoundsCenter(o), worldBoundsRadius(o), o.meshVersion,
                       o.mesh.indexCount > 0});
    }
    return out;
}

std::uint64_t Renderer::Impl::environmentKey() const {
    KeyHasher everything;
    for (const GpuObject& o : objects) {
        everything.add(o.model);
        everything.add(&o.meshVersion, sizeof(o.meshVersion));
    }
    return everything.h;
}

// Generation (step 4): only region texels that are not valid any more.
void Renderer::Impl::runEnv(FrameState& frame) {
    for (std::size_t i = 0; i < frame.visible.size(); ++i) {
        EnvProbe* p = frame.visible[i];
        if (!p->mapWanted()) {
            continue;
        }
        const glm::dvec3 center = worldBoundsCenter(objects[p->object()]);
        p->generate(
            center, frame.frustum.nearPlane, frame.frustum.farPlane,
            [&](const Frustum& face, const Frustum& cull) { drawEnvironment(*p, face, cull); },
            frame.stats.env[i]);
    }
}

// Mirrors, shaded from their maps (step 5), where they win the depth test (LEQUAL: the region
// pass may have drawn their depth already). Mirrors whose region is being verified also write
// their lookups' texels; read back and marked, they are the true region of this view. If a
// lookup's footprint reaches a texel that is not valid (the view moved the region beyond what
// the map holds), the missing cells are rendered and that mirror is shaded again: the tile
// never shows a texel that was not rendered for this frame.
void Renderer::Impl::runMirror(FrameState& frame) {
    bindTile(frame);
    std::vector<glm::ivec4> rects;
    const glm::ivec4 all = mirrorRects(frame, frame.verify, rects);
    const int w = all.z - all.x + 1, h = all.w - all.y + 1;
    const bool verify = w > 0 && h > 0;
    const bool check = verify && regionChecked();
    if (verify && !check) {
        const GLenum both[2] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
        glNamedFramebufferDrawBuffers(tile.fbo.get(), 2, both);
        glEnable(GL_SCISSOR_TEST);
        glScissor(all.x, all.y, w, h);
        const GLuint none[4] = {0, 0, 0, 0};
        glClearBufferuiv(GL_COLOR, 1, none);
        glDisable(GL_SCISSOR_TEST);
    }
    if (check) {
        const std::vector<GLuint> clear(probes.size() + 1, 0);
        glNamedBufferSubData(regionMiss.get(), 0,
                             static_cast<GLsizeiptr>(clear.size() * sizeof(GLuint)), clear.data());
        glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, regionMiss.get());
    }
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LEQUAL);
    glDepthMask(GL_TRUE);
    DrawOptions mirrors;
    mirrors.filter = DrawFilter::Mirrors;
    mirrors.envMaps = true;
    mirrors.regionTexels = verify && !check;
    mirrors.regionCheck = check ? &checkQueries : nullptr;
    drawObjects(frame.frustum, frame.stats, mirrors);
    if (verify) {
        const GLenum color[1] = {GL_COLOR_ATTACHMENT0};
        glNamedFramebufferDrawBuffers(tile.fbo.get(), 1, color);
        glFinish(); // the shading is mirror work; what follows is the region's
        const std::uint64_t t0 = processCpuMicros();
        if (check) {
            glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
            std::vector<GLuint> missedSlot(probes.size() + 1, 0);
            glGetNamedBufferSubData(regionMiss.get(), 0,
                                    static_cast<GLsizeiptr>(missedSlot.size() * sizeof(GLuint)),
                                    missedSlot.data());
            bool anyMissed = false;
            for (EnvProbe* p : frame.verify) {
                anyMissed = anyMissed || missedSlot[static_cast<std::size_t>(p->slot())] != 0;
            }
            if (!anyMissed) {
                for (EnvProbe* p : frame.verify) {
                    GLuint64 pixels = 0;
                    glGetQueryObjectui64v(
                        checkQueries[static_cast<std::size_t>(p->slot() - 1)].get(),
                        GL_QUERY_RESULT, &pixels);
                    p->acceptGuess(frame.regionKey, pixels, frame.stats.env[frame.indexOf(p)]);
                }
                frame.verifyMicros += processCpuMicros() - t0;
                glDepthFunc(GL_LESS);
                return;
            }
            // Some lookup read a texel that is not valid: which texels, only the lookups can
            // say. Drawn again at the full rate, they are read back and marked as below.
            drawVerifyTexels(frame, all);
        }
        glNamedFramebufferReadBuffer(tile.fbo.get(), GL_COLOR_ATTACHMENT1);
        readTexels(all, 1);
        glNamedFramebufferReadBuffer(tile.fbo.get(), GL_COLOR_ATTACHMENT0);
        std::vector<EnvProbe*> missed;
        std::vector<glm::ivec4> again; // tile pixels to shade again, per missed mirror
        for (std::size_t k = 0; k < frame.verify.size(); ++k) {
            EnvProbe* p = frame.verify[k];
            const glm::ivec4 r = rects[k];
            const DirectionView view = texelView(*p, r, all, 1);
            EnvStats& stats = frame.stats.env[frame.indexOf(p)];
            p->markRegion(view, frame.regionKey, stats);
            if (p->mapWanted()) {
                p->noteMiss();
                const glm::ivec4 px = p->pixelsReadingPending(view);
                again.push_back(glm::ivec4(px.x + r.x, px.y + r.y, px.z + r.x, px.w + r.y));
                missed.push_back(p);
                stats.regionMissed = true;
            }
        }
        const std::uint64_t t1 = processCpuMicros();
        frame.verifyMicros += t1 - t0;
        if (!missed.empty()) {
            FrameState repair = frame;
            repair.visible = missed;
            runEnv(repair);
            bindTile(frame);
            glEnable(GL_DEPTH_TEST);
            glDepthFunc(GL_LEQUAL);
            glDepthMask(GL_TRUE);
            glEnable(GL_SCISSOR_TEST);
            for (std::size_t k = 0; k < missed.size(); ++k) {
                const glm::ivec4 q = again[k];
                if (q.z < q.x || q.w < q.y) {
                    continue; // no pixel reads a missing texel (only the widening reached it)
                }
                glScissor(q.x, q.y, q.z - q.x + 1, q.w - q.y + 1);
                DrawOptions shade;
                shade.filter = DrawFilter::Mirrors;
                shade.envMaps = true;
                shade.only = missed[k]->object();
                drawObjects(frame.frustum, frame.stats, shade);
            }
            glDisable(GL_SCISSOR_TEST);
            glFinish();
            frame.repairMicros += processCpuMicros() - t1;
        }
    }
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
    glBindTextureUnit(0, tile.srgbView.get());
    glBindSampler(0, linearSampler.get());
    glBindTextureUnit(1, warp.lut.get());
    if (colour) {
        glUseProgram(colour->program.get());
        glBindTextureUnit(2, colour->blend.get());
        if (colour->transfer) {
            glBindTextureUnit(3, colour->transfer.get());
        }
        // GLSL matrices are column-major; ours row-major: transpose on upload.
        glUniformMatrix3fv(0, 1, GL_TRUE, colour->matrix.data());
    } else {
        glUseProgram(warp.meshIndexCount > 0 ? warpMeshProgram.get() : warpProgram.get());
    }
    if (warp.meshIndexCount > 0) {
        // The mesh covers the whole viewport (its outer vertices on the edges): no clear.
        glBindVertexArray(warp.meshVao.get());
        glDrawElements(GL_TRIANGLES, warp.meshIndexCount, GL_UNSIGNED_INT, nullptr);
    } else {
        glBindVertexArray(emptyVao.get());
        glDrawArrays(GL_TRIANGLES, 0, 3);
    }
    glBindVertexArray(0);
    glBindSampler(0, 0);
    glEnable(GL_DEPTH_TEST);
    warp.rendered = true;
}

RenderStats Renderer::render(const Frustum& frustum, int width, int height) {
    SPECULUM_CHECK(width > 0 && height > 0) << "Renderer::render: size " << width << "x" << height;
    Impl& d = *mImpl;
    const std::uint64_t renderStart = processCpuMicros();
    RenderStats stats;
    d.ensureFramebuffer(width, height);
    Impl::FrameState frame = d.beginFrame(frustum, width, height, stats);

    // Each pass either runs (timed to glFinish, so the times are final) or says why not.
    for (const Impl::Pass& pass : Impl::kPasses) {
        const std::string why = (d.*pass.skipReason)(frame);
        if (!why.empty()) {
            stats.passes.push_back(skipped(pass.name, why));
            continue;
        }
        PassClock clock(pass.name, d.timerQuery.get());
        (d.*pass.run)(frame);
        stats.passes.push_back(clock.finish());
    }
    // Colour runs inside the warp pass (one GPU pass): its time is the warp's.
    if (!d.warpElsewhere.empty()) {
        stats.passes.push_back(skipped("colour", d.warpElsewhere));
    } else if (!d.colour) {
        stats.passes.push_back(skipped("colour", "identity colour correction"));
    } else if (!d.warp.fbo) {
        stats.passes.push_back(skipped("colour", "no warp pass to run in"));
    } else {
        // Ran, inside the warp pass: no time of its own, and no note (a note means "not run").
        stats.passes.push_back(PassTiming{"colour"});
    }
    // Verification runs inside the mirror pass but is region work, and a repair is environment
    // work: the times move to the passes they belong to.
    auto passNamed = [&](const char* name) -> PassTiming* {
        for (PassTiming& p : stats.passes) {
            if (p.name == name) {
                return &p;
            }
        }
        return nullptr;
    };
    if (frame.verifyMicros + frame.repairMicros > 0) {
        PassTiming* mirror = passNamed("mirror");
        PassTiming* region = passNamed("region");
        PassTiming* env = passNamed("env");
        const std::uint64_t moved =
            std::min(mirror->cpuMicros, frame.verifyMicros + frame.repairMicros);
        mirror->cpuMicros -= moved;
        if (!region->ran) {
            *region = PassTiming{"region"};
        }
        region->cpuMicros += frame.verifyMicros;
        if (frame.repairMicros > 0) {
            if (!env->ran) {
                *env = PassTiming{"env"};
            }
            env->cpuMicros += frame.repairMicros;
        }
    }
    for (std::size_t i = 0; i < frame.visible.size(); ++i) {
        frame.visible[i]->fillStats(stats.env[i]);
    }
    d.rendered = true;
    stats.totalCpuMicros = processCpuMicros() - renderStart;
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
    b.envKey = d.environmentKey();
    b.occupants = [&d] { return d.occupants(); };
    b.center = [&d](const EnvProbe& p) { return worldBoundsCenter(d.objects[p.object()]); };
    b.inView = [&d](const EnvProbe& p, const Frustum& frustum) { // as beginFrame
        const GpuObject& o = d.objects[p.object()];
        const glm::dmat4 viewProjRot = frustum.projection * frustum.viewRotation;
        return o.mesh.indexCount != 0 &&
               sphereVisible(viewProjRot, worldBoundsCenter(o) - frustum.eyeWorld,
                             worldBoundsRadius(o));
    };
    b.drawEnvironment = [&d](const EnvProbe& p, const Frustum& face) {
        // The state beginFrame and bindTile leave for runEnv.
        glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
        glDisable(GL_BLEND);
        glDisable(GL_CULL_FACE);
        EnvProbe::setSrgbWrite(p.srgbTarget()); // linear radiance, encoded into an RGBA8 cube
        glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
        glDepthMask(GL_TRUE);
        glBindTextureUnit(kProbeUnit, d.probeTexture ? d.probeTexture.get() : d.blackTexture.get());
        glBindBufferBase(GL_UNIFORM_BUFFER, kFrameBinding, d.frameUbo.get());
        d.drawEnvironment(p, face, face);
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
    WarpTarget& w = d.warp;
    if (d.settings.warpMesh > 0) {
        d.uploadWarpMesh(lut);
        return;
    }
    // RGBA32F, not RGB32F: llvmpipe fetches a 16-byte texel faster than a 12-byte one, and the
    // table is fetched once per projector pixel per frame.
    std::vector<float> rgba(static_cast<std::size_t>(lut.width) * lut.height * 4, 0.0f);
    for (std::size_t i = 0; i < rgba.size() / 4; ++i) {
        std::memcpy(&rgba[i * 4], &lut.data[i * 3], 3 * sizeof(float));
    }
    w.lut = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(w.lut.get(), 1, GL_RGBA32F, lut.width, lut.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTextureSubImage2D(w.lut.get(), 0, 0, 0, lut.width, lut.height, GL_RGBA, GL_FLOAT,
                        rgba.data());
    glTextureParameteri(w.lut.get(), GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTextureParameteri(w.lut.get(), GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    d.createWarpOutput(lut.width, lut.height);
}

void Renderer::Impl::createWarpOutput(int width, int height) {
    warp.color = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(warp.color.get(), 1, GL_RGBA8, width, height);
    warp.fbo = gl::createFramebuffer();
    glNamedFramebufferTexture(warp.fbo.get(), GL_COLOR_ATTACHMENT0, warp.color.get(), 0);
    warp.width = width;
    warp.height = height;
}

// The table as a triangle mesh (display::warpMesh: two triangles per cell, split from the
// top-left to the bottom-right vertex, as display::rasteriseWarpMesh evaluates it on the CPU).
void Renderer::Impl::uploadWarpMesh(const display::WarpLut& lut) {
    const display::WarpMesh mesh = display::warpMesh(lut, settings.warpMesh);
    const int nx = mesh.columns(), ny = mesh.rows();
    std::vector<float> vertices;
    vertices.reserve(static_cast<std::size_t>(nx) * ny * 5);
    for (int j = 0; j < ny; ++j) {
        const float y = 1.0f - 2.0f * display::warpMeshVertexY(mesh, j, lut.height) /
                                   static_cast<float>(lut.height);
        for (int i = 0; i < nx; ++i) {
            const float x = 2.0f * display::warpMeshVertexX(mesh, i, lut.width) /
                                static_cast<float>(lut.width) -
                            1.0f;
            const float* e = mesh.at(i, j);
            vertices.insert(vertices.end(), {x, y, e[0], e[1], e[2]});
        }
    }
    std::vector<std::uint32_t> indices;
    indices.reserve(static_cast<std::size_t>(nx - 1) * (ny - 1) * 6);
    for (int j = 0; j + 1 < ny; ++j) {
        for (int i = 0; i + 1 < nx; ++i) {
            const auto a = static_cast<std::uint32_t>(j * nx + i);
            const std::uint32_t b = a + 1, c = a + static_cast<std::uint32_t>(nx), dd = c + 1;
            indices.insert(indices.end(), {a, b, dd, a, dd, c});
        }
    }
    WarpTarget& w = warp;
    w.meshVbo = gl::createBuffer();
    glNamedBufferStorage(w.meshVbo.get(), static_cast<GLsizeiptr>(vertices.size() * sizeof(float)),
                         vertices.data(), 0);
    w.meshIbo = gl::createBuffer();
    glNamedBufferStorage(w.meshIbo.get(),
                         static_cast<GLsizeiptr>(indices.size() * sizeof(std::uint32_t)),
                         indices.data(), 0);
    w.meshVao = gl::createVertexArray();
    const GLuint vao = w.meshVao.get();
    glVertexArrayVertexBuffer(vao, 0, w.meshVbo.get(), 0, 5 * sizeof(float));
    glVertexArrayElementBuffer(vao, w.meshIbo.get());
    const GLint sizes[2] = {2, 3};
    const GLuint offsets[2] = {0, 2 * sizeof(float)};
    for (GLuint a = 0; a < 2; ++a) {
        glEnableVertexArrayAttrib(vao, a);
        glVertexArrayAttribFormat(vao, a, sizes[a], GL_FLOAT, GL_FALSE, offsets[a]);
        glVertexArrayAttribBinding(vao, a, 0);
    }
    w.meshIndexCount = static_cast<GLsizei>(indices.size());
    createWarpOutput(lut.width, lut.height);
}

void Renderer::clearWarp() {
    mImpl->releaseWarp();
}

void Renderer::setWarpElsewhere(const std::string& why) {
    mImpl->warpElsewhere = why;
}

Status Renderer::setColourCorrection(const display::ColourCorrection& c) {
    Impl& d = *mImpl;
    c.checkValid();
    d.colour.reset();
    if (c.isIdentity()) {
        return {}; // nothing to do: no variant, no textures; the stats say so
    }
    ColourTarget t;
    const bool transfer = !c.inverseTransfer[0].empty();
    std::vector<std::string> defines{"COLOUR"};
    if (transfer) {
        defines.emplace_back("TRANSFER");
    }
    const bool mesh = d.settings.warpMesh > 0;
    if (mesh) {
        defines.emplace_back("MESH");
    }
    auto program = linkProgram("Renderer::setColourCorrection",
                               {mesh ? "warp_mesh.vert" : "fullscreen.vert", {}},
                               {"warp.frag", std::move(defines)});
    if (!program) {
        return program.error();
    }
    t.program = std::move(program.value());
    const std::size_t n = static_cast<std::size_t>(c.width) * c.height;
    std::vector<float> rg(n * 2);
    for (std::size_t i = 0; i < n; ++i) {
        rg[i * 2] = c.alpha.empty() ? 1.0f : c.alpha[i];
        rg[i * 2 + 1] = c.beta.empty() ? 0.0f : c.beta[i];
    }
    t.blend = gl::createTexture(GL_TEXTURE_2D);
    glTextureStorage2D(t.blend.get(), 1, GL_RG32F, c.width, c.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTextureSubImage2D(t.blend.get(), 0, 0, 0, c.width, c.height, GL_RG, GL_FLOAT, rg.data());
    if (transfer) {
        const int m = display::ColourCorrection::kTransferSize;
        std::vector<float> rgba(static_cast<std::size_t>(m) * 4, 1.0f);
        for (std::size_t i = 0; i < static_cast<std::size_t>(m); ++i) {
            for (std::size_t ch = 0; ch < 3; ++ch) {
                rgba[i * 4 + ch] = c.inverseTransfer[ch][i];
            }
        }
        t.transfer = gl::createTexture(GL_TEXTURE_2D);
        glTextureStorage2D(t.transfer.get(), 1, GL_RGBA32F, m, 1);
        glTextureSubImage2D(t.transfer.get(), 0, 0, 0, m, 1, GL_RGBA, GL_FLOAT, rgba.data());
    }
    for (GLuint tex : {t.blend.get(), t.transfer.get()}) {
        if (tex != 0) {
            glTextureParameteri(tex, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
            glTextureParameteri(tex, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
        }
    }
    t.matrix = c.matrix;
    d.colour.emplace(std::move(t));
    return {};
}

void Renderer::clearColourCorrection() {
    mImpl->colour.reset();
}

bool Renderer::colourActive() const {
    return mImpl->colour.has_value();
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
