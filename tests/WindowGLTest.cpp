// The windowed node (--window --monitor N --fullscreen) on a headless X server: a master and two
// nodes, node 1 in a GLFW window, node 0 headless. The window's pixels, read back from the X
// server (xwd of the root window) while the run is presenting, must equal the tile the master
// captured from the same node. The scene is static, so every presented frame is the last one.
// Monitor 0 on Xvfb; monitor 1 of two on Xorg's dummy driver (Xvfb gives GLFW one monitor).
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <csignal>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <sys/wait.h>
#include <thread>
#include <utility>
#include <unistd.h>

using namespace speculum;
using namespace std::chrono_literals;
namespace fs = std::filesystem;

namespace {

constexpr int kTileWidth = 256;
constexpr int kTileHeight = 192;

bool onPath(const char* program) {
    return std::system(("command -v " + std::string(program) + " >/dev/null 2>&1").c_str()) == 0;
}

std::string which(const char* program) {
    for (const char* dir : {"/usr/bin/", "/usr/local/bin/", "/bin/"}) {
        if (access((std::string(dir) + program).c_str(), X_OK) == 0) {
            return std::string(dir) + program;
        }
    }
    return program;
}

std::uint32_t bigEndian32(const std::string& bytes, std::size_t at) {
    auto b = [&](std::size_t i) {
        return static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[at + i]));
    };
    return (b(0) << 24) | (b(1) << 16) | (b(2) << 8) | b(3);
}

// An xwd dump (X Window Dump, format version 7, ZPixmap, 24/32 bits per pixel TrueColor) as
// RGBA8. Every size in the header is checked against the file before anything is allocated.
Expected<ImageRGBA8> readXwd(const fs::path& file) {
    const std::string bytes = test::slurp(file);
    constexpr std::size_t kHeaderFields = 25;
    if (bytes.size() < kHeaderFields * 4) {
        return makeError("readXwd: " + file.string() + " is shorter than an xwd header");
    }
    std::uint32_t h[kHeaderFields];
    for (std::size_t i = 0; i < kHeaderFields; ++i) {
        h[i] = bigEndian32(bytes, i * 4);
    }
    const std::uint32_t headerSize = h[0], version = h[1], format = h[2], width = h[4],
                        height = h[5], byteOrder = h[7], bitsPerPixel = h[11], bytesPerLine = h[12],
                        redMask = h[14], greenMask = h[15], blueMask = h[16], colors = h[19];
    if (version != 7 || format != 2 || (bitsPerPixel != 32 && bitsPerPixel != 24)) {
        return makeError("readXwd: " + file.string() + ": not a version-7 ZPixmap of 24/32 bpp");
    }
    if (headerSize < kHeaderFields * 4 || headerSize > 4096 || width == 0 || height == 0 ||
        width > 16384 || height > 16384 || colors > 65536 ||
        bytesPerLine < width * (bitsPerPixel / 8)) {
        return makeError("readXwd: " + file.string() + ": header out of range");
    }
    const std::size_t offset = headerSize + std::size_t(colors) * 12;
    if (bytes.size() < offset + std::size_t(bytesPerLine) * height) {
        return makeError("readXwd: " + file.string() + " is shorter than its header says");
    }
    auto channel = [](std::uint32_t pixel, std::uint32_t mask) {
        int shift = 0;
        while (mask && !(mask & 1u)) {
            mask >>= 1;
            ++shift;
        }
        return static_cast<std::uint8_t>(((pixel >> shift) & mask) * 255u / (mask ? mask : 1u));
    };
    ImageRGBA8 image;
    image.width = static_cast<int>(width);
    image.height = static_cast<int>(height);
    image.pixels.resize(std::size_t(width) * height * 4);
    const std::size_t step = bitsPerPixel / 8;
    for (std::uint32_t y = 0; y < height; ++y) {
        for (std::uint32_t x = 0; x < width; ++x) {
            const auto* p = reinterpret_cast<const unsigned char*>(bytes.data() + offset +
                                                                   y * bytesPerLine + x * step);
            std::uint32_t pixel = 0;
            for (std::size_t i = 0; i < step; ++i) {
                pixel |= std::uint32_t(p[i]) << (8 * (byteOrder == 0 ? i : step - 1 - i));
            }
            std::uint8_t* out = &image.pixels[(std::size_t(y) * width + x) * 4];
            out[0] = channel(pixel, redMask);
            out[1] = channel(pixel, greenMask);
            out[2] = channel(pixel, blueMask);
            out[3] = 255;
        }
    }
    return image;
}

