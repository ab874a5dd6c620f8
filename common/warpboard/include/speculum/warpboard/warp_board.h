#pragma once
// The host side of the warp board protocol (docs/usb-warp-board.md): identify the board, check
// its firmware and capabilities, upload a projector's tables in CRC-checked chunks, commit them
// atomically and verify the board's stored SHA-256 against what was sent.

#include "speculum/common/expected.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"
#include "speculum/warpboard/board_transport.h"
#include "speculum/warpboard/wire_format.h"

#include <memory>
#include <string>
#include <vector>

namespace speculum::warpboard {

// One table as it goes on the wire: float32 little-endian, rows top to bottom.
struct BoardTable {
    TableKind kind = TableKind::Warp;
    std::uint16_t width = 0;
    std::uint16_t height = 0;
    std::uint16_t channels = 1;
    std::vector<std::uint8_t> bytes;
    Sha256 sha256() const { return warpboard::sha256(bytes); }
};

// Everything a board needs to replace the node's warp pass. Without a colour correction the
// board gets the identity one (alpha 1, beta 0, sRGB encode, identity matrix), so the tables it
// holds always say completely what it does. Errors name makeBoardTables: a side beyond 65535.
Expected<std::vector<BoardTable>> makeBoardTables(const display::WarpLut& warp,
                                                  const display::ColourCorrection* colour);

struct UploadReport {
    bool unchanged = false;  // the board already held these tables: nothing was sent
    std::uint64_t bytes = 0; // table bytes sent
    int chunks = 0;
    std::uint32_t generation = 0; // the board's commit counter afterwards
};

class WarpBoard {
public:
    // Reads IDENTIFY, FIRMWARE_VERSION and CAPABILITIES. Errors (naming WarpBoard::connect and
    // the board): a transfer failed or was short, not a Speculum board, a wire version other
    // than kWireVersion ("wrong firmware version": update the firmware or the node).
    static Expected<WarpBoard> connect(std::unique_ptr<BoardTransport> transport);

    const Identify& identity() const { return mIdentity; }
    const FirmwareVersion& firmware() const { return mFirmware; }
    const Capabilities& capabilities() const { return mCaps; }
    BoardTransport& transport() { return *mTransport; }

    // Whether the board can hold `tables`; the error names WarpBoard::fits, the table and the
    // limit it exceeds. Nothing is sent.
    Status fits(const std::vector<BoardTable>& tables) const;
    // fits, then (unless the board's stored hashes already match, or `force`) BEGIN_TABLE,
    // chunks, END_TABLE for each table, one COMMIT, and a READ_HASH per table compared to the
    // local SHA-256. Any failure before COMMIT leaves the board's previous tables active (an
    // ABORT is sent where the board is still there). Errors name WarpBoard::upload, the table,
    // the chunk and the board's status code.
    Expected<UploadReport> upload(const std::vector<BoardTable>& tables, bool force = false);
    // READ_HASH of one kind.
    Expected<StoredHash> storedHash(TableKind kind);

    // "serial ABC123, firmware 1.2.0 (wire 1), max 2048x2048, ...": for --board-info and logs.
    std::string summary() const;

private:
    explicit WarpBoard(std::unique_ptr<BoardTransport> transport)
        : mTransport(std::move(transport)) {}
    Expected<BoardStatus> status(const std::string& who);
    Status sendTable(const BoardTable& table, UploadReport& report);
    std::string where() const;

    std::unique_ptr<BoardTransport> mTransport;
    Identify mIdentity;
    FirmwareVersion mFirmware;
    Capabilities mCaps;
};

} // namespace speculum::warpboard
