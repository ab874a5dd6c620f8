// speculum-node: one renderer node (one projector). Thin: options -> speculum::node.
#include "speculum/cli/program_options.h"
#include "speculum/common/wall.h"
#include "speculum/node/node.h"
#include "speculum/warpboard/board_tool.h"

#include <CLI/CLI.hpp>
#include <csignal>
#include <iostream>
#include <spdlog/spdlog.h>

int main(int argc, char** argv) {
    // First: a Ctrl-C in any phase (GL start-up, connecting, join, frames) ends the node with 130.
    struct sigaction sa {};
    sa.sa_handler = [](int) { speculum::node::requestNodeStop(); };
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);
    std::signal(SIGPIPE, SIG_IGN);
    CLI::App app{"Speculum renderer node: renders one tile of the wall for the master"};
    speculum::cli::ProgramOptions programOptions(app, "speculum-node");
    speculum::node::NodeOptions opt;
    std::filesystem::path wallFile;
    std::string master = "";
    app.add_option("--id", opt.nodeId, "This node's projector id (0-based, row-major)")
        ->check(CLI::Range(0, 255));
    app.add_option("--wall", wallFile,
                   "Wall config (TOML) naming the cluster secret file and the master's address; "
                   "default: the built-in paper wall");
    app.add_option("--master", master, "Master host[:port], overriding the wall config");
    app.add_option("--cache-dir", opt.cacheDir, "Keep received scenes here by content hash");
    app.add_option("--write-tiles", opt.writeTilesDir, "Also write captured tiles here (PNG)");
    int connectTimeoutMs = 30000;
    app.add_option("--connect-timeout-ms", connectTimeoutMs, "Give up connecting after this");
    app.add_flag("--window", opt.window, "Render to a GLFW window instead of headless EGL");
    app.add_option("--monitor", opt.windowOptions.monitor, "Monitor index for --window");
    app.add_flag("--fullscreen", opt.windowOptions.fullscreen, "Full screen on that monitor");
    bool noReconnect = false;
    app.add_flag("--no-reconnect", noReconnect,
                 "Exit 4 when the master is lost instead of showing black and reconnecting "
                 "(one-shot scripts)");
    int reconnectWindowMs = static_cast<int>(opt.reconnectWindow.count());
    app.add_option("--reconnect-window-ms", reconnectWindowMs,
                   "How long a node that lost its master keeps trying to reach one (backoff 250 ms "
                   "doubling to 5 s)")
        ->capture_default_str()
        ->check(CLI::Range(0, 24 * 3600 * 1000));
    app.add_flag("--null-render", opt.nullRender,
                 "Render nothing, no GL: answer every FRAME at once (drives the master with many "
                 "nodes on one machine, e.g. deploy/bench-scale.sh)");
    std::vector<std::string> faults;
    app.add_option("--fault", faults,
                   "Inject a fault (tests, demos): kill@FRAME, drop@FRAME, delay:MS@FRAME, "
                   "stall-link:MS@FRAME, corrupt@FRAME; repeatable");

    speculum::node::OfflineRender offline;
    bool reference = false;
    int tile = -1;
    app.add_flag("--render-reference", reference,
                 "No master: render the whole wall through one frustum (or --tile) to --out");
    app.add_option("--tile", tile, "With --render-reference: render this tile instead")
        ->default_str("the whole wall");
    app.add_option("--scene", offline.sceneFile, "With --render-reference: scene file");
    app.add_option("--scale", offline.scaleDivisor, "With --render-reference: divide pixel sizes")
        ->check(CLI::Range(1, 64));
    app.add_option("--frame", offline.frame, "With --render-reference: frame number");
    app.add_option("--out", offline.output, "With --render-reference: output image");
    std::string region = speculum::display::regionModeName(offline.settings.region);
    app.add_option("--region", region,
                   "With --render-reference: " + speculum::display::regionModeList());
    app.add_option("--env-res", offline.settings.envResolution,
                   "With --render-reference: cube face size")
        ->check(
            CLI::Range(speculum::display::kMinEnvResolution, speculum::display::kMaxEnvResolution));
    bool boardInfo = false;
    std::filesystem::path boardUpload;
    std::string boardSpec;
    bool boardForce = false;
    bool boardTopDown = false;
    int boardWaitMs = 1000;
    app.add_flag("--board-info", boardInfo,
                 "Print identify, firmware, capabilities and stored table hashes of the USB warp "
                 "board(s) --board names (default: this --id's warp_output in --wall, else every "
                 "board with the reference ids) and exit");
    app.add_option("--board-upload", boardUpload,
                   "Upload a warp table (PFM) and the colour files beside it to the board and "
                   "exit, without a show")
        ->check(CLI::ExistingFile);
    app.add_option("--board", boardSpec,
                   "With --board-info / --board-upload: usb:VVVV:PPPP[:serial=S][:port=B-P.P]");
    app.add_flag("--board-force", boardForce,
                 "With --board-upload: send the tables even if the board already holds them");
    app.add_flag("--board-top-down", boardTopDown,
                 "With --board-upload: the PFM stores its top row first (calibration_rows)");
    app.add_option("--board-wait-ms", boardWaitMs, "How long to wait for a board to enumerate")
        ->capture_default_str()
        ->check(CLI::Range(0, 60000));
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    if (auto s = programOptions.applyLogLevel(); !s) {
        spdlog::error("{}", s.error().message);
        return 1;
    }

    if (boardInfo || !boardUpload.empty()) {
        // 10: the board command failed (no board, USB error, refused upload).
        constexpr int kBoardFailed = 10;
        auto selector = speculum::warpboard::selectBoard(boardSpec, wallFile, opt.nodeId);
        if (!selector) {
            spdlog::error("{}", selector.error().message);
            return 1;
        }
        const auto wait = std::chrono::milliseconds(boardWaitMs);
        auto s = boardInfo ? speculum::warpboard::printBoardInfo(*selector, wait, std::cout)
                           : speculum::warpboard::uploadBoardTables(
                                 *selector, boardUpload, boardTopDown, boardForce, wait, std::cout);
        if (!s) {
            spdlog::error("{}", s.error().message);
            return kBoardFailed;
        }
        return 0;
    }

    if (reference) {
        auto mode = speculum::display::parseRegionMode(region);
        if (!mode) {
            spdlog::error("{}", mode.error().message);
            return 1;
        }
        offline.settings.region = *mode;
        offline.wallFile = wallFile;
        offline.tileId = tile;
        if (offline.output.empty()) {
            spdlog::error("--render-reference needs --out FILE");
            return 1;
        }
        if (auto s = speculum::node::renderOffline(offline); !s) {
            spdlog::error("{}", s.error().message);
            return 1;
        }
        return 0;
    }

    auto wall = wallFile.empty() ? speculum::Expected<speculum::WallConfig>(speculum::defaultWall())
                                 : speculum::loadWallConfig(wallFile);
    if (!wall) {
        spdlog::error("{}", wall.error().message);
        return 1;
    }
    opt.secretFile = wall->resolve(wall->cluster.secretFile);
    opt.calibrationDir = wallFile.empty() ? std::filesystem::path(".") : wallFile.parent_path();
    opt.masterHost =
        wall->cluster.listenAddress == "0.0.0.0" ? "127.0.0.1" : wall->cluster.listenAddress;
    opt.masterPort = wall->cluster.port;
    if (!master.empty()) {
        auto colon = master.rfind(':');
        if (colon != std::string::npos) {
            try {
                opt.masterPort = std::stoi(master.substr(colon + 1));
            } catch (const std::exception&) {
                spdlog::error("--master {}: the port is not a number", master);
                return 1;
            }
            opt.masterHost = master.substr(0, colon);
        } else {
            opt.masterHost = master;
        }
    }
    opt.connectTimeout = std::chrono::milliseconds(connectTimeoutMs);
    opt.reconnectWindow = std::chrono::milliseconds(noReconnect ? 0 : reconnectWindowMs);
    for (const std::string& text : faults) {
        auto fault = speculum::node::parseNodeFault(text);
        if (!fault) {
            spdlog::error("--fault: {}", fault.error().message);
            return 1;
        }
        opt.faults.push_back(*fault);
    }

    opt.windowOptions.width = wall->tileWidth;
    opt.windowOptions.height = wall->tileHeight;
    return speculum::node::runNode(opt);
}
