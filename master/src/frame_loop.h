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
#include "speculum/master/cost_model.h"
#include "speculum/master/stats.h"

#include <cstdint>
#include <optional>
#include <vector>

namespace speculum::master {

class FrameLoop {
public:
    // Keeps references: the cluster (joined) and the scene outlive the loop.
    FrameLoop(Cluster& cluster, const Scene& scene);

    // One frame behind the barrier. Errors name FrameLoop::frame, the frame and the node: lost,
    // failed (its reason), out of turn, a tile of the wrong size, timed out (naming the late
    // nodes), or a stop request.
    Expected<FrameStats> frame(std::uint64_t number, bool capture);

    // `auto`: the strategy the next frame runs, chosen by the cost model from the running
    // medians of the frames so far (with hysteresis: StrategyChooser). It is logged when it
    // changes and recorded in that frame's stats; carrying it to the nodes in FRAME comes with
    // the face exchange.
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
    std::string lateNodes(const Round& round) const;
    Status releaseBarrier(Round& round);

    Cluster& mCluster;
    const Scene& mScene;
    std::vector<ImageRGBA8> mTiles;
    StrategyChooser mChooser;
    std::optional<display::EnvStrategy> mNextStrategy; // set by strategyForFrame
};

} // namespace speculum::master
