#include "speculum/warpboard/board_tool.h"

#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"
#include "speculum/warpboard/usb_boards.h"
#include "speculum/warpboard/warp_board.h"
#include "speculum/warpboard/wire_format.h"

#include <optional>

namespace speculum::warpboard {

namespace {

constexpr TableKind kAllKinds[] = {TableKind::Warp, TableKind::Alpha, TableKind::Beta,
                                   TableKind::Transfer, TableKind::Matrix};

} // namespace

Expected<WarpOutput> selectBoard(const std::string& spec, const std::filesystem::path& wallFile,
                                 int nodeId) {
    WarpOutput selector{WarpOutput::Kind::Usb, kDefaultVendorId, kDefaultProductId, "", ""};
    if (!spec.empty()) {
        auto parsed = parseWarpOutput(spec, "--board");
        if (!parsed) {
            return makeError("selectBoard: " + parsed.error().message);
        }
        if (parsed->kind != WarpOutput::Kind::Usb) {
            return makeError("selectBoard: --board = \"" + spec +
                             "\" names no board (usb:VVVV:PPPP[:serial=S][:port=B-P.P])");
        }
        return parsed;
    }
    if (!wallFile.empty()) {
        auto wall = loadWallConfig(wallFile);
        if (!wall) {
            return makeError("selectBoard: " + wall.error().message);
        }
        for (const ProjectorConfig& p : wall->projectors) {
            if (p.id == nodeId && p.warpOutput.kind == WarpOutput::Kind::Usb) {
                selector = p.warpOutput;
            }
        }
    }
    return selector;
}

Status printBoardInfo(const WarpOutput& selector, std::chrono::milliseconds wait,
                      std::ostream& out) {
    auto boards = UsbBoards::create();
    if (!boards) {
        return makeError("printBoardInfo: " + boards.error().message);
    }
    auto found = (*boards)->find(selector, wait);
    if (!found) {
        return makeError("printBoardInfo: " + found.error().message);
    }
    if (found->empty()) {
        return makeError("printBoardInfo: no warp board matching " + formatWarpOutput(selector) +
                         " is plugged in");
    }
    std::string failures;
    for (const UsbBoardEntry& e : *found) {
        out << e.describe() << "\n";
        auto transport = (*boards)->open(e);
        auto board = transport ? WarpBoard::connect(std::move(transport.value()))
                               : Expected<WarpBoard>(transport.error());
        if (!board) {
            out << "  error: " << board.error().message << "\n";
            failures += (failures.empty() ? "" : "; ") + board.error().message;
            continue;
        }
        out << "  " << board->summary() << "\n";
        for (TableKind kind : kAllKinds) {
            auto h = board->storedHash(kind);
            out << "  " << tableKindName(kind) << ": "
                << (!h ? "error: " + h.error().message
                    : h->valid
                        ? std::to_string(h->totalBytes) + " bytes, sha256 " + hexOf(h->sha256)
                        : std::string("none"))
                << "\n";
        }
    }
    if (!failures.empty()) {
        return makeError("printBoardInfo: " + failures);
    }
    return {};
}

Status uploadBoardTables(const WarpOutput& selector, const std::filesystem::path& warpFile,
                         bool topDown, bool force, std::chrono::milliseconds wait,
                         std::ostream& out) {
    auto warp = display::readPfm(warpFile, topDown ? display::RowOrder::TopDown
                                                   : display::RowOrder::BottomUp);
    if (!warp) {
        return makeError("uploadBoardTables: " + warp.error().message);
    }
    std::optional<display::ColourCorrection> colour;
    const std::filesystem::path colourFile = display::colourFileFor(warpFile);
    if (std::filesystem::exists(colourFile)) {
        auto c = display::readColourCorrection(colourFile, warp->width, warp->height);
        if (!c) {
            return makeError("uploadBoardTables: " + c.error().message);
        }
        colour = std::move(c.value());
    }
    auto tables = makeBoardTables(*warp, colour ? &*colour : nullptr);
    if (!tables) {
        return makeError("uploadBoardTables: " + tables.error().message);
    }
    auto boards = UsbBoards::create();
    if (!boards) {
        return makeError("uploadBoardTables: " + boards.error().message);
    }
    auto transport = (*boards)->openOne(selector, wait);
    if (!transport) {
        return makeError("uploadBoardTables: " + transport.error().message);
    }
    auto board = WarpBoard::connect(std::move(transport.value()));
    if (!board) {
        return makeError("uploadBoardTables: " + board.error().message);
    }
    auto report = board->upload(*tables, force);
    if (!report) {
        return makeError("uploadBoardTables: " + report.error().message +
                         "; the board keeps its previous tables");
    }
    out << board->summary() << "\n";
    out << warpFile.string() << (colour ? " and " + colourFile.string() : std::string())
        << (report->unchanged ? ": the board already holds these tables"
                              : ": uploaded " + std::to_string(report->bytes) + " bytes in " +
                                    std::to_string(report->chunks) +
                                    " chunks, committed and verified (generation " +
                                    std::to_string(report->generation) + ")")
        << "\n";
    for (const BoardTable& t : *tables) {
        out << "  " << tableKindName(t.kind) << ": " << t.bytes.size() << " bytes, sha256 "
            << hexOf(t.sha256()) << "\n";
    }
    return {};
}

} // namespace speculum::warpboard
