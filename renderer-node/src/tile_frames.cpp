#include "tile_frames.h"

#include "env_supply.h"

#include "speculum/common/image.h"
#include "speculum/protocol/frame_packing.h"
#include "speculum/protocol/metric_names.h"
#include "speculum/warpboard/board_output.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

namespace speculum::node {

namespace {

using namespace speculum::protocol;
using Clock = std::chrono::steady_clock;

// How long a node waits at start-up for its warp board to enumerate: a board powered up with
// the node's PC takes about a second; past this the node warps on the GPU.
constexpr std::chrono::milliseconds kBoardWait{3000};

std::uint64_t microsSince(Clock::time_point t0) {
    return static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count());
}

// Environment-map figures, summed over the mirrors this tile shows.
std::vector<MetricMsg> envMetrics(const RenderStats& stats, int texelBytes) {
    double e = 0.0;
    double skipped = 0.0, marked = 0.0, shaded = 0.0, rendered = 0.0, faces = 0.0, pixels = 0.0;
    double faceBytes = 0.0;
    for (const EnvStats& env : stats.env) {
        e += env.e;
        skipped += env.facesSkipped;
        marked += static_cast<double>(env.markedTexels);
        shaded += static_cast<double>(env.shadedTexels);
        rendered += static_cast<double>(env.renderedTexels);
        faces += env.facesRendered;
        pixels += static_cast<double>(env.mirrorPixels);
        faceBytes = static_cast<double>(env.resolution) * env.resolution * texelBytes;
    }
    auto passMs = [&](const char* name) {
        for (const PassTiming& p : stats.passes) {
            if (p.name == name) {
                return p.ran ? static_cast<double>(p.cpuMicros) / 1000.0 : 0.0;
            }
        }
        return 0.0;
    };
    namespace m = protocol::metric;
    std::vector<MetricMsg> out = {{m::kEnvMirrors, static_cast<double>(stats.env.size())},
                                  {m::kEnvE, e},
                                  {m::kEnvFacesSkipped, skipped},
                                  {m::kEnvMarkedTexels, marked},
                                  {m::kEnvShadedTexels, shaded},
                                  {m::kEnvRenderedTexels, rendered},
                                  {m::kEnvFacesRendered, faces},
                                  {m::kRegionMirrorPixels, pixels},
                                  {m::kRegionCpuMs, passMs("region")},
                                  {m::kEnvCpuMs, passMs("env")}};
    if (faceBytes > 0.0) {
        out.push_back({m::kEnvFaceBytes, faceBytes});
        out.push_back({m::kEnvStencilRatio, texelBytes * 8.0 / kStencilBits});
    }
    return out;
}

} // namespace

TileFrames::TileFrames(Scene scene, const WallConfig& wall, int nodeId)
    : mScene(std::move(scene)), mWall(wall), mNodeId(nodeId) {}

Expected<std::unique_ptr<TileFrames>>
TileFrames::create(Scene scene, const display::RenderSettings& settings, const WallConfig& wall,
                   int nodeId, const std::filesystem::path& calibrationDir) {
    std::unique_ptr<TileFrames> frames(new TileFrames(std::move(scene), wall, nodeId));
    auto renderer = Renderer::create(frames->mScene, settings);
    if (!renderer) {
        return renderer.error();
    }
    frames->mRenderer = std::move(renderer.value());
    auto projection = display::TileProjection::create(wall, nodeId, calibrationDir);
    if (!projection) {
        return makeError("TileFrames::create: " + projection.error().message);
    }
    frames->mProjection.emplace(std::move(projection.value()));
    const display::TileProjection& p = *frames->mProjection;
    if (p.warp()) {
        frames->mRenderer->setWarp(*p.warp());
    }
    if (p.colour()) {
        if (auto s = frames->mRenderer->setColourCorrection(*p.colour()); !s) {
            return makeError("TileFrames::create: " + s.error().message);
        }
    }
    const char* applied = !p.warp()                         ? ""
                          : frames->mRenderer->warpActive() ? ": applied"
                                                            : " is the identity: not applied";
    spdlog::info("node {}: {}{}; colour correction {}", nodeId, p.description(), applied,
                 frames->mRenderer->colourActive() ? "applied in the warp pass"
                                                   : "identity: not run");
    for (const ProjectorConfig& projector : wall.projectors) {
        if (projector.id == nodeId && projector.warpOutput.kind == WarpOutput::Kind::Usb) {
            frames->attachBoard(projector.warpOutput);
        }
    }
    frames->measureWholeFaceRate();
    return frames;
}

