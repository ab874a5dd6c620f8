#pragma once
// Joining the cluster, the node's side: CHALLENGE → HELLO (our GL caps and the proof of the
// secret) → CONFIG (the master's proof, the wall and render settings, the scene's hash), then
// the scene: from the local cache when it holds that hash, else as SCENE_CHUNKs. What comes
// after (renderer, warp, SCENE_READY) is the session's.
//
// Blocking calls on the node's main thread, which owns the channel.

#include "speculum/common/expected.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/render_settings.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/node.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/messages.h"

#include <cstdint>
#include <filesystem>
#include <string>

namespace speculum::node {

// Converts the context's GL info to what the HELLO carries.
protocol::GlCaps toGlCaps(const GlInfo& info);

// What the master's CONFIG told this node, checked: the MAC, the node id, the wall (which has a
// tile for this node) and the render settings.
struct JoinedCluster {
    std::string clusterName;
    WallConfig wall;
    display::RenderSettings settings;
    protocol::Digest sceneHash{};
    std::uint64_t sceneSize = 0;
    std::string sessionKey; // protocol::sessionKey of the run: the faces' MAC key
};

// Errors name handshakeWithMaster and what failed; a refusal from the master carries its
// reason ("the master refused: ...").
Expected<JoinedCluster> handshakeWithMaster(protocol::Channel& channel, const NodeOptions& options,
                                            const std::string& secret, const GlInfo& gl);

struct ReceivedScene {
    Scene scene;
    bool uploaded = false;      // false: found in the cache
    std::filesystem::path from; // the cache file (read or written); empty without a cache
};

// Sends SCENE_REQUEST (the bytes are asked for only when the cache lacks them), receives and
// checks the chunks, keeps them in the cache and unpacks the bundle. Errors name receiveScene.
Expected<ReceivedScene> receiveScene(protocol::Channel& channel, const NodeOptions& options,
                                     const JoinedCluster& joined);

} // namespace speculum::node
