// End to end: speculum-master and six speculum-node processes on localhost, real sockets,
// 10 frames of the default scene at 1/4 resolution. The stitched wall must not be blank and
// must equal a single render of the whole wall frustum (speculum-node --render-reference). The
// default dome: the master's eye view must equal a reference render from the eye.
#include "speculum/calibration/eye_view.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/eval/eye_view.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <iostream>

using namespace speculum;
using namespace std::chrono_literals;

namespace {

struct Cluster {
    pid_t master = -1;
    std::vector<pid_t> nodes;
};

// speculum-master on an ephemeral port with `masterArgs` added, then six nodes joining it.
Cluster startCluster(const std::filesystem::path& dir, const std::filesystem::path& wallFile,
                     const std::vector<std::string>& masterArgs) {
    Cluster c;
    std::vector<std::string> args = {SPECULUM_MASTER_EXE, "--wall", wallFile.string()};
    args.insert(args.end(), masterArgs.begin(), masterArgs.end());
    c.master = test::spawnListening(args, dir, dir / "master.log");
    if (c.master <= 0) {
        ADD_FAILURE() << "cannot start " << SPECULUM_MASTER_EXE;
        return c;
    }
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    if (port <= 0) {
        ADD_FAILURE() << "the master wrote no port:\n" << test::slurp(dir / "master.log");
        return c;
    }
    c.nodes = test::startNodes(wallFile, port, dir);
    for (pid_t node : c.nodes) {
        EXPECT_GT(node, 0);
    }
    return c;
}

} // namespace

TEST(ClusterGLTest, SixNodeProcessesRenderTheWallSeamlessly) {
    WallConfig wall = planarWall();
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 60000;
    const auto [dir, wallFile, secretFile] = test::writeClusterFolder("ClusterGLTest", wall);
    std::filesystem::remove_all(dir / "out");
    Cluster cluster = startCluster(
        dir, wallFile, {"--frames", "10", "--scale", "4", "--out", (dir / "out").string()});
    ASSERT_GT(cluster.master, 0);
    ASSERT_EQ(cluster.nodes.size(), 6u);
    pid_t master = cluster.master;
    const std::vector<pid_t>& nodes = cluster.nodes;
    int masterRc = test::waitFor(master, 240s);
    std::string log = test::slurp(dir / "master.log");
    EXPECT_EQ(masterRc, 0) << log;
    // After the master's BYE every node exits 0 by itself: no orphans.
    test::expectNodesExitZero(nodes, dir, 30s);
    EXPECT_NE(log.find("median"), std::string::npos) << "no stats table printed";

    auto stitched = readImageRGBA8(dir / "out" / "wall.png");
    ASSERT_TRUE(stitched) << stitched.error().message;
    EXPECT_EQ(stitched->width, 716);
    EXPECT_EQ(stitched->height, 365);
    EXPECT_GT(nonUniformFraction(stitched.value()), 0.3) << "the wall image is nearly blank";

    pid_t ref =
        test::spawn({SPECULUM_NODE_EXE, "--render-reference", "--wall", wallFile.string(),
                     "--scale", "4", "--frame", "9", "--out", (dir / "reference.png").string()},
                    dir / "reference.log");
    ASSERT_EQ(test::waitFor(ref, 120s), 0) << test::slurp(dir / "reference.log");
    auto reference = readImageRGBA8(dir / "reference.png");
    ASSERT_TRUE(reference) << reference.error().message;
    // Tiles and reference come from different projection matrices, so float rounding can flip
    // the coverage of pixels exactly on a silhouette edge (~1e-7 relative in clip space): allow
    // up to 50 such pixels of the 261k (1 seen here), and a tiny mean difference. Any real seam or
    // misplaced tile changes whole rows or columns (thousands of pixels) and fails.
    auto match = test::imagesMatch(stitched.value(), reference.value(), {8, 50, 0.05},
                                   "cluster-wall-vs-reference");
    EXPECT_TRUE(match);
    std::cout << match.message() << "\n";
}

