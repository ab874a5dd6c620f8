#pragma once
// The cluster's admission and its joined nodes: listens on the wall's port, admits the nodes
// that prove the secret (CHALLENGE → HELLO → CONFIG → scene upload or cache skip → SCENE_READY)
// until every tile has one, and afterwards is the one way to reach them: send to a node by id,
// wait for the nodes' replies, drop a node, say BYE. What is sent after the join (frames,
// patterns) is for FrameLoop and PatternRounds.
//
// Admission never stops: while the show runs (awaitReplies) the listener is still served, so a
// restarted node can rejoin (same id, same handshake; ready between two frames). Its bounds hold
// all the time, because nothing unauthenticated may cost more than a small, fixed amount:
// at most maxPendingConnections() connections wait for HELLO (more are accepted and closed at
// once, counted, logged at most once a second), each for at most 5 s; an admitted node that
// does not get ready within the join timeout is dropped; a closed connection's reader thread is
// joined as soon as its last event is handled and its slot is reused; accept errors (EMFILE,
// ENFILE, ...) are logged and backed off, never thrown.
//
// Threads: the thread that calls join() owns the cluster (every send, every state change, the
// connection list); one reader thread per connection only calls Channel::receive() and pushes
// what it got onto the EventQueue; its last event is always the error that ended it.
// shutdown() closes each channel, which unblocks its reader, then joins it.

#include "cluster_inputs.h"
#include "event_queue.h"

#include "speculum/common/expected.h"
#include "speculum/master/stats.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/messages.h"

#include <deque>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

namespace speculum::master {

// A message from a joined node, or its loss (an error in `message`).
struct NodeEvent {
    int nodeId = -1;
    std::string peer;
    Expected<protocol::Message> message;
    Clock::time_point at;
};

class Cluster {
public:
    // Keeps a reference: `inputs` outlive the cluster.
    explicit Cluster(const ClusterInputs& inputs);
    ~Cluster(); // shutdown("master exiting")
    Cluster(const Cluster&) = delete;
    Cluster& operator=(const Cluster&) = delete;

    // Listens (portOverride -1: the wall's port, 0: ephemeral; the port goes to `portFile` if
    // set) and admits nodes until all are ready, within the wall's join timeout. Errors name
    // Cluster::join and, on a timeout, the nodes that never connected or never got ready; the
    // listener's error if the port is taken.
    Status join(int portOverride, const std::filesystem::path& portFile);

    const WallConfig& wall() const { return mInputs.wall; }
    // protocol::sessionKey of this run (its nonce went to every node in CONFIG): the key of
    // the MACs on what nodes exchange through the master.
    const std::string& sessionKey() const { return mSessionKey; }
    int port() const; // -1 before join()
    bool joined(int nodeId) const;
    // To joined node `nodeId` (which must be joined); the channel's error when the node is
    // lost.
    Status send(int nodeId, const protocol::Message& message);
    // The same for a frame protocol::tryEncodeMessage made once for several nodes.
    Status sendEncoded(int nodeId, std::span<const std::uint8_t> frame);

    // Wire bytes both ways on node `nodeId`'s current connection (0 when it has none).
    std::uint64_t linkBytes(int nodeId) const;
    // The nodes ready now, in id order.
    std::vector<int> readyNodes() const;
    // Closes node `nodeId`'s connection (if it is still joined), logging and counting why; it
    // may rejoin. `frame`: the frame it was dropped in (for the log and the stats).
    void dropNode(int nodeId, std::uint64_t frame, const std::string& why);
    // Nodes that became ready after the join (a rejoin), since the last call; in id order.
    std::vector<int> takeRejoined();
    // What admission saw: drops and rejoins in order, connections refused over the cap.
    const std::vector<MembershipRecord>& membership() const { return mMembership; }
    std::uint64_t refusedOverCap() const { return mRefusedOverCap; }
    // The cap on connections waiting for HELLO: 2 x nodes + 8 (a whole wall reconnecting at
    // once, twice over, plus a few strays).
    int maxPendingConnections() const { return 2 * mInputs.wall.nodeCount() + 8; }
    // Tells the frame a rejoin or drop is recorded under.
    void setCurrentFrame(std::uint64_t frame) { mCurrentFrame = frame; }

