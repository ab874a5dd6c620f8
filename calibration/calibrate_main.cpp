// speculum-calibrate: measures each projector's warp with structured light. Thin: options ->
// speculum::calibration::calibrateSimulatedRig (--rig: the simulated rig) or
// speculum::master::calibrateRealWall (--camera: patterns through the nodes, a real camera).
#include "speculum/calibration/calibrate.h"
#include "speculum/master/calibration_session.h"
#include "speculum/master/master.h"

#include <CLI/CLI.hpp>

#include <csignal>
#include <iostream>

int main(int argc, char** argv) {
    CLI::App app{"Speculum calibration: projector warps from structured light"};
    speculum::calibration::CalibrateOptions opt;
    speculum::master::RealWallCalibrationOptions real;
    app.add_option("--wall", opt.wallFile, "Dome wall config")->required();
    auto* rig = app.add_option("--rig", opt.rigFile,
                               "Simulated rig (projectors, camera, effects): the simulator path");
    auto* camera = app.add_option("--camera", real.camera,
                                  "Real path: camera device index (0), stream URL, or an image "
                                  "sequence such as caps/cap_%04d.png");
    auto* model = app.add_option("--camera-model", real.cameraModelFile,
                                 "Real path: camera model (deploy/config/camera.toml)");
    rig->excludes(camera);
    camera->needs(model);
    model->needs(camera);
    app.add_option("--out", opt.outDir, "Output folder for tables and report")->required();
    app.add_option("--scale", opt.scaleDivisor, "Divide pixel sizes")->check(CLI::Range(1, 64));
    app.add_option("--phase-period", opt.phasePeriod, "Phase-shift period, projector px");
    app.add_option("--phase-steps", opt.phaseSteps, "Phase-shift steps (>= 4)");
    int settleMs = 200;
    app.add_option("--settle-ms", settleMs,
                   "Real path: wait after the nodes show a pattern before capturing (camera "
                   "and projector latency)")
        ->check(CLI::Range(0, 60000));
    app.add_option("--drop-frames", real.dropFrames,
                   "Real path: camera frames thrown away after each pattern change")
        ->check(CLI::Range(0, 100));
    app.add_option("--level", real.level, "Real path: pattern white level, (0, 1]")
        ->check(CLI::Range(0.01, 1.0));
    app.add_option("--port", real.portOverride,
                   "Real path: listen on this port (0: any free port; default: the wall's)")
        ->check(CLI::Range(0, 65535));
    app.add_option("--port-file", real.portFile, "Real path: write the listening port here");
    CLI11_PARSE(app, argc, argv);
    auto progress = [](const std::string& line) { std::cerr << "calibrate: " << line << "\n"; };
    if (!camera->empty()) {
        real.wallFile = opt.wallFile;
        real.outDir = opt.outDir;
        real.scaleDivisor = opt.scaleDivisor;
        real.phasePeriod = opt.phasePeriod;
        real.phaseSteps = opt.phaseSteps;
        real.settle = std::chrono::milliseconds(settleMs);
        real.progress = progress;
        std::signal(SIGINT, [](int) { speculum::master::requestStop(); });
        std::signal(SIGTERM, [](int) { speculum::master::requestStop(); });
        std::signal(SIGPIPE, SIG_IGN);
        auto result = speculum::master::calibrateRealWall(real);
        if (!result) {
            std::cerr << result.error().message << "\n";
            return 1;
        }
        std::cout << "projector | correspondences | fit RMS px | table\n";
        for (const auto& p : result->projectors) {
            std::cout << p.id << " | " << p.correspondences << " | " << p.fitRmsPx << " | node"
                      << p.id << ".pfm\n";
        }
        std::cout << "calibrated wall: " << result->wallFile.string() << "\n";
        return 0;
    }
    if (rig->empty()) {
        std::cerr << "speculum-calibrate: give --rig FILE (simulated rig) or --camera DEV "
                     "--camera-model FILE (real wall)\n";
        return 1;
    }
    opt.progress = progress;
    auto report = speculum::calibration::calibrateSimulatedRig(opt);
    if (!report) {
        std::cerr << report.error().message << "\n";
        return 1;
    }
    std::cout << report->table() << "calibrated wall: " << report->wallFile.string() << "\n";
    return 0;
}
