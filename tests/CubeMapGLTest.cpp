// The CPU cube-map reference against what Mesa llvmpipe actually samples. A region pass that
// predicts the wrong texel marks the wrong stencil bit, and the restricted environment map
// then leaves holes the reflections read. So every selection rule in cube_map.cpp (ties, -0.0,
// texel boundaries, denormals) is checked here against the GPU, texel for texel, and the
// bilinear footprint against seamless LINEAR lookups, bit for bit.

// epoxy first: the Khronos headers' typedefs clash with epoxy's.
#include <epoxy/gl.h>

#include "speculum/common/cube_map.h"
#include "gl_test.h"

#include <gtest/gtest.h>

#include <glm/glm.hpp>

#include <array>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

namespace speculum {
namespace {

// Every test draws with compute shaders in the fixture's context; the helpers below need it
// current.
class CubeMapGLTest : public test::GlTest {};

GLuint compileCompute(const char* source, std::string& log) {
    GLuint shader = glCreateShader(GL_COMPUTE_SHADER);
    glShaderSource(shader, 1, &source, nullptr);
    glCompileShader(shader);
    GLint ok = 0;
    glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
    char buf[4096] = {};
    if (!ok) {
        glGetShaderInfoLog(shader, sizeof buf, nullptr, buf);
        log = buf;
        glDeleteShader(shader);
        return 0;
    }
    GLuint program = glCreateProgram();
    glAttachShader(program, shader);
    glLinkProgram(program);
    glDeleteShader(shader);
    glGetProgramiv(program, GL_LINK_STATUS, &ok);
    if (!ok) {
        glGetProgramInfoLog(program, sizeof buf, nullptr, buf);
        log = buf;
        glDeleteProgram(program);
        return 0;
    }
    return program;
}

// textureLod: compute shaders have no implicit derivatives, and level 0 is the only level.
constexpr const char* kLookupShader = R"(#version 450
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Dirs { vec4 dirs[]; };
layout(std430, binding = 1) writeonly buffer Results { RESULT results[]; };
layout(binding = 0) uniform SAMPLER cubeTex;
uniform uint count;
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < count) {
        results[i] = textureLod(cubeTex, dirs[i].xyz, 0.0);
    }
}
)";

std::string lookupSource(bool integer) {
    std::string s = kLookupShader;
    auto replace = [&s](const std::string& from, const std::string& to) {
        s.replace(s.find(from), from.size(), to);
    };
    replace("RESULT", integer ? "uvec4" : "vec4");
    replace("SAMPLER", integer ? "usamplerCube" : "samplerCube");
    return s;
}

// Runs `program` over `dirs` and reads back one 16-byte result per direction.
template <typename Result>
std::vector<Result> lookup(GLuint program, GLuint texture, const std::vector<glm::vec4>& dirs) {
    GLuint buffers[2];
    glGenBuffers(2, buffers);
    glBindBuffer(GL_SHADER_STORAGE_BUFFER, buffers[0]);
    glBufferData(GL_SHADER_STORAGE_BUFFER, static_cast<GLsizeiptr>(dirs.size() * 16), dirs.data(),
                 GL_STATIC_DRAW);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, buffers[0]);
    glBindBuffer(GL_SHADER_STORAGE_BUFFER, buffers[1]);
    glBufferData(GL_SHADER_STORAGE_BUFFER, static_cast<GLsizeiptr>(dirs.size() * 16), nullptr,
                 GL_STREAM_READ);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, buffers[1]);
    glUseProgram(program);
    glUniform1ui(glGetUniformLocation(program, "count"), static_cast<GLuint>(dirs.size()));
    glActiveTexture(GL_TEXTURE0);
    glBindTexture(GL_TEXTURE_CUBE_MAP, texture);
    glDispatchCompute(static_cast<GLuint>((dirs.size() + 63) / 64), 1, 1);
    glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
    std::vector<Result> out(dirs.size());
    glGetBufferSubData(GL_SHADER_STORAGE_BUFFER, 0, static_cast<GLsizeiptr>(out.size() * 16),
                       out.data());
    glDeleteBuffers(2, buffers);
    return out;
}

