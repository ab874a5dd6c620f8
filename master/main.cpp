// speculum-master: drives the cluster. Thin: options -> speculum::master.
#include "speculum/master/master.h"

#include "speculum/cli/program_options.h"

#include <CLI/CLI.hpp>

#include "speculum/common/wall.h"
#include "speculum/protocol/link_shaper.h"

#include <fstream>
#include <optional>
#include <iostream>

int main(int argc, char** argv) {
    // First: a Ctrl-C while the wall and scene load must end the run too.
    speculum::master::installStopSignals();
    CLI::App app{"Speculum master: sends the scene and camera to the renderer nodes"};
    speculum::cli::ProgramOptions programOptions(app, "speculum-master");
    speculum::master::MasterOptions opt;
    app.add_option("--wall", opt.wallFile, "Wall config (TOML); default: the built-in paper wall");
    app.add_option("--scene", opt.sceneFile, "Scene (TOML); default: the built-in scene");
    app.add_option("--frames", opt.frames, "Frames to render along the camera path")
        ->check(CLI::Range(1, 1000000));
    app.add_option("--scale", opt.scaleDivisor, "Divide every pixel size (reduced resolution)")
        ->check(CLI::Range(1, 64));
    app.add_option("--out", opt.outDir, "Output folder for tiles, wall.png and stats");
    bool noCapture = false;
    app.add_flag("--no-capture", noCapture, "Do not fetch tiles or write wall.png");
    app.add_option("--port", opt.portOverride, "Listen on this port (0: any free port)")
        ->check(CLI::Range(0, 65535))
        ->default_str("the wall's [cluster] port");
    app.add_option("--port-file", opt.portFile, "Write the listening port to this file");
    std::string renderFile;
    app.add_option("--render", renderFile,
                   "Run config: a TOML file with a [render] table (quality, env_strategy, region, "
                   "env_resolution, force_env_update, env_shader_cost, region_sample_step, "
                   "env_format, env_filter, warp_mesh); flags given override it");
    std::string quality;
    app.add_option("--quality", quality,
                   "Accuracy/time preset: " + speculum::display::qualityPresetList() +
                       " (README, \"Accuracy versus time\"): its settings, then the --render "
                       "file's explicit keys and the flags below override them");
    std::string region = speculum::display::regionModeName(opt.render.region);
    app.add_option("--region", region,
                   "Environment-map region granularity: " + speculum::display::regionModeList() +
                       " (full: no region, all six faces, strategy 3)");
    app.add_option("--env-res", opt.render.envResolution,
                   "Cube environment map face size in texels")
        ->check(
            CLI::Range(speculum::display::kMinEnvResolution, speculum::display::kMaxEnvResolution));
    std::string envFormat = speculum::display::envFormatName(opt.render.envFormat);
    app.add_option("--env-format", envFormat,
                   "Cube map texel format: " + speculum::display::envFormatList() +
                       " (rgba8: sRGB-encoded, radiance above 1 clips, half the bytes)");
    std::string envFilter = speculum::display::envFilterName(opt.render.envFilter);
    app.add_option("--env-filter", envFilter,
                   "Cube map sampling: " + speculum::display::envFilterList() +
                       " (mipmap: full mip chain, trilinear; the region method then marks each "
                       "lookup's LOD footprint, identified at the full rate)");
    app.add_flag("--force-env-update", opt.render.forceEnvUpdate,
                 "Redo region and map every frame even if nothing changed (benchmarking)");
    app.add_option("--warp-mesh", opt.render.warpMesh,
                   "Warp pass: 0 applies the table per projector pixel; 8, 16, 32 or 64 draws it "
                   "as a mesh with a vertex every N pixels (on llvmpipe at most ~18 % cheaper; "
                   "adds the error README 'Calibration accuracy versus time' measures)");
    std::string strategy = speculum::display::envStrategyName(opt.render.envStrategy);
    app.add_option(
        "--env-strategy", strategy,
        "Who keeps the mirrors' maps current (Koike 5.2): " + speculum::display::envStrategyList() +
            " (broadcast/split exchange faces through the master; auto: the cost model picks from "
            "measured inputs)");
    std::vector<std::string> cycle;
    // Hidden (empty group): a test hook, not a way to run a wall.
    app.add_option("--env-strategy-cycle", cycle,
                   "Test hook: frame k runs the k-th (mod count) of these strategies")
        ->delimiter(',')
        ->group("");
    std::string linkRate;
    app.add_option("--link-rate", linkRate,
                   "Shape every cluster link to this many bits/s, e.g. 100M, 1G, 0 = unlimited "
                   "(default: the wall's [cluster] link_rate_bps)");
    int linkLatencyMs = -1;
    app.add_option("--link-latency-ms", linkLatencyMs,
                   "One-way latency per message on every cluster link (default: the wall's "
                   "[cluster] link_latency_ms)")
        ->check(CLI::Range(0, 10000))
        ->default_str("the wall's");
    std::vector<std::string> faults;
    app.add_option("--fault", faults,
                   "Fault injection (tests, demos): drop:NODE@FRAME drops that node's link at the "
                   "start of FRAME; repeatable");
    int joinTimeoutMs = 0;
    app.add_option("--join-timeout-ms", joinTimeoutMs,
                   "How long to wait for every node to join (default: the wall's [cluster] "
                   "join_timeout_ms, itself max(30000, 1500 x nodes) when unset)")
        ->check(CLI::Range(1, 24 * 3600 * 1000));
    std::string timeMode = "offline";
    app.add_option("--time", timeMode,
                   "Animation time: offline (frame / scene fps, deterministic) or live (the "
                   "master's clock since the first frame; frames paced to --fps, default the "
                   "scene's fps)")
        ->check(CLI::IsMember({"offline", "live"}))
        ->capture_default_str();
    app.add_option("--fps", opt.paceFps,
                   "Pace frames to this rate: FRAME k not before start + k / fps (default: "
                   "unpaced offline, the scene's fps live)")
        ->check(CLI::Range(0.1, 1000.0));
    bool trace = false;
    app.add_flag("--trace", trace,
                 "Write the per-node per-frame timeline to OUT/trace.json (Chrome trace events: "
                 "Perfetto, chrome://tracing)");
    app.add_flag("--status", opt.status,
                 "Every ~1 s print one line per node to stderr: state (joined, dropped, "
                 "rejoining), frame, fps, render and barrier-wait medians, link bytes/s");
    std::string query;
    app.add_option("--query", query,
                   "Print a fact of the wall config and exit: 'nodes' or 'secret-file' (scripts)")
        ->check(CLI::IsMember({"nodes", "secret-file"}));
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    if (auto s = programOptions.applyLogLevel(); !s) {
        std::cerr << s.error().message << "\n";
        return speculum::exitStatus(speculum::ExitCode::BadInput);
    }
    if (!query.empty()) {
        auto wall = opt.wallFile.empty()
                        ? speculum::Expected<speculum::WallConfig>(speculum::defaultWall())
                        : speculum::loadWallConfig(opt.wallFile);
        if (!wall) {
            std::cerr << wall.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        if (query == "nodes") {
            std::cout << wall->nodeCount() << "\n";
        } else {
            std::cout << std::filesystem::absolute(wall->resolve(wall->cluster.secretFile)).string()
                      << "\n";
        }
        return speculum::exitStatus(speculum::ExitCode::Done);
    }
    opt.captureLastFrame = !noCapture;
    if (trace) {
        opt.traceFile = opt.outDir / "trace.json";
    }
    opt.time = timeMode == "live" ? speculum::master::MasterOptions::Time::Live
                                  : speculum::master::MasterOptions::Time::Offline;
    speculum::display::RenderSettings render;
    std::optional<speculum::display::QualityPreset> preset;
    if (app.count("--quality") > 0) {
        auto p = speculum::display::parseQualityPreset(quality);
        if (!p) {
            std::cerr << "--quality: " << p.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        preset = *p;
        render = speculum::display::qualityPresetSettings(*p);
    }
    if (!renderFile.empty()) {
        // A run config is a few lines; a bound keeps a wrong path (a video, /dev/zero) harmless.
        constexpr std::streamsize kMaxRenderFileBytes = 64 << 10;
        std::ifstream in(renderFile, std::ios::binary);
        std::string text(static_cast<std::size_t>(kMaxRenderFileBytes) + 1, '\0');
        in.read(text.data(), kMaxRenderFileBytes + 1);
        if (!in && !in.eof()) {
            std::cerr << "--render: cannot read '" << renderFile << "'\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        if (in.gcount() > kMaxRenderFileBytes) {
            std::cerr << "--render: '" << renderFile << "' is larger than 64 KiB\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        text.resize(static_cast<std::size_t>(in.gcount()));
        auto parsed = preset ? speculum::display::parseRenderSettings(text, *preset)
                             : speculum::display::parseRenderSettings(text);
        if (!parsed) {
            std::cerr << "--render " << renderFile << ": " << parsed.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        render = *parsed;
    }
    if (app.count("--env-res") > 0) {
        render.envResolution = opt.render.envResolution;
    }
    if (app.count("--force-env-update") > 0) {
        render.forceEnvUpdate = true;
    }
    if (app.count("--warp-mesh") > 0) {
        if (auto st = speculum::display::checkWarpMesh(opt.render.warpMesh); !st) {
            std::cerr << "--warp-mesh: " << st.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        render.warpMesh = opt.render.warpMesh;
    }
    if (app.count("--region") > 0) {
        auto mode = speculum::display::parseRegionMode(region);
        if (!mode) {
            std::cerr << "--region: " << mode.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        render.region = *mode;
    }
    if (app.count("--env-format") > 0) {
        auto format = speculum::display::parseEnvFormat(envFormat);
        if (!format) {
            std::cerr << "--env-format: " << format.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        render.envFormat = *format;
    }
    if (app.count("--env-filter") > 0) {
        auto filter = speculum::display::parseEnvFilter(envFilter);
        if (!filter) {
            std::cerr << "--env-filter: " << filter.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        render.envFilter = *filter;
    }
    if (app.count("--env-strategy") > 0) {
        auto envStrategy = speculum::display::parseEnvStrategy(strategy);
        if (!envStrategy) {
            std::cerr << "--env-strategy: " << envStrategy.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        render.envStrategy = *envStrategy;
    }
    opt.render = render;
    for (const std::string& name : cycle) {
        auto s = speculum::display::parseEnvStrategy(name);
        if (!s) {
            std::cerr << "--env-strategy-cycle: " << s.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        opt.strategyCycle.push_back(*s);
    }
    if (!linkRate.empty()) {
        auto rate = speculum::protocol::parseLinkRate(linkRate);
        if (!rate) {
            std::cerr << "--link-rate: " << rate.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        opt.linkRateBitsPerSec = *rate;
    }
    if (linkLatencyMs >= 0) {
        opt.linkLatencyMs = linkLatencyMs;
    }
    for (const std::string& text : faults) {
        auto fault = speculum::master::parseMasterFault(text);
        if (!fault) {
            std::cerr << "--fault: " << fault.error().message << "\n";
            return speculum::exitStatus(speculum::ExitCode::BadInput);
        }
        opt.dropFaults.push_back(*fault);
    }
    if (joinTimeoutMs > 0) {
        opt.joinTimeoutMs = joinTimeoutMs;
    }
    return speculum::exitStatus(speculum::master::runMaster(opt));
}
