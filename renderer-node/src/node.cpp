// The node's session with the master: join (node_join.h), make the tile's renderer and warp
// (tile_frames.h), then serve FRAME / SWAP / PATTERN until the master says BYE.
#include "speculum/node/node.h"

#include "node_join.h"
#include "pattern_player.h"
#include "tile_frames.h"

#include "speculum/protocol/auth.h"
#include "speculum/protocol/channel.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <optional>

namespace speculum::node {

namespace {

using namespace speculum::protocol;
using Clock = std::chrono::steady_clock;

// The process's exit status for each way a session ends (0: the master said BYE).
constexpr int kExitAuthFailed = 2;
constexpr int kExitSceneFailed = 3;
constexpr int kExitLostMaster = 4;
constexpr int kExitRenderFailed = 5;
constexpr int kExitProtocolError = 6;
constexpr int kExitMasterError = 7;
constexpr int kExitNoGl = 8;
constexpr int kExitNoConnection = 9;

// Everything one session holds; lives on the node's main thread.
class NodeSession {
public:
    NodeSession(const NodeOptions& options, GlContext& gl, Channel& channel, std::string secret)
        : mOptions(options), mGl(gl), mChannel(channel), mSecret(std::move(secret)) {}

    int run() {
        auto joined = handshakeWithMaster(mChannel, mOptions, mSecret, mGl.caps());
        if (!joined) {
            return fail(joined.error().message, ErrorCode::AuthFailed, kExitAuthFailed);
        }
        mJoined = std::move(joined.value());
        spdlog::info("node {}: joined cluster '{}' at {} ({}x{} tile)", mOptions.nodeId,
                     mJoined.clusterName, mChannel.peer(), mJoined.wall.tileWidth,
                     mJoined.wall.tileHeight);
        if (auto s = prepareScene(); !s) {
            return fail(s.error().message, ErrorCode::SceneInvalid, kExitSceneFailed);
        }
        return serve();
    }

private:
    int fail(const std::string& why, ErrorCode code, int exitCode) {
        spdlog::error("node {}: {}", mOptions.nodeId, why);
        (void)mChannel.send(ErrorMsg{code, why});
        mChannel.close();
        return exitCode;
    }

    int lostMaster(const std::string& why) {
        spdlog::error("node {}: lost the master: {}", mOptions.nodeId, why);
        return kExitLostMaster;
    }

    // The scene (cached or uploaded), its renderer and warp; then SCENE_READY.
    Status prepareScene() {
        auto t0 = Clock::now();
        auto received = receiveScene(mChannel, mOptions, mJoined);
        if (!received) {
            return received.error();
        }
        auto frames = TileFrames::create(std::move(received->scene), mJoined.settings, mJoined.wall,
                                         mOptions.nodeId, mOptions.calibrationDir);
        if (!frames) {
            return frames.error();
        }
        mFrames = std::move(frames.value());
        mFrames->enableEnvSupply(
            mChannel, mJoined.wall.nodeCount(), mJoined.sessionKey,
            std::chrono::milliseconds(mJoined.wall.cluster.exchangeTimeoutMs),
            static_cast<std::uint64_t>(mJoined.wall.cluster.linkRateBitsPerSec));
        mPatterns.emplace(mGl, mOptions.nodeId, mJoined.wall.tileWidth, mJoined.wall.tileHeight);
        const Scene& scene = mFrames->scene();
        SceneReadyMsg ready;
        ready.sceneHash = mJoined.sceneHash;
        ready.objectCount = static_cast<std::uint32_t>(scene.objects.size());
        ready.loadMicros = static_cast<std::uint64_t>(
            std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count());
        spdlog::info("node {}: scene '{}' ready ({} objects, {} from {}, {:.1f} ms)",
                     mOptions.nodeId, scene.name, scene.objects.size(),
                     received->uploaded ? "uploaded" : "cached",
                     received->uploaded ? "master" : received->from.string(),
                     static_cast<double>(ready.loadMicros) / 1000.0);
        return mChannel.send(ready);
    }

    // Until BYE: each message handled in turn; a handler's exit status ends the session.
    int serve() {
        for (;;) {
            auto msg = mChannel.receive();
            if (!msg) {
                return lostMaster(msg.error().message);
            }
            if (std::optional<int> exit = handle(msg.value())) {
                return *exit;
            }
        }
    }