void setCubeSampling(GLenum filter) {
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_MIN_FILTER, filter);
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_MAG_FILTER, filter);
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_BASE_LEVEL, 0);
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_MAX_LEVEL, 0);
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_WRAP_R, GL_CLAMP_TO_EDGE);
}

// A size^3 RGBA32UI cube map whose texels hold (face, x, y, 1): the lookup result names the
// texel the GPU read. Row y = 0 is the first row handed to glTexImage2D.
GLuint makeIdCube(int size) {
    GLuint tex = 0;
    glGenTextures(1, &tex);
    glBindTexture(GL_TEXTURE_CUBE_MAP, tex);
    std::vector<std::uint32_t> pixels(static_cast<std::size_t>(size) * size * 4);
    for (int f = 0; f < kCubeFaceCount; ++f) {
        for (int y = 0; y < size; ++y) {
            for (int x = 0; x < size; ++x) {
                std::uint32_t* p = &pixels[(static_cast<std::size_t>(y) * size + x) * 4];
                p[0] = static_cast<std::uint32_t>(f);
                p[1] = static_cast<std::uint32_t>(x);
                p[2] = static_cast<std::uint32_t>(y);
                p[3] = 1;
            }
        }
        glTexImage2D(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f, 0, GL_RGBA32UI, size, size, 0,
                     GL_RGBA_INTEGER, GL_UNSIGNED_INT, pixels.data());
    }
    setCubeSampling(GL_NEAREST);
    return tex;
}

struct Case {
    std::string category;
    glm::vec3 dir;
};

std::string show(glm::vec3 d) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "(%a, %a, %a)", static_cast<double>(d.x),
                  static_cast<double>(d.y), static_cast<double>(d.z));
    return buf;
}

// Direction whose float face coordinates are sc / |ma|, tc / |ma| on `face`; inverse of the
// spec table, exact in float (only sign changes and a permutation).
glm::vec3 onFace(CubeFace face, float ma, float sc, float tc) {
    switch (face) {
    case CubeFace::PosX:
        return {ma, -tc, -sc};
    case CubeFace::NegX:
        return {-ma, -tc, sc};
    case CubeFace::PosY:
        return {sc, ma, tc};
    case CubeFace::NegY:
        return {sc, -ma, -tc};
    case CubeFace::PosZ:
        return {sc, -tc, ma};
    default:
        return {-sc, -tc, -ma};
    }
}

// The face an X-before-Y-before-Z tie rule (a plausible guess) would pick, to show that the
// tie cases really discriminate between rules.
CubeFace xFirstFace(glm::vec3 d) {
    const float ax = std::fabs(d.x), ay = std::fabs(d.y), az = std::fabs(d.z);
    if (ax >= ay && ax >= az) {
        return std::signbit(d.x) ? CubeFace::NegX : CubeFace::PosX;
    }
    if (ay >= az) {
        return std::signbit(d.y) ? CubeFace::NegY : CubeFace::PosY;
    }
    return std::signbit(d.z) ? CubeFace::NegZ : CubeFace::PosZ;
}

