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
//   calibration, between frames: master -> node PATTERN; node -> master PATTERN_DONE
//   either side     ERROR / BYE

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

// Equality is field by field (defaulted), used by tests and by callers that compare replies.
namespace speculum::protocol {

constexpr std::uint32_t kProtocolVersion = 1;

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

    friend bool operator==(const FrameMsg&, const FrameMsg&) = default;
};

struct PassTimingMsg {
    std::string name;
    std::uint64_t micros = 0; // GPU time (timer query) where available, else CPU
    std::string note;         // e.g. why a pass did not run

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
// for any projector size). The node builds the image itself, exactly as
// speculum::calibration::generatePattern does for a PatternConfig of its own tile size with
// `period` and `steps`, scales it by `level`, and shows it full-screen as raw projector pixels:
// no scene, no warp (the calibration measures the projector itself).
enum class PatternKind : std::uint8_t {
    Black = 0,
    White = 1,
    GrayCode = 2,   // plane `plane` of axis `axis`, most significant first; `inverse` flips it
    PhaseShift = 3, // step `step` of `steps` of a sinusoid of `period` px along `axis`
};
enum class PatternAxis : std::uint8_t {
    Columns = 0, // varies along x: encodes the projector column
    Rows = 1,    // varies along y: encodes the projector row
};
const char* patternKindName(PatternKind kind);

// Limits on PATTERN fields, enforced on both encode and decode. Whether a Gray plane or a
// period fits the node's own projector is for the node to check (it knows its size).
constexpr std::uint32_t kMaxPatternGrayPlanes = 14; // ceil(log2(kMaxTileDimension))
constexpr std::uint32_t kMinPatternPeriod = 4;      // as calibration::patternLayout
constexpr std::uint32_t kMaxPatternPeriod = 16384;  // kMaxTileDimension
constexpr std::uint32_t kMinPatternSteps = 4;       // as calibration::patternLayout
constexpr std::uint32_t kMaxPatternSteps = 64;

struct PatternMsg {
    std::uint64_t sequence = 0; // echoed by PATTERN_DONE
    PatternKind kind = PatternKind::Black;
    PatternAxis axis = PatternAxis::Columns;
    std::uint32_t plane = 0; // GrayCode: < the axis' bit count (0 = most significant)
    bool inverse = false;    // GrayCode
    std::uint32_t step = 0;  // PhaseShift: < steps
    // The pattern set every kind belongs to (calibration::PatternConfig): period a power of two
    // in [kMinPatternPeriod, kMaxPatternPeriod], steps in [kMinPatternSteps, kMaxPatternSteps].
    std::uint32_t period = 16;
    std::uint32_t steps = 4;
    double level = 1.0;    // (0, 1]: pixel = round(level * pattern value)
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

using Message = std::variant<ChallengeMsg, HelloMsg, ConfigMsg, SceneRequestMsg, SceneChunkMsg,
                             SceneReadyMsg, FrameMsg, FrameDoneMsg, TileMsg, SwapMsg, ErrorMsg,
                             ByeMsg, PatternMsg, PatternDoneMsg>;

MessageType typeOf(const Message& message);

} // namespace speculum::protocol
