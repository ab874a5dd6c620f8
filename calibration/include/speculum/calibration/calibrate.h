#pragma once
// speculum-calibrate's pipeline on a simulated rig: for each projector, Gray-code + phase-shift
// patterns go through the wall simulator (light from every projector summed on the dome, the
// rig's listed effects applied), the captures are decoded into camera-pixel -> projector-pixel
// correspondences, each decoded camera pixel's dome point comes from the known camera and dome,
// a projector model plus per-pixel residual is fitted, and a warp table is written that the
// node applies on top of its nominal render frustum. Accuracy is reported against the
// simulator's ground truth (the warp the true projector model gives).

#include "speculum/common/expected.h"

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace speculum::calibration {

struct CalibrateOptions {
    std::filesystem::path wallFile; // a dome wall
    std::filesystem::path rigFile;  // deploy/config/sim-rig.toml
    std::filesystem::path outDir;   // node<i>.pfm, calibrated-wall.toml, report.txt
    int scaleDivisor = 1;           // divide pixel sizes (tests, quick runs)
    int phasePeriod = 16;
    int phaseSteps = 4;
    std::function<void(const std::string&)> progress; // one line per step; may be empty
    // Also write the eye's view of a test grid through the nominal and the calibrated warps
    // next to the reference view, with error images (view-*.png, error-*.png).
    bool writeViews = true;
};

struct ProjectorReport {
    int id = 0;
    long correspondences = 0; // decoded camera pixels used for the fit
    double fitRmsPx = 0.0;    // reprojection RMS of the fitted projector model
    long comparedPixels = 0;  // projector pixels confident in both the table and the truth
    double warpRmsPx = 0.0;   // calibrated table vs ground truth, projector px
    double warpMaxPx = 0.0;
    double nominalRmsPx = 0.0; // uncalibrated (nominal) table vs ground truth
    double nominalMaxPx = 0.0;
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
    std::string table() const;        // human-readable summary
};

Expected<CalibrationReport> calibrateSimulatedRig(const CalibrateOptions& options);

} // namespace speculum::calibration
