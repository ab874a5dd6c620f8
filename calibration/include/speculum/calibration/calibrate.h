#pragma once
// speculum-calibrate's pipeline on a simulated rig: for each projector, Gray-code + phase-shift
// patterns go through the wall simulator (light from every projector summed on the dome, the
// rig's listed effects applied), the captures are decoded into camera-pixel -> projector-pixel
// correspondences, each decoded camera pixel's dome point comes from the known camera and dome,
// a projector model plus per-pixel residual is fitted, the node's render frustum is re-fitted
// to hold everything the projector lights, and a warp table expressed in that frustum is
// written with it. Accuracy is reported against the
// simulator's ground truth (the warp the true projector model gives).
//
// The same decode -> fit -> tables core (measureProjectors) runs on any display and camera:
// the simulator (calibrateSimulatedRig), or the real nodes and a real camera (speculum-calibrate
// --camera, whose display glue lives in speculum::master because it needs the cluster).

#include "speculum/calibration/camera_pose.h"
#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/screen_image.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace speculum::calibration {

// ---- the device-independent core: display -> capture -> decode -> fit -> tables ----

struct MeasureOptions {
    int phasePeriod = 16;
    int phaseSteps = 4;
    DecodeOptions decode;
    std::function<void(const std::string&)> progress; // may be empty
    // Progress every this many patterns (and at the last one); 1 = every pattern.
    int progressEvery = 10;
};

struct ProjectorMeasurement {
    int id = 0;
    long correspondences = 0; // decoded camera pixels used for the fit
    double fitRmsPx = 0.0;
    long extrapolatedPixels = 0;         // table pixels the camera did not see (model only)
    display::WarpLut table;              // expressed in renderFrustum: what the node applies
    std::optional<ProjectorModel> model; // the fitted dome model (without the per-pixel residual)
    // The fitted image on the wall's screen: the dome model on the dome (DomeScreenImage) or a
    // planar wall's homography plus residual (PlanarScreenImage); what the photometry measures
    // through (fittedScreenImages).
    std::shared_ptr<const ScreenImage> screenImage;
    Frustum nominalFrustum; // the tile's nominal frustum (display::nominalDomeProjection)
    // The frustum the node renders with: on a dome, nominalFrustum's eye and axis with its
    // extents re-fitted (display::boundingRenderFrustum) to hold the line of sight of every
    // pixel the fitted projector lights, kRenderFrustumMarginPx wider on each side; stored in
    // the wall file as the projector's render_frustum (renderExtents). A planar tile's the
    // same, from its tile frustum (tileFrustum) and the light its fitted homography and
    // residual put on the screen.
    Frustum renderFrustum;
    std::optional<RenderFrustum> renderExtents;
    // Projector pixels the fitted projector throws onto the dome (inside its own fitted
    // frustum), and of those the ones the table leaves black because their line of sight is
    // outside renderFrustum (the node has no content there), which measureProjectors warns about
    // above kLostFractionWarning; and the same had the node kept nominalFrustum.
    long litPixels = 0;
    long lostPixels = 0;
    long nominalLostPixels = 0;
    double lostFraction() const {
        return litPixels > 0 ? static_cast<double>(lostPixels) / static_cast<double>(litPixels)
                             : 0.0;
    }
    double nominalLostFraction() const {
        return litPixels > 0
                   ? static_cast<double>(nominalLostPixels) / static_cast<double>(litPixels)
                   : 0.0;
    }
};

// The re-fitted render frustum's margin beyond the outermost lit line of sight, in render
// pixels: the warp's bilinear fetch of a rim pixel reads up to one pixel outward; a second one
// absorbs the rounding of float table coordinates.
constexpr double kRenderFrustumMarginPx = 2.0;

// Above this fraction of its lit pixels a projector's lost (black) pixels are worth a warning:
// 0.1 % of a 1024x768 projector is ~800 pixels, a visible sliver at its edge.
constexpr double kLostFractionWarning = 1e-3;

