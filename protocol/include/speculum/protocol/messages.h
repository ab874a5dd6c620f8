#pragma once
// Protocol messages as plain C++ values. On the wire each is a FlatBuffers table (schema in
// protocol/schema/speculum.fbs) behind a fixed frame header; see wire.h.
//
// Session, in order:
//   master -> node  CHALLENGE  (server nonce)
//   node -> master  HELLO      (version, node id, GL caps, client nonce, HMAC over server nonce)
//   master -> node  CONFIG     (wall TOML, scene hash and size, HMAC over client nonce) or ERROR
//   node -> master  SCENE_REQUEST (need the bytes, or already cached under that hash)
//   master -> node  SCENE_CHUNK*  (only if needed)
//   node -> master  SCENE_READY
//   per frame: master -> node FRAME; node -> master FRAME_DONE [+ TILE]; master -> node SWAP
//   within a frame (strategies broadcast, split): node -> master ENV_FACE, relayed by the
//              master to every other node (nodes never talk to each other directly)
//   calibration, between frames: master -> node PATTERN; node -> master PATTERN_DONE
//   either side     ERROR / BYE

#include "speculum/display/pattern.h"
#include "speculum/display/render_settings.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

// Equality is field by field (defaulted), used by tests and by callers that compare replies.
namespace speculum::protocol {

// 2: every frame after HELLO carries a session tag (wire.h). 3: the tag is AES-256-GMAC, not
// HMAC-SHA-256, so a node of another build is refused by version, not by a failed tag.
constexpr std::uint32_t kProtocolVersion = 3;

// Limits on the fields added after the first release; the others live in wire.h.
constexpr std::size_t kMaxFrameMetrics = 64;                       // FrameDoneMsg::metrics
constexpr std::size_t kMaxRenderTomlChars = std::size_t{4} * 4096; // ConfigMsg::renderToml (16 KiB)

using Digest = std::array<std::uint8_t, 32>; // SHA-256 / HMAC-SHA-256
using Nonce = std::array<std::uint8_t, 32>;

enum class MessageType : std::uint16_t {
    Challenge = 1,
    Hello = 2,
    Config = 3,
    SceneRequest = 4,
    SceneChunk = 5,
    SceneReady = 6,
    Frame = 7,
    FrameDone = 8,
    Tile = 9,
    Swap = 10,
    Error = 11,
    Bye = 12,
    Pattern = 13,
    PatternDone = 14,
    EnvFace = 15,
};
const char* messageTypeName(MessageType type);

struct ChallengeMsg {
    Nonce serverNonce{};
    std::string clusterName;

    friend bool operator==(const ChallengeMsg&, const ChallengeMsg&) = default;
};

struct GlCaps {
    std::string vendor;
    std::string renderer;
    std::string version;
    std::int32_t maxTextureSize = 0;
    std::int32_t maxCubeMapSize = 0;
    bool layeredRendering = false; // gl_Layer from the vertex shader
    bool imageLoadStore = false;
    bool timerQuery = false;

    friend bool operator==(const GlCaps&, const GlCaps&) = default;
};

struct HelloMsg {
    std::uint32_t protocolVersion = kProtocolVersion;
    std::int32_t nodeId = -1;
    GlCaps caps;
    Nonce clientNonce{};
    Digest mac{}; // HMAC(secret, "speculum-hello" | serverNonce | nodeId)

    friend bool operator==(const HelloMsg&, const HelloMsg&) = default;
};

struct ConfigMsg {
    std::int32_t nodeId = -1;
    std::string wallToml;
    Digest sceneHash{}; // SHA-256 of the scene bundle bytes
    std::uint64_t sceneSize = 0;
    Digest mac{}; // HMAC(secret, "speculum-config" | clientNonce | nodeId): proves the master
    std::string renderToml; // render settings for this node (a small TOML document), may be empty
    // One per master run, the same for every node: keys the MACs of the messages nodes exchange
    // through the master (sessionKey in auth.h), so a face recorded in one run is refused in
    // the next. All zero from a sender built before the field existed.
    Nonce sessionNonce{};

    friend bool operator==(const ConfigMsg&, const ConfigMsg&) = default;
};

struct SceneRequestMsg {
    bool needScene = true; // false: the node has the bundle with that hash cached

