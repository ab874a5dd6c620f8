#include "cluster.h"

#include "stop_flag.h"

#include "speculum/common/check.h"
#include "speculum/protocol/auth.h"
#include "speculum/protocol/wire.h"

#include <spdlog/spdlog.h>

#include <pthread.h>

#include <algorithm>
#include <csignal>
#include <fstream>
#include <set>

namespace speculum::master {

using namespace speculum::protocol;

namespace {
// A connection that has not authenticated within this is dropped: a port scanner or a stuck
// client must not hold a slot until the join deadline.
constexpr auto kHelloTimeout = std::chrono::milliseconds(5000);
// How long one accept() waits before the join looks at its events and deadlines again.
constexpr auto kAcceptPoll = std::chrono::milliseconds(20);
// How often a wait for replies wakes up to look at the stop request.
constexpr auto kStopPoll = std::chrono::milliseconds(100);
// During the show admission is served this often: a rejoin waits at most this long to be seen,
// and the frame path pays one ~1 ms accept per period, not one per event.
constexpr auto kAdmissionPeriod = std::chrono::milliseconds(20);
// Connections taken from the backlog per service: a flood drains in bounded steps.
constexpr int kMaxAcceptsPerService = 32;
// After an accept error (EMFILE, ENFILE, ENOBUFS...) nothing is accepted for this long: the
// error repeats until descriptors are freed, and retrying at once would spin.
constexpr auto kAcceptBackoff = std::chrono::milliseconds(100);
// Repeated warnings (refusals over the cap, accept errors) at most once per this.
constexpr auto kLogEvery = std::chrono::seconds(1);
} // namespace

Cluster::Cluster(const ClusterInputs& inputs)
    : mInputs(inputs), mSessionNonce(randomNonce()),
      mSessionKey(protocol::sessionKey(inputs.secret, mSessionNonce)) {}

Cluster::~Cluster() {
    shutdown("master exiting");
}

int Cluster::port() const {
    return mListener ? static_cast<int>(mListener->port()) : -1;
}

Status Cluster::listen(int portOverride, const std::filesystem::path& portFile) {
    const WallConfig& wall = mInputs.wall;
    int port = portOverride >= 0 ? portOverride : wall.cluster.port;
    auto listener = TcpListener::listen(wall.cluster.listenAddress, port);
    if (!listener) {
        return listener.error();
    }
    mListener.emplace(std::move(listener.value()));
    spdlog::info("master: listening on {}:{} for {} nodes (links: {}, latency {} ms)",
                 wall.cluster.listenAddress, mListener->port(), wall.nodeCount(),
                 linkRateText(static_cast<std::uint64_t>(wall.cluster.linkRateBitsPerSec)),
                 wall.cluster.linkLatencyMs);
    if (!portFile.empty()) {
        std::ofstream(portFile) << mListener->port() << "\n";
    }
    return {};
}

Status Cluster::join(int portOverride, const std::filesystem::path& portFile) {
    if (auto s = listen(portOverride, portFile); !s) {
        return s;
    }
    const WallConfig& wall = mInputs.wall;
    auto deadline = Clock::now() + std::chrono::milliseconds(wall.cluster.joinTimeoutMs);
    while (readyCount() < wall.nodeCount()) {
        if (stopRequested()) {
            return makeError("Cluster::join: stop requested while waiting for nodes");
        }
        if (Clock::now() > deadline) {
            return makeError("Cluster::join: timed out after " +
                             std::to_string(wall.cluster.joinTimeoutMs) +
                             " ms waiting for nodes; " + describeMissing());
        }
        serviceAdmission(kAcceptPoll);
        while (auto e = mEvents.popUntil(Clock::now())) {
            if (auto ne = route(std::move(*e)); ne && ne->message) {
                // A ready node speaks before the first frame: out of turn.
                if (Connection* c = readyConnection(ne->nodeId)) {
                    reject(*c, ErrorCode::BadMessage,
                           std::string("unexpected ") + messageTypeName(typeOf(*ne->message)) +
                               " during join");
                }
            }
        }
    }
    mJoinDone = true;
    spdlog::info("master: all {} nodes ready", wall.nodeCount());
    return {};
}

void Cluster::serviceAdmission(std::chrono::milliseconds wait) {
    mLastAdmission = Clock::now();
    acceptPending(wait);
    pumpUploads();
    dropSilentConnections();
}

void Cluster::pumpUploads() {
    // Admission runs every 20 ms while the frame loop waits. Each call sends pieces of 256 KiB
    // to each uploading node for up to 4 ms (at least one piece): on localhost that is several
    // MB a second per node, and on a shaped 100 Mbit/s link one piece blocks the master ~21 ms,
    // so the wall's frames are delayed by a piece, never by the whole bundle.
    constexpr std::size_t kPieceBytes = 256u << 10;
    constexpr auto kBudget = std::chrono::milliseconds(4);
    const std::vector<std::uint8_t>& bundle = mInputs.bundle;
    for (Connection& c : mConnections) {
        if (!c.inUse || !c.uploading || c.state != ConnState::AwaitSceneReady) {
            c.uploading = false;
            continue;
        }
        const auto start = Clock::now();
        do {
            const std::size_t n = std::min(kPieceBytes, bundle.size() - c.uploadOffset);
            SceneChunkMsg chunk{
                mInputs.sceneHash, c.uploadOffset, bundle.size(),
                std::vector<std::uint8_t>(
                    bundle.begin() + static_cast<std::ptrdiff_t>(c.uploadOffset),
                    bundle.begin() + static_cast<std::ptrdiff_t>(c.uploadOffset + n))};
            if (auto s = c.channel->send(chunk); !s) {
                spdlog::warn("master: node {}: scene upload failed at byte {}: {}", c.nodeId,
                             c.uploadOffset, s.error().message);
                closeConnection(c);
                break;
            }
            c.uploadOffset += n;
        } while (c.uploadOffset < bundle.size() && Clock::now() - start < kBudget);
        if (c.uploading && c.uploadOffset == bundle.size()) {
            c.uploading = false;
            const double ms =
                std::chrono::duration<double, std::milli>(Clock::now() - c.uploadStarted).count();
            spdlog::info("master: node {}: scene upload done in {:.0f} ms, while frames {}..{} "
                         "ran",
                         c.nodeId, ms, c.uploadStartFrame, mCurrentFrame);
        }
    }
}

void Cluster::acceptPending(std::chrono::milliseconds wait) {
    if (!mListener) {
        return;
    }
    if (Clock::now() < mAcceptBackoffUntil) {
        std::this_thread::sleep_for(wait);
        return;
    }
    for (int i = 0; i < kMaxAcceptsPerService; ++i) {
        Expected<std::unique_ptr<Channel>> ch = makeError("");
        bool failed = false;
        try {
            ch = mListener->accept(i == 0 ? wait : std::chrono::milliseconds(1));
            failed = !ch && ch.error().message.find("no connection within") == std::string::npos;
        } catch (const std::exception& ex) {
            // The channel's io_context throws when no descriptor is left for its epoll.
            ch = makeError(std::string("TcpListener::accept: ") + ex.what());
            failed = true;
        }
        if (!ch) {
            if (failed) {
                ++mAcceptErrors;
                mAcceptBackoffUntil = Clock::now() + kAcceptBackoff;
                if (Clock::now() - mLastAcceptErrorLog >= kLogEvery) {
                    mLastAcceptErrorLog = Clock::now();
                    spdlog::warn("master: accept failed ({} so far), backing off {} ms: {}",
                                 mAcceptErrors, kAcceptBackoff.count(), ch.error().message);
                }
            }
            return;
        }
        if (pendingHelloCount() >= maxPendingConnections()) {
            ++mRefusedOverCap;
            if (Clock::now() - mLastCapLog >= kLogEvery) {
                mLastCapLog = Clock::now();
                spdlog::warn("master: {} connections waiting for HELLO (the cap): closed {} at "
                             "once ({} so far)",
                             maxPendingConnections(), ch.value()->peer(), mRefusedOverCap);
            }

            ch.value()->close();
            continue; // the channel and its descriptors go here
        }
        addConnection(std::move(ch.value()));
    }
}

void Cluster::dropSilentConnections() {
    const auto now = Clock::now();
    const auto readyWithin = std::chrono::milliseconds(mInputs.wall.cluster.joinTimeoutMs);
    for (Connection& c : mConnections) {
        if (!c.inUse) {
            continue;
        }
        if (c.state == ConnState::AwaitHello && now - c.acceptedAt > kHelloTimeout) {
            ++mSilentDropped;
            if (now - mLastSilentLog >= kLogEvery) {
                mLastSilentLog = now;
                spdlog::warn("master: {} sent no HELLO within 5 s, dropping it ({} so far)", c.peer,
                             mSilentDropped);
            }
            closeConnection(c);
        } else if ((c.state == ConnState::AwaitSceneRequest ||
                    c.state == ConnState::AwaitSceneReady) &&
                   mJoinDone && now - c.acceptedAt > readyWithin) {
            spdlog::warn("master: node {} ({}) not ready within the join timeout ({} ms) of "
                         "connecting, dropping it",
                         c.nodeId, c.peer, readyWithin.count());
            closeConnection(c);
        }
    }
}

int Cluster::pendingHelloCount() const {
    return static_cast<int>(
        std::count_if(mConnections.begin(), mConnections.end(), [](const Connection& c) {
            // Closed ones whose reader has not finished still hold their descriptors: counted.
            return c.inUse && c.nodeId < 0;
        }));
}

void Cluster::retire(Connection& c) {
    if (c.reader.joinable()) {
        c.reader.join();
    }
    c.channel.reset();
    c.state = ConnState::Closed;
    c.nodeId = -1;
    c.inUse = false;
}

std::optional<NodeEvent> Cluster::route(Event e) {
    Connection& c = mConnections[e.connection];
    const bool last = !e.message;
    std::optional<NodeEvent> out;
    if (c.state == ConnState::Ready) {
        if (last) {
            spdlog::warn("master: node {} ({}) lost at frame {}: {}", c.nodeId, c.peer,
                         mCurrentFrame, e.message.error().message);
            if (mJoinDone) {
                mMembership.push_back({true, c.nodeId, mCurrentFrame,
                                       "connection lost: " + e.message.error().message});
            }
            closeConnection(c);
        }
        out = NodeEvent{c.nodeId, c.peer, std::move(e.message), e.at};
    } else if (c.state != ConnState::Closed) {
        handleJoinEvent(std::move(e));
    }
    if (last) {
        c.readerDone = true;
        retire(c);
    }
    return out;
}

int Cluster::readyCount() const {
    return static_cast<int>(
        std::count_if(mConnections.begin(), mConnections.end(),
                      [](const Connection& c) { return c.state == ConnState::Ready; }));
}

std::string Cluster::describeMissing() const {
    std::set<int> have, pending;
    for (const Connection& c : mConnections) {
        if (c.state == ConnState::Ready) {
            have.insert(c.nodeId);
        } else if (c.state != ConnState::Closed && c.nodeId >= 0) {
            pending.insert(c.nodeId);
        }
    }
    std::string missing, loading;
    for (int id = 0; id < mInputs.wall.nodeCount(); ++id) {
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

void Cluster::addConnection(std::unique_ptr<Channel> channel) {
    // A free slot first: the list grows only with the connections open at once.
    size_t index = 0;
    while (index < mConnections.size() && mConnections[index].inUse) {
        ++index;
    }
    if (index == mConnections.size()) {
        mConnections.emplace_back();
    }
    Connection& c = mConnections[index];
    c = Connection{};
    c.inUse = true;
    c.channel = std::move(channel);
    c.peer = c.channel->peer();
    c.acceptedAt = Clock::now();
    c.serverNonce = randomNonce();
    // The node shapes its end once it has the wall from CONFIG; this end from the start.
    const ClusterConfig& cluster = mInputs.wall.cluster;
    c.channel->setLinkShape(LinkShape{static_cast<std::uint64_t>(cluster.linkRateBitsPerSec),
                                      std::chrono::milliseconds(cluster.linkLatencyMs)});
    // A node that stops reading (frozen, or hostile) would otherwise hold this thread in a send
    // (a relayed face, a frame) until it woke: it gets as long as it gets to finish a frame.
    c.channel->setSendStallTimeout(std::chrono::milliseconds(cluster.nodeTimeoutMs));
    if (auto s = c.channel->send(ChallengeMsg{c.serverNonce, mInputs.wall.name}); !s) {
        spdlog::warn("master: {}: {}", c.peer, s.error().message);
        retire(c);
        return;
    }
    Channel* ch = c.channel.get();
    // Readers never take SIGINT / SIGTERM: the main thread, whose every wait is short, does,
    // so a stop is seen within one poll whichever thread the kernel would have picked.
    sigset_t block, old;
    sigemptyset(&block);
    sigaddset(&block, SIGINT);
    sigaddset(&block, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &block, &old);
    try {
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
    } catch (const std::system_error& ex) {
        spdlog::warn("master: {}: no thread for its reader ({}), closing it", c.peer, ex.what());
        retire(c);
    }
    pthread_sigmask(SIG_SETMASK, &old, nullptr);
}

void Cluster::closeConnection(Connection& c) {
    if (c.state != ConnState::Closed && c.channel) {
        c.channel->close();
        c.state = ConnState::Closed;
    }
}

void Cluster::reject(Connection& c, ErrorCode code, const std::string& why) {
    spdlog::warn("master: rejected {}: {}", c.peer, why);
    (void)c.channel->send(ErrorMsg{code, why});
    closeConnection(c);
}

void Cluster::handleJoinEvent(Event e) {
    Connection& c = mConnections[e.connection];
    if (c.state == ConnState::Closed || c.state == ConnState::Ready) {
        return;
    }
    if (!e.message) {
        // A connection that never said HELLO is anyone's: a port scan or a flood must not
        // flood the log as well.
        if (c.nodeId >= 0) {
            spdlog::warn("master: {} (node {}) left during join: {}", c.peer, c.nodeId,
                         e.message.error().message);
        } else {
            spdlog::debug("master: {} left before HELLO: {}", c.peer, e.message.error().message);
        }
        closeConnection(c);
        return;
    }
    const Message& m = e.message.value();
    if (auto* err = std::get_if<ErrorMsg>(&m)) {
        spdlog::error("master: node {} ({}) reported: {}", c.nodeId, c.peer, err->message);
        closeConnection(c);
        return;
    }
    switch (c.state) {
    case ConnState::AwaitHello:
        if (auto* hello = std::get_if<HelloMsg>(&m)) {
            onHello(c, *hello);
        } else {
            reject(c, ErrorCode::BadMessage, "expected HELLO");
        }
        return;
    case ConnState::AwaitSceneRequest:
        if (auto* request = std::get_if<SceneRequestMsg>(&m)) {
            onSceneRequest(c, *request);
        } else {
            reject(c, ErrorCode::BadMessage, "expected SCENE_REQUEST");
        }
        return;
    case ConnState::AwaitSceneReady:
        if (auto* ready = std::get_if<SceneReadyMsg>(&m)) {
            onSceneReady(c, *ready);
        } else {
            reject(c, ErrorCode::BadMessage, "expected SCENE_READY for this scene");
        }
        return;
    default:
        reject(c, ErrorCode::BadMessage,
               std::string("unexpected ") + messageTypeName(typeOf(m)) + " during join");
    }
}

std::optional<Cluster::Refusal> Cluster::checkHello(const Connection& c,
                                                    const HelloMsg& hello) const {
    if (hello.protocolVersion != kProtocolVersion) {
        return Refusal{ErrorCode::VersionMismatch,
                       "protocol version " + std::to_string(hello.protocolVersion) +
                           ", master speaks " + std::to_string(kProtocolVersion)};
    }
    if (!digestEqual(hello.mac, helloMac(mInputs.secret, c.serverNonce, hello.nodeId))) {
        return Refusal{ErrorCode::AuthFailed,
                       "wrong or missing cluster secret (HMAC check failed)"};
    }
    const int n = mInputs.wall.nodeCount();
    if (hello.nodeId < 0 || hello.nodeId >= n) {
        return Refusal{ErrorCode::BadNodeId, "node id " + std::to_string(hello.nodeId) +
                                                 " outside 0.." + std::to_string(n - 1)};
    }
    for (const Connection& other : mConnections) {
        if (&other != &c && other.inUse && other.state != ConnState::Closed &&
            other.nodeId == hello.nodeId) {
            return Refusal{ErrorCode::DuplicateNode, "node id " + std::to_string(hello.nodeId) +
                                                         " is already taken by " + other.peer};
        }
    }
    return std::nullopt;
}

void Cluster::onHello(Connection& c, const HelloMsg& hello) {
    if (auto refusal = checkHello(c, hello)) {
        reject(c, refusal->code, refusal->why);
        return;
    }
    c.nodeId = hello.nodeId;
    // Before CONFIG, which is the first frame to carry a tag. The node enabled its end when it
    // sent HELLO and sends nothing until CONFIG, so no frame of its can race this.
    c.channel->enableSessionAuth(deriveSessionKeys(mInputs.secret, c.serverNonce, hello.clientNonce,
                                                   hello.nodeId, Role::Master));
    spdlog::info("master: node {} authenticated from {} ({}, GL {})", c.nodeId, c.peer,
                 hello.caps.renderer, hello.caps.version);
    sendConfig(c, hello);
}

void Cluster::sendConfig(Connection& c, const HelloMsg& hello) {
    ConfigMsg config;
    config.nodeId = c.nodeId;
    config.wallToml = wallConfigToToml(mInputs.wall);
    config.sceneHash = mInputs.sceneHash;
    config.sceneSize = mInputs.bundle.size();
    config.renderToml = display::renderSettingsToToml(mInputs.render);
    config.sessionNonce = mSessionNonce;
    config.mac = configMac(mInputs.secret, hello.clientNonce, config);
    if (auto s = c.channel->send(config); !s) {
        closeConnection(c);
        return;
    }
    c.state = ConnState::AwaitSceneRequest;
}

void Cluster::onSceneRequest(Connection& c, const SceneRequestMsg& request) {
    const std::vector<std::uint8_t>& bundle = mInputs.bundle;
    if (request.needScene && mJoinDone && !bundle.empty()) {
        // Mid-show: in pieces between frames (pumpUploads), not all at once on this thread.
        c.uploading = true;
        c.uploadOffset = 0;
        c.uploadStarted = Clock::now();
        c.uploadStartFrame = mCurrentFrame;
        c.state = ConnState::AwaitSceneReady;
        spdlog::info("master: node {} receives the scene ({} bytes) between frames, from frame "
                     "{} on",
                     c.nodeId, bundle.size(), mCurrentFrame);
        pumpUploads();
        return;
    }
    if (request.needScene) {
        for (size_t off = 0; off < bundle.size(); off += kSceneChunkBytes) {
            size_t n = std::min(kSceneChunkBytes, bundle.size() - off);
            SceneChunkMsg chunk{
                mInputs.sceneHash, off, bundle.size(),
                std::vector<std::uint8_t>(bundle.begin() + static_cast<std::ptrdiff_t>(off),
                                          bundle.begin() + static_cast<std::ptrdiff_t>(off + n))};
            if (auto s = c.channel->send(chunk); !s) {
                closeConnection(c);
                return;
            }
        }
    }
    spdlog::info("master: node {} {}", c.nodeId,
                 request.needScene
                     ? "receives the scene (" + std::to_string(bundle.size()) + " bytes)"
                     : "has the scene cached; upload skipped");
    c.state = ConnState::AwaitSceneReady;
}

void Cluster::onSceneReady(Connection& c, const SceneReadyMsg& ready) {
    if (ready.sceneHash != mInputs.sceneHash) {
        reject(c, ErrorCode::BadMessage, "expected SCENE_READY for this scene");
        return;
    }
    c.state = ConnState::Ready;
    if (mJoinDone) {
        spdlog::info("master: node {} rejoined from {}; in the barrier from frame {}", c.nodeId,
                     c.peer, mCurrentFrame + 1);
        mMembership.push_back({false, c.nodeId, mCurrentFrame + 1, "rejoined from " + c.peer});
        mRejoined.push_back(c.nodeId);
    }
}

std::vector<int> Cluster::readyNodes() const {
    std::vector<int> ids;
    for (const Connection& c : mConnections) {
        if (c.inUse && c.state == ConnState::Ready) {
            ids.push_back(c.nodeId);
        }
    }
    std::sort(ids.begin(), ids.end());
    return ids;
}

std::vector<int> Cluster::takeRejoined() {
    std::vector<int> ids = std::exchange(mRejoined, {});
    std::sort(ids.begin(), ids.end());
    return ids;
}

void Cluster::dropNode(int nodeId, std::uint64_t frame, const std::string& why) {
    Connection* c = readyConnection(nodeId);
    if (!c) {
        return;
    }
    spdlog::warn("master: dropping node {} ({}) at frame {}: {}", nodeId, c->peer, frame, why);
    mMembership.push_back({true, nodeId, frame, why});
    // No BYE: the node is not told to leave; once it finds the link gone it may rejoin.
    closeConnection(*c);
}

Cluster::Connection* Cluster::readyConnection(int nodeId) {
    for (Connection& c : mConnections) {
        if (c.inUse && c.state == ConnState::Ready && c.nodeId == nodeId) {
            return &c;
        }
    }
    return nullptr;
}

std::uint64_t Cluster::linkBytes(int nodeId) const {
    for (const Connection& c : mConnections) {
        if (c.inUse && c.state == ConnState::Ready && c.nodeId == nodeId && c.channel) {
            return c.channel->bytesSent() + c.channel->bytesReceived();
        }
    }
    return 0;
}

bool Cluster::joined(int nodeId) const {
    return std::any_of(mConnections.begin(), mConnections.end(), [&](const Connection& c) {
        return c.inUse && c.state == ConnState::Ready && c.nodeId == nodeId;
    });
}

Status Cluster::send(int nodeId, const Message& message) {
    Connection* c = readyConnection(nodeId);
    SPECULUM_CHECK(c) << "Cluster::send: node " << nodeId << " has not joined";
    return c->channel->send(message);
}

Status Cluster::sendEncoded(int nodeId, std::span<const std::uint8_t> frame) {
    Connection* c = readyConnection(nodeId);
    SPECULUM_CHECK(c) << "Cluster::sendEncoded: node " << nodeId << " has not joined";
    return c->channel->sendEncoded(frame);
}

Expected<Cluster::WaitEnd> Cluster::awaitReplies(Clock::time_point deadline,
                                                 const std::function<bool()>& allIn,
                                                 const std::function<Status(NodeEvent&)>& onEvent) {
    while (!allIn()) {
        if (Clock::now() - mLastAdmission >= kAdmissionPeriod) {
            serviceAdmission(std::chrono::milliseconds(1));
        }
        auto e = mEvents.popUntil(
            std::min({deadline, Clock::now() + kStopPoll, mLastAdmission + kAdmissionPeriod}));
        if (stopRequested()) {
            return WaitEnd::StopRequested;
        }
        if (!e) {
            if (Clock::now() >= deadline) {
                return WaitEnd::TimedOut;
            }
            continue;
        }
        std::optional<NodeEvent> event = route(std::move(*e));
        if (!event) {
            continue; // admission's own
        }
        if (auto s = onEvent(*event); !s) {
            return s.error();
        }
    }
    return WaitEnd::AllIn;
}

void Cluster::shutdown(const std::string& reason) {
    for (Connection& c : mConnections) {
        if (c.inUse && c.state != ConnState::Closed) {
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

} // namespace speculum::master
