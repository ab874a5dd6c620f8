#pragma once
// How a node renders: the environment-map region granularity and the render settings the
// master sends every node in CONFIG. One definition, parsed and serialised here, so master,
// node and benchmarks agree on names, ranges and defaults.

#include "speculum/common/expected.h"

#include <array>
#include <string>

namespace speculum::display {

// How finely each node identifies the environment-map region its tile samples (the paper's
// method and its coarser variants). Full = no region at all: every face rendered whole (the
// paper's strategy 3, and the reference the region map must equal pixel for pixel).
enum class RegionMode { Texel, Block8, Block16, Block64, FaceBox, WholeFace, Full };
const char* regionModeName(RegionMode mode);
Expected<RegionMode> parseRegionMode(const std::string& name);
// "texel|block8|...|full": for command-line help.
std::string regionModeList(const char* separator = "|");

// Cube face size limits: 16 texels is the least that still makes a recognisable reflection;
// 4096 is the most any GL 4.5 driver must support for cube maps at these formats.
constexpr int kMinEnvResolution = 16;
constexpr int kMaxEnvResolution = 4096;
constexpr int kMaxEnvShaderCost = 100000;
// The region guess's sample step (a power of two): 1 identifies the region at the tile's full
// rate before the map is made; 2..16 guess it from one sample per step x step block of the tile
// and verify it in the mirrors' shading (renderer-node/src/env_map.h).
constexpr int kMaxRegionSampleStep = 16;
// The warp pass's mesh spacing (projector px): 0 applies the table per pixel; 8..64 sample it
// every N pixels and let the GPU interpolate between the samples (display::warpMesh).
constexpr int kMaxWarpMesh = 64;

// Who keeps each mirror's cube map current across the cluster: the paper's four strategies
// (Koike §5.2) plus the variant of strategy 3 most engines use, and a model-driven choice.
//   Broadcast         1: one node renders all six faces and sends them to every other node;
//   Split             2: node i renders face i (modulo the node count) and they exchange;
//   Local             3 as the paper counts it: every node renders all six faces itself,
//                        whether its tile shows the mirror or not;
//   LocalMirrorTiles  3, but only nodes whose tile shows the mirror render its map;
//   Region            4: each node renders only the region its tile samples (`region` below);
//   Auto              the master predicts each strategy's cost from measured inputs and runs
//                        the cheapest, re-deciding when the inputs change.
enum class EnvStrategy { Broadcast, Split, Local, LocalMirrorTiles, Region, Auto };
const char* envStrategyName(EnvStrategy strategy);
// Whether the strategy carries cube faces between nodes (broadcast and split); Auto is a choice,
// not a strategy that runs, and exchanges nothing itself.
constexpr bool exchangesFaces(EnvStrategy strategy) {
    return strategy == EnvStrategy::Broadcast || strategy == EnvStrategy::Split;
}
// The node that renders cube face `face` (0..5) for the others under an exchanging strategy, of
// nodes 0..nodeCount-1: node 0 all six under broadcast, face % nodeCount under split. The nodes
// and the cost model both follow it.
constexpr int faceProducer(EnvStrategy strategy, int face, int nodeCount) {
    return strategy == EnvStrategy::Broadcast ? 0 : face % nodeCount;
}
Expected<EnvStrategy> parseEnvStrategy(const std::string& name);
std::string envStrategyList(const char* separator = "|");

// How each mirror's cube map stores radiance: what the accuracy study trades against time.
//   Rgba16F  half float, 8 bytes a texel: radiance above 1 (the sun) survives to the tone mapping;
//   Rgba8    GL_SRGB8_ALPHA8, 4 bytes a texel: linear radiance sRGB-encoded on write (the
//            precision stays near black, where 8 linear bits band) and decoded by the sampler;
//            radiance above 1 clips to 1.
enum class EnvFormat { Rgba16F, Rgba8 };
const char* envFormatName(EnvFormat format);
Expected<EnvFormat> parseEnvFormat(const std::string& name);
std::string envFormatList(const char* separator = "|");
// Bytes of one cube-map texel in `format`: the face exchange's payload and the paper's s
// (pixel size / stencil size) follow it.
constexpr int envTexelBytes(EnvFormat format) {
    return format == EnvFormat::Rgba8 ? 4 : 8;
}

// How the mirrors sample their maps.
//   Linear  level 0 only, bilinear (GL_LINEAR);
//   Mipmap  a full mip chain, made after the faces are rendered, sampled trilinearly at the LOD
//           the reflection vector's screen derivatives give. The region method marks each
//           lookup's LOD footprint (identified at the full rate), or makes the whole map where
//           the face size is not a power of two (README, environment-map format and filter).
enum class EnvFilter { Linear, Mipmap };
const char* envFilterName(EnvFilter filter);
Expected<EnvFilter> parseEnvFilter(const std::string& name);
std::string envFilterList(const char* separator = "|");

struct RenderSettings {
    EnvStrategy envStrategy = EnvStrategy::Region;
    RegionMode region = RegionMode::Texel;
    int envResolution = 256; // cube face size in texels
    // Re-identify the region and regenerate the map every frame even when nothing changed
    // (benchmarks measure the passes this way).
    bool forceEnvUpdate = false;
    // Extra work per environment-map fragment (loop iterations), standing in for an expensive
    // environment shader (the paper's setting); 0 = the scene's own shading.
    int envShaderCost = 0;
    // 8: on llvmpipe the guess (one sample per 8 x 8 pixels, plus the hard edges) costs a
    // fraction of a full-rate pass, and its misses are rare and repaired (README, region method).
    int regionSampleStep = 8;
    // With a sample step above 1 the mirrors' shading checks its own lookups against the valid
    // texels (their alpha); true instead writes every lookup's texel, reads them back and marks
    // the exact region on the CPU: slower, kept to compare and for an exact e.
    bool regionVerifyTexels = false;
    EnvFormat envFormat = EnvFormat::Rgba16F;
    EnvFilter envFilter = EnvFilter::Linear;
    // 0 = the warp table per pixel. N = 8 | 16 | 32 | 64: one mesh vertex every N projector
    // pixels, drawn as a triangle mesh (README "Warp mesh": the error it adds and its cost).
    int warpMesh = 0;

