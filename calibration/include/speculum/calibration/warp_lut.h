#pragma once
// Per-projector geometric warp (the paper's PA99 board): for every projector pixel, where in
// the rendered tile its colour comes from, and how far to trust it. The node's warp pass
// applies it on the GPU; calibration writes it. Colour/blend maps, once measured, sit beside
// it with the same per-pixel layout.
//
// File format: PFM colour ("PF", little-endian, negative scale), width x height of the
// projector; R, G = tile coordinates normalised to [0, 1] (x right, y down from the tile's
// top-left corner, MPCDI 2D-warp convention), B = confidence in [0, 1]; NaN in R or G marks a
// pixel that falls off the screen (written black). Rows are stored top row first (as the MPCDI
// spec says; its reference SDK writes bottom-up: readPfm takes a flag for those files).

#include "speculum/common/expected.h"

#include <filesystem>
#include <vector>

namespace speculum::calibration {

struct WarpLut {
    int width = 0;
    int height = 0;
    std::vector<float> data; // width*height*3: u, v, confidence; rows top to bottom

    float* at(int x, int y) { return &data[(static_cast<size_t>(y) * width + x) * 3]; }
    const float* at(int x, int y) const { return &data[(static_cast<size_t>(y) * width + x) * 3]; }
    // Identity for a projector whose pixels are the tile's pixels (planar wall, ideal
    // projector): such a warp is never applied, the node skips the pass.
    static WarpLut identity(int width, int height);
    // True when every pixel maps to its own centre with full confidence (within 1e-6 px).
    bool isIdentity() const;
};

Status writePfm(const WarpLut& lut, const std::filesystem::path& file);
Expected<WarpLut> readPfm(const std::filesystem::path& file, bool bottomUp = false);

} // namespace speculum::calibration
