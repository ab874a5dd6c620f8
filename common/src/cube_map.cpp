#include "speculum/common/cube_map.h"

#include "speculum/common/check.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

namespace speculum {
namespace {

// GPU rounding between the double coordinate the CPU computes and the float one the shader
// uses: the float direction (2^-24 relative per component), 0.5f / |ma|, the multiply and the
// add each move s by about 1.2e-7 at most, and u = s * size - 0.5 rounds by half an ulp of
// size (6e-8 in s units): under 5e-7 together. 4e-6 is 8x that, still only 0.002 texel at
// size 512, so the footprint grows by a row or column only within a hair of a texel centre.
constexpr double kFootprintSlack = 4e-6;

CubeCoord degenerateCoord() {
    return CubeCoord{CubeFace::PosX, 0.5, 0.5};
}

// Which axis the table picks, with llvmpipe's tie rule: Z if |z| >= max(|x|, |y|), else X if
// |x| > |y|, else Y (lp_build_cube_lookup: as_ge_at = |x| > |y|, ar_ge_as_at = |z| >= max).
// Shared by the double and float paths so that they cannot drift apart.
template <typename T> int majorAxis(T ax, T ay, T az) {
    if (az >= std::max(ax, ay)) {
        return 2;
    }
    return ax > ay ? 0 : 1;
}

// Face and the signed minor coordinates (sc, tc) of the spec table for major axis `axis`.
// `negative` is the major component's sign bit: -0.0 selects the negative face, as on Mesa,
// which ORs the sign bit into the face index.
template <typename T> CubeFace faceAndMinor(int axis, bool negative, T x, T y, T z, T& sc, T& tc) {
    switch (axis) {
    case 0:
        sc = negative ? z : -z;
        tc = -y;
        return negative ? CubeFace::NegX : CubeFace::PosX;
    case 1:
        sc = x;
        tc = negative ? -z : z;
        return negative ? CubeFace::NegY : CubeFace::PosY;
    default:
        sc = negative ? -x : x;
        tc = -y;
        return negative ? CubeFace::NegZ : CubeFace::PosZ;
    }
}

double clamp01(double v) {
    return std::clamp(v, 0.0, 1.0);
}

bool allFinite(glm::dvec3 v) {
    return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

// Below this |ma|, 0.5f / |ma| overflows float (0.5 / FLT_MAX ~ 1.5e-39, a denormal): the GPU
// then gets inf or NaN face coordinates and reads texel 0. The CPU answers in double instead.
constexpr float kMinFloatMajor = 0.5f / FLT_MAX;

} // namespace

CubeCoord cubeCoord(glm::dvec3 dir) {
    if (std::isnan(dir.x) || std::isnan(dir.y) || std::isnan(dir.z)) {
        return degenerateCoord();
    }
    if (!allFinite(dir)) {
        // The limit direction of a vector with infinite components.
        auto limit = [](double v) { return std::isinf(v) ? std::copysign(1.0, v) : 0.0; };
        dir = glm::dvec3(limit(dir.x), limit(dir.y), limit(dir.z));
    }
    if (dir.x == 0.0 && dir.y == 0.0 && dir.z == 0.0) {
        // What llvmpipe reads for a zero vector: the tie rule picks Z, its sign bit the face.
        return CubeCoord{std::signbit(dir.z) ? CubeFace::NegZ : CubeFace::PosZ, 0.5, 0.5};
    }
    const double ax = std::fabs(dir.x);
    const double ay = std::fabs(dir.y);
    const double az = std::fabs(dir.z);
    const int axis = majorAxis(ax, ay, az);
    const double ma = axis == 0 ? dir.x : (axis == 1 ? dir.y : dir.z);
    double sc = 0.0;
    double tc = 0.0;
    const CubeFace face = faceAndMinor(axis, std::signbit(ma), dir.x, dir.y, dir.z, sc, tc);
    // Divide rather than multiply by 1 / |ma|: 1 / 1e-310 overflows, sc / |ma| stays <= 1.
    const double ama = std::fabs(ma);
    return CubeCoord{face, clamp01((sc / ama + 1.0) * 0.5), clamp01((tc / ama + 1.0) * 0.5)};
}

CubeCoord cubeCoord(glm::vec3 dir) {
    if (!std::isfinite(dir.x) || !std::isfinite(dir.y) || !std::isfinite(dir.z)) {
        return cubeCoord(glm::dvec3(dir));
    }
    // llvmpipe does not flush denormals here (CubeMapGLTest: a 1e-39 minor beside a 2e-38
    // major moves the texel), so neither does this.
    const float x = dir.x;
    const float y = dir.y;
    const float z = dir.z;
    const float ax = std::fabs(x);
    const float ay = std::fabs(y);
    const float az = std::fabs(z);
    const int axis = majorAxis(ax, ay, az);
    const float ma = axis == 0 ? x : (axis == 1 ? y : z);
    const float ama = std::fabs(ma);
    if (ama < kMinFloatMajor) {
        return cubeCoord(glm::dvec3(dir));
    }
    float sc = 0.0f;
    float tc = 0.0f;
    const CubeFace face = faceAndMinor(axis, std::signbit(ma), x, y, z, sc, tc);
    // Separate statements, as llvmpipe emits them: a fused multiply-add would round once and
    // move s across a texel boundary now and then.
    const float ima = 0.5f / ama;
    const float sMul = sc * ima;
    const float tMul = tc * ima;
    const float s = sMul + 0.5f;
    const float t = tMul + 0.5f;
    return CubeCoord{face, clamp01(s), clamp01(t)};
}

CubeFace majorFace(glm::dvec3 dir) {
    return cubeCoord(dir).face;
}

glm::dvec3 texelDirection(CubeFace face, double s, double t) {
    const double sc = 2.0 * s - 1.0;
    const double tc = 2.0 * t - 1.0;
    glm::dvec3 d(0.0);
    // The spec table solved for the direction with |ma| = 1.
    switch (face) {
    case CubeFace::PosX:
        d = glm::dvec3(1.0, -tc, -sc);
        break;
    case CubeFace::NegX:
        d = glm::dvec3(-1.0, -tc, sc);
        break;
    case CubeFace::PosY:
        d = glm::dvec3(sc, 1.0, tc);
        break;
    case CubeFace::NegY:
        d = glm::dvec3(sc, -1.0, -tc);
        break;
    case CubeFace::PosZ:
        d = glm::dvec3(sc, -tc, 1.0);
        break;
    case CubeFace::NegZ:
        d = glm::dvec3(-sc, -tc, -1.0);
        break;
    default:
        SPECULUM_CHECK(false) << "texelDirection: invalid face " << static_cast<int>(face);
    }
    return glm::normalize(d);
}

CubeFaceBasis cubeFaceBasis(CubeFace face) {
    // texelDirection's table, read as forward + sc * sAxis + tc * tAxis.
    switch (face) {
    case CubeFace::PosX:
        return {{1, 0, 0}, {0, 0, -1}, {0, -1, 0}};
    case CubeFace::NegX:
        return {{-1, 0, 0}, {0, 0, 1}, {0, -1, 0}};
    case CubeFace::PosY:
        return {{0, 1, 0}, {1, 0, 0}, {0, 0, 1}};
    case CubeFace::NegY:
        return {{0, -1, 0}, {1, 0, 0}, {0, 0, -1}};
    case CubeFace::PosZ:
        return {{0, 0, 1}, {1, 0, 0}, {0, -1, 0}};
    case CubeFace::NegZ:
        return {{0, 0, -1}, {-1, 0, 0}, {0, -1, 0}};
    }
    SPECULUM_CHECK(false) << "cubeFaceBasis: invalid face " << static_cast<int>(face);
    return {};
}

CubeTexel nearestTexel(const CubeCoord& coord, int size) {
    SPECULUM_CHECK(size >= 1) << "nearestTexel: size " << size;
    // s * size is exact in double for a float s and any size below 2^29, so for power-of-two
    // sizes this equals the GPU's float product; NaN cannot reach here (cubeCoord is total).
    auto index = [size](double v) {
        return static_cast<int>(std::clamp(std::floor(v * size), 0.0, size - 1.0));
    };
    return CubeTexel{coord.face, index(coord.s), index(coord.t)};
}

CubeTexel wrapTexel(CubeFace face, int x, int y, int size) {
    SPECULUM_CHECK(size >= 1) << "wrapTexel: size " << size;
    const bool inX = x >= 0 && x < size;
    const bool inY = y >= 0 && y < size;
    if (inX && inY) {
        return CubeTexel{face, x, y};
    }
    SPECULUM_CHECK(x >= -1 && x <= size && y >= -1 && y <= size && (inX || inY))
        << "wrapTexel: (" << x << ", " << y << ") is not one texel across one edge of a " << size
        << " face";
    // The texel centre on the face's plane extended past the edge lies strictly inside the
    // neighbour's pyramid (its minor coordinate is 1 + 1/size > 1 = |ma|); projected onto
    // that face it lands at distance >= 1 / (size + 1) texel from any texel boundary, so
    // double rounding cannot pick the wrong texel.
    const glm::dvec3 dir = texelDirection(face, (x + 0.5) / size, (y + 0.5) / size);
    return nearestTexel(cubeCoord(dir), size);
}

int bilinearFootprint(const CubeCoord& coord, int size, CubeTexel out[kMaxFootprintTexels]) {
    SPECULUM_CHECK(size >= 1) << "bilinearFootprint: size " << size;
    // Columns x0 .. x1 of every u in [u - slack, u + slack], within the one-texel border.
    auto range = [size](double s, int& lo, int& hi) {
        const double uLo = (s - kFootprintSlack) * size - 0.5;
        const double uHi = (s + kFootprintSlack) * size - 0.5;
        lo = std::max(-1, static_cast<int>(std::floor(uLo)));
        hi = std::min(size, static_cast<int>(std::floor(uHi)) + 1);
    };
    int x0 = 0, x1 = 0, y0 = 0, y1 = 0;
    range(coord.s, x0, x1);
    range(coord.t, y0, y1);
    int count = 0;
    auto add = [&](const CubeTexel& texel) {
        if (std::find(out, out + count, texel) == out + count) {
            SPECULUM_CHECK(count < kMaxFootprintTexels) << "bilinearFootprint: overflow";
            out[count++] = texel;
        }
    };
    for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
            const bool inX = x >= 0 && x < size;
            const bool inY = y >= 0 && y < size;
            if (inX || inY) {
                add(wrapTexel(coord.face, x, y, size));
            } else {
                // Past a cube corner: the spec substitutes the texels meeting there.
                const int cx = std::clamp(x, 0, size - 1);
                const int cy = std::clamp(y, 0, size - 1);
                add(CubeTexel{coord.face, cx, cy});
                add(wrapTexel(coord.face, x, cy, size));
                add(wrapTexel(coord.face, cx, y, size));
            }
        }
    }
    return count;
}

