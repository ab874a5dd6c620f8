// speculum-master's run: load, join (Cluster), frames behind the barrier (FrameLoop), BYE,
// outputs (RunOutputs).
#include "speculum/master/master.h"

#include "cluster.h"
#include "cluster_inputs.h"
#include "frame_loop.h"
#include "run_outputs.h"
#include "stop_flag.h"

#include <spdlog/spdlog.h>

namespace speculum::master {

namespace {

RunStats emptyStats(const ClusterInputs& in) {
    RunStats stats;
    stats.nodeCount = in.wall.nodeCount();
    stats.tileWidth = in.wall.tileWidth;
    stats.tileHeight = in.wall.tileHeight;
    stats.sceneBytes = in.bundle.size();
    return stats;
}

// Every frame in turn; the last one is captured when asked. Ends early on a lost node or a stop.
ExitCode runFrames(const MasterOptions& options, FrameLoop& loop, RunStats& stats) {
    for (int f = 0; f < options.frames; ++f) {
        if (stopRequested()) {
            spdlog::warn("stop requested: ending after {} frames", f);
            return ExitCode::Stopped;
        }
        bool capture = options.captureLastFrame && f == options.frames - 1;
        if (options.render.envStrategy == display::EnvStrategy::Auto) {
            loop.strategyForFrame(stats, options.render.envResolution);
        }
        auto fs = loop.frame(static_cast<std::uint64_t>(f), capture);
        if (!fs) {
            spdlog::error("{}", fs.error().message);
            return ExitCode::NodeLost;
        }
        stats.frames.push_back(std::move(fs.value()));
    }
    return ExitCode::Done;
}

} // namespace

ExitCode runMaster(const MasterOptions& options, RunStats* statsOut) {
    clearStopRequest();
    auto inputs = loadClusterInputs(options.wallFile, options.sceneFile, options.scaleDivisor,
                                    options.render);
    if (!inputs) {
        spdlog::error("{}", inputs.error().message);
        return ExitCode::BadInput;
    }
    if (options.linkRateBitsPerSec) {
        inputs->wall.cluster.linkRateBitsPerSec =
            static_cast<std::int64_t>(*options.linkRateBitsPerSec);
    }
    if (options.linkLatencyMs) {
        inputs->wall.cluster.linkLatencyMs = *options.linkLatencyMs;
    }
    Cluster cluster(*inputs);
    if (auto s = cluster.join(options.portOverride, options.portFile); !s) {
        spdlog::error("{}", s.error().message);
        cluster.shutdown("join failed");
        return ExitCode::NodesDidNotJoin;
    }
    RunStats stats = emptyStats(*inputs);
    FrameLoop loop(cluster, inputs->scene, inputs->render);
    loop.setStrategyCycle(options.strategyCycle);
    ExitCode rc = runFrames(options, loop, stats);
    cluster.shutdown(rc == ExitCode::Done ? "run complete" : "run aborted");
    // Even a run that ended early leaves its stats (and whatever it captured).
    if (auto s =
            RunOutputs(options.outDir, inputs->wall, options.render).write(stats, loop.tiles());
        !s) {
        spdlog::error("{}", s.error().message);
        if (rc == ExitCode::Done) {
            rc = ExitCode::OutputFailed;
        }
    }
    if (statsOut) {
        *statsOut = std::move(stats);
    }
    return rc;
}

} // namespace speculum::master