    enum class WaitEnd { AllIn, StopRequested, TimedOut };
    // Hands every event of a joined node, in arrival order, to `onEvent` until `allIn()`
    // holds, a stop is requested or `deadline` passes (checked at least every 100 ms), serving
    // admission meanwhile. An error from `onEvent` ends the wait with that error. A joined
    // node's loss reaches `onEvent` once (an error in the message), after the cluster has
    // dropped it.
    Expected<WaitEnd> awaitReplies(Clock::time_point deadline, const std::function<bool()>& allIn,
                                   const std::function<Status(NodeEvent&)>& onEvent);

    // BYE (with the reason) to every open connection, then closes them and joins the readers.
    // Idempotent.
    void shutdown(const std::string& reason);

private:
    enum class ConnState { AwaitHello, AwaitSceneRequest, AwaitSceneReady, Ready, Closed };
    struct Connection {
        std::unique_ptr<protocol::Channel> channel;
        std::thread reader;
        ConnState state = ConnState::AwaitHello;
        bool inUse = false;      // false: a free slot (reader joined, nothing queued for it)
        bool readerDone = false; // its reader pushed its last event
        protocol::Nonce serverNonce{};
        int nodeId = -1;
        Clock::time_point acceptedAt;
        std::string peer;
        // A scene upload to a node that rejoins mid-show goes out in pieces between frames
        // (pumpUploads), so the rest of the wall keeps its rate while a node without a cache
        // fetches a bundle of many MB.
        bool uploading = false;
        std::size_t uploadOffset = 0;
        Clock::time_point uploadStarted;
        std::uint64_t uploadStartFrame = 0;
    };

    Status listen(int portOverride, const std::filesystem::path& portFile);
    int readyCount() const;
    int pendingHelloCount() const;
    std::string describeMissing() const;
    Connection* readyConnection(int nodeId);
    void dropSilentConnections();
    // Accepts what waits (up to `wait` for the first), handles queued admission events, drops
    // silent connections. Never throws.
    void serviceAdmission(std::chrono::milliseconds wait);
    void acceptPending(std::chrono::milliseconds wait);
    // Sends the next pieces of every background scene upload, a bounded amount per call.
    void pumpUploads();
    // A reader's last event handled: join it and free the slot.
    void retire(Connection& c);
    // Routes one event: admission's own, or (a joined node's) handed back.
    std::optional<NodeEvent> route(Event e);

    void addConnection(std::unique_ptr<protocol::Channel> channel);
    void closeConnection(Connection& c);
    void reject(Connection& c, protocol::ErrorCode code, const std::string& why);

    // The join's state machine: one message of a connection that is not ready yet.
    void handleJoinEvent(Event e);
    void onHello(Connection& c, const protocol::HelloMsg& hello);
    void onSceneRequest(Connection& c, const protocol::SceneRequestMsg& request);
    void onSceneReady(Connection& c, const protocol::SceneReadyMsg& ready);
    struct Refusal {
        protocol::ErrorCode code;
        std::string why;
    };
    // Why this HELLO may not join (version, secret, id range, id taken), if it may not.
    std::optional<Refusal> checkHello(const Connection& c, const protocol::HelloMsg& hello) const;
    void sendConfig(Connection& c, const protocol::HelloMsg& hello);

    const ClusterInputs& mInputs;
    protocol::Nonce mSessionNonce;
    std::string mSessionKey;
    std::optional<protocol::TcpListener> mListener;
    EventQueue mEvents;
    std::deque<Connection> mConnections; // deque: references stay valid as nodes join
    bool mJoinDone = false;              // later readies are rejoins
    std::uint64_t mCurrentFrame = 0;
    std::vector<MembershipRecord> mMembership;
    std::vector<int> mRejoined;
    std::uint64_t mRefusedOverCap = 0;
    std::uint64_t mAcceptErrors = 0;
    Clock::time_point mLastAdmission{};
    Clock::time_point mAcceptBackoffUntil{};
    Clock::time_point mLastCapLog{};
    std::uint64_t mSilentDropped = 0;
    Clock::time_point mLastSilentLog{};
    Clock::time_point mLastAcceptErrorLog{};
};

} // namespace speculum::master
