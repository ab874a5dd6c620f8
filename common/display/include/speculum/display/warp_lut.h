#pragma once
// Per-projector geometric warp (the paper's PA99 board): for every projector pixel, where in
// the rendered tile its colour comes from, and how far to trust it. The node's warp pass
// applies it on the GPU, the master's preview on the CPU; calibration writes it. Colour and
// blend maps sit beside it with the same per-pixel layout.
//
// File format: PFM colour ("PF"), width x height of the projector; R, G = tile coordinates
// normalised to [0, 1] (x right, y down from the tile's top-left corner, MPCDI 2D-warp
// convention), B = confidence in [0, 1]; NaN in R or G marks a pixel that falls off the screen
// (written black). writePfm follows the PFM format: little-endian (negative scale), bottom row
// first, so every PFM reader shows the table the right way up. readPfm reads either
// endianness (common/pfm.h) and, by default, the format's row order; RowOrder::TopDown
// reads files stored top row first (Speculum's own files before Dec 2026, and the MPCDI
// spec's wording), which a wall config marks with `calibration_rows = "top_down"`.

#include "speculum/common/expected.h"

#include <filesystem>
#include <string>
#include <vector>

namespace speculum::display {

struct WarpLut {
    int width = 0;
    int height = 0;
    std::vector<float> data; // width*height*3: u, v, confidence; rows top to bottom in memory

    float* at(int x, int y) { return &data[(static_cast<size_t>(y) * width + x) * 3]; }
    const float* at(int x, int y) const { return &data[(static_cast<size_t>(y) * width + x) * 3]; }
    // Identity for a projector whose pixels are the tile's pixels (planar wall, ideal
    // projector): such a warp is never applied, the node skips the pass.
    static WarpLut identity(int width, int height);
    // True when every pixel maps to its own centre with full confidence (within 1e-6 px).
    bool isIdentity() const;
};

// Which row a PFM file stores first.
enum class RowOrder { BottomUp, TopDown };

// Tile coordinates a warp may hold: NaN (off the screen, see above) or a finite value within
// kMaxWarpCoordinate tile sides of the tile. A real warp stays within a fraction of a tile of
// [0, 1]; a thousand tiles is beyond any, and keeps float's step under 1e-4 of a tile, whereas
// Inf or 1e30 is a broken file whose sampling is undefined.
constexpr float kMaxWarpCoordinate = 1000.0f;

// Errors name writePfm / readPfm and the file: cannot open or write, not a colour PFM, a side
// beyond 16384 or a size other than expectedWidth x expectedHeight (0: any; checked from the
// header, before anything is allocated), a truncated raster, a confidence outside [0, 1], a
// coordinate that is infinite or beyond kMaxWarpCoordinate (with the pixel).
Status writePfm(const WarpLut& lut, const std::filesystem::path& file);

// Resampling a table to another projector resolution (a table measured at --scale S used at
// the native size, or the other way round). A table entry belongs to its pixel's centre:
// pixel x of `width` covers [x, x + 1) of the width, so the same fraction of the projector
// maps between sizes. Bilinear over the four nearest entries (within the outer half pixel the
// border cell's bilinear form is extrapolated where its entries are known); entries
// that are unknown (NaN or confidence 0) drop out and the rest are renormalised when they
// carry at least half the weight, otherwise the result is unknown (NaN, confidence 0). The
// confidence itself is interpolated with unknown entries as 0, so at the rim of the screen a
// resampled table fades instead of repeating its last known entry at full brightness (there
// a renormalised entry may be up to half a source pixel off: it is dim and at the edge).
WarpLut resampleWarp(const WarpLut& lut, int width, int height);
// The bilinear rule above at a continuous source position (entry centres at integers; callers
// stay within half an entry of the outer ones), into out[0..2]. Contract: a non-empty table.
void sampleWarp(const WarpLut& lut, double x, double y, float* out);

// The table sampled on a coarse grid, as the node's warp pass draws it with warp_mesh = N
// (RenderSettings::warpMesh): a vertex at pixels 0, N, 2N, ... and the last pixel of each axis
// (warpMeshPositions), the GPU interpolating linearly over two triangles per cell, split along
// the diagonal from the cell's top-left to its bottom-right vertex. A vertex whose entry is
// unknown (NaN, or confidence 0) gets tile coordinates extrapolated from its known neighbours
// and confidence 0: triangles between known and unknown vertices fade out over one cell instead
// of sampling a NaN or (0, 0); those between unknown vertices are black.
struct WarpMesh {
    int step = 0;
    std::vector<int> xs, ys;    // the vertices' projector pixel columns and rows
    std::vector<float> entries; // xs.size() * ys.size() * 3: u, v, confidence, rows top down

    int columns() const { return static_cast<int>(xs.size()); }
    int rows() const { return static_cast<int>(ys.size()); }
    const float* at(int i, int j) const {
        return &entries[(static_cast<size_t>(j) * xs.size() + static_cast<size_t>(i)) * 3];
    }
};
// 0, step, 2 step, ... below size, then size - 1 (once): where a mesh of that spacing has
// vertices (the warp mesh's and the Bourke export's). Contract: size >= 1, step >= 1.
std::vector<int> warpMeshPositions(int size, int step);
// Contract: a non-empty table, step >= 1.
WarpMesh warpMesh(const WarpLut& lut, int step);
// Every pixel of a width x height projector as the warp pass draws `mesh` there (the pixel's
// centre interpolated in its triangle; the outermost vertices stand at the image's edges so
// the border pixels are covered): the table the mesh amounts to, to compare with the one it
// came from. Confidence 0 marks unknown pixels (tile coordinates NaN). Contract: the mesh was
// made for this size.
WarpLut rasteriseWarpMesh(const WarpMesh& mesh, int width, int height);
// Where the warp pass puts mesh vertex (i, j), in projector pixels (x right, y down, the
// image spanning [0, width] x [0, height]): the vertex's pixel centre, except the outermost
// ones, which stand on the image's edge.
float warpMeshVertexX(const WarpMesh& mesh, int i, int width);
float warpMeshVertexY(const WarpMesh& mesh, int j, int height);

// Whether `side` is what WallConfig::scaledDown(divisor) makes of `nativeSide`.
bool isScaledSide(int nativeSide, int side, int divisor);
// The divisor in 1..64 for which a native width x height projector is scaled to
// scaledWidth x scaledHeight, or 0 when there is none (a table for another projector).
int scaleDivisorBetween(int nativeWidth, int nativeHeight, int scaledWidth, int scaledHeight);

// The table a wall config names for a projector of width x height: a file of that size, or
// of the size that projector has before WallConfig::scaledDown (calibrated walls keep their
// tables at the projectors' native size; a run at --scale S resamples them). The header is
// checked before the raster is read. Errors: readPfm's, and a size that is neither.
Expected<WarpLut> readPfmForProjector(const std::filesystem::path& file, RowOrder order, int width,
                                      int height);
Expected<WarpLut> readPfm(const std::filesystem::path& file, RowOrder order = RowOrder::BottomUp,
                          int expectedWidth = 0, int expectedHeight = 0);

} // namespace speculum::display