glm::dvec3 reflectDir(glm::dvec3 incident, glm::dvec3 normal) {
    if (!allFinite(normal) || !allFinite(incident)) {
        return incident;
    }
    // Scale by the largest component first: squaring 1e300 overflows, 1e-310 underflows.
    const double big = std::max({std::fabs(normal.x), std::fabs(normal.y), std::fabs(normal.z)});
    if (big == 0.0) {
        return incident;
    }
    const glm::dvec3 n = glm::normalize(normal / big);
    return incident - 2.0 * glm::dot(n, incident) * n;
}

CubeMask::CubeMask(int size) : mSize(size) {
    SPECULUM_CHECK(size >= 1) << "CubeMask: size " << size;
    mBits.assign(static_cast<std::size_t>(kCubeFaceCount) * size * size, 0);
}

std::size_t CubeMask::index(CubeFace face, int x, int y) const {
    const int f = static_cast<int>(face);
    SPECULUM_CHECK(f >= 0 && f < kCubeFaceCount && x >= 0 && x < mSize && y >= 0 && y < mSize)
        << "CubeMask: texel (" << f << ", " << x << ", " << y << ") outside a " << mSize << " cube";
    return (static_cast<std::size_t>(f) * mSize + y) * mSize + x;
}

void CubeMask::mark(CubeFace face, int x, int y) {
    mBits[index(face, x, y)] = 1;
}

