// speculum-calibrate's node paths as a user runs them: the executable is the master side, six
// speculum-node processes (headless, a 1/8-scale paper dome) join it on an ephemeral port, and
//   a. --through-nodes --rig: the nodes show the patterns, the rig's simulated camera sees what
//      they report they showed; the executable's own report against the rig's truth,
//   b. --camera <PNG sequence> --camera-model: the captures the rig's camera would take of the
//      nodes' patterns, pre-rendered by the simulator; the tables checked here against the
//      rig's truth,
//   c. no node ever comes: exit 2 naming them; a bad rig: exit 1 before any waiting.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/wall.h"
#include "calibrate_exe.h"
#include "photometry_capture.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>

using namespace speculum;
using namespace std::chrono_literals;

namespace {

// Noise-free geometric rig: pose error and lens distortion only, so nothing but the decoder and
// the fit limits the accuracy (the noise-free targets apply). A 512^2 camera keeps a case well
// under 40 s on two cores.
const char* kRig = "[rig]\nseed = 11\n[camera]\nwidth = 512\nheight = 512\nfov_deg = 150.0\n"
                   "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                   "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n";
constexpr int kScale = 8;
// The nominal projector models are 1.1-2.3 px off this rig's truth; the calibrated tables must
// be within the noise-free target, CalibrateTest's for the same kind of rig.
constexpr double kMaxWarpRmsPx = 0.1;

struct TestWall {
    std::filesystem::path dir;
    std::filesystem::path wallFile; // the full-size paper dome with this test's secret
    std::filesystem::path rigFile;
    WallConfig scaled; // as the nodes get it (--scale 8)
};

TestWall makeSetup(const std::string& name, int joinTimeoutMs) {
    WallConfig wall = test::domeWall({.scaleDivisor = 1, .fromShippedFile = true});
    wall.cluster.joinTimeoutMs = joinTimeoutMs;
    wall.cluster.frameTimeoutMs = 30000;
    const test::ClusterFolder folder = test::writeClusterFolder(name, wall);
    TestWall s;
    s.dir = folder.dir;
    s.wallFile = folder.wallFile;
    std::filesystem::remove_all(s.dir / "out");
    s.rigFile = s.dir / "rig.toml";
    std::ofstream(s.rigFile) << kRig;
    s.scaled = wall.scaledDown(kScale);
    return s;
}

using RunResult = test::CalibrateRun;

RunResult runWithNodes(const TestWall& s, std::vector<std::string> args, int nodes) {
    return test::runCalibrateWithNodes(s.dir, s.wallFile, std::move(args), nodes);
}

// speculum-calibrate --through-nodes on this test's wall with `rigFile`, writing into dir/out.
RunResult runThroughNodes(const TestWall& s, const std::filesystem::path& rigFile, int nodes) {
    return runWithNodes(s,
                        {"--wall", s.wallFile.string(), "--through-nodes", "--rig",
                         rigFile.string(), "--out", (s.dir / "out").string(), "--scale",
                         std::to_string(kScale)},
                        nodes);
}

calibration::SimRig loadTestRig(const TestWall& s) {
    auto rig = calibration::loadRig(s.rigFile, s.scaled);
    SPECULUM_CHECK(rig.ok()) << rig.error().message;
    return rig.value();
}

// Every table the executable wrote, against the rig's truth; the calibrated wall loads and
// names them.
void expectTablesMatchTruth(const TestWall& s, const calibration::SimRig& rig,
                            const std::string& path) {
    const auto out = s.dir / "out";
    auto calibrated = loadWallConfig(out / "calibrated-wall.toml");
    ASSERT_TRUE(calibrated) << calibrated.error().message;
    ASSERT_EQ(calibrated->nodeCount(), 6);
    // The projectors' native size (portable results), the tables resampled to it.
    EXPECT_EQ(calibrated->tileWidth, 1024);
    std::cout << path << ": projector | warp RMS / max px | nominal RMS px | compared px\n";
    for (int id = 0; id < 6; ++id) {
        const auto& pc = calibrated->projectors.at(static_cast<size_t>(id));
        EXPECT_EQ(pc.calibration, "node" + std::to_string(id) + ".pfm");
        // As a node of this 1/8-scale run reads it: resampled back to 128x96.
        auto table = display::readPfmForProjector(calibrated->resolve(pc.calibration),
                                                  display::RowOrder::BottomUp, 128, 96);
        ASSERT_TRUE(table) << table.error().message;
        ASSERT_EQ(table->width, 128);
        ASSERT_EQ(table->height, 96);
        // The table is expressed in the render frustum the calibrated wall stores.
        ASSERT_TRUE(pc.renderFrustum.has_value()) << path << ", projector " << id;
        auto frustum = display::tileRigFrustum(calibrated->scaledDown(8), id);
        ASSERT_TRUE(frustum) << frustum.error().message;
        calibration::ProjectorReport r;
        ASSERT_TRUE(calibration::compareWithTruth(s.scaled, rig, id, table.value(), *frustum, r));
        std::cout << path << ": " << id << " | " << r.warpRmsPx << " / " << r.warpMaxPx << " | "
                  << r.nominalRmsPx << " | " << r.comparedPixels << "\n";
        EXPECT_LE(r.warpRmsPx, kMaxWarpRmsPx) << path << ", projector " << id;
        // Half a projector pixel: the worst pixel of a noise-free decode (CalibrateTest).
        EXPECT_LE(r.warpMaxPx, 0.5) << path << ", projector " << id;
        // The comparison covers most of the projector (its image mostly on the dome).
        EXPECT_GT(r.comparedPixels, 128 * 96 / 2) << path << ", projector " << id;
        // The rig really is off nominal (0.95-1.7 px RMS at this seed), so a table that merely
        // reproduced the nominal warp would fail above.
        EXPECT_GT(r.nominalRmsPx, 0.5) << path << ", projector " << id;
    }
}

// speculum-calibrate with six nodes, its camera the captured sequence caps/cap_%04d.png taken
// by `camera` (written as the run's camera.toml).
RunResult runFromSequence(const TestWall& s, const ProjectorModel& camera,
                          const std::filesystem::path& caps,
                          const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args =
        test::sequenceCameraArgs(s.dir, s.wallFile, camera, caps, kScale);
    args.insert(args.end(), extra.begin(), extra.end());
    return runWithNodes(s, args, 6);
}

} // namespace

