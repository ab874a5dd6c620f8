// speculum-calibrate on a planar wall (deploy/config/paper-wall.toml) through the simulator's
// planar screen, against its ground truth, at 1/8 resolution (128x96 projectors).
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/camera_pose.h"
#include "speculum/calibration/planar_fit.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/frustum.h"
#include "speculum/common/wall.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>

using namespace speculum;

namespace {

std::filesystem::path paperWallFile() {
    return std::filesystem::path(SPECULUM_SOURCE_DIR) / "deploy/config/paper-wall.toml";
}

calibration::CalibrateOptions options(const std::string& name, const std::string& effects) {
    auto dir = test::outputDir("CalibratePlanarTest-" + name);
    // 64 degrees: the 2.868 m wall from the eye 2.5 m in front of it, with a margin.
    std::ofstream(dir / "rig.toml") << "[rig]\nseed = 7\n[camera]\nwidth = 512\nheight = 512\n"
                                       "fov_deg = 64.0\n"
                                    << effects;
    calibration::CalibrateOptions opt;
    opt.wallFile = paperWallFile();
    opt.rigFile = dir / "rig.toml";
    opt.outDir = dir / "out";
    opt.scaleDivisor = 8;
    opt.photometric = false; // the geometry alone (PlanarPhotometryTest measures the colour)
    return opt;
}

calibration::CalibrationReport run(const std::string& name,
                                   const calibration::CalibrateOptions& opt) {
    auto report = calibration::calibrateSimulatedRig(opt);
    SPECULUM_CHECK(report.ok()) << report.error().message;
    std::cout << name << ":\n" << report->table();
    return report.value();
}

calibration::CalibrationReport run(const std::string& name, const std::string& effects) {
    return run(name, options(name, effects));
}

const char* const kCleanEffects = "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                                  "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n";

} // namespace

TEST(CalibratePlanarTest, HomographyDltRecoversAKnownHomography) {
    glm::dmat3 h(1.0);
    h[0][0] = 0.93, h[1][0] = -0.12, h[2][0] = 35.0;
    h[0][1] = 0.08, h[1][1] = 1.07, h[2][1] = -20.0;
    h[0][2] = 2.1e-4, h[1][2] = -1.3e-4;
    std::vector<glm::dvec2> src, dst;
    std::vector<double> w;
    for (int y = 0; y < 10; ++y) {
        for (int x = 0; x < 10; ++x) {
            src.emplace_back(1000.0 + 10.0 * x, 800.0 + 8.0 * y); // a patch far from the origin
            dst.push_back(calibration::applyHomography(h, src.back()));
            w.push_back(1.0);
        }
    }
    auto fit = calibration::fitHomographyDlt(src, dst, w);
    ASSERT_TRUE(fit) << fit.error().message;
    for (size_t i = 0; i < src.size(); ++i) {
        EXPECT_LT(glm::length(calibration::applyHomography(*fit, src[i]) - dst[i]), 1e-8);
    }
    // Collinear points fix no homography.
    std::vector<glm::dvec2> line = {{0, 0}, {1, 1}, {2, 2}, {3, 3}, {4, 4}};
    auto bad = calibration::fitHomographyDlt(line, line, std::vector<double>(5, 1.0));
    ASSERT_FALSE(bad);
    EXPECT_NE(bad.error().message.find("fitHomographyDlt"), std::string::npos);
}

TEST(CalibratePlanarTest, NoiseFreeMisalignedPlanarWallIsMeasuredToATenthOfAPixel) {
    auto report = run("clean", kCleanEffects);
    ASSERT_EQ(report.projectors.size(), 6u);
    long nominalLost = 0;
    for (const auto& p : report.projectors) {
        EXPECT_LE(p.warpRmsPx, 0.1) << "projector " << p.id;
        EXPECT_GT(p.nominalRmsPx, 1.0) << "projector " << p.id;
        EXPECT_GT(p.comparedPixels, 128 * 96 / 2) << "projector " << p.id;
        EXPECT_TRUE(std::filesystem::exists(p.table));
        // The misaligned projectors' light leaves their tiles (0.8-6.2 % of it, black in the
        // tile's frustum); the re-fitted render frustum holds it all, up to the 0.1 % the
        // calibration warns about.
        EXPECT_LE(p.lostPixels, calibration::kLostFractionWarning * p.litPixels)
            << "projector " << p.id << ": " << p.lostPixels << " of " << p.litPixels;
        nominalLost += p.nominalLostPixels;
    }
    EXPECT_GT(nominalLost, 0) << "the rig no longer tests light beyond the tiles";
    auto wall = loadWallConfig(report.wallFile);
    ASSERT_TRUE(wall) << wall.error().message;
    EXPECT_EQ(wall->screenType, ScreenType::Planar);
    EXPECT_EQ(wall->projectors.at(2).calibration, "node2.pfm");
    for (const ProjectorConfig& p : wall->projectors) {
        ASSERT_TRUE(p.renderFrustum) << "projector " << p.id << " has no render_frustum";
        // Near the tile's own frustum: the pose error's 0.5 degrees and the lens move the light
        // by a few % of the tile.
        const RenderFrustum tile = extentsOf(tileFrustum(*wall, p.id, CameraPose{}));
        const RenderFrustum& r = *p.renderFrustum;
        EXPECT_LT(r.left, tile.right);
        EXPECT_GT(r.right, tile.left);
        const double w = tile.right - tile.left, h = tile.top - tile.bottom;
        EXPECT_GT(r.right - r.left, 0.9 * w) << "projector " << p.id;
        EXPECT_LT(r.right - r.left, 1.2 * w) << "projector " << p.id;
        EXPECT_GT(r.top - r.bottom, 0.9 * h) << "projector " << p.id;
        EXPECT_LT(r.top - r.bottom, 1.2 * h) << "projector " << p.id;
    }
}

