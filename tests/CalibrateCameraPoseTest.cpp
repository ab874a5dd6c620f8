// Calibration without a measured camera pose (calibration/camera_pose.h) on the simulated rig,
// against its ground truth, at 1/8 resolution (128x96 projectors, a 512x512 camera); and what
// a calibrated table loses outside the node's render frustum on a rig with strong pose errors.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/camera_pose.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/wall.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>

using namespace speculum;

namespace {

const char* kGeometric = "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                         "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n";
const char* kNoisy = "[effects.vignetting]\nstrength = 0.3\n[effects.defocus]\nsigma_px = 1.0\n"
                     "[effects.camera_noise]\nsigma_dn = 1.0\n[effects.exposure]\ngain = 0.9\n";

std::filesystem::path writeRig(const std::string& name, const std::string& effects) {
    auto dir = test::outputDir("CalibrateCameraPoseTest-" + name);
    std::ofstream(dir / "rig.toml") << "[rig]\nseed = 7\n[camera]\nwidth = 512\nheight = 512\n"
                                       "fov_deg = 150.0\n"
                                    << effects;
    return dir;
}

Expected<calibration::CalibrationReport> run(const std::string& name, const std::string& effects,
                                             bool estimate, double offsetM, double rotationDeg) {
    const auto dir = writeRig(name, effects);
    calibration::CalibrateOptions opt;
    opt.wallFile = test::paperDomeFile();
    opt.rigFile = dir / "rig.toml";
    opt.outDir = dir / "out";
    opt.scaleDivisor = 8;
    opt.estimateCameraPose = estimate;
    opt.cameraGuessOffsetM = offsetM;
    opt.cameraGuessRotationDeg = rotationDeg;
    auto report = calibration::calibrateSimulatedRig(opt);
    if (report) {
        std::cout << name << ":\n" << report->table();
    }
    return report;
}

} // namespace

// The adjustment alone, on exact correspondences from the simulator's truth: the camera comes
// back from 5 cm / 3 degrees off to what the gauge leaves (camera_pose.h).
TEST(CalibrateCameraPoseTest, BundleAdjustmentRecoversTheCameraFromFiveCentimetresThreeDegrees) {
    const WallConfig wall = test::domeWall();
    const auto dir = writeRig("exact", kGeometric);
    auto rig = calibration::loadRig(dir / "rig.toml", wall);
    ASSERT_TRUE(rig) << rig.error().message;
    std::vector<calibration::CameraObservation> obs;
    const Intrinsics& ci = rig->camera.intrinsics();
    for (int v = 0; v < ci.height; v += 2) {
        for (int u = 0; u < ci.width; u += 2) {
            for (int j = 0; j < wall.nodeCount(); ++j) {
                auto px =
                    calibration::trueProjectorPixelOfCameraPixel(rig.value(), j, glm::dvec2(u, v));
                if (px) {
                    obs.push_back({j, glm::dvec2(u, v), *px, 1.0});
                }
            }
        }
    }
    const ProjectorModel guess = calibration::perturbedCameraGuess(rig->camera, 0.05, 3.0);
    ASSERT_NEAR(calibration::rotationAngleDeg(guess.pose().rotation, rig->camera.pose().rotation),
                3.0, 1e-9);
    auto poseError = [&](const calibration::CameraPoseEstimate& e) {
        return std::pair{
            1e3 * glm::length(e.camera.pose().position - rig->camera.pose().position),
            calibration::rotationAngleDeg(e.camera.pose().rotation, rig->camera.pose().rotation)};
    };
    // Without fiducials the dome's symmetry is left to the projectors' mounting prior: the
    // correspondences are fitted (nearly) exactly, the camera is off by what the gauge leaves.
    auto loose = calibration::estimateCameraPose(rig->dome, guess, rig->nominalProjectors, obs);
    ASSERT_TRUE(loose) << loose.error().message;
    const auto [loosePosMm, looseRotDeg] = poseError(loose.value());
    std::cout << "no fiducials: RMS " << loose->initialRmsPx << " -> " << loose->rmsPx
              << " px, camera " << loosePosMm << " mm, " << looseRotDeg << " deg off\n";
    EXPECT_GT(loose->initialRmsPx, 2.0);
    EXPECT_LT(loose->rmsPx, 0.05);
    EXPECT_LT(looseRotDeg, 1.0);
    // Four exact fiducials pin the camera in the dome's frame.
    calibration::CameraPoseOptions po;
    po.fiducials = calibration::simulatedFiducials(rig->dome, rig->camera, 4, 0.0);
    ASSERT_EQ(po.fiducials.size(), 4u);
    po.fiducialSigmaPx = 0.0;
    auto est = calibration::estimateCameraPose(rig->dome, guess, rig->nominalProjectors, obs, po);
    ASSERT_TRUE(est) << est.error().message;
    const auto [posMm, rotDeg] = poseError(est.value());
    std::cout << "4 fiducials: RMS " << est->initialRmsPx << " -> " << est->rmsPx << " px, "
              << est->fiducialRmsPx << " camera px at the fiducials, camera " << posMm << " mm, "
              << rotDeg << " deg off, " << est->iterations << " iterations\n";
    // The mounting prior still pulls the projectors a little against the data (their focal
    // lengths and positions nearly trade off); the per-projector fit afterwards is free of it.
    EXPECT_LT(est->rmsPx, 0.05);
    EXPECT_LT(posMm, 1.0);
    EXPECT_LT(rotDeg, 0.01);
}