    friend bool operator==(const SceneRequestMsg&, const SceneRequestMsg&) = default;
};

struct SceneChunkMsg {
    Digest sceneHash{};
    std::uint64_t offset = 0;
    std::uint64_t totalSize = 0;
    std::vector<std::uint8_t> data;

    friend bool operator==(const SceneChunkMsg&, const SceneChunkMsg&) = default;
};

struct SceneReadyMsg {
    Digest sceneHash{};
    std::uint32_t objectCount = 0;
    std::uint64_t loadMicros = 0;

    friend bool operator==(const SceneReadyMsg&, const SceneReadyMsg&) = default;
};

struct CameraMsg {
    std::array<double, 3> position{};
    double yawDeg = 0.0;
    double pitchDeg = 0.0;
    double rollDeg = 0.0;

    friend bool operator==(const CameraMsg&, const CameraMsg&) = default;
};

struct ObjectTransformMsg {
    std::uint32_t objectIndex = 0;
    std::array<double, 16> matrix{}; // column-major model matrix

    friend bool operator==(const ObjectTransformMsg&, const ObjectTransformMsg&) = default;
};

struct FrameMsg {
    std::uint64_t frameNumber = 0;
    double timeSec = 0.0;
    CameraMsg camera;
    std::vector<ObjectTransformMsg> transforms; // only the objects that move
    bool captureTile = false;                   // node replies with TILE after FRAME_DONE
    // Who keeps the mirrors' maps current in this frame (never Auto: the master resolves it);
    // the master may switch per frame, every node obeys the frame's value.
    display::EnvStrategy envStrategy = display::EnvStrategy::Region;

    friend bool operator==(const FrameMsg&, const FrameMsg&) = default;
};

struct PassTimingMsg {
    std::string name;
    std::uint64_t micros = 0; // GPU time (timer query) where available, else CPU
    std::string note;         // e.g. why a pass did not run
    // Wall time (steady clock) of the pass: from the FRAME's receipt to its start, and its
    // length; both 0 for a pass that did not run. The master's timeline (trace.json).
    std::uint64_t startMicros = 0;
    std::uint64_t wallMicros = 0;

    friend bool operator==(const PassTimingMsg&, const PassTimingMsg&) = default;
};

// A per-frame number a node reports besides pass times, e.g. "env.e" (marked fraction of the
// cube map), "env.faces_skipped", "env.shaded_texels". Always finite.
struct MetricMsg {
    std::string name;
    double value = 0.0;

    friend bool operator==(const MetricMsg&, const MetricMsg&) = default;
};

struct FrameDoneMsg {
    std::uint64_t frameNumber = 0;
    std::uint64_t renderMicros = 0; // CPU wall time from FRAME received to FRAME_DONE sent
    std::vector<PassTimingMsg> passes;
    std::vector<MetricMsg> metrics;
    // The node's steady_clock (µs since its epoch) when the FRAME arrived: on the master's host
    // the same clock as the master's, so the timeline places the node exactly; elsewhere it is
    // recognised as foreign and the node's events are anchored at the master's send instead.
    std::uint64_t receivedMicros = 0;

    friend bool operator==(const FrameDoneMsg&, const FrameDoneMsg&) = default;
};

struct TileMsg {
    std::uint64_t frameNumber = 0;
    std::uint32_t width = 0;
    std::uint32_t height = 0;
    std::vector<std::uint8_t> rgba; // width*height*4, rows top to bottom

    friend bool operator==(const TileMsg&, const TileMsg&) = default;
};

struct SwapMsg {
    std::uint64_t frameNumber = 0;

    friend bool operator==(const SwapMsg&, const SwapMsg&) = default;
};

enum class ErrorCode : std::uint32_t {
    Unknown = 0,
    BadMessage = 1,
    AuthFailed = 2,
    VersionMismatch = 3,
    BadNodeId = 4,
    DuplicateNode = 5,
    SceneInvalid = 6,
    RenderFailed = 7,
    Timeout = 8,
};

struct ErrorMsg {
    ErrorCode code = ErrorCode::Unknown;
    std::string message;

    friend bool operator==(const ErrorMsg&, const ErrorMsg&) = default;
};

struct ByeMsg {
    std::string reason;

