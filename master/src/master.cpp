// speculum-master's run: load, join (Cluster), frames behind the barrier (FrameLoop), BYE,
// outputs (RunOutputs).
#include "speculum/master/master.h"

#include "speculum/common/statistics.h"

#include "cluster.h"
#include "cluster_inputs.h"
#include "frame_loop.h"
#include "run_outputs.h"
#include "stop_flag.h"
#include "trace_writer.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <ctime>
#include <thread>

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

double processCpuMs() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}

// Sleeps until `t` in slices, so a stop request is seen within 100 ms; false on a stop.
bool sleepUntil(Clock::time_point t) {
    while (Clock::now() < t) {
        if (stopRequested()) {
            return false;
        }
        std::this_thread::sleep_until(std::min(t, Clock::now() + std::chrono::milliseconds(100)));
    }
    return true;
}

// speculum-master --status: every ~1 s one line per node on stderr, over the frames since the
// last print. On a TTY the block is redrawn in place; otherwise appended (logs stay readable).
class StatusLines {
public:
    StatusLines(const Cluster& cluster, const FrameLoop& loop)
        : mCluster(cluster), mLoop(loop), mTty(isatty(STDERR_FILENO) != 0),
          mBytes(static_cast<size_t>(cluster.wall().nodeCount()), 0), mLast(Clock::now()) {}

    void maybePrint(const RunStats& stats) {
        const Clock::time_point now = Clock::now();
        const double seconds = std::chrono::duration<double>(now - mLast).count();
        if (seconds < 1.0) {
            return;
        }
        const int n = mCluster.wall().nodeCount();
        std::string block;
        for (int id = 0; id < n; ++id) {
            std::vector<double> render, wait;
            int frames = 0;
            for (size_t f = mFirstFrame; f < stats.frames.size(); ++f) {
                const NodeFrameStats& s = stats.frames[f].nodes[static_cast<size_t>(id)];
                if (s.inFrame) {
                    ++frames;
                    render.push_back(s.renderMs);
                    wait.push_back(s.waitMs);
                }
            }
            const std::uint64_t bytes = mCluster.linkBytes(id);
            const std::uint64_t prev = mBytes[static_cast<size_t>(id)];
            const double rate = bytes >= prev ? static_cast<double>(bytes - prev) / seconds : 0.0;
            mBytes[static_cast<size_t>(id)] = bytes;
            const char* state = mLoop.warmingUp(id)   ? "rejoining"
                                : mCluster.joined(id) ? "joined"
                                                      : "dropped";
            block += fmt::format(
                "node {:>3} {:<9} frame {:>7} {:>6.1f} fps  render {:>7.2f} ms  wait {:>7.2f} ms  "
                "{:>9.0f} B/s\n",
                id, state, stats.frames.empty() ? 0 : stats.frames.back().frame, frames / seconds,
                median(render), median(wait), rate);
        }
        if (mTty && mPrinted) {
            std::fprintf(stderr, "\033[%dA", n); // back to the block's first line
        }
        std::fputs(block.c_str(), stderr);
        mPrinted = true;
        mFirstFrame = stats.frames.size();
        mLast = now;
    }

private:
    const Cluster& mCluster;
    const FrameLoop& mLoop;
    bool mTty;
    bool mPrinted = false;
    std::vector<std::uint64_t> mBytes;
    size_t mFirstFrame = 0;
    Clock::time_point mLast;
};

// Every frame in turn; the last one is captured when asked. Ends early on a lost node or a stop.
ExitCode runFrames(const MasterOptions& options, const Scene& scene, FrameLoop& loop,
                   RunStats& stats, TraceWriter* trace, StatusLines* status) {
    const bool live = options.time == MasterOptions::Time::Live;
    stats.liveTime = live;
    stats.paceFps = options.paceFps > 0.0 ? options.paceFps : live ? scene.fps : 0.0;
    Clock::time_point showStart;
    double cpuAtStart = 0.0;
    // Closes the previous frame's CPU account at this frame's start (or the run's end).
    auto chargePrevious = [&] {
        if (!stats.frames.empty()) {
            stats.frames.back().masterCpuMs = processCpuMs() - cpuAtStart;
        }
    };
    for (int f = 0; f < options.frames; ++f) {
        if (stopRequested()) {
            spdlog::warn("stop requested: ending after {} frames", f);
            return ExitCode::Stopped;
        }
        if (f == 0) {
            showStart = Clock::now();
        } else if (stats.paceFps > 0.0 &&
                   !sleepUntil(showStart + std::chrono::duration_cast<Clock::duration>(
                                               std::chrono::duration<double>(f / stats.paceFps)))) {
            spdlog::warn("stop requested: ending after {} frames", f);
            return ExitCode::Stopped;
        }
        chargePrevious();
        const Clock::time_point frameStart = Clock::now();
        cpuAtStart = processCpuMs();
        const double timeSec = live ? std::chrono::duration<double>(frameStart - showStart).count()
                                    : static_cast<double>(f) / scene.fps;
        bool capture = options.captureLastFrame && f == options.frames - 1;
        if (options.render.envStrategy == display::EnvStrategy::Auto) {
            loop.strategyForFrame(stats, options.render.envResolution, options.render.envFormat);
        }
        auto fs = loop.frame(static_cast<std::uint64_t>(f), capture, timeSec);
        if (fs) {
            fs->startMs = msBetween(showStart, frameStart);
            if (trace) {
                trace->writeFrame(fs.value(), std::chrono::duration_cast<std::chrono::microseconds>(
                                                  showStart.time_since_epoch())
                                                  .count());
            }
        }
        if (!fs) {
            if (stopRequested()) {
                spdlog::warn("stop requested: ending after {} frames", f);
                return ExitCode::Stopped;
            }
            spdlog::error("{}", fs.error().message);
            return ExitCode::NodeLost;
        }
        stats.frames.push_back(std::move(fs.value()));
        if (status) {
            status->maybePrint(stats);
        }
    }
    chargePrevious();
    return ExitCode::Done;
}

} // namespace

