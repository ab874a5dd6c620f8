#pragma once
// One node's frames: the renderer for the scene, the tile's frustum and warp (nominal on a dome,
// or the measured table the wall config names for this node). FRAME in, FRAME_DONE (and TILE
// when the master captures) out; at SWAP the frame goes to the window.
//
// Owned by the node's main thread (it makes GL calls); must not outlive the GlContext.

#include "speculum/common/expected.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/tile_projection.h"
#include "speculum/node/renderer.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/messages.h"

#include <array>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <memory>
#include <optional>

namespace speculum::warpboard {
class BoardOutput;
}

namespace speculum::node {

class EnvSupply;

struct FrameReply {
    protocol::FrameDoneMsg done;
    std::optional<protocol::TileMsg> tile; // when the FRAME asked for a capture
};

class TileFrames {
public:
    // Makes the renderer and loads the warp. Errors name TileFrames::create or the renderer.
    static Expected<std::unique_ptr<TileFrames>>
    create(Scene scene, const display::RenderSettings& settings, const WallConfig& wall, int nodeId,
           const std::filesystem::path& calibrationDir);

    ~TileFrames();

    // Renders `frame` into the offscreen framebuffer; nothing is shown before present().
    // `writeTilesDir`: also write a captured tile there (if set). `receivedAt`: when the FRAME
    // arrived, what the reply's times count from. Errors name TileFrames::render.
    Expected<FrameReply> render(const protocol::FrameMsg& frame,
                                const std::filesystem::path& writeTilesDir,
                                std::chrono::steady_clock::time_point receivedAt);
    // From now on the frame's env strategy is obeyed (env_supply.h): maps rendered here or
    // received over `channel` (which outlives this) for the strategies that exchange faces.
    // Without it (offline renders) every frame runs the region method.
    void enableEnvSupply(protocol::Channel& channel, int nodeCount, const std::string& sessionKey,
                         std::chrono::milliseconds timeout, std::uint64_t linkRateBitsPerSec);
    // The last rendered frame to the window (1:1 from the top-left).
    void present();

    const Scene& scene() const { return mScene; }
    // The frame number render() last finished; ~0 before the first.
    std::uint64_t lastRendered() const { return mLastRendered; }

private:
    TileFrames(Scene scene, const WallConfig& wall, int nodeId);
    Status applyTransforms(const protocol::FrameMsg& frame);
    // warp_output = "usb:...": upload to the board and stop running warp and colour here; on
    // any failure log it and keep the GPU warp.
    void attachBoard(const WarpOutput& output);
    // The board was unplugged during the show: warp on the GPU again.
    void fallBackToGpu(const std::string& why);
    void measureWholeFaceRate();

    Scene mScene;
    WallConfig mWall;
    int mNodeId;
    std::unique_ptr<Renderer> mRenderer;
    double mWholeFaceRate = 0.0; // P: bytes/s of whole-face generation, timed at scene load
    std::optional<std::array<double, 6>> mFaceShare; // each face's share of that time
    std::unique_ptr<EnvSupply> mSupply;              // after mRenderer, which it references
    std::optional<display::TileProjection> mProjection;
    std::unique_ptr<warpboard::BoardOutput> mBoard; // set while the board applies the warp
    std::uint64_t mLastRendered = ~0ull;
};

} // namespace speculum::node
