// speculum-calibrate: measures each projector's warp with structured light. Thin: options ->
// speculum::calibration::calibrateSimulatedRig (--rig: the simulated rig),
// speculum::calibrate::calibrateThroughNodes (--through-nodes --rig: patterns through the real
// nodes, the simulated camera) or speculum::calibrate::calibrateRealWall (--camera: patterns
// through the nodes, a real camera).
#include "speculum/cli/program_options.h"
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/interchange.h"
#include "speculum/calibrate/wall_calibration.h"
#include "speculum/master/calibration_session.h"
#include "speculum/master/master.h"

#include <CLI/CLI.hpp>

#include <csignal>
#include <iostream>
#include <string>

namespace {

int exitCode(speculum::ExitCode e) {
    return static_cast<int>(e);
}

void handleSignals() {
    std::signal(SIGINT, [](int) { speculum::master::requestStop(); });
    std::signal(SIGTERM, [](int) { speculum::master::requestStop(); });
    std::signal(SIGPIPE, SIG_IGN);
}

// A path through the nodes: Ctrl-C stops it cleanly (the nodes get BYE), a failure prints its
// message and exits with its kind's code, a success prints the result.
template <class Options, class Result, class Print>
int runNodePath(speculum::Expected<Result> (*run)(const Options&, speculum::ExitCode*),
                const Options& options, Print print) {
    handleSignals();
    auto failure = speculum::ExitCode::BadInput;
    auto result = run(options, &failure);
    if (!result) {
        std::cerr << result.error().message << "\n";
        return exitCode(failure);
    }
    print(result.value());
    return 0;
}

} // namespace

