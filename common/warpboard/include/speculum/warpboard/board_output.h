#pragma once
// A projector's warp stage on a USB board: what a node with `warp_output = "usb:..."` holds.
// attach() opens the board, uploads the tables (nothing when the board already holds them) and
// verifies them; the node then skips its own warp pass. Any failure is an error the node logs
// before it falls back to its GPU warp: the board keeps whatever tables it had (an interrupted
// upload is never committed).

#include "speculum/common/expected.h"
#include "speculum/common/wall.h"
#include "speculum/warpboard/usb_boards.h"
#include "speculum/warpboard/warp_board.h"

#include <chrono>
#include <memory>
#include <string>
#include <vector>

namespace speculum::warpboard {

class BoardOutput {
public:
    // Finds the board `selector` names (waiting up to `wait` for it), connects, uploads.
    // Errors name BoardOutput::attach (finding, connecting) or ::update (the upload) and carry
    // the reason from below.
    static Expected<std::unique_ptr<BoardOutput>> attach(const WarpOutput& selector,
                                                         const std::vector<BoardTable>& tables,
                                                         std::chrono::milliseconds wait,
                                                         Discovery discovery = Discovery::Auto);
    // The same over a transport already open (tests, the device model).
    static Expected<std::unique_ptr<BoardOutput>> attach(std::unique_ptr<BoardTransport> transport,
                                                         const std::vector<BoardTable>& tables);

    // The note the node's stats show for the warp and colour passes it no longer runs:
    // "warp on USB board ABC123".
    const std::string& note() const { return mNote; }
    const UploadReport& report() const { return mReport; }
    WarpBoard& board() { return mBoard; }
    // Uploads new tables (the warp or colour changed); errors as attach.
    Status update(const std::vector<BoardTable>& tables);
    // The board was unplugged since attach (hotplug; otherwise found at the next update).
    bool lost();

private:
    BoardOutput(WarpBoard board, std::unique_ptr<UsbBoards> boards)
        : mBoards(std::move(boards)), mBoard(std::move(board)) {}
    std::unique_ptr<UsbBoards> mBoards; // first: outlives the board's transport
    WarpBoard mBoard;
    UploadReport mReport;
    std::string mNote;
};

} // namespace speculum::warpboard