void TileFrames::attachBoard(const WarpOutput& output) {
    const display::TileProjection& p = *mProjection;
    // A tile without a table (planar, nominal) still needs one on the board: the identity.
    const display::WarpLut warp =
        p.warp() ? *p.warp() : display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight);
    auto tables = warpboard::makeBoardTables(warp, p.colour() ? &*p.colour() : nullptr);
    if (!tables) {
        spdlog::error("node {}: {}; falling back to the GPU warp", mNodeId, tables.error().message);
        return;
    }
    auto board = warpboard::BoardOutput::attach(output, *tables, kBoardWait);
    if (!board) {
        spdlog::error("node {}: warp_output {}: {}; falling back to the GPU warp", mNodeId,
                      formatWarpOutput(output), board.error().message);
        return;
    }
    mBoard = std::move(board.value());
    mRenderer->clearWarp();
    mRenderer->clearColourCorrection();
    mRenderer->setWarpElsewhere(mBoard->note());
    const warpboard::UploadReport& r = mBoard->report();
    spdlog::info("node {}: {} ({}): {}", mNodeId, mBoard->note(), mBoard->board().summary(),
                 r.unchanged ? "it already holds these tables"
                             : "uploaded " + std::to_string(r.bytes) + " bytes in " +
                                   std::to_string(r.chunks) + " chunks, verified");
}

void TileFrames::fallBackToGpu(const std::string& why) {
    spdlog::error("node {}: {}: falling back to the GPU warp", mNodeId, why);
    mBoard.reset();
    mRenderer->setWarpElsewhere("");
    const display::TileProjection& p = *mProjection;
    if (p.warp()) {
        mRenderer->setWarp(*p.warp());
    }
    if (p.colour()) {
        if (auto s = mRenderer->setColourCorrection(*p.colour()); !s) {
            spdlog::error("node {}: {}", mNodeId, s.error().message);
        }
    }
}

// The paper's P is the rate at which a node generates whole environment images. A region
// frame renders parts of faces, where fixed costs weigh more, so P is timed once at scene load:
// the six faces of every mirror, whole, as strategies 1-3 render them. (Written into the maps
// but not marked valid: the region method renders its own texels as usual.)
void TileFrames::measureWholeFaceRate() {
    if (mRenderer->mirrorCount() == 0) {
        return;
    }
    const Frustum f = mProjection->frustum(mScene.cameraAt(0.0));
    (void)mRenderer->renderEnvFaces(0x3Fu, f.nearPlane, f.farPlane); // shaders compile here
    const EnvFaceRenderStats stats = mRenderer->renderEnvFaces(0x3Fu, f.nearPlane, f.farPlane);
    const double bytes = static_cast<double>(stats.facesRendered) * mRenderer->envResolution() *
                         mRenderer->envResolution() * mRenderer->envTexelBytes();
    if (stats.cpuMicros > 0) {
        mWholeFaceRate = bytes / (static_cast<double>(stats.cpuMicros) / 1e6);
    }
    // Each face alone, for the shares: a call's fixed cost (mips, finish) is in every face's
    // time, which only evens the shares out.
    std::array<double, 6> faceMicros{};
    double sum = 0.0;
    for (std::size_t face = 0; face < faceMicros.size(); ++face) {
        faceMicros[face] = static_cast<double>(
            mRenderer->renderEnvFaces(1u << face, f.nearPlane, f.farPlane).cpuMicros);
        sum += faceMicros[face];
    }
    if (sum > 0.0) {
        std::array<double, 6> shares{};
        for (std::size_t face = 0; face < shares.size(); ++face) {
            shares[face] = faceMicros[face] / sum;
        }
        mFaceShare = shares;
    }
}

Status TileFrames::applyTransforms(const FrameMsg& frame) {
    for (const ObjectTransformMsg& t : frame.transforms) {
        if (t.objectIndex >= mScene.objects.size()) {
            return makeError("TileFrames::render: transform for object " +
                             std::to_string(t.objectIndex) + " of " +
                             std::to_string(mScene.objects.size()));
        }
        mRenderer->setModelMatrix(t.objectIndex, unpackMatrix(t.matrix));
    }
    return {};
}

