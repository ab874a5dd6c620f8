// End to end: speculum-master and six speculum-node processes on localhost, the default dome at
// 1/8 resolution, a few frames of the default scene (its objects move, so the mirror's map is
// redone, and for broadcast and split exchanged through the master, every frame). Every
// environment strategy of Koike §5.2 must give the very same tiles, and a producer that does not
// send its faces in time is named by the others, who make the faces themselves, within a bounded
// time: the run goes on.
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/display/render_settings.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

using namespace speculum;
using namespace std::chrono_literals;

namespace {

constexpr int kNodes = 6;
constexpr int kFrames = 3;
constexpr int kEnvRes = 64; // small faces: 32 KiB each; the test is about equality, not speed

struct ClusterRun {
    int masterRc = -1;
    std::string log;
    std::vector<int> nodeRcs;
    std::filesystem::path out;
};

ClusterRun runCluster(const std::string& name, const WallConfig& wall,
                      const std::vector<std::string>& masterArgs,
                      const std::vector<std::string>& nodeEnv = {}, int frames = kFrames,
                      int envRes = kEnvRes) {
    const auto [dir, wallFile, secretFile] = test::writeClusterFolder(name, wall);
    ClusterRun run;
    run.out = dir / "out";
    std::filesystem::remove_all(run.out);
    std::vector<std::string> args = {SPECULUM_MASTER_EXE,
                                     "--wall",
                                     wallFile.string(),
                                     "--frames",
                                     std::to_string(frames),
                                     "--scale",
                                     "8",
                                     "--env-res",
                                     std::to_string(envRes),
                                     "--out",
                                     run.out.string()};
    args.insert(args.end(), masterArgs.begin(), masterArgs.end());
    const pid_t master = test::spawnListening(args, dir, dir / "master.log");
    if (master <= 0) {
        ADD_FAILURE() << "cannot start " << SPECULUM_MASTER_EXE;
        return run;
    }
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    if (port <= 0) {
        ADD_FAILURE() << "the master wrote no port:\n" << test::slurp(dir / "master.log");
        test::waitFor(master, 1s);
        return run;
    }
    std::vector<pid_t> nodes;
    for (int id = 0; id < kNodes; ++id) {
        std::vector<std::string> env = {"LP_NUM_THREADS=1"};
        env.insert(env.end(), nodeEnv.begin(), nodeEnv.end());
        nodes.push_back(test::spawn(
            {SPECULUM_NODE_EXE, "--id", std::to_string(id), "--wall", wallFile.string(), "--master",
             "127.0.0.1:" + std::to_string(port), "--connect-timeout-ms", "20000"},
            test::nodeLog(dir, id), env));
    }
    run.masterRc = test::waitFor(master, 240s);
    run.log = test::slurp(dir / "master.log");
    for (int id = 0; id < kNodes; ++id) {
        run.nodeRcs.push_back(test::waitFor(nodes[static_cast<size_t>(id)], 60s));
        run.log +=
            "\n--- node " + std::to_string(id) + " ---\n" + test::slurp(test::nodeLog(dir, id));
    }
    return run;
}

WallConfig testWall() {
    WallConfig wall = defaultWall(); // the paper's dome
    wall.cluster.joinTimeoutMs = 60000;
    wall.cluster.frameTimeoutMs = 120000;
    return wall;
}

// Per node, the value of a metric in the last frame of out/stats.csv (-1 when absent).
std::map<int, double> lastFrameMetric(const std::filesystem::path& csv, const std::string& name) {
    std::map<int, double> values;
    std::ifstream in(csv);
    std::string line;
    std::getline(in, line); // header
    while (std::getline(in, line)) {
        std::vector<std::string> cells;
        std::stringstream row(line);
        for (std::string cell; std::getline(row, cell, ',');) {
            cells.push_back(cell);
        }
        if (cells.size() == 7 && cells[5] == name && std::stoi(cells[0]) == kFrames - 1) {
            values[std::stoi(cells[1])] = std::stod(cells[6]);
        }
    }
    return values;
}

// Every strategy in `strategies` (the first is the reference, "region") with the cube maps in
// `format`: the same tiles, and the exchanged faces carry the format's bytes.
void expectStrategiesAgree(const std::vector<std::string>& strategies, display::EnvFormat format) {
    const WallConfig wall = testWall();
    const std::string formatName = display::envFormatName(format);
    const double texelBytes = display::envTexelBytes(format);
    std::map<std::string, std::vector<ImageRGBA8>> tiles;
    for (const std::string& strategy : strategies) {
        SCOPED_TRACE(strategy);
        ClusterRun run = runCluster("EnvStrategyClusterGLTest-" + strategy + "-" + formatName, wall,
                                    {"--env-strategy", strategy, "--env-format", formatName});
        ASSERT_EQ(run.masterRc, 0) << run.log;
        for (int id = 0; id < kNodes; ++id) {
            EXPECT_EQ(run.nodeRcs[static_cast<size_t>(id)], 0) << "node " << id << "\n" << run.log;
        }
        for (int id = 0; id < kNodes; ++id) {
            auto tile = readImageRGBA8(run.out / "tiles" / ("node" + std::to_string(id) + ".png"));
            ASSERT_TRUE(tile) << tile.error().message;
            tiles[strategy].push_back(std::move(tile.value()));
        }
        const auto csv = run.out / "stats.csv";
        if (strategy == "broadcast" || strategy == "split") {
            // The scene moves: faces went through the master in the last frame too.
            const auto received = lastFrameMetric(csv, "exchange.bytes_received");
            ASSERT_EQ(received.size(), static_cast<size_t>(kNodes)) << test::slurp(csv);
            double total = 0.0;
            for (const auto& [node, bytes] : received) {
                total += bytes;
            }
            // Six faces of 64^2 texels for each of the five receivers (broadcast) or five of
            // six for each node (split), headers and tables besides (a few hundred bytes a
            // face, far less than the difference between the formats).
            EXPECT_GE(total, 5.0 * 6 * kEnvRes * kEnvRes * texelBytes) << test::slurp(csv);
            EXPECT_LT(total, 5.0 * 6 * kEnvRes * kEnvRes * (texelBytes + 1)) << test::slurp(csv);
            const auto faceBytes = lastFrameMetric(csv, "env.face_bytes");
            for (const auto& [node, bytes] : faceBytes) {
                EXPECT_EQ(bytes, kEnvRes * kEnvRes * texelBytes) << "node " << node;
            }
        }
        const auto mirrors = lastFrameMetric(csv, "env.mirrors");
        std::vector<int> mirrorTiles;
        for (const auto& [node, count] : mirrors) {
            if (count > 0) {
                mirrorTiles.push_back(node);
            }
        }
        // The default dome shows its mirror in one tile; that tile's equality below is what
        // proves the maps, so it must really show the mirror's reflection.
        ASSERT_FALSE(mirrorTiles.empty()) << "no tile of the default dome shows the mirror";
        if (strategy == "region") {
            // The region method marked and shaded texels: front-most mirror pixels reflect.
            const auto shaded = lastFrameMetric(csv, "env.marked_texels");
            for (int node : mirrorTiles) {
                EXPECT_GT(shaded.at(node), 0.0) << "tile " << node << " shows no reflection";
            }
        }
        if (strategy == "broadcast") {
            // The mirror tile rendered no face itself: its reflection came from the uploads
            // alone, so equal tiles mean the faces arrived intact.
            const auto rendered = lastFrameMetric(csv, "env.faces_rendered");
            for (int node : mirrorTiles) {
                if (node != 0) {
                    EXPECT_EQ(rendered.at(node), 0.0) << "tile " << node;
                }
            }
        }
    }
    // The tile that shows the mirror differs from a run without its map (the region run's
    // tiles against themselves would prove nothing): at least the mirror tile is not blank.
    for (int id = 0; id < kNodes; ++id) {
        EXPECT_GT(nonUniformFraction(tiles["region"][static_cast<size_t>(id)]), 0.05)
            << "tile " << id << " is nearly blank";
    }
    for (const std::string& strategy : strategies) {
        if (strategy == "region") {
            continue;
        }
        for (int id = 0; id < kNodes; ++id) {
            // The same renderer, the same inputs, the same llvmpipe: a map made elsewhere and
            // sent in the cube's own format (lossless) must shade to the same bytes. 0
            // differing pixels.
            EXPECT_TRUE(test::imagesMatch(
                tiles[strategy][static_cast<size_t>(id)], tiles["region"][static_cast<size_t>(id)],
                {0, 0, 0.0}, "env-" + strategy + "-" + formatName + "-node" + std::to_string(id)))
                << strategy << " vs region, tile " << id;
        }
    }
}

} // namespace

