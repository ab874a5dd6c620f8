#pragma once
// CPU reference for cube environment maps: face selection and face coordinates exactly as the
// GPU samples them, texel footprints of NEAREST and seamless LINEAR lookups, and a per-texel
// region mask (the paper's 1-bit stencil "environment-map region", Koike §3.2) for tests and
// the cost model (e = marked / all texels, §5.2).
//
// Face selection follows the OpenGL 4.5 spec §8.13 table. The spec leaves ties between axes
// open; Mesa llvmpipe (gallivm lp_build_cube_lookup, verified by CubeMapGLTest) resolves them
//   Z if |z| >= max(|x|, |y|), else X if |x| > |y|, else Y
// i.e. Z beats Y beats X on equality, and the sign of the major axis is its sign bit, so -0.0
// selects the negative face. Both cubeCoord overloads use that rule.
//
// Plain functions and values; no shared state, safe from any thread.

#include <glm/glm.hpp>

#include <cstdint>
#include <vector>

namespace speculum {

// GL order: GL_TEXTURE_CUBE_MAP_POSITIVE_X + static_cast<int>(face).
enum class CubeFace : int { PosX, NegX, PosY, NegY, PosZ, NegZ };
inline constexpr int kCubeFaceCount = 6;

// Face coordinates in [0, 1]; t = 0 is the first row of GL's face image.
struct CubeCoord {
    CubeFace face = CubeFace::PosX;
    double s = 0.5;
    double t = 0.5;
};

// Face and texel column x / row y (y = 0: first row of GL's face image).
struct CubeTexel {
    CubeFace face = CubeFace::PosX;
    int x = 0;
    int y = 0;
    friend bool operator==(const CubeTexel&, const CubeTexel&) = default;
};

// The face the spec's major-axis table (with Mesa's tie rule above) picks for `dir`.
// Degenerate directions give cubeCoord's documented face.
CubeFace majorFace(glm::dvec3 dir);

// Face and face coordinates of a lookup along `dir` (need not be unit length; any positive
// scale gives the same result). Computed in double: s = (sc / |ma| + 1) / 2, by division so that
// denormal (1e-310) and huge (1e300) components neither overflow nor underflow.
//
// Total, never NaN:
//  - the zero vector (any signs) gives the centre of +Z, or of -Z when z is -0.0: the tie rule
//    picks Z and its sign bit the face, and llvmpipe reads that face's centre texel too.
//  - a NaN component gives {PosX, 0.5, 0.5}: there is no direction, and some face centre keeps
//    callers that index with the result in range. (llvmpipe reads texel index 0 along a NaN
//    face coordinate, on whatever face the NaN compares pick.)
//  - infinite components stand for the limit direction: each ±inf becomes ±1 and the finite
//    components 0, e.g. (inf, 5, 0) -> +X centre. (The GPU agrees while one component is
//    infinite; with two or more, inf * 0 makes a face coordinate NaN, read as texel index 0.)
CubeCoord cubeCoord(glm::dvec3 dir);

// The same lookup computed in float the way llvmpipe does it: float compares, the sign bit,
// ima = 0.5f / |ma|, s = sc * ima + 0.5f (no fused multiply-add), then clamped to [0, 1] (which
// only moves values one ulp outside, where NEAREST clamps to the edge texel anyway).
// Use it to predict which texel the GPU reads for a float direction. Denormals are not flushed
// (neither are they on llvmpipe). Where 0.5f / |ma| would overflow (|ma| < 1.5e-39, all
// components denormal) the GPU reads texel index 0; this answers with cubeCoord(dvec3) instead.
CubeCoord cubeCoord(glm::vec3 dir);

// Unit direction through face coordinates (s, t) of `face`: the inverse of cubeCoord for s, t
// in [0, 1]. Values outside [0, 1] continue the face's plane beyond its edges (wrapTexel uses
// that to step across an edge).
glm::dvec3 texelDirection(CubeFace face, double s, double t);

// The axes of a face in GL's convention, the one texelDirection and cubeCoord use: the
// direction through face coordinates (s, t) is along forward + (2s - 1) sAxis + (2t - 1) tAxis,
// so s grows along sAxis and t (the face image's rows) along tAxis. sAxis x tAxis = -forward
// for every face: a camera looking along `forward` with right = sAxis and up = tAxis renders
// the face with t = 0 at the bottom of its framebuffer (how environment maps are rendered) and
// is a right-handed GL camera.
struct CubeFaceBasis {
    glm::dvec3 forward;
    glm::dvec3 sAxis;
    glm::dvec3 tAxis;
};
CubeFaceBasis cubeFaceBasis(CubeFace face);

// Texel a NEAREST lookup reads: x = clamp(floor(s * size), 0, size - 1), y likewise from t.
CubeTexel nearestTexel(const CubeCoord& coord, int size);

// Maps (x, y), at most one texel outside face `face` in one of x or y (not both: at a corner no
// texel exists; see bilinearFootprint), to the texel seamless filtering reads there (GL 4.5
// §8.13.1): the edge texel of the neighbouring face. In-range (x, y) is returned unchanged.
// Derived from directions (texel centre -> direction on the face's extended plane ->
// cubeCoord), not from an edge table, so it agrees with face selection by construction.
CubeTexel wrapTexel(CubeFace face, int x, int y, int size);

// Upper bound on bilinearFootprint's result count: 3 x 3 texels when the coordinate slack
// (below) straddles a texel centre in both directions.
inline constexpr int kMaxFootprintTexels = 9;

// The texels a GL_LINEAR seamless-cube lookup at `coord` may read (u = s * size - 0.5,
// x0 = floor(u), x1 = x0 + 1, likewise v), texels beyond an edge mapped to the neighbour face.
// Conservative in two ways:
//  - u and v are widened by a slack covering float rounding on the GPU (see cube_map.cpp), so
//    a lookup whose float coordinates land a hair on the other side of a texel centre is
//    still covered;
//  - at a cube corner, where the spec replaces the missing fourth texel by (implementation
//    choice) one of or the average of the three that meet there, all three are included.
// Writes distinct texels to `out` and returns their count (1..kMaxFootprintTexels).
int bilinearFootprint(const CubeCoord& coord, int size, CubeTexel out[kMaxFootprintTexels]);

// Reflection of incident direction e about normal n: r = e - 2 (n.e) n, n normalised first
// (paper eq. 1). A zero-length or non-finite normal returns e unchanged: a degenerate normal
// reflects nothing rather than spreading NaN into the region pass. A zero incident returns the
// zero vector (reflecting nothing is nothing), which cubeCoord treats as degenerate.
glm::dvec3 reflectDir(glm::dvec3 incident, glm::dvec3 normal);

// One flag per texel of a size x size cube map: the paper's stencil region, on the CPU.
class CubeMask {
public:
    explicit CubeMask(int size);

    int size() const { return mSize; }
    void mark(CubeFace face, int x, int y);
    void mark(const CubeTexel& texel) { mark(texel.face, texel.x, texel.y); }
    bool marked(CubeFace face, int x, int y) const;
    bool marked(const CubeTexel& texel) const { return marked(texel.face, texel.x, texel.y); }
    std::int64_t count() const;
    std::int64_t count(CubeFace face) const;
    // The paper's efficiency e = count / (6 size^2): 0 = nothing needed, 1 = the whole map.
    double fraction() const;
    // Marks what a LINEAR seamless lookup along `dir` reads (bilinearFootprint).
    void markBilinearFootprint(glm::dvec3 dir);
    // Grows the region by one texel in all 8 directions, across face edges the way seamless
    // filtering reads them (a 3x3 kept within a face misses the neighbour's edge texels). At a
    // cube corner the diagonal neighbour does not exist; its two edge neighbours are marked.
    void dilate();
    void clear();

private:
    std::size_t index(CubeFace face, int x, int y) const;

    int mSize;
    std::vector<std::uint8_t> mBits;
};

} // namespace speculum