Expected<MasterOptions::DropFault> parseMasterFault(const std::string& text) {
    const std::string usage = " (expected drop:NODE@FRAME)";
    const auto colon = text.find(':');
    const auto at = text.rfind('@');
    if (colon == std::string::npos || at == std::string::npos || at < colon) {
        return makeError("parseMasterFault: '" + text + "' is not KIND:NODE@FRAME" + usage);
    }
    if (text.substr(0, colon) != "drop") {
        return makeError("parseMasterFault: '" + text + "': unknown fault '" +
                         text.substr(0, colon) +
                         "'; the master injects drop (the node's own "
                         "--fault does kill, delay, stall-link, corrupt)" +
                         usage);
    }
    MasterOptions::DropFault f;
    const std::string node = text.substr(colon + 1, at - colon - 1);
    const std::string frame = text.substr(at + 1);
    auto number = [](const std::string& t, auto& out) {
        const char* end = t.data() + t.size();
        auto [p, ec] = std::from_chars(t.data(), end, out);
        return !t.empty() && ec == std::errc() && p == end;
    };
    if (!number(node, f.nodeId) || f.nodeId < 0) {
        return makeError("parseMasterFault: '" + text + "': node '" + node + "' is not a node id" +
                         usage);
    }
    if (!number(frame, f.frame)) {
        return makeError("parseMasterFault: '" + text + "': frame '" + frame +
                         "' is not a frame number" + usage);
    }
    return f;
}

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
    if (options.joinTimeoutMs) {
        inputs->wall.cluster.joinTimeoutMs = *options.joinTimeoutMs;
    }
    Cluster cluster(*inputs);
    if (auto s = cluster.join(options.portOverride, options.portFile); !s) {
        spdlog::error("{}", s.error().message);
        const bool stopped = stopRequested();
        cluster.shutdown(stopped ? "master stopped" : "join failed");
        return stopped ? ExitCode::Stopped : ExitCode::NodesDidNotJoin;
    }
    RunStats stats = emptyStats(*inputs);
    FrameLoop loop(cluster, inputs->scene, inputs->render);
    loop.setStrategyCycle(options.strategyCycle);
    for (const MasterOptions::DropFault& f : options.dropFaults) {
        loop.addDropFault(f.nodeId, f.frame);
    }
    std::optional<TraceWriter> trace;
    if (!options.traceFile.empty()) {
        auto opened = TraceWriter::open(options.traceFile, inputs->wall.nodeCount());
        if (!opened) {
            spdlog::error("{}", opened.error().message);
            cluster.shutdown("outputs cannot be written");
            return ExitCode::OutputFailed;
        }
        trace.emplace(std::move(opened.value()));
    }
    std::optional<StatusLines> status;
    if (options.status) {
        status.emplace(cluster, loop);
    }
    ExitCode rc = runFrames(options, inputs->scene, loop, stats, trace ? &*trace : nullptr,
                            status ? &*status : nullptr);
    if (trace) {
        if (auto s = trace->close(); !s) {
            spdlog::error("{}", s.error().message);
            rc = rc == ExitCode::Done ? ExitCode::OutputFailed : rc;
        }
    }
    cluster.shutdown(rc == ExitCode::Done      ? "run complete"
                     : rc == ExitCode::Stopped ? "master stopped"
                                               : "run aborted");
    stats.membership = cluster.membership();
    stats.refusedOverCap = cluster.refusedOverCap();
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
