// speculum-calibrate on the planar paper wall (deploy/config/paper-wall.toml) through the real
// nodes, as a user runs it: the executable is the master side, six speculum-node processes
// (headless, 1/8 scale) join it on an ephemeral port, and
//   a. --through-nodes --rig: the nodes show the patterns, the rig's simulated camera sees what
//      they report they showed; checked against the rig's truth and against the simulator path
//      (no nodes) on the same rig,
//   b. --camera <PNG sequence> --camera-model: the captures the rig's camera would take of the
//      nodes' patterns, pre-rendered by the simulator, the camera model as camera.toml,
//   c. --camera-pose estimate on the planar wall: camera.toml's pose 5 cm / 3 degrees off, the
//      pose from four --fiducial wall points; too few fiducials, or the dome-only
//      --camera-intrinsics estimate, refused (exit 1 naming it) before any node is waited for.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/frustum.h"
#include "speculum/common/wall.h"
#include "calibrate_exe.h"
#include "photometry_capture.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>

using namespace speculum;

namespace {

// Noise-free planar rig: pose error and lens distortion only, so nothing but the decoder and
// the fit limits the accuracy (the planar target applies). A 512^2 camera sees the
// 1/8-scale wall's pixels at ~1.3 camera px each.
const char* kRig = "[rig]\nseed = 11\n[camera]\nwidth = 512\nheight = 512\nfov_deg = 64.0\n"
                   "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                   "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n";
constexpr int kScale = 8;
// The target for a planar wall, noise-free: warp RMS <= 0.1 px.
constexpr double kMaxWarpRmsPx = 0.1;
// The node path and the simulator path see the same rig; they differ only in the patterns'
// 8-bit rounding on the nodes (round(0.8 v) vs 0.8 v), which moves the decoded phase by a few
// thousandths of a pixel. Measured here: max 0.035 px, RMS 0.00034 px over the 72,820 pixels
// both light; bounded at 0.05 px (a tenth of the decoder's worst pixel, half the target).
constexpr double kMaxPathDifferencePx = 0.05;

struct PlanarSetup {
    std::filesystem::path dir;
    std::filesystem::path wallFile; // the shipped paper wall with this test's secret
    std::filesystem::path rigFile;
    WallConfig native; // as loaded
    WallConfig scaled; // as the nodes get it (--scale 8)
};

PlanarSetup makeSetup(const std::string& name) {
    auto wall = loadWallConfig(test::sourceDir() / "deploy/config/paper-wall.toml");
    SPECULUM_CHECK(wall.ok()) << wall.error().message;
    wall->cluster.joinTimeoutMs = 60000;
    wall->cluster.frameTimeoutMs = 30000;
    const test::ClusterFolder folder = test::writeClusterFolder(name, wall.value());
    PlanarSetup s;
    s.dir = folder.dir;
    s.wallFile = folder.wallFile;
    std::filesystem::remove_all(s.dir / "out");
    s.rigFile = s.dir / "rig.toml";
    std::ofstream(s.rigFile) << kRig;
    s.native = wall.value();
    s.scaled = wall->scaledDown(kScale);
    return s;
}

calibration::SimRig loadTestRig(const PlanarSetup& s) {
    auto rig = calibration::loadRig(s.rigFile, s.scaled);
    SPECULUM_CHECK(rig.ok()) << rig.error().message;
    return rig.value();
}

// Projector `id`'s table of the calibrated wall in `out`, as a node of this 1/8-scale run reads
// it, and the render frustum the wall stores for it.
struct LoadedTable {
    display::WarpLut table;
    Frustum frustum;
};

LoadedTable loadTable(const std::filesystem::path& out, int id) {
    auto calibrated = loadWallConfig(out / "calibrated-wall.toml");
    SPECULUM_CHECK(calibrated.ok()) << calibrated.error().message;
    const auto& pc = calibrated->projectors.at(static_cast<size_t>(id));
    auto table = display::readPfmForProjector(calibrated->resolve(pc.calibration),
                                              display::RowOrder::BottomUp, 128, 96);
    SPECULUM_CHECK(table.ok()) << table.error().message;
    auto frustum = display::tileRigFrustum(calibrated->scaledDown(kScale), id);
    SPECULUM_CHECK(frustum.ok()) << frustum.error().message;
    return {table.value(), frustum.value()};
}

// The calibrated wall in `out` (default dir/out) loads as a planar wall at the projectors'
// native size, names a table and a render frustum per projector, and every table, as a node
// reads it, is within the target against the rig's truth. Returns the worst warp RMS.
double expectTablesMatchTruth(const PlanarSetup& s, const calibration::SimRig& rig,
                              const std::string& path, std::filesystem::path out = {}) {
    if (out.empty()) {
        out = s.dir / "out";
    }
    auto calibrated = loadWallConfig(out / "calibrated-wall.toml");
    EXPECT_TRUE(calibrated) << calibrated.error().message;
    if (!calibrated) {
        return 1e9;
    }
    EXPECT_EQ(calibrated->screenType, ScreenType::Planar);
    EXPECT_EQ(calibrated->nodeCount(), 6);
    EXPECT_EQ(calibrated->tileWidth, 1024); // portable: the native size, whatever --scale
    double worst = 0.0;
    std::cout << path << ": projector | warp RMS / max px | nominal RMS px | compared px\n";
    for (int id = 0; id < 6; ++id) {
        const auto& pc = calibrated->projectors.at(static_cast<size_t>(id));
        EXPECT_EQ(pc.calibration, "node" + std::to_string(id) + ".pfm");
        EXPECT_TRUE(pc.renderFrustum.has_value()) << path << ", projector " << id;
        const LoadedTable t = loadTable(out, id);
        calibration::ProjectorReport r;
        EXPECT_TRUE(calibration::compareWithTruth(s.scaled, rig, id, t.table, t.frustum, r));
        std::cout << path << ": " << id << " | " << r.warpRmsPx << " / " << r.warpMaxPx << " | "
                  << r.nominalRmsPx << " | " << r.comparedPixels << "\n";
        worst = std::max(worst, r.warpRmsPx);
        EXPECT_LE(r.warpRmsPx, kMaxWarpRmsPx) << path << ", projector " << id;
        // Half a projector pixel: the worst pixel of a noise-free decode (CalibrateTest).
        EXPECT_LE(r.warpMaxPx, 0.5) << path << ", projector " << id;
        EXPECT_GT(r.comparedPixels, 128 * 96 / 2) << path << ", projector " << id;
        // The rig really is off nominal, so a table that merely reproduced the identity would
        // fail above.
        EXPECT_GT(r.nominalRmsPx, 0.5) << path << ", projector " << id;
    }
    return worst;
}

std::vector<std::string> throughNodesArgs(const PlanarSetup& s) {
    return {"--wall",
            s.wallFile.string(),
            "--through-nodes",
            "--rig",
            s.rigFile.string(),
            "--out",
            (s.dir / "out").string(),
            "--scale",
            std::to_string(kScale),
            "--no-photometric"};
}

} // namespace