bool CubeMask::marked(CubeFace face, int x, int y) const {
    return mBits[index(face, x, y)] != 0;
}

std::int64_t CubeMask::count() const {
    return std::count(mBits.begin(), mBits.end(), 1);
}

std::int64_t CubeMask::count(CubeFace face) const {
    const auto begin = mBits.begin() + static_cast<std::ptrdiff_t>(index(face, 0, 0));
    return std::count(begin, begin + static_cast<std::ptrdiff_t>(mSize) * mSize, 1);
}

double CubeMask::fraction() const {
    return static_cast<double>(count()) / static_cast<double>(mBits.size());
}

void CubeMask::markBilinearFootprint(glm::dvec3 dir) {
    CubeTexel texels[kMaxFootprintTexels];
    const int n = bilinearFootprint(cubeCoord(dir), mSize, texels);
    for (int i = 0; i < n; ++i) {
        mark(texels[i]);
    }
}

void CubeMask::dilate() {
    const std::vector<std::uint8_t> before = mBits;
    for (int f = 0; f < kCubeFaceCount; ++f) {
        const auto face = static_cast<CubeFace>(f);
        for (int y = 0; y < mSize; ++y) {
            for (int x = 0; x < mSize; ++x) {
                if (before[index(face, x, y)] == 0) {
                    continue;
                }
                for (int dy = -1; dy <= 1; ++dy) {
                    for (int dx = -1; dx <= 1; ++dx) {
                        const int nx = x + dx;
                        const int ny = y + dy;
                        const bool inX = nx >= 0 && nx < mSize;
                        const bool inY = ny >= 0 && ny < mSize;
                        // Past a corner there is no diagonal texel; its two edge neighbours
                        // are (dx, 0) and (0, dy), marked in this same loop.
                        if (inX || inY) {
                            mark(wrapTexel(face, nx, ny, mSize));
                        }
                    }
                }
            }
        }
    }
}

void CubeMask::clear() {
    std::fill(mBits.begin(), mBits.end(), 0);
}

} // namespace speculum