Expected<FrameReply> TileFrames::render(const FrameMsg& frame,
                                        const std::filesystem::path& writeTilesDir,
                                        Clock::time_point receivedAt) {
    const auto t0 = receivedAt;
    // A pass's wall span as offsets from the FRAME's receipt (0, 0: it did not run).
    auto span = [&](PassTimingMsg& msg, Clock::time_point start, Clock::time_point end) {
        if (end > start && start >= t0) {
            msg.startMicros = static_cast<std::uint64_t>(
                std::chrono::duration_cast<std::chrono::microseconds>(start - t0).count());
            msg.wallMicros = static_cast<std::uint64_t>(
                std::chrono::duration_cast<std::chrono::microseconds>(end - start).count());
        }
    };
    if (auto s = applyTransforms(frame); !s) {
        return s.error();
    }
    if (mBoard && mBoard->lost()) {
        fallBackToGpu(mBoard->note() + " was unplugged");
    }
    const Frustum frustum = mProjection->frustum(cameraPoseOf(frame.camera));
    EnvSupplyResult supply;
    const Clock::time_point supplyStart = Clock::now();
    if (mSupply) {
        auto prepared = mSupply->prepare(frame, frustum);
        if (!prepared) {
            return prepared.error();
        }
        supply = std::move(prepared.value());
    }
    const Clock::time_point supplyEnd = Clock::now();
    RenderStats stats = mRenderer->render(frustum, mWall.tileWidth, mWall.tileHeight);
    if (supply.supplied) {
        // Whole maps: the region method's figures (of its last region) do not apply.
        for (EnvStats& env : stats.env) {
            env.e = 1.0;
            env.facesSkipped = 0;
        }
    }

    FrameReply reply;
    reply.done.frameNumber = frame.frameNumber;
    for (const PassTiming& p : stats.passes) {
        if (supply.supplied && p.name == supply.env.name) {
            reply.done.passes.push_back(supply.env);
            span(reply.done.passes.back(), supplyStart, supplyEnd);
            continue;
        }
        reply.done.passes.push_back({p.name, p.ran ? p.cpuMicros : 0, p.note});
        if (p.ran) {
            span(reply.done.passes.back(), p.wallStart, p.wallEnd);
        }
    }
    // One value per name: where another strategy made the maps, its figures (faces rendered
    // here, their CPU time, E) stand instead of the region method's.
    reply.done.metrics = envMetrics(stats, mRenderer->envTexelBytes());
    if (mWholeFaceRate > 0.0) {
        reply.done.metrics.push_back({protocol::metric::kEnvWholeFaceRate, mWholeFaceRate});
    }
    if (mFaceShare) {
        for (std::size_t face = 0; face < mFaceShare->size(); ++face) {
            reply.done.metrics.push_back(
                {protocol::metric::kEnvFaceShare[face], (*mFaceShare)[face]});
        }
    }
    for (const MetricMsg& m : supply.metrics) {
        auto same = std::find_if(reply.done.metrics.begin(), reply.done.metrics.end(),
                                 [&](const MetricMsg& x) { return x.name == m.name; });
        if (same == reply.done.metrics.end()) {
            reply.done.metrics.push_back(m);
        } else if (supply.supplied) {
            same->value = m.value;
        }
    }
    if (frame.captureTile) {
        auto r0 = Clock::now();
        // The master stitches the nominal tiles; what the projector shows (warped) is local.
        ImageRGBA8 image = mRenderer->readbackTile();
        reply.done.passes.push_back({"readback", microsSince(r0), ""});
        span(reply.done.passes.back(), r0, Clock::now());
        if (!writeTilesDir.empty()) {
            auto file = writeTilesDir / ("node" + std::to_string(mNodeId) + ".png");
            if (auto s = writeImage(image, file); !s) {
                spdlog::warn("node {}: {}", mNodeId, s.error().message);
            }
        }
        reply.tile = TileMsg{frame.frameNumber, static_cast<std::uint32_t>(image.width),
                             static_cast<std::uint32_t>(image.height), std::move(image.pixels)};
    }
    reply.done.renderMicros = microsSince(t0);
    reply.done.receivedMicros = static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(t0.time_since_epoch()).count());
    mLastRendered = frame.frameNumber;
    return reply;
}

void TileFrames::enableEnvSupply(Channel& channel, int nodeCount, const std::string& sessionKey,
                                 std::chrono::milliseconds timeout,
                                 std::uint64_t linkRateBitsPerSec) {
    EnvSupply::Options options;
    options.nodeId = mNodeId;
    options.nodeCount = nodeCount;
    options.sessionKey = sessionKey;
    options.timeout = timeout;
    options.linkRateBitsPerSec = linkRateBitsPerSec;
    options.forceUpdate = mRenderer->settings().forceEnvUpdate;
    mSupply = std::make_unique<EnvSupply>(*mRenderer, channel, options);
}

TileFrames::~TileFrames() = default;

void TileFrames::present() {
    mRenderer->present(mWall.tileWidth, mWall.tileHeight);
}

} // namespace speculum::node
