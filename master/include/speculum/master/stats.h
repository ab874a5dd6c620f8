#pragma once
// What the master measures per frame and node, and the tables it prints.

#include "speculum/display/render_settings.h"

#include <cstdint>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace speculum::master {

struct NodeFrameStats {
    double renderMs = 0.0; // node's own time from FRAME received to FRAME_DONE sent
    double waitMs = 0.0;   // from its FRAME_DONE arriving to the barrier's release
    bool inFrame = true;   // false: the node was not in this frame's barrier (lost, rejoining)
    std::vector<std::pair<std::string, double>> passMs;     // pass times the node reported
    std::vector<std::pair<std::string, std::string>> notes; // why a pass did not run
    std::vector<std::pair<std::string, double>> metrics;    // e.g. env.e, env.faces_skipped
    // The timeline (trace.json). Master's steady clock, µs since its epoch (0: not reached):
    // FRAME sent to this node, its FRAME_DONE arrived, SWAP sent to it.
    std::int64_t sentUs = 0;
    std::int64_t doneUs = 0;
    std::int64_t swapUs = 0;
    std::uint64_t nodeReceivedUs = 0; // the node's own clock at the FRAME's receipt
    struct Span {
        std::string name;
        std::uint64_t startUs = 0; // from the node's FRAME receipt
        std::uint64_t us = 0;
    };
    std::vector<Span> spans; // the passes that ran, wall time (moved out once traced)
};

struct FrameStats {
    std::uint64_t frame = 0;
    double timeSec = 0.0; // the animation time the frame showed
    double frameMs = 0.0; // FRAME sent to barrier release
    double startMs = 0.0; // when the frame began, ms after the first frame began
    // Process CPU time of the master (every thread) from this frame's start to the next one's:
    // what driving one frame costs it.
    double masterCpuMs = 0.0;
    // The timeline, master's steady clock in µs: frame began, barrier released, last SWAP sent.
    std::int64_t startUs = 0;
    std::int64_t releaseUs = 0;
    std::int64_t swappedUs = 0;
    // Under `auto`: the strategy the cost model picked for this frame.
    std::optional<display::EnvStrategy> autoStrategy;
    // The master's face relay this frame: bytes of the copies it wrote, and the wall time its
    // relay thread spent on them (checking each face, encoding it once, the writes and their
    // waits for a shaped or full link): its egress rate, whatever bounds it.
    std::uint64_t relayBytes = 0;
    double relayMs = 0.0;
    std::vector<NodeFrameStats> nodes;
};

// A node dropped from the barrier or back in it (Cluster's admission records them).
struct MembershipRecord {
    bool dropped = true; // false: rejoined
    int nodeId = -1;
    std::uint64_t frame = 0; // dropped in this frame / in the barrier again from this frame
    std::string why;
};

struct RunStats {
    int nodeCount = 0;
    std::vector<MembershipRecord> membership;
    std::uint64_t refusedOverCap = 0; // connections closed at once: over the pre-HELLO cap
    int tileWidth = 0;
    int tileHeight = 0;
    std::uint64_t sceneBytes = 0;
    bool liveTime = false; // animation time from the master's clock (--time live)
    double paceFps = 0.0;  // frames paced to this rate (--fps); 0: as fast as the wall goes
    std::vector<FrameStats> frames;
};

// Per-frame table (per node render/wait ms, frame ms, cluster fps) and a median summary.
void printTable(const RunStats& stats, std::ostream& out);
// What driving the frames cost the master, and whether it held the pacing rate.
struct MasterLoad {
    double cpuMsMedian = 0.0; // process CPU per frame
    double cpuMsP95 = 0.0;
    double cpuMsPerNodeMedian = 0.0; // the same over the nodes in the frame
    double cpuMsPerNodeP95 = 0.0;
    double achievedFps = 0.0; // (frames - 1) / (last frame's start - first frame's start)
    int lateFrames = 0;       // paced runs: released after their slot (start + (k+1) / fps)
};
MasterLoad masterLoad(const RunStats& stats);
// Bytes/s of face copies the master's relay wrote in this frame; nothing where it relayed none.
std::optional<double> relayRate(const FrameStats& frame);
// One row per frame, node and pass, for plotting.
void writeCsv(const RunStats& stats, std::ostream& out);

} // namespace speculum::master
