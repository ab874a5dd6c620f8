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

// A rig-space frustum moved by the camera path (the viewer's eye goes to camera.position).
Frustum rigFrustumToWorld(const Frustum& rig, const CameraPose& camera);

} // namespace speculum::display
