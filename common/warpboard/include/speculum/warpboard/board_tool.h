#pragma once
// What `speculum-node --board-info` and `--board-upload` do, for people setting up a wall:
// list boards and what they can hold, or put a warp table and its colour files on a board
// without running a show.

#include "speculum/common/expected.h"
#include "speculum/common/wall.h"

#include <chrono>
#include <filesystem>
#include <ostream>
#include <string>

namespace speculum::warpboard {

// Which board the commands talk to: `spec` (--board, "usb:VVVV:PPPP..."), else the
// warp_output of projector `nodeId` in `wallFile` when it names a board, else any board with the
// reference ids. Errors name selectBoard: a bad spec or wall file.
Expected<WarpOutput> selectBoard(const std::string& spec, const std::filesystem::path& wallFile,
                                 int nodeId);

// Every board matching `selector` (serial and port optional): identify, firmware,
// capabilities and the SHA-256 of each table it holds. No board is an error naming
// printBoardInfo and the selector; a board that cannot be opened is listed with the reason
// (permission denied names the udev rule) and makes the result an error.
Status printBoardInfo(const WarpOutput& selector, std::chrono::milliseconds wait,
                      std::ostream& out);

// Reads the warp table `warpFile` (PFM, `order` as the wall config's calibration_rows) and the
// colour file beside it, if any (colourFileFor), and uploads them to the one board matching
// `selector`; `force` sends them even when the board's hashes match. Errors name
// uploadBoardTables and the file or the board.
Status uploadBoardTables(const WarpOutput& selector, const std::filesystem::path& warpFile,
                         bool topDown, bool force, std::chrono::milliseconds wait,
                         std::ostream& out);

} // namespace speculum::warpboard