// --through-nodes with --camera-pose estimate: the nodes show the patterns, the simulated camera
// captures them, and its pose comes from the bundle adjustment (from the simulator path's guess,
// 5 cm and 3 degrees off) instead of the rig file.
TEST(ClusterCalibrateExeGLTest, ThroughNodesWithAnEstimatedCameraPose) {
    const TestWall s = makeSetup("ClusterCalibrateExeGLTest-through-pose", 60000);
    const RunResult run = runWithNodes(
        s,
        {"--wall", s.wallFile.string(), "--through-nodes", "--rig", s.rigFile.string(), "--out",
         (s.dir / "out").string(), "--scale", std::to_string(kScale), "--camera-pose", "estimate",
         // The geometry is what this test is about; the photometry through the nodes has its
         // own test (ClusterPhotometryExeGLTest) and runThroughNodes keeps it on.
         "--no-photometric"},
        6);
    std::cout << "--through-nodes --camera-pose estimate: exit " << run.rc << " after "
              << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("estimating the camera pose"), std::string::npos) << run.log;
    const std::string report = test::slurp(s.dir / "out" / "report.txt");
    std::cout << report;
    const size_t at = report.find("vs the rig's camera ");
    ASSERT_NE(at, std::string::npos) << report;
    // "vs the rig's camera 0.46 mm, 0.010 deg (guess 50.0 mm, 3.0 deg)"
    std::istringstream pose(report.substr(at + 20));
    double mm = 0.0, deg = 0.0;
    std::string unit;
    pose >> mm >> unit >> deg;
    std::cout << "camera pose recovered to " << mm << " mm, " << deg << " deg\n";
    EXPECT_LT(mm, 2.0) << report;
    EXPECT_LT(deg, 0.5) << report;
    expectTablesMatchTruth(s, loadTestRig(s), "through nodes, pose estimated");
}