std::vector<Case> nearestCases(int size, std::mt19937& rng) {
    std::vector<Case> cases;
    std::normal_distribution<double> normal;
    std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
    std::uniform_real_distribution<float> scale(0.25f, 8.0f);
    for (int i = 0; i < 5000; ++i) {
        glm::dvec3 d(normal(rng), normal(rng), normal(rng));
        cases.push_back({"random", glm::vec3(d)});
    }
    const float zeros[2] = {0.0f, -0.0f};
    for (int axis = 0; axis < 3; ++axis) {
        for (float sign : {1.0f, -1.0f}) {
            for (float z1 : zeros) {
                for (float z2 : zeros) {
                    glm::vec3 d(z1, z2, z1);
                    d[axis] = sign;
                    d[(axis + 1) % 3] = z1;
                    d[(axis + 2) % 3] = z2;
                    cases.push_back({"axis +-0", d});
                }
            }
        }
    }
    // Ties: all three equal, each pair equal above the third, every sign; the third component
    // also as +-0 and as a value only one ulp below the tie.
    for (float m : {1.0f, 0.3f, 7.0f, 1e-3f}) {
        for (int signs = 0; signs < 8; ++signs) {
            auto sg = [signs](int bit) { return (signs >> bit) & 1 ? -1.0f : 1.0f; };
            cases.push_back({"tie xyz", glm::vec3(sg(0) * m, sg(1) * m, sg(2) * m)});
            for (float third : {0.5f * m, std::nextafter(m, 0.0f), 0.0f, -0.0f}) {
                for (int pair = 0; pair < 3; ++pair) {
                    glm::vec3 d(sg(0) * m, sg(1) * m, sg(2) * m);
                    d[pair] = sg(pair) * third;
                    cases.push_back({"tie pair", d});
                }
            }
        }
    }
    // Texel boundaries: s * size an integer in float (|ma| a power of two: exact), and the
    // same target reached through a non-power-of-two |ma| plus its float neighbours, where
    // the GPU's rounding of 0.5 / |ma| and sc * ima decides the texel.
    for (int f = 0; f < kCubeFaceCount; ++f) {
        const auto face = static_cast<CubeFace>(f);
        for (int k = 0; k <= size; ++k) {
            const float edge = 2.0f * static_cast<float>(k) / static_cast<float>(size) - 1.0f;
            const float tc = unit(rng) * 0.9f;
            cases.push_back({"boundary exact", onFace(face, 1.0f, edge, tc)});
            cases.push_back({"boundary exact", onFace(face, 4.0f, tc * 4.0f, edge * 4.0f)});
            for (int rep = 0; rep < 6; ++rep) {
                const float ma = scale(rng);
                const float sc = edge * ma;
                for (float v : {std::nextafter(sc, -INFINITY), sc, std::nextafter(sc, INFINITY)}) {
                    if (std::fabs(v) <= ma) {
                        cases.push_back({"boundary rounded", onFace(face, ma, v, tc * ma)});
                        cases.push_back({"boundary rounded", onFace(face, ma, tc * ma, v)});
                    }
                }
            }
        }
    }
    // Denormal minor components beside a normal major axis; a tiny-but-normal major axis
    // with denormal minors (flush-to-zero decides the texel: 1e-39 / 2e-38 is 0.05).
    for (float den : {1e-40f, -1e-40f, 1e-45f, -FLT_MIN / 2.0f}) {
        cases.push_back({"denormal", glm::vec3(1.0f, den, -den)});
        cases.push_back({"denormal", glm::vec3(den, -1.0f, den)});
        cases.push_back({"denormal", glm::vec3(den, den, -0.5f)});
        cases.push_back({"denormal", glm::vec3(2e-38f, den * 10.0f, 0.0f)});
        cases.push_back({"denormal", glm::vec3(-den * 10.0f, 3e-38f, den * 20.0f)});
        cases.push_back({"denormal", glm::vec3(FLT_MIN, den, den)});
    }
    return cases;
}

struct Category {
    int total = 0;
    int agree = 0;
    int xFirstAgree = 0;
    int doubleAgree = 0;
};

