#pragma once
// Overlap blending between neighbouring tiles. For now it composes the master's stitched
// preview; the weights are defined per tile pixel and sum to 1 across tiles so that the same
// weights can become per-projector alpha maps (MPCDI AlphaMap) once colour is calibrated.

#include "speculum/common/image.h"
#include "speculum/common/wall.h"

#include <vector>

namespace speculum::calibration {

// Weight of each pixel of tile `tileId` (row-major, tileWidth x tileHeight): 1 outside
// overlaps, a C1 smoothstep ramp across each overlap, complementary to the neighbour's, so the
// weights of all tiles covering a wall pixel sum to 1 (never 0/0: ramps are sampled at pixel
// centres, strictly inside (0, 1)).
std::vector<float> tileBlendWeights(const WallConfig& wall, int tileId);

// Composes the tiles at their nominal wall positions, cross-fading overlaps in linear light.
// Contract: one tile per node, each tileWidth x tileHeight.
ImageRGBA8 stitchWall(const WallConfig& wall, const std::vector<ImageRGBA8>& tiles);

} // namespace speculum::calibration