int main(int argc, char** argv) {
    using speculum::ExitCode;
    CLI::App app{"Speculum calibration: projector warps from structured light"};
    speculum::cli::ProgramOptions programOptions(app, "speculum-calibrate");
    app.footer(
        "Paths:\n"
        "  --rig R                  patterns through the wall simulator (no nodes)\n"
        "  --through-nodes --rig R  patterns shown by the six speculum-node processes (this\n"
        "                           process listens like speculum-master; start the nodes with\n"
        "                           the same wall), captured by R's simulated camera from the\n"
        "                           pixels each node reports; report against R's truth\n"
        "  --camera C --camera-model M  patterns shown by the nodes, a real camera\n"
        "  ... --camera-pose estimate   the camera's pose (the rig's, or camera.toml's) is only\n"
        "                           a rough guess: estimated from the correspondences, its\n"
        "                           rotation about the dome centre fixed by fiducials; on a\n"
        "                           planar wall from >= 4 marked wall points (fiducials) alone\n"
        "Exchange (no measurement): --export-mpcdi F [--mpcdi-profile 2d|3d], --import-mpcdi F\n"
        "  --out DIR, --export-bourke DIR [--bourke-step N], --import-bourke DIR --out DIR\n"
        "Exit codes (as speculum-master's): 0 done; 1 bad wall, rig, camera model, camera or\n"
        "secret, or the decode / fit failed; 2 the nodes did not join in time (the message\n"
        "names which); 3 a node was lost, refused a pattern or timed out during calibration\n"
        "(it names which); 4 tables, wall config or report could not be written; 130 stopped.");
    speculum::calibration::CalibrateOptions opt;
    speculum::calibrate::RealWallCalibrationOptions real;
    app.add_option("--wall", opt.wallFile, "Wall config (a dome or a planar wall)")->required();
    auto* rig = app.add_option("--rig", opt.rigFile,
                               "Simulated rig (projectors, camera, effects): the simulator path, "
                               "or the camera of --through-nodes");
    bool throughNodes = false;
    auto* through = app.add_flag("--through-nodes", throughNodes,
                                 "Show the patterns through the real nodes, capture them with "
                                 "the --rig file's simulated camera");
    auto* camera = app.add_option("--camera", real.camera,
                                  "Real path: camera device index (0), stream URL, or an image "
                                  "sequence such as caps/cap_%04d.png");
    auto* model = app.add_option("--camera-model", real.cameraModelFile,
                                 "Real path: camera model (deploy/config/camera.toml)");
    rig->excludes(camera);
    through->needs(rig);
    through->excludes(camera);
    camera->needs(model);
    model->needs(camera);
    app.add_option("--out", opt.outDir,
                   "Output folder for tables and report (the imports: tables and wall config)");
    std::filesystem::path exportMpcdi, importMpcdi, exportBourke, importBourke;
    std::string mpcdiProfile = "2d";
    int bourkeStep = 1;
    bool topDown = false;
    auto* exportMpcdiOpt =
        app.add_option("--export-mpcdi", exportMpcdi,
                       "Write --wall's warps (a calibrated-wall.toml; nominal where it names "
                       "none) and blend maps as a VESA MPCDI file, one region per projector");
    app.add_option("--mpcdi-profile", mpcdiProfile, "--export-mpcdi: profile 2d or 3d")
        ->check(CLI::IsMember({"2d", "3d"}));
    auto* importMpcdiOpt =
        app.add_option("--import-mpcdi", importMpcdi,
                       "Read an MPCDI file's regions as tables of --wall's projectors into --out "
                       "(node<i>.pfm, colour files, calibrated-wall.toml)");
    app.add_flag("--mpcdi-top-down", topDown,
                 "--import-mpcdi: the file's PFMs store their top row first");
    auto* exportBourkeOpt =
        app.add_option("--export-bourke", exportBourke,
                       "Write --wall's warps as Paul Bourke warp meshes DIR/projector-<id>.txt");
    app.add_option("--bourke-step", bourkeStep, "--export-bourke: a node every N pixels")
        ->check(CLI::Range(1, 1024));
    auto* importBourkeOpt =
        app.add_option("--import-bourke", importBourke,
                       "Read DIR/projector-<id>.txt meshes as tables of --wall's projectors into "
                       "--out");
    for (auto* a : {exportMpcdiOpt, importMpcdiOpt, exportBourkeOpt, importBourkeOpt}) {
        for (auto* b : {exportMpcdiOpt, importMpcdiOpt, exportBourkeOpt, importBourkeOpt}) {
            if (a != b) {
                a->excludes(b);
            }
        }
        a->excludes(rig);
        a->excludes(camera);
    }
    app.add_option("--scale", opt.scaleDivisor, "Divide pixel sizes")->check(CLI::Range(1, 64));
    bool noPhotometric = false;
    app.add_flag("--no-photometric", noPhotometric,
                 "Geometry only: no photometry, no colour correction (blend maps, transfer "
                 "curves, gamut matrix) beside the tables (simulated rig, --through-nodes; "
                 "a real camera's photometry needs --camera-exposure or exposures.txt)");
    app.add_option("--luminance-gradient", opt.luminanceGradientPerM,
                   "Photometry: the luminance target may fall by at most this fraction per "
                   "metre of screen: 0 = as dim as the dimmest point everywhere (most uniform), "
                   "larger = brighter and less uniform (0.15 is ~0.5 % per degree on the paper "
                   "dome)")
        ->capture_default_str()
        ->check(CLI::Validator(
            [](std::string& text) -> std::string {
                // The library's rule (CLI::Range would let "nan" through: every comparison
                // with NaN is false).
                double v = 0.0;
                try {
                    v = std::stod(text);
                } catch (const std::exception&) {
                    return "not a number";
                }
                return speculum::calibration::luminanceGradientProblem(v);
            },
            "PER_METRE"));
    app.add_option("--phase-period", opt.phasePeriod, "Phase-shift period, projector px");
    app.add_option("--phase-steps", opt.phaseSteps, "Phase-shift steps (>= 4)");
    std::string cameraPose = "rig";
    app.add_option("--camera-pose", cameraPose,
                   "'rig' takes the camera's pose as measured (the rig's, or camera.toml's); "
                   "'estimate' recovers it (bundle adjustment over camera and projectors) from "
                   "a rough guess: the rig's camera moved and turned by --camera-guess-error, "
                   "or camera.toml's pose; on a planar wall from the fiducials alone (a planar "
                   "PnP with camera.toml's lens)")
        ->check(CLI::IsMember({"rig", "estimate"}));
    std::string cameraIntrinsics = "known";
    app.add_option("--camera-intrinsics", cameraIntrinsics,
                   "With --camera-pose estimate: 'known' takes the camera's focal length and "
                   "distortion as given (the rig's, or camera.toml's); 'estimate' adjusts the "
                   "focal length and k1, k2 too, from a guess: the rig's focal length off by "
                   "--camera-intrinsics-guess-error and no distortion, or camera.toml's values")
        ->check(CLI::IsMember({"known", "estimate"}));
    app.add_option("--camera-intrinsics-guess-error", opt.cameraIntrinsicsGuessError,
                   "Simulated rig with --camera-intrinsics estimate: the guess's focal length "
                   "is the rig's times 1 + F (default 0.05)")
        ->check(CLI::Range(-0.5, 1.0));
    std::vector<double> guessError;
    app.add_option("--camera-guess-error", guessError,
                   "Simulated rig with --camera-pose estimate: how far the guess is off, metres "
                   "and degrees (default 0.05 3)")
        ->expected(2);
    app.add_option("--fiducials", opt.fiducials,
                   "Simulated rig with --camera-pose estimate: marked dome points the camera "
                   "finds (0-4, default 4: the "
                   "zenith, then points near the rim at azimuth 0, -60, +60); 0 leaves the "
                   "dome's rotational symmetry to the projectors' mounting prior. A planar "
                   "wall's: its corners inset by 5 % (top left, top right, bottom right, bottom "
                   "left), and all 4 are needed: they alone fix its camera's pose")
        ->check(CLI::Range(0, 4));
    app.add_option("--fiducial-error", opt.fiducialErrorPx,
                   "With --camera-pose estimate: how far off each fiducial is found, camera px "
                   "(default 0.1)")
        ->check(CLI::Range(0.0, 10.0));
    std::vector<double> fiducialValues;
    app.add_option("--fiducial", fiducialValues,
                   "Real camera with --camera-pose estimate: a marked dome point, AZIMUTH "
                   "ELEVATION (degrees, dome frame) and where the camera sees it, U V (camera "
                   "px); repeat for each (three or more fix the camera in the dome's frame). "
                   "On a planar wall X Y U V: the marked wall point in wall pixels (x right, y "
                   "down from the wall's top-left corner, the wall file's tile units at native "
                   "size whatever --scale; e.g. a screen corner) and its camera pixel; at least "
                   "4, which alone fix the camera's pose (camera.toml's pose only the guess)")
        ->expected(4)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    int settleMs = 200;
    app.add_option("--settle-ms", settleMs,
                   "Real camera: wait after the nodes show a pattern before capturing (camera "
                   "and projector latency)")
        ->check(CLI::Range(0, 60000));
    app.add_option("--camera-exposure", real.cameraExposure,
                   "Real camera: base exposure in the driver's units (OpenCV CAP_PROP_EXPOSURE; "
                   "V4L2: 100 us steps); with it the photometry runs too, the multipliers set "
                   "as base x multiplier (an image sequence needs exposures.txt instead)")
        ->check(CLI::PositiveNumber);
    auto* flatField =
        app.add_option("--camera-flat-field", real.cameraFlatFieldFile,
                       "Real camera: an image (8- or 16-bit PNG/TIFF, the camera's size) of a "
                       "uniformly lit target filling the view (a diffuser over the lens), taken "
                       "with the calibration's lens and aperture: the camera's own fall-off is "
                       "divided out of the photometry's captures")
            ->check(CLI::ExistingFile);
    flatField->needs(camera);
    app.add_option("--drop-frames", real.dropFrames,
                   "Real camera: camera frames thrown away after each pattern change")
        ->check(CLI::Range(0, 100));
    auto* level =
        app.add_option("--level", real.level, "Nodes' pattern white level, (0, 1] (default 0.8)")
            ->check(CLI::Range(0.01, 1.0));
    app.add_option("--port", real.portOverride,
                   "Node paths: listen on this port (0: any free port; default: the wall's)")
        ->check(CLI::Range(0, 65535));
    app.add_option("--port-file", real.portFile, "Node paths: write the listening port here");
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    if (auto s = programOptions.applyLogLevel(); !s) {
        std::cerr << s.error().message << "\n";
        return 1;
    }
    // The exchange formats: no measurement, one file or folder in, one out.
    auto interchangeDone = [](auto result) {
        if (!result) {
            std::cerr << result.error().message << "\n";
            return 1;
        }
        std::cout << result.value() << "\n";
        return 0;
    };
    if (!exportMpcdi.empty()) {
        return interchangeDone(speculum::calibration::exportMpcdi(
            opt.wallFile, exportMpcdi,
            mpcdiProfile == "3d" ? speculum::display::MpcdiProfile::ThreeD
                                 : speculum::display::MpcdiProfile::TwoD));
    }
    if (!exportBourke.empty()) {
        return interchangeDone(
            speculum::calibration::exportBourke(opt.wallFile, exportBourke, bourkeStep));
    }
    if (opt.outDir.empty()) {
        std::cerr << "speculum-calibrate: --out DIR is required\n";
        return 1;
    }
    if (!importMpcdi.empty()) {
        return interchangeDone(
            speculum::calibration::importMpcdi(importMpcdi, opt.wallFile, opt.outDir, topDown));
    }
    if (!importBourke.empty()) {
        return interchangeDone(
            speculum::calibration::importBourke(importBourke, opt.wallFile, opt.outDir));
    }
    opt.photometric = !noPhotometric;
    opt.estimateCameraPose = cameraPose == "estimate";
    opt.estimateCameraIntrinsics = cameraIntrinsics == "estimate";
    if (opt.estimateCameraIntrinsics && !opt.estimateCameraPose) {
        std::cerr << "speculum-calibrate: --camera-intrinsics estimate needs --camera-pose "
                     "estimate (the intrinsics are adjusted in the pose's bundle adjustment)\n";
        return 1;
    }
    if (guessError.size() == 2) {
        opt.cameraGuessOffsetM = guessError[0];
        opt.cameraGuessRotationDeg = guessError[1];
    }
    if (fiducialValues.size() % 4 != 0) {
        std::cerr << "speculum-calibrate: --fiducial takes AZIMUTH ELEVATION U V (dome) or X Y "
                     "U V (planar wall)\n";
        return 1;
    }
    real.estimateCameraPose = opt.estimateCameraPose;
    real.estimateCameraIntrinsics = opt.estimateCameraIntrinsics;
    real.fiducialSigmaPx = opt.fiducialErrorPx;
    for (size_t k = 0; k + 3 < fiducialValues.size(); k += 4) {
        real.fiducials.push_back({glm::dvec2(fiducialValues[k], fiducialValues[k + 1]),
                                  glm::dvec2(fiducialValues[k + 2], fiducialValues[k + 3])});
    }
    opt.progress = [](const std::string& line) { std::cerr << "calibrate: " << line << "\n"; };
    auto printReport = [](const speculum::calibration::CalibrationReport& report) {
        std::cout << report.table() << "calibrated wall: " << report.wallFile.string() << "\n";
    };
    if (throughNodes) {
        speculum::calibrate::ThroughNodesCalibrationOptions tn;
        static_cast<speculum::calibration::CalibrateOptions&>(tn) = opt;
        if (!level->empty()) {
            tn.level = real.level;
        }
        tn.portOverride = real.portOverride;
        tn.portFile = real.portFile;
        return runNodePath(speculum::calibrate::calibrateThroughNodes, tn, printReport);
    }
    if (!camera->empty()) {
        static_cast<speculum::calibration::CalibrationRunOptions&>(real) = opt;
        real.settle = std::chrono::milliseconds(settleMs);
        real.photometric = opt.photometric;
        return runNodePath(speculum::calibrate::calibrateRealWall, real, [](const auto& result) {
            std::cout << "projector | correspondences | fit RMS px | table\n";
            for (const auto& p : result.projectors) {
                std::cout << p.id << " | " << p.correspondences << " | " << p.fitRmsPx << " | node"
                          << p.id << ".pfm\n";
            }
            if (result.cameraPose) {
                const auto& p = result.cameraPose->camera.pose().position;
                std::cout << "camera pose estimated: position (" << p.x << ", " << p.y << ", "
                          << p.z << ") m, RMS " << result.cameraPose->rmsPx << " px\n";
            }
            if (!result.photometry.empty()) {
                std::cout << "photometry (colour correction beside each table, "
                             "node<i>-colour.toml):\n"
                          << result.photometry;
            }
            std::cout << "calibrated wall: " << result.wallFile.string() << "\n";
        });
    }
    if (rig->empty()) {
        std::cerr << "speculum-calibrate: give --rig FILE (simulated rig), --through-nodes --rig "
                     "FILE (nodes + simulated camera) or --camera DEV --camera-model FILE (real "
                     "wall)\n";
        return 1;
    }
    auto report = speculum::calibration::calibrateSimulatedRig(opt);
    if (!report) {
        std::cerr << report.error().message << "\n";
        return 1;
    }
    printReport(report.value());
    return 0;
}