// The same with --camera-intrinsics estimate: the camera's focal length (guess 5 % off) and
// distortion (guess none) come from the adjustment too.
TEST(ClusterCalibrateExeGLTest, ThroughNodesWithEstimatedCameraIntrinsics) {
    const TestWall s = makeSetup("ClusterCalibrateExeGLTest-through-intrinsics", 60000);
    const RunResult run = runWithNodes(
        s,
        {"--wall", s.wallFile.string(), "--through-nodes", "--rig", s.rigFile.string(), "--out",
         (s.dir / "out").string(), "--scale", std::to_string(kScale), "--camera-pose", "estimate",
         "--camera-intrinsics", "estimate", "--no-photometric"},
        6);
    ASSERT_EQ(run.rc, 0) << run.log;
    const std::string report = test::slurp(s.dir / "out" / "report.txt");
    std::cout << report;
    // "camera intrinsics estimated: f 136.647 px vs the rig's 136.577 (0.051 %; guess ..."
    const size_t at = report.find("camera intrinsics estimated: f ");
    ASSERT_NE(at, std::string::npos) << report;
    const size_t open = report.find('(', at);
    ASSERT_NE(open, std::string::npos) << report;
    const double percent = std::stod(report.substr(open + 1));
    std::cout << "focal length recovered to " << percent << " %\n";
    EXPECT_LT(std::abs(percent), 0.5) << report;
    expectTablesMatchTruth(s, loadTestRig(s), "through nodes, pose and intrinsics estimated");
}

TEST(ClusterCalibrateExeGLTest, ThroughNodesWithTheSimulatedCamera) {
    const TestWall s = makeSetup("ClusterCalibrateExeGLTest-through", 60000);
    const RunResult run = runThroughNodes(s, s.rigFile, 6);
    std::cout << "--through-nodes: exit " << run.rc << " after " << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("all nodes joined"), std::string::npos) << run.log;
    for (int id = 0; id < 6; ++id) {
        EXPECT_TRUE(
            std::filesystem::exists(s.dir / "out" / ("node" + std::to_string(id) + ".pfm")));
        const std::string nodeLog = test::slurp(test::nodeLog(s.dir, id));
        EXPECT_NE(nodeLog.find("warp bypassed"), std::string::npos) << nodeLog;
    }
    // The executable's own report (stdout and report.txt): one row per projector whose
    // calibrated warp RMS is within the target.
    const std::string report = test::slurp(s.dir / "out" / "report.txt");
    std::cout << report;
    int rows = 0;
    std::istringstream lines(report);
    for (std::string line; std::getline(lines, line);) {
        std::vector<std::string> cells;
        std::istringstream cellStream(line);
        for (std::string c; std::getline(cellStream, c, '|');) {
            cells.push_back(c);
        }
        // id | correspondences | fit | calibrated | nominal | compared | extrapolated
        // (The photometry's lines below the table may hold seven '|'-cells too: "|error|".)
        if (cells.size() != 7 || cells[0].find_first_not_of(" 0123456789") != std::string::npos) {
            continue;
        }
        const double rms = std::stod(cells[3].substr(0, cells[3].find('/')));
        EXPECT_LE(rms, kMaxWarpRmsPx) << line;
        ++rows;
    }
    EXPECT_EQ(rows, 6) << report;
    EXPECT_NE(run.log.find("misregistration"), std::string::npos) << run.log;
    expectTablesMatchTruth(s, loadTestRig(s), "through-nodes");
}