    std::optional<int> handle(const Message& msg) {
        if (auto* frame = std::get_if<FrameMsg>(&msg)) {
            return onFrame(*frame);
        }
        if (auto* swap = std::get_if<SwapMsg>(&msg)) {
            return onSwap(*swap);
        }
        if (auto* pattern = std::get_if<PatternMsg>(&msg)) {
            return onPattern(*pattern);
        }
        if (auto* bye = std::get_if<ByeMsg>(&msg)) {
            spdlog::info("node {}: master said bye: {}", mOptions.nodeId, bye->reason);
            mChannel.close();
            return 0;
        }
        if (auto* err = std::get_if<ErrorMsg>(&msg)) {
            spdlog::error("node {}: master error: {}", mOptions.nodeId, err->message);
            mChannel.close();
            return kExitMasterError;
        }
        return fail(std::string("unexpected ") + messageTypeName(typeOf(msg)) +
                        " message during frames",
                    ErrorCode::BadMessage, kExitProtocolError);
    }

    std::optional<int> onFrame(const FrameMsg& frame) {
        auto reply = mFrames->render(frame, mOptions.writeTilesDir);
        if (!reply) {
            return fail(reply.error().message, ErrorCode::RenderFailed, kExitRenderFailed);
        }
        Status sent = mChannel.send(reply->done);
        if (sent && reply->tile) {
            sent = mChannel.send(*reply->tile);
        }
        if (!sent) {
            return fail(sent.error().message, ErrorCode::RenderFailed, kExitRenderFailed);
        }
        return std::nullopt;
    }

    std::optional<int> onSwap(const SwapMsg& swap) {
        if (swap.frameNumber != mFrames->lastRendered()) {
            return fail("SWAP for frame " + std::to_string(swap.frameNumber) + " but frame " +
                            std::to_string(mFrames->lastRendered()) + " was rendered",
                        ErrorCode::BadMessage, kExitProtocolError);
        }
        // The barrier released: every node finished this frame, so show it now.
        if (mGl.hasWindow()) {
            mFrames->present();
            mGl.swapBuffers();
            return closedByUser();
        }
        return std::nullopt;
    }

    std::optional<int> onPattern(const PatternMsg& pattern) {
        auto done = mPatterns->show(pattern);
        if (!done) {
            // A pattern this projector cannot show is the master's mistake, not a reason to
            // leave: say why (naming the field) and wait for the next one.
            spdlog::warn("node {}: {}", mOptions.nodeId, done.error().message);
            if (auto s = mChannel.send(ErrorMsg{ErrorCode::BadMessage, done.error().message}); !s) {
                return lostMaster(s.error().message);
            }
            return std::nullopt;
        }
        if (auto s = mChannel.send(done.value()); !s) {
            return lostMaster(s.error().message);
        }
        return mGl.hasWindow() ? closedByUser() : std::nullopt;
    }

    // A projector window the user closed ends the session politely.
    std::optional<int> closedByUser() {
        if (mGl.windowOpen()) {
            return std::nullopt;
        }
        (void)mChannel.send(ByeMsg{"window closed by the user"});
        return 0;
    }

    const NodeOptions& mOptions;
    GlContext& mGl;
    Channel& mChannel;
    std::string mSecret;
    JoinedCluster mJoined;
    // Declared after mJoined, whose wall they were made for; both hold GL objects and go before
    // the context (which outlives the session).
    std::unique_ptr<TileFrames> mFrames;
    std::optional<PatternPlayer> mPatterns;
};

} // namespace

int runNode(const NodeOptions& options) {
    auto secret = readSecretFile(options.secretFile);
    if (!secret) {
        spdlog::error("node {}: {}", options.nodeId, secret.error().message);
        return kExitAuthFailed;
    }
    auto gl = options.window ? GlContext::createWindow(options.windowOptions)
                             : GlContext::createHeadless();
    if (!gl) {
        spdlog::error("node {}: {}", options.nodeId, gl.error().message);
        return kExitNoGl;
    }
    auto caps = gl.value()->caps();
    spdlog::info("node {}: GL {} on {}", options.nodeId, caps.version, caps.renderer);
    auto channel = connectTcp(options.masterHost, options.masterPort, options.connectTimeout);
    if (!channel) {
        spdlog::error("node {}: {}", options.nodeId, channel.error().message);
        return kExitNoConnection;
    }
    NodeSession session(options, *gl.value(), *channel.value(), std::move(secret.value()));
    return session.run();
}

} // namespace speculum::node