TEST(ClusterCalibratePlanarExeGLTest, ThroughNodesMatchesTheTruthAndTheSimulatorPath) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-through");
    const test::CalibrateRun run =
        test::runCalibrateWithNodes(s.dir, s.wallFile, throughNodesArgs(s), 6);
    std::cout << "planar --through-nodes: exit " << run.rc << " after " << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("all nodes joined"), std::string::npos) << run.log;
    std::cout << test::slurp(s.dir / "out" / "report.txt");
    const calibration::SimRig rig = loadTestRig(s);
    const double nodeWorst = expectTablesMatchTruth(s, rig, "planar through-nodes");

    // The simulator path on the same rig, in this process: the same tables within the
    // patterns' rounding.
    calibration::CalibrateOptions sim;
    sim.wallFile = s.wallFile;
    sim.rigFile = s.rigFile;
    sim.outDir = s.dir / "sim";
    sim.scaleDivisor = kScale;
    sim.writeViews = false;
    auto simReport = calibration::calibrateSimulatedRig(sim);
    ASSERT_TRUE(simReport) << simReport.error().message;
    const double simWorst = expectTablesMatchTruth(s, rig, "planar simulator", sim.outDir);
    double maxDiff = 0.0, sumSq = 0.0;
    long n = 0, litOnOne = 0;
    for (int id = 0; id < 6; ++id) {
        const LoadedTable a = loadTable(s.dir / "out", id);
        const LoadedTable b = loadTable(sim.outDir, id);
        // Both in the tile's nominal frustum (light beyond it kept), in its pixels.
        auto nominal = display::nominalTileRigFrustum(s.scaled, id);
        ASSERT_TRUE(nominal) << nominal.error().message;
        const Frustum& tile = *nominal;
        const display::WarpLut ta =
            display::warpInFrustum(a.table, a.frustum, tile, display::FrustumEdge::Keep);
        const display::WarpLut tb =
            display::warpInFrustum(b.table, b.frustum, tile, display::FrustumEdge::Keep);
        for (int y = 0; y < ta.height; ++y) {
            for (int x = 0; x < ta.width; ++x) {
                const float* p = ta.at(x, y);
                const float* q = tb.at(x, y);
                litOnOne += (p[2] > 0.0f) != (q[2] > 0.0f);
                if (!(p[2] > 0.0f && q[2] > 0.0f)) {
                    continue;
                }
                const double dx = (double(p[0]) - q[0]) * ta.width;
                const double dy = (double(p[1]) - q[1]) * ta.height;
                const double e = std::sqrt(dx * dx + dy * dy);
                maxDiff = std::max(maxDiff, e);
                sumSq += e * e;
                ++n;
            }
        }
    }
    ASSERT_GT(n, 0);
    std::cout << "planar: worst warp RMS vs truth, through the nodes " << nodeWorst
              << " px, simulator path " << simWorst << " px; node vs simulator tables max "
              << maxDiff << " px, RMS " << std::sqrt(sumSq / double(n)) << " px over " << n
              << " pixels, " << litOnOne << " lit on one path only\n";
    EXPECT_LE(maxDiff, kMaxPathDifferencePx);
    // Pixels whose light grazes the screen's edge may decode on one path only: measured 1 of
    // 72,820; bounded at a row of a tile.
    EXPECT_LE(litOnOne, 128);
    // Both paths within the target and within the rounding of each other.
    EXPECT_NEAR(nodeWorst, simWorst, kMaxPathDifferencePx);
}

