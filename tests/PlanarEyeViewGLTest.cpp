// The eye's view of the rendered scene on the simulated planar wall (speculum-eye-view on
// deploy/config/paper-wall.toml), at 1/8 scale (128x96 projectors) with a 256-pixel-wide eye
// camera (the planar rig's pinhole at the eye, framing the wall: 256x130): tiles rendered with
// their Kooima frusta and warped by the GL renderer as a node does, thrown by the rig's true
// projectors onto the planar screen, against one perspective render from the eye through the
// same pinhole.
#include "speculum/calibration/eye_view.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/eval/eye_view.h"
#include "photometry_capture.h"
#include "sim_calibration.h"
#include "eye_view_run.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>

using namespace speculum;

namespace {

constexpr int kScale = 8;
constexpr int kCameraWidth = 256;
// Half-way along the default scene's camera path: yaw, pitch and animated objects all differ
// from the rig frame, so the tiles and the reference must both follow the camera pose.
constexpr int kFrame = 150;

std::filesystem::path paperWallFile() {
    return test::sourceDir() / "deploy" / "config" / "paper-wall.toml";
}

eval::EyeViewOptions baseOptions(const std::string& name) {
    eval::EyeViewOptions opt;
    opt.wallFile = paperWallFile();
    opt.scaleDivisor = kScale;
    opt.cameraWidth = kCameraWidth;
    opt.frame = kFrame;
    // Written every run (cheap), so the images can be looked at after a pass too.
    opt.outDir = test::outputDir("PlanarEyeViewGLTest-" + name);
    return opt;
}

eval::EyeViewResult run(const eval::EyeViewOptions& opt) {
    return test::runEyeView(opt);
}
void writeFailureImages(const std::string& name, const ImageRGBA8& actual,
                        const eval::EyeViewResult& r) {
    test::writeEyeViewFailureImages(name, actual, r);
}

// The rig `effects` (a 512-pixel calibration camera at the eye, fov 64 degrees as
// sim-rig-planar.toml) calibrated geometrically on the simulator, then its eye view.
eval::EyeViewResult calibratedView(const std::string& name, const std::string& effects) {
    const auto dir = test::outputDir("PlanarEyeViewGLTest-" + name);
    std::ofstream(dir / "rig.toml") << "[rig]\nseed = 7\n[camera]\nwidth = 512\nheight = 512\n"
                                       "fov_deg = 64.0\n"
                                    << effects;
    const auto calibrated =
        test::calibrateOnSimulator(paperWallFile(), dir / "rig.toml", dir / "calib", kScale, false);
    eval::EyeViewOptions opt = baseOptions(name);
    opt.rigFile = dir / "rig.toml";
    opt.calibratedWallFile = calibrated.wallFile;
    return run(opt);
}

} // namespace

TEST(PlanarEyeViewGLTest, IdealRigRoundTripReproducesTheReferenceView) {
    const eval::EyeViewResult r = run(baseOptions("ideal"));
    // The pinhole frames the wall with 5 % to spare across, its height following the wall's
    // aspect (2868 x 1460 wall pixels: 256 x 130 camera pixels).
    EXPECT_EQ(r.reference.width, kCameraWidth);
    EXPECT_EQ(r.reference.height, 130);
    // So the wall fills most of it: 1 / 1.05^2 = 0.91 (measured 0.909).
    EXPECT_GT(r.litFraction, 0.85);
    EXPECT_GT(r.overlapPixels, 0);
    EXPECT_EQ(r.litPixels, r.singlePixels + r.overlapPixels);
    // Not blank: sky gradient, floor checker, objects (what "not uniform" means in image.h).
    EXPECT_GT(r.referenceNonUniform, 0.3);
    EXPECT_GT(nonUniformFraction(r.nominalView), 0.3);
    // Round trip: ideal projectors, the tiles' Kooima frusta, identity tables, simulated eye
    // camera. What is left is resampling: the 128x96 tile render (~0.7 camera px per tile
    // pixel) bilinearly spread onto the camera against a reference rendered at the camera's own
    // pixels, aliased edges (objects, checker) differing most; and the black outside each
    // projector's image, which darkens its outermost pixel row. Measured 1.75 DN mean, 10 DN
    // p95; the bounds leave ~1.7x and 1.5x for other Mesa versions.
    constexpr double kRoundTripMeanDn = 3.0;
    constexpr double kRoundTripP95Dn = 15.0;
    EXPECT_LE(r.nominal.meanDn, kRoundTripMeanDn);
    EXPECT_LE(r.nominal.p95Dn, kRoundTripP95Dn);
    // Overlaps averaged: the two projectors resample the same scene on different grids.
    // Measured 1.98 DN.
    EXPECT_LE(r.nominalBlended.meanDn, kRoundTripMeanDn);
    if (HasFailure()) {
        writeFailureImages("planar-eyeview-ideal", r.nominalView, r);
    }
}