// For each projector of `wall` (at the resolution it is calibrated at): every frame of
// the sequence through `display`, a capture from `camera` after each, decoded; each valid camera
// pixel's screen point is `cameraDomePoints[pixel]` (NaN = sees no screen: cameraScreenPoints);
// on a dome the projector model is fitted from `initialGuesses[id]` (nominalProjector for a real
// rig) plus the per-pixel residual, on a planar wall a homography plus residual polynomial
// (fitPlanarWarp; the guesses are not used there but still one per projector). Either way the
// render frustum is re-fitted to the light. Errors name measureProjectors and the projector:
// display / capture failures, a
// capture whose size is not the camera's (cameraDomePoints.size() pixels), decode and fit
// failures. Progress lines read "projector 2/6: pattern 17/52".
Expected<std::vector<ProjectorMeasurement>> measureProjectors(
    const WallConfig& wall, const std::vector<glm::dvec3>& cameraDomePoints, int cameraWidth,
    int cameraHeight, const std::vector<ProjectorModel>& initialGuesses,
    display::PatternDisplay& display, CameraSource& camera, const MeasureOptions& options);

// measureProjectors in two steps, for when the dome points are not known before the decode
// (the camera's pose is estimated from the decoded correspondences, camera_pose.h):
// every projector shown, captured and decoded (errors as measureProjectors'), ...
Expected<std::vector<CorrespondenceMap>> decodeProjectors(const WallConfig& wall, int cameraWidth,
                                                          int cameraHeight,
                                                          display::PatternDisplay& display,
                                                          CameraSource& camera,
                                                          const MeasureOptions& options);
// ... then fitted against `cameraDomePoints` as measureProjectors fits (one map per projector).
Expected<std::vector<ProjectorMeasurement>>
fitProjectors(const WallConfig& wall, const std::vector<glm::dvec3>& cameraDomePoints,
              const std::vector<CorrespondenceMap>& decoded,
              const std::vector<ProjectorModel>& initialGuesses, const MeasureOptions& options);
// The fitted screen images of every measurement, in order (each must have one: contract).
ScreenImages fittedScreenImages(const std::vector<ProjectorMeasurement>& measured);
// Projector `id`'s nominal model, the starting guess of a real rig's fit: nominalDomeProjector
// on a dome, nominalPlanarProjector on a planar wall.
ProjectorModel nominalProjector(const WallConfig& wall, int id);
// The valid decoded pixels of every projector as bundle-adjustment observations.
std::vector<CameraObservation> cameraObservations(const std::vector<CorrespondenceMap>& decoded);

// Writes node<i>.pfm per measurement and calibrated-wall.toml naming them (and each
// measurement's renderExtents as its render_frustum) into outDir; returns
// the wall file. Portable: the wall is `sourceWall` (the projectors' native size, whatever
// --scale `wall` was measured at: the tables are resampled to it, display::resampleWarp),
// every path in it is relative to it, and its secret_file is "cluster.secret" beside it (a
// copy of sourceWall's secret, owner-only, when that exists). Errors name writeCalibratedWall
// and the file.
Expected<std::filesystem::path> writeCalibratedWall(const WallConfig& wall,
                                                    const WallConfig& sourceWall,
                                                    const std::vector<ProjectorMeasurement>& m,
                                                    const std::filesystem::path& outDir);
// The same from tables (projector id, table at any scale of the projector) and colour
// corrections (written as node<i>-colour.toml beside the table, resampled likewise), with
// `note` as a comment on the wall file's first line (empty: none), and `frusta` as the
// render_frustum of those projectors (nullopt: none, the nominal frustum; a projector not
// listed keeps sourceWall's, the frustum its table was expressed in). What the MPCDI and
// Bourke imports write.
Expected<std::filesystem::path>
writeCalibratedTables(const WallConfig& sourceWall,
                      const std::vector<std::pair<int, display::WarpLut>>& tables,
                      const std::vector<std::pair<int, display::ColourCorrection>>& colours,
                      const std::filesystem::path& outDir, const std::string& note = {},
                      const std::vector<std::pair<int, std::optional<RenderFrustum>>>& frusta = {});