// --no-photometric through the nodes on a rig whose camera has an sRGB-like response: the
// camera's response is still measured (flats on the nodes) and the captures linearised, else the
// decoder finds no correspondence (a held-out rig's failure). A 256^2 camera keeps it short.
TEST(ClusterCalibrateExeGLTest, ThroughNodesLinearisesANonLinearCameraWithoutPhotometry) {
    TestWall s = makeSetup("ClusterCalibrateExeGLTest-response", 60000);
    std::ofstream(s.rigFile) << "[rig]\nseed = 11\n[camera]\nwidth = 256\nheight = 256\n"
                                "fov_deg = 150.0\n[effects.pose_error]\nrotation_deg = 0.5\n"
                                "translation_m = 0.01\n[effects.lens_distortion]\nk1 = -0.05\n"
                                "k2 = 0.01\n[effects.camera_response]\ngamma = 2.0\n";
    const RunResult run = runWithNodes(s,
                                       {"--wall", s.wallFile.string(), "--through-nodes", "--rig",
                                        s.rigFile.string(), "--out", (s.dir / "out").string(),
                                        "--scale", std::to_string(kScale), "--no-photometric"},
                                       6);
    std::cout << "--through-nodes --no-photometric: exit " << run.rc << " after " << run.seconds
              << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("camera response (two exposures"), std::string::npos) << run.log;
    EXPECT_FALSE(std::filesystem::exists(s.dir / "out" / "node0-colour.toml"));
    expectTablesMatchTruth(s, loadTestRig(s), "through-nodes, camera response 2.0");
}

TEST(ClusterCalibrateExeGLTest, RealCameraPathFromAPngSequence) {
    const TestWall s = makeSetup("ClusterCalibrateExeGLTest-camera", 60000);
    const calibration::SimRig rig = loadTestRig(s);
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    const auto caps = s.dir / "caps";
    std::filesystem::remove_all(caps);
    std::filesystem::create_directories(caps);
    const int frame = test::writeStructuredLightSequence(s.scaled, rig, mapping, caps);
    ASSERT_FALSE(testing::Test::HasFatalFailure());
    const RunResult run = runFromSequence(s, rig.camera, caps);
    std::cout << "--camera (PNG sequence of " << frame << " frames): exit " << run.rc << " after "
              << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("image sequence"), std::string::npos) << run.log;
    expectTablesMatchTruth(s, rig, "camera");
}

