// speculum-eye-view: the viewer's eye view of the rendered scene on the simulated dome or planar
// wall, through
// the nominal and (optionally) the calibrated warps, next to a reference render of the same
// view, with error images. Thin: options -> speculum::eval::renderEyeView.
#include "speculum/cli/program_options.h"
#include "speculum/eval/eye_view.h"

#include <CLI/CLI.hpp>

#include <iostream>

int main(int argc, char** argv) {
    CLI::App app{
        "Speculum eye view: the rendered scene on the simulated dome or wall vs a reference"};
    speculum::cli::ProgramOptions programOptions(app, "speculum-eye-view");
    speculum::eval::EyeViewOptions opt;
    app.add_option("--wall", opt.wallFile, "Wall config (dome or planar)")->required();
    app.add_option("--rig", opt.rigFile,
                   "Simulated rig (true projectors); default: the ideal rig (true = nominal)");
    app.add_option("--scene", opt.sceneFile, "Scene file; default: the built-in scene");
    app.add_option("--calibrated", opt.calibratedWallFile,
                   "Calibrated wall config (speculum-calibrate's calibrated-wall.toml)");
    app.add_option("--scale", opt.scaleDivisor, "Divide pixel sizes (as the calibration's)")
        ->check(CLI::Range(1, 64));
    app.add_option("--frame", opt.frame, "Frame number (time = frame / scene fps)")
        ->check(CLI::NonNegativeNumber);
    app.add_option("--out", opt.outDir, "Output folder for view-*.png, error-*.png, report.txt")
        ->required();
    app.add_option(
           "--camera-size", opt.cameraWidth,
           "Eye camera width, pixels (height: = width on a dome, the wall's framing on a planar "
           "wall)")
        ->check(CLI::Range(16, 8192));
    app.add_option(
           "--camera-fov", opt.cameraFovDeg,
           "Eye camera field of view across, degrees; default: 150 on a dome, the wall plus 5 % "
           "on a planar wall")
        ->check(CLI::Range(1.0, 170.0));
    app.add_option(
           "--camera-elevation", opt.cameraElevationDeg,
           "Dome eye camera's aim above the rim, degrees (a planar wall's looks at its centre)")
        ->check(CLI::Range(-80.0, 80.0));
    app.add_option("--cube-res", opt.cubeResolution,
                   "Dome reference cube face size; default: the tiles' angular pixel size")
        ->check(CLI::Range(16, 8192));
    app.add_flag("--photometric", opt.photometricEffects,
                 "Keep the rig's photometric/camera effects (default: geometry only)");
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    if (auto s = programOptions.applyLogLevel(); !s) {
        std::cerr << s.error().message << "\n";
        return 1;
    }
    opt.progress = [](const std::string& line) { std::cerr << "eye-view: " << line << "\n"; };
    auto result = speculum::eval::renderEyeView(opt);
    if (!result) {
        std::cerr << result.error().message << "\n";
        return 1;
    }
    std::cout << result->report() << "written to " << opt.outDir.string() << "\n";
    return 0;
}
