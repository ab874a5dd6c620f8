#pragma once
// One mirror's dynamic cube environment map and the paper's region identification for it
// (Koike, "Environment Mapping with Priorly Identifying Region", steps 1-6). Private to the
// renderer; every call needs the node's GL context current on the calling thread.
//
// Per frame, for a mirror visible in the tile:
//   region pass  the renderer lays down the tile's depth (whole scene, no colour), then calls
//                beginMarking() and draws the mirror again with region_mark.frag, depth test
//                EQUAL and early fragment tests: each visible mirror fragment marks the nearest
//                cube texel of its reflection vector, plus 16x16-texel bounds cells (and k x k
//                blocks) touched by the one-texel widening; endMarking() reads the tiny bounds
//                image back: faces with no mark are culled (steps 2 and 3);
//   generation   generate() sets the stencil of each surviving face inside its bounds with
//                region_stencil.frag, which widens the marks to the bilinear footprint across
//                face edges (a 3x3 gather per cube texel), then renders the environment with
//                stencil EQUAL 1; the environment shader has no discard, so texels outside the
//                region cost no fragment shading (step 4);
//   shading      the renderer samples the map as usual (step 5).
// Update policy (step 6): the region is re-identified only when its key (view, every object's
// transform, settings) changes, the map regenerated only when the region or the environment
// changed; a static scene does no environment work after its first frame.

#include <epoxy/gl.h>

#include "gl_handle.h"

#include "speculum/common/frustum.h"
#include "speculum/node/renderer.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

namespace speculum::node {

// Names owned by the renderer, lent to every probe.
struct EnvPrograms {
    GLuint mark = 0; // mesh.vert + region_mark.frag
    GLuint stencil = 0;
    GLuint emptyVao = 0; // core profile draws need a VAO even for gl_VertexID-only triangles
};

class EnvProbe {
public:
    EnvProbe(std::size_t object, int slot, std::string name, const RenderSettings& settings);
    EnvProbe(const EnvProbe&) = delete;
    EnvProbe& operator=(const EnvProbe&) = delete;

    std::size_t object() const { return mObject; }
    int slot() const { return mSlot; }
    GLuint cubeTexture() const { return mCube.get(); }
    bool hasMap() const { return mHaveMap; }

    bool regionWanted(std::uint64_t regionKey, bool force) const;
    // Clears the marks and binds them for region_mark.frag (bound as programs.mark).
    void beginMarking(const EnvPrograms& programs);
    // After the mirror's marking draw: bounds, culled faces (steps 2-3). Updates the stats.
    void endMarking(std::uint64_t regionKey, EnvStats& stats);
    bool mapWanted(std::uint64_t envKey, bool force) const;
    // Renders the environment into the region (step 4). `drawEnvironment` draws everything but
    // this mirror, plus the sky, in linear radiance, for the given face frustum.
    void generate(const EnvPrograms& programs, const glm::dvec3& center, double nearPlane,
                  double farPlane, std::uint64_t envKey,
                  const std::function<void(const Frustum&)>& drawEnvironment, EnvStats& stats);
    void fillStats(EnvStats& stats) const;

    // ---- Whole faces made outside the region method (env_exchange.cpp).
    // Renders face `face` in full (no region, no stencil), as generate() does in region mode
    // full, and leaves the framebuffer bound.
    void renderFullFace(int face, const glm::dvec3& center, double nearPlane, double farPlane,
                        const std::function<void(const Frustum&)>& drawEnvironment);
    // RGBA16F texels of one face, res^2 * 8 bytes, rows bottom to top.
    std::vector<std::uint8_t> readFace(int face) const;
    void uploadFace(int face, std::span<const std::uint8_t> texels);
    // The map is complete for `envKey` (every face made by the two above): it is sampled, and
    // the region method's update keys know it, so a later region frame redoes what changed.
    void markComplete(std::uint64_t envKey);
    int resolution() const { return mRes; }

private:
    void computeCoverage();

    std::size_t mObject;
    int mSlot;
    std::string mName;
    RenderSettings mSettings;
    int mRes;
    int mBlock; // 0: texel granularity

    gl::Texture mCube;
    gl::Renderbuffer mDepthStencil;
    gl::Framebuffer mFbo;
    gl::Texture mMarks;  // nearest-texel marks, res x res x 6
    gl::Texture mCoarse; // 16x16-texel cells touched by the widened marks: the bounds
    gl::Texture mBlocks; // k x k blocks touched (block granularities)
    gl::Query mSamplesQuery;
    int mCoarseSize = 0;

    bool mHaveRegion = false;
    bool mHaveMap = false;
    std::uint64_t mRegionKey = 0;
    std::uint64_t mEnvKey = 0;
    std::uint64_t mRegionVersion = 0;
    std::uint64_t mMapRegionVersion = ~0ull;

    // Result of the last region identification.
    std::array<bool, 6> mFaceOn{};
    std::array<glm::ivec4, 6> mRect{};            // x0, y0, x1, y1 inclusive
    std::array<std::uint64_t, 6> mRegionTexels{}; // stencil texels set, per face
    double mE = 1.0;
    std::uint64_t mShadedTexels = 0;
};

struct Renderer::EnvBridge {
    std::vector<EnvProbe*> probes; // in scene order: the cluster's mirror index
    const EnvPrograms* programs = nullptr;
    std::uint64_t envKey = 0;
    std::function<glm::dvec3(const EnvProbe&)> center;
    std::function<bool(const EnvProbe&, const Frustum&)> inView;
    // Everything but the probe's mirror, plus the sky, in linear radiance, for a face frustum;
    // sets the GL state it needs.
    std::function<void(const EnvProbe&, const Frustum&)> drawEnvironment;
    std::string* supplied = nullptr; // Impl::envSupplied
};

// Frustum of cube face `face` (GL order +X -X +Y -Y +Z -Z) seen from `center`: 90 degrees,
// oriented by cubeFaceBasis (common/cube_map.h) so that rendering into that face's layer
// matches GL's (s, t) convention.
Frustum cubeFaceFrustum(int face, const glm::dvec3& center, double nearPlane, double farPlane);

} // namespace speculum::node