ImageRGBA8 crop(const ImageRGBA8& image, int x0, int y0, int width, int height) {
    ImageRGBA8 out;
    out.width = width;
    out.height = height;
    out.pixels.resize(std::size_t(width) * height * 4);
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            for (int c = 0; c < 4; ++c) {
                out.pixels[(std::size_t(y) * width + x) * 4 + c] =
                    image.pixels[(std::size_t(y + y0) * image.width + (x + x0)) * 4 + c];
            }
        }
    }
    return out;
}

int freeDisplay() {
    // A display number of our own: test processes may run at once (ctest -j).
    for (int n = 90 + getpid() % 400; n < 990; ++n) {
        if (!fs::exists("/tmp/.X11-unix/X" + std::to_string(n)) &&
            !fs::exists("/tmp/.X" + std::to_string(n) + "-lock")) {
            return n;
        }
    }
    return 989;
}

// One X server for a test, stopped (and waited for) when it goes out of scope: Xvfb (one
// monitor per screen as GLFW counts them: one RandR output), or Xorg with the dummy driver and
// two RandR outputs side by side, the only headless server here on which GLFW sees two monitors.
class XServer {
public:
    static XServer xvfb(const fs::path& dir, const std::string& screen) {
        XServer x;
        x.mPid = test::spawn(
            {which("Xvfb"), x.display(), "-nolisten", "tcp", "-noreset", "-screen", "0", screen},
            dir / "xvfb.log");
        x.waitForSocket();
        return x;
    }
    // Two outputs of width x height, DUMMY1 right of DUMMY0.
    static XServer twoMonitors(const fs::path& dir, int width, int height) {
        XServer x;
        const std::string mode = std::to_string(width) + "x" + std::to_string(height);
        std::ofstream(dir / "xorg.conf")
            << "Section \"Device\"\n  Identifier \"dummy\"\n  Driver \"dummy\"\n  VideoRam 65536\n"
            << "  Option \"Monitor-DUMMY0\" \"m\"\n  Option \"Monitor-DUMMY1\" \"m\"\nEndSection\n"
            << "Section \"Monitor\"\n  Identifier \"m\"\n  HorizSync 5.0-1000.0\n"
            << "  VertRefresh 5.0-200.0\n  Modeline \"" << mode << "\" 4.00 " << width << " "
            << width + 16 << " " << width + 40 << " " << width + 64 << " " << height << " "
            << height + 3 << " " << height + 7 << " " << height + 10 << "\nEndSection\n"
            << "Section \"Screen\"\n  Identifier \"s\"\n  Device \"dummy\"\n  Monitor \"m\"\n"
            << "  DefaultDepth 24\n  SubSection \"Display\"\n    Depth 24\n    Modes \"" << mode
            << "\"\n    Virtual " << 2 * width << " " << height
            << "\n  EndSubSection\nEndSection\n";
        x.mPid =
            test::spawn({which("Xorg"), x.display(), "-config", (dir / "xorg.conf").string(),
                         "-noreset", "-nolisten", "tcp", "-logfile", (dir / "xorg.log").string()},
                        dir / "xorg.out");
        x.waitForSocket();
        if (x.mReady) {
            // The dummy driver brings DUMMY1 up only when given a mode, and reports it connected
            // only after a full probe (plain xrandr): GLFW reads the cached state.
            pid_t xrandr = test::spawn({"/bin/sh", "-c",
                                        "xrandr --addmode DUMMY1 " + mode +
                                            " && xrandr --output DUMMY1 --mode " + mode +
                                            " --right-of DUMMY0 && xrandr >/dev/null"},
                                       dir / "xrandr.log", {"DISPLAY=" + x.display()});
            x.mReady = test::waitFor(xrandr, 20s) == 0;
        }
        return x;
    }
    XServer(XServer&& other) noexcept
        : mDisplay(other.mDisplay), mPid(std::exchange(other.mPid, -1)), mReady(other.mReady) {}
    XServer(const XServer&) = delete;
    ~XServer() {
        if (mPid > 0) {
            kill(mPid, SIGTERM);
            (void)test::waitFor(mPid, 10s);
        }
    }
    bool ready() const { return mReady; }
    std::string display() const { return ":" + std::to_string(mDisplay); }

private:
    XServer() = default;
    void waitForSocket() {
        const fs::path socket = "/tmp/.X11-unix/X" + std::to_string(mDisplay);
        for (int i = 0; i < 200 && mPid > 0 && !fs::exists(socket); ++i) {
            std::this_thread::sleep_for(50ms);
        }
        mReady = mPid > 0 && fs::exists(socket);
    }