void expectNearestMatches(int size) {
    glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
    std::string log;
    GLuint program = compileCompute(lookupSource(true).c_str(), log);
    ASSERT_NE(program, 0u) << log;
    GLuint tex = makeIdCube(size);

    std::mt19937 rng(1234 + size);
    std::vector<Case> cases = nearestCases(size, rng);
    std::vector<glm::vec4> dirs;
    for (const Case& c : cases) {
        dirs.emplace_back(c.dir, 0.0f);
    }
    auto results = lookup<glm::uvec4>(program, tex, dirs);
    ASSERT_EQ(glGetError(), static_cast<GLenum>(GL_NO_ERROR));

    std::map<std::string, Category> stats;
    int printed = 0;
    for (std::size_t i = 0; i < cases.size(); ++i) {
        const CubeTexel cpu = nearestTexel(cubeCoord(cases[i].dir), size);
        const glm::uvec4 g = results[i];
        const bool same = g.w == 1 && g.x == static_cast<unsigned>(cpu.face) &&
                          g.y == static_cast<unsigned>(cpu.x) &&
                          g.z == static_cast<unsigned>(cpu.y);
        Category& cat = stats[cases[i].category];
        ++cat.total;
        cat.agree += same ? 1 : 0;
        cat.xFirstAgree += g.x == static_cast<unsigned>(xFirstFace(cases[i].dir)) ? 1 : 0;
        // The exact (double) coordinate, to show where the float emulation matters.
        const CubeTexel exact = nearestTexel(cubeCoord(glm::dvec3(cases[i].dir)), size);
        cat.doubleAgree += exact == CubeTexel{static_cast<CubeFace>(g.x), static_cast<int>(g.y),
                                              static_cast<int>(g.z)}
                               ? 1
                               : 0;
        if (!same && printed++ < 20) {
            ADD_FAILURE() << cases[i].category << " " << show(cases[i].dir) << ": GPU (" << g.x
                          << ", " << g.y << ", " << g.z << ") CPU (" << static_cast<int>(cpu.face)
                          << ", " << cpu.x << ", " << cpu.y << ")";
        }
    }
    for (const auto& [name, cat] : stats) {
        std::printf("size %d %-17s %5d / %5d agree (X>Y>Z tie rule: face %5d; double math: "
                    "texel %5d)\n",
                    size, name.c_str(), cat.agree, cat.total, cat.xFirstAgree, cat.doubleAgree);
        EXPECT_EQ(cat.agree, cat.total) << name;
    }
    glDeleteTextures(1, &tex);
    glDeleteProgram(program);
}

TEST_F(CubeMapGLTest, NearestTexelMatchesLlvmpipeSize8) {
    expectNearestMatches(8);
}
TEST_F(CubeMapGLTest, NearestTexelMatchesLlvmpipeSize64) {
    expectNearestMatches(64);
}

// NaN, zero, infinite and all-denormal directions have no meaningful texel; the CPU gives its
// documented finite answer, the GPU must at least read some texel of the map (no garbage, no
// crash). What it reads is printed for the record.
TEST_F(CubeMapGLTest, DegenerateDirectionsReadSomeTexel) {
    constexpr int kSize = 8;
    glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
    std::string log;
    GLuint program = compileCompute(lookupSource(true).c_str(), log);
    ASSERT_NE(program, 0u) << log;
    GLuint tex = makeIdCube(kSize);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float inf = std::numeric_limits<float>::infinity();
    const std::vector<glm::vec3> cases = {
        {0.0f, 0.0f, 0.0f},  {-0.0f, -0.0f, -0.0f}, {-0.0f, 0.0f, -0.0f}, {nan, 0.0f, 1.0f},
        {1.0f, nan, 0.0f},   {nan, nan, nan},       {inf, 0.0f, 0.0f},    {inf, 1.0f, 0.0f},
        {-inf, inf, 0.0f},   {inf, inf, inf},       {1e-40f, 0.0f, 0.0f}, {1e-40f, -1e-40f, 0.0f},
        {0.0f, 0.0f, 1e-45f}};
    std::vector<glm::vec4> dirs;
    for (const auto& d : cases) {
        dirs.emplace_back(d, 0.0f);
    }
    auto results = lookup<glm::uvec4>(program, tex, dirs);
    for (std::size_t i = 0; i < cases.size(); ++i) {
        const glm::uvec4 g = results[i];
        const CubeCoord c = cubeCoord(cases[i]);
        const CubeTexel cpu = nearestTexel(c, kSize);
        std::printf("degenerate %-48s GPU (%u, %u, %u) CPU (%d, %d, %d)\n", show(cases[i]).c_str(),
                    g.x, g.y, g.z, static_cast<int>(cpu.face), cpu.x, cpu.y);
        EXPECT_EQ(g.w, 1u) << show(cases[i]);
        EXPECT_LT(g.x, 6u);
        EXPECT_LT(g.y, static_cast<unsigned>(kSize));
        EXPECT_LT(g.z, static_cast<unsigned>(kSize));
        EXPECT_TRUE(std::isfinite(c.s) && std::isfinite(c.t)) << show(cases[i]);
        if (cases[i] == glm::vec3(0.0f)) {
            // The zero vector is the one degenerate input where the CPU follows the GPU.
            EXPECT_EQ(g.x, static_cast<unsigned>(cpu.face)) << show(cases[i]);
            EXPECT_EQ(g.y, static_cast<unsigned>(cpu.x));
            EXPECT_EQ(g.z, static_cast<unsigned>(cpu.y));
        }
    }
    glDeleteTextures(1, &tex);
    glDeleteProgram(program);
}

