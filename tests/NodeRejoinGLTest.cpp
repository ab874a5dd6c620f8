// A show that survives a lost node: six real node processes on localhost, one killed mid-run by
// its own fault injection (SIGKILL, as abrupt as a crash), restarted by the test with the same id
// and scene cache. The run completes; the other five stay in every frame's barrier; the
// restarted node rejoins (scene from its cache, not re-sent) and its tile of the last frame
// equals a reference render of that tile. A duplicate id while the original is alive is refused
// at once. A frame damaged on the wire (--fault corrupt) is refused by the master's checks and the
// node rejoins by itself. A node restarted without a cache fetches a bundle of several MB while
// the others go on rendering: the upload goes out between frames, not in one block.
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <csignal>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

using namespace speculum;
using namespace std::chrono_literals;

namespace {

constexpr int kNodes = 6;
constexpr int kFrames = 200;
constexpr int kKilled = 2;
constexpr int kKillFrame = 20;

pid_t startNode(const std::filesystem::path& dir, const std::filesystem::path& wallFile, int port,
                int id, const std::vector<std::string>& extra, const std::string& logName) {
    std::vector<std::string> args = {SPECULUM_NODE_EXE,
                                     "--id",
                                     std::to_string(id),
                                     "--wall",
                                     wallFile.string(),
                                     "--master",
                                     "127.0.0.1:" + std::to_string(port),
                                     "--cache-dir",
                                     (dir / ("cache" + std::to_string(id))).string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return test::spawn(args, dir / logName, {"LP_NUM_THREADS=1"});
}

// "  node N: in K of F frames" from stats.txt; -1 when absent.
long framesIn(const std::string& stats, int node) {
    const std::string key = "  node " + std::to_string(node) + ": in ";
    const auto at = stats.find(key);
    if (at == std::string::npos) {
        return -1;
    }
    return std::stol(stats.substr(at + key.size()));
}

// Starts the six nodes of a run on `port`, node `faulty` with `--fault FAULT`; returns their pids
// in id order.
std::vector<pid_t> startNodesWithFault(const std::filesystem::path& dir,
                                       const std::filesystem::path& wallFile, int port, int faulty,
                                       const std::string& fault) {
    std::vector<pid_t> nodes;
    for (int id = 0; id < kNodes; ++id) {
        std::vector<std::string> extra;
        if (id == faulty) {
            extra = {"--fault", fault};
        }
        nodes.push_back(
            startNode(dir, wallFile, port, id, extra, "node" + std::to_string(id) + ".log"));
    }
    return nodes;
}

} // namespace

TEST(NodeRejoinGLTest, KilledNodeRejoinsAndRendersTheLastFramesCorrectly) {
    WallConfig wall = planarWall();
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 60000;
    // Generous for a loaded 2-core CI host: the kill is seen as a dropped link at once, not by
    // this timeout, so a healthy node is never dropped for being slow.
    wall.cluster.nodeTimeoutMs = 8000;
    const auto [dir, wallFile, secretFile] = test::writeClusterFolder("NodeRejoinGLTest", wall);
    std::filesystem::remove_all(dir / "out");
    for (int id = 0; id < kNodes; ++id) {
        std::filesystem::remove_all(dir / ("cache" + std::to_string(id)));
    }
    pid_t master = test::spawnListening({SPECULUM_MASTER_EXE, "--wall", wallFile.string(),
                                         "--frames", std::to_string(kFrames), "--scale", "8",
                                         "--out", (dir / "out").string(),
                                         // Paces the run (10 ms per message, >= 30 ms a frame):
                                         // the restarted node's start-up (EGL, scene from its
                                         // cache, warm-up frame) fits well inside it.
                                         "--link-latency-ms", "10"},
                                        dir, dir / "master.log");
    ASSERT_GT(master, 0);
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    ASSERT_GT(port, 0) << test::slurp(dir / "master.log");
    std::vector<pid_t> nodes =
        startNodesWithFault(dir, wallFile, port, kKilled, "kill@" + std::to_string(kKillFrame));
    // Killed by SIGKILL: 128 + 9.
    EXPECT_EQ(test::waitFor(nodes[kKilled], 120s), 128 + SIGKILL) << test::slurp(dir / "node2.log");
    ASSERT_TRUE(test::waitForText(dir / "master.log", "node 2", 10s));
    pid_t restarted = startNode(dir, wallFile, port, kKilled, {}, "node2-restarted.log");
    ASSERT_GT(restarted, 0);

    const int masterRc = test::waitFor(master, 240s);
    const std::string log = test::slurp(dir / "master.log");
    EXPECT_EQ(masterRc, 0) << log;
    for (int id = 0; id < kNodes; ++id) {
        const pid_t pid = id == kKilled ? restarted : nodes[static_cast<size_t>(id)];
        EXPECT_EQ(test::waitFor(pid, 30s), 0)
            << "node " << id << ":\n"
            << test::slurp(dir / (id == kKilled ? "node2-restarted.log"
                                                : "node" + std::to_string(id) + ".log"));
    }
    // The drop names the node and why; the rejoin is logged too.
    EXPECT_NE(log.find("node 2 (127.0.0.1"), std::string::npos) << log;
    EXPECT_NE(log.find("lost at frame " + std::to_string(kKillFrame)), std::string::npos) << log;
    EXPECT_NE(log.find("node 2 rejoined"), std::string::npos) << log;
    // The restarted node had the scene in its cache: no upload.
    const std::string nodeLog = test::slurp(dir / "node2-restarted.log");
    EXPECT_NE(nodeLog.find("cached"), std::string::npos) << nodeLog;

    const std::string stats = test::slurp(dir / "out" / "stats.txt");
    EXPECT_NE(stats.find("membership: 1 drops, 1 rejoins"), std::string::npos) << stats;
    for (int id = 0; id < kNodes; ++id) {
        if (id != kKilled) {
            // In every frame's barrier: the loss cost the others no frame.
            EXPECT_EQ(framesIn(stats, id), kFrames) << stats;
        }
    }
    const long back = framesIn(stats, kKilled);
    EXPECT_GT(back, kKillFrame) << stats; // the frames before the kill and some after the rejoin
    EXPECT_LT(back, kFrames) << stats;
    // No frame waited for the dead node: each took less than the node timeout.
    std::ifstream csv(dir / "out" / "stats.csv");
    std::string line;
    std::getline(csv, line);
    double worst = 0.0;
    while (std::getline(csv, line)) {
        std::stringstream row(line);
        std::string frame, node, render, wait, frameMs;
        std::getline(row, frame, ',');
        std::getline(row, node, ',');
        std::getline(row, render, ',');
        std::getline(row, wait, ',');
        std::getline(row, frameMs, ',');
        if (std::stoi(frame) > 0) {
            worst = std::max(worst, std::stod(frameMs));
        }
    }
    EXPECT_LT(worst, wall.cluster.nodeTimeoutMs) << "a frame waited out the node timeout";

    // The restarted node was in the last frame: its captured tile equals a reference render.
    pid_t ref =
        test::spawn({SPECULUM_NODE_EXE, "--render-reference", "--wall", wallFile.string(),
                     "--scale", "8", "--tile", std::to_string(kKilled), "--frame",
                     std::to_string(kFrames - 1), "--out", (dir / "reference2.png").string()},
                    dir / "reference.log");
    ASSERT_EQ(test::waitFor(ref, 120s), 0) << test::slurp(dir / "reference.log");
    auto tile = readImageRGBA8(dir / "out" / "tiles" / "node2.png");
    auto reference = readImageRGBA8(dir / "reference2.png");
    ASSERT_TRUE(tile) << tile.error().message;
    ASSERT_TRUE(reference) << reference.error().message;
    // The same tile frustum rendered by the same code: the rejoined node's maps were rebuilt
    // from scratch and must not differ from a fresh render's (measured: 0 pixels, max channel
    // difference 0). Allow what ClusterGLTest allows a stitched wall (silhouette-edge rounding:
    // a few pixels, a tiny mean); a stale camera, transforms or environment changes thousands.
    auto match = test::imagesMatch(tile.value(), reference.value(), {8, 50, 0.05},
                                   "rejoined-tile-vs-reference");
    EXPECT_TRUE(match);
    std::cout << match.message() << "\n";
}

TEST(NodeRejoinGLTest, DuplicateIdIsRefusedAtOnce) {
    WallConfig wall = planarWall();
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 60000;
    wall.cluster.nodeTimeoutMs = 8000;
    const auto [dir, wallFile, secretFile] =
        test::writeClusterFolder("NodeRejoinGLTest-duplicate", wall);
    std::filesystem::remove_all(dir / "out");
    pid_t master = test::spawnListening({SPECULUM_MASTER_EXE, "--wall", wallFile.string(),
                                         "--frames", "100000", "--scale", "8", "--no-capture",
                                         "--out", (dir / "out").string()},
                                        dir, dir / "master.log");
    ASSERT_GT(master, 0);
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    ASSERT_GT(port, 0);
    std::vector<pid_t> nodes;
    for (int id = 0; id < kNodes; ++id) {
        nodes.push_back(
            startNode(dir, wallFile, port, id, {}, "node" + std::to_string(id) + ".log"));
    }
    ASSERT_TRUE(test::waitForText(dir / "master.log", "all 6 nodes ready", 60s))
        << test::slurp(dir / "master.log");
    const auto t0 = std::chrono::steady_clock::now();
    pid_t dup = startNode(dir, wallFile, port, 3, {"--no-reconnect"}, "duplicate.log");
    const int dupRc = test::waitFor(dup, 30s);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string dupLog = test::slurp(dir / "duplicate.log");
    EXPECT_EQ(dupRc, 2) << dupLog; // refused at admission: the node's "auth failed" code
    EXPECT_NE(dupLog.find("node id 3 is already taken"), std::string::npos) << dupLog;
    // Start-up (EGL, llvmpipe) is most of it; the refusal itself is immediate, not a timeout.
    EXPECT_LT(seconds, 20.0) << dupLog;
    // The show went on: SIGINT ends it, 130, and every node gets BYE and exits 0.
    kill(master, SIGINT);
    EXPECT_EQ(test::waitFor(master, 30s), 130) << test::slurp(dir / "master.log");
    test::expectNodesExitZero(nodes, dir, 30s);
}

// A frame damaged on the wire (one byte of FRAME_DONE flipped after its CRC and tag were made,
// the node's --fault corrupt) is refused by the master's own checks, which drop that node; the
// node, not restarted, reconnects by itself and rejoins; the others lose no frame.
TEST(NodeRejoinGLTest, CorruptedFrameDropsTheNodeWhichReconnectsAndRejoins) {
    constexpr int kCorrupted = 4;
    constexpr int kCorruptFrame = 10;
    constexpr int kRunFrames = 80;
    WallConfig wall = planarWall();
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 60000;
    wall.cluster.nodeTimeoutMs = 8000;
    const auto [dir, wallFile, secretFile] =
        test::writeClusterFolder("NodeRejoinGLTest-corrupt", wall);
    std::filesystem::remove_all(dir / "out");
    pid_t master =
        test::spawnListening({SPECULUM_MASTER_EXE, "--wall", wallFile.string(), "--frames",
                              std::to_string(kRunFrames), "--scale", "8", "--no-capture", "--out",
                              (dir / "out").string(), "--link-latency-ms", "10"},
                             dir, dir / "master.log");
    ASSERT_GT(master, 0);
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    ASSERT_GT(port, 0) << test::slurp(dir / "master.log");
    std::vector<pid_t> nodes = startNodesWithFault(dir, wallFile, port, kCorrupted,
                                                   "corrupt@" + std::to_string(kCorruptFrame));
    const int masterRc = test::waitFor(master, 240s);
    const std::string log = test::slurp(dir / "master.log");
    EXPECT_EQ(masterRc, 0) << log;
    test::expectNodesExitZero(nodes, dir, 30s);
    // Refused by a check on the bytes (CRC or frame tag), not by a timeout.
    EXPECT_TRUE(log.find("MAC check failed") != std::string::npos ||
                log.find("CRC") != std::string::npos)
        << log;
    EXPECT_NE(log.find("node 4 rejoined"), std::string::npos) << log;
    const std::string stats = test::slurp(dir / "out" / "stats.txt");
    EXPECT_NE(stats.find("membership: 1 drops, 1 rejoins"), std::string::npos) << stats;
    for (int id = 0; id < kNodes; ++id) {
        if (id != kCorrupted) {
            EXPECT_EQ(framesIn(stats, id), kRunFrames) << stats;
        }
    }
    const long back = framesIn(stats, kCorrupted);
    EXPECT_GE(back, kCorruptFrame) << stats;
    EXPECT_LT(back, kRunFrames) << stats;
}

TEST(NodeRejoinGLTest, RestartedNodeWithoutCacheFetchesTheSceneBetweenFrames) {
    WallConfig wall = planarWall();
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 60000;
    wall.cluster.nodeTimeoutMs = 8000;
    const auto [dir, wallFile, secretFile] =
        test::writeClusterFolder("NodeRejoinGLTest-upload", wall);
    std::filesystem::remove_all(dir / "out");
    for (int id = 0; id < kNodes; ++id) {
        std::filesystem::remove_all(dir / ("cache" + std::to_string(id)));
    }
    // A scene whose bundle is ~4 MB: a mesh of 100,000 small triangles far behind the viewer
    // (culled from the tiles, so it costs the renders little), beside the usual floor.
    {
        std::ofstream obj(dir / "cloud.obj");
        constexpr int kTriangles = 100000;
        for (int i = 0; i < kTriangles; ++i) {
            const double x = (i % 317) * 0.01;
            const double y = (i / 317) * 0.01;
            obj << "v " << x << " " << y << " 0\nv " << x + 0.005 << " " << y << " 0\nv " << x
                << " " << y + 0.005 << " 0\n";
        }
        for (int i = 0; i < kTriangles; ++i) {
            obj << "f " << 3 * i + 1 << " " << 3 * i + 2 << " " << 3 * i + 3 << "\n";
        }
    }
    std::ofstream(dir / "scene.toml")
        << "[scene]\nname = \"upload\"\nfps = 30\n[sky]\ntype = \"procedural\"\n"
           "[[material]]\nname = \"floor\"\ntype = \"checker\"\ncolor = [0.8, 0.8, 0.8]\n"
           "color2 = [0.2, 0.2, 0.3]\n[[material]]\nname = \"grey\"\ncolor = [0.5, 0.5, 0.5]\n"
           "[[object]]\nname = \"floor\"\nmesh = \"checker_floor\"\nsize = [20.0, 0.0, 20.0]\n"
           "material = \"floor\"\n[[object]]\nname = \"cloud\"\nmesh = \"file\"\n"
           "file = \"cloud.obj\"\nmaterial = \"grey\"\nposition = [0.0, 0.0, 80.0]\n"
           "[[camera]]\ntime = 0.0\nposition = [0.0, 1.3, 4.5]\n";
    constexpr int kUploadFrames = 250;
    pid_t master = test::spawnListening({SPECULUM_MASTER_EXE, "--wall", wallFile.string(),
                                         "--scene", (dir / "scene.toml").string(), "--frames",
                                         std::to_string(kUploadFrames), "--scale", "8", "--out",
                                         (dir / "out").string(), "--link-latency-ms", "10"},
                                        dir, dir / "master.log");
    ASSERT_GT(master, 0);
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    ASSERT_GT(port, 0) << test::slurp(dir / "master.log");
    std::vector<pid_t> nodes =
        startNodesWithFault(dir, wallFile, port, kKilled, "kill@" + std::to_string(kKillFrame));
    EXPECT_EQ(test::waitFor(nodes[kKilled], 120s), 128 + SIGKILL) << test::slurp(dir / "node2.log");
    ASSERT_TRUE(test::waitForText(dir / "master.log", "node 2", 10s));
    // Its cache gone: the restarted node must fetch the whole bundle again.
    std::filesystem::remove_all(dir / ("cache" + std::to_string(kKilled)));
    pid_t restarted = startNode(dir, wallFile, port, kKilled, {}, "node2-restarted.log");
    ASSERT_GT(restarted, 0);

    const int masterRc = test::waitFor(master, 240s);
    const std::string log = test::slurp(dir / "master.log");
    EXPECT_EQ(masterRc, 0) << log;
    for (int id = 0; id < kNodes; ++id) {
        const pid_t pid = id == kKilled ? restarted : nodes[static_cast<size_t>(id)];
        EXPECT_EQ(test::waitFor(pid, 30s), 0) << "node " << id;
    }
    EXPECT_NE(log.find("node 2 rejoined"), std::string::npos) << log;
    // "node 2: scene upload done in T ms, while frames A..B ran": frames went on meanwhile.
    const std::string key = "node 2: scene upload done in ";
    const auto at = log.find(key);
    ASSERT_NE(at, std::string::npos) << log;
    const auto frames = log.find("while frames ", at);
    ASSERT_NE(frames, std::string::npos) << log;
    const std::string range = log.substr(frames + 13, 32);
    const long first = std::stol(range);
    const long last = std::stol(range.substr(range.find("..") + 2));
    std::cout << log.substr(at, log.find('\n', at) - at) << "\n";
    // 16 pieces of 256 KiB, one per admission slot (20 ms) at most: frames ran between them. A
    // bundle sent in one block (as at the join) would show first == last.
    EXPECT_GE(last - first, 2) << log;
    const std::string stats = test::slurp(dir / "out" / "stats.txt");
    for (int id = 0; id < kNodes; ++id) {
        if (id != kKilled) {
            EXPECT_EQ(framesIn(stats, id), kUploadFrames) << stats;
        }
    }
    EXPECT_GT(framesIn(stats, kKilled), kKillFrame) << stats;
}
