#pragma once
// Per-projector photometric correction, applied by the warp stage right after the geometric
// lookup, in linear light (one GPU pass: tile -> warp -> colour -> output transfer). Written by
// speculum-calibrate next to the projector's warp table, read by the node and the evaluation.
//
// For a tile colour c (linear, the common target gamut, 0..1) the projector is driven with
//   l    = matrix * c                          (target gamut -> this projector's primaries)
//   l'   = l * alpha * (1 - beta) + beta       (blend and black lift, MPCDI's order)
//   d_ch = inverseTransfer_ch(l'_ch)           (linear light -> drive value, 0..1)
// and d is quantised to 8 bits with ordered dithering. Without an inverse transfer the drive
// value is the sRGB encode (common/color.h, shaders/glsl/output.glsl): the nominal projector
// is an sRGB display. Alpha and beta are per projector pixel, beta in units of the projector's
// own range (0 = its black, 1 = its white), as MPCDI's alpha and beta maps are; gamma is kept
// beside the LUT for formats that carry a gamma only.
//
// Files: <stem>-colour.toml (matrix, gamma, the map files' names), <stem>-alpha.pfm and
// <stem>-beta.pfm (grey PFM, projector size, bottom row first like the warp tables),
// <stem>-transfer.pfm (RGB PFM, kTransferSize x 1: the inverse transfer per channel), where
// <stem> is the warp table's file name without ".pfm".

#include "speculum/common/expected.h"

#include <array>
#include <filesystem>
#include <optional>
#include <vector>

namespace speculum::display {

struct ColourCorrection {
    // Entries of an inverse transfer LUT: 1024 keeps the step between entries (0.001 of the
    // range) below a 10-bit output step.
    static constexpr int kTransferSize = 1024;

    int width = 0; // projector pixels
    int height = 0;
    std::vector<float> alpha; // width*height, rows top to bottom; empty: 1 everywhere
    std::vector<float> beta;  // width*height; empty: 0 everywhere
    // Row-major 3x3, target-linear -> projector-linear.
    std::array<float, 9> matrix{1, 0, 0, 0, 1, 0, 0, 0, 1};
    // Per channel, kTransferSize entries over l' in [0, 1], monotone non-decreasing, each in
    // [0, 1]; empty: the sRGB encode.
    std::array<std::vector<float>, 3> inverseTransfer;
    std::array<float, 3> gamma{2.2f, 2.2f, 2.2f}; // fitted, informational

    // Nothing to do: alpha 1, beta 0, identity matrix, sRGB output. Such a correction is not
    // run (no shader variant, no textures) and the stats say so.
    bool isIdentity() const;
    // Contract checks of sizes and ranges (SPECULUM_CHECK), used by writers and the renderer.
    void checkValid() const;
};

// The same correction for a projector of width x height (resampleWarp's pixel-centre mapping,
// bilinear, the border half pixel extrapolated, values clamped to [0, 1]; matrix, gamma and
// transfer unchanged). Contract: checkValid.
ColourCorrection resampleColourCorrection(const ColourCorrection& c, int width, int height);

// The colour file beside a warp table: "dir/node0.pfm" -> "dir/node0-colour.toml".
std::filesystem::path colourFileFor(const std::filesystem::path& warpTable);

// Writes the TOML and its maps; errors name writeColourCorrection and the file.
Status writeColourCorrection(const ColourCorrection& c, const std::filesystem::path& tomlFile);
// Errors name readColourCorrection and the file or key: missing files, wrong sizes (the maps
// must be width x height), values outside [0, 1], a non-monotone transfer.
Expected<ColourCorrection> readColourCorrection(const std::filesystem::path& tomlFile, int width,
                                                int height);

// The correction's drive value for one channel value l' (CPU twin of warp.frag, before
// dithering): the LUT interpolated linearly, or the sRGB encode. Clamps l' to [0, 1].
double driveOf(const ColourCorrection& c, int channel, double linear);
// The whole correction at pixel `index` for a linear colour (warp.frag without dithering and
// 8-bit rounding): the drive values 0..1. Contract: checkValid, index in range.
std::array<double, 3> correctedDrive(const ColourCorrection& c, size_t index,
                                     const std::array<double, 3>& linear);

} // namespace speculum::display