// What every speculum-calibrate path takes (the simulator's, and speculum::master's through the
// nodes): one set, so the command line fills it once for whichever path runs.
struct CalibrationRunOptions {
    std::filesystem::path wallFile; // a dome wall
    std::filesystem::path outDir;   // node<i>.pfm, calibrated-wall.toml (report.txt, ...)
    int scaleDivisor = 1;           // divide pixel sizes (tests, quick runs)
    int phasePeriod = 16;
    int phaseSteps = 4;
    // The photometric luminance target's bound on its fall per metre of screen
    // (PhotometricOptions::gradientPerM): uniformity against brightness.
    double luminanceGradientPerM = kDefaultLuminanceGradientPerM;
    std::function<void(const std::string&)> progress; // one line per step; may be empty
};

struct CalibrateOptions : CalibrationRunOptions {
    std::filesystem::path rigFile; // deploy/config/sim-rig.toml
    // Also write the eye's view of a test grid through the nominal and the calibrated warps
    // next to the reference view, with error images (view-*.png, error-*.png).
    bool writeViews = true;
    // Also measure the projectors' photometry and write a colour correction beside each table
    // (node<i>-colour.toml and its maps: calibration/photometric.h). speculum-calibrate turns
    // it on unless --no-photometric.
    bool photometric = false;
    // Pose-unknown calibration (speculum-calibrate --camera-pose estimate): the camera's pose is
    // not taken from the rig but estimated (estimateCameraPose) from a rough guess, the rig's
    // camera moved by cameraGuessOffsetM and turned by cameraGuessRotationDeg (fixed, oblique
    // directions, so every axis is off); the report compares the estimate with the rig's camera.
    bool estimateCameraPose = false;
    double cameraGuessOffsetM = 0.05;
    double cameraGuessRotationDeg = 3.0;
    // With estimateCameraPose (speculum-calibrate --camera-intrinsics estimate): the camera's
    // focal length and k1, k2 are adjusted too (CameraPoseOptions::estimateIntrinsics), from a
    // guess with the rig's focal length off by this fraction and no distortion.
    bool estimateCameraIntrinsics = false;
    double cameraIntrinsicsGuessError = 0.05;
    // Marked dome points the simulated user's camera finds (simulatedFiducials): this many of
    // the zenith and three points 10-15 degrees above the rim, found with this error (camera
    // px, a fixed pattern of that size). 0: the gauge comes from the mounting prior alone. On a
    // planar wall the inset corners instead (simulatedPlanarFiducials), at least 4 of them:
    // there they are the whole gauge (estimatePlanarCameraPose).
    int fiducials = 4;
    double fiducialErrorPx = 0.1;
    CameraPoseOptions cameraPose;
};

// The first `count` (0..4) of the zenith and the points at elevation 10 degrees azimuth 0 and
// 15 degrees azimuth -60 and +60, as `camera` sees them, each moved by about errorPx (a fixed
// pattern); points the camera does not see are left out.
std::vector<DomeFiducial> simulatedFiducials(const DomeModel& dome, const ProjectorModel& camera,
                                             int count, double errorPx);
// A planar wall's (estimatePlanarCameraPose): the first `count` (0..4) of the wall's corners
// inset by 5 % of its size (top left, top right, bottom right, bottom left), as `camera` sees
// them, each moved by errorPx times the same fixed pattern as simulatedFiducials'. Contract: a
// planar wall.
std::vector<DomeFiducial> simulatedPlanarFiducials(const WallConfig& wall,
                                                   const ProjectorModel& camera, int count,
                                                   double errorPx);

