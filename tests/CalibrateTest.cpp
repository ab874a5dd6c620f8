// speculum-calibrate's pipeline on the simulated rig, against the simulator's ground truth
// (the warp the true projector models give), at 1/8 resolution (128x96 projectors).
#include "speculum/calibration/calibrate.h"
#include "speculum/common/wall.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>

using namespace speculum;

namespace {
calibration::CalibrationReport run(const std::string& name, const std::string& effects) {
    auto dir = test::outputDir("CalibrateTest-" + name);
    std::ofstream(dir / "rig.toml") << "[rig]\nseed = 7\n[camera]\nwidth = 768\nheight = 768\n"
                                       "fov_deg = 150.0\n"
                                    << effects;
    calibration::CalibrateOptions opt;
    opt.wallFile = test::paperDomeFile();
    opt.rigFile = dir / "rig.toml";
    opt.outDir = dir / "out";
    opt.scaleDivisor = 8;
    auto report = calibration::calibrateSimulatedRig(opt);
    SPECULUM_CHECK(report.ok()) << report.error().message;
    std::cout << name << ":\n" << report->table();
    return report.value();
}
} // namespace

TEST(CalibrateTest, NoiseFreeMisalignedRigIsMeasuredToATenthOfAPixel) {
    auto report = run("clean", "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                               "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n");
    ASSERT_EQ(report.projectors.size(), 6u);
    for (const auto& p : report.projectors) {
        // A noise-free rig leaves only the decoder and the fit: RMS <= 0.1, max <= 0.5 projector
        // px, a fraction of the 0.2-0.5 px published for real projector calibrations.
        EXPECT_LE(p.warpRmsPx, 0.1) << "projector " << p.id;
        EXPECT_LE(p.warpMaxPx, 0.5) << "projector " << p.id;
        // And the misalignment was real: the nominal warp is off by more than a pixel.
        EXPECT_GT(p.nominalRmsPx, 1.0) << "projector " << p.id;
        EXPECT_GT(p.comparedPixels, 128 * 96 / 2);
        EXPECT_TRUE(std::filesystem::exists(p.table));
    }
    // Where projectors overlap, their images agree to far better than the 0.5 px each may be
    // off on its own.
    EXPECT_GT(report.overlapSamples, 1000);
    EXPECT_LE(report.misregistrationMaxPx, 0.5);
    EXPECT_GT(report.nominalMisregistrationRmsPx, 1.0);
    // End to end: the eye's view of a test grid through the calibrated warps is much closer to
    // the reference than through the nominal ones (what remains is the projectors' pixel
    // resolution softening the 1-degree lines, the same with a perfect warp).
    EXPECT_GT(report.viewPixels, 10000);
    EXPECT_LT(report.viewErrorCalibratedDn, 0.5 * report.viewErrorNominalDn);
    for (const char* f : {"view-reference.png", "view-nominal.png", "view-calibrated.png",
                          "error-nominal.png", "error-calibrated.png"}) {
        EXPECT_TRUE(std::filesystem::exists(report.wallFile.parent_path() / f)) << f;
    }
    // The calibrated wall names the tables and loads.
    auto wall = loadWallConfig(report.wallFile);
    ASSERT_TRUE(wall) << wall.error().message;
    EXPECT_EQ(wall->projectors.at(3).calibration, "node3.pfm");
}

TEST(CalibrateTest, NoisyDefocusedEightBitCaptureStaysBelowAQuarterPixel) {
    auto report = run("noisy", "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                               "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n"
                               "[effects.vignetting]\nstrength = 0.3\n"
                               "[effects.defocus]\nsigma_px = 2.0\n"
                               "[effects.camera_noise]\nsigma_dn = 3.0\n"
                               "[effects.exposure]\ngain = 0.9\n");
    EXPECT_EQ(report.effects.size(), 6u);
    for (const auto& p : report.projectors) {
        // Noise 3 DN + defocus sigma 2 px + 8-bit capture: RMS <= 0.25 px, the low end of what
        // published structured-light projector calibrations reach with real cameras.
        EXPECT_LE(p.warpRmsPx, 0.25) << "projector " << p.id;
        EXPECT_LT(p.warpRmsPx, 0.1 * p.nominalRmsPx) << "projector " << p.id;
    }
    // Overlapping projectors' images stay within 0.5 px of each other, as on the clean rig.
    EXPECT_LE(report.misregistrationMaxPx, 0.5);
}

TEST(CalibrateTest, ANonLinearCameraIsLinearisedWithoutPhotometry) {
    // --no-photometric skips the colour correction, not the camera: a held-out rig with an
    // sRGB-like camera response and no photometry decoded nothing ("0 correspondences")
    // because only the photometric run linearised the captures.
    auto report = run("response", "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = "
                                  "0.01\n[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n"
                                  "[effects.camera_response]\ngamma = 2.0\n");
    ASSERT_EQ(report.projectors.size(), 6u);
    for (const auto& p : report.projectors) {
        // The noise-free rig's bound (above): linearised by the measured response, the decode
        // is as good as with a linear camera.
        EXPECT_LE(p.warpRmsPx, 0.1) << "projector " << p.id;
        EXPECT_GT(p.comparedPixels, 128 * 96 / 2);
    }
}