// CalibratePlanarTest's noise-free rig: pose 0.5 deg / 1 cm and lens distortion. The nominal
// (identity) tables are off by 1-5 projector px there (CalibratePlanarTest), the calibrated
// ones by ~0.001 px.
TEST(PlanarEyeViewGLTest, CalibratedViewBeatsTheNominalOneOnAMisalignedRig) {
    const eval::EyeViewResult r =
        calibratedView("misaligned", "[effects.pose_error]\nrotation_deg = 0.5\n"
                                     "translation_m = 0.01\n"
                                     "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n");
    ASSERT_TRUE(r.calibrated && r.calibratedView);
    EXPECT_EQ(r.effects, (std::vector<std::string>{"pose_error", "lens_distortion"}));
    EXPECT_GT(nonUniformFraction(*r.calibratedView), 0.3);
    std::cout << "single-lit mean: nominal " << r.nominal.meanDn << " DN, calibrated "
              << r.calibrated->meanDn << " DN\n";
    // Measured 11.08 -> 2.43 DN (the ideal round trip: 1.75): asserted at half, and within
    // 1 DN of the round trip's bound.
    EXPECT_LT(r.calibrated->meanDn, 0.5 * r.nominal.meanDn);
    EXPECT_LT(r.calibrated->meanDn, 4.0);
    // Every lit pixel as the projectors add them up (no colour correction: overlaps doubled
    // in both): measured 16.52 -> 8.35 DN.
    ASSERT_TRUE(r.calibratedAllLit);
    EXPECT_LT(r.calibratedAllLit->meanDn, r.nominalAllLit.meanDn);
    if (HasFailure()) {
        writeFailureImages("planar-eyeview-misaligned", *r.calibratedView, r);
    }
}

// A strong pose error (1 deg, 2 cm): the true projectors' light reaches up to ~10 tile px past
// the tiles, which the re-fitted render frusta give content (README "Planar walls").
TEST(PlanarEyeViewGLTest, CalibratedViewBeatsTheNominalOneUnderAStrongPoseError) {
    const eval::EyeViewResult r = calibratedView(
        "strong", "[effects.pose_error]\nrotation_deg = 1.0\ntranslation_m = 0.02\n");
    ASSERT_TRUE(r.calibrated && r.calibratedView);
    std::cout << "single-lit mean: nominal " << r.nominal.meanDn << " DN, calibrated "
              << r.calibrated->meanDn << " DN\n";
    // Measured 17.76 -> 2.54 DN.
    EXPECT_LT(r.calibrated->meanDn, 0.3 * r.nominal.meanDn);
    EXPECT_LT(r.calibrated->meanDn, 4.0);
    ASSERT_TRUE(r.calibratedAllLit);
    EXPECT_LT(r.calibratedAllLit->meanDn, r.nominalAllLit.meanDn);
    if (HasFailure()) {
        writeFailureImages("planar-eyeview-strong", *r.calibratedView, r);
    }
}

