#pragma once
// What a node of a dome wall renders and how its projector pixels fetch from it: the render
// frustum (from the viewer's eye, bounding the projector's patch of the dome) and the warp
// table that maps each projector pixel, through the projector model onto the dome and back
// through the eye, to the rendered tile. From the nominal projector models this is the
// uncalibrated warp; calibration replaces the table with a measured one.

#include "speculum/display/warp_lut.h"
#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"

#include <optional>

namespace speculum::display {

struct DomeProjection {
    Frustum rigFrustum;       // rig space (no camera pose), eye at wall.eye
    WarpLut warp;             // projector resolution
    long confidentPixels = 0; // projector pixels that land on the dome inside the tile
};

// Contract: a dome wall, tileId in range, `projector` resolution = the wall's tile size.
// Fails (naming the tile) when the projector's pixels miss the dome altogether.
Expected<DomeProjection> domeProjection(const WallConfig& wall, int tileId,
                                        const ProjectorModel& projector);
// The same for the nominal projector of that tile (nominalDomeProjector).
Expected<DomeProjection> nominalDomeProjection(const WallConfig& wall, int tileId);

// A table in the tile uv of frustum `from` re-expressed in frustum `to`'s (both from the same
// eye: exact up to rounding). Entries without confidence stay black; so do entries outside
// `to` unless `edge` is Keep (coordinates beyond [0, 1] kept: for comparisons and for 2d
// buffer coordinates, which may reach into a neighbour's region).
enum class FrustumEdge { Black, Keep };
WarpLut warpInFrustum(const WarpLut& lut, const Frustum& from, const Frustum& to,
                      FrustumEdge edge = FrustumEdge::Black);

// The frustum tile `tileId` renders with, given its nominal one: the wall's [[projector]]
// render_frustum extents where the calibration stored one (withExtents), else `nominal`.
Frustum renderFrustum(const WallConfig& wall, int tileId, const Frustum& nominal);

// The smallest frustum with `nominal`'s eye and view axis that holds the line of sight of every
// confident entry of `table` (tile uv of `tableFrustum`), widened by `marginPx` render pixels of
// the table's size on each side so the bilinear fetch at the rim still reads rendered content.
// Width and height are bounded independently: the render keeps the table's pixel count, so its
// pixels may end a little non-square. Nullopt when no entry is confident (or all lie beside
// the view plane).
std::optional<Frustum> boundingRenderFrustum(const WarpLut& table, const Frustum& tableFrustum,
                                             const Frustum& nominal, double marginPx);

// A rig-space frustum moved by the camera path (the viewer's eye goes to camera.position).
Frustum rigFrustumToWorld(const Frustum& rig, const CameraPose& camera);

} // namespace speculum::display
