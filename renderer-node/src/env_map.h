#pragma once
// One mirror's dynamic cube environment map and the paper's region identification for it
// (Koike, "Environment Mapping with Priorly Identifying Region", steps 1-6). Private to the
// renderer; every call needs the node's GL context current on the calling thread.
//
// Per frame, for a mirror visible in the tile:
//   region pass  the renderer draws the tile once with mesh.frag in mode 1 (reflection vector +
//                mirror slot into an RGBA32F attachment, depth-tested against the whole scene);
//                identifyRegion() then marks the nearest cube texel of every such pixel
//                (region_mark.comp), widens the marks to the bilinear footprint across face
//                edges (region_dilate.comp, over each face's marked bounds only) and reads
//                back per-face bounds and counts (steps 2 and 3: faces with no mark are culled);
//   generation   generate() renders the environment only into surviving faces, with a scissor
//                to the marked bounds and the stencil test EQUAL 1 after a cheap stencil set-up
//                (region_stencil.frag); the environment shader has no discard, so texels outside
//                the region cost no fragment shading (step 4);
//   shading      the renderer samples the map as usual (step 5).
// Update policy (step 6): the region is re-identified only when its key (view, every object's
// transform, settings) changes, the map regenerated only when the region or the environment
// changed; a static scene does no environment work after its first frame.

#include "speculum/common/frustum.h"
#include "speculum/node/renderer.h"

#include <epoxy/gl.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>

namespace speculum::node {

struct EnvPrograms {
    GLuint mark = 0;
    GLuint dilate = 0;
    GLuint stencil = 0;
    GLuint emptyVao = 0; // core profile draws need a VAO even for gl_VertexID-only triangles
};

class EnvProbe {
public:
    EnvProbe(std::size_t object, int slot, std::string name, const RenderSettings& settings);
    ~EnvProbe();
    EnvProbe(const EnvProbe&) = delete;
    EnvProbe& operator=(const EnvProbe&) = delete;

    std::size_t object() const { return mObject; }
    int slot() const { return mSlot; }
    GLuint cubeTexture() const { return mCube; }
    bool hasMap() const { return mHaveMap; }

    bool regionWanted(std::uint64_t regionKey, bool force) const;
    // Region of this frame from the reflection attachment (step 2-3). Updates the stats.
    void identifyRegion(const EnvPrograms& programs, GLuint reflectionTexture,
                        std::uint64_t regionKey, EnvStats& stats);
    bool mapWanted(std::uint64_t envKey, bool force) const;
    // Renders the environment into the region (step 4). `drawEnvironment` draws everything but
    // this mirror, plus the sky, in linear radiance, for the given face frustum.
    void generate(const EnvPrograms& programs, const glm::dvec3& center, double nearPlane,
                  double farPlane, std::uint64_t envKey,
                  const std::function<void(const Frustum&)>& drawEnvironment, EnvStats& stats);
    void fillStats(EnvStats& stats) const;

private:
    void computeCoverage();

    std::size_t mObject;
    int mSlot;
    std::string mName;
    RenderSettings mSettings;
    int mRes;
    int mBlock; // 0: texel granularity

    GLuint mCube = 0;
    GLuint mDepthStencil = 0;
    GLuint mFbo = 0;
    GLuint mMarks = 0;
    GLuint mRegion = 0;
    GLuint mBlocks = 0;
    GLuint mBounds = 0;
    GLuint mCounts = 0;
    GLuint mSamplesQuery = 0;

    bool mHaveRegion = false;
    bool mHaveMap = false;
    std::uint64_t mRegionKey = 0;
    std::uint64_t mEnvKey = 0;
    std::uint64_t mRegionVersion = 0;
    std::uint64_t mMapRegionVersion = ~0ull;

    // Result of the last region identification.
    std::array<bool, 6> mFaceOn{};
    std::array<glm::ivec4, 6> mRect{}; // x0, y0, x1, y1 inclusive
    std::array<std::uint32_t, 6> mRegionTexels{};
    std::array<std::uint32_t, 6> mRegionBlocks{};
    double mE = 1.0;
    std::uint64_t mShadedTexels = 0;
};

// Frustum of cube face `face` (GL order +X -X +Y -Y +Z -Z) seen from `center`: 90 degrees,
// oriented so that rendering into that face's layer matches GL's (s, t) convention.
Frustum cubeFaceFrustum(int face, const glm::dvec3& center, double nearPlane, double farPlane);

} // namespace speculum::node
