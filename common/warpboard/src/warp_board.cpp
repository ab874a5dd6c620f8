#include "speculum/warpboard/warp_board.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <limits>

namespace speculum::warpboard {

namespace {

constexpr std::uint8_t req(Request r) {
    return static_cast<std::uint8_t>(r);
}

// The protocol fixes float32 little-endian; the host's floats are IEEE-754 in its own order.
void appendFloat(std::vector<std::uint8_t>& out, float v) {
    const auto bits = std::bit_cast<std::uint32_t>(v);
    for (int i = 0; i < 4; ++i) {
        out.push_back(static_cast<std::uint8_t>(bits >> (8 * i)));
    }
}

BoardTable floats(TableKind kind, int width, int height, int channels,
                  const std::vector<float>& values) {
    BoardTable t;
    t.kind = kind;
    t.width = static_cast<std::uint16_t>(width);
    t.height = static_cast<std::uint16_t>(height);
    t.channels = static_cast<std::uint16_t>(channels);
    t.bytes.reserve(values.size() * 4);
    for (float v : values) {
        appendFloat(t.bytes, v);
    }
    return t;
}

// Chunks never exceed this, whatever the board offers: a 64 KiB transfer is what usbfs moves
// without splitting, and it bounds the host's buffer.
constexpr std::uint32_t kHostMaxChunk = 65536;
// The smallest useful chunk a board may ask for; below it the framing dominates.
constexpr std::uint32_t kMinChunk = 64;

} // namespace

Expected<std::vector<BoardTable>> makeBoardTables(const display::WarpLut& warp,
                                                  const display::ColourCorrection* colour) {
    constexpr int kMaxSide = std::numeric_limits<std::uint16_t>::max();
    if (warp.width < 1 || warp.height < 1 || warp.width > kMaxSide || warp.height > kMaxSide) {
        return makeError("makeBoardTables: warp table " + std::to_string(warp.width) + "x" +
                         std::to_string(warp.height) + " has a side outside 1..65535");
    }
    SPECULUM_CHECK(warp.data.size() == static_cast<size_t>(warp.width) * warp.height * 3)
        << "makeBoardTables: warp data " << warp.data.size() << " for " << warp.width << "x"
        << warp.height;
    const display::ColourCorrection identity = [&] {
        display::ColourCorrection c;
        c.width = warp.width;
        c.height = warp.height;
        return c;
    }();
    const display::ColourCorrection& c = colour ? *colour : identity;
    SPECULUM_CHECK(c.width == warp.width && c.height == warp.height)
        << "makeBoardTables: colour " << c.width << "x" << c.height << " for a warp of "
        << warp.width << "x" << warp.height;
    const size_t pixels = static_cast<size_t>(warp.width) * warp.height;
    std::vector<BoardTable> tables;
    tables.push_back(floats(TableKind::Warp, warp.width, warp.height, 3, warp.data));
    tables.push_back(floats(TableKind::Alpha, warp.width, warp.height, 1,
                            c.alpha.empty() ? std::vector<float>(pixels, 1.0f) : c.alpha));
    tables.push_back(floats(TableKind::Beta, warp.width, warp.height, 1,
                            c.beta.empty() ? std::vector<float>(pixels, 0.0f) : c.beta));
    // The board always gets a LUT: where the node would use the sRGB encode, its samples.
    constexpr int n = display::ColourCorrection::kTransferSize;
    std::vector<float> lut;
    lut.reserve(static_cast<size_t>(3) * n);
    for (int ch = 0; ch < 3; ++ch) {
        for (int i = 0; i < n; ++i) {
            lut.push_back(c.inverseTransfer[static_cast<size_t>(ch)].empty()
                              ? static_cast<float>(display::driveOf(c, ch, i / double(n - 1)))
                              : c.inverseTransfer[static_cast<size_t>(ch)][static_cast<size_t>(i)]);
        }
    }
    tables.push_back(floats(TableKind::Transfer, n, 3, 1, lut));
    tables.push_back(
        floats(TableKind::Matrix, 3, 3, 1, std::vector<float>(c.matrix.begin(), c.matrix.end())));
    return tables;
}

Expected<WarpBoard> WarpBoard::connect(std::unique_ptr<BoardTransport> transport) {
    SPECULUM_CHECK(transport) << "WarpBoard::connect: no transport";
    WarpBoard board(std::move(transport));
    const std::string who = "WarpBoard::connect (" + board.mTransport->describe() + ")";
    auto identify = board.mTransport->controlIn(req(Request::Identify), 0, Identify::kSize);
    if (!identify) {
        return makeError(who + ": IDENTIFY: " + identify.error().message);
    }
    auto id = decodeIdentify(*identify, who);
    if (!id) {
        return id.error();
    }
    board.mIdentity = *id;
    auto fw = board.mTransport->controlIn(req(Request::FirmwareVersion), 0, FirmwareVersion::kSize);
    if (!fw) {
        return makeError(who + ": FIRMWARE_VERSION: " + fw.error().message);
    }
    auto firmware = decodeFirmwareVersion(*fw, who);
    if (!firmware) {
        return firmware.error();
    }
    board.mFirmware = *firmware;
    if (board.mFirmware.wireVersion != kWireVersion ||
        board.mIdentity.wireVersion != kWireVersion) {
        return makeError(who + ": wrong firmware version: board serial " + board.mIdentity.serial +
                         " runs firmware " + std::to_string(board.mFirmware.major) + "." +
                         std::to_string(board.mFirmware.minor) + "." +
                         std::to_string(board.mFirmware.patch) + " speaking wire version " +
                         std::to_string(board.mFirmware.wireVersion) +
                         ", this node speaks wire version " + std::to_string(kWireVersion) +
                         " (docs/usb-warp-board.md): update the board's firmware or the node");
    }
    auto caps = board.mTransport->controlIn(req(Request::Capabilities), 0, Capabilities::kSize);
    if (!caps) {
        return makeError(who + ": CAPABILITIES: " + caps.error().message);
    }
    auto capabilities = decodeCapabilities(*caps, who);
    if (!capabilities) {
        return capabilities.error();
    }
    board.mCaps = *capabilities;
    if (board.mCaps.maxChunkBytes < kMinChunk) {
        return makeError(who + ": CAPABILITIES max_chunk_bytes = " +
                         std::to_string(board.mCaps.maxChunkBytes) + " is below the minimum 64");
    }
    return board;
}

std::string WarpBoard::where() const {
    return "board " + (mIdentity.serial.empty() ? std::string("(no serial)") : mIdentity.serial) +
           " at " + mTransport->describe();
}

std::string WarpBoard::summary() const {
    std::string kinds;
    for (int k = 1; k <= kTableKindCount; ++k) {
        if (mCaps.tableKinds & kindBit(static_cast<TableKind>(k))) {
            kinds += (kinds.empty() ? "" : ",") + tableKindName(static_cast<TableKind>(k));
        }
    }
    return "serial " + mIdentity.serial + ", model " + mIdentity.model + ", firmware " +
           std::to_string(mFirmware.major) + "." + std::to_string(mFirmware.minor) + "." +
           std::to_string(mFirmware.patch) + " (wire " + std::to_string(mFirmware.wireVersion) +
           "), max " + std::to_string(mCaps.maxWidth) + "x" + std::to_string(mCaps.maxHeight) +
           ", max table " + std::to_string(mCaps.maxTableBytes) + " bytes, LUT depth " +
           std::to_string(mCaps.lutDepth) + ", chunk " + std::to_string(mCaps.maxChunkBytes) +
           " bytes, tables " + (kinds.empty() ? "none" : kinds) + "; " + mTransport->describe();
}

Status WarpBoard::fits(const std::vector<BoardTable>& tables) const {
    const std::string who = "WarpBoard::fits (" + where() + ")";
    for (const BoardTable& t : tables) {
        const std::string name = tableKindName(t.kind) + " table " + std::to_string(t.width) + "x" +
                                 std::to_string(t.height);
        if (!(mCaps.tableKinds & kindBit(t.kind))) {
            return makeError(who + ": the board does not support " + tableKindName(t.kind) +
                             " tables");
        }
        if (t.kind == TableKind::Transfer) {
            if (t.width > mCaps.lutDepth) {
                return makeError(who + ": " + name + ": a LUT of " + std::to_string(t.width) +
                                 " entries is deeper than the board's " +
                                 std::to_string(mCaps.lutDepth));
            }
        } else if (t.kind != TableKind::Matrix &&
                   (t.width > mCaps.maxWidth || t.height > mCaps.maxHeight)) {
            return makeError(who + ": " + name + " is larger than the board can hold (max " +
                             std::to_string(mCaps.maxWidth) + "x" +
                             std::to_string(mCaps.maxHeight) + ")");
        }
        if (t.bytes.size() > mCaps.maxTableBytes) {
            return makeError(who + ": " + name + " is " + std::to_string(t.bytes.size()) +
                             " bytes, more than the board can hold (max_table_bytes " +
                             std::to_string(mCaps.maxTableBytes) + ")");
        }
    }
    return {};
}

Expected<BoardStatus> WarpBoard::status(const std::string& who) {
    auto bytes = mTransport->controlIn(req(Request::GetStatus), 0, BoardStatus::kSize);
    if (!bytes) {
        return makeError(who + ": GET_STATUS: " + bytes.error().message);
    }
    return decodeBoardStatus(*bytes, who);
}

Expected<StoredHash> WarpBoard::storedHash(TableKind kind) {
    const std::string who = "WarpBoard::storedHash (" + where() + ")";
    auto bytes = mTransport->controlIn(req(Request::ReadHash), static_cast<std::uint16_t>(kind),
                                       StoredHash::kSize);
    if (!bytes) {
        return makeError(who + ": READ_HASH " + tableKindName(kind) + ": " + bytes.error().message);
    }
    auto stored = decodeStoredHash(*bytes, who);
    if (stored && stored->kind != static_cast<std::uint8_t>(kind)) {
        return makeError(who + ": READ_HASH " + tableKindName(kind) + " answered for kind " +
                         std::to_string(stored->kind));
    }
    return stored;
}

Status WarpBoard::sendTable(const BoardTable& table, UploadReport& report) {
    const std::string who = "WarpBoard::upload (" + where() + ")";
    const std::string name = tableKindName(table.kind) + " table";
    const std::uint32_t chunk =
        std::min({mCaps.maxChunkBytes, kHostMaxChunk,
                  std::max<std::uint32_t>(static_cast<std::uint32_t>(table.bytes.size()), 1)});
    TableHeader h;
    h.kind = table.kind;
    h.width = table.width;
    h.height = table.height;
    h.channels = table.channels;
    h.totalBytes = static_cast<std::uint32_t>(table.bytes.size());
    h.chunkBytes = chunk;
    h.chunkCount = static_cast<std::uint32_t>((table.bytes.size() + chunk - 1) / chunk);
    h.sha256 = table.sha256();
    if (auto s = mTransport->controlOut(req(Request::BeginTable), 0, encode(h)); !s) {
        auto st = mTransport->disconnected() ? Expected<BoardStatus>(s.error()) : status(who);
        return makeError(who + ": BEGIN_TABLE " + name + ": " + s.error().message +
                         (st ? "; board status " + statusName(st->code) : std::string()));
    }
    const std::span<const std::uint8_t> all(table.bytes);
    for (std::uint32_t i = 0; i < h.chunkCount; ++i) {
        const size_t at = static_cast<size_t>(i) * chunk;
        const size_t n = std::min<size_t>(chunk, all.size() - at);
        ChunkHeader c{table.kind, i, static_cast<std::uint32_t>(n)};
        if (auto s = mTransport->bulkOut(encodeChunk(c, all.subspan(at, n))); !s) {
            return makeError(who + ": " + name + " chunk " + std::to_string(i) + " of " +
                             std::to_string(h.chunkCount) + ": " + s.error().message);
        }
        ++report.chunks;
        report.bytes += n;
    }
    if (auto s = mTransport->controlOut(req(Request::EndTable),
                                        static_cast<std::uint16_t>(table.kind), {});
        !s) {
        auto st = status(who);
        return makeError(who + ": END_TABLE " + name + ": " + s.error().message +
                         (st ? "; board status " + statusName(st->code) + " (detail " +
                                   std::to_string(st->detail) + ", " +
                                   std::to_string(st->chunksReceived) + " chunks received)"
                             : std::string()));
    }
    auto st = status(who);
    if (!st) {
        return st.error();
    }
    if (st->code != StatusCode::Ok || st->state != BoardState::Staged) {
        return makeError(who + ": " + name + " not staged: board status " + statusName(st->code) +
                         " (detail " + std::to_string(st->detail) + ", " +
                         std::to_string(st->chunksReceived) + " of " +
                         std::to_string(h.chunkCount) + " chunks received)");
    }
    return {};
}

Expected<UploadReport> WarpBoard::upload(const std::vector<BoardTable>& tables, bool force) {
    SPECULUM_TRY(fits(tables));
    const std::string who = "WarpBoard::upload (" + where() + ")";
    UploadReport report;
    if (!force) {
        bool same = true;
        for (const BoardTable& t : tables) {
            auto stored = storedHash(t.kind);
            if (!stored) {
                return stored.error();
            }
            same = same && stored->valid && stored->sha256 == t.sha256() &&
                   stored->totalBytes == t.bytes.size();
        }
        if (same) {
            report.unchanged = true;
            auto st = status(who);
            if (!st) {
                return st.error();
            }
            report.generation = st->generation;
            return report;
        }
    }
    std::uint16_t mask = 0;
    for (const BoardTable& t : tables) {
        if (auto s = sendTable(t, report); !s) {
            // The board still shows its previous tables; drop what it staged, where it is there.
            if (!mTransport->disconnected()) {
                (void)mTransport->controlOut(req(Request::Abort), 0, {});
            }
            return s.error();
        }
        mask = static_cast<std::uint16_t>(mask | kindBit(t.kind));
    }
    if (auto s = mTransport->controlOut(req(Request::Commit), mask, {}); !s) {
        return makeError(who + ": COMMIT: " + s.error().message);
    }
    auto st = status(who);
    if (!st) {
        return st.error();
    }
    if (st->code != StatusCode::Ok) {
        return makeError(who + ": COMMIT: board status " + statusName(st->code));
    }
    report.generation = st->generation;
    for (const BoardTable& t : tables) {
        auto stored = storedHash(t.kind);
        if (!stored) {
            return stored.error();
        }
        if (!stored->valid || stored->sha256 != t.sha256()) {
            return makeError(who + ": read-back of the " + tableKindName(t.kind) +
                             " table: the board holds " + hexOf(stored->sha256) + ", sent " +
                             hexOf(t.sha256()));
        }
    }
    return report;
}

} // namespace speculum::warpboard