    friend bool operator==(const RenderSettings&, const RenderSettings&) = default;
};
// Named points of the accuracy/time trade-off, chosen from the Pareto front speculum-bench-
// accuracy measured on the default dome scene (README, "Accuracy versus time"). Each is a
// complete RenderSettings (qualityPresetSettings), the one definition; explicit keys and
// command-line flags override a preset's values.
//   fast      a coarse map (128), whole: the least time for an error near the front's knee;
//   balanced  the defaults (256, the region method);
//   exact     the most accurate map measured (512 with a mip chain, whole).
enum class QualityPreset { Fast, Balanced, Exact };
inline constexpr std::array<QualityPreset, 3> kQualityPresets{
    QualityPreset::Fast, QualityPreset::Balanced, QualityPreset::Exact};
const char* qualityPresetName(QualityPreset preset);
Expected<QualityPreset> parseQualityPreset(const std::string& name);
std::string qualityPresetList(const char* separator = "|");
RenderSettings qualityPresetSettings(QualityPreset preset);

// Parses a [render] TOML table: quality = "fast" | "balanced" | "exact" (the preset's values,
// then the explicit keys below override them), env_strategy = "broadcast" | "split" | "local" |
// "local_mirror_tiles" | "region" | "auto", region = "texel" | "block8" | "block16" | "block64" |
// "face_box" | "whole_face" | "full", env_resolution = 16..4096, force_env_update,
// env_shader_cost = 0..100000, region_sample_step = 1 | 2 | 4 | 8 | 16, region_verify_texels,
// env_format = "rgba16f" |
// "rgba8", env_filter = "linear" | "mipmap", warp_mesh = 0 | 8 | 16 | 32 | 64. Unknown keys are
// errors.
Expected<RenderSettings> parseRenderSettings(const std::string& toml);
// The same with the preset `quality` chosen by the caller (a command-line --quality), used
// instead of the table's own `quality` key; the explicit keys still override it.
Expected<RenderSettings> parseRenderSettings(const std::string& toml, QualityPreset quality);
// Whether `spacing` is a warp_mesh value (0, 8, 16, 32, 64); the error says which are.
Status checkWarpMesh(int spacing);
// The [render] table parseRenderSettings reads back to the same settings.
std::string renderSettingsToToml(const RenderSettings& settings);

} // namespace speculum::display