    int mDisplay = freeDisplay();
    pid_t mPid = -1;
    bool mReady = false;
};

// A scene with nothing moving and one camera pose: every frame renders the same pixels.
std::string staticScene() {
    return R"([scene]
name = "static"
fps = 30
[sky]
type = "procedural"
[[material]]
name = "floor"
type = "checker"
color = [0.8, 0.8, 0.78]
color2 = [0.2, 0.25, 0.3]
[[material]]
name = "red"
color = [0.8, 0.2, 0.15]
[[material]]
name = "chrome"
type = "mirror"
[[object]]
name = "floor"
mesh = "checker_floor"
size = [20.0, 0.0, 20.0]
material = "floor"
[[object]]
name = "ball"
mesh = "sphere"
radius = 0.6
material = "chrome"
position = [0.3, 0.6, -1.0]
[[object]]
name = "box"
mesh = "box"
size = [0.6, 0.6, 0.6]
material = "red"
position = [-1.0, 0.3, -1.5]
[[camera]]
time = 0.0
position = [0.0, 1.0, 3.0]
pitch_deg = -8.0
)";
}

// Two 256x192 tiles side by side on a planar screen.
WallConfig twoTileWall() {
    WallConfig wall = planarWall();
    wall.name = "window-test";
    wall.columns = 2;
    wall.rows = 1;
    wall.tileWidth = kTileWidth;
    wall.tileHeight = kTileHeight;
    wall.overlapX = 26;
    wall.overlapY = 0;
    wall.projectors.resize(2);
    wall.planar.width = 2.0;
    wall.planar.height = 2.0 * wall.totalHeight() / wall.totalWidth();
    wall.cluster.joinTimeoutMs = 60000;
    return wall;
}

