// speculum-calibrate: measures each projector's warp with structured light. Thin: options ->
// speculum::calibration::calibrateSimulatedRig (the simulated rig; a real camera and the
// nodes' patterns are the next step).
#include "speculum/calibration/calibrate.h"

#include <CLI/CLI.hpp>

#include <iostream>

int main(int argc, char** argv) {
    CLI::App app{"Speculum calibration: projector warps from structured light"};
    speculum::calibration::CalibrateOptions opt;
    app.add_option("--wall", opt.wallFile, "Dome wall config")->required();
    app.add_option("--rig", opt.rigFile, "Simulated rig (projectors, camera, effects)")->required();
    app.add_option("--out", opt.outDir, "Output folder for tables and report")->required();
    app.add_option("--scale", opt.scaleDivisor, "Divide pixel sizes")->check(CLI::Range(1, 64));
    app.add_option("--phase-period", opt.phasePeriod, "Phase-shift period, projector px");
    app.add_option("--phase-steps", opt.phaseSteps, "Phase-shift steps (>= 4)");
    CLI11_PARSE(app, argc, argv);
    opt.progress = [](const std::string& line) { std::cerr << "calibrate: " << line << "\n"; };
    auto report = speculum::calibration::calibrateSimulatedRig(opt);
    if (!report) {
        std::cerr << report.error().message << "\n";
        return 1;
    }
    std::cout << report->table() << "calibrated wall: " << report->wallFile.string() << "\n";
    return 0;
}
