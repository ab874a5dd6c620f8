#pragma once
// Portable float maps (PFM), read per the format: "PF" (RGB) or "Pf" (grey), width and height,
// a scale whose sign gives the byte order (negative: little-endian), then the raster bottom row
// first. Shared by readImageRGBF (probes) and display::readPfm (warp tables), which word their
// own errors, so the reader says which part of the file failed.

#include "speculum/common/expected.h"

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace speculum {

struct PfmImage {
    int width = 0;
    int height = 0;
    int channels = 0;        // 3 for "PF", 1 for "Pf"
    std::vector<float> data; // width*height*channels, rows top to bottom, values as stored
};

// Where a PFM read failed, so callers can word "not a colour PFM" apart from "truncated".
enum class PfmFailure { None, Open, Header, WrongSize, Truncated };

struct PfmRead {
    PfmImage image;
    PfmFailure failure = PfmFailure::None;
    std::string reason; // what went wrong, without function or file name; empty on success
};

// Reads `file`. Sides beyond 16384, more than 64 Mpixel, channel counts other than
// `requiredChannels` (0: any) and a size other than requiredWidth x requiredHeight (0: any)
// are rejected from the header, before the raster is allocated; the raster is read only when
// the file holds all of it. Values are returned as stored (NaN and inf included): the callers
// decide what a non-finite value means.
PfmRead readPfmFile(const std::filesystem::path& file, int requiredChannels = 0,
                    int requiredWidth = 0, int requiredHeight = 0);
// The header's size and channels (image.data empty), with the same checks, the raster's
// presence included: what a caller needs to decide which size it accepts before anything is
// allocated.
PfmRead readPfmHeader(const std::filesystem::path& file);
// readPfmFile on bytes in memory (a zip entry that was size-checked before extraction).
PfmRead readPfmBytes(std::string_view bytes, int requiredChannels = 0, int requiredWidth = 0,
                     int requiredHeight = 0);
// The format's bytes for `image` (rows top first in memory): little-endian (negative scale),
// bottom row first. Contract: 1 or 3 channels, data of width*height*channels values.
std::string encodePfm(const PfmImage& image);

} // namespace speculum
