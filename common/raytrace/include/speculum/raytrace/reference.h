#pragma once
// Ray-traced reference image of a view: the pixels the GL renderer (speculum/node/renderer.h)
// draws before the warp, one ray through each pixel centre, with the same shading (mesh.frag,
// surface.glsl, sky.glsl, output.glsl ported to double), except that mirrors show true
// reflections: the reflected ray is traced from the hit point, so the reflection has the
// parallax a cube map rendered from the mirror's centre cannot have. The ground truth for the
// accuracy benchmark (speculum-bench-accuracy) and for tests of the mirror paths.
//
// Policies shared with the GL path, so the two differ only where the cube map approximates:
//  - one bounce: a mirror seen in a mirror shows the sky along its own reflection (what the GL
//    env pass draws for a mirror without its map), including a mirror seen in itself;
//  - the scene is built eye-relative in double, then float (as mesh.vert's matrices are): an
//    object 1e5 units from the origin keeps its precision;
//  - the checker's box filter takes the pixel's footprint from a ray cone: the primary pixel's
//    width, widened after a mirror by the angle between neighbouring pixels' reflections.
// Differences that remain (documented for the tests' tolerances): silhouettes (the rasteriser's
// coverage rule versus one ray per centre hit the same pixels only where the edge does not pass
// within float rounding of the centre), textures (sampled at LOD 0 here; the GPU picks a mip
// level from derivatives) and the GPU's float rounding (one 8-bit step).
//
// Not thread-safe per object; render() uses worker threads of its own.

#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/image.h"
#include "speculum/common/scene.h"

#include <glm/glm.hpp>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

namespace speculum::raytrace {

enum class Reflections {
    // From the hit point (the truth, up to one bounce).
    True,
    // From the mirror's bounding-sphere centre, ignoring the mirror itself: what a cube map of
    // infinite resolution rendered from that centre shows (the GL path minus its sampling).
    FromCentre,
};

struct ReferenceOptions {
    Reflections reflections = Reflections::True;
    int threads = 0; // worker threads; 0: std::thread::hardware_concurrency()
};

struct ReferenceStats {
    std::uint64_t mirrorPixels = 0;
    // Reflections that pointed below the triangle's plane (interpolated normals at grazing
    // angles) and were bent into it, so the ray leaves the surface.
    std::uint64_t bentReflections = 0;
    // Reflected rays that hit their own mirror (a concave mirror, or self-intersection if the
    // origin offset were too small): shown as the sky along their reflection (one bounce).
    std::uint64_t selfHits = 0;
    std::uint64_t nonFinite = 0; // pixels whose colour was not finite (magenta)
};

struct ReferenceImage {
    ImageRGBA8 image;                 // display colours, rows top to bottom (readbackTile's)
    std::vector<std::int32_t> object; // per pixel: object index the centre ray hit, -1: sky
    std::vector<std::uint8_t> mirror; // per pixel: 1 where that object is a mirror
    ReferenceStats stats;
    bool isMirror(int x, int y) const {
        return mirror[static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width) +
                      static_cast<std::size_t>(x)] != 0;
    }
    std::int32_t objectAt(int x, int y) const {
        return object[static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width) +
                      static_cast<std::size_t>(x)];
    }
};

// Origin offset of a reflected ray along the triangle's normal, for a hit point whose
// coordinates and triangle vertices (in the eye-relative frame the scene is built in) are at
// most `magnitude` in absolute value. reference.cpp says why this value.
double selfIntersectionOffset(double magnitude);

class ReferenceRenderer {
public:
    // Builds every object's mesh (procedural or OBJ, as the renderer does) at modelAt(timeSec),
    // loads textures and the probe. Errors name ReferenceRenderer::create and the object or file.
    static Expected<ReferenceRenderer> create(const Scene& scene, double timeSec = 0.0);
    ~ReferenceRenderer();
    ReferenceRenderer(ReferenceRenderer&&) noexcept;
    ReferenceRenderer& operator=(ReferenceRenderer&&) noexcept;

    std::size_t objectCount() const;
    // Object `index`'s model matrix (scene order), as Renderer::setModelMatrix.
    void setModelMatrix(std::size_t index, const glm::dmat4& model);

    // The view through `frustum` at width x height. Contract: width, height >= 1.
    ReferenceImage render(const Frustum& frustum, int width, int height,
                          const ReferenceOptions& options = {}) const;

private:
    ReferenceRenderer();
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

} // namespace speculum::raytrace
