#pragma once
// Calibration without a measured camera pose: a bundle adjustment (Ceres) over the camera's
// pose and every projector's model, from the structured-light correspondences alone and the
// known dome. Each observation is a camera pixel and the projector pixel it decoded; its dome
// point is where the camera pixel's ray leaves the sphere, and the residual is that point's
// reprojection error in the projector (projector px).
//
// Gauge. A sphere is symmetric under every rotation about its centre: turning the camera and
// all projectors together about the dome centre leaves every observation unchanged, so three
// rotational degrees of freedom are not in the data at all (the camera's position relative to
// the centre, its distance in particular, is). They are fixed by a weak prior tying each
// projector's pose to its nominal mounting (nominalDomeProjector): the data decide everything
// they can, the prior only what they cannot, which puts the solution at the rotation where the
// projectors' pose errors average out. What is left of the gauge is the mean of the projectors'
// rotation errors (about sigma / sqrt(projectors)); it turns the whole image about the dome
// centre, which misregistration between projectors does not show but a comparison against an
// absolute truth does. Nearly the same holds for translating the whole rig: the camera and the
// projectors all sit near the centre, so the parallax that tells a translation apart is small
// (a 1 cm shift changes a 1024x768 projector's pixels by ~0.5 px, which the projectors'
// intrinsics nearly absorb).
//
// Fiducials fix both: a few marked points of known dome position (the zenith, points on the
// rim at known azimuths, as a dome's installer marks them) found in the camera image. Each ties
// a camera ray to a known point, so three or more pin the camera's pose in the dome's own frame
// and the symmetry is gone; the mounting prior then only breaks ties the data leave.
//
// Intrinsics (CameraPoseOptions::estimateIntrinsics). When the camera's lens is not calibrated
// the adjustment also frees one focal length (fy / fx kept at the guess's: a camera's pixels
// are square to far better than the data could tell, and a free aspect only adds a direction
// the dome's symmetry nearly leaves open) and the radial terms k1, k2 (a wide lens needs both:
// the simulator's camera bends its edge by half with k1 r^2 ~ -0.9, k2 r^4 ~ +0.4), and the
// principal point: a shift of it is nearly a rotation of the camera, but the fiducials fix the
// rotation and the radial model's centre is seen across the whole wide image, so the data pin
// it (measured: from 3.6 px off back to 0.03 px with 0.1 px decoder noise). The tangential
// terms stay at the guess. Focal length and the camera's distance to the dome trade off only
// weakly here: the dome's radius is known, and the camera sits near its centre, so a ray's
// angle, not its length, is what the projectors see; the fiducials, known points at known
// angles, pin the scale of the angles. From a guess without distortion the adjustment cannot
// reach a lens that wide (it would pass through lenses that fold inside the image), so it
// starts from a radial lens fitted linearly to the correspondences through the nominal
// projectors, where that fits better than the guess.

#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/projector.h"

#include <glm/glm.hpp>

#include <string>
#include <vector>

