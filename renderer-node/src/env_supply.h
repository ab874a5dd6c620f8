#pragma once
// Who makes a node's environment maps in a frame, by the frame's strategy (Koike §5.2):
//   region              the renderer's region method, inside Renderer::render (nothing here);
//   local               every mirror's six faces rendered here, whether this tile shows it or
//                       not (the paper's strategy 3 as it counts it);
//   local_mirror_tiles  the same for the mirrors this tile shows;
//   broadcast           node 0 renders all six faces of each mirror, sends them; the master
//                       relays them to every other node, which uploads them;
//   split               face f by node f mod N (N nodes: nodes >= 6 render nothing, with fewer
//                       than 6 some render several); each sends its faces, the master relays
//                       them to all others.
// Maps are redone (and faces exchanged) only when the environment changed since they were last
// complete on every node: each node decides that alone from the frame's transforms (the same
// scene and transforms give the same Renderer::envKey everywhere), so a static scene exchanges
// nothing after its first frame and no node waits for a face nobody sends.
//
// Waiting for faces has a deadline (the wall's [cluster] exchange_timeout_ms); past it the node
// logs an error naming the frame, mirror, face and the node that should have sent it, and makes
// the missing faces itself (as strategy local would: the same image), so a stalled or lost
// producer costs the others time, not the frame. An ERROR from the master with code Timeout
// while waiting (it dropped a producer) does the same at once.
//
// Test hook: SPECULUM_TEST_STALL_FACES="<node id>:<ms>" makes that node sleep <ms> instead of
// sending its faces (then send them late), to test the other nodes' timeout
// (EnvStrategyClusterGLTest.StalledPeerTimesOut). Not for production use.
//
// Owned by the node's main thread (GL calls, and it reads the node's channel while it waits).

#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/node/renderer.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/messages.h"

#include <chrono>
#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace speculum::node {

struct EnvSupplyResult {
    bool supplied = false; // the maps came from here: render() ran no region or env pass
    std::vector<protocol::MetricMsg> metrics;
    // When supplied: the "env" pass as this node ran it (the faces it rendered, process CPU
    // time), reported in place of the renderer's skipped one, so "env" is the environment's
    // cost on this node under every strategy.
    protocol::PassTimingMsg env;
};

class EnvSupply {
public:
    struct Options {
        int nodeId = 0;
        int nodeCount = 1;
        std::string sessionKey; // protocol::sessionKey of the run
        std::chrono::milliseconds timeout{5000};
        std::uint64_t linkRateBitsPerSec = 0; // shaped links: the relay's time is allowed for
        bool forceUpdate = false; // RenderSettings::forceEnvUpdate: redo (and send) every frame
    };
    // Keeps references: the renderer and the channel outlive it.
    EnvSupply(Renderer& renderer, protocol::Channel& channel, Options options);

    // Before Renderer::render, with the frame's transforms applied: makes or receives the maps
    // the frame's strategy calls for. `tileFrustum` gives the tile's mirrors and the near/far
    // planes the faces are rendered with. Errors name EnvSupply::prepare and the frame; a
    // timeout names the mirror, face and producer.
    Expected<EnvSupplyResult> prepare(const protocol::FrameMsg& frame, const Frustum& tileFrustum);

    // The node that renders face `face` under `strategy` (broadcast or split) of `nodeCount`.
    static int producerOf(display::EnvStrategy strategy, int face, int nodeCount);

private:
    Status exchange(const protocol::FrameMsg& frame, const Frustum& tileFrustum,
                    const std::vector<std::size_t>& mirrors, EnvSupplyResult& result);
    Status awaitFaces(const protocol::FrameMsg& frame, const Frustum& tileFrustum,
                      const std::vector<std::size_t>& mirrors, std::uint32_t ownMask,
                      EnvSupplyResult& result);
    void renderMissingHere(const std::set<std::pair<std::size_t, int>>& missing,
                           const Frustum& tileFrustum, EnvSupplyResult& result);
    void stallIfAsked(std::uint64_t frame) const;
    // The ENV_FACE format of this node's cubes (RenderSettings::envFormat): the same on every
    // node, since CONFIG carries the settings; a face in another format is refused.
    protocol::EnvFaceFormat faceFormat() const;

    Renderer& mRenderer;
    protocol::Channel& mChannel;
    Options mOptions;
    // Per mirror: the envKey for which every node's map is complete (no value: not known to
    // be), and for which this node's is.
    std::vector<std::optional<std::uint64_t>> mClusterKey;
    std::vector<std::optional<std::uint64_t>> mLocalKey;
};

} // namespace speculum::node
