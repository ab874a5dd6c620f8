// CPU side of the cube-map reference: the spec table's orientation, the inverse mapping, the
// documented tie and degenerate rules, edge wrapping against a geometric brute force, bilinear
// footprints and the region mask. What the GPU really samples is CubeMapGLTest's job.

#include "speculum/common/check.h"
#include "speculum/common/cube_map.h"

#include <gtest/gtest.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace speculum {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Round trips through a division, a normalisation and the spec formulas: a few ulps of 1.
constexpr double kRoundTripTolerance = 1e-12;

CubeFace faceOf(int f) {
    return static_cast<CubeFace>(f);
}

TEST(CubeMapTest, AxisDirectionsHitFaceCentres) {
    const glm::dvec3 axes[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
    for (int f = 0; f < kCubeFaceCount; ++f) {
        for (double scale : {1.0, 3.5, 1e-300, 1e300}) {
            const CubeCoord c = cubeCoord(axes[f] * scale);
            EXPECT_EQ(c.face, faceOf(f)) << f;
            EXPECT_EQ(c.s, 0.5);
            EXPECT_EQ(c.t, 0.5);
            const CubeCoord cf = cubeCoord(glm::vec3(axes[f]));
            EXPECT_EQ(cf.face, faceOf(f));
            EXPECT_EQ(cf.s, 0.5);
            EXPECT_EQ(cf.t, 0.5);
        }
    }
}

// GL 4.5 §8.13: +X sc=-rz tc=-ry; -X sc=+rz tc=-ry; +Y sc=+rx tc=+rz; -Y sc=+rx tc=-rz;
// +Z sc=+rx tc=-ry; -Z sc=-rx tc=-ry. Half-way off the axis gives 0.25 or 0.75.
TEST(CubeMapTest, OrientationFollowsSpecTable) {
    struct Row {
        glm::dvec3 dir;
        CubeFace face;
        double s, t;
    };
    const Row rows[] = {
        {{1, 0.5, 0}, CubeFace::PosX, 0.5, 0.25},  {{1, 0, 0.5}, CubeFace::PosX, 0.25, 0.5},
        {{-1, 0.5, 0}, CubeFace::NegX, 0.5, 0.25}, {{-1, 0, 0.5}, CubeFace::NegX, 0.75, 0.5},
        {{0.5, 1, 0}, CubeFace::PosY, 0.75, 0.5},  {{0, 1, 0.5}, CubeFace::PosY, 0.5, 0.75},
        {{0.5, -1, 0}, CubeFace::NegY, 0.75, 0.5}, {{0, -1, 0.5}, CubeFace::NegY, 0.5, 0.25},
        {{0.5, 0, 1}, CubeFace::PosZ, 0.75, 0.5},  {{0, 0.5, 1}, CubeFace::PosZ, 0.5, 0.25},
        {{0.5, 0, -1}, CubeFace::NegZ, 0.25, 0.5}, {{0, 0.5, -1}, CubeFace::NegZ, 0.5, 0.25},
    };
    for (const Row& r : rows) {
        const CubeCoord c = cubeCoord(r.dir);
        EXPECT_EQ(c.face, r.face) << r.dir.x << " " << r.dir.y << " " << r.dir.z;
        EXPECT_EQ(c.s, r.s) << r.dir.x << " " << r.dir.y << " " << r.dir.z;
        EXPECT_EQ(c.t, r.t) << r.dir.x << " " << r.dir.y << " " << r.dir.z;
    }
}

TEST(CubeMapTest, TexelDirectionInvertsCubeCoord) {
    std::mt19937 rng(7);
    std::normal_distribution<double> normal;
    for (int i = 0; i < 20000; ++i) {
        const glm::dvec3 d = glm::normalize(glm::dvec3(normal(rng), normal(rng), normal(rng)));
        const CubeCoord c = cubeCoord(d);
        const glm::dvec3 back = texelDirection(c.face, c.s, c.t);
        EXPECT_NEAR(glm::length(back), 1.0, kRoundTripTolerance);
        EXPECT_NEAR(glm::length(back - d), 0.0, kRoundTripTolerance) << i;
        const CubeCoord again = cubeCoord(back);
        if (c.s > 0.0 && c.s < 1.0 && c.t > 0.0 && c.t < 1.0) {
            EXPECT_EQ(again.face, c.face);
            EXPECT_NEAR(again.s, c.s, kRoundTripTolerance);
            EXPECT_NEAR(again.t, c.t, kRoundTripTolerance);
        }
    }
}

// The per-face basis every caller (environment-map rendering, the eye view's reference cube)
// builds its cameras from is the same convention as texelDirection and cubeCoord.
TEST(CubeMapTest, FaceBasisMatchesTexelDirectionAndCubeCoord) {
    for (int f = 0; f < kCubeFaceCount; ++f) {
        const CubeFaceBasis b = cubeFaceBasis(faceOf(f));
        // A right-handed camera with right = sAxis, up = tAxis looks along forward.
        EXPECT_EQ(glm::cross(b.sAxis, b.tAxis), -b.forward) << f;
        EXPECT_EQ(majorFace(b.forward), faceOf(f));
        for (double s : {0.0, 0.1, 0.5, 0.9, 1.0}) {
            for (double t : {0.0, 0.3, 0.5, 1.0}) {
                const glm::dvec3 d =
                    glm::normalize(b.forward + (2 * s - 1) * b.sAxis + (2 * t - 1) * b.tAxis);
                EXPECT_NEAR(glm::length(d - texelDirection(faceOf(f), s, t)), 0.0,
                            kRoundTripTolerance)
                    << f << " " << s << " " << t;
                if (s > 0.0 && s < 1.0 && t > 0.0 && t < 1.0) {
                    const CubeCoord c = cubeCoord(d);
                    EXPECT_EQ(c.face, faceOf(f));
                    EXPECT_NEAR(c.s, s, kRoundTripTolerance);
                    EXPECT_NEAR(c.t, t, kRoundTripTolerance);
                }
            }
        }
    }
}

// The rule measured on llvmpipe: Z if |z| >= max(|x|, |y|), else X if |x| > |y|, else Y.
TEST(CubeMapTest, TiesResolveZThenYThenX) {
    for (int signs = 0; signs < 8; ++signs) {
        const double sx = signs & 1 ? -1.0 : 1.0;
        const double sy = signs & 2 ? -1.0 : 1.0;
        const double sz = signs & 4 ? -1.0 : 1.0;
        const CubeFace z = sz < 0 ? CubeFace::NegZ : CubeFace::PosZ;
        const CubeFace y = sy < 0 ? CubeFace::NegY : CubeFace::PosY;
        EXPECT_EQ(majorFace({sx, sy, sz}), z);       // |x| = |y| = |z|
        EXPECT_EQ(majorFace({sx, 0.5 * sy, sz}), z); // |x| = |z| > |y|
        EXPECT_EQ(majorFace({0.5 * sx, sy, sz}), z); // |y| = |z| > |x|
        EXPECT_EQ(majorFace({sx, sy, 0.5 * sz}), y); // |x| = |y| > |z|
        EXPECT_EQ(majorFace({sx, sy, 0.0 * sz}), y); // ... with a signed zero beside
        EXPECT_EQ(cubeCoord(glm::vec3(sx, sy, sz)).face, z);
        EXPECT_EQ(cubeCoord(glm::vec3(sx, sy, 0.5 * sz)).face, y);
        // A tie sits on a face edge: s or t is exactly 0 or 1.
        const CubeCoord c = cubeCoord(glm::dvec3(sx, sy, 0.25 * sz));
        EXPECT_TRUE(c.s == 0.0 || c.s == 1.0 || c.t == 0.0 || c.t == 1.0);
    }
}

TEST(CubeMapTest, SignedZeroMajorAxisUsesSignBit) {
    // The only direction whose major component is zero is the zero vector: the tie rule
    // picks Z, and -0.0 the negative face (as llvmpipe does).
    EXPECT_EQ(cubeCoord(glm::dvec3(0.0, 0.0, 0.0)).face, CubeFace::PosZ);
    EXPECT_EQ(cubeCoord(glm::dvec3(0.0, 0.0, -0.0)).face, CubeFace::NegZ);
    EXPECT_EQ(cubeCoord(glm::vec3(-0.0f, -0.0f, -0.0f)).face, CubeFace::NegZ);
    // Signed zeros in minor components give exact centres.
    for (double z1 : {0.0, -0.0}) {
        for (double z2 : {0.0, -0.0}) {
            const CubeCoord c = cubeCoord(glm::dvec3(z1, -2.0, z2));
            EXPECT_EQ(c.face, CubeFace::NegY);
            EXPECT_EQ(c.s, 0.5);
            EXPECT_EQ(c.t, 0.5);
        }
    }
}

TEST(CubeMapTest, ExtremeMagnitudesStayFiniteAndExact) {
    // Denormal only: the division keeps the ratio (1 / 1e-310 would overflow).
    CubeCoord c = cubeCoord(glm::dvec3(1e-310, -5e-311, 0.0));
    EXPECT_EQ(c.face, CubeFace::PosX);
    EXPECT_EQ(c.s, 0.5);
    // 5e-311 is denormal: the ratio carries about 1e-5 relative error.
    EXPECT_NEAR(c.t, 0.75, 1e-5);
    c = cubeCoord(glm::dvec3(1e300, 5e299, -1e300 * 0.25));
    EXPECT_EQ(c.face, CubeFace::PosX);
    EXPECT_DOUBLE_EQ(c.s, 0.625);
    EXPECT_DOUBLE_EQ(c.t, 0.25);
    c = cubeCoord(glm::dvec3(1e300, 1e-310, 0.0));
    EXPECT_EQ(c.face, CubeFace::PosX);
    EXPECT_EQ(c.s, 0.5);
    EXPECT_EQ(c.t, 0.5);
    // Float: denormal minors are kept, an all-denormal vector falls back to double math.
    const CubeCoord f = cubeCoord(glm::vec3(1e-40f, -5e-41f, 0.0f));
    EXPECT_EQ(f.face, CubeFace::PosX);
    EXPECT_NEAR(f.t, 0.75, 1e-4); // float denormals carry ~1e-5 relative precision
    EXPECT_EQ(texelDirection(CubeFace::PosX, 0.5, 0.5), glm::dvec3(1, 0, 0));
}

TEST(CubeMapTest, DegenerateInputGivesDocumentedFiniteResult) {
    const glm::dvec3 bad[] = {{kNan, 0, 0}, {0, kNan, 1},     {kNan, kNan, kNan},
                              {kInf, 5, 0}, {-kInf, kInf, 0}, {kInf, kInf, kInf},
                              {0, 0, 0},    {-0.0, 0.0, -0.0}};
    for (const glm::dvec3& d : bad) {
        for (const CubeCoord& c : {cubeCoord(d), cubeCoord(glm::vec3(d))}) {
            EXPECT_TRUE(std::isfinite(c.s) && std::isfinite(c.t));
            EXPECT_GE(c.s, 0.0);
            EXPECT_LE(c.s, 1.0);
            EXPECT_GE(c.t, 0.0);
            EXPECT_LE(c.t, 1.0);
        }
    }
    const CubeCoord nan = cubeCoord(glm::dvec3(kNan, 0, 1));
    EXPECT_EQ(nan.face, CubeFace::PosX);
    EXPECT_EQ(nan.s, 0.5);
    EXPECT_EQ(nan.t, 0.5);
    // Infinite components: the limit direction.
    const CubeCoord inf = cubeCoord(glm::dvec3(kInf, 5, 0));
    EXPECT_EQ(inf.face, CubeFace::PosX);
    EXPECT_EQ(inf.s, 0.5);
    EXPECT_EQ(inf.t, 0.5);
    EXPECT_EQ(cubeCoord(glm::dvec3(-kInf, kInf, 0)).face, CubeFace::PosY);
    EXPECT_EQ(cubeCoord(glm::dvec3(-kInf, -kInf, -kInf)).face, CubeFace::NegZ);
}

TEST(CubeMapTest, NearestTexelFloorsAndClamps) {
    constexpr int kSize = 8;
    EXPECT_EQ(nearestTexel({CubeFace::NegY, 0.0, 0.0}, kSize), (CubeTexel{CubeFace::NegY, 0, 0}));
    EXPECT_EQ(nearestTexel({CubeFace::NegY, 1.0, 1.0}, kSize), (CubeTexel{CubeFace::NegY, 7, 7}));
    // s * size exactly integer belongs to the texel above the boundary (floor).
    EXPECT_EQ(nearestTexel({CubeFace::PosZ, 3.0 / kSize, 5.0 / kSize}, kSize),
              (CubeTexel{CubeFace::PosZ, 3, 5}));
    EXPECT_EQ(nearestTexel({CubeFace::PosZ, std::nextafter(3.0 / kSize, 0.0), 0.5}, kSize).x, 2);
    EXPECT_THROW(nearestTexel({}, 0), ContractViolation);
}

// Cube corner points scaled by size: integer coordinates, so adjacency is exact. This is the
// spec table written out for points on the cube; the brute force below uses only these.
glm::ivec3 cornerPoint(int f, int i, int j, int size) {
    const int sc = 2 * i - size;
    const int tc = 2 * j - size;
    switch (faceOf(f)) {
    case CubeFace::PosX:
        return {size, -tc, -sc};
    case CubeFace::NegX:
        return {-size, -tc, sc};
    case CubeFace::PosY:
        return {sc, size, tc};
    case CubeFace::NegY:
        return {sc, -size, -tc};
    case CubeFace::PosZ:
        return {sc, -tc, size};
    default:
        return {-sc, -tc, -size};
    }
}

// The texel across the side of edge texel (x, y) that faces the out-of-range step: the
// unique texel of another face that has both ends of that side among its corners.
CubeTexel bruteForceNeighbour(int f, int x, int y, int size) {
    const int cx = std::clamp(x, 0, size - 1);
    const int cy = std::clamp(y, 0, size - 1);
    std::array<glm::ivec3, 2> side;
    if (x < 0 || x >= size) {
        const int i = x < 0 ? 0 : size;
        side = {cornerPoint(f, i, cy, size), cornerPoint(f, i, cy + 1, size)};
    } else {
        const int j = y < 0 ? 0 : size;
        side = {cornerPoint(f, cx, j, size), cornerPoint(f, cx + 1, j, size)};
    }
    std::vector<CubeTexel> found;
    for (int g = 0; g < kCubeFaceCount; ++g) {
        if (g == f) {
            continue;
        }
        for (int ty = 0; ty < size; ++ty) {
            for (int tx = 0; tx < size; ++tx) {
                int shared = 0;
                for (int k = 0; k < 4; ++k) {
                    const glm::ivec3 p = cornerPoint(g, tx + k % 2, ty + k / 2, size);
                    shared += (p == side[0] || p == side[1]) ? 1 : 0;
                }
                if (shared == 2) {
                    found.push_back({faceOf(g), tx, ty});
                }
            }
        }
    }
    EXPECT_EQ(found.size(), 1u) << "face " << f << " (" << x << ", " << y << ")";
    return found.empty() ? CubeTexel{} : found[0];
}

TEST(CubeMapTest, WrapTexelMatchesBruteForceOnAll24Edges) {
    for (int size : {1, 2, 5, 8}) {
        int checked = 0;
        for (int f = 0; f < kCubeFaceCount; ++f) {
            for (int k = 0; k < size; ++k) {
                const std::array<glm::ivec2, 4> steps = {glm::ivec2{-1, k}, glm::ivec2{size, k},
                                                         glm::ivec2{k, -1}, glm::ivec2{k, size}};
                for (const glm::ivec2& p : steps) {
                    const CubeTexel got = wrapTexel(faceOf(f), p.x, p.y, size);
                    EXPECT_EQ(got, bruteForceNeighbour(f, p.x, p.y, size))
                        << "size " << size << " face " << f << " (" << p.x << ", " << p.y << ")";
                    ++checked;
                }
            }
        }
        EXPECT_EQ(checked, 24 * size); // 6 faces x 4 edges x size texels
    }
    EXPECT_EQ(wrapTexel(CubeFace::PosY, 3, 4, 8), (CubeTexel{CubeFace::PosY, 3, 4}));
    EXPECT_THROW(wrapTexel(CubeFace::PosX, -1, -1, 8), ContractViolation); // a corner
    EXPECT_THROW(wrapTexel(CubeFace::PosX, -2, 0, 8), ContractViolation);
}

bool contains(const CubeTexel* texels, int n, CubeTexel t) {
    return std::find(texels, texels + n, t) != texels + n;
}

TEST(CubeMapTest, BilinearFootprintAtTexelCornerAndCentre) {
    constexpr int kSize = 8;
    CubeTexel fp[kMaxFootprintTexels];
    // At a texel corner (s * size = 3) the four texels around it share the weight.
    int n = bilinearFootprint({CubeFace::PosZ, 3.0 / kSize, 5.0 / kSize}, kSize, fp);
    EXPECT_EQ(n, 4);
    for (int x : {2, 3}) {
        for (int y : {4, 5}) {
            EXPECT_TRUE(contains(fp, n, {CubeFace::PosZ, x, y})) << x << " " << y;
        }
    }
    // At a texel centre the texel takes all the weight, but a float lookup may land a hair
    // to either side: the conservative footprint is the 3x3 around it.
    n = bilinearFootprint({CubeFace::PosZ, 2.5 / kSize, 4.5 / kSize}, kSize, fp);
    EXPECT_EQ(n, 9);
    EXPECT_TRUE(contains(fp, n, {CubeFace::PosZ, 2, 4}));
    // Off any boundary: exactly the 2x2.
    n = bilinearFootprint({CubeFace::PosZ, 2.8 / kSize, 4.2 / kSize}, kSize, fp);
    EXPECT_EQ(n, 4);
    EXPECT_TRUE(contains(fp, n, {CubeFace::PosZ, 2, 3}));
    EXPECT_TRUE(contains(fp, n, {CubeFace::PosZ, 3, 4}));
    // On an edge of the face: the neighbour face's edge texels are read.
    n = bilinearFootprint({CubeFace::PosZ, 1.0, 4.2 / kSize}, kSize, fp);
    EXPECT_EQ(n, 4);
    EXPECT_TRUE(contains(fp, n, wrapTexel(CubeFace::PosZ, kSize, 3, kSize)));
    EXPECT_TRUE(contains(fp, n, wrapTexel(CubeFace::PosZ, kSize, 4, kSize)));
    EXPECT_EQ(wrapTexel(CubeFace::PosZ, kSize, 3, kSize).face, CubeFace::PosX);
    // At a cube corner three faces meet: their three corner texels, nothing else.
    n = bilinearFootprint({CubeFace::PosZ, 1.0, 1.0}, kSize, fp);
    EXPECT_EQ(n, 3);
    std::array<int, kCubeFaceCount> faces{};
    for (int i = 0; i < n; ++i) {
        ++faces[static_cast<int>(fp[i].face)];
    }
    EXPECT_EQ(faces[static_cast<int>(CubeFace::PosZ)], 1);
    EXPECT_EQ(faces[static_cast<int>(CubeFace::PosX)], 1);
    EXPECT_EQ(faces[static_cast<int>(CubeFace::NegY)], 1);
}

TEST(CubeMapTest, MaskCountsAndDilatesAcrossFaceEdges) {
    constexpr int kSize = 8;
    CubeMask mask(kSize);
    EXPECT_EQ(mask.count(), 0);
    // +X, right column (x = size - 1): the texel to its right lies on -Z.
    mask.mark(CubeFace::PosX, kSize - 1, 3);
    EXPECT_EQ(mask.count(), 1);
    EXPECT_DOUBLE_EQ(mask.fraction(), 1.0 / (6 * kSize * kSize));
    mask.dilate();
    EXPECT_EQ(mask.count(CubeFace::PosX), 6); // 2 columns x 3 rows stay on +X
    EXPECT_EQ(mask.count(CubeFace::NegZ), 3); // the neighbour's edge column, 3 rows
    EXPECT_EQ(mask.count(), 9);
    for (int dy = -1; dy <= 1; ++dy) {
        EXPECT_TRUE(mask.marked(wrapTexel(CubeFace::PosX, kSize, 3 + dy, kSize)));
    }
    // A face-corner texel: its 3x3 minus the missing diagonal, over three faces.
    CubeMask corner(kSize);
    corner.mark(CubeFace::PosY, 0, 0);
    corner.dilate();
    EXPECT_EQ(corner.count(), 8);
    EXPECT_EQ(corner.count(CubeFace::PosY), 4);
    int faces = 0;
    for (int f = 0; f < kCubeFaceCount; ++f) {
        faces += corner.count(faceOf(f)) > 0 ? 1 : 0;
    }
    EXPECT_EQ(faces, 3);

    CubeMask fp(kSize);
    fp.markBilinearFootprint(glm::dvec3(0.0, -1.0, 1.0)); // the +Z / -Y edge centre
    EXPECT_GT(fp.count(CubeFace::PosZ), 0);
    EXPECT_GT(fp.count(CubeFace::NegY), 0);
    EXPECT_EQ(fp.count(), fp.count(CubeFace::PosZ) + fp.count(CubeFace::NegY));
    fp.clear();
    EXPECT_EQ(fp.count(), 0);

    EXPECT_THROW(mask.mark(CubeFace::PosX, kSize, 0), ContractViolation);
    EXPECT_THROW(CubeMask(0), ContractViolation);
}

TEST(CubeMapTest, ReflectDirFollowsEquationOneAndIsTotal) {
    // Mirror in the y = 0 plane; the normal's length must not matter.
    EXPECT_EQ(reflectDir({1, -1, 0}, {0, 1, 0}), glm::dvec3(1, 1, 0));
    EXPECT_EQ(reflectDir({1, -1, 0}, {0, 1e300, 0}), glm::dvec3(1, 1, 0));
    EXPECT_EQ(reflectDir({1, -1, 0}, {0, -1e-310, 0}), glm::dvec3(1, 1, 0));
    const glm::dvec3 r = reflectDir({0, 0, -1}, glm::normalize(glm::dvec3(0, 1, 1)));
    EXPECT_NEAR(r.x, 0.0, kRoundTripTolerance);
    EXPECT_NEAR(r.y, 1.0, kRoundTripTolerance);
    EXPECT_NEAR(r.z, 0.0, kRoundTripTolerance);
    // Degenerate normals reflect nothing; a zero incident stays zero.
    EXPECT_EQ(reflectDir({1, 2, 3}, {0, 0, 0}), glm::dvec3(1, 2, 3));
    EXPECT_EQ(reflectDir({1, 2, 3}, {kNan, 0, 1}), glm::dvec3(1, 2, 3));
    EXPECT_EQ(reflectDir({1, 2, 3}, {kInf, 0, 1}), glm::dvec3(1, 2, 3));
    EXPECT_EQ(reflectDir({0, 0, 0}, {0, 1, 0}), glm::dvec3(0, 0, 0));
}

} // namespace
} // namespace speculum
