#pragma once
// The run's frames: per frame, FRAME (camera and moving objects at the frame's time) to every
// node in the frame, then FRAME_DONE (and TILE, when capturing) from every one within the
// frame's deadline, then the swap barrier: SWAP to all at once. Measures render and barrier wait
// per node.
//
// A lost node does not end the show. The nodes in a frame are those ready when it starts (a
// node that rejoins mid-frame enters at the next one: FRAME carries the whole state of its
// frame, camera and moving objects, so it is caught up by that alone). A rejoined node first
// renders one frame outside the barrier (its warm-up: shaders, maps; no SWAP follows, no one
// waits for it, up to frame_timeout_ms) and enters the barrier at the frame after its
// FRAME_DONE arrives, so a rejoin never stalls the wall. A node whose link drops,
// that reports an error, speaks out of turn or misses the deadline (the run's first frame:
// [cluster] frame_timeout_ms, every later one node_timeout_ms) is dropped from the frame with a
// log line naming it and why; the others' barrier is released without it. Its tile in the
// captured outputs is black or its last one ([cluster] lost_tile). Strategies that need every
// node as a face producer (broadcast, split) run as `local` in any frame some node is missing
// from or a rejoined node is new to (every strategy gives the same image; a rejoiner has no
// maps the others could skip sending); when a producer is lost mid-frame the nodes still waiting
// for its faces are told (ERROR, code Timeout) and make them themselves, and get one more
// node_timeout_ms to finish.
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
#include <map>
#include <optional>
#include <set>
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
    // Fault injection: at the start of frame `frame` node `node`'s link is dropped.
    void addDropFault(int node, std::uint64_t frame) { mDropFaults.emplace_back(node, frame); }

    // One frame behind the barrier, the scene posed at `timeSec` (offline: number / scene fps;
    // live: the master's clock). Errors name FrameLoop::frame, the frame and the node: lost,
    // failed (its reason), out of turn, a tile of the wrong size, timed out (naming the late
    // nodes), or a stop request.
    Expected<FrameStats> frame(std::uint64_t number, bool capture, double timeSec);

    // `auto`: the strategy the next frame runs, chosen by the cost model from the running
    // medians of the frames so far (with hysteresis: StrategyChooser). It is logged when it
    // changes, recorded in that frame's stats and sent to the nodes in FRAME.
    display::EnvStrategy strategyForFrame(const RunStats& soFar, int envResolution,
                                          display::EnvFormat format);

    // The tiles of the last frame captured (empty before one; a failed capture leaves the
    // tiles that had come in and empty images for the rest).
    const std::vector<ImageRGBA8>& tiles() const { return mTiles; }
    // Whether `node` rejoined and is rendering its warm-up frame (not in the barrier yet).
    bool warmingUp(int node) const { return mWarming.count(node) > 0; }
    // Frames each node was in (index: node id), of all frames run.
    const std::vector<std::uint64_t>& framesIn() const { return mFramesIn; }

private:
    struct Round; // what one frame is waiting for
    protocol::FrameMsg frameMessage(std::uint64_t number, bool capture, double timeSec) const;
    Status onEvent(Round& round, NodeEvent& event);
    Status onFrameDone(Round& round, int node, const protocol::FrameDoneMsg& done,
                       Clock::time_point at);
    Status onTile(Round& round, int node, protocol::TileMsg& tile);
    // Checks a face a node rendered and forwards it to every other node.
    Status onEnvFace(Round& round, int node, const protocol::EnvFaceMsg& face);
    std::string lateNodes(const Round& round) const;
    void releaseBarrier(Round& round);
    // Drops `node` from the round (and the cluster, unless it is gone already).
    void leave(Round& round, int node, const std::string& why, bool alreadyGone);
    // Waits (up to the join timeout) until some node is ready again; errors when none comes.
    Status awaitAnyNode(std::uint64_t number);
    void fillMissingTiles(const Round& round);
    // The nodes in frame `number` (ready and warmed up); sends the warm-up FRAME to nodes that
    // just rejoined. `fresh`: members new to the barrier. Waits while no node can be in it.
    Expected<std::vector<int>> membersFor(std::uint64_t number, const protocol::FrameMsg& msg,
                                          std::vector<int>& fresh);
    void onWarmupEvent(int node, NodeEvent& e);

    Cluster& mCluster;
    const Scene& mScene;
    display::RenderSettings mRender;
    std::vector<display::EnvStrategy> mCycle;
    std::vector<ImageRGBA8> mTiles;
    std::vector<ImageRGBA8> mLastTiles; // per node, the last tile it delivered
    std::vector<std::uint64_t> mFramesIn;
    std::uint64_t mFramesRun = 0;
    bool mFellBack = false; // the last frame ran `local` for a missing node (logged on change)
    std::map<int, Clock::time_point> mWarming; // rejoined, its warm-up frame sent at this time
    std::vector<std::pair<int, std::uint64_t>> mDropFaults;
    std::set<int> mWarmed; // warm-up done: in the barrier from next frame
    StrategyChooser mChooser;
    std::optional<display::EnvStrategy> mNextStrategy; // set by strategyForFrame
    std::optional<display::EnvStrategy> mLastAuto;     // the last pick logged
};

} // namespace speculum::master
