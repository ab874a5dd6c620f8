#include "speculum/master/master.h"

#include "speculum/master/calibration_session.h"

#include "speculum/display/stitch.h"
#include "speculum/display/dome_view.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/protocol/auth.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/scene_bundle.h"
#include "speculum/protocol/wire.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

namespace speculum::master {

namespace {

using namespace speculum::protocol;
using Clock = std::chrono::steady_clock;

std::atomic<bool> gStopRequested{false};

double msBetween(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

struct Event {
    size_t connection;
    Expected<Message> message;
    Clock::time_point at;
};

// Filled by the reader threads, drained by the main thread.
class EventQueue {
public:
    void push(Event e) {
        {
            std::lock_guard lock(mMutex);
            mEvents.push_back(std::move(e));
        }
        mCond.notify_one();
    }
    std::optional<Event> popUntil(Clock::time_point deadline) {
        std::unique_lock lock(mMutex);
        if (!mCond.wait_until(lock, deadline, [&] { return !mEvents.empty(); })) {
            return std::nullopt;
        }
        Event e = std::move(mEvents.front());
        mEvents.pop_front();
        return e;
    }

private:
    std::mutex mMutex;
    std::condition_variable mCond;
    std::deque<Event> mEvents;
};

enum class ConnState { AwaitHello, AwaitSceneRequest, AwaitSceneReady, Ready, Closed };

struct Connection {
    std::unique_ptr<Channel> channel;
    std::thread reader;
    ConnState state = ConnState::AwaitHello;
    Nonce serverNonce{};
    int nodeId = -1;
    Clock::time_point acceptedAt;
    std::string peer;
};

class Cluster {
public:
    Cluster(const MasterOptions& options) : mOptions(options) {}
    ~Cluster() { shutdown("master exiting"); }

    int run(RunStats* statsOut) {
        if (auto s = load(); !s) {
            spdlog::error("{}", s.error().message);
            return 1;
        }
        if (auto s = join(); !s) {
            spdlog::error("{}", s.error().message);
            shutdown("join failed");
            return 2;
        }
        RunStats stats;
        stats.nodeCount = mWall.nodeCount();
        stats.tileWidth = mWall.tileWidth;
        stats.tileHeight = mWall.tileHeight;
        stats.sceneBytes = mBundle.size();
        int rc = 0;
        for (int f = 0; f < mOptions.frames; ++f) {
            if (gStopRequested) {
                spdlog::warn("stop requested: ending after {} frames", f);
                rc = 130;
                break;
            }
            bool capture = mOptions.captureLastFrame && f == mOptions.frames - 1;
            auto fs = frame(static_cast<std::uint64_t>(f), capture);
            if (!fs) {
                spdlog::error("{}", fs.error().message);
                rc = 3;
                break;
            }
            stats.frames.push_back(std::move(fs.value()));
        }
        shutdown(rc == 0 ? "run complete" : "run aborted");
        if (auto s = writeOutputs(stats); !s) {
            spdlog::error("{}", s.error().message);
            rc = rc ? rc : 4;
        }
        if (statsOut) {
            *statsOut = std::move(stats);
        }
        return rc;
    }

    // ---- calibration (CalibrationSession): the same admission as run(), then patterns ----

    // `joinFailed` tells a failed join (exit code 2, like run()) from a bad wall, secret or
    // scene (1).
    Status admit(bool& joinFailed) {
        joinFailed = false;
        if (auto s = load(); !s) {
            return s;
        }
        if (auto s = join(); !s) {
            joinFailed = true;
            shutdown("join failed");
            return s;
        }
        return {};
    }
    const WallConfig& wall() const { return mWall; }
    int port() const { return mListener ? static_cast<int>(mListener->port()) : -1; }
    void close(const std::string& reason) { shutdown(reason); }

    // Sends perNode[i] (where set) to node i and waits for each one's PATTERN_DONE with that
    // sequence number, within the frame timeout. A PATTERN_DONE of an earlier, failed round is
    // ignored.
    Expected<std::vector<std::optional<PatternDoneMsg>>>
    showPatterns(const std::vector<std::optional<PatternMsg>>& perNode) {
        const int n = mWall.nodeCount();
        std::vector<std::optional<PatternDoneMsg>> acks(static_cast<size_t>(n));
        int remaining = 0;
        for (int id = 0; id < n; ++id) {
            const auto& p = perNode[static_cast<size_t>(id)];
            if (!p) {
                continue;
            }
            Connection* c = nodeConnection(id);
            if (!c) {
                return makeError("Cluster::showPatterns: node " + std::to_string(id) +
                                 " is not connected");
            }
            if (auto s = c->channel->send(*p); !s) {
                return makeError("Cluster::showPatterns: node " + std::to_string(id) +
                                 " lost at PATTERN " + std::to_string(p->sequence) + ": " +
                                 s.error().message);
            }
            ++remaining;
        }
        const auto deadline =
            Clock::now() + std::chrono::milliseconds(mWall.cluster.frameTimeoutMs);
        while (remaining > 0) {
            auto e =
                mEvents.popUntil(std::min(deadline, Clock::now() + std::chrono::milliseconds(100)));
            if (gStopRequested) {
                return makeError("Cluster::showPatterns: stop requested");
            }
            if (!e) {
                if (Clock::now() >= deadline) {
                    std::string late;
                    for (int id = 0; id < n; ++id) {
                        if (perNode[static_cast<size_t>(id)] && !acks[static_cast<size_t>(id)]) {
                            late += (late.empty() ? "" : ", ") + std::to_string(id);
                        }
                    }
                    return makeError("Cluster::showPatterns: timed out after " +
                                     std::to_string(mWall.cluster.frameTimeoutMs) +
                                     " ms waiting for nodes " + late + " to show their pattern");
                }
                continue;
            }
            Connection& c = mConnections[e->connection];
            if (c.state != ConnState::Ready) {
                continue; // a stray connection from the join phase
            }
            const auto idx = static_cast<size_t>(c.nodeId);
            if (!e->message) {
                return makeError("Cluster::showPatterns: node " + std::to_string(c.nodeId) + " (" +
                                 c.peer + ") lost: " + e->message.error().message);
            }
            Message& m = e->message.value();
            if (auto* d = std::get_if<PatternDoneMsg>(&m)) {
                if (perNode[idx] && d->sequence == perNode[idx]->sequence && !acks[idx]) {
                    acks[idx] = std::move(*d);
                    --remaining;
                }
            } else if (auto* err = std::get_if<ErrorMsg>(&m)) {
                return makeError("Cluster::showPatterns: node " + std::to_string(c.nodeId) +
                                 " refused the pattern: " + err->message);
            } else {
                return makeError("Cluster::showPatterns: node " + std::to_string(c.nodeId) +
                                 " sent " + messageTypeName(typeOf(m)) +
                                 " out of turn during calibration");
            }
        }
        return acks;
    }

private:
    Status load() {
        auto wall = mOptions.wallFile.empty() ? Expected<WallConfig>(defaultWall())
                                              : loadWallConfig(mOptions.wallFile);
        if (!wall) {
            return wall.error();
        }
        mWall = mOptions.scaleDivisor > 1 ? wall->scaledDown(mOptions.scaleDivisor) : *wall;
        auto secret = readSecretFile(mWall.resolve(mWall.cluster.secretFile));
        if (!secret) {
            return secret.error();
        }
        mSecret = std::move(secret.value());
        auto bundle = makeSceneBundle(mOptions.sceneFile);
        if (!bundle) {
            return bundle.error();
        }
        auto scene = mOptions.sceneFile.empty() ? Expected<Scene>(defaultScene())
                                                : loadScene(mOptions.sceneFile);
        if (!scene) {
            return scene.error();
        }
        mScene = std::move(scene.value());
        mBundle = encodeSceneBundle(bundle.value());
        mSceneHash = sha256(mBundle);
        spdlog::info("master: wall '{}' {}x{} tiles of {}x{} ({}x{}), scene '{}' ({} objects, "
                     "{} bytes, sha256 {})",
                     mWall.name, mWall.columns, mWall.rows, mWall.tileWidth, mWall.tileHeight,
                     mWall.totalWidth(), mWall.totalHeight(), mScene.name, mScene.objects.size(),
                     mBundle.size(), digestHex(mSceneHash).substr(0, 12));
        return {};
    }

    Status join() {
        int port = mOptions.portOverride >= 0 ? mOptions.portOverride : mWall.cluster.port;
        auto listener = TcpListener::listen(mWall.cluster.listenAddress, port);
        if (!listener) {
            return listener.error();
        }
        mListener.emplace(std::move(listener.value()));
        spdlog::info("master: listening on {}:{} for {} nodes", mWall.cluster.listenAddress,
                     mListener->port(), mWall.nodeCount());
        if (!mOptions.portFile.empty()) {
            std::ofstream(mOptions.portFile) << mListener->port() << "\n";
        }
        auto deadline = Clock::now() + std::chrono::milliseconds(mWall.cluster.joinTimeoutMs);
        // A connection that has not authenticated within this is dropped: a port scanner or a
        // stuck client must not hold a slot until the join deadline.
        const auto helloTimeout = std::chrono::milliseconds(5000);
        while (readyCount() < mWall.nodeCount()) {
            if (gStopRequested) {
                return makeError("Cluster::join: stop requested while waiting for nodes");
            }
            if (Clock::now() > deadline) {
                return makeError("Cluster::join: timed out after " +
                                 std::to_string(mWall.cluster.joinTimeoutMs) +
                                 " ms waiting for nodes; " + describeMissing());
            }
            auto ch = mListener->accept(std::chrono::milliseconds(20));
            if (ch) {
                addConnection(std::move(ch.value()));
            }
            while (auto e = mEvents.popUntil(Clock::now())) {
                handleJoinEvent(std::move(*e));
            }
            for (Connection& c : mConnections) {
                if (c.state == ConnState::AwaitHello &&
                    Clock::now() - c.acceptedAt > helloTimeout) {
                    spdlog::warn("master: {} sent no HELLO within 5 s, dropping it", c.peer);
                    closeConnection(c);
                }
            }
        }
        spdlog::info("master: all {} nodes ready", mWall.nodeCount());
        return {};
    }

    int readyCount() const {
        int n = 0;
        for (const Connection& c : mConnections) {
            n += c.state == ConnState::Ready;
        }
        return n;
    }

    std::string describeMissing() const {
        std::set<int> have, pending;
        for (const Connection& c : mConnections) {
            if (c.state == ConnState::Ready) {
                have.insert(c.nodeId);
            } else if (c.state != ConnState::Closed && c.nodeId >= 0) {
                pending.insert(c.nodeId);
            }
        }
        std::string missing, loading;
        for (int id = 0; id < mWall.nodeCount(); ++id) {
            if (pending.count(id)) {
                loading += (loading.empty() ? "" : ", ") + std::to_string(id);
            } else if (!have.count(id)) {
                missing += (missing.empty() ? "" : ", ") + std::to_string(id);
            }
        }
        std::string s = "never connected: " + (missing.empty() ? "none" : missing);
        if (!loading.empty()) {
            s += "; connected but not ready: " + loading;
        }
        return s;
    }

    void addConnection(std::unique_ptr<Channel> channel) {
        size_t index = mConnections.size();
        mConnections.push_back({});
        Connection& c = mConnections.back();
        c.channel = std::move(channel);
        c.peer = c.channel->peer();
        c.acceptedAt = Clock::now();
        c.serverNonce = randomNonce();
        if (auto s = c.channel->send(ChallengeMsg{c.serverNonce, mWall.name}); !s) {
            spdlog::warn("master: {}: {}", c.peer, s.error().message);
            c.state = ConnState::Closed;
            return;
        }
        Channel* ch = c.channel.get();
        c.reader = std::thread([this, ch, index] {
            for (;;) {
                auto m = ch->receive();
                bool ok = m.ok();
                mEvents.push(Event{index, std::move(m), Clock::now()});
                if (!ok) {
                    return;
                }
            }
        });
    }

    void closeConnection(Connection& c) {
        if (c.state != ConnState::Closed) {
            c.channel->close();
            c.state = ConnState::Closed;
        }
    }

    void reject(Connection& c, ErrorCode code, const std::string& why) {
        spdlog::warn("master: rejected {}: {}", c.peer, why);
        (void)c.channel->send(ErrorMsg{code, why});
        closeConnection(c);
    }

    void handleJoinEvent(Event e) {
        Connection& c = mConnections[e.connection];
        if (c.state == ConnState::Closed) {
            return;
        }
        if (!e.message) {
            spdlog::warn("master: {}{} left during join: {}", c.peer,
                         c.nodeId >= 0 ? " (node " + std::to_string(c.nodeId) + ")" : "",
                         e.message.error().message);
            closeConnection(c);
            return;
        }
        Message& m = e.message.value();
        if (auto* err = std::get_if<ErrorMsg>(&m)) {
            spdlog::error("master: node {} ({}) reported: {}", c.nodeId, c.peer, err->message);
            closeConnection(c);
            return;
        }
        switch (c.state) {
        case ConnState::AwaitHello: {
            auto* hello = std::get_if<HelloMsg>(&m);
            if (!hello) {
                reject(c, ErrorCode::BadMessage, "expected HELLO");
                return;
            }
            if (hello->protocolVersion != kProtocolVersion) {
                reject(c, ErrorCode::VersionMismatch,
                       "protocol version " + std::to_string(hello->protocolVersion) +
                           ", master speaks " + std::to_string(kProtocolVersion));
                return;
            }
            if (!digestEqual(hello->mac, helloMac(mSecret, c.serverNonce, hello->nodeId))) {
                reject(c, ErrorCode::AuthFailed,
                       "wrong or missing cluster secret (HMAC check failed)");
                return;
            }
            if (hello->nodeId < 0 || hello->nodeId >= mWall.nodeCount()) {
                reject(c, ErrorCode::BadNodeId,
                       "node id " + std::to_string(hello->nodeId) + " outside 0.." +
                           std::to_string(mWall.nodeCount() - 1));
                return;
            }
            for (const Connection& other : mConnections) {
                if (&other != &c && other.state != ConnState::Closed &&
                    other.nodeId == hello->nodeId) {
                    reject(c, ErrorCode::DuplicateNode,
                           "node id " + std::to_string(hello->nodeId) + " is already taken by " +
                               other.peer);
                    return;
                }
            }
            c.nodeId = hello->nodeId;
            spdlog::info("master: node {} authenticated from {} ({}, GL {})", c.nodeId, c.peer,
                         hello->caps.renderer, hello->caps.version);
            ConfigMsg config;
            config.nodeId = c.nodeId;
            config.wallToml = wallConfigToToml(mWall);
            config.sceneHash = mSceneHash;
            config.sceneSize = mBundle.size();
            config.renderToml = display::renderSettingsToToml(mOptions.render);
            config.mac = configMac(mSecret, hello->clientNonce, config);
            if (auto s = c.channel->send(config); !s) {
                closeConnection(c);
                return;
            }
            c.state = ConnState::AwaitSceneRequest;
            return;
        }
        case ConnState::AwaitSceneRequest: {
            auto* req = std::get_if<SceneRequestMsg>(&m);
            if (!req) {
                reject(c, ErrorCode::BadMessage, "expected SCENE_REQUEST");
                return;
            }
            if (req->needScene) {
                for (size_t off = 0; off < mBundle.size(); off += kSceneChunkBytes) {
                    size_t n = std::min(kSceneChunkBytes, mBundle.size() - off);
                    SceneChunkMsg chunk{
                        mSceneHash, off, mBundle.size(),
                        std::vector<std::uint8_t>(
                            mBundle.begin() + static_cast<std::ptrdiff_t>(off),
                            mBundle.begin() + static_cast<std::ptrdiff_t>(off + n))};
                    if (auto s = c.channel->send(chunk); !s) {
                        closeConnection(c);
                        return;
                    }
                }
            }
            spdlog::info("master: node {} {}", c.nodeId,
                         req->needScene
                             ? "receives the scene (" + std::to_string(mBundle.size()) + " bytes)"
                             : "has the scene cached; upload skipped");
            c.state = ConnState::AwaitSceneReady;
            return;
        }
        case ConnState::AwaitSceneReady: {
            auto* ready = std::get_if<SceneReadyMsg>(&m);
            if (!ready || ready->sceneHash != mSceneHash) {
                reject(c, ErrorCode::BadMessage, "expected SCENE_READY for this scene");
                return;
            }
            c.state = ConnState::Ready;
            return;
        }
        default:
            reject(c, ErrorCode::BadMessage,
                   std::string("unexpected ") + messageTypeName(typeOf(m)) + " during join");
        }
    }

    Connection* nodeConnection(int id) {
        for (Connection& c : mConnections) {
            if (c.state == ConnState::Ready && c.nodeId == id) {
                return &c;
            }
        }
        return nullptr;
    }

    Expected<FrameStats> frame(std::uint64_t number, bool capture) {
        const int n = mWall.nodeCount();
        double t = static_cast<double>(number) / mScene.fps;
        CameraPose pose = mScene.cameraAt(t);
        FrameMsg msg;
        msg.frameNumber = number;
        msg.timeSec = t;
        msg.camera.position = {pose.position.x, pose.position.y, pose.position.z};
        msg.camera.yawDeg = pose.yawDeg;
        msg.camera.pitchDeg = pose.pitchDeg;
        msg.camera.rollDeg = pose.rollDeg;
        msg.captureTile = capture;
        for (size_t i = 0; i < mScene.objects.size(); ++i) {
            if (!mScene.objects[i].animation.animated()) {
                continue;
            }
            ObjectTransformMsg ot;
            ot.objectIndex = static_cast<std::uint32_t>(i);
            glm::dmat4 m = mScene.objects[i].modelAt(t);
            for (int c = 0; c < 4; ++c) {
                for (int r = 0; r < 4; ++r) {
                    ot.matrix[static_cast<size_t>(c) * 4 + static_cast<size_t>(r)] = m[c][r];
                }
            }
            msg.transforms.push_back(ot);
        }
        auto start = Clock::now();
        for (int id = 0; id < n; ++id) {
            if (auto s = nodeConnection(id)->channel->send(msg); !s) {
                return makeError("Cluster::frame: node " + std::to_string(id) + " lost at frame " +
                                 std::to_string(number) + ": " + s.error().message);
            }
        }
        FrameStats fs;
        fs.frame = number;
        fs.nodes.resize(static_cast<size_t>(n));
        std::vector<Clock::time_point> doneAt(static_cast<size_t>(n));
        std::vector<bool> done(static_cast<size_t>(n), false),
            tileIn(static_cast<size_t>(n), !capture);
        if (capture) {
            mTiles.assign(static_cast<size_t>(n), ImageRGBA8{});
        }
        int remaining = capture ? 2 * n : n;
        auto deadline = start + std::chrono::milliseconds(mWall.cluster.frameTimeoutMs);
        while (remaining > 0) {
            auto e =
                mEvents.popUntil(std::min(deadline, Clock::now() + std::chrono::milliseconds(100)));
            if (gStopRequested) {
                return makeError("Cluster::frame: stop requested during frame " +
                                 std::to_string(number));
            }
            if (!e) {
                if (Clock::now() >= deadline) {
                    std::string late;
                    for (int id = 0; id < n; ++id) {
                        if (!done[static_cast<size_t>(id)] || !tileIn[static_cast<size_t>(id)]) {
                            late += (late.empty() ? "" : ", ") + std::to_string(id);
                        }
                    }
                    return makeError("Cluster::frame: frame " + std::to_string(number) +
                                     " timed out after " +
                                     std::to_string(mWall.cluster.frameTimeoutMs) +
                                     " ms waiting for nodes " + late);
                }
                continue;
            }
            Connection& c = mConnections[e->connection];
            if (c.state != ConnState::Ready) {
                continue; // a stray connection from the join phase
            }
            auto idx = static_cast<size_t>(c.nodeId);
            if (!e->message) {
                return makeError("Cluster::frame: node " + std::to_string(c.nodeId) + " (" +
                                 c.peer + ") lost during frame " + std::to_string(number) + ": " +
                                 e->message.error().message);
            }
            Message& m = e->message.value();
            if (auto* d = std::get_if<FrameDoneMsg>(&m);
                d && d->frameNumber == number && !done[idx]) {
                done[idx] = true;
                doneAt[idx] = e->at;
                fs.nodes[idx].renderMs = static_cast<double>(d->renderMicros) / 1000.0;
                for (const PassTimingMsg& p : d->passes) {
                    fs.nodes[idx].passMs.emplace_back(p.name,
                                                      static_cast<double>(p.micros) / 1000.0);
                    if (!p.note.empty()) {
                        fs.nodes[idx].notes.emplace_back(p.name, p.note);
                    }
                }
                for (const MetricMsg& metric : d->metrics) {
                    fs.nodes[idx].metrics.emplace_back(metric.name, metric.value);
                }
                --remaining;
            } else if (auto* tile = std::get_if<TileMsg>(&m);
                       tile && capture && tile->frameNumber == number && !tileIn[idx]) {
                if (static_cast<int>(tile->width) != mWall.tileWidth ||
                    static_cast<int>(tile->height) != mWall.tileHeight) {
                    return makeError("Cluster::frame: node " + std::to_string(c.nodeId) +
                                     " sent a " + std::to_string(tile->width) + "x" +
                                     std::to_string(tile->height) + " tile");
                }
                tileIn[idx] = true;
                mTiles[idx] = ImageRGBA8{mWall.tileWidth, mWall.tileHeight, std::move(tile->rgba)};
                --remaining;
            } else if (auto* err = std::get_if<ErrorMsg>(&m)) {
                return makeError("Cluster::frame: node " + std::to_string(c.nodeId) +
                                 " failed frame " + std::to_string(number) + ": " + err->message);
            } else {
                return makeError("Cluster::frame: node " + std::to_string(c.nodeId) + " sent " +
                                 messageTypeName(typeOf(m)) + " out of turn in frame " +
                                 std::to_string(number));
            }
        }
        // Barrier: every node has finished this frame; only now may any of them show it.
        auto release = Clock::now();
        for (int id = 0; id < n; ++id) {
            if (auto s = nodeConnection(id)->channel->send(SwapMsg{number}); !s) {
                return makeError("Cluster::frame: node " + std::to_string(id) +
                                 " lost at the swap of frame " + std::to_string(number));
            }
            fs.nodes[static_cast<size_t>(id)].waitMs =
                msBetween(doneAt[static_cast<size_t>(id)], release);
        }
        fs.frameMs = msBetween(start, release);
        return fs;
    }

    Status writeOutputs(const RunStats& stats) {
        std::error_code ec;
        std::filesystem::create_directories(mOptions.outDir / "tiles", ec);
        if (ec) {
            return makeError("Cluster::writeOutputs: cannot create '" +
                             (mOptions.outDir / "tiles").string() + "': " + ec.message());
        }
        printTable(stats, std::cout);
        std::ofstream table(mOptions.outDir / "stats.txt");
        printTable(stats, table);
        std::ofstream csv(mOptions.outDir / "stats.csv");
        writeCsv(stats, csv);
        if (!table || !csv) {
            return makeError("Cluster::writeOutputs: cannot write stats into '" +
                             mOptions.outDir.string() + "'");
        }
        bool haveTiles = mTiles.size() == static_cast<size_t>(mWall.nodeCount()) &&
                         std::all_of(mTiles.begin(), mTiles.end(),
                                     [](const ImageRGBA8& t) { return !t.pixels.empty(); });
        if (!haveTiles) {
            return {};
        }
        for (size_t i = 0; i < mTiles.size(); ++i) {
            if (auto s = writeImage(mTiles[i], mOptions.outDir / "tiles" /
                                                   ("node" + std::to_string(i) + ".png"));
                !s) {
                return s;
            }
        }
        if (mWall.screenType == ScreenType::Dome) {
            // Dome tiles are views of curved patches: laid side by side they are no wall. What
            // the audience sees is the dome from the eye: the tiles through the nominal warps
            // and projectors, overlaps averaged (an ideal blend).
            display::ViewerCamera camera;
            camera.width = camera.height = std::clamp(mWall.tileWidth, 256, 1024);
            auto view = display::domeEyeView(mWall, mTiles, camera);
            if (!view) {
                return makeError("Cluster::writeOutputs: " + view.error().message);
            }
            const auto file = mOptions.outDir / "eye-view.png";
            if (auto s = writeImage(view->image, file); !s) {
                return s;
            }
            spdlog::info("master: wrote {} tiles and {} ({}x{} camera at the eye, {:.0f} deg: "
                         "nominal projectors and warps, {} of {} lit pixels in overlaps, averaged; "
                         "{:.0f} ms mapping + {:.0f} ms composite)",
                         mTiles.size(), file.string(), camera.width, camera.height, camera.fovDeg,
                         view->overlapPixels, view->litPixels, view->buildMs, view->compositeMs);
            return {};
        }
        auto wallImage = display::stitchWall(mWall, mTiles);
        if (auto s = writeImage(wallImage, mOptions.outDir / "wall.png"); !s) {
            return s;
        }
        spdlog::info("master: wrote {} tiles and {} ({}x{})", mTiles.size(),
                     (mOptions.outDir / "wall.png").string(), wallImage.width, wallImage.height);
        return {};
    }

    void shutdown(const std::string& reason) {
        for (Connection& c : mConnections) {
            if (c.state != ConnState::Closed) {
                (void)c.channel->send(ByeMsg{reason});
                closeConnection(c);
            }
        }
        for (Connection& c : mConnections) {
            if (c.reader.joinable()) {
                c.reader.join();
            }
        }
        if (mListener) {
            mListener->close();
        }
    }

    const MasterOptions& mOptions;
    WallConfig mWall;
    Scene mScene;
    std::string mSecret;
    std::vector<std::uint8_t> mBundle;
    Digest mSceneHash{};
    std::optional<TcpListener> mListener;
    EventQueue mEvents;
    std::deque<Connection> mConnections; // deque: references stay valid as nodes join
    std::vector<ImageRGBA8> mTiles;
};

} // namespace

// ---- CalibrationSession: Cluster's admission and event loop, patterns instead of frames ----

struct CalibrationSession::Impl {
    CalibrationSessionOptions options;
    MasterOptions masterOptions; // Cluster keeps a reference: lives as long as it
    std::unique_ptr<Cluster> cluster;
    std::vector<std::optional<PatternMsg>> showing; // per node; nullopt = not known
    std::uint64_t sequence = 0;
};

CalibrationSession::CalibrationSession() : mImpl(std::make_unique<Impl>()) {}

CalibrationSession::~CalibrationSession() {
    close("calibration session closed");
}

Expected<std::unique_ptr<CalibrationSession>>
CalibrationSession::open(const CalibrationSessionOptions& options, ExitCode* failure) {
    if (failure) {
        *failure = ExitCode::BadInput;
    }
    if (options.wallFile.empty()) {
        return makeError("CalibrationSession::open: no wall file given (the nodes' wall config)");
    }
    if (options.settle.count() < 0) {
        return makeError("CalibrationSession::open: settle delay " +
                         std::to_string(options.settle.count()) + " ms is negative");
    }
    std::unique_ptr<CalibrationSession> session(new CalibrationSession());
    Impl& d = *session->mImpl;
    d.options = options;
    d.masterOptions.wallFile = options.wallFile;
    d.masterOptions.scaleDivisor = options.scaleDivisor;
    d.masterOptions.portOverride = options.portOverride;
    d.masterOptions.portFile = options.portFile;
    d.masterOptions.frames = 0;
    d.masterOptions.captureLastFrame = false;
    gStopRequested = false;
    d.cluster = std::make_unique<Cluster>(d.masterOptions);
    bool joinFailed = false;
    if (auto s = d.cluster->admit(joinFailed); !s) {
        if (failure) {
            *failure = gStopRequested ? ExitCode::Stopped
                       : joinFailed   ? ExitCode::NodesDidNotJoin
                                      : ExitCode::BadInput;
        }
        return makeError("CalibrationSession::open: " + s.error().message);
    }
    d.showing.assign(static_cast<size_t>(d.cluster->wall().nodeCount()), std::nullopt);
    return session;
}

const WallConfig& CalibrationSession::wall() const {
    return mImpl->cluster->wall();
}

int CalibrationSession::port() const {
    return mImpl->cluster->port();
}

Expected<CalibrationSession::Shown> CalibrationSession::showPattern(int node, PatternMsg pattern) {
    Impl& d = *mImpl;
    const int n = d.cluster->wall().nodeCount();
    if (node < 0 || node >= n) {
        return makeError("CalibrationSession::showPattern: node " + std::to_string(node) +
                         " outside 0.." + std::to_string(n - 1));
    }
    pattern.sequence = ++d.sequence;
    pattern.readback = d.options.readback;
    if (auto s = validateMessage(pattern); !s) {
        return makeError("CalibrationSession::showPattern: node " + std::to_string(node) + ": " +
                         s.error().message);
    }
    std::vector<std::optional<PatternMsg>> perNode(static_cast<size_t>(n));
    perNode[static_cast<size_t>(node)] = pattern;
    for (int id = 0; id < n; ++id) {
        const auto& now = d.showing[static_cast<size_t>(id)];
        if (id != node && (!now || now->spec.kind != display::PatternKind::Black)) {
            PatternMsg black = pattern;
            black.spec = display::PatternSpec{}; // black
            perNode[static_cast<size_t>(id)] = black;
        }
    }
    auto acks = d.cluster->showPatterns(perNode);
    if (!acks) {
        d.showing.assign(static_cast<size_t>(n), std::nullopt); // unknown after a failed round
        return makeError("CalibrationSession::showPattern: " + acks.error().message);
    }
    Shown shown;
    shown.readbacks.resize(static_cast<size_t>(n));
    shown.notes.resize(static_cast<size_t>(n));
    for (int id = 0; id < n; ++id) {
        const auto i = static_cast<size_t>(id);
        if (!perNode[i]) {
            continue;
        }
        d.showing[i] = perNode[i];
        PatternDoneMsg& ack = *acks.value()[i];
        shown.notes[i] = ack.note;
        if (!ack.rgba.empty()) {
            shown.readbacks[i] = ImageRGBA8{static_cast<int>(ack.width),
                                            static_cast<int>(ack.height), std::move(ack.rgba)};
        }
    }
    if (d.options.settle.count() > 0) {
        std::this_thread::sleep_for(d.options.settle);
    }
    return shown;
}

void CalibrationSession::close(const std::string& reason) {
    if (mImpl && mImpl->cluster) {
        mImpl->cluster->close(reason);
    }
}

void requestStop() {
    gStopRequested = true;
}

bool stopRequested() {
    return gStopRequested;
}

int runMaster(const MasterOptions& options, RunStats* stats) {
    gStopRequested = false;
    Cluster cluster(options);
    return cluster.run(stats);
}

} // namespace speculum::master
