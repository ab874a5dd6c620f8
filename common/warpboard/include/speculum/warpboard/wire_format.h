#pragma once
// The USB warp board's wire format, version 1 (docs/usb-warp-board.md is the specification; the
// offsets below are its tables). Every multi-byte field is little-endian. Shared by the host
// (warp_board.h) and the tests' device model, so both sides read one definition.

#include "speculum/common/expected.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace speculum::warpboard {

inline constexpr std::uint16_t kWireVersion = 1;
// The reference firmware's ids (deploy/udev/70-speculum-warp-board.rules): what --board-info
// lists when no board is configured.
inline constexpr std::uint16_t kDefaultVendorId = 0x1d50;
inline constexpr std::uint16_t kDefaultProductId = 0x6099;

inline constexpr std::uint8_t kInterface = 0;
inline constexpr std::uint8_t kBulkOutEndpoint = 0x01;
// bmRequestType: vendor, recipient interface; IN = device to host.
inline constexpr std::uint8_t kRequestTypeIn = 0xC1;
inline constexpr std::uint8_t kRequestTypeOut = 0x41;

enum class Request : std::uint8_t {
    Identify = 0x01,        // IN, Identify
    FirmwareVersion = 0x02, // IN, FirmwareVersion
    Capabilities = 0x03,    // IN, Capabilities
    BeginTable = 0x10,      // OUT, TableHeader
    GetStatus = 0x11,       // IN, BoardStatus
    EndTable = 0x12,        // OUT, no data, wValue = kind
    Commit = 0x20,          // OUT, no data, wValue = mask of kinds (bit kind-1)
    ReadHash = 0x21,        // IN, StoredHash, wValue = kind
    Abort = 0x22,           // OUT, no data: drops every staged table
};

enum class TableKind : std::uint8_t {
    Warp = 1,     // width x height x 3 float32: u, v, confidence (NaN u: off the screen)
    Alpha = 2,    // width x height float32: blend weight
    Beta = 3,     // width x height float32: black lift
    Transfer = 4, // depth x 3 rows float32: inverse transfer, R row then G then B
    Matrix = 5,   // 3 x 3 float32, row-major: target gamut -> projector primaries
};
inline constexpr int kTableKindCount = 5;
std::string tableKindName(TableKind kind);
inline std::uint16_t kindBit(TableKind kind) {
    return static_cast<std::uint16_t>(1u << (static_cast<unsigned>(kind) - 1));
}

enum class StatusCode : std::uint8_t {
    Ok = 0,
    BadRequest = 1,  // unknown request, wrong wLength
    BadKind = 2,     // a kind the board does not support
    TooLarge = 3,    // beyond the capabilities
    BadSequence = 4, // a chunk out of order, or no table begun
    BadCrc = 5,      // detail = chunk index
    BadHash = 6,     // the table's SHA-256 does not match its header
    Incomplete = 7,  // END_TABLE before every chunk arrived; detail = chunks received
    NotStaged = 8,   // COMMIT of a kind with no staged table
    BadFormat = 9,   // header fields inconsistent (bytes != width*height*channels*4)
    Internal = 10,
};
std::string statusName(StatusCode code);

enum class BoardState : std::uint8_t { Idle = 0, Receiving = 1, Staged = 2 };

inline constexpr std::uint32_t kIdentifyMagic = 0x42575053; // "SPWB" on the wire
inline constexpr std::uint32_t kChunkMagic = 0x4B435053;    // "SPCK" on the wire
inline constexpr std::size_t kSerialBytes = 32;
inline constexpr std::size_t kModelBytes = 8;

struct Identify {
    static constexpr std::size_t kSize = 48;
    std::uint16_t wireVersion = kWireVersion;
    std::string serial; // at most 31 characters on the wire (NUL padded)
    std::string model;  // at most 7
};

struct FirmwareVersion {
    static constexpr std::size_t kSize = 8;
    std::uint16_t major = 0;
    std::uint16_t minor = 0;
    std::uint16_t patch = 0;
    std::uint16_t wireVersion = kWireVersion; // the wire version this firmware speaks
};