// The rig camera's captures of the nodes' structured light as dir/caps/cap_%04d.png, then
// speculum-calibrate --camera on them with `camera` as the run's camera.toml and six nodes.
test::CalibrateRun runFromSequence(const PlanarSetup& s, const calibration::SimRig& rig,
                                   const ProjectorModel& camera,
                                   const std::vector<std::string>& extraArgs = {}) {
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    const auto caps = s.dir / "caps";
    std::filesystem::remove_all(caps);
    std::filesystem::create_directories(caps);
    const int frames = test::writeStructuredLightSequence(s.scaled, rig, mapping, caps);
    if (testing::Test::HasFatalFailure()) {
        return {};
    }
    std::vector<std::string> args =
        test::sequenceCameraArgs(s.dir, s.wallFile, camera, caps, kScale);
    args.insert(args.end(), extraArgs.begin(), extraArgs.end());
    const test::CalibrateRun run = test::runCalibrateWithNodes(s.dir, s.wallFile, args, 6);
    std::cout << "planar --camera (PNG sequence of " << frames << " frames): exit " << run.rc
              << " after " << run.seconds << " s\n";
    return run;
}

// The photometric planar rig through the nodes: the camera response and the flats shown by the
// nodes, the colour corrections written beside the tables meet the targets on the
// simulated wall. (The simulator path on this rig, measured by hand with the same 256^2 camera:
// gamma 0.0099, primaries 0.0007, seam p99 0.67 %, black 0.56 %; through the nodes here 0.0057,
// 0.0007, 0.63 %, 0.24 %; README has the 1024^2 pair.) 28 s alone, 48 s inside the full
// suite (the dome's ClusterPhotometryExeGLTest: 42 s); a smaller camera does not shorten it.
TEST(ClusterCalibratePlanarExeGLTest, PhotometryThroughTheNodes) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-photometry");
    const auto rigFile = s.dir / "photometric-rig.toml";
    std::ofstream(rigFile) << test::photometricRigToml(256, true,
                                                       "sim-rig-planar-photometric.toml");
    const test::CalibrateRun run = test::runCalibrateWithNodes(
        s.dir, s.wallFile,
        {"--wall", s.wallFile.string(), "--through-nodes", "--rig", rigFile.string(), "--out",
         (s.dir / "out").string(), "--scale", std::to_string(kScale)},
        6);
    std::cout << "planar --through-nodes with photometry: exit " << run.rc << " after "
              << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("photometry: flats through the nodes"), std::string::npos) << run.log;
    auto rig = calibration::loadRig(rigFile, s.scaled);
    ASSERT_TRUE(rig) << rig.error().message;
    const calibration::SimMapping mapping = calibration::buildSimMapping(*rig);
    const auto corrections = test::readColourCorrections(s.dir / "out", s.native, s.scaled);
    ASSERT_EQ(corrections.size(), 6u);
    const calibration::SeamStats seams = calibration::measureSeams(*rig, mapping, corrections, 0.5);
    const std::string report = test::slurp(s.dir / "out" / "report.txt");
    const double gamma = test::figureAfter(report, "gamma max |error| ");
    const double matrix = test::figureAfter(report, "primaries max |error| ");
    std::cout << "planar through the nodes: " << seams.describe() << "\ngamma max |error| " << gamma
              << ", primaries " << matrix << "\n";
    // The targets: seam step p99 1 %, black in and out of overlaps within 2 %, gamma
    // within 0.02, colour-matrix entries within 0.01.
    EXPECT_LT(seams.p99Step, 0.01);
    EXPECT_LT(seams.blackDifference, 0.02);
    EXPECT_LT(gamma, 0.02);
    EXPECT_LT(matrix, 0.01);
}