// deploy/config/sim-rig-planar-photometric.toml (pose error, lens, per-projector gamma, black,
// white, crosstalk, vignetting) with a 192-pixel calibration camera (for the test's time: the
// figures below moved by under 0.2 DN between 1024, 352, 256 and 192 pixels), calibrated with
// its colour correction. The eye sees the projectors' photometry, not the calibration camera's
// effects (the eye is not that camera). "Without" is the same calibrated tables with the
// colour files taken away, and the nominal view.
TEST(PlanarEyeViewGLTest, ColourCorrectionLowersTheErrorOnThePhotometricRig) {
    const auto dir = test::outputDir("PlanarEyeViewGLTest-photometric");
    std::ofstream(dir / "rig.toml")
        << test::photometricRigToml(192, true, "sim-rig-planar-photometric.toml");
    const auto calibrated =
        test::calibrateOnSimulator(paperWallFile(), dir / "rig.toml", dir / "calib", kScale, true);
    // The geometry alone: the same folder without the colour files (the loader then finds
    // none beside the tables).
    const auto geometryOnly = dir / "calib-geometry";
    std::filesystem::remove_all(geometryOnly);
    std::filesystem::create_directories(geometryOnly);
    for (const auto& e : std::filesystem::directory_iterator(dir / "calib")) {
        const std::string name = e.path().filename().string();
        if (name.find("-colour") == std::string::npos && name.find("-alpha") == std::string::npos &&
            name.find("-beta") == std::string::npos &&
            name.find("-transfer") == std::string::npos) {
            std::filesystem::copy(e.path(), geometryOnly / name);
        }
    }

    eval::EyeViewOptions opt = baseOptions("photometric");
    opt.rigFile = dir / "rig.toml";
    opt.calibratedWallFile = calibrated.wallFile;
    const eval::EyeViewResult r = run(opt);
    opt.calibratedWallFile = geometryOnly / calibrated.wallFile.filename();
    opt.outDir = test::outputDir("PlanarEyeViewGLTest-photometric-geometry");
    const eval::EyeViewResult g = run(opt);
    ASSERT_TRUE(r.colourCorrected);
    ASSERT_FALSE(g.colourCorrected);
    ASSERT_TRUE(r.calibratedAllLit && g.calibratedAllLit && r.calibratedMatched &&
                g.calibratedMatched && r.calibratedView);
    EXPECT_GT(nonUniformFraction(*r.calibratedView), 0.3) << "the corrected view shows the scene";
    std::cout << "all lit, as shown: nominal " << r.nominalAllLit.meanDn << ", calibrated "
              << g.calibratedAllLit->meanDn << ", calibrated + colour "
              << r.calibratedAllLit->meanDn << " DN; after one gain: nominal "
              << r.nominalMatched.meanDn << ", calibrated " << g.calibratedMatched->meanDn
              << ", calibrated + colour " << r.calibratedMatched->meanDn << " DN\n";
    // As shown, overlaps doubled and each projector's own gamma, white and vignetting without
    // the correction. Measured nominal 20.55, calibrated 15.76, calibrated + colour 11.59 DN
    // (11.66 with speculum-calibrate's default 1024-px camera); asserted below the
    // geometry-only view and at 0.8x the nominal.
    EXPECT_LT(r.calibratedAllLit->meanDn, g.calibratedAllLit->meanDn);
    EXPECT_LT(r.calibratedAllLit->meanDn, 0.8 * r.nominalAllLit.meanDn);
    // After one fitted gain per view (the viewer's adaptation to the wall's level): measured
    // nominal 21.49, calibrated 15.82, calibrated + colour 5.40 DN; asserted at half of either
    // uncorrected view.
    EXPECT_LT(r.calibratedMatched->meanDn, 0.5 * g.calibratedMatched->meanDn);
    EXPECT_LT(r.calibratedMatched->meanDn, 0.5 * r.nominalMatched.meanDn);
    // The single-lit pixels after one gain fitted over them: the corrected wall is dimmer than
    // one projector's white by design, which the single-lit figure as shown counts as error
    // (on held-out dome rigs it lost by 0.3-0.5 DN as shown and won 2x after the gain). Measured
    // nominal 17.20, calibrated + colour 5.12 DN; asserted at half the nominal.
    ASSERT_TRUE(r.calibratedSingleMatched.has_value());
    std::cout << "single lit after one gain: nominal " << r.nominalSingleMatched.meanDn
              << ", calibrated + colour " << r.calibratedSingleMatched->meanDn << " DN\n";
    EXPECT_LT(r.calibratedSingleMatched->meanDn, 0.5 * r.nominalSingleMatched.meanDn);
    if (HasFailure()) {
        writeFailureImages("planar-eyeview-photometric", *r.calibratedView, r);
    }
}

TEST(PlanarEyeViewGLTest, ErrorsNameTheFunctionAndTheInput) {
    eval::EyeViewOptions opt = baseOptions("errors");
    opt.outDir.clear();
    const auto dir = test::outputDir("PlanarEyeViewGLTest-errors");
    std::ofstream(dir / "rig.toml") << "[effects.interreflection]\nfactor = 0.1\n";
    opt.rigFile = dir / "rig.toml";
    auto r = eval::renderEyeView(opt);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("renderEyeView: "), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find("interreflection"), std::string::npos) << r.error().message;
}

TEST(PlanarEyeViewTest, ViewerCameraIsThePlanarRigsPinholeAtTheEye) {
    auto wall = loadWallConfig(paperWallFile());
    ASSERT_TRUE(wall.ok()) << wall.error().message;
    const WallConfig w = wall->scaledDown(kScale);
    const calibration::SimRig rig = calibration::idealRig(w, {65, 33, 62.0, 0.0, 0.0});
    EXPECT_EQ(rig.camera.pose().position, w.eye);
    ASSERT_TRUE(rig.planar.has_value());
    EXPECT_FALSE(rig.effects.poseError.has_value());
    ASSERT_EQ(rig.trueProjectors.size(), static_cast<size_t>(w.nodeCount()));
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    // The centre pixel (32, 16 of 65 x 33) is on the optical axis, aimed at the wall's centre;
    // 1e-9 m is rounding through the ray and the plane.
    const glm::dvec3 centre = mapping.domePoints[16 * 65 + 32];
    ASSERT_TRUE(std::isfinite(centre.x));
    EXPECT_LT(glm::length(centre - w.planar.center), 1e-9);
    // The true projectors are the nominal ones: each tile's centre pixel lights its own
    // rectangle's centre on the wall.
    for (int id = 0; id < w.nodeCount(); ++id) {
        const PixelRect r = w.tileRect(id);
        const glm::dvec2 mid(r.x + 0.5 * r.width, r.y + 0.5 * r.height);
        const glm::dvec2 px(0.5 * (w.tileWidth - 1), 0.5 * (w.tileHeight - 1));
        auto ray = rig.trueProjectors[static_cast<size_t>(id)].pixelRay(px);
        ASSERT_TRUE(ray.ok());
        auto p = calibration::planarScreenPoint(*rig.planar, *ray);
        ASSERT_TRUE(p.has_value());
        EXPECT_LT(glm::length(calibration::planarWallPixel(w, *p) - mid), 1e-6) << "tile " << id;
    }
}
