#include "frame_loop.h"

#include "speculum/protocol/auth.h"
#include "speculum/protocol/frame_packing.h"
#include "speculum/protocol/wire.h"

#include <spdlog/spdlog.h>

#include <algorithm>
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
    std::vector<bool> member; // in this frame (ready at its start, not dropped since)
    int remaining = 0;        // FRAME_DONEs and TILEs still to come
    display::EnvStrategy strategy = display::EnvStrategy::Region;
    Clock::time_point deadline;
    bool deadlineMoved = false; // a producer was lost: the wait restarts with a later deadline
};

namespace {
std::int64_t steadyUs(Clock::time_point t) {
    return std::chrono::duration_cast<std::chrono::microseconds>(t.time_since_epoch()).count();
}
// Whether `node` renders faces others wait for under `s` with `n` nodes (EnvSupply::producerOf).
bool isProducer(display::EnvStrategy s, int node, int n) {
    if (s == display::EnvStrategy::Broadcast) {
        return node == 0;
    }
    return s == display::EnvStrategy::Split && node < std::min(6, n);
}
} // namespace

FrameLoop::FrameLoop(Cluster& cluster, const Scene& scene, const display::RenderSettings& render)
    : mCluster(cluster), mScene(scene), mRender(render),
      mLastTiles(static_cast<size_t>(cluster.wall().nodeCount())),
      mFramesIn(static_cast<size_t>(cluster.wall().nodeCount()), 0) {}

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

display::EnvStrategy FrameLoop::strategyForFrame(const RunStats& soFar, int envResolution,
                                                 display::EnvFormat format) {
    const display::EnvStrategy next = master::strategyForFrame(
        soFar, envResolution, mChooser, format,
        static_cast<double>(mCluster.wall().cluster.linkRateBitsPerSec) / 8.0);
    if (mLastAuto != next) {
        mLastAuto = next;
        spdlog::info("master: auto picks {} from frame {} on (cost model, {} frames measured)",
                     display::envStrategyName(next), soFar.frames.size(), soFar.frames.size());
    }
    mNextStrategy = next;
    return next;
}