TEST(CalibratePlanarTest, NoisyPlanarWallStaysBelowAQuarterPixel) {
    auto report = run("noisy", "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                               "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n"
                               "[effects.vignetting]\nstrength = 0.3\n"
                               "[effects.defocus]\nsigma_px = 1.0\n"
                               "[effects.camera_noise]\nsigma_dn = 1.0\n"
                               "[effects.exposure]\ngain = 0.9\n");
    for (const auto& p : report.projectors) {
        EXPECT_LE(p.warpRmsPx, 0.25) << "projector " << p.id;
        EXPECT_LT(p.warpRmsPx, 0.1 * p.nominalRmsPx) << "projector " << p.id;
    }
}

// The camera pose unknown (the guess 5 cm and 3 degrees off, the defaults): the four inset
// corners found 0.1 camera px off (a fixed pattern) fix it alone (estimatePlanarCameraPose).
// What the tables need is the camera -> wall homography, which the fiducials pin to a few
// hundredths of a px: measured warp RMS 0.016-0.052 px (target 0.1). The pose itself is
// looser, as four points leave a lateral shift nearly traded against a turn: measured 3.17 mm,
// 0.072 degrees (the bounds 5 mm / 0.12 degrees say the same with margin; the 1 mm / 0.02
// degree target is not met at 0.1 px). With exact fiducials the PnP lands on the truth.
TEST(CalibratePlanarTest, CameraPoseFromFourFiducialsMeetsTheWarpTarget) {
    calibration::CalibrateOptions opt = options("pose", kCleanEffects);
    opt.estimateCameraPose = true;
    opt.fiducialErrorPx = 0.1;
    const calibration::CalibrationReport report = run("pose", opt);
    ASSERT_TRUE(report.cameraPoseEstimated);
    EXPECT_TRUE(report.cameraPoseFromFiducials);
    EXPECT_EQ(report.cameraPoseObservations, 4);
    EXPECT_NEAR(report.guessPositionErrorMm, 50.0, 1e-6);
    EXPECT_NEAR(report.guessRotationErrorDeg, 3.0, 1e-6);
    EXPECT_LT(report.cameraPositionErrorMm, 5.0);
    EXPECT_LT(report.cameraRotationErrorDeg, 0.12);
    // Four points, six unknowns: the fit leaves a fraction of the 0.1 px finder error.
    EXPECT_LT(report.cameraPoseRmsPx, 0.1);
    ASSERT_EQ(report.projectors.size(), 6u);
    for (const auto& p : report.projectors) {
        EXPECT_LE(p.warpRmsPx, 0.1) << "projector " << p.id;
        EXPECT_GT(p.comparedPixels, 128 * 96 / 2) << "projector " << p.id;
    }
    EXPECT_NE(report.table().find("camera pose estimated (4 fiducials"), std::string::npos)
        << report.table();

    // Exact fiducials: the pose to rounding (1e-3 mm / 1e-4 degrees: the solver's tolerances
    // on metre-scale parameters, with margin).
    opt = options("pose-exact", kCleanEffects);
    opt.estimateCameraPose = true;
    opt.fiducialErrorPx = 0.0;
    const calibration::CalibrationReport exact = run("pose-exact", opt);
    EXPECT_LT(exact.cameraPositionErrorMm, 1e-3);
    EXPECT_LT(exact.cameraRotationErrorDeg, 1e-4);
}

TEST(CalibratePlanarTest, FewerThanFourFiducialsAreRefused) {
    calibration::CalibrateOptions opt = options("pose-three", kCleanEffects);
    opt.estimateCameraPose = true;
    opt.fiducials = 3;
    auto refused = calibration::calibrateSimulatedRig(opt);
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find("estimatePlanarCameraPose: 3 fiducial(s)"),
              std::string::npos)
        << refused.error().message;
    EXPECT_NE(refused.error().message.find("at least 4"), std::string::npos)
        << refused.error().message;

    // Three of four on one line fix no pose either (the function itself).
    const calibration::SimRig rig = [&] {
        auto wall = loadWallConfig(opt.wallFile);
        SPECULUM_CHECK(wall.ok()) << wall.error().message;
        auto r = calibration::loadRig(opt.rigFile, wall->scaledDown(8));
        SPECULUM_CHECK(r.ok()) << r.error().message;
        return r.value();
    }();
    auto wall = loadWallConfig(opt.wallFile)->scaledDown(8);
    std::vector<calibration::DomeFiducial> line;
    for (int k = 0; k < 4; ++k) {
        const glm::dvec3 p = calibration::planarWallPoint(wall, glm::dvec2(40.0 + 80.0 * k, 100.0));
        line.push_back({p, *rig.camera.project(p)});
    }
    auto collinear = calibration::estimatePlanarCameraPose(rig.camera, line);
    ASSERT_FALSE(collinear);
    EXPECT_NE(collinear.error().message.find("on one line"), std::string::npos)
        << collinear.error().message;
}