// A master and the two nodes of twoTileWall(), node 1 in a fullscreen window on `monitor` of
// `x`; screenshots of the root window while the run presents. Returns the steady screenshot.
std::optional<ImageRGBA8> runWindowed(const std::string& name, const XServer& x, int monitor) {
    const auto [dir, wallFile, secretFile] = test::writeClusterFolder(name, twoTileWall());
    fs::remove_all(dir / "out");
    std::ofstream(dir / "scene.toml") << staticScene();
    pid_t master = test::spawnListening({SPECULUM_MASTER_EXE, "--wall", wallFile.string(),
                                         "--scene", (dir / "scene.toml").string(), "--frames", "60",
                                         // Paced: unpaced, 60 static frames can be over before
                                         // two screenshots are taken.
                                         "--fps", "20", "--out", (dir / "out").string()},
                                        dir, dir / "master.log");
    EXPECT_GT(master, 0);
    const int port = test::waitForPortFile(test::portFile(dir), 10s);
    EXPECT_GT(port, 0) << test::slurp(dir / "master.log");
    if (master <= 0 || port <= 0) {
        return std::nullopt;
    }
    const std::string at = "127.0.0.1:" + std::to_string(port);
    std::vector<pid_t> nodes{
        test::spawn({SPECULUM_NODE_EXE, "--id", "0", "--wall", wallFile.string(), "--master", at},
                    test::nodeLog(dir, 0), {"LP_NUM_THREADS=1"}),
        test::spawn({SPECULUM_NODE_EXE, "--id", "1", "--wall", wallFile.string(), "--master", at,
                     "--window", "--monitor", std::to_string(monitor), "--fullscreen"},
                    test::nodeLog(dir, 1), {"LP_NUM_THREADS=1", "DISPLAY=" + x.display()})};

    // Screenshots while the run presents: the first that is not blank and equals the next one
    // is the window's steady content (a frame is presented only after the barrier released it).
    std::optional<ImageRGBA8> screenshot;
    std::optional<ImageRGBA8> previous;
    int masterRc = -1;
    for (int attempt = 0; attempt < 400 && !screenshot; ++attempt) {
        int status = 0;
        if (waitpid(master, &status, WNOHANG) == master) {
            masterRc = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
            master = -1;
            break;
        }
        const fs::path dump = dir / "root.xwd";
        pid_t xwd = test::spawn(
            {which("xwd"), "-root", "-silent", "-display", x.display(), "-out", dump.string()},
            dir / "xwd.log");
        if (test::waitFor(xwd, 20s) != 0) {
            continue;
        }
        auto shot = readXwd(dump);
        EXPECT_TRUE(shot) << shot.error().message;
        if (!shot) {
            break;
        }
        if (nonUniformFraction(*shot) > 0.15) {
            if (previous && previous->pixels == shot->pixels) {
                screenshot = *shot;
            }
            previous = *shot;
        }
        std::this_thread::sleep_for(100ms);
    }
    if (master > 0) {
        masterRc = test::waitFor(master, 240s);
    }
    EXPECT_EQ(masterRc, 0) << test::slurp(dir / "master.log");
    test::expectNodesExitZero(nodes, dir, 30s);
    EXPECT_TRUE(screenshot) << "the window never showed a steady, non-blank image while the run "
                               "presented (node 1's log:\n"
                            << test::slurp(test::nodeLog(dir, 1)) << ")";
    if (screenshot) {
        EXPECT_TRUE(writeImage(*screenshot, dir / "window-screenshot.png"));
    }
    return screenshot;
}

// Exact: the node blits its tile's sRGB bytes 1:1 into the window (no scaling, no conversion:
// GL_FRAMEBUFFER_SRGB is off for the default framebuffer) and the X server's 24-bit TrueColor
// visual keeps 8 bits a channel, so a single differing pixel is a real fault (wrong frame,
// flipped or offset blit, wrong monitor, a frame shown before the barrier).
constexpr test::GoldenLimits kExact{0, 0, 0.0};

} // namespace

TEST(WindowGLTest, WindowedNodeShowsItsTileBehindTheBarrier) {
    if (!onPath("Xvfb") || !onPath("xwd")) {
        GTEST_SKIP() << "Xvfb or xwd not installed (Debian: xvfb, x11-apps; "
                        "deploy/install-deps.sh installs them)";
    }
    const fs::path dir = test::outputDir("WindowGLTest");
    XServer x =
        XServer::xvfb(dir, std::to_string(kTileWidth) + "x" + std::to_string(kTileHeight) + "x24");
    ASSERT_TRUE(x.ready()) << "Xvfb did not start:\n" << test::slurp(dir / "xvfb.log");
    auto screenshot = runWindowed("WindowGLTest", x, 0);
    ASSERT_TRUE(screenshot);
    ASSERT_EQ(screenshot->width, kTileWidth);
    ASSERT_EQ(screenshot->height, kTileHeight);
    auto tile = readImageRGBA8(dir / "out" / "tiles" / "node1.png");
    ASSERT_TRUE(tile) << tile.error().message;
    auto match = test::imagesMatch(*screenshot, *tile, kExact, "window-vs-headless-tile");
    EXPECT_TRUE(match);
    std::cout << match.message() << "\n";
}