// The simulated user's rough camera guess: `camera` moved by offsetM along a fixed oblique
// direction and turned by rotationDeg about a fixed oblique axis.
ProjectorModel perturbedCameraGuess(const ProjectorModel& camera, double offsetM,
                                    double rotationDeg);
// The simulated user's whole camera guess: perturbedCameraGuess with options' errors, and with
// estimateCameraIntrinsics the focal lengths scaled by 1 + cameraIntrinsicsGuessError and the
// distortion dropped (an uncalibrated lens).
ProjectorModel simulatedCameraGuess(const ProjectorModel& camera, const CalibrateOptions& options);

struct ProjectorReport {
    int id = 0;
    long correspondences = 0;    // decoded camera pixels used for the fit
    double fitRmsPx = 0.0;       // reprojection RMS of the fitted projector model
    long extrapolatedPixels = 0; // shown from the fitted model alone (the camera missed them)
    long comparedPixels = 0;     // projector pixels confident in both the table and the truth
    double warpRmsPx = 0.0;      // calibrated table vs ground truth, projector px
    double warpMaxPx = 0.0;
    double warpP99Px = 0.0;    // 99th percentile of the same errors
    double nominalRmsPx = 0.0; // uncalibrated (nominal) table vs ground truth
    double nominalMaxPx = 0.0;
    long litPixels = 0;         // ProjectorMeasurement's
    long lostPixels = 0;        // lit but black in the table (outside the node's render frustum)
    long nominalLostPixels = 0; // the same, had the node kept its nominal frustum
    std::filesystem::path table;
};

struct CalibrationReport {
    std::vector<ProjectorReport> projectors;
    // Where two projectors light the same dome point, how far apart (in projector px) the
    // image content they show there lands, seen from the eye: RMS and max over all such camera
    // pixels, calibrated and nominal.
    long overlapSamples = 0;
    double misregistrationRmsPx = 0.0;
    double misregistrationMaxPx = 0.0;
    double nominalMisregistrationRmsPx = 0.0;
    double nominalMisregistrationMaxPx = 0.0;
    std::vector<std::string> effects; // simulated effects that ran
    std::filesystem::path wallFile;   // the calibrated wall config written
    // Eye-view check (writeViews): mean |view - reference| in DN over camera pixels lit by one
    // projector, through the nominal and the calibrated warps.
    long viewPixels = 0;
    double viewErrorNominalDn = 0.0;
    double viewErrorCalibratedDn = 0.0;
    // Photometry (CalibrateOptions::photometric): the measurement's summary and its errors
    // against the rig's truth: |gamma - truth| and |primaries entry - truth| (both normalised
    // so the green row sums to 1), worst over projectors and channels.
    std::string photometry;
    double gammaErrorMax = 0.0;
    double matrixErrorMax = 0.0;
    double cameraGammaError = 0.0;
    // The light on the dome at mid grey (measureSeams), without and with the corrections.
    std::string seamsBefore, seamsAfter;
    double seamStepP99 = 0.0, seamStepMax = 0.0, blackDifference = 0.0;
    // Pose-unknown calibration (CalibrateOptions::estimateCameraPose): the guess's and the
    // estimate's errors against the rig's camera, and the adjustment's RMS and iterations.
    bool cameraPoseEstimated = false;
    double guessPositionErrorMm = 0.0, guessRotationErrorDeg = 0.0;
    double cameraPositionErrorMm = 0.0, cameraRotationErrorDeg = 0.0;
    double cameraPoseInitialRmsPx = 0.0, cameraPoseRmsPx = 0.0;
    int cameraPoseIterations = 0;
    long cameraPoseObservations = 0;
    // A planar wall's: from the fiducials alone (observations = fiducials, RMS camera px).
    bool cameraPoseFromFiducials = false;
    // With estimateCameraIntrinsics: focal length (fx, camera px), k1, k2 and the principal
    // point of the rig's camera, the guess and the estimate.
    bool cameraIntrinsicsEstimated = false;
    double cameraTrueF = 0.0, cameraGuessF = 0.0, cameraEstimatedF = 0.0;
    double cameraTrueK1 = 0.0, cameraEstimatedK1 = 0.0;
    double cameraTrueK2 = 0.0, cameraEstimatedK2 = 0.0;
    glm::dvec2 cameraTruePrincipalPoint{0.0}, cameraEstimatedPrincipalPoint{0.0};
    std::string table() const; // human-readable summary
};

