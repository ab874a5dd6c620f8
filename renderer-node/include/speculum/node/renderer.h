#pragma once
// Draws one view of a scene into an offscreen framebuffer: sky (procedural or HDR probe),
// depth-tested opaque objects with Lambert shading + sky ambient + sun, mirrors reflecting their
// dynamic cube environment map, generated only in the region the tile samples (env_map.h).
// Needs a current GL context (GlContext) on the calling thread.

#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/image.h"
#include "speculum/common/mesh.h"
#include "speculum/common/scene.h"
#include "speculum/display/render_settings.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"

#include <glm/glm.hpp>

#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace speculum::node {

using display::EnvFilter;
using display::EnvFormat;
using display::RegionMode;
using display::RenderSettings;

// A cube-map texel is display::envTexelBytes(RenderSettings::envFormat) bytes; the region's
// stencil has 8 bits. Their ratio is the paper's s (pixel size / stencil size).
inline constexpr int kStencilBits = 8;

struct EnvStats {
    std::string object;
    int resolution = 0;
    double e = 0.0;                   // region texels / (6 res^2) for the chosen granularity
    int facesSkipped = 0;             // faces with no region texel: not rendered at all
    std::uint64_t markedTexels = 0;   // texels in the (texel-granularity) region
    std::uint64_t shadedTexels = 0;   // environment fragments shaded this frame (occlusion query)
    std::uint64_t renderedTexels = 0; // region texels rendered this frame (new or invalidated)
    int facesRendered = 0;            // faces drawn into this frame
    std::uint64_t mirrorPixels = 0;   // mirror pixels the region pass examined this frame
    bool regionUpdated = false;
    // The reduced-rate guess was drawn this frame; false where the last one was kept for this
    // view (only objects it leaves out moved) or checked (the view barely moved).
    bool guessDrawn = false;
    // The region was guessed from the last view and this view reached texels the map did not
    // hold: they were rendered and the mirror shaded again.
    bool regionMissed = false;
    bool mapUpdated = false;
};

// Pass times are process CPU time (CLOCK_PROCESS_CPUTIME_ID, every thread of the node, llvmpipe's
// rasteriser threads included) up to glFinish: on a CPU rasteriser that is the work the pass
// cost, and unlike wall time it does not grow when other processes share the cores. Where the
// driver's timer queries measure a real GPU, gpuMicros holds GL_TIME_ELAPSED; on llvmpipe it
// stays 0 (its timer queries time the command stream, not the rasterisation).
struct PassTiming {
    std::string name;
    std::uint64_t gpuMicros = 0; // GL timer query; 0: not measured (software rasteriser)
    std::uint64_t cpuMicros = 0;
    std::string note; // why a pass was skipped, if it was
    bool ran = true;
    // When it ran, on the steady clock (both default when it did not): the node's timeline.
    std::chrono::steady_clock::time_point wallStart{};
    std::chrono::steady_clock::time_point wallEnd{};
};

struct RenderStats {
    std::vector<PassTiming> passes;
    std::vector<EnvStats> env; // one per mirror visible in this view
    std::uint64_t drawCalls = 0;
    std::uint64_t triangles = 0;
    // Process CPU time of the whole render() call, glFinish included.
    std::uint64_t totalCpuMicros = 0;

    // Process CPU ms of the pass `name`; 0 when it did not run or is not in this render.
    double passCpuMs(const std::string& name) const {
        for (const PassTiming& p : passes) {
            if (p.name == name) {
                return p.ran ? static_cast<double>(p.cpuMicros) / 1000.0 : 0.0;
            }
        }
        return 0.0;
    }
};

// Cost of Renderer::renderEnvFaces: process CPU time (CLOCK_PROCESS_CPUTIME_ID, glFinish
// included: on llvmpipe the rasterisation runs in this process's threads at the flush).
struct EnvFaceRenderStats {
    std::uint64_t cpuMicros = 0;
    int facesRendered = 0; // faces x mirrors
};

class Renderer {
public:
    ~Renderer();
    Renderer(const Renderer&) = delete;
    Renderer& operator=(const Renderer&) = delete;

    // Builds meshes (procedural / OBJ), uploads them, loads textures and the probe. Errors name
    // the object or file that failed.
    static Expected<std::unique_ptr<Renderer>> create(const Scene& scene,
                                                      const RenderSettings& settings = {});
    const RenderSettings& settings() const;

