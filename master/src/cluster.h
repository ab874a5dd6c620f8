#pragma once
// The cluster's admission and its joined nodes: listens on the wall's port, admits the nodes
// that prove the secret (CHALLENGE → HELLO → CONFIG → scene upload or cache skip → SCENE_READY)
// until every tile has one, and afterwards is the one way to reach them: send to a node by id,
// wait for the nodes' replies, say BYE. What is sent after the join (frames, patterns) is for
// FrameLoop and PatternRounds.
//
// Threads: the thread that calls join() owns the cluster (every send, every state change, the
// connection list); one reader thread per connection only calls Channel::receive() and pushes
// what it got onto the EventQueue. shutdown() closes each channel, which unblocks its reader,
// then joins it.

#include "cluster_inputs.h"
#include "event_queue.h"

#include "speculum/common/expected.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/messages.h"

#include <deque>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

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

    enum class WaitEnd { AllIn, StopRequested, TimedOut };
    // Hands every event of a joined node, in arrival order, to `onEvent` until `allIn()`
    // holds, a stop is requested or `deadline` passes (checked at least every 100 ms). An error
    // from `onEvent` ends the wait with that error. Events of connections that never joined
    // are dropped.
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
        protocol::Nonce serverNonce{};
        int nodeId = -1;
        Clock::time_point acceptedAt;
        std::string peer;
    };

    Status listen(int portOverride, const std::filesystem::path& portFile);
    int readyCount() const;
    std::string describeMissing() const;
    Connection* readyConnection(int nodeId);
    void dropSilentConnections();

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
};

} // namespace speculum::master