TEST(ClusterCalibratePlanarExeGLTest, RealCameraPathFromAPngSequence) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-camera");
    const calibration::SimRig rig = loadTestRig(s);
    // The camera measured as the rig has it.
    const test::CalibrateRun run = runFromSequence(s, rig, rig.camera);
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("image sequence"), std::string::npos) << run.log;
    expectTablesMatchTruth(s, rig, "planar camera");
}

// What the planar tables rest on: each camera pixel's wall point comes from camera.toml's pose,
// so a pose measured 2 mm and 0.05 degrees off (oblique, every axis) moves every table by about
// that much on the wall. Measured: 0.15-0.26 px RMS (max 0.30) at this 1/8 scale, whose wall
// pixels are 8 mm: the same 1.2-2.1 mm are ~1.2-2.1 px at the native 1 mm pixels. The target
// (0.1 px) is missed, which is why a planar wall needs its camera pose measured (README "Planar
// walls through the nodes and with a real camera").
TEST(ClusterCalibratePlanarExeGLTest, APlanarWallsTablesInheritTheCameraPoseError) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-camera-pose-error");
    const calibration::SimRig rig = loadTestRig(s);
    const test::CalibrateRun run =
        runFromSequence(s, rig, calibration::perturbedCameraGuess(rig.camera, 0.002, 0.05));
    ASSERT_EQ(run.rc, 0) << run.log;
    double worst = 0.0;
    for (int id = 0; id < 6; ++id) {
        const LoadedTable t = loadTable(s.dir / "out", id);
        calibration::ProjectorReport r;
        ASSERT_TRUE(calibration::compareWithTruth(s.scaled, rig, id, t.table, t.frustum, r));
        std::cout << "planar camera 2 mm, 0.05 deg off: projector " << id << " warp RMS "
                  << r.warpRmsPx << " / max " << r.warpMaxPx << " px\n";
        worst = std::max(worst, r.warpRmsPx);
    }
    EXPECT_GT(worst, kMaxWarpRmsPx);
}

// camera.toml's pose only a guess 5 cm and 3 degrees off (oblique), the pose from four marked
// wall points (the inset corners, found 0.1 camera px off in a fixed pattern), given as a user
// gives them: --fiducial X Y U V with X Y in the wall's native pixels. The tables meet the
// planar target (expectTablesMatchTruth: 0.1 px RMS); measured 0.02-0.05 px, where the same
// camera.toml 2 mm / 0.05 degrees off without fiducials gave 0.15-0.26 px (above).
TEST(ClusterCalibratePlanarExeGLTest, RealCameraPoseFromFourFiducials) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-camera-fiducials");
    const calibration::SimRig rig = loadTestRig(s);
    std::vector<std::string> args = {"--camera-pose", "estimate", "--fiducial-error", "0.1"};
    for (const calibration::DomeFiducial& f :
         calibration::simulatedPlanarFiducials(s.scaled, rig.camera, 4, 0.1)) {
        const glm::dvec2 where = calibration::planarWallPixel(s.native, f.domePoint);
        args.insert(args.end(), {"--fiducial", std::to_string(where.x), std::to_string(where.y),
                                 std::to_string(f.cameraPixel.x), std::to_string(f.cameraPixel.y)});
    }
    ASSERT_EQ(args.size(), 4u + 4u * 5u) << "the rig's camera no longer sees the four corners";
    const test::CalibrateRun run =
        runFromSequence(s, rig, calibration::perturbedCameraGuess(rig.camera, 0.05, 3.0), args);
    ASSERT_EQ(run.rc, 0) << run.log;
    EXPECT_NE(run.log.find("camera pose from 4 fiducials"), std::string::npos) << run.log;
    EXPECT_NE(run.log.find("camera pose estimated: position"), std::string::npos) << run.log;
    const double worst = expectTablesMatchTruth(s, rig, "planar camera, pose from fiducials");
    std::cout << "planar camera pose from 4 fiducials: worst warp RMS " << worst << " px\n";
}