    friend bool operator==(const ByeMsg&, const ByeMsg&) = default;
};

// Calibration: one structured-light frame, described rather than sent as pixels (a few bytes
// for any projector size): display::PatternSpec, the one description master, node and
// calibration share. The node builds the image itself (display::PatternSet for a
// PatternConfig of its own tile size with `period` and `steps`), scales it by `level`, and
// shows it full-screen as raw projector pixels: no scene, no warp, no colour correction (the
// calibration measures the projector itself). A flat (kind 4, photometric calibration) carries
// its R, G, B drive in [0, 1] instead and needs level 1; the field is appended, so every other
// PATTERN is byte for byte what it was, and a node that predates it refuses kind 4 by name.
//
// Limits on PATTERN fields, enforced on both encode and decode (the steps and the least period
// are display's). Whether a Gray plane or a period fits the node's own projector is for the
// node to check (it knows its size).
constexpr std::uint32_t kMaxPatternGrayPlanes = 14; // ceil(log2(kMaxTileDimension))
constexpr std::uint32_t kMaxPatternPeriod = 16384;  // kMaxTileDimension

struct PatternMsg {
    std::uint64_t sequence = 0; // echoed by PATTERN_DONE
    display::PatternSpec spec;  // plane < kMaxPatternGrayPlanes, step < steps; drive: Flat only
    // The pattern set every frame belongs to (display::PatternConfig): period a power of two
    // in [display::kMinPatternPeriod, kMaxPatternPeriod], steps in [display::kMinPatternSteps,
    // display::kMaxPatternSteps].
    std::uint32_t period = 16;
    std::uint32_t steps = 4;
    double level = 1.0;    // (0, 1]: pixel = round(level * pattern value); 1 for a flat
    bool readback = false; // reply with the pixels shown (tests)

    friend bool operator==(const PatternMsg&, const PatternMsg&) = default;
};

struct PatternDoneMsg {
    std::uint64_t sequence = 0;
    std::uint64_t showMicros = 0; // PATTERN received to pattern on screen (presented or held)
    // Only when the PATTERN asked for a readback (else 0x0 and empty): the projector pixels
    // shown, width*height*4, rows top to bottom, as TILE.
    std::uint32_t width = 0;
    std::uint32_t height = 0;
    std::vector<std::uint8_t> rgba;
    std::string note; // what the node did, e.g. "raw projector pixels, warp bypassed"

    friend bool operator==(const PatternDoneMsg&, const PatternDoneMsg&) = default;
};

// One face of one mirror's cube environment map, rendered by `producer` for `frameNumber`
// (strategies broadcast and split). The node sends it to the master, which checks it and
// forwards the same bytes to every other node. Limits (wire.h): resolution in
// [display::kMinEnvResolution, display::kMaxEnvResolution], face < 6, texels exactly
// resolution^2 * envFaceBytesPerTexel(format), checked before the texels are copied.
enum class EnvFaceFormat : std::uint8_t {
    Rgba16F = 0, // the cube's own format: lossless (GL_HALF_FLOAT, 8 bytes a texel)
    Rgba8 = 1,   // 4 bytes a texel: a cube made with env_format = "rgba8" (its sRGB bytes)
};
const char* envFaceFormatName(EnvFaceFormat format);

struct EnvFaceMsg {
    std::uint64_t frameNumber = 0;
    std::uint32_t mirror = 0; // index among the scene's mirrors, in scene order
    std::uint32_t face = 0;   // GL order +X -X +Y -Y +Z -Z
    std::uint32_t resolution = 0;
    EnvFaceFormat format = EnvFaceFormat::Rgba16F;
    std::int32_t producer = -1;       // the node that rendered it
    std::vector<std::uint8_t> texels; // rows bottom to top (GL's order), as glGetTextureImage
    Digest mac{};                     // envFaceMac (auth.h) with the run's session key

    friend bool operator==(const EnvFaceMsg&, const EnvFaceMsg&) = default;
};

using Message = std::variant<ChallengeMsg, HelloMsg, ConfigMsg, SceneRequestMsg, SceneChunkMsg,
                             SceneReadyMsg, FrameMsg, FrameDoneMsg, TileMsg, SwapMsg, ErrorMsg,
                             ByeMsg, PatternMsg, PatternDoneMsg, EnvFaceMsg>;

MessageType typeOf(const Message& message);

} // namespace speculum::protocol
