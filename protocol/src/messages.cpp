#include "speculum/protocol/messages.h"

#include <type_traits>

namespace speculum::protocol {

// typeOf relies on the variant order matching MessageType.
static_assert(std::is_same_v<std::variant_alternative_t<0, Message>, ChallengeMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<1, Message>, HelloMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<2, Message>, ConfigMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<3, Message>, SceneRequestMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<4, Message>, SceneChunkMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<5, Message>, SceneReadyMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<6, Message>, FrameMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<7, Message>, FrameDoneMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<8, Message>, TileMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<9, Message>, SwapMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<10, Message>, ErrorMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<11, Message>, ByeMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<12, Message>, PatternMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<13, Message>, PatternDoneMsg>);
static_assert(std::is_same_v<std::variant_alternative_t<14, Message>, EnvFaceMsg>);
static_assert(std::variant_size_v<Message> == 15);

const char* messageTypeName(MessageType type) {
    switch (type) {
    case MessageType::Challenge:
        return "CHALLENGE";
    case MessageType::Hello:
        return "HELLO";
    case MessageType::Config:
        return "CONFIG";
    case MessageType::SceneRequest:
        return "SCENE_REQUEST";
    case MessageType::SceneChunk:
        return "SCENE_CHUNK";
    case MessageType::SceneReady:
        return "SCENE_READY";
    case MessageType::Frame:
        return "FRAME";
    case MessageType::FrameDone:
        return "FRAME_DONE";
    case MessageType::Tile:
        return "TILE";
    case MessageType::Swap:
        return "SWAP";
    case MessageType::Error:
        return "ERROR";
    case MessageType::Bye:
        return "BYE";
    case MessageType::Pattern:
        return "PATTERN";
    case MessageType::PatternDone:
        return "PATTERN_DONE";
    case MessageType::EnvFace:
        return "ENV_FACE";
    }
    return "UNKNOWN";
}

const char* envFaceFormatName(EnvFaceFormat format) {
    switch (format) {
    case EnvFaceFormat::Rgba16F:
        return "RGBA16F";
    case EnvFaceFormat::Rgba8:
        return "RGBA8";
    }
    return "unknown";
}

MessageType typeOf(const Message& message) {
    // The variant alternatives are declared in MessageType order, starting at 1.
    return static_cast<MessageType>(message.index() + 1);
}

} // namespace speculum::protocol
