#pragma once
// The run's frames: per frame, FRAME (camera and moving objects at the frame's time) to every
// node, then FRAME_DONE (and TILE, when capturing) from every one within the frame timeout,
// then the swap barrier: SWAP to all at once. Measures render and barrier wait per node.
//
// Threads: runs on the thread that owns the Cluster.

#include "cluster.h"

#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/scene.h"
#include "speculum/display/render_settings.h"
#include "speculum/master/cost_model.h"
#include "speculum/master/stats.h"

#include <cstdint>
#include <optional>
#include <vector>

namespace speculum::master {

class FrameLoop {
public:
    // Keeps references: the cluster (joined) and the scene outlive the loop. `render`: the
    // settings the nodes got (their env strategy is the run's).
    FrameLoop(Cluster& cluster, const Scene& scene, const display::RenderSettings& render = {});

    // The one place the master decides who keeps the mirrors' maps current in frame `number`
    // (it goes out in that FRAME, and the nodes obey it). Never Auto: auto resolves to the cost
    // model's pick for the frame (the overload below), the region method before any.
    display::EnvStrategy strategyForFrame(std::uint64_t number) const;
    // Test hook: frame k runs cycle[k mod size] (MasterOptions::strategyCycle); empty: off.
    void setStrategyCycle(std::vector<display::EnvStrategy> cycle) { mCycle = std::move(cycle); }

    // One frame behind the barrier. Errors name FrameLoop::frame, the frame and the node: lost,
    // failed (its reason), out of turn, a tile of the wrong size, timed out (naming the late
    // nodes), or a stop request.
    Expected<FrameStats> frame(std::uint64_t number, bool capture);

    // `auto`: the strategy the next frame runs, chosen by the cost model from the running
    // medians of the frames so far (with hysteresis: StrategyChooser). It is logged when it
    // changes, recorded in that frame's stats and sent to the nodes in FRAME.
    display::EnvStrategy strategyForFrame(const RunStats& soFar, int envResolution);

    // The tiles of the last frame captured (empty before one; a failed capture leaves the
    // tiles that had come in and empty images for the rest).
    const std::vector<ImageRGBA8>& tiles() const { return mTiles; }

private:
    struct Round; // what one frame is waiting for
    protocol::FrameMsg frameMessage(std::uint64_t number, bool capture) const;
    Status onEvent(Round& round, NodeEvent& event);
    Status onFrameDone(Round& round, int node, const protocol::FrameDoneMsg& done,
                       Clock::time_point at);
    Status onTile(Round& round, int node, protocol::TileMsg& tile);
    // Checks a face a node rendered and forwards it to every other node.
    Status onEnvFace(Round& round, int node, const protocol::EnvFaceMsg& face);
    std::string lateNodes(const Round& round) const;
    Status releaseBarrier(Round& round);

    Cluster& mCluster;
    const Scene& mScene;
    display::RenderSettings mRender;
    std::vector<display::EnvStrategy> mCycle;
    std::vector<ImageRGBA8> mTiles;
    StrategyChooser mChooser;
    std::optional<display::EnvStrategy> mNextStrategy; // set by strategyForFrame
    std::optional<display::EnvStrategy> mLastAuto;     // the last pick logged
};

} // namespace speculum::master