// --camera with photometry: the sequence a colour camera would take of the photometric rig
// (camera response flats, the structured light, the photometry's flats; 16-bit colour PNGs for
// the flats) with its exposures.txt, pre-rendered by the simulator; the executable shows every
// pattern and flat on the nodes, reads the files in order, checks each against the manifest and
// writes the colour correction beside the tables. The camera has its own vignetting, which
// the executable divides out with the flat field fitted to a diffuser shot (--camera-flat-field);
// the reference calibration in process uses the rig's true fall-off.
TEST(ClusterCalibrateExeGLTest, RealCameraPhotometryFromAnImageSequence) {
    const TestWall s = makeSetup("ClusterCalibrateExeGLTest-camera-photometry", 60000);
    const auto rigFile = s.dir / "photometric-rig.toml";
    std::ofstream(rigFile) << test::photometricRigToml(256);
    auto loaded = calibration::loadRig(rigFile, s.scaled);
    ASSERT_TRUE(loaded) << loaded.error().message;
    const calibration::SimRig& rig = loaded.value();
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    const auto caps = s.dir / "caps";
    std::filesystem::remove_all(caps);
    std::filesystem::create_directories(caps);
    std::vector<calibration::CaptureRecord> records;
    auto name = [&] {
        char n[32];
        std::snprintf(n, sizeof n, "cap_%04zu.png", records.size());
        return caps / n;
    };
    calibration::SimulatedPhotometricRig flats(rig, mapping);
    test::RecordingPhotometricRig recording(
        flats, [&](const ImageRGBF& frame, double exposure) -> Status {
            SPECULUM_TRY(calibration::writeColourCapture(frame, name()));
            records.push_back({exposure, true});
            return {};
        });
    // 1. the camera response, as the executable measures it first.
    auto gamma = calibration::measureCameraResponse(recording, 6);
    ASSERT_TRUE(gamma) << gamma.error().message;
    // 2. the structured light at the executable's level, 8-bit grey as the camera gives it.
    test::captureStructuredLight(s.scaled, rig, mapping, true, [&](const GreyImage& capture) {
        ASSERT_TRUE(calibration::writeCaptureSequence({capture}, caps / "one_%04d.png"));
        std::filesystem::rename(caps / "one_0000.png", name());
        records.push_back({1.0, false});
    });
    ASSERT_FALSE(testing::Test::HasFatalFailure());
    // 3. the photometry's flats (their order and exposures depend on what the camera sees, not
    // on the fitted models: the rig's true ones record the same sequence).
    calibration::PhotometricOptions po;
    po.cameraGamma = *gamma;
    po.cameraFlatField = mapping.vignetting;
    auto reference = calibration::calibratePhotometry(rig.trueProjectors, rig.dome, rig.camera,
                                                      mapping.domePoints, recording, po);
    ASSERT_TRUE(reference) << reference.error().message;
    ASSERT_TRUE(
        calibration::writeCaptureManifest(records, caps / calibration::kCaptureManifestName));
    const auto flatShot = s.dir / "flat-field.png";
    ASSERT_TRUE(test::writeFlatFieldShot(rig, mapping, 0.6, 4, flatShot));
    const RunResult run =
        runFromSequence(s, rig.camera, caps, {"--camera-flat-field", flatShot.string()});
    std::cout << "--camera with photometry (" << records.size() << " files): exit " << run.rc
              << " after " << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("photometry: flats through the nodes"), std::string::npos) << run.log;
    EXPECT_NE(run.log.find("camera flat field '"), std::string::npos) << run.log;
    std::vector<display::ColourCorrection> corrections;
    const WallConfig native = test::domeWall({.scaleDivisor = 1, .fromShippedFile = true});
    for (int id = 0; id < 6; ++id) {
        auto cc = display::readColourCorrection(
            display::colourFileFor(s.dir / "out" / ("node" + std::to_string(id) + ".pfm")),
            native.tileWidth, native.tileHeight);
        ASSERT_TRUE(cc) << cc.error().message;
        corrections.push_back(
            display::resampleColourCorrection(cc.value(), s.scaled.tileWidth, s.scaled.tileHeight));
    }
    const calibration::SeamStats got = calibration::measureSeams(rig, mapping, corrections, 0.5);
    const calibration::SeamStats want =
        calibration::measureSeams(rig, mapping, reference->corrections, 0.5);
    std::cout << "real-camera path: " << got.describe() << "\nreference:        " << want.describe()
              << "\n";
    // The executable blends with its fitted models, the reference with the rig's true ones
    // (misregistration ~0.01 px): measured (256^2 camera, 1/8 scale) p99 0.79 % vs 0.80 %, max
    // 3.24 % vs 2.80 %, black difference 0.40 % vs 0.52 %. Asserted: the targets (p99 1 %,
    // black 2 %) and p99 within 0.25 % of the reference.
    EXPECT_LT(got.p99Step, 0.01);
    EXPECT_LT(got.blackDifference, 0.02);
    EXPECT_NEAR(got.p99Step, want.p99Step, 0.0025);
}

TEST(ClusterCalibrateExeGLTest, NodesThatNeverComeExitTwoNamingThem) {
    const TestWall s = makeSetup("ClusterCalibrateExeGLTest-nojoin", 1500);
    const RunResult run = runThroughNodes(s, s.rigFile, 0);
    EXPECT_EQ(run.rc, 2) << run.log;
    EXPECT_NE(run.log.find("Cluster::join: timed out after 1500 ms"), std::string::npos) << run.log;
    EXPECT_NE(run.log.find("never connected: 0, 1, 2, 3, 4, 5"), std::string::npos) << run.log;
    EXPECT_FALSE(std::filesystem::exists(s.dir / "out" / "calibrated-wall.toml"));

    // A rig that does not exist is bad input: exit 1 at once, naming the file, no waiting.
    const RunResult bad = runThroughNodes(s, s.dir / "missing-rig.toml", 0);
    EXPECT_EQ(bad.rc, 1) << bad.log;
    EXPECT_NE(bad.log.find("calibrateThroughNodes"), std::string::npos) << bad.log;
    EXPECT_NE(bad.log.find("missing-rig.toml"), std::string::npos) << bad.log;
    // Checked before listening: the run never reached "waiting for N nodes". (Not a time
    // bound: process start-up alone took 1.7 s on a loaded 2-core machine.)
    EXPECT_EQ(bad.log.find("waiting for"), std::string::npos)
        << "waited for nodes before checking the rig:\n"
        << bad.log;
}
