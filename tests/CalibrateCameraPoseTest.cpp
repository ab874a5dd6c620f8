// Calibration without a measured camera pose (calibration/camera_pose.h) on the simulated rig,
// against its ground truth, at 1/8 resolution (128x96 projectors, a 512x512 camera); and what
// a calibrated table loses outside the node's render frustum on a rig with strong pose errors,
// before and after the frustum is re-fitted.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/camera_pose.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/wall.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/display/tile_projection.h"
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
                                             bool estimate, double offsetM, double rotationDeg,
                                             double intrinsicsError = -1.0) {
    const auto dir = writeRig(name, effects);
    calibration::CalibrateOptions opt;
    opt.wallFile = test::paperDomeFile();
    opt.rigFile = dir / "rig.toml";
    opt.outDir = dir / "out";
    opt.scaleDivisor = 8;
    opt.estimateCameraPose = estimate;
    opt.cameraGuessOffsetM = offsetM;
    opt.cameraGuessRotationDeg = rotationDeg;
    // Negative: the camera's intrinsics known.
    opt.estimateCameraIntrinsics = intrinsicsError >= 0.0;
    opt.cameraIntrinsicsGuessError = std::max(0.0, intrinsicsError);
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

// Exact correspondences of every 2nd camera pixel of the rig's truth.
std::vector<calibration::CameraObservation> exactObservations(const calibration::SimRig& rig,
                                                              int projectors, int step) {
    std::vector<calibration::CameraObservation> obs;
    const Intrinsics& ci = rig.camera.intrinsics();
    for (int v = 0; v < ci.height; v += step) {
        for (int u = 0; u < ci.width; u += step) {
            for (int j = 0; j < projectors; ++j) {
                if (auto px =
                        calibration::trueProjectorPixelOfCameraPixel(rig, j, glm::dvec2(u, v))) {
                    obs.push_back({j, glm::dvec2(u, v), *px, 1.0});
                }
            }
        }
    }
    return obs;
}

// The camera's lens unknown too: focal length 5 % off and no distortion in the guess (the
// simulator's camera has k1 ~ -0.067, k2 ~ 0.0022, a wide barrel lens). On exact
// correspondences the adjustment recovers f, k1, k2 and the pose.
TEST(CalibrateCameraPoseTest, BundleAdjustmentRecoversFocalLengthAndDistortion) {
    const WallConfig wall = test::domeWall();
    const auto dir = writeRig("intrinsics", kGeometric);
    auto rig = calibration::loadRig(dir / "rig.toml", wall);
    ASSERT_TRUE(rig) << rig.error().message;
    const auto obs = exactObservations(rig.value(), wall.nodeCount(), 2);
    calibration::CalibrateOptions co;
    co.estimateCameraIntrinsics = true;
    co.cameraIntrinsicsGuessError = 0.05;
    const ProjectorModel guess = calibration::simulatedCameraGuess(rig->camera, co);
    ASSERT_NEAR(guess.intrinsics().fx / rig->camera.intrinsics().fx, 1.05, 1e-12);
    ASSERT_EQ(guess.distortion().k1, 0.0);
    calibration::CameraPoseOptions po;
    po.fiducials = calibration::simulatedFiducials(rig->dome, rig->camera, 4, 0.0);
    po.fiducialSigmaPx = 0.0;
    po.estimateIntrinsics = true;
    auto est = calibration::estimateCameraPose(rig->dome, guess, rig->nominalProjectors, obs, po);
    ASSERT_TRUE(est) << est.error().message;
    const double fTrue = rig->camera.intrinsics().fx;
    const double fError = est->camera.intrinsics().fx / fTrue - 1.0;
    const double posMm =
        1e3 * glm::length(est->camera.pose().position - rig->camera.pose().position);
    const double rotDeg =
        calibration::rotationAngleDeg(est->camera.pose().rotation, rig->camera.pose().rotation);
    std::cout << "intrinsics: RMS " << est->initialRmsPx << " -> " << est->rmsPx << " px, f "
              << est->camera.intrinsics().fx << " vs " << fTrue << " (" << 100.0 * fError
              << " %), k1 " << est->camera.distortion().k1 << " vs " << rig->camera.distortion().k1
              << ", k2 " << est->camera.distortion().k2 << " vs " << rig->camera.distortion().k2
              << ", camera " << posMm << " mm, " << rotDeg << " deg off, " << est->iterations
              << " iterations\n";
    EXPECT_LT(est->rmsPx, 0.05);
    EXPECT_LT(std::abs(fError), 0.005);
    EXPECT_NEAR(est->camera.distortion().k1, rig->camera.distortion().k1,
                0.02 * std::abs(rig->camera.distortion().k1));
    EXPECT_LT(posMm, 2.0);
    EXPECT_LT(rotDeg, 0.05);
    // The principal point comes back where it was; the aspect stays the guess's.
    EXPECT_NEAR(est->camera.intrinsics().cx, rig->camera.intrinsics().cx, 0.1);
    EXPECT_NEAR(est->camera.intrinsics().cy, rig->camera.intrinsics().cy, 0.1);
    EXPECT_DOUBLE_EQ(est->camera.intrinsics().fy / est->camera.intrinsics().fx,
                     guess.intrinsics().fy / guess.intrinsics().fx);
}

// What the data say about the principal point (CameraPoseOptions::estimatePrincipalPoint): the
// guess's principal point moved by (3, -2) px, freed with f, k1, k2. On exact correspondences
// and on ones with a 0.1 px (uniform) decoder error added.
TEST(CalibrateCameraPoseTest, PrincipalPointFreedComesBackFromThreePixelsOff) {
    const WallConfig wall = test::domeWall();
    const auto dir = writeRig("principal-point", kGeometric);
    auto rig = calibration::loadRig(dir / "rig.toml", wall);
    ASSERT_TRUE(rig) << rig.error().message;
    auto obs = exactObservations(rig.value(), wall.nodeCount(), 2);
    calibration::CalibrateOptions co;
    co.estimateCameraIntrinsics = true;
    const ProjectorModel g = calibration::simulatedCameraGuess(rig->camera, co);
    Intrinsics in = g.intrinsics();
    in.cx += 3.0;
    in.cy -= 2.0;
    const ProjectorModel guess(in, g.distortion(), g.pose());
    calibration::CameraPoseOptions po;
    po.fiducials = calibration::simulatedFiducials(rig->dome, rig->camera, 4, 0.1);
    po.fiducialSigmaPx = 0.1;
    po.estimateIntrinsics = true;
    const Intrinsics& truth = rig->camera.intrinsics();
    for (const double noise : {0.0, 0.1}) {
        std::uint32_t state = 12345;
        auto uniform = [&] { // [-1, 1): a fixed stream, so the figure is reproducible
            state = state * 1664525u + 1013904223u;
            return 2.0 * (state >> 8) / double(1u << 24) - 1.0;
        };
        auto noisy = obs;
        for (auto& o : noisy) {
            o.projectorPixel += noise * glm::dvec2(uniform(), uniform());
        }
        auto est =
            calibration::estimateCameraPose(rig->dome, guess, rig->nominalProjectors, noisy, po);
        ASSERT_TRUE(est) << est.error().message;
        const Intrinsics& e = est->camera.intrinsics();
        const double ppError = std::hypot(e.cx - truth.cx, e.cy - truth.cy);
        const double posMm =
            1e3 * glm::length(est->camera.pose().position - rig->camera.pose().position);
        std::cout << "noise " << noise << " px: principal point (" << e.cx << ", " << e.cy
                  << ") vs (" << truth.cx << ", " << truth.cy << "), " << ppError << " px off; f "
                  << 100.0 * (e.fx / truth.fx - 1.0) << " %, camera " << posMm << " mm, RMS "
                  << est->rmsPx << " px\n";
        EXPECT_LT(ppError, 0.5);
        EXPECT_LT(std::abs(e.fx / truth.fx - 1.0), 0.005);
    }
}

// A focal length guess ten times too short: the lens the data give (the first lens fitted from
// the correspondences starts the adjustment, so even a guess 4 times too long converges) is
// not the lens the guess described, and the adjustment says so, naming the stage, instead of
// returning it.
TEST(CalibrateCameraPoseTest, GarbageIntrinsicsGuessIsReportedAsAFailure) {
    const WallConfig wall = test::domeWall();
    const auto dir = writeRig("garbage-intrinsics", kGeometric);
    auto rig = calibration::loadRig(dir / "rig.toml", wall);
    ASSERT_TRUE(rig) << rig.error().message;
    const auto obs = exactObservations(rig.value(), wall.nodeCount(), 4);
    calibration::CalibrateOptions co;
    co.estimateCameraIntrinsics = true;
    co.cameraIntrinsicsGuessError = -0.9;
    calibration::CameraPoseOptions po;
    po.fiducials = calibration::simulatedFiducials(rig->dome, rig->camera, 4, 0.1);
    po.estimateIntrinsics = true;
    auto est = calibration::estimateCameraPose(rig->dome,
                                               calibration::simulatedCameraGuess(rig->camera, co),
                                               rig->nominalProjectors, obs, po);
    ASSERT_FALSE(est) << "f " << est->camera.intrinsics().fx << " RMS " << est->rmsPx;
    EXPECT_NE(est.error().message.find("estimateCameraPose"), std::string::npos)
        << est.error().message;
    EXPECT_NE(est.error().message.find("focal length"), std::string::npos) << est.error().message;
    std::cout << est.error().message << "\n";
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

// The whole pose-and-intrinsics-unknown calibration: f 5 % off and no distortion in the guess.
TEST(CalibrateCameraPoseTest, IntrinsicsUnknownNoiseFreeRig) {
    auto report = run("intrinsics-clean", kGeometric, true, 0.05, 3.0, 0.05);
    ASSERT_TRUE(report) << report.error().message;
    ASSERT_TRUE(report->cameraIntrinsicsEstimated);
    EXPECT_NEAR(report->cameraGuessF / report->cameraTrueF, 1.05, 1e-9);
    EXPECT_LT(std::abs(report->cameraEstimatedF / report->cameraTrueF - 1.0), 0.005);
    EXPECT_LT(report->cameraPositionErrorMm, 3.0);
    EXPECT_LT(report->cameraRotationErrorDeg, 0.5);
    for (const auto& p : report->projectors) {
        EXPECT_LE(p.warpRmsPx, 0.15) << "projector " << p.id;
    }
    std::ifstream in(report->wallFile.parent_path() / "report.txt");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("camera intrinsics estimated"), std::string::npos) << text;
}

TEST(CalibrateCameraPoseTest, IntrinsicsUnknownNoisyRig) {
    auto report = run("intrinsics-noisy", std::string(kGeometric) + kNoisy, true, 0.05, 3.0, 0.05);
    ASSERT_TRUE(report) << report.error().message;
    EXPECT_LT(std::abs(report->cameraEstimatedF / report->cameraTrueF - 1.0), 0.005);
    EXPECT_LT(report->cameraPositionErrorMm, 5.0);
    EXPECT_LT(report->cameraRotationErrorDeg, 0.5);
    for (const auto& p : report->projectors) {
        EXPECT_LE(p.warpRmsPx, 0.3) << "projector " << p.id;
    }
    EXPECT_LE(report->misregistrationRmsPx, 0.3);
}

// Pose errors of 1 degree and 2 cm: the true projectors throw light up to 2.8 % of their pixels
// past the nominal render frustum's margin. The calibration re-fits each node's frustum to what
// its projector lights and stores it with the table: after it, at most 0.1 % of any
// projector's lit pixels stay black, and the calibrated wall's node (TileProjection) renders
// with that frustum and shows the table as measured.
TEST(CalibrateCameraPoseTest, StrongPoseErrorsLoseNoLitPixelsAfterTheFrustumRefit) {
    auto report = run("strong",
                      "[effects.pose_error]\nrotation_deg = 1.0\ntranslation_m = 0.02\n"
                      "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n",
                      true, 0.05, 3.0);
    ASSERT_TRUE(report) << report.error().message;
    long lit = 0, lost = 0, nominalLost = 0;
    for (const auto& p : report->projectors) {
        EXPECT_GT(p.litPixels, 128 * 96 / 2) << "projector " << p.id;
        EXPECT_LE(p.lostPixels, calibration::kLostFractionWarning * p.litPixels)
            << "projector " << p.id;
        lit += p.litPixels;
        lost += p.lostPixels;
        nominalLost += p.nominalLostPixels;
    }
    std::cout << "lit-but-black: nominal frustum " << nominalLost << ", re-fitted " << lost
              << " of " << lit << "\n";
    // The rig does push light past the nominal frustum: the re-fit has something to do.
    EXPECT_GT(nominalLost, calibration::kLostFractionWarning * lit);
    EXPECT_LT(report->viewErrorCalibratedDn, report->viewErrorNominalDn);
    std::ifstream in(report->wallFile.parent_path() / "report.txt");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("none above"), std::string::npos) << text;
    EXPECT_NE(text.find("nominal frustum -> re-fitted"), std::string::npos) << text;

    // The round trip: calibrated-wall.toml stores each frustum, the node takes table and
    // frustum from it, and the two together are the measurement.
    auto calibrated = loadWallConfig(report->wallFile);
    ASSERT_TRUE(calibrated) << calibrated.error().message;
    const WallConfig node = calibrated->scaledDown(8);
    auto rig =
        calibration::loadRig(report->wallFile.parent_path().parent_path() / "rig.toml", node);
    ASSERT_TRUE(rig) << rig.error().message;
    for (int id = 0; id < node.nodeCount(); ++id) {
        const ProjectorConfig& pc = node.projectors.at(static_cast<size_t>(id));
        ASSERT_TRUE(pc.renderFrustum.has_value()) << "projector " << id;
        auto projection = display::TileProjection::create(node, id, report->wallFile.parent_path());
        ASSERT_TRUE(projection) << projection.error().message;
        EXPECT_NE(projection->description().find("render frustum re-fitted"), std::string::npos)
            << projection->description();
        CameraPose atEye;
        atEye.position = node.eye;
        const Frustum f = projection->frustum(atEye);
        EXPECT_NEAR(f.left / f.nearPlane, pc.renderFrustum->left, 1e-12) << "projector " << id;
        EXPECT_NEAR(f.top / f.nearPlane, pc.renderFrustum->top, 1e-12) << "projector " << id;
        auto rigFrustum = display::tileRigFrustum(node, id);
        ASSERT_TRUE(rigFrustum) << rigFrustum.error().message;
        calibration::ProjectorReport r;
        ASSERT_TRUE(calibration::compareWithTruth(node, rig.value(), id, *projection->warp(),
                                                  *rigFrustum, r));
        const auto& measured = report->projectors.at(static_cast<size_t>(id));
        // Resampled to the native 1024x768 and back: a little interpolation error on top.
        EXPECT_LE(r.warpRmsPx, measured.warpRmsPx + 0.05) << "projector " << id;
        EXPECT_GE(r.comparedPixels, measured.comparedPixels - measured.comparedPixels / 100)
            << "projector " << id;
    }
}
