#pragma once
// The viewer's eye view of the RENDERED SCENE on a simulated dome or planar wall, against a
// reference render of the same view (speculum-eye-view). Every node's tile is rendered with its
// frustum (a dome's patch frustum, a planar tile's Kooima frustum) and camera pose exactly as
// speculum-node does, warped by the GL warp pass: with the nominal frustum and table (a planar
// tile's is the identity) and, if given, the calibrated tables in the render_frustum stored
// beside them (display::tileRigFrustum), and composited through the rig's TRUE projectors onto
// the rig's screen into a camera at the viewer's eye (calibration/eye_view.h). The reference
// renders the same scene and frame from the eye with the same Renderer: on a dome into six
// 90-degree cube faces sampled along each camera pixel's line of sight; on a planar wall, whose
// eye camera is a pinhole (the planar rig's camera, makePlanarSimCamera), once through that
// pinhole at the camera's size.
//
// Figures are |view - reference| in DN of the 8-bit sRGB-encoded images, over every channel of
// the camera pixels lit by exactly one projector (overlapping light adds up without blend
// maps, so doubly lit pixels are counted and excluded there), and over every lit pixel as
// shown, after one gain, and with overlaps averaged.
//
// Creates its own headless GL context on the calling thread (like renderOffline); call it
// from a thread with no other current context.

#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/node/renderer.h"

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace speculum::eval {

struct EyeViewOptions {
    std::filesystem::path wallFile;           // a dome or planar wall (required)
    std::filesystem::path rigFile;            // simulated rig; empty = the ideal rig
    std::filesystem::path sceneFile;          // empty = built-in scene
    std::filesystem::path calibratedWallFile; // speculum-calibrate's calibrated-wall.toml
    std::filesystem::path outDir;             // empty = write nothing (tests)
    int scaleDivisor = 1;                     // applied to wallFile (the calibrated wall's
                                              // tables must have the scaled projector size)
    int frame = 0;                            // time = frame / scene fps, as the master counts
    // The eye camera, at wall.eye; the rig file's [camera] (the calibration camera) is not
    // used. A dome's is fisheye-like, aimed at azimuth 0 and cameraElevationDeg; a planar
    // wall's a pinhole aimed at the wall's centre (elevation unused). 0 = the screen's
    // default: height = width on a dome, the wall's framing on a planar wall; fov 150 degrees
    // on a dome, the wall plus 5 % on a planar wall.
    int cameraWidth = 512;
    int cameraHeight = 0;
    double cameraFovDeg = 0.0;
    double cameraElevationDeg = 40.0;
    int cubeResolution = 0; // dome reference face size; 0 = the tiles' angular pixel size
    // Keep the rig's photometric and camera effects (interreflection, vignetting, defocus,
    // noise, exposure). Off by default: the eye is not the calibration camera, and a geometric
    // warp cannot correct photometry, so the figures would measure something else.
    bool photometricEffects = false;
    display::RenderSettings settings;
    std::function<void(const std::string&)> progress; // one line per step; may be empty
};

struct EyeViewError {
    double meanDn = 0.0; // mean |view - reference| over all channels of single-lit pixels
    double p95Dn = 0.0;  // 95th percentile of the same samples
    double maxDn = 0.0;
};

struct EyeViewResult {
    long cameraPixels = 0;
    long litPixels = 0;     // camera pixels whose dome point at least one projector lights
    long singlePixels = 0;  // lit by exactly one: where the error is measured
    long overlapPixels = 0; // lit by two or more: excluded from `nominal` / `calibrated`
    double litFraction = 0.0;
    std::string referenceDescription; // how the reference was rendered
    std::vector<std::string> effects; // effects the composite ran
    EyeViewError nominal;
    std::optional<EyeViewError> calibrated;
    // The same views with overlaps averaged (the ideal blend a finished wall approaches),
    // measured over every lit pixel: where two projectors disagree the average ghosts.
    EyeViewError nominalBlended;
    // The views as the projectors add them up (view-nominal.png, view-calibrated.png) over
    // every lit pixel: with a colour correction the calibrated one is blended by its maps.
    EyeViewError nominalAllLit;
    std::optional<EyeViewError> calibratedAllLit;
    bool colourCorrected = false; // the calibrated wall came with a non-identity correction
    // The same over every lit pixel after one fitted gain per view (the viewer's adaptation
    // to the wall's level): a correction that trades brightness for uniformity is judged on
    // the picture. nominalGain / calibratedGain: the fitted gains.
    EyeViewError nominalMatched;
    std::optional<EyeViewError> calibratedMatched;
    double nominalGain = 1.0, calibratedGain = 1.0;
    // The single-lit pixels after one gain per view fitted over them: on a photometric rig the
    // corrected wall is dimmer than one projector's white by design, which the single-lit figure
    // as shown counts as error; this one keeps the geometry and drops the level.
    EyeViewError nominalSingleMatched;
    std::optional<EyeViewError> calibratedSingleMatched;
    double nominalSingleGain = 1.0, calibratedSingleGain = 1.0;
    // With a colour correction, the calibrated view as shown: its blend maps already weight the
    // overlaps, and averaging them again would halve them.
    std::optional<EyeViewError> calibratedBlended;
    double referenceNonUniform = 0.0; // nonUniformFraction of the reference view
    std::string context; // what was rendered (wall, scene, frame, rig, camera): report()'s head
    // Per-stage wall times, ms.
    double mappingMs = 0.0, tilesMs = 0.0, compositeMs = 0.0, referenceMs = 0.0;
    // sRGB 8-bit images, camera size.
    ImageRGBA8 reference, nominalView, errorNominal, nominalBlendedView, errorNominalBlended;
    std::optional<ImageRGBA8> calibratedView, errorCalibrated, calibratedBlendedView,
        errorCalibratedBlended;
    std::string report() const; // what report.txt holds
};

// Errors (file, config, scene, GL, table size) name "renderEyeView" and the offending input.
// With outDir set it writes view-reference.png, view-nominal.png, error-nominal.png,
// [view-calibrated.png, error-calibrated.png,] report.txt.
Expected<EyeViewResult> renderEyeView(const EyeViewOptions& options);

// Error image: |a - b| per channel x `gain` where `mask` is 1, else black; where `mask` is 2
// (overlap, excluded) dark blue so the excluded area is visible. Contract: same sizes.
ImageRGBA8 eyeViewErrorImage(const ImageRGBA8& a, const ImageRGBA8& b,
                             const std::vector<std::uint8_t>& mask, int gain);
// mean / p95 / max |a - b| over all channels of pixels where `mask` is 1. Contract: sizes.
EyeViewError eyeViewError(const ImageRGBA8& a, const ImageRGBA8& b,
                          const std::vector<std::uint8_t>& mask);

} // namespace speculum::eval
