#pragma once
// One simulated calibration as the tests run it: `wallFile` measured on `rigFile` at 1/`scale`,
// tables and report in `outDir`, no view images; a failed calibration fails the test program
// (it is the fixture every assertion after it needs).

#include "speculum/calibration/calibrate.h"
#include "speculum/common/check.h"

#include <filesystem>

namespace speculum::test {

inline calibration::CalibrationReport calibrateOnSimulator(const std::filesystem::path& wallFile,
                                                           const std::filesystem::path& rigFile,
                                                           const std::filesystem::path& outDir,
                                                           int scale, bool photometric) {
    calibration::CalibrateOptions cal;
    cal.wallFile = wallFile;
    cal.rigFile = rigFile;
    cal.outDir = outDir;
    cal.scaleDivisor = scale;
    cal.writeViews = false;
    cal.photometric = photometric;
    auto r = calibration::calibrateSimulatedRig(cal);
    SPECULUM_CHECK(r.ok()) << "calibrateOnSimulator: " << r.error().message;
    return *r;
}

} // namespace speculum::test
