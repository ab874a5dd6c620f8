// Photometric calibration through the real nodes, as a user runs it: speculum-calibrate
// --through-nodes --rig (the photometric rig) is the master side, six speculum-node processes
// show the structured light and then the flats (PATTERN kind flat, every projector at once), and
// the rig's simulated colour camera sees the light for the bytes each node reports it showed.
// The colour corrections it writes are compared with the in-process simulated calibration's on
// the same rig: the seams and blacks they leave on the simulated dome, and the figures against
// the rig's truth.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/wall.h"
#include "speculum/display/colour_correction.h"
#include "calibrate_exe.h"
#include "photometry_capture.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>
#include <sstream>

using namespace speculum;
using namespace std::chrono_literals;

namespace {

constexpr int kScale = 8;

// The shipped photometric rig (every projector and camera effect) with a 256^2 camera: the
// test's time (two calibrations, one of them through six node processes).
std::filesystem::path writeRig(const std::filesystem::path& dir) {
    const auto file = dir / "rig.toml";
    std::ofstream(file) << test::photometricRigToml(256);
    return file;
}

} // namespace

TEST(ClusterPhotometryExeGLTest, ThroughNodesMatchesTheInProcessCalibration) {
    WallConfig wall = test::domeWall({.scaleDivisor = 1, .fromShippedFile = true});
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 30000;
    const test::ClusterFolder folder = test::writeClusterFolder("ClusterPhotometryExeGLTest", wall);
    const std::filesystem::path rigFile = writeRig(folder.dir);
    const WallConfig scaled = wall.scaledDown(kScale);
    std::filesystem::remove_all(folder.dir / "nodes");
    std::filesystem::remove_all(folder.dir / "sim");

    // The in-process simulated calibration: the reference.
    calibration::CalibrateOptions cal;
    cal.wallFile = folder.wallFile;
    cal.rigFile = rigFile;
    cal.outDir = folder.dir / "sim";
    cal.scaleDivisor = kScale;
    cal.writeViews = false;
    cal.photometric = true;
    // Not the default, so that the through-nodes path is seen to take it from the command line.
    cal.luminanceGradientPerM = 0.2;
    const auto t0 = std::chrono::steady_clock::now();
    auto sim = calibration::calibrateSimulatedRig(cal);
    ASSERT_TRUE(sim) << sim.error().message;
    const double simSeconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    // The same through the nodes.
    const auto t1 = std::chrono::steady_clock::now();
    const pid_t exe = test::spawnListening(
        {SPECULUM_CALIBRATE_EXE, "--wall", folder.wallFile.string(), "--through-nodes", "--rig",
         rigFile.string(), "--out", (folder.dir / "nodes").string(), "--scale",
         std::to_string(kScale), "--luminance-gradient", "0.2"},
        folder.dir, folder.dir / "calibrate.log");
    ASSERT_GT(exe, 0);
    const int port = test::waitForPortFile(test::portFile(folder.dir), 60s);
    ASSERT_GT(port, 0) << "the executable wrote no port";
    const std::vector<pid_t> nodes = test::startNodes(folder.wallFile, port, folder.dir, 6);
    const int rc = test::waitFor(exe, 180s);
    const double nodeSeconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    const std::string log = test::slurp(folder.dir / "calibrate.log");
    test::expectNodesExitZero(nodes, folder.dir, 30s);
    std::cout << "in-process " << simSeconds << " s, through the nodes " << nodeSeconds
              << " s (exit " << rc << ")\n";
    ASSERT_EQ(rc, 0) << log;
    EXPECT_NE(log.find("photometry: flats through the nodes"), std::string::npos) << log;
    for (const char* path : {"sim", "nodes"}) {
        const std::string photometry = test::slurp(folder.dir / path / "photometry.txt");
        EXPECT_NE(photometry.find("luminance target: falls by at most 0.200 per metre"),
                  std::string::npos)
            << path << ": " << photometry;
    }
    for (int id = 0; id < 6; ++id) {
        EXPECT_TRUE(std::filesystem::exists(folder.dir / "nodes" /
                                            ("node" + std::to_string(id) + "-colour.toml")));
    }

    // The light both sets of corrections leave on the simulated dome at mid grey.
    auto rig = calibration::loadRig(rigFile, scaled);
    ASSERT_TRUE(rig) << rig.error().message;
    const calibration::SimMapping mapping = calibration::buildSimMapping(*rig);
    const auto simCorrections = test::readColourCorrections(folder.dir / "sim", wall, scaled);
    const auto nodeCorrections = test::readColourCorrections(folder.dir / "nodes", wall, scaled);
    ASSERT_EQ(simCorrections.size(), 6u);
    ASSERT_EQ(nodeCorrections.size(), 6u);
    const calibration::SeamStats a = calibration::measureSeams(*rig, mapping, simCorrections, 0.5);
    const calibration::SeamStats b = calibration::measureSeams(*rig, mapping, nodeCorrections, 0.5);
    std::cout << "in-process:        " << a.describe() << "\nthrough the nodes: " << b.describe()
              << "\n";
    // The only difference between the paths is the nodes' 8-bit drive (the simulator path
    // shows every flat and pattern unrounded): a ramp level d becomes round(255 d) / 255, up to
    // 0.2 % off at the darkest level. Measured (256^2 camera, 1/8 scale, luminance bound 0.2 per
    // metre): seam p99 0.89 % through the nodes vs 0.89 % in process, max 3.65 % vs 3.47 % (at
    // the notch tips, where a few pixels decide it), black difference 0.07 % vs 0.37 % (both far
    // inside the 2 % asked). At the default bound: 0.81 / 0.82 %, 3.42 / 3.23 %, 0.07 / 0.36 %.
    // Asserted: p99 within 0.25 %, max within 1 %, black difference within 0.5 % (absolute).
    EXPECT_NEAR(b.p99Step, a.p99Step, 0.0025);
    EXPECT_NEAR(b.maxStep, a.maxStep, 0.01);
    EXPECT_NEAR(b.blackDifference, a.blackDifference, 0.005);
    // And the asked targets themselves (seam p99 1 %, black within 2 %) hold through the nodes.
    EXPECT_LT(b.p99Step, 0.01);
    EXPECT_LT(b.blackDifference, 0.02);
    // Against the rig's truth, the executable's report: gamma (asked within 0.02) and matrix
    // entries (0.01), as the in-process run. Measured: gamma 0.0055 through the nodes vs 0.0096,
    // primaries 0.0009 vs 0.0009.
    const double gamma = test::figureAfter(log, "gamma max |error| ");
    const double matrix = test::figureAfter(log, "primaries max |error| ");
    std::cout << "gamma max |error| in-process " << sim->gammaErrorMax << ", nodes " << gamma
              << "; primaries " << sim->matrixErrorMax << ", nodes " << matrix << "\n";
    EXPECT_LT(gamma, 0.02);
    EXPECT_LT(matrix, 0.01);
    EXPECT_NEAR(gamma, sim->gammaErrorMax, 0.005);
}