    // Objects in scene order; `index` below counts in this order.
    std::size_t objectCount() const;
    // Overrides object `index`'s model matrix (animation from the master).
    void setModelMatrix(std::size_t index, const glm::dmat4& model);
    // Replaces object `index`'s mesh (dynamic geometry; tests feed degenerate meshes).
    void setMesh(std::size_t index, const Mesh& mesh);

    // Renders the view into the internal framebuffer (resized to width x height as needed):
    // opaque pass (depth LESS, no culling), then the sky where the depth is still clear (LEQUAL
    // at the far plane). Waits for the GPU (glFinish) so the pass timings are final;
    // stats.passes are "opaque" then "sky", in the order they ran.
    RenderStats render(const Frustum& frustum, int width, int height);

    // The projector's geometric warp, applied after the tile is rendered (the PA99's job).
    // An identity table (planar wall, ideal projector) is not applied at all: the pass is
    // skipped and the stats say so. Contract: finite table of at least 1x1.
    void setWarp(const display::WarpLut& lut);
    void clearWarp();
    bool warpActive() const;
    // The projector's photometric correction (blend and black maps, gamut matrix, inverse
    // transfer), applied inside the warp pass; it needs a warp (a dome projector). An identity
    // correction is not run at all: stats.passes lists "colour" as not run. Errors: the
    // shader variant failed to build. Contract: checkValid, the warp's projector size.
    Status setColourCorrection(const display::ColourCorrection& correction);
    void clearColourCorrection();
    bool colourActive() const;
    // Non-empty: warp and colour run after the graphics card (a USB warp board), so neither
    // pass runs here and both report `why` ("warp on USB board ABC123"). The caller clears the
    // warp and colour; empty: they run here again once set.
    void setWarpElsewhere(const std::string& why);

    // Pixels of the last render as the projector shows them (warped if a warp is set), rows
    // top to bottom.
    ImageRGBA8 readback();
    // The rendered tile before the warp.
    ImageRGBA8 readbackTile();

    // Copies the last render to the default framebuffer (window mode), 1:1.
    void present(int windowWidth, int windowHeight);

    // ---- Whole maps made outside render(): the face exchange and strategy 3 (Koike §5.2;
    // env_exchange.cpp). Mirrors are counted 0..mirrorCount()-1 in scene order, the same on
    // every node of a cluster.
    std::size_t mirrorCount() const;
    int envResolution() const;
    // Bytes of one texel of readEnvFace (display::envTexelBytes of the settings' format).
    int envTexelBytes() const;
    // Hash of every object's current transform: what every map depends on. Nodes given the
    // same transforms compute the same key, so they agree without talking whether a map must
    // be redone.
    std::uint64_t envKey();
    // The mirrors whose bounds reach into `view` (as render() decides it).
    std::vector<std::size_t> mirrorsInView(const Frustum& view);
    // Renders the faces in `faceMask` (bit f: face f, GL order) of every mirror in `mirrors`
    // (empty: every mirror of the scene, whether this tile shows it or not) in full, no region,
    // with the current transforms, exactly as render() would generate them with region mode
    // full. `nearPlane`/`farPlane`: the tile frustum's, as render() uses.
    EnvFaceRenderStats renderEnvFaces(std::uint32_t faceMask, double nearPlane, double farPlane,
                                      const std::vector<std::size_t>& mirrors = {});
    // Face `face` of mirror `mirror`'s map (level 0) in the cube's own format, so lossless:
    // RGBA16F as GL_HALF_FLOAT, RGBA8 as its sRGB-encoded bytes; envResolution()^2 *
    // envTexelBytes() bytes, rows bottom to top.
    std::vector<std::uint8_t> readEnvFace(std::size_t mirror, int face);
    // The reverse of readEnvFace. Contract: texels.size() == envResolution()^2 *
    // envTexelBytes(). With env_filter mipmap the levels above 0 are made by
    // markEnvMapComplete.
    void uploadEnvFace(std::size_t mirror, int face, std::span<const std::uint8_t> texels);
    // Mirror `mirror`'s map is complete for the current transforms (renderEnvFaces and
    // uploadEnvFace made all six faces): it is sampled, and the region method's update keys
    // know it.
    void markEnvMapComplete(std::size_t mirror);
    // Until called again: the maps are made outside render() (the caller made the ones this
    // tile samples), so render() runs neither the region nor the env pass; `why` (non-empty) is
    // the note those passes report. Empty: render() makes the maps itself (the region method).
    void setEnvMapsSupplied(const std::string& why);

private:
    struct EnvBridge; // env_map.h
    EnvBridge envBridge();
    Renderer();
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

} // namespace speculum::node
