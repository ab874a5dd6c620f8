#pragma once
// Wire format. A frame is a 16-byte little-endian header, a FlatBuffers payload and, once the
// channel's session is authenticated, a 16-byte tag:
//
//   offset 0  u32 magic        kFrameMagic ('SPCL')
//   offset 4  u16 version      kProtocolVersion
//   offset 6  u16 type         MessageType, | kTaggedFrameFlag when a tag follows the payload
//   offset 8  u32 length       payload bytes (the tag not counted), at most maxPayloadBytes(type)
//   offset 12 u32 crc          CRC-32 (IEEE) of the payload
//   offset 16 payload
//   then      16-byte tag      only with kTaggedFrameFlag: AES-256-GMAC(direction key, IV =
//                              sequence u64 LE | 4 zero bytes, the 16 header bytes | payload)
//
// The sequence number counts the frames of one direction from 0 and is never sent: TCP keeps
// order, so a frame replayed, dropped, reordered, injected or reflected from the other
// direction fails the tag (auth.h: deriveSessionKeys, frameTag). Channel does the tagging.
//
// Everything that comes off the network is untrusted: the header is checked before the payload
// is read (so a huge length is refused without allocating it), and before a channel is
// authenticated only the handshake's types, each up to maxPreAuthPayloadBytes, are read at all;
// then the tag, the payload CRC, the FlatBuffers verifier before any field is read, then the
// semantic limits below.

#include "speculum/common/expected.h"
#include "speculum/protocol/messages.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

namespace speculum::protocol {

constexpr std::uint32_t kFrameMagic = 0x5350434C; // 'SPCL'
constexpr std::size_t kFrameHeaderBytes = 16;
constexpr std::uint16_t kTaggedFrameFlag = 0x8000;
constexpr std::size_t kSceneChunkBytes = 1 << 20; // data bytes per SCENE_CHUNK

// Payload limits per type, enforced on both encode and decode.
constexpr std::size_t kMaxTilePayloadBytes = 64u << 20;
constexpr std::size_t kMaxSceneChunkPayloadBytes = kSceneChunkBytes + (4u << 10);
constexpr std::size_t kMaxConfigPayloadBytes = (1u << 20) + (4u << 10);
// kMaxFrameTransforms transforms take about 650 KiB of FlatBuffers; 64 KiB would hold ~400.
constexpr std::size_t kMaxFramePayloadBytes = 1u << 20;
constexpr std::size_t kMaxSmallPayloadBytes = 64u << 10;
// Before authentication (maxPreAuthPayloadBytes): a CHALLENGE or ERROR holds one string of up to
// kMaxStringChars, a HELLO three, each plus a few dozen bytes of table and nonces.
constexpr std::size_t kMaxPreAuthSmallPayloadBytes = 8u << 10;
constexpr std::size_t kMaxPreAuthHelloPayloadBytes = 16u << 10;
// ENV_FACE: the largest face (display::kMaxEnvResolution^2 RGBA16F texels, 128 MiB) plus the
// table around it. Large, but a header claiming more is refused before anything is allocated,
// and a claimed resolution must match the texels exactly before they are copied.
constexpr std::size_t kMaxEnvFacePayloadBytes =
    std::size_t{display::kMaxEnvResolution} * display::kMaxEnvResolution * 8 + (4u << 10);

// Semantic limits, enforced on both encode and decode.
constexpr std::size_t kMaxStringChars = 4096;
constexpr std::size_t kMaxWallTomlChars = 1u << 20;
constexpr std::size_t kMaxFrameTransforms = 4096;
constexpr std::size_t kMaxFramePasses = 64;
constexpr std::uint32_t kMaxTileDimension = 16384;
constexpr std::uint64_t kMaxSceneBytes = 1ull << 30;

// Bytes of one texel of an ENV_FACE in `format`; 0 for a value that is not an EnvFaceFormat.
std::size_t envFaceBytesPerTexel(EnvFaceFormat format);

struct FrameHeader {
    std::uint32_t magic = kFrameMagic;
    std::uint16_t version = static_cast<std::uint16_t>(kProtocolVersion);
    MessageType type = MessageType::Bye;
    std::uint32_t payloadLength = 0;
    std::uint32_t payloadCrc = 0;
    bool tagged = false; // a kFrameTagBytes tag follows the payload
};

// Known-answer: crc32("123456789") == 0xCBF43926.
std::uint32_t crc32(std::span<const std::uint8_t> bytes);

// Largest payload accepted for `type`; 0 for a value that is not a MessageType.
std::size_t maxPayloadBytes(MessageType type);
bool isKnownMessageType(std::uint16_t type);
// Largest payload a channel reads for `type` before its session is authenticated: the
// handshake's types (CHALLENGE, HELLO, CONFIG, ERROR), each just above its largest valid
// message; 0 for every other type, which is refused on the header alone. So an unauthenticated
// peer costs at most one such payload at a time.
std::size_t maxPreAuthPayloadBytes(MessageType type);

std::array<std::uint8_t, kFrameHeaderBytes> encodeHeader(const FrameHeader& header);
// Needs exactly kFrameHeaderBytes. Rejects wrong magic, wrong version, unknown type and a length
// over the type's limit.
Expected<FrameHeader> parseHeader(std::span<const std::uint8_t> bytes);

// Checks the limits above on a message about to be sent or just decoded.
Status validateMessage(const Message& message);

// Header + payload. Fails (rather than producing a frame the peer would reject) when the
// message breaks a limit.
Expected<std::vector<std::uint8_t>> tryEncodeMessage(const Message& message);
// As tryEncodeMessage; a message that breaks a limit is a programming error (ContractViolation).
std::vector<std::uint8_t> encodeMessage(const Message& message);

// Verifier + field conversion + validateMessage. Does not check a CRC (it has none to check).
Expected<Message> decodePayload(MessageType type, std::span<const std::uint8_t> payload);
// Checks payload length and CRC against the (already parsed) header, then decodePayload.
Expected<Message> decodeFrame(const FrameHeader& header, std::span<const std::uint8_t> payload);
// One whole untagged frame, header included, with nothing after it (a tagged frame needs its
// channel's key and sequence: Channel checks those).
Expected<Message> decodeMessage(std::span<const std::uint8_t> frame);

// Incremental decoding of a byte stream: feed any split of bytes, pop complete messages. The
// first bad frame puts the reader into a failed state for good, because after a bad header
// there is no way to find the next frame boundary.
class FrameReader {
public:
    void feed(std::span<const std::uint8_t> bytes);
    // A message, std::nullopt when more bytes are needed, or the error that failed the stream.
    Expected<std::optional<Message>> next();

    bool failed() const { return mError.has_value(); }
    std::size_t bufferedBytes() const { return mBuffer.size() - mStart; }

private:
    std::vector<std::uint8_t> mBuffer;
    std::size_t mStart = 0; // consumed prefix of mBuffer, dropped lazily
    std::optional<FrameHeader> mHeader;
    std::optional<Error> mError;
};

} // namespace speculum::protocol