// A size^3 RGBA32F cube map; `values` holds 6 * size * size texels, face-major, row-major.
GLuint makeFloatCube(int size, const std::vector<glm::vec4>& values) {
    GLuint tex = 0;
    glGenTextures(1, &tex);
    glBindTexture(GL_TEXTURE_CUBE_MAP, tex);
    for (int f = 0; f < kCubeFaceCount; ++f) {
        glTexImage2D(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f, 0, GL_RGBA32F, size, size, 0, GL_RGBA,
                     GL_FLOAT, &values[static_cast<std::size_t>(f) * size * size]);
    }
    setCubeSampling(GL_LINEAR);
    return tex;
}

void uploadFloatCube(GLuint tex, int size, const std::vector<glm::vec4>& values) {
    glBindTexture(GL_TEXTURE_CUBE_MAP, tex);
    for (int f = 0; f < kCubeFaceCount; ++f) {
        glTexSubImage2D(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f, 0, 0, 0, size, size, GL_RGBA, GL_FLOAT,
                        &values[static_cast<std::size_t>(f) * size * size]);
    }
}

std::vector<glm::dvec3> linearDirections(int size, std::mt19937& rng) {
    std::vector<glm::dvec3> dirs;
    std::normal_distribution<double> normal;
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    for (int i = 0; i < 150; ++i) {
        dirs.push_back(glm::dvec3(normal(rng), normal(rng), normal(rng)));
    }
    const double texel = 1.0 / size;
    for (int f = 0; f < kCubeFaceCount; ++f) {
        const auto face = static_cast<CubeFace>(f);
        for (int i = 0; i < 12; ++i) {
            // Within a texel of an edge (seamless reads the neighbour face) ...
            const double nearEdge = unit(rng) * texel;
            dirs.push_back(texelDirection(face, i % 2 ? nearEdge : 1.0 - nearEdge, unit(rng)));
            // ... and of a corner (three faces, the fourth texel substituted).
            const double a = unit(rng) * texel;
            const double b = unit(rng) * texel;
            dirs.push_back(texelDirection(face, i % 2 ? a : 1.0 - a, i % 3 ? b : 1.0 - b));
        }
        // Exactly on an edge, a corner, a texel centre and a texel corner.
        dirs.push_back(texelDirection(face, 1.0, 0.3));
        dirs.push_back(texelDirection(face, 0.0, 0.0));
        dirs.push_back(texelDirection(face, 0.5 * texel, 0.5 * texel));
        dirs.push_back(texelDirection(face, 2.5 * texel, 3.5 * texel));
        dirs.push_back(texelDirection(face, 2.0 * texel, 3.0 * texel));
        dirs.push_back(texelDirection(face, 1.0 - 0.5 * texel, 0.5));
    }
    return dirs;
}