// The whole simulator path, dome or planar wall. Errors name calibrateSimulatedRig. A planar
// wall with estimateCameraPose has its camera's pose from the simulated fiducials alone
// (estimatePlanarCameraPose), its lens the rig camera's; estimateCameraIntrinsics is refused
// there (the fiducials are too few for a lens).
Expected<CalibrationReport> calibrateSimulatedRig(const CalibrateOptions& options);

// The report calibrateSimulatedRig gives, for tables measured on `rig` through any display (the
// simulator, or the real nodes feeding the simulated camera: speculum-calibrate
// --through-nodes): writes node<i>.pfm + calibrated-wall.toml (writeCalibratedWall, `wall` as
// calibrated, `sourceWall` as loaded), compares every table with the rig's truth, measures the
// misregistration in the overlaps, renders the eye views (options.writeViews) and writes
// report.txt into options.outDir. A planar wall gets the tables and their comparison only: the
// misregistration and the eye views measure sight lines on a dome. `mapping` comes from `rig`.
// Errors name reportSimulatedCalibration and the file or projector.
Expected<CalibrationReport>
reportSimulatedCalibration(const WallConfig& wall, const WallConfig& sourceWall, const SimRig& rig,
                           const SimMapping& mapping,
                           const std::vector<ProjectorMeasurement>& measured,
                           const CalibrateOptions& options);

// Whether a simulated run (on the simulator or through the nodes) measures the camera's response
// first and linearises every capture: always with photometry, and without it where the rig's
// camera has a response, since the structured light's decoder assumes a linear camera (a 2.0
// camera decodes nothing) and --no-photometric skips the colour correction, not the camera.
bool measuresCameraResponse(const CalibrateOptions& options, const SimRig& rig);

class PhotometricRig;
// `corrections[k]` (measured at `measured[k]`'s projector, any scale) as node<id>-colour.toml and
// its maps beside each table, resampled to the projector size of the calibrated wall
// `wallFile` (writeCalibratedWall's). Errors name writeColourCorrections and the file.
Status writeColourCorrections(const std::vector<display::ColourCorrection>& corrections,
                              const std::vector<ProjectorMeasurement>& measured,
                              const std::filesystem::path& wallFile,
                              const std::filesystem::path& outDir);
// The photometry calibrateSimulatedRig runs after the geometry, in two halves so that a run
// through the nodes can close their session as soon as the flats are captured:
// measureRigPhotometry: calibratePhotometry through any PhotometricRig on the simulated `rig`
// (SimulatedPhotometricRig, or the real nodes showing the flats with the simulated camera fed
// from their readback: --through-nodes) with the fitted models of `measured` (each must have
// one: contract), `camera` (the rig's or the estimated one, its dome points `cameraDomePoints`)
// and the rig's known camera flat field; `cameraGamma`: the response already measured
// (measureCameraResponse) or 0. Errors are calibratePhotometry's. The first form takes the
// fitted images on any screen (a planar wall's PlanarScreenImage), the second the dome models.
struct PhotometricResult;
Expected<PhotometricResult>
measureRigPhotometry(const SimMapping& mapping, const ProjectorModel& camera,
                     const std::vector<glm::dvec3>& cameraDomePoints, const ScreenImages& fitted,
                     const CalibrateOptions& options, double cameraGamma,
                     PhotometricRig& photometricRig);
