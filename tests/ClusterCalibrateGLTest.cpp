// The real-wall calibration path without hardware: six speculum-node processes (headless, a
// 1/8-scale paper dome whose projectors each have a warp table) join an in-process
// CalibrationSession exactly as they join a run. Every pattern a node is asked for comes back
// bit-exact as OpenCV's GrayCodePattern sequence holds it (test::generatePatterns), unwarped;
// and calibrating from what the nodes actually showed, seen through the simulator's camera, is
// as accurate as calibrateSimulatedRig on the same rig.
#include "speculum/calibration/calibrate.h"
#include "speculum/display/dome_projection.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/wall.h"
#include "speculum/master/calibration_session.h"
#include "opencv_gray_code.h"
#include "test_support.h"
#include "test_walls.h"

#include <unistd.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <iostream>
#include <thread>

using namespace speculum;
using namespace std::chrono_literals;

namespace {

const char* kRig = "[rig]\nseed = 7\n[camera]\nwidth = 768\nheight = 768\nfov_deg = 150.0\n"
                   "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                   "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n";

// The session and six node processes, shared by the tests of this suite (starting six GL
// contexts costs more than a test).
class ClusterCalibrateGLTest : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        // A 1/8-scale paper dome whose every projector has a warp table (the nominal one, which
        // is far from the identity): the nodes load and apply it to frames, never to patterns.
        WallConfig wall = test::domeWall({.fromShippedFile = true});
        wall.cluster.joinTimeoutMs = 60000;
        wall.cluster.frameTimeoutMs = 30000;
        for (ProjectorConfig& p : wall.projectors) {
            p.calibration = "warp" + std::to_string(p.id) + ".pfm";
        }
        // ctest runs each test of this suite as its own process, possibly at the same time: a
        // folder (wall, secret, port file, node logs) per process keeps their clusters apart.
        const test::ClusterFolder folder =
            test::writeClusterFolder("ClusterCalibrateGLTest-" + std::to_string(::getpid()), wall);
        sDir = folder.dir;
        sWallFile = folder.wallFile;
        for (const ProjectorConfig& p : wall.projectors) {
            auto warp = display::nominalDomeProjection(wall, p.id);
            SPECULUM_CHECK(warp.ok()) << warp.error().message;
            SPECULUM_CHECK(display::writePfm(warp->warp, sDir / p.calibration).ok());
        }
        std::filesystem::remove(test::portFile(sDir));
        std::thread nodes([] {
            if (const int port = test::waitForPortFile(test::portFile(sDir), 20s); port > 0) {
                sNodes = test::startNodes(sWallFile, port, sDir);
            }
        });
        master::CalibrationSessionOptions options;
        options.wallFile = sWallFile;
        options.portOverride = 0;
        options.portFile = test::portFile(sDir);
        options.readback = true;
        auto t0 = std::chrono::steady_clock::now();
        auto session = master::CalibrationSession::open(options);
        nodes.join();
        if (!session) {
            sOpenError = session.error().message;
            return;
        }
        sJoinSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        sSession = std::move(session.value());
    }

    static void TearDownTestSuite() {
        sSession.reset(); // BYE: every node exits 0 by itself
        test::expectNodesExitZero(sNodes, sDir, 30s);
        for (int id = 0; id < static_cast<int>(sNodes.size()); ++id) {
            std::string log = test::slurp(test::nodeLog(sDir, id));
            // The table was loaded and is active for frames; patterns bypassed it.
            EXPECT_NE(log.find("applied"), std::string::npos) << log;
            EXPECT_NE(log.find("warp bypassed"), std::string::npos) << log;
        }
        sNodes.clear();
    }

    void SetUp() override { ASSERT_TRUE(sSession) << "the nodes did not join: " << sOpenError; }

    static inline std::filesystem::path sDir;
    static inline std::filesystem::path sWallFile;
    static inline std::vector<pid_t> sNodes;
    static inline std::unique_ptr<master::CalibrationSession> sSession;
    static inline std::string sOpenError;
    static inline double sJoinSeconds = 0.0;
};

} // namespace