TEST(EnvStrategyClusterGLTest, AllStrategiesGiveTheSameImage) {
    expectStrategiesAgree({"region", "broadcast", "split", "local", "local_mirror_tiles"},
                          display::EnvFormat::Rgba16F);
}

// RGBA8 (sRGB8) cubes: the faces travel as their 4 stored bytes a texel and the tiles still
// equal the region method's. The strategies that exchange faces; local makes them as region
// full does.
TEST(EnvStrategyClusterGLTest, AllStrategiesGiveTheSameImageInRgba8) {
    expectStrategiesAgree({"region", "broadcast", "split"}, display::EnvFormat::Rgba8);
}

TEST(EnvStrategyClusterGLTest, SwitchingStrategyPerFrameGivesTheSameImage) {
    // The master may change strategy every frame; maps made by one strategy must serve the
    // next: region -> broadcast -> mirror tiles -> split -> region -> broadcast, the last frame
    // captured, against the region method throughout.
    const WallConfig wall = testWall();
    ClusterRun cycled = runCluster(
        "EnvStrategyClusterGLTest-cycle", wall,
        {"--env-strategy-cycle", "region,broadcast,local_mirror_tiles,split,region,broadcast"}, {},
        6);
    ClusterRun region = runCluster("EnvStrategyClusterGLTest-cycle-region", wall,
                                   {"--env-strategy", "region"}, {}, 6);
    ASSERT_EQ(cycled.masterRc, 0) << cycled.log;
    ASSERT_EQ(region.masterRc, 0) << region.log;
    for (int id = 0; id < kNodes; ++id) {
        const std::string tile = "node" + std::to_string(id) + ".png";
        auto a = readImageRGBA8(cycled.out / "tiles" / tile);
        auto b = readImageRGBA8(region.out / "tiles" / tile);
        ASSERT_TRUE(a && b);
        // As above: the same inputs shade to the same bytes, 0 differing pixels.
        EXPECT_TRUE(test::imagesMatch(a.value(), b.value(), {0, 0, 0.0},
                                      "env-cycle-node" + std::to_string(id)));
    }
}