Expected<PhotometricResult> measureRigPhotometry(const SimRig& rig, const SimMapping& mapping,
                                                 const ProjectorModel& camera,
                                                 const std::vector<glm::dvec3>& cameraDomePoints,
                                                 const std::vector<ProjectorMeasurement>& measured,
                                                 const CalibrateOptions& options,
                                                 double cameraGamma,
                                                 PhotometricRig& photometricRig);
// reportRigPhotometry: node<i>-colour.toml and its maps beside each table of report.wallFile's
// folder (writeColourCorrections); the figures against the rig's truth (gammas, primaries,
// seams and blacks at mid grey) into `report`, photometry.txt, seam-profile.csv and report.txt.
// Errors start with `who`.
Status reportRigPhotometry(const SimRig& rig, const SimMapping& mapping,
                           const std::vector<ProjectorMeasurement>& measured,
                           const CalibrateOptions& options, const PhotometricResult& result,
                           const std::string& who, CalibrationReport& report);

// Pose-unknown calibration on a simulated rig (CalibrateOptions::estimateCameraPose): the
// adjustment's options, options.cameraPose with the simulated fiducials (simulatedFiducials of
// the rig's camera, options.fiducials of them found options.fiducialErrorPx off) ...
CameraPoseOptions simulatedCameraPoseOptions(const SimRig& rig, const CalibrateOptions& options);
// A planar wall's (`wall` as calibrated: scaled) camera pose from the simulated user's
// fiducials alone (simulatedPlanarFiducials of the rig's true camera, options.fiducials of them
// options.fiducialErrorPx off) from the perturbed guess (simulatedCameraGuess):
// estimatePlanarCameraPose, whose errors it passes on.
Expected<CameraPoseEstimate> estimateSimulatedPlanarPose(const WallConfig& wall, const SimRig& rig,
                                                         const CalibrateOptions& options);
// ... and the estimate against the rig's camera (and the guess's error) into `report`, whose
// report.txt in options.outDir is written again with it.
void reportCameraPose(const SimRig& rig, const CalibrateOptions& options,
                      const CameraPoseEstimate& pose, CalibrationReport& report);

// A measured table (tile uv of `tableFrustum`) against the simulator's ground truth for
// projector `id` (fills comparedPixels, warpRms/Max/P99Px, nominalRms/MaxPx of `report`). Both are
// compared in the nominal frustum's uv, beyond its edge included, so the errors are in the
// nominal tile's pixels whatever frustum the table was written for. On a planar wall the truth
// is the true projector's light on the screen, the nominal table the tile's identity. Errors
// when the true or nominal projector misses the dome.
Status compareWithTruth(const WallConfig& wall, const SimRig& rig, int id,
                        const display::WarpLut& table, const Frustum& tableFrustum,
                        ProjectorReport& report);

// The simulator as the display: generates each frame of the pattern sequence when it is shown
// (display::generatePattern), at the 80 % level the simulated rig calibrates with, and puts it
// (black elsewhere) into `camera`, with the noise stream of frame k of projector id set to
// id * 1000 + k.
class SimulatedPatternDisplay : public display::PatternDisplay {
public:
    // Errors: those of display::patternLayout.
    static Expected<std::unique_ptr<SimulatedPatternDisplay>>
    create(const WallConfig& wall, const display::PatternConfig& patterns,
           SimulatedCameraSource& camera);
    Status show(int projector, const display::PatternSpec& spec) override;

private:
    SimulatedPatternDisplay(SimulatedCameraSource& camera) : mCamera(camera) {}
    SimulatedCameraSource& mCamera;
    display::PatternConfig mConfig;
    display::PatternLayout mLayout;
    GreyImage mBlack;
    int mCount = 0;
    int mLit = -1; // projector showing a pattern now
};

// Level the simulated rig shows patterns at: a white frame stays below the camera's saturation
// even where two projectors' light adds up and vignetting is mild (the decoder flags saturated
// pixels and they would otherwise be most of the dome).
constexpr double kSimulatedPatternLevel = 0.8;

} // namespace speculum::calibration
