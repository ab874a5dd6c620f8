#pragma once
// The last step of camera-based dome calibration: from measured correspondences (projector
// pixel -> dome point, with a confidence weight) to a smooth per-projector model, a per-pixel
// residual on top of it, and the warp table the node applies.
//
// The model (pose, focal lengths, principal point, k1, k2) absorbs everything a lens and a
// mount can do; the residual absorbs what it cannot (a dented screen, a lens that is not quite
// Brown-Conrady), smoothed over 16x16-pixel cells so measurement noise does not reach the
// table pixel by pixel.

#include "speculum/display/warp_lut.h"
#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <vector>

namespace speculum::calibration {

struct DomeCorrespondence {
    glm::dvec2 projectorPixel; // sub-pixel, OpenCV convention (pixel centres at integers)
    glm::dvec3 domePoint;      // rig space, metres
    double weight = 1.0;       // >= 0; 0 = ignore (e.g. a decode the camera was unsure of)
};

// Weighted RMS reprojection error in projector pixels: sqrt(sum w |project(X) - x|^2 / sum w)
// over the correspondences with positive weight. Infinite when a point does not project
// (behind the lens or beyond the model's valid radius); NaN when no weight is positive.
double reprojectionRmsPx(const ProjectorModel& model,
                         const std::vector<DomeCorrespondence>& correspondences);

// Refines pose (6 dof), fx, fy, cx, cy, k1, k2 of `initial` (p1, p2 and the resolution are
// kept) by Levenberg-Marquardt on the weighted reprojection error. Converged when the step is
// below 1e-10 relative to the (scaled) parameters or an accepted step lowers the cost by less
// than 1e-9 of it or the weighted RMS by less than 1e-7 px. Errors (naming
// `fitProjectorModel`): fewer than 20 correspondences with positive weight, a non-finite or
// negative input, a projector pixel outside the image, a dome point off the sphere by more than
// 5% of the radius (a units or frame mistake), a point the initial model cannot project, a
// fitted model whose distortion folds back inside the data, or no convergence within 300
// trials (rejected, re-damped steps included). reprojectionRmsPx() gives the fit's final error.
Expected<ProjectorModel> fitProjectorModel(const std::vector<DomeCorrespondence>& correspondences,
                                           const ProjectorModel& initial, const DomeModel& dome);

struct DomeFit {
    ProjectorModel model;
    double rmsPx = 0.0;    // reprojectionRmsPx of the fitted model (before the residual)
    display::WarpLut warp; // projector resolution, tile uv relative to rigFrustum
    // The render frustum the table's uv refer to (display::domeProjection of the fitted model): the
    // node must render with this one, not the nominal one.
    Frustum rigFrustum;
    long confidentPixels = 0;    // shown: on the dome and inside the tile
    long extrapolatedPixels = 0; // of those, more than one cell from any correspondence
};

// Fits the model, then the residual: each correspondence's dome point minus the fitted
// model's dome point at its pixel, weighted-averaged into 16x16-pixel cells, empty cells
// filled from their neighbours, bilinearly upsampled and added to the model's dome point of
// every projector pixel (kept on the sphere) before the point goes through the eye into the
// tile. Confidence is 0 off the dome and outside the tile. Cells more than one cell away from
// any correspondence (the camera did not see them) keep the model plus the filled residual and
// full confidence: the model is physical and holds across the image, and black there would be
// a dark patch on the screen; extrapolatedPixels counts them.
// Contract: as display::domeProjection (a dome wall, tile in range, `initial` at the tile
// resolution). Errors: those of fitProjectorModel and display::domeProjection, prefixed with
// `fitDomeWarp`.
Expected<DomeFit> fitDomeWarp(const WallConfig& wall, int tileId,
                              const std::vector<DomeCorrespondence>& correspondences,
                              const ProjectorModel& initial);

} // namespace speculum::calibration