FrameMsg FrameLoop::frameMessage(std::uint64_t number, bool capture, double t) const {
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

Status FrameLoop::awaitAnyNode(std::uint64_t number) {
    const int ms = mCluster.wall().cluster.joinTimeoutMs;
    spdlog::error("master: no node left at frame {}; waiting up to {} ms for one to rejoin", number,
                  ms);
    auto end = mCluster.awaitReplies(
        Clock::now() + std::chrono::milliseconds(ms),
        [&] { return !mCluster.readyNodes().empty(); }, [](NodeEvent&) { return Status{}; });
    if (!end) {
        return end.error();
    }
    if (*end == Cluster::WaitEnd::StopRequested) {
        return makeError("FrameLoop::frame: stop requested during frame " + std::to_string(number));
    }
    if (*end == Cluster::WaitEnd::TimedOut) {
        return makeError("FrameLoop::frame: every node lost by frame " + std::to_string(number) +
                         " and none rejoined within " + std::to_string(ms) + " ms");
    }
    return {};
}

Expected<FrameStats> FrameLoop::frame(std::uint64_t number, bool capture, double timeSec) {
    const int n = mCluster.wall().nodeCount();
    const auto count = static_cast<size_t>(n);
    mCluster.setCurrentFrame(number);
    for (const auto& [node, at] : mDropFaults) {
        if (at == number) {
            mCluster.dropNode(node, number,
                              "fault injected (--fault drop:" + std::to_string(node) + "@" +
                                  std::to_string(number) + ")");
        }
    }
    FrameMsg msg = frameMessage(number, capture, timeSec);
    std::vector<int> rejoined;
    auto members = membersFor(number, msg, rejoined);
    if (!members) {
        return members.error();
    }
    const std::vector<int>& ready = members.value();
    if (display::exchangesFaces(msg.envStrategy) &&
        (static_cast<int>(ready.size()) < n || !rejoined.empty())) {
        if (!mFellBack) {
            spdlog::warn("master: frame {}: {} needs every node as it was; running local while "
                         "{} of {} nodes are in the frame{}",
                         number, display::envStrategyName(msg.envStrategy), ready.size(), n,
                         rejoined.empty() ? "" : " (a rejoined node has no maps yet)");
        }
        mFellBack = true;
        msg.envStrategy = display::EnvStrategy::Local;
    } else {
        mFellBack = false;
    }
    Round round;
    round.number = number;
    round.capture = capture;
    round.strategy = msg.envStrategy;
    round.start = Clock::now();
    round.stats.frame = number;
    round.stats.timeSec = timeSec;
    round.stats.autoStrategy = std::exchange(mNextStrategy, std::nullopt);
    round.stats.nodes.resize(count);
    round.doneAt.resize(count);
    round.done.assign(count, false);
    round.tileIn.assign(count, !capture);
    round.member.assign(count, false);
    if (capture) {
        mTiles.assign(count, ImageRGBA8{});
    }
    for (int id : ready) {
        round.member[static_cast<size_t>(id)] = true;
        round.remaining += capture ? 2 : 1;
    }
    round.stats.startUs = steadyUs(round.start);
    for (int id : ready) {
        // Before the send: the reply can arrive (on a reader thread) before the send returns.
        round.stats.nodes[static_cast<size_t>(id)].sentUs = steadyUs(Clock::now());
        if (auto s = mCluster.send(id, msg); !s) {
            leave(round, id, "FRAME could not be sent: " + s.error().message, false);
        }
    }
    const int timeoutMs = mFramesRun == 0 ? mCluster.wall().cluster.frameTimeoutMs
                                          : mCluster.wall().cluster.nodeTimeoutMs;
    round.deadline = round.start + std::chrono::milliseconds(timeoutMs);
    for (;;) {
        round.deadlineMoved = false;
        auto end = mCluster.awaitReplies(
            round.deadline, [&] { return round.remaining == 0 || round.deadlineMoved; },
            [&](NodeEvent& e) { return onEvent(round, e); });
        if (!end) {
            return end.error();
        }
        if (*end == Cluster::WaitEnd::StopRequested) {
            return makeError("FrameLoop::frame: stop requested during frame " +
                             std::to_string(number));
        }
        if (round.deadlineMoved && round.remaining > 0) {
            continue;
        }
        if (*end == Cluster::WaitEnd::TimedOut) {
            const int ms = static_cast<int>(msBetween(round.start, Clock::now()));
            const std::string why = "missed the deadline of frame " + std::to_string(number) +
                                    " (" + std::to_string(ms) + " ms, limit " +
                                    std::to_string(timeoutMs) + " ms)";
            const auto late = [&](size_t id) {
                return round.member[id] && (!round.done[id] || !round.tileIn[id]);
            };
            // Late producers first: the nodes late only because they wait for a lost
            // producer's faces are told to make them, and get more time (leave), instead of
            // being dropped with it in the same pass.
            const int nodes = mCluster.wall().nodeCount();
            for (size_t id = 0; id < count; ++id) {
                if (late(id) && isProducer(round.strategy, static_cast<int>(id), nodes)) {
                    leave(round, static_cast<int>(id), why, false);
                }
            }
            if (round.deadlineMoved) {
                continue;
            }
            for (size_t id = 0; id < count; ++id) {
                if (late(id)) {
                    leave(round, static_cast<int>(id), why, false);
                }
            }
            continue;
        }
        break;
    }
    releaseBarrier(round);
    if (capture) {
        fillMissingTiles(round);
    }
    for (size_t id = 0; id < count; ++id) {
        round.stats.nodes[id].inFrame = round.member[id];
        mFramesIn[id] += round.member[id] ? 1 : 0;
    }
    ++mFramesRun;
    return std::move(round.stats);
}

Expected<std::vector<int>> FrameLoop::membersFor(std::uint64_t number, const FrameMsg& msg,
                                                 std::vector<int>& fresh) {
    const int warmupMs = mCluster.wall().cluster.frameTimeoutMs;
    for (;;) {
        const std::vector<int> ready = mCluster.readyNodes();
        for (auto it = mWarming.begin(); it != mWarming.end();) {
            const bool gone = !std::binary_search(ready.begin(), ready.end(), it->first);
            if (!gone && Clock::now() - it->second > std::chrono::milliseconds(warmupMs)) {
                mCluster.dropNode(it->first, number,
                                  "no FRAME_DONE for its warm-up frame within " +
                                      std::to_string(warmupMs) + " ms");
            }
            it = gone || !mCluster.joined(it->first) ? mWarming.erase(it) : std::next(it);
        }
        for (int id : mCluster.takeRejoined()) {
            FrameMsg warmup = msg;
            warmup.captureTile = false;
            if (display::exchangesFaces(warmup.envStrategy)) {
                warmup.envStrategy = display::EnvStrategy::Local;
            }
            if (auto s = mCluster.send(id, warmup); !s) {
                mCluster.dropNode(id, number,
                                  "warm-up FRAME could not be sent: " + s.error().message);
                continue;
            }
            mWarming[id] = Clock::now();
            spdlog::info("master: node {} warms up on frame {} outside the barrier", id, number);
        }
        std::vector<int> members;
        for (int id : mCluster.readyNodes()) {
            if (mWarming.count(id)) {
                continue;
            }
            members.push_back(id);
            if (mWarmed.erase(id)) {
                fresh.push_back(id);
            }
        }
        if (!members.empty()) {
            return members;
        }
        if (mWarming.empty()) {
            if (auto s = awaitAnyNode(number); !s) {
                return s.error();
            }
            continue;
        }
        // Only warming nodes: the frame waits for one of them instead of running empty.
        auto end = mCluster.awaitReplies(
            Clock::now() + std::chrono::milliseconds(warmupMs),
            [&] {
                return !mWarmed.empty() || mWarming.empty() ||
                       mCluster.readyNodes().size() > mWarming.size();
            },
            [&](NodeEvent& e) {
                onWarmupEvent(e.nodeId, e);
                return Status{};
            });
        if (!end) {
            return end.error();
        }
        if (*end == Cluster::WaitEnd::StopRequested) {
            return makeError("FrameLoop::frame: stop requested during frame " +
                             std::to_string(number));
        }
    }
}

void FrameLoop::onWarmupEvent(int node, NodeEvent& e) {
    if (!mWarming.count(node)) {
        return;
    }
    if (!e.message) {
        mWarming.erase(node);
        return;
    }
    if (std::holds_alternative<FrameDoneMsg>(*e.message)) {
        spdlog::info("master: node {} warmed up in {:.0f} ms; in the barrier from the next frame",
                     node, msBetween(mWarming[node], e.at));
        mWarming.erase(node);
        mWarmed.insert(node);
        return;
    }
    if (std::holds_alternative<SwapMsg>(*e.message) ||
        std::holds_alternative<TileMsg>(*e.message)) {
        return;
    }
    mCluster.dropNode(node, mFramesRun,
                      std::string("sent ") + messageTypeName(typeOf(*e.message)) +
                          " during its warm-up frame");
    mWarming.erase(node);
}

void FrameLoop::leave(Round& round, int node, const std::string& why, bool alreadyGone) {
    const auto idx = static_cast<size_t>(node);
    if (!round.member[idx]) {
        return;
    }
    round.member[idx] = false;
    round.remaining -= (round.done[idx] ? 0 : 1) + (round.tileIn[idx] ? 0 : 1);
    if (!alreadyGone) {
        mCluster.dropNode(node, round.number, why);
    }
    if (!isProducer(round.strategy, node, mCluster.wall().nodeCount())) {
        return;
    }
    // The nodes still waiting for its faces make them themselves, and get time to.
    bool anyWaiting = false;
    const std::string notice = "node " + std::to_string(node) + " lost in frame " +
                               std::to_string(round.number) + ": make its faces locally";
    for (size_t id = 0; id < round.member.size(); ++id) {
        if (round.member[id] && !round.done[id]) {
            if (auto s = mCluster.send(static_cast<int>(id), ErrorMsg{ErrorCode::Timeout, notice});
                s) {
                anyWaiting = true;
            }
        }
    }
    if (anyWaiting) {
        round.deadline =
            Clock::now() + std::chrono::milliseconds(mCluster.wall().cluster.nodeTimeoutMs);
        round.deadlineMoved = true;
    }
}

void FrameLoop::fillMissingTiles(const Round& round) {
    const WallConfig& wall = mCluster.wall();
    for (size_t id = 0; id < mTiles.size(); ++id) {
        if (!mTiles[id].pixels.empty()) {
            mLastTiles[id] = mTiles[id];
            continue;
        }
        if (wall.cluster.lostTile == ClusterConfig::LostTile::Last &&
            !mLastTiles[id].pixels.empty()) {
            mTiles[id] = mLastTiles[id];
            continue;
        }
        ImageRGBA8 black{wall.tileWidth, wall.tileHeight,
                         std::vector<std::uint8_t>(static_cast<size_t>(wall.tileWidth) *
                                                       static_cast<size_t>(wall.tileHeight) * 4,
                                                   0)};
        for (size_t p = 3; p < black.pixels.size(); p += 4) {
            black.pixels[p] = 255;
        }
        mTiles[id] = std::move(black);
    }
    (void)round;
}

Status FrameLoop::onEvent(Round& round, NodeEvent& e) {
    const std::string number = std::to_string(round.number);
    const auto idx = static_cast<size_t>(e.nodeId);
    if (e.nodeId < 0 || idx >= round.member.size() || !round.member[idx]) {
        onWarmupEvent(e.nodeId, e); // a node not in this frame: warming up, or it rejoined now
        return {};
    }
    if (!e.message) {
        leave(round, e.nodeId, "connection lost: " + e.message.error().message, true);
        return {};
    }
    Message& m = e.message.value();
    if (auto* d = std::get_if<FrameDoneMsg>(&m);
        d && d->frameNumber == round.number && !round.done[idx]) {
        return onFrameDone(round, e.nodeId, *d, e.at);
    }
    if (auto* tile = std::get_if<TileMsg>(&m);
        tile && round.capture && tile->frameNumber == round.number && !round.tileIn[idx]) {
        if (auto s = onTile(round, e.nodeId, *tile); !s) {
            leave(round, e.nodeId, s.error().message, false);
        }
        return {};
    }
    if (auto* face = std::get_if<EnvFaceMsg>(&m)) {
        if (auto s = onEnvFace(round, e.nodeId, *face); !s) {
            spdlog::error("{}", s.error().message);
            leave(round, e.nodeId, s.error().message, false);
        }
        return {};
    }
    if (auto* bye = std::get_if<ByeMsg>(&m)) {
        leave(round, e.nodeId, "it left: " + bye->reason, false);
        return {};
    }
    if (auto* err = std::get_if<ErrorMsg>(&m)) {
        spdlog::error("FrameLoop::frame: node {} failed frame {}: {}", e.nodeId, number,
                      err->message);
        leave(round, e.nodeId, "failed frame " + number + ": " + err->message, false);
        return {};
    }
    leave(round, e.nodeId,
          std::string("sent ") + messageTypeName(typeOf(m)) + " out of turn in frame " + number,
          false);
    return {};
}

Status FrameLoop::onFrameDone(Round& round, int node, const FrameDoneMsg& done,
                              Clock::time_point at) {
    const auto idx = static_cast<size_t>(node);
    NodeFrameStats& s = round.stats.nodes[idx];
    round.done[idx] = true;
    round.doneAt[idx] = at;
    s.renderMs = static_cast<double>(done.renderMicros) / 1000.0;
    s.doneUs = steadyUs(at);
    s.nodeReceivedUs = done.receivedMicros;
    for (const PassTimingMsg& p : done.passes) {
        if (p.wallMicros > 0) {
            s.spans.push_back({p.name, p.startMicros, p.wallMicros});
        }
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
    const auto began = Clock::now();
    const std::string at = "FrameLoop::frame: node " + std::to_string(node) + " ENV_FACE (frame " +
                           std::to_string(face.frameNumber) + ", mirror " +
                           std::to_string(face.mirror) + ", face " + std::to_string(face.face) +
                           ")";
    if (!digestEqual(face.mac, envFaceMac(mCluster.sessionKey(), face))) {
        return makeError(at + " fails its HMAC check: wrong session key or altered");
    }
    if (face.producer != node || face.frameNumber != round.number ||
        !display::exchangesFaces(round.strategy)) {
        return makeError(at + " out of turn: producer " + std::to_string(face.producer) +
                         ", this is frame " + std::to_string(round.number) + " with strategy " +
                         display::envStrategyName(round.strategy));
    }
    // To every node in the frame (one that made the face itself after its producer was lost
    // ignores it), encoded once: each channel seals its own header and tag.
    auto frame = protocol::tryEncodeMessage(face);
    if (!frame) {
        return makeError(at + " cannot be relayed: " + frame.error().message);
    }
    for (int id = 0; id < mCluster.wall().nodeCount(); ++id) {
        const auto idx = static_cast<size_t>(id);
        if (id == node || !round.member[idx]) {
            continue;
        }
        if (auto s = mCluster.sendEncoded(id, *frame); !s) {
            leave(round, id, "lost relaying a face: " + s.error().message, false);
        } else {
            round.stats.relayBytes += frame->size();
        }
    }
    round.stats.relayMs += msBetween(began, Clock::now());
    return {};
}

std::string FrameLoop::lateNodes(const Round& round) const {
    std::string late;
    for (size_t id = 0; id < round.done.size(); ++id) {
        if (round.member[id] && (!round.done[id] || !round.tileIn[id])) {
            late += (late.empty() ? "" : ", ") + std::to_string(id);
        }
    }
    return late;
}

// Every node in the frame has finished it; only now may any of them show it.
void FrameLoop::releaseBarrier(Round& round) {
    const auto release = Clock::now();
    for (size_t id = 0; id < round.done.size(); ++id) {
        if (!round.member[id]) {
            continue;
        }
        if (auto s = mCluster.send(static_cast<int>(id), SwapMsg{round.number}); !s) {
            leave(round, static_cast<int>(id),
                  "lost at the swap of frame " + std::to_string(round.number), false);
            continue;
        }
        round.stats.nodes[id].waitMs = msBetween(round.doneAt[id], release);
        round.stats.nodes[id].swapUs = steadyUs(Clock::now()); // sent by now
    }
    round.stats.frameMs = msBetween(round.start, release);
    round.stats.releaseUs = steadyUs(release);
    round.stats.swappedUs = steadyUs(Clock::now());
}

} // namespace speculum::master
