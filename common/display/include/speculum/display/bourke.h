#pragma once
// Paul Bourke's warp-mesh text format (his fisheye/spherical-mirror dome players read it):
//
//   2                      mesh type: 2 = rectangular (1, polar, is not supported)
//   nx ny                  nodes across and down
//   x y u v i              nx * ny lines: node position on the projector image, x in
//                          [-aspect, aspect] (aspect = width / height), y in [-1, 1] (up);
//                          u, v in [0, 1] where the node fetches the input image (v up);
//                          i the intensity there, negative = node not used
//
// Speculum's input image is the tile its node renders, so u, v are the warp table's tile
// coordinates (v flipped to point up) and i is the blend (alpha map, or 1). Written rows
// bottom first, as the format's y; read in either order, the grid's positions taken from the
// nodes themselves.

#include "speculum/common/expected.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"

#include <array>
#include <filesystem>
#include <optional>
#include <vector>

namespace speculum::display {

struct BourkeMesh {
    int nx = 0;
    int ny = 0;
    std::vector<std::array<double, 5>> nodes; // x, y, u, v, i; file order
};

// Errors name readBourkeMesh and the file: over its size limit, not type 2, a bad count, a
// line that is not five finite numbers, too few or too many values.
Expected<BourkeMesh> readBourkeMesh(const std::filesystem::path& file);
Status writeBourkeMesh(const BourkeMesh& mesh, const std::filesystem::path& file);

// A node every `step` projector pixels (at pixel centres, the last row and column always
// included); unknown entries get i = -1. Contract: step >= 1, a non-empty table, `colour`
// (may be null) of the table's size.
BourkeMesh bourkeFromTable(const WarpLut& table, const ColourCorrection* colour, int step);

struct BourkeTable {
    WarpLut table;                          // width x height
    std::optional<ColourCorrection> colour; // the intensities, where not all 1
};
// The mesh sampled at every pixel of a width x height projector (bilinear between nodes, unused
// nodes as resampleWarp treats unknown entries). Errors: a grid whose rows and columns are not
// monotone, or that spans beyond the projector's aspect by more than 1 %.
Expected<BourkeTable> tableFromBourke(const BourkeMesh& mesh, int width, int height);

} // namespace speculum::display