TEST(ClusterGLTest, DomeJobWritesTheEyeViewOfTheScene) {
    WallConfig wall = defaultWall(); // the paper's dome
    ASSERT_EQ(wall.screenType, ScreenType::Dome);
    wall.cluster.joinTimeoutMs = 60000;
    const auto [dir, wallFile, secretFile] = test::writeClusterFolder("ClusterGLTest-dome", wall);
    std::filesystem::remove_all(dir / "out");
    constexpr int kFrames = 3;
    Cluster cluster = startCluster(
        dir, wallFile,
        {"--frames", std::to_string(kFrames), "--scale", "8", "--out", (dir / "out").string()});
    ASSERT_GT(cluster.master, 0);
    ASSERT_EQ(cluster.nodes.size(), 6u);
    pid_t master = cluster.master;
    const std::vector<pid_t>& nodes = cluster.nodes;
    EXPECT_EQ(test::waitFor(master, 240s), 0) << test::slurp(dir / "master.log");
    test::expectNodesExitZero(nodes, dir, 30s);
    EXPECT_FALSE(std::filesystem::exists(dir / "out" / "wall.png"))
        << "a dome has no planar stitch";
    // The cost model's report of the run sits next to stats.txt: measured (the default region
    // strategy on six nodes) and predicted for every strategy.
    const std::string model = test::slurp(dir / "out" / "model.csv");
    EXPECT_NE(model.find("\nmeasured,region,6,"), std::string::npos) << model;
    EXPECT_NE(model.find("\nrefined,local,6,"), std::string::npos) << model;
    EXPECT_NE(test::slurp(dir / "out" / "model.md").find("Strategy that ran: **region**"),
              std::string::npos);
    auto view = readImageRGBA8(dir / "out" / "eye-view.png");
    ASSERT_TRUE(view) << view.error().message;
    // 128x96 tiles: the master's eye camera is 256x256 (clamped up), 150 deg, elevation 40.
    ASSERT_EQ(view->width, 256);
    ASSERT_EQ(view->height, 256);
    EXPECT_GT(nonUniformFraction(view.value()), 0.3) << "the eye view is nearly blank";

    // The same view rendered straight from the eye (a cube map of the scene at the last frame).
    eval::EyeViewOptions opt;
    opt.wallFile = wallFile;
    opt.scaleDivisor = 8;
    opt.cameraWidth = opt.cameraHeight = 256;
    opt.frame = kFrames - 1;
    auto ref = eval::renderEyeView(opt);
    ASSERT_TRUE(ref) << ref.error().message;
    const WallConfig scaled = wall.scaledDown(8);
    display::ViewerCamera camera;
    camera.width = camera.height = 256;
    const auto count =
        display::coverage(calibration::buildSimMapping(calibration::idealRig(scaled, camera)));
    double sum = 0.0;
    long samples = 0;
    long overlap = 0;
    for (size_t i = 0; i < count.size(); ++i) {
        if (count[i] == 0) {
            continue;
        }
        overlap += count[i] > 1;
        for (int c = 0; c < 3; ++c) {
            sum += std::abs(int(view->pixels[i * 4 + c]) - int(ref->reference.pixels[i * 4 + c]));
            ++samples;
        }
    }
    ASSERT_GT(samples, 3 * 256 * 256 / 3) << "the eye camera sees too little lit dome";
    const double mean = sum / static_cast<double>(samples);
    std::cout << "dome eye view vs reference: mean |error| " << mean << " DN over " << samples / 3
              << " lit pixels (" << overlap << " in overlaps, averaged)\n";
    // Over all lit pixels, overlaps included (the master averages them: an ideal blend). The
    // ideal round trip in EyeViewGLTest measures ~1.2 DN over single-lit pixels (the tile render,
    // the warp's bilinear lookup and the reference's cube faces each resample once); 3 DN
    // leaves room for llvmpipe rasterisation differences, while a misplaced tile or a wrong
    // frame costs tens of DN.
    EXPECT_LT(mean, 3.0);
    if (mean >= 3.0) {
        (void)writeImage(ref->reference, dir / "eye-view-reference.png");
        (void)writeImage(compareImages(view.value(), ref->reference, 0).diffImage,
                         dir / "eye-view-diff.png");
    }
}

TEST(ClusterGLTest, MasterNamesMissingNodesWhenTheyNeverCome) {
    WallConfig wall = planarWall();
    // Long enough for node 2 to start and join even on a loaded CI machine.
    wall.cluster.joinTimeoutMs = 15000;
    const auto [dir, wallFile, secretFile] =
        test::writeClusterFolder("ClusterGLTest-missing", wall);
    pid_t master = test::spawnListening({SPECULUM_MASTER_EXE, "--wall", wallFile.string(),
                                         "--scale", "8", "--out", (dir / "out").string()},
                                        dir, dir / "master.log");
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    ASSERT_GT(port, 0);
    pid_t node =
        test::spawn({SPECULUM_NODE_EXE, "--id", "2", "--wall", wallFile.string(), "--master",
                     "127.0.0.1:" + std::to_string(port), "--connect-timeout-ms", "10000"},
                    dir / "node2.log", {"LP_NUM_THREADS=1"});
    EXPECT_EQ(test::waitFor(master, 60s), 2);
    std::string log = test::slurp(dir / "master.log");
    EXPECT_NE(log.find("never connected: 0, 1, 3, 4, 5"), std::string::npos) << log;
    // The node that did come is told to go and exits instead of lingering.
    EXPECT_GE(test::waitFor(node, 30s), 0);
}