TEST_F(ClusterCalibrateGLTest, NodesShowEveryPatternBitExactAndUnwarped) {
    const WallConfig& wall = sSession->wall();
    ASSERT_EQ(wall.tileWidth, 128);
    ASSERT_EQ(wall.screenType, ScreenType::Dome);
    const display::PatternConfig config{wall.tileWidth, wall.tileHeight, 16, 4};
    auto layout = display::patternLayout(config);
    auto frames = test::generatePatterns(config);
    ASSERT_TRUE(layout && frames);
    std::cout << "6 nodes joined in " << sJoinSeconds << " s\n";
    auto t0 = std::chrono::steady_clock::now();
    int shows = 0;
    // Every frame of the sequence on node 1 (one whose warp moves pixels the most is as good as
    // any: none applies), the others black; then a few frames on every other node.
    std::vector<std::pair<int, int>> requests;
    for (int k = 0; k < layout->count(); ++k) {
        requests.emplace_back(1, k);
    }
    for (int id : {0, 2, 3, 4, 5}) {
        for (int k : {layout->white(), layout->grayColumn(6, true), layout->phaseRow(3)}) {
            requests.emplace_back(id, k);
        }
    }
    int lastLit = -1;
    for (auto [node, k] : requests) {
        const auto spec = display::patternSpecAt(*layout, k);
        auto shown = sSession->showPattern(node, master::toPatternMsg(spec, 16, 4, 1.0));
        ASSERT_TRUE(shown) << shown.error().message;
        ++shows;
        const auto& readback = shown->readbacks[static_cast<size_t>(node)];
        ASSERT_TRUE(readback) << "node " << node << " sent no readback";
        ASSERT_EQ(readback->width, wall.tileWidth);
        ASSERT_EQ(readback->height, wall.tileHeight);
        const GreyImage& expected = (*frames)[static_cast<size_t>(k)];
        long differ = 0;
        for (size_t i = 0; i < expected.pixels.size(); ++i) {
            const std::uint8_t* p = &readback->pixels[4 * i];
            const auto v = static_cast<std::uint8_t>(expected.pixels[i]);
            differ += p[0] != v || p[1] != v || p[2] != v || p[3] != 255;
        }
        EXPECT_EQ(differ, 0) << "node " << node << ", " << display::describePattern(spec);
        EXPECT_EQ(shown->notes[static_cast<size_t>(node)], "raw projector pixels, warp bypassed");
        // The node lit before is turned black once, and only then.
        if (lastLit >= 0 && lastLit != node) {
            const auto& black = shown->readbacks[static_cast<size_t>(lastLit)];
            ASSERT_TRUE(black) << "node " << lastLit << " was not turned black";
            EXPECT_TRUE(std::all_of(
                black->pixels.begin(), black->pixels.end(),
                [n = 0](std::uint8_t v) mutable { return (n++ % 4 == 3) ? v == 255 : v == 0; }));
        } else if (lastLit == node) {
            int sent = 0;
            for (const auto& r : shown->readbacks) {
                sent += r.has_value();
            }
            EXPECT_EQ(sent, 1) << "black re-sent to nodes already black";
        }
        lastLit = node;
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cout << shows << " patterns shown and read back in " << seconds << " s ("
              << 1000.0 * seconds / shows << " ms each)\n";

    // Out-of-range for this projector (7 column planes at 128 px): the node says which field and
    // keeps going; the session goes on too.
    auto bad =
        sSession->showPattern(2, master::toPatternMsg({display::PatternKind::GrayCode,
                                                       display::PatternAxis::Columns, 9, false, 0},
                                                      16, 4, 1.0));
    ASSERT_FALSE(bad);
    EXPECT_NE(bad.error().message.find("CalibrationSession::showPattern"), std::string::npos);
    EXPECT_NE(bad.error().message.find("node 2 refused"), std::string::npos) << bad.error().message;
    EXPECT_NE(bad.error().message.find("plane 9 outside the 7 Gray-code planes"), std::string::npos)
        << bad.error().message;
    auto wire = sSession->showPattern(3, master::toPatternMsg({}, 24, 4, 1.0));
    ASSERT_FALSE(wire);
    EXPECT_NE(wire.error().message.find("PATTERN period 24"), std::string::npos)
        << wire.error().message;
    auto range = sSession->showPattern(6, master::toPatternMsg({}, 16, 4, 1.0));
    ASSERT_FALSE(range);
    EXPECT_NE(range.error().message.find("node 6 outside 0..5"), std::string::npos);
    auto after = sSession->showPattern(2, master::toPatternMsg({}, 16, 4, 1.0));
    EXPECT_TRUE(after) << after.error().message;
}

TEST_F(ClusterCalibrateGLTest, CalibrationFromWhatTheNodesShowedMatchesTheSimulator) {
    const WallConfig& wall = sSession->wall();
    auto rig = calibration::parseRig(kRig, "ClusterCalibrateGLTest rig", wall);
    ASSERT_TRUE(rig) << rig.error().message;
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig.value());
    // The camera renders the simulated dome lit by exactly the pixels each node reported.
    calibration::SimulatedCameraSource camera(rig.value(), mapping);
    master::NodePatternDisplay display(*sSession, 16, 4, calibration::kSimulatedPatternLevel);
    long fed = 0;
    display.onReadback = [&](int node, const ImageRGBA8& shown) {
        GreyImage grey{shown.width, shown.height,
                       std::vector<float>(static_cast<size_t>(shown.width) *
                                          static_cast<size_t>(shown.height))};
        for (size_t i = 0; i < grey.pixels.size(); ++i) {
            grey.pixels[i] = shown.pixels[4 * i];
        }
        camera.setProjectorImage(node, std::move(grey));
        ++fed;
    };
    calibration::MeasureOptions options;
    std::vector<std::string> lines;
    options.progress = [&](const std::string& s) { lines.push_back(s); };
    auto t0 = std::chrono::steady_clock::now();
    auto measured = calibration::measureProjectors(wall, mapping.domePoints, mapping.cameraWidth,
                                                   mapping.cameraHeight, rig->nominalProjectors,
                                                   display, camera, options);
    ASSERT_TRUE(measured) << measured.error().message;
    const double nodeSeconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_GE(fed, 6 * 38);
    EXPECT_NE(std::find(lines.begin(), lines.end(), "projector 2/6 (node 1): pattern 20/38"),
              lines.end());

    // The simulator path on the same rig (the 80 % level there is not rounded to 8 bits).
    const auto dir = test::outputDir("ClusterCalibrateGLTest-sim");
    std::ofstream(dir / "rig.toml") << kRig;
    calibration::CalibrateOptions sim;
    sim.wallFile = test::paperDomeFile();
    sim.rigFile = dir / "rig.toml";
    sim.outDir = dir / "out";
    sim.scaleDivisor = 8;
    sim.writeViews = false;
    auto reference = calibration::calibrateSimulatedRig(sim);
    ASSERT_TRUE(reference) << reference.error().message;

    ASSERT_EQ(measured->size(), 6u);
    std::cout << "projector | node path RMS / max px | simulator path RMS / max px | nominal "
                 "RMS px\n";
    for (const auto& m : measured.value()) {
        calibration::ProjectorReport r;
        ASSERT_TRUE(
            calibration::compareWithTruth(wall, rig.value(), m.id, m.table, m.renderFrustum, r));
        const auto& ref = reference->projectors.at(static_cast<size_t>(m.id));
        std::cout << m.id << " | " << r.warpRmsPx << " / " << r.warpMaxPx << " | " << ref.warpRmsPx
                  << " / " << ref.warpMaxPx << " | " << r.nominalRmsPx << "\n";
        // The noise-free targets CalibrateTest asserts for the simulator path: the nodes must
        // show exactly what the simulator would.
        EXPECT_LE(r.warpRmsPx, 0.1) << "projector " << m.id;
        EXPECT_LE(r.warpMaxPx, 0.5) << "projector " << m.id;
        EXPECT_GT(r.nominalRmsPx, 1.0) << "projector " << m.id;
        EXPECT_GT(r.comparedPixels, 128 * 96 / 2);
        // And no worse than the simulator path beyond what 8-bit patterns can cost: rounding
        // 0.8 * value to integers is up to 0.5 DN of 204 on a fringe, ~0.01 px of phase.
        EXPECT_LE(r.warpRmsPx, ref.warpRmsPx + 0.01) << "projector " << m.id;
    }
    std::cout << "node path: 6 x 38 patterns shown, read back and captured in " << nodeSeconds
              << " s\n";

    // The tables go out like the simulator's: a wall naming them, which loads.
    auto file = calibration::writeCalibratedWall(wall, wall, measured.value(), dir / "nodes");
    ASSERT_TRUE(file) << file.error().message;
    auto written = loadWallConfig(file.value());
    ASSERT_TRUE(written) << written.error().message;
    EXPECT_EQ(written->projectors.at(4).calibration, "node4.pfm");
    EXPECT_TRUE(std::filesystem::exists(dir / "nodes" / "node4.pfm"));
}