TEST(EnvStrategyClusterGLTest, StalledPeerTimesOut) {
    WallConfig wall = testWall();
    constexpr int kTimeoutMs = 2000;
    wall.cluster.exchangeTimeoutMs = kTimeoutMs;
    const auto start = std::chrono::steady_clock::now();
    // Node 0 produces every face under broadcast; the hook makes it sleep instead of sending.
    ClusterRun run =
        runCluster("EnvStrategyClusterGLTest-stall", wall, {"--env-strategy", "broadcast"},
                   {"SPECULUM_TEST_STALL_FACES=0:" + std::to_string(4 * kTimeoutMs)});
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    // The stall costs the others time, not the show: they name the missing face and its
    // producer, make the faces themselves, and the run completes (the stalled producer is
    // dropped once past the node timeout).
    EXPECT_EQ(run.masterRc, 0) << run.log;
    EXPECT_NE(run.log.find("timed out after 2000 ms waiting for mirror 0 face 0 from node 0"),
              std::string::npos)
        << run.log;
    EXPECT_NE(run.log.find("rendering them here"), std::string::npos) << run.log;
    for (int id = 0; id < kNodes; ++id) {
        EXPECT_GE(run.nodeRcs[static_cast<size_t>(id)], 0) << "node " << id << " hung";
    }
    // Join and startup take a few seconds; the stall itself must end the run within a few
    // timeouts, not at the 120 s frame deadline.
    EXPECT_LT(elapsed, 60.0) << run.log;
    std::cout << "stalled producer: master exit " << run.masterRc << " after " << elapsed << " s\n";
}

// A node that stops reading while the master relays it faces (frozen, or hostile) must not hold
// the master: 1024^2 RGBA16F faces are 8 MiB each, five of them far more than the sockets
// buffer, so the master's send to the stalled node stops making progress. It drops that node
// after the node timeout, names why, and the run completes. Before the send had its stall
// timeout the master waited in that send for as long as the node slept.
TEST(EnvStrategyClusterGLTest, AReceiverThatStopsReadingIsDroppedNotWaitedFor) {
    WallConfig wall = testWall();
    constexpr int kTimeoutMs = 2000;
    wall.cluster.exchangeTimeoutMs = kTimeoutMs;
    wall.cluster.nodeTimeoutMs = kTimeoutMs;
    const auto start = std::chrono::steady_clock::now();
    // Under split node 3 renders face 3; the hook makes it sleep instead of sending it, and it
    // reads nothing meanwhile.
    ClusterRun run = runCluster(
        "EnvStrategyClusterGLTest-frozen-receiver", wall, {"--env-strategy", "split"},
        {"SPECULUM_TEST_STALL_FACES=3:" + std::to_string(10 * kTimeoutMs)}, kFrames, 1024);
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(run.masterRc, 0) << run.log;
    EXPECT_NE(run.log.find("dropping node 3"), std::string::npos) << run.log;
    EXPECT_NE(run.log.find("the peer took no bytes for 2000 ms (not reading"), std::string::npos)
        << run.log;
    for (int id = 0; id < kNodes; ++id) {
        EXPECT_GE(run.nodeRcs[static_cast<size_t>(id)], 0) << "node " << id << " hung";
    }
    // The sleep is 20 s; the master must be done with node 3 long before it wakes.
    EXPECT_LT(elapsed, 60.0) << run.log;
    std::cout << "frozen receiver: master exit " << run.masterRc << " after " << elapsed << " s\n";
}