// --through-nodes with the pose unknown: the simulator path's guess (5 cm, 3 degrees off) and
// fiducials (the inset corners, 0.1 px off), estimated before the nodes join.
TEST(ClusterCalibratePlanarExeGLTest, ThroughNodesWithThePoseFromFiducials) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-through-pose");
    std::vector<std::string> args = throughNodesArgs(s);
    args.insert(args.end(), {"--camera-pose", "estimate"});
    const test::CalibrateRun run = test::runCalibrateWithNodes(s.dir, s.wallFile, args, 6);
    std::cout << "planar --through-nodes --camera-pose estimate: exit " << run.rc << " after "
              << run.seconds << " s\n";
    ASSERT_EQ(run.rc, 0) << run.log;
    const std::string report = test::slurp(s.dir / "out" / "report.txt");
    std::cout << report;
    EXPECT_NE(report.find("camera pose estimated (4 fiducials"), std::string::npos) << report;
    expectTablesMatchTruth(s, loadTestRig(s), "planar through-nodes, pose from fiducials");
}

// What a planar wall's pose estimate cannot do is refused before any node is waited for: fewer
// than four fiducials (they alone fix the pose), --fiducial without --camera-pose estimate, and
// the dome-only --camera-intrinsics estimate.
TEST(ClusterCalibratePlanarExeGLTest, APlanarPoseWithoutFourFiducialsIsRefusedBeforeWaiting) {
    const PlanarSetup s = makeSetup("ClusterCalibratePlanarExeGLTest-refused");
    for (const auto& [option, message] :
         {std::pair<std::vector<std::string>, std::string>{
              {"--camera-pose", "estimate", "--fiducials", "3"},
              "calibrateThroughNodes: estimatePlanarCameraPose: 3 fiducial(s)"},
          {{"--camera-pose", "estimate", "--camera-intrinsics", "estimate"},
           "calibrateThroughNodes: --camera-intrinsics estimate needs a dome wall"}}) {
        std::vector<std::string> args = throughNodesArgs(s);
        args.insert(args.end(), option.begin(), option.end());
        const test::CalibrateRun run = test::runCalibrateWithNodes(s.dir, s.wallFile, args, 0);
        EXPECT_EQ(run.rc, 1) << run.log;
        EXPECT_NE(run.log.find(message), std::string::npos) << run.log;
        EXPECT_EQ(run.log.find("waiting for"), std::string::npos)
            << "waited for nodes before checking the options:\n"
            << run.log;
        EXPECT_FALSE(std::filesystem::exists(s.dir / "out" / "calibrated-wall.toml"));
    }

    // The real-camera path: three fiducials, and fiducials without the estimate.
    const std::vector<std::string> three = {"--fiducial", "100",  "100",  "60",  "120",
                                            "--fiducial", "3000", "100",  "450", "120",
                                            "--fiducial", "3000", "1400", "450", "400"};
    for (const auto& [option, message] :
         {std::pair<std::vector<std::string>, std::string>{
              {"--camera-pose", "estimate"},
              "calibrateRealWall: estimatePlanarCameraPose: 3 fiducial(s)"},
          {{}, "calibrateRealWall: --fiducial on the planar wall"}}) {
        std::vector<std::string> real = {
            "--wall",         s.wallFile.string(),
            "--camera",       (s.dir / "caps" / "cap_%04d.png").string(),
            "--camera-model", (test::sourceDir() / "deploy/config/camera-planar.toml").string(),
            "--out",          (s.dir / "out").string()};
        real.insert(real.end(), option.begin(), option.end());
        real.insert(real.end(), three.begin(), three.end());
        const test::CalibrateRun r = test::runCalibrateWithNodes(s.dir, s.wallFile, real, 0);
        EXPECT_EQ(r.rc, 1) << r.log;
        EXPECT_NE(r.log.find(message), std::string::npos) << r.log;
        EXPECT_EQ(r.log.find("waiting for"), std::string::npos) << r.log;
    }

    // The simulator path refuses the intrinsics the same.
    calibration::CalibrateOptions sim;
    sim.wallFile = s.wallFile;
    sim.rigFile = s.rigFile;
    sim.outDir = s.dir / "sim";
    sim.scaleDivisor = kScale;
    sim.estimateCameraPose = true;
    sim.estimateCameraIntrinsics = true;
    auto refused = calibration::calibrateSimulatedRig(sim);
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find(
                  "calibrateSimulatedRig: --camera-intrinsics estimate needs a dome wall"),
              std::string::npos)
        << refused.error().message;
}
