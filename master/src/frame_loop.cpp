#include "frame_loop.h"

#include "speculum/protocol/auth.h"
#include "speculum/protocol/frame_packing.h"

#include <spdlog/spdlog.h>

#include <string>
#include <utility>

namespace speculum::master {

using namespace speculum::protocol;

struct FrameLoop::Round {
    std::uint64_t number = 0;
    bool capture = false;
    Clock::time_point start;
    FrameStats stats;
    std::vector<Clock::time_point> doneAt;
    std::vector<bool> done;
    std::vector<bool> tileIn; // true from the start when not capturing
    int remaining = 0;        // FRAME_DONEs and TILEs still to come
    display::EnvStrategy strategy = display::EnvStrategy::Region;
};

FrameLoop::FrameLoop(Cluster& cluster, const Scene& scene, const display::RenderSettings& render)
    : mCluster(cluster), mScene(scene), mRender(render) {}

display::EnvStrategy FrameLoop::strategyForFrame(std::uint64_t number) const {
    const display::EnvStrategy chosen =
        mCycle.empty() ? mRender.envStrategy : mCycle[number % mCycle.size()];
    if (chosen != display::EnvStrategy::Auto) {
        return chosen;
    }
    // Auto: the cost model's pick (Koike §5.2), made before this frame from the running medians
    // by the overload below; the region method until a frame has been measured.
    return mNextStrategy.value_or(display::EnvStrategy::Region);
}

display::EnvStrategy FrameLoop::strategyForFrame(const RunStats& soFar, int envResolution) {
    const display::EnvStrategy next = master::strategyForFrame(soFar, envResolution, mChooser);
    if (mLastAuto != next) {
        mLastAuto = next;
        spdlog::info("master: auto picks {} from frame {} on (cost model, {} frames measured)",
                     display::envStrategyName(next), soFar.frames.size(), soFar.frames.size());
    }
    mNextStrategy = next;
    return next;
}

FrameMsg FrameLoop::frameMessage(std::uint64_t number, bool capture) const {
    const double t = static_cast<double>(number) / mScene.fps;
    FrameMsg msg;
    msg.frameNumber = number;
    msg.timeSec = t;
    msg.camera = toCameraMsg(mScene.cameraAt(t));
    msg.captureTile = capture;
    msg.envStrategy = strategyForFrame(number);
    // Only what moves: a node keeps every other object where the scene put it.
    for (size_t i = 0; i < mScene.objects.size(); ++i) {
        if (mScene.objects[i].animation.animated()) {
            msg.transforms.push_back(
                {static_cast<std::uint32_t>(i), packMatrix(mScene.objects[i].modelAt(t))});
        }
    }
    return msg;
}

Expected<FrameStats> FrameLoop::frame(std::uint64_t number, bool capture) {
    const int n = mCluster.wall().nodeCount();
    const auto count = static_cast<size_t>(n);
    const FrameMsg msg = frameMessage(number, capture);
    Round round;
    round.number = number;
    round.capture = capture;
    round.strategy = msg.envStrategy;
    round.start = Clock::now();
    for (int id = 0; id < n; ++id) {
        if (auto s = mCluster.send(id, msg); !s) {
            return makeError("FrameLoop::frame: node " + std::to_string(id) + " lost at frame " +
                             std::to_string(number) + ": " + s.error().message);
        }
    }
    round.stats.frame = number;
    round.stats.autoStrategy = std::exchange(mNextStrategy, std::nullopt);
    round.stats.nodes.resize(count);
    round.doneAt.resize(count);
    round.done.assign(count, false);
    round.tileIn.assign(count, !capture);
    if (capture) {
        mTiles.assign(count, ImageRGBA8{});
    }
    round.remaining = capture ? 2 * n : n;
    const int timeoutMs = mCluster.wall().cluster.frameTimeoutMs;
    auto end = mCluster.awaitReplies(
        round.start + std::chrono::milliseconds(timeoutMs), [&] { return round.remaining == 0; },
        [&](NodeEvent& e) { return onEvent(round, e); });
    if (!end) {
        return end.error();
    }
    if (*end == Cluster::WaitEnd::StopRequested) {
        return makeError("FrameLoop::frame: stop requested during frame " + std::to_string(number));
    }
    if (*end == Cluster::WaitEnd::TimedOut) {
        return makeError("FrameLoop::frame: frame " + std::to_string(number) + " timed out after " +
                         std::to_string(timeoutMs) + " ms waiting for nodes " + lateNodes(round));
    }
    if (auto s = releaseBarrier(round); !s) {
        return s.error();
    }
    return std::move(round.stats);
}

Status FrameLoop::onEvent(Round& round, NodeEvent& e) {
    const std::string number = std::to_string(round.number);
    const std::string node = "FrameLoop::frame: node " + std::to_string(e.nodeId);
    if (!e.message) {
        return makeError(node + " (" + e.peer + ") lost during frame " + number + ": " +
                         e.message.error().message);
    }
    Message& m = e.message.value();
    const auto idx = static_cast<size_t>(e.nodeId);
    if (auto* d = std::get_if<FrameDoneMsg>(&m);
        d && d->frameNumber == round.number && !round.done[idx]) {
        return onFrameDone(round, e.nodeId, *d, e.at);
    }
    if (auto* tile = std::get_if<TileMsg>(&m);
        tile && round.capture && tile->frameNumber == round.number && !round.tileIn[idx]) {
        return onTile(round, e.nodeId, *tile);
    }
    if (auto* face = std::get_if<EnvFaceMsg>(&m)) {
        return onEnvFace(round, e.nodeId, *face);
    }
    if (auto* err = std::get_if<ErrorMsg>(&m)) {
        return makeError(node + " failed frame " + number + ": " + err->message);
    }
    return makeError(node + " sent " + messageTypeName(typeOf(m)) + " out of turn in frame " +
                     number);
}

Status FrameLoop::onFrameDone(Round& round, int node, const FrameDoneMsg& done,
                              Clock::time_point at) {
    const auto idx = static_cast<size_t>(node);
    NodeFrameStats& s = round.stats.nodes[idx];
    round.done[idx] = true;
    round.doneAt[idx] = at;
    s.renderMs = static_cast<double>(done.renderMicros) / 1000.0;
    for (const PassTimingMsg& p : done.passes) {
        s.passMs.emplace_back(p.name, static_cast<double>(p.micros) / 1000.0);
        if (!p.note.empty()) {
            s.notes.emplace_back(p.name, p.note);
        }
    }
    for (const MetricMsg& metric : done.metrics) {
        s.metrics.emplace_back(metric.name, metric.value);
    }
    --round.remaining;
    return {};
}

Status FrameLoop::onTile(Round& round, int node, TileMsg& tile) {
    const WallConfig& wall = mCluster.wall();
    if (static_cast<int>(tile.width) != wall.tileWidth ||
        static_cast<int>(tile.height) != wall.tileHeight) {
        return makeError("FrameLoop::frame: node " + std::to_string(node) + " sent a " +
                         std::to_string(tile.width) + "x" + std::to_string(tile.height) + " tile");
    }
    const auto idx = static_cast<size_t>(node);
    round.tileIn[idx] = true;
    mTiles[idx] = ImageRGBA8{wall.tileWidth, wall.tileHeight, std::move(tile.rgba)};
    --round.remaining;
    return {};
}

// The relay: faces travel node -> master -> every other node over the authenticated channels
// the nodes already have (docs/architecture.md says why not node to node). The master checks
// what it forwards, so one bad node cannot feed the others a face they would then refuse.
Status FrameLoop::onEnvFace(Round& round, int node, const EnvFaceMsg& face) {
    const std::string at = "FrameLoop::frame: node " + std::to_string(node) + " ENV_FACE (frame " +
                           std::to_string(face.frameNumber) + ", mirror " +
                           std::to_string(face.mirror) + ", face " + std::to_string(face.face) +
                           ")";
    if (!digestEqual(face.mac, envFaceMac(mCluster.sessionKey(), face))) {
        return makeError(at + " fails its HMAC check: wrong session key or altered");
    }
    if (face.producer != node || face.frameNumber != round.number ||
        (round.strategy != display::EnvStrategy::Broadcast &&
         round.strategy != display::EnvStrategy::Split)) {
        return makeError(at + " out of turn: producer " + std::to_string(face.producer) +
                         ", this is frame " + std::to_string(round.number) + " with strategy " +
                         display::envStrategyName(round.strategy));
    }
    for (int id = 0; id < mCluster.wall().nodeCount(); ++id) {
        if (id == node) {
            continue;
        }
        if (auto s = mCluster.send(id, face); !s) {
            return makeError("FrameLoop::frame: node " + std::to_string(id) +
                             " lost relaying a face in frame " + std::to_string(round.number) +
                             ": " + s.error().message);
        }
    }
    return {};
}

std::string FrameLoop::lateNodes(const Round& round) const {
    std::string late;
    for (size_t id = 0; id < round.done.size(); ++id) {
        if (!round.done[id] || !round.tileIn[id]) {
            late += (late.empty() ? "" : ", ") + std::to_string(id);
        }
    }
    return late;
}

// Every node has finished this frame; only now may any of them show it.
Status FrameLoop::releaseBarrier(Round& round) {
    const auto release = Clock::now();
    for (size_t id = 0; id < round.done.size(); ++id) {
        if (auto s = mCluster.send(static_cast<int>(id), SwapMsg{round.number}); !s) {
            return makeError("FrameLoop::frame: node " + std::to_string(id) +
                             " lost at the swap of frame " + std::to_string(round.number));
        }
        round.stats.nodes[id].waitMs = msBetween(round.doneAt[id], release);
    }
    round.stats.frameMs = msBetween(round.start, release);
    return {};
}

} // namespace speculum::master