TEST(CalibrateCameraPoseTest, HopelessGuessIsReportedAsAFailure) {
    const WallConfig wall = test::domeWall();
    const auto dir = writeRig("hopeless", kGeometric);
    auto rig = calibration::loadRig(dir / "rig.toml", wall);
    ASSERT_TRUE(rig) << rig.error().message;
    std::vector<calibration::CameraObservation> obs;
    const Intrinsics& ci = rig->camera.intrinsics();
    for (int v = 0; v < ci.height; v += 4) {
        for (int u = 0; u < ci.width; u += 4) {
            for (int j = 0; j < wall.nodeCount(); ++j) {
                if (auto px = calibration::trueProjectorPixelOfCameraPixel(rig.value(), j,
                                                                           glm::dvec2(u, v))) {
                    obs.push_back({j, glm::dvec2(u, v), *px, 1.0});
                }
            }
        }
    }
    // Turned 70 degrees: the camera looks at another part of the dome than the one it saw.
    auto est = calibration::estimateCameraPose(
        rig->dome, calibration::perturbedCameraGuess(rig->camera, 0.3, 70.0),
        rig->nominalProjectors, obs);
    ASSERT_FALSE(est);
    EXPECT_NE(est.error().message.find("estimateCameraPose"), std::string::npos)
        << est.error().message;
    std::cout << est.error().message << "\n";
}

TEST(CalibrateCameraPoseTest, PoseUnknownNoiseFreeRig) {
    auto report = run("clean", kGeometric, true, 0.05, 3.0);
    ASSERT_TRUE(report) << report.error().message;
    ASSERT_TRUE(report->cameraPoseEstimated);
    EXPECT_NEAR(report->guessPositionErrorMm, 50.0, 1e-6);
    EXPECT_NEAR(report->guessRotationErrorDeg, 3.0, 1e-6);
    EXPECT_LT(report->cameraPositionErrorMm, 2.0);
    EXPECT_LT(report->cameraRotationErrorDeg, 0.5);
    for (const auto& p : report->projectors) {
        EXPECT_LT(p.warpRmsPx, p.nominalRmsPx) << "projector " << p.id;
    }
    // Gauge-free: where projectors overlap they agree as with a measured camera.
    EXPECT_LE(report->misregistrationRmsPx, 0.1);
    EXPECT_LT(report->viewErrorCalibratedDn, report->viewErrorNominalDn);
    std::ifstream in(report->wallFile.parent_path() / "report.txt");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("camera pose estimated"), std::string::npos) << text;
}

TEST(CalibrateCameraPoseTest, PoseUnknownNoisyRig) {
    auto report = run("noisy", std::string(kGeometric) + kNoisy, true, 0.05, 3.0);
    ASSERT_TRUE(report) << report.error().message;
    EXPECT_LT(report->cameraPositionErrorMm, 5.0);
    EXPECT_LT(report->cameraRotationErrorDeg, 0.5);
    for (const auto& p : report->projectors) {
        EXPECT_LT(p.warpRmsPx, p.nominalRmsPx) << "projector " << p.id;
    }
    EXPECT_LE(report->misregistrationRmsPx, 0.3);
    EXPECT_LT(report->viewErrorCalibratedDn, report->viewErrorNominalDn);
}

// Pose errors of 1 degree and 2 cm: the true projectors throw light past the nominal render
// frustum's margin; the report says how much of it the node cannot fill.
TEST(CalibrateCameraPoseTest, StrongPoseErrorsReportTheLitPixelsOutsideTheFrustum) {
    auto report = run("strong",
                      "[effects.pose_error]\nrotation_deg = 1.0\ntranslation_m = 0.02\n"
                      "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n",
                      true, 0.05, 3.0);
    ASSERT_TRUE(report) << report.error().message;
    long lit = 0, lost = 0;
    for (const auto& p : report->projectors) {
        EXPECT_GT(p.litPixels, 128 * 96 / 2) << "projector " << p.id;
        lit += p.litPixels;
        lost += p.lostPixels;
    }
    std::cout << "lit-but-black: " << lost << " of " << lit << "\n";
    EXPECT_LT(report->viewErrorCalibratedDn, report->viewErrorNominalDn);
    std::ifstream in(report->wallFile.parent_path() / "report.txt");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find(lost > 0 ? "outside the node's render frustum" : "none above"),
              std::string::npos)
        << text;
}