struct Capabilities {
    static constexpr std::size_t kSize = 16;
    std::uint16_t maxWidth = 0;
    std::uint16_t maxHeight = 0;
    std::uint32_t maxTableBytes = 0;
    std::uint16_t lutDepth = 0;   // most entries per channel of a transfer table
    std::uint16_t tableKinds = 0; // bit kind-1
    std::uint32_t maxChunkBytes = 0;
};

using Sha256 = std::array<std::uint8_t, 32>;

struct TableHeader {
    static constexpr std::size_t kSize = 56;
    static constexpr std::uint8_t kFormatFloat32 = 1;
    TableKind kind = TableKind::Warp;
    std::uint8_t format = kFormatFloat32;
    std::uint16_t width = 0;
    std::uint16_t height = 0;
    std::uint16_t channels = 0;
    std::uint32_t totalBytes = 0;
    std::uint32_t chunkBytes = 0; // payload of every chunk but the last
    std::uint32_t chunkCount = 0;
    Sha256 sha256{};
};

struct ChunkHeader {
    static constexpr std::size_t kSize = 16;
    static constexpr std::size_t kTrailerSize = 4; // CRC-32
    TableKind kind = TableKind::Warp;
    std::uint32_t index = 0;
    std::uint32_t payloadBytes = 0;
};

struct BoardStatus {
    static constexpr std::size_t kSize = 16;
    StatusCode code = StatusCode::Ok;
    BoardState state = BoardState::Idle;
    std::uint8_t kind = 0;
    std::uint32_t chunksReceived = 0;
    std::uint32_t detail = 0;
    std::uint32_t generation = 0; // commits so far
};

struct StoredHash {
    static constexpr std::size_t kSize = 40;
    std::uint8_t kind = 0;
    bool valid = false; // the board holds an active table of this kind
    std::uint32_t totalBytes = 0;
    Sha256 sha256{};
};

// CRC-32/ISO-HDLC (the zlib / Ethernet CRC): polynomial 0x04C11DB7 reflected (0xEDB88320),
// initial value 0xFFFFFFFF, final XOR 0xFFFFFFFF; "123456789" gives 0xCBF43926.
std::uint32_t crc32(std::span<const std::uint8_t> bytes);
Sha256 sha256(std::span<const std::uint8_t> bytes);
std::string hexOf(const Sha256& hash);

std::vector<std::uint8_t> encode(const Identify& v);
std::vector<std::uint8_t> encode(const FirmwareVersion& v);
std::vector<std::uint8_t> encode(const Capabilities& v);
std::vector<std::uint8_t> encode(const TableHeader& v);
std::vector<std::uint8_t> encode(const BoardStatus& v);
std::vector<std::uint8_t> encode(const StoredHash& v);
// One bulk transfer: header, payload, CRC-32 of both.
std::vector<std::uint8_t> encodeChunk(const ChunkHeader& h, std::span<const std::uint8_t> payload);

// Decoders check the size first (exactly kSize) and name `who` in their errors.
Expected<Identify> decodeIdentify(std::span<const std::uint8_t> bytes, const std::string& who);
Expected<FirmwareVersion> decodeFirmwareVersion(std::span<const std::uint8_t> bytes,
                                                const std::string& who);
Expected<Capabilities> decodeCapabilities(std::span<const std::uint8_t> bytes,
                                          const std::string& who);
Expected<TableHeader> decodeTableHeader(std::span<const std::uint8_t> bytes,
                                        const std::string& who);
Expected<BoardStatus> decodeBoardStatus(std::span<const std::uint8_t> bytes,
                                        const std::string& who);
Expected<StoredHash> decodeStoredHash(std::span<const std::uint8_t> bytes, const std::string& who);
// A whole bulk transfer: magic and length checked (errors), the CRC into `crcOk` (a device
// answers a bad CRC with its own status code); `payload` points into `bytes`.
Expected<ChunkHeader> decodeChunk(std::span<const std::uint8_t> bytes,
                                  std::span<const std::uint8_t>& payload, bool& crcOk,
                                  const std::string& who);

} // namespace speculum::warpboard
