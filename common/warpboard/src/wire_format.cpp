#include "speculum/warpboard/wire_format.h"

#include <openssl/evp.h>

#include <cstring>

namespace speculum::warpboard {

namespace {

class Writer {
public:
    explicit Writer(std::size_t size) { mBytes.reserve(size); }
    void u8(std::uint8_t v) { mBytes.push_back(v); }
    void u16(std::uint16_t v) {
        u8(static_cast<std::uint8_t>(v));
        u8(static_cast<std::uint8_t>(v >> 8));
    }
    void u32(std::uint32_t v) {
        u16(static_cast<std::uint16_t>(v));
        u16(static_cast<std::uint16_t>(v >> 16));
    }
    // NUL padded; one byte always stays NUL so a device can print it as a C string.
    void text(const std::string& s, std::size_t field) {
        for (std::size_t i = 0; i < field; ++i) {
            u8(i + 1 < field && i < s.size() ? static_cast<std::uint8_t>(s[i]) : 0);
        }
    }
    void bytes(std::span<const std::uint8_t> b) { mBytes.insert(mBytes.end(), b.begin(), b.end()); }
    std::vector<std::uint8_t> take() { return std::move(mBytes); }

private:
    std::vector<std::uint8_t> mBytes;
};

class Reader {
public:
    explicit Reader(std::span<const std::uint8_t> b) : mBytes(b) {}
    std::uint8_t u8() { return mBytes[mAt++]; }
    std::uint16_t u16() {
        const std::uint16_t lo = u8();
        return static_cast<std::uint16_t>(lo | (u8() << 8));
    }
    std::uint32_t u32() {
        const std::uint32_t lo = u16();
        return lo | (static_cast<std::uint32_t>(u16()) << 16);
    }
    std::string text(std::size_t field) {
        std::string s;
        for (std::size_t i = 0; i < field; ++i) {
            const char c = static_cast<char>(u8());
            if (c == '\0') {
                mAt += field - i - 1;
                break;
            }
            s += c;
        }
        return s;
    }
    Sha256 hash() {
        Sha256 h{};
        for (auto& b : h) {
            b = u8();
        }
        return h;
    }

private:
    std::span<const std::uint8_t> mBytes;
    std::size_t mAt = 0;
};

Status checkSize(std::span<const std::uint8_t> bytes, std::size_t want, const std::string& who,
                 const char* what) {
    if (bytes.size() != want) {
        return makeError(who + ": " + what + " is " + std::to_string(bytes.size()) +
                         " bytes, the wire format's is " + std::to_string(want));
    }
    return {};
}

std::array<std::uint32_t, 256> makeCrcTable() {
    std::array<std::uint32_t, 256> table{};
    for (std::uint32_t i = 0; i < 256; ++i) {
        std::uint32_t c = i;
        for (int k = 0; k < 8; ++k) {
            c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        }
        table[i] = c;
    }
    return table;
}

} // namespace

std::string tableKindName(TableKind kind) {
    switch (kind) {
    case TableKind::Warp:
        return "warp";
    case TableKind::Alpha:
        return "alpha";
    case TableKind::Beta:
        return "beta";
    case TableKind::Transfer:
        return "transfer";
    case TableKind::Matrix:
        return "matrix";
    }
    return "kind " + std::to_string(static_cast<int>(kind));
}

std::string statusName(StatusCode code) {
    switch (code) {
    case StatusCode::Ok:
        return "OK";
    case StatusCode::BadRequest:
        return "BAD_REQUEST";
    case StatusCode::BadKind:
        return "BAD_KIND";
    case StatusCode::TooLarge:
        return "TOO_LARGE";
    case StatusCode::BadSequence:
        return "BAD_SEQUENCE";
    case StatusCode::BadCrc:
        return "BAD_CRC";
    case StatusCode::BadHash:
        return "BAD_HASH";
    case StatusCode::Incomplete:
        return "INCOMPLETE";
    case StatusCode::NotStaged:
        return "NOT_STAGED";
    case StatusCode::BadFormat:
        return "BAD_FORMAT";
    case StatusCode::Internal:
        return "INTERNAL";
    }
    return "status " + std::to_string(static_cast<int>(code));
}

std::uint32_t crc32(std::span<const std::uint8_t> bytes) {
    static const std::array<std::uint32_t, 256> table = makeCrcTable();
    std::uint32_t c = 0xFFFFFFFFu;
    for (std::uint8_t b : bytes) {
        c = table[(c ^ b) & 0xFFu] ^ (c >> 8);
    }
    return c ^ 0xFFFFFFFFu;
}

Sha256 sha256(std::span<const std::uint8_t> bytes) {
    Sha256 out{};
    unsigned int length = 0;
    const int ok =
        EVP_Digest(bytes.data(), bytes.size(), out.data(), &length, EVP_sha256(), nullptr);
    SPECULUM_CHECK(ok == 1 && length == out.size()) << "sha256: EVP_Digest failed";
    return out;
}

std::string hexOf(const Sha256& hash) {
    static const char* digits = "0123456789abcdef";
    std::string s;
    for (std::uint8_t b : hash) {
        s += digits[b >> 4];
        s += digits[b & 15];
    }
    return s;
}

std::vector<std::uint8_t> encode(const Identify& v) {
    Writer w(Identify::kSize);
    w.u32(kIdentifyMagic);
    w.u16(v.wireVersion);
    w.u16(0);
    w.text(v.serial, kSerialBytes);
    w.text(v.model, kModelBytes);
    return w.take();
}

std::vector<std::uint8_t> encode(const FirmwareVersion& v) {
    Writer w(FirmwareVersion::kSize);
    w.u16(v.major);
    w.u16(v.minor);
    w.u16(v.patch);
    w.u16(v.wireVersion);
    return w.take();
}

std::vector<std::uint8_t> encode(const Capabilities& v) {
    Writer w(Capabilities::kSize);
    w.u16(v.maxWidth);
    w.u16(v.maxHeight);
    w.u32(v.maxTableBytes);
    w.u16(v.lutDepth);
    w.u16(v.tableKinds);
    w.u32(v.maxChunkBytes);
    return w.take();
}

std::vector<std::uint8_t> encode(const TableHeader& v) {
    Writer w(TableHeader::kSize);
    w.u8(static_cast<std::uint8_t>(v.kind));
    w.u8(v.format);
    w.u16(0);
    w.u16(v.width);
    w.u16(v.height);
    w.u16(v.channels);
    w.u16(0);
    w.u32(v.totalBytes);
    w.u32(v.chunkBytes);
    w.u32(v.chunkCount);
    w.bytes(v.sha256);
    return w.take();
}

std::vector<std::uint8_t> encode(const BoardStatus& v) {
    Writer w(BoardStatus::kSize);
    w.u8(static_cast<std::uint8_t>(v.code));
    w.u8(static_cast<std::uint8_t>(v.state));
    w.u8(v.kind);
    w.u8(0);
    w.u32(v.chunksReceived);
    w.u32(v.detail);
    w.u32(v.generation);
    return w.take();
}

std::vector<std::uint8_t> encode(const StoredHash& v) {
    Writer w(StoredHash::kSize);
    w.u8(v.kind);
    w.u8(v.valid ? 1 : 0);
    w.u16(0);
    w.u32(v.totalBytes);
    w.bytes(v.sha256);
    return w.take();
}

std::vector<std::uint8_t> encodeChunk(const ChunkHeader& h, std::span<const std::uint8_t> payload) {
    SPECULUM_CHECK(payload.size() == h.payloadBytes)
        << "encodeChunk: payload " << payload.size() << " bytes, header says " << h.payloadBytes;
    Writer w(ChunkHeader::kSize + payload.size() + ChunkHeader::kTrailerSize);
    w.u32(kChunkMagic);
    w.u8(static_cast<std::uint8_t>(h.kind));
    w.u8(0);
    w.u16(0);
    w.u32(h.index);
    w.u32(h.payloadBytes);
    w.bytes(payload);
    std::vector<std::uint8_t> out = w.take();
    const std::uint32_t crc = crc32(out);
    for (int i = 0; i < 4; ++i) {
        out.push_back(static_cast<std::uint8_t>(crc >> (8 * i)));
    }
    return out;
}

Expected<Identify> decodeIdentify(std::span<const std::uint8_t> bytes, const std::string& who) {
    SPECULUM_TRY(checkSize(bytes, Identify::kSize, who, "IDENTIFY"));
    Reader r(bytes);
    if (r.u32() != kIdentifyMagic) {
        return makeError(who +
                         ": IDENTIFY does not start with \"SPWB\": not a Speculum warp board");
    }
    Identify v;
    v.wireVersion = r.u16();
    (void)r.u16();
    v.serial = r.text(kSerialBytes);
    v.model = r.text(kModelBytes);
    return v;
}

Expected<FirmwareVersion> decodeFirmwareVersion(std::span<const std::uint8_t> bytes,
                                                const std::string& who) {
    SPECULUM_TRY(checkSize(bytes, FirmwareVersion::kSize, who, "FIRMWARE_VERSION"));
    Reader r(bytes);
    FirmwareVersion v;
    v.major = r.u16();
    v.minor = r.u16();
    v.patch = r.u16();
    v.wireVersion = r.u16();
    return v;
}

Expected<Capabilities> decodeCapabilities(std::span<const std::uint8_t> bytes,
                                          const std::string& who) {
    SPECULUM_TRY(checkSize(bytes, Capabilities::kSize, who, "CAPABILITIES"));
    Reader r(bytes);
    Capabilities v;
    v.maxWidth = r.u16();
    v.maxHeight = r.u16();
    v.maxTableBytes = r.u32();
    v.lutDepth = r.u16();
    v.tableKinds = r.u16();
    v.maxChunkBytes = r.u32();
    return v;
}

Expected<TableHeader> decodeTableHeader(std::span<const std::uint8_t> bytes,
                                        const std::string& who) {
    SPECULUM_TRY(checkSize(bytes, TableHeader::kSize, who, "BEGIN_TABLE"));
    Reader r(bytes);
    TableHeader v;
    v.kind = static_cast<TableKind>(r.u8());
    v.format = r.u8();
    (void)r.u16();
    v.width = r.u16();
    v.height = r.u16();
    v.channels = r.u16();
    (void)r.u16();
    v.totalBytes = r.u32();
    v.chunkBytes = r.u32();
    v.chunkCount = r.u32();
    v.sha256 = r.hash();
    return v;
}

Expected<BoardStatus> decodeBoardStatus(std::span<const std::uint8_t> bytes,
                                        const std::string& who) {
    SPECULUM_TRY(checkSize(bytes, BoardStatus::kSize, who, "GET_STATUS"));
    Reader r(bytes);
    BoardStatus v;
    v.code = static_cast<StatusCode>(r.u8());
    v.state = static_cast<BoardState>(r.u8());
    v.kind = r.u8();
    (void)r.u8();
    v.chunksReceived = r.u32();
    v.detail = r.u32();
    v.generation = r.u32();
    return v;
}

Expected<StoredHash> decodeStoredHash(std::span<const std::uint8_t> bytes, const std::string& who) {
    SPECULUM_TRY(checkSize(bytes, StoredHash::kSize, who, "READ_HASH"));
    Reader r(bytes);
    StoredHash v;
    v.kind = r.u8();
    v.valid = r.u8() != 0;
    (void)r.u16();
    v.totalBytes = r.u32();
    v.sha256 = r.hash();
    return v;
}

Expected<ChunkHeader> decodeChunk(std::span<const std::uint8_t> bytes,
                                  std::span<const std::uint8_t>& payload, bool& crcOk,
                                  const std::string& who) {
    constexpr std::size_t kFraming = ChunkHeader::kSize + ChunkHeader::kTrailerSize;
    if (bytes.size() < kFraming) {
        return makeError(who + ": chunk of " + std::to_string(bytes.size()) +
                         " bytes is shorter than its header and CRC (20)");
    }
    Reader r(bytes);
    if (r.u32() != kChunkMagic) {
        return makeError(who + ": chunk does not start with \"SPCK\"");
    }
    ChunkHeader h;
    h.kind = static_cast<TableKind>(r.u8());
    (void)r.u8();
    (void)r.u16();
    h.index = r.u32();
    h.payloadBytes = r.u32();
    if (h.payloadBytes != bytes.size() - kFraming) {
        return makeError(who + ": chunk " + std::to_string(h.index) + " says " +
                         std::to_string(h.payloadBytes) + " payload bytes, the transfer holds " +
                         std::to_string(bytes.size() - kFraming));
    }
    payload = bytes.subspan(ChunkHeader::kSize, h.payloadBytes);
    const std::size_t crcAt = bytes.size() - ChunkHeader::kTrailerSize;
    std::uint32_t sent = 0;
    for (int i = 0; i < 4; ++i) {
        sent |= static_cast<std::uint32_t>(bytes[crcAt + static_cast<std::size_t>(i)]) << (8 * i);
    }
    crcOk = sent == crc32(bytes.first(crcAt));
    return h;
}

} // namespace speculum::warpboard
