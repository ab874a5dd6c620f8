#pragma once
// The device side of the warp board protocol (docs/usb-warp-board.md), written from the
// document: it answers the vendor control requests and the standard string descriptor
// requests, checks every chunk's framing and CRC-32 and every table's SHA-256, stages tables
// and swaps them in at COMMIT. Tests compare its active tables byte for byte with what the node
// meant to send, so a wrong byte on the wire fails them.
//
// Thread-safe: the umockdev ioctl handler calls it from umockdev's thread while the test reads
// it from its own.

#include "speculum/warpboard/board_transport.h"
#include "speculum/warpboard/wire_format.h"

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace speculum::test {

// What the board reports about itself (IDENTIFY, FIRMWARE_VERSION, CAPABILITIES).
struct WarpBoardModelConfig {
    warpboard::Identify identify{warpboard::kWireVersion, "ABC123", "PA99"};
    warpboard::FirmwareVersion firmware{1, 2, 0, warpboard::kWireVersion};
    warpboard::Capabilities caps{2048, 2048, 64u << 20, 4096, 0x1F, 4096};
    // A broken firmware that answers CAPABILITIES with fewer bytes (a short transfer).
    std::size_t capabilitiesReplyBytes = warpboard::Capabilities::kSize;
};

class WarpBoardModel {
public:
    struct Table {
        warpboard::TableHeader header;
        std::vector<std::uint8_t> bytes;
    };
    using Config = WarpBoardModelConfig;
    // A control transfer's outcome: a stall, or the bytes of an IN data stage.
    struct ControlReply {
        bool stall = false;
        std::vector<std::uint8_t> data;
    };

    WarpBoardModel() : WarpBoardModel(Config{}) {}
    explicit WarpBoardModel(Config config);

    // setup: the 8-byte SETUP packet; data: an OUT data stage (empty for IN).
    ControlReply control(std::span<const std::uint8_t> setup, std::span<const std::uint8_t> data);
    // One bulk OUT transfer; false: the endpoint stalls.
    bool bulkOut(std::span<const std::uint8_t> bytes);

    // The active tables (after COMMIT), by kind.
    std::optional<Table> active(warpboard::TableKind kind) const;
    std::uint32_t generation() const;
    int chunksAccepted() const;
    int badCrcChunks() const;
    // Every request code the host sent, in order (vendor requests only).
    std::vector<std::uint8_t> requests() const;
    // Makes the next bulk transfer after `n` more chunks stall (a failed transfer).
    void stallBulkAfter(int n);

private:
    warpboard::BoardStatus statusLocked() const;
    void failLocked(warpboard::StatusCode code, std::uint32_t detail = 0);

    mutable std::mutex mMutex;
    Config mConfig;
    std::map<warpboard::TableKind, Table> mActive;
    std::map<warpboard::TableKind, Table> mStaged;
    std::optional<Table> mReceiving;
    std::uint32_t mNextChunk = 0;
    warpboard::BoardStatus mStatus;
    int mChunksAccepted = 0;
    int mBadCrc = 0;
    int mStallAfter = -1;
    std::vector<std::uint8_t> mRequests;
};

// The model behind a BoardTransport, without USB: the protocol tests, and the fallback paths
// where the link fails at a chosen transfer.
class ModelTransport final : public warpboard::BoardTransport {
public:
    explicit ModelTransport(std::shared_ptr<WarpBoardModel> model) : mModel(std::move(model)) {}
    Expected<std::vector<std::uint8_t>> controlIn(std::uint8_t request, std::uint16_t value,
                                                  std::size_t length) override;
    Status controlOut(std::uint8_t request, std::uint16_t value,
                      std::span<const std::uint8_t> data) override;
    Status bulkOut(std::span<const std::uint8_t> data) override;
    bool disconnected() const override { return mGone; }
    std::string describe() const override { return "model board"; }

    // The board is unplugged after `n` more bulk transfers: every transfer from then fails.
    void unplugAfterBulk(int n) { mUnplugAfter = n; }
    // Flips one byte of the `n`th bulk transfer from now (a corrupted chunk on the wire).
    void corruptBulk(int n) { mCorruptAt = n; }

private:
    std::shared_ptr<WarpBoardModel> mModel;
    int mUnplugAfter = -1;
    int mCorruptAt = -1;
    bool mGone = false;
};

} // namespace speculum::test