namespace speculum::calibration {

struct CameraObservation {
    int projector = 0;         // index into the projector guesses
    glm::dvec2 cameraPixel;    // camera pixel centre (integers), ProjectorModel convention
    glm::dvec2 projectorPixel; // decoded, ProjectorModel convention (pixel centres at integers)
    double weight = 1.0;       // > 0, the decoder's confidence
};

// A marked point of the dome (rig space, on the sphere), or of a planar wall (rig space, on the
// plane: estimatePlanarCameraPose), and where the camera sees it.
struct DomeFiducial {
    glm::dvec3 domePoint;
    glm::dvec2 cameraPixel; // ProjectorModel convention
};

struct CameraPoseOptions {
    // Marked dome points (see above); empty = the gauge comes from the mounting prior alone.
    std::vector<DomeFiducial> fiducials;
    // How well a fiducial is found in the camera image (camera px): a detected marker's
    // centroid, not a hand click. Floor 0.01 px: a noise-free simulation would otherwise give
    // infinite weight.
    double fiducialSigmaPx = 0.1;
    // The gauge prior's sigmas (see above): about the pose errors of a projector on its
    // nominal mount. Weak against thousands of pixel observations wherever the data speak.
    double projectorRotationSigmaDeg = 0.5;
    double projectorPositionSigmaM = 0.01;
    // Observations per projector the adjustment uses (an even subsample): the pose has 6
    // unknowns and each projector 12, a few thousand pixels pin them far below the decoder's
    // noise, and the per-projector fit afterwards uses every pixel.
    int maxObservationsPerProjector = 2500;
    int maxIterations = 200;
    // Huber scale in projector px: a decode error of several px (a wrong Gray bit) is an
    // outlier, not information.
    double robustScalePx = 1.0;
    // A converged adjustment with a weighted RMS above this did not find a consistent rig (a
    // guess in the wrong basin): reported as a failure, not returned as a pose.
    double maxRmsPx = 1.0;
    // Also adjust the camera's focal length, k1, k2 and principal point (see above).
    bool estimateIntrinsics = false;
    // With estimateIntrinsics: k2 stays at the guess's when false (a narrow lens, where r^4 is
    // too small for the data to tell k2 from k1).
    bool estimateK2 = true;
    // With estimateIntrinsics: the principal point too (see above). False keeps the guess's.
    bool estimatePrincipalPoint = true;
    // An adjusted focal length outside [guess / ratio, guess * ratio] is not a lens the guess
    // described (a wrong basin, or data that do not constrain it): reported as a failure.
    double maxFocalRatio = 5.0;
};

struct CameraPoseEstimate {
    ProjectorModel camera; // the adjusted pose (and intrinsics, with estimateIntrinsics)
    std::vector<ProjectorModel> projectors; // the adjusted projector models
    // Weighted RMS at the start: the guess, or with estimateIntrinsics the first lens fitted
    // from the correspondences where it fits better (camera_pose.cpp).
    double initialRmsPx = 0.0;
    double rmsPx = 0.0;         // weighted RMS after the adjustment
    double fiducialRmsPx = 0.0; // camera px; 0 without fiducials
    int iterations = 0;
    long observations = 0; // used by the adjustment
};

// Bundle adjustment from `cameraGuess` (its pose a rough guess, its intrinsics known: the camera's
// lens is calibrated once, on a checkerboard, where its pose in the dome cannot be; or, with
// options.estimateIntrinsics, only a guess too) and
// `projectorGuesses` (the nominal projectors). Errors (naming estimateCameraPose): no or bad
// observations (projector out of range, non-finite, weight not positive), a guessed camera outside
// the dome, a camera ray its lens model cannot give, a guess where dome points fall behind a
// projector, no convergence within maxIterations, a converged RMS above maxRmsPx (the message
// gives the RMS and says the guess is too far off), or with estimateIntrinsics an adjusted lens
// out of physical range (focal length beyond maxFocalRatio of the guess's, a radial model that
// folds inside the image).
Expected<CameraPoseEstimate> estimateCameraPose(const DomeModel& dome,
                                                const ProjectorModel& cameraGuess,
                                                const std::vector<ProjectorModel>& projectorGuesses,
                                                const std::vector<CameraObservation>& observations,
                                                const CameraPoseOptions& options = {});

// A planar wall's camera pose from marked wall points alone (a planar PnP). The structured light
// cannot tell it: every projector's image on a plane is a homography, and any change of the
// camera -> wall homography is absorbed by the projectors' own, so the gauge is all the
// fiducials' (`fiducials`' domePoint = the marked point on the wall, rig space, e.g.
// planarWallPoint of its wall pixel). With the lens known (camera.toml's focal length, k1, k2:
// a checkerboard measures them, the pose it cannot) the 6 pose parameters are what the
// fiducials' reprojection error is minimised over, by Levenberg-Marquardt (Ceres) from
// `cameraGuess`'s pose to convergence. Four points give 8 residuals for 6 unknowns; the result
// is as good as the points are found and spread (measured on the simulator: README "Planar
// walls"). The estimate's rmsPx / fiducialRmsPx are the fiducials' RMS (camera px) after,
// initialRmsPx before; observations = the fiducials; projectors empty. Errors (naming
// estimatePlanarCameraPose): fewer than 4 fiducials, a non-finite one, one behind the guess,
// three of them (nearly) on one line, no convergence within options.maxIterations, a fiducial
// RMS above options.maxRmsPx (a fiducial misplaced or the guess in the wrong basin).
// options: fiducialSigmaPx, maxIterations, maxRmsPx (the rest are the dome adjustment's).
Expected<CameraPoseEstimate> estimatePlanarCameraPose(const ProjectorModel& cameraGuess,
                                                      const std::vector<DomeFiducial>& fiducials,
                                                      const CameraPoseOptions& options = {});

// Fewest fiducials estimatePlanarCameraPose accepts: a plane's four points fix a homography,
// three leave the pose's solutions finite but ambiguous (P3P has up to four).
constexpr int kMinPlanarFiducials = 4;

// Angle of the rotation taking `a` to `b` (degrees).
double rotationAngleDeg(const glm::dmat3& a, const glm::dmat3& b);

} // namespace speculum::calibration