// The footprint claim the stencil region rests on: a LINEAR seamless lookup of a map that
// holds the true values only inside CubeMask::markBilinearFootprint(dir) and zeros elsewhere
// returns exactly (bitwise) what the full map returns. Texel values are random and nonzero, so
// any texel read with nonzero weight but missing from the footprint changes the result.
void expectLinearFootprintConservative(int size) {
    glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
    std::string log;
    GLuint program = compileCompute(lookupSource(false).c_str(), log);
    ASSERT_NE(program, 0u) << log;

    std::mt19937 rng(99 + size);
    std::uniform_real_distribution<float> value(0.25f, 1.0f);
    const std::size_t texels = static_cast<std::size_t>(kCubeFaceCount) * size * size;
    std::vector<glm::vec4> full(texels);
    for (auto& v : full) {
        v = glm::vec4(value(rng), value(rng), value(rng), value(rng));
    }
    GLuint fullTex = makeFloatCube(size, full);
    GLuint maskedTex = makeFloatCube(size, full);

    const std::vector<glm::dvec3> dirs = linearDirections(size, rng);
    std::vector<glm::vec4> gpuDirs;
    for (const auto& d : dirs) {
        gpuDirs.emplace_back(glm::vec3(d), 0.0f);
    }

    int agree = 0;
    int inFaceOnlyAgree = 0;
    long footprintTexels = 0;
    for (std::size_t i = 0; i < dirs.size(); ++i) {
        // One lookup per dispatch for both maps: llvmpipe filters a SIMD vector of lanes
        // together, and a lookup batched with others came out one ulp away from the same
        // lookup alone (observed, Mesa 22.3) even on a face interior. Compare like with like.
        const std::vector<glm::vec4> one = {gpuDirs[i]};
        const glm::vec4 reference = lookup<glm::vec4>(program, fullTex, one)[0];
        CubeMask mask(size);
        mask.markBilinearFootprint(dirs[i]);
        footprintTexels += mask.count();
        std::vector<glm::vec4> masked(texels, glm::vec4(0.0f));
        for (std::size_t k = 0; k < texels; ++k) {
            if (mask.marked(static_cast<CubeFace>(k / (size * size)), static_cast<int>(k % size),
                            static_cast<int>(k / size % size))) {
                masked[k] = full[k];
            }
        }
        uploadFloatCube(maskedTex, size, masked);
        const glm::vec4 got = lookup<glm::vec4>(program, maskedTex, one)[0];
        const bool same = got == reference;
        agree += same ? 1 : 0;
        if (!same) {
            const CubeCoord c = cubeCoord(dirs[i]);
            ADD_FAILURE() << "footprint misses a texel at " << show(glm::vec3(dirs[i])) << " face "
                          << static_cast<int>(c.face) << " s*size " << c.s * size << " t*size "
                          << c.t * size << ": full " << reference.x << " masked " << got.x;
        }

        // Without the neighbour faces' texels (a footprint clamped to the face) edge lookups
        // must go wrong: that shows the check can fail.
        const CubeCoord c = cubeCoord(dirs[i]);
        CubeTexel fp[kMaxFootprintTexels];
        const int n = bilinearFootprint(c, size, fp);
        std::vector<glm::vec4> faceOnly(texels, glm::vec4(0.0f));
        for (int k = 0; k < n; ++k) {
            if (fp[k].face == c.face) {
                const std::size_t idx =
                    (static_cast<std::size_t>(fp[k].face) * size + fp[k].y) * size + fp[k].x;
                faceOnly[idx] = full[idx];
            }
        }
        uploadFloatCube(maskedTex, size, faceOnly);
        inFaceOnlyAgree += lookup<glm::vec4>(program, maskedTex, one)[0] == reference ? 1 : 0;
    }
    std::printf("size %d LINEAR footprint: %d / %zu lookups identical (mean %.2f texels); "
                "in-face-only footprint: %d identical\n",
                size, agree, dirs.size(), static_cast<double>(footprintTexels) / dirs.size(),
                inFaceOnlyAgree);
    EXPECT_EQ(agree, static_cast<int>(dirs.size()));
    EXPECT_LT(inFaceOnlyAgree, static_cast<int>(dirs.size()));
    EXPECT_EQ(glGetError(), static_cast<GLenum>(GL_NO_ERROR));
    glDeleteTextures(1, &fullTex);
    glDeleteTextures(1, &maskedTex);
    glDeleteProgram(program);
}

TEST_F(CubeMapGLTest, BilinearFootprintIsConservativeSize8) {
    expectLinearFootprintConservative(8);
}
TEST_F(CubeMapGLTest, BilinearFootprintIsConservativeSize32) {
    expectLinearFootprintConservative(32);
}

} // namespace
} // namespace speculum