TEST(WindowGLTest, MonitorOnePicksTheSecondMonitor) {
    if (geteuid() != 0 || !onPath("Xorg") || !onPath("xrandr") || !onPath("xwd") ||
        !fs::exists("/usr/lib/xorg/modules/drivers/dummy_drv.so")) {
        GTEST_SKIP() << "needs root, Xorg with the dummy driver, xrandr and xwd (Debian: "
                        "xserver-xorg-core, xserver-xorg-video-dummy, x11-xserver-utils, "
                        "x11-apps): Xvfb gives GLFW one monitor only";
    }
    const fs::path dir = test::outputDir("WindowGLTest-monitor1");
    XServer x = XServer::twoMonitors(dir, kTileWidth, kTileHeight);
    ASSERT_TRUE(x.ready()) << "Xorg (dummy) did not start with two outputs:\n"
                           << test::slurp(dir / "xorg.log") << test::slurp(dir / "xrandr.log");
    auto screenshot = runWindowed("WindowGLTest-monitor1", x, 1);
    ASSERT_TRUE(screenshot);
    ASSERT_EQ(screenshot->width, 2 * kTileWidth);
    ASSERT_EQ(screenshot->height, kTileHeight);
    auto tile = readImageRGBA8(dir / "out" / "tiles" / "node1.png");
    ASSERT_TRUE(tile) << tile.error().message;
    // Monitor 1 is the right half of the root window; the left (monitor 0) stays black.
    auto match = test::imagesMatch(crop(*screenshot, kTileWidth, 0, kTileWidth, kTileHeight), *tile,
                                   kExact, "monitor1-vs-headless-tile");
    EXPECT_TRUE(match);
    std::cout << match.message() << "\n";
    const ImageRGBA8 left = crop(*screenshot, 0, 0, kTileWidth, kTileHeight);
    long lit = 0;
    for (std::size_t i = 0; i < left.pixels.size(); i += 4) {
        lit += (left.pixels[i] | left.pixels[i + 1] | left.pixels[i + 2]) != 0;
    }
    EXPECT_EQ(lit, 0) << "the window also drew on monitor 0";
}

TEST(WindowGLTest, MonitorThatDoesNotExistIsRefusedNamingTheCount) {
    if (!onPath("Xvfb")) {
        GTEST_SKIP() << "Xvfb not installed (Debian: xvfb; deploy/install-deps.sh installs it)";
    }
    const fs::path dir = test::outputDir("WindowGLTest-monitor");
    XServer x = XServer::xvfb(dir, "320x240x24");
    ASSERT_TRUE(x.ready()) << "Xvfb did not start:\n" << test::slurp(dir / "xvfb.log");
    std::ofstream(dir / "cluster.secret") << "speculum-test-secret-0123456789";
    fs::permissions(dir / "cluster.secret", fs::perms::owner_read | fs::perms::owner_write);
    WallConfig wall = planarWall().scaledDown(8);
    wall.cluster.secretFile = dir / "cluster.secret";
    std::ofstream(dir / "wall.toml") << wallConfigToToml(wall);
    pid_t node = test::spawn({SPECULUM_NODE_EXE, "--wall", (dir / "wall.toml").string(), "--window",
                              "--monitor", "1", "--connect-timeout-ms", "100"},
                             dir / "node.log", {"DISPLAY=" + x.display()});
    const int rc = test::waitFor(node, 30s);
    const std::string log = test::slurp(dir / "node.log");
    EXPECT_NE(rc, 0) << log;
    EXPECT_NE(log.find("monitor 1 does not exist (1 connected)"), std::string::npos) << log;
}
