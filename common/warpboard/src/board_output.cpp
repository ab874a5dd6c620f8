#include "speculum/warpboard/board_output.h"

namespace speculum::warpboard {

Expected<std::unique_ptr<BoardOutput>> BoardOutput::attach(const WarpOutput& selector,
                                                           const std::vector<BoardTable>& tables,
                                                           std::chrono::milliseconds wait,
                                                           Discovery discovery) {
    SPECULUM_CHECK(selector.kind == WarpOutput::Kind::Usb)
        << "BoardOutput::attach: warp output " << formatWarpOutput(selector) << " is no board";
    auto boards = UsbBoards::create(discovery);
    if (!boards) {
        return makeError("BoardOutput::attach: " + boards.error().message);
    }
    auto transport = (*boards)->openOne(selector, wait);
    if (!transport) {
        return makeError("BoardOutput::attach: " + transport.error().message);
    }
    auto board = WarpBoard::connect(std::move(transport.value()));
    if (!board) {
        return makeError("BoardOutput::attach: " + board.error().message);
    }
    std::unique_ptr<BoardOutput> out(
        new BoardOutput(std::move(board.value()), std::move(boards.value())));
    if (auto s = out->update(tables); !s) {
        return s.error();
    }
    return out;
}

Expected<std::unique_ptr<BoardOutput>>
BoardOutput::attach(std::unique_ptr<BoardTransport> transport,
                    const std::vector<BoardTable>& tables) {
    auto board = WarpBoard::connect(std::move(transport));
    if (!board) {
        return makeError("BoardOutput::attach: " + board.error().message);
    }
    std::unique_ptr<BoardOutput> out(new BoardOutput(std::move(board.value()), nullptr));
    if (auto s = out->update(tables); !s) {
        return s.error();
    }
    return out;
}

Status BoardOutput::update(const std::vector<BoardTable>& tables) {
    auto report = mBoard.upload(tables);
    if (!report) {
        const bool gone = mBoard.transport().disconnected();
        return makeError("BoardOutput::update: " + report.error().message +
                         (gone ? "; the board was unplugged during the upload and keeps its "
                                 "previous tables"
                               : "; the board keeps its previous tables"));
    }
    mReport = *report;
    const std::string& serial = mBoard.identity().serial;
    mNote = "warp on USB board " + (serial.empty() ? mBoard.transport().describe() : serial);
    return {};
}

bool BoardOutput::lost() {
    return (mBoards && mBoards->departed()) || mBoard.transport().disconnected();
}

} // namespace speculum::warpboard
