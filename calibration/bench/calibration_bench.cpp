// speculum-bench-calibration: accuracy against time for the structured-light calibration and
// the warp pass, on the simulated rig (calibration/wall_sim.h), whose true projectors give
// the error of every table. One knob at a time is moved from the default (all Gray planes,
// 4 phase steps, period 16, the rig's camera, per-pixel warp):
//   gray    the finest k Gray planes of each axis not shown (DecodeOptions::droppedGrayPlanes)
//   steps   phase steps per axis
//   period  phase period, projector px
//   camera  the camera's width and height times a factor (field of view kept)
//   mesh    warp_mesh = N: the measured table drawn as a mesh (display::warpMesh)
// Per setting: the warp table's error against the truth (RMS, p99, max over every compared
// projector pixel of every projector, in native projector px: the run's px times --scale),
// the patterns shown and what capturing them takes at --capture-ms per pattern on a real rig,
// the decode + fit's process CPU time (median of --repeats), and for the mesh the node's warp
// pass on llvmpipe (process CPU time, full-size tile, interleaved with the per-pixel pass) and
// the error the mesh adds to the table. Not a test: it writes a CSV for
// deploy/bench/calibration.py.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/cli/program_options.h"
#include "speculum/common/scene.h"
#include "speculum/common/statistics.h"
#include "speculum/common/wall.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/pattern.h"
#include "speculum/display/warp_lut.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/renderer.h"

#include <CLI/CLI.hpp>

#include <time.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>

using namespace speculum;

namespace {

double processCpuMs() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

struct Setting {
    std::string sweep;
    int grayDropped = 0;
    int phaseSteps = 4;
    int phasePeriod = 16;
    double cameraScale = 1.0;
};

struct Errors {
    double rms = 0.0, p99 = 0.0, max = 0.0;
    long compared = 0;
};

// Errors over all projectors: RMS pooled by compared pixels, p99 the largest projector's
// (a bound on the pooled one), max the largest.
Errors pooled(const std::vector<calibration::ProjectorReport>& reports, double toNative) {
    Errors e;
    double sum = 0.0;
    for (const auto& r : reports) {
        sum += r.warpRmsPx * r.warpRmsPx * static_cast<double>(r.comparedPixels);
        e.compared += r.comparedPixels;
        e.p99 = std::max(e.p99, r.warpP99Px * toNative);
        e.max = std::max(e.max, r.warpMaxPx * toNative);
    }
    e.rms = e.compared ? std::sqrt(sum / static_cast<double>(e.compared)) * toNative : 0.0;
    return e;
}

// The mesh's table against the table it came from, native projector px, where the table is at
// full confidence and the mesh too (the mesh's fade at the coverage edge is a loss of light
// there, counted apart as `dimmed`).
struct MeshError {
    double rms = 0.0, p99 = 0.0, max = 0.0;
    long dimmed = 0;   // known table pixels the mesh draws at lower confidence
    long compared = 0; // the pixels rms, p99 and max are over
};

MeshError meshError(const display::WarpLut& table, int step) {
    const display::WarpLut meshed =
        display::rasteriseWarpMesh(display::warpMesh(table, step), table.width, table.height);
    MeshError m;
    std::vector<double> errors;
    double sum = 0.0;
    for (int y = 0; y < table.height; ++y) {
        for (int x = 0; x < table.width; ++x) {
            const float* t = table.at(x, y);
            const float* g = meshed.at(x, y);
            // Full confidence only: the table's own fade at the rim (resampleWarp's partly known
            // entries, up to half a run pixel off) is no error of the mesh's.
            if (!(t[2] >= 1.0f - 1e-3f) || std::isnan(t[0])) {
                continue;
            }
            // 1e-3: float rounding of a confidence interpolated between equal entries.
            if (!(g[2] > 0.0f) || g[2] < t[2] - 1e-3f) {
                ++m.dimmed;
                continue;
            }
            const double e = std::hypot((double(g[0]) - t[0]) * table.width,
                                        (double(g[1]) - t[1]) * table.height);
            errors.push_back(e);
            sum += e * e;
            m.max = std::max(m.max, e);
        }
    }
    m.compared = static_cast<long>(errors.size());
    if (!errors.empty()) {
        m.rms = std::sqrt(sum / static_cast<double>(errors.size()));
        const auto k = static_cast<std::ptrdiff_t>(0.99 * static_cast<double>(errors.size() - 1));
        std::nth_element(errors.begin(), errors.begin() + k, errors.end());
        m.p99 = errors[static_cast<size_t>(k)];
    }
    return m;
}

struct Run {
    std::vector<calibration::ProjectorMeasurement> measured;
    std::vector<calibration::ProjectorReport> reports;
    int patternsShown = 0; // per projector
    double decodeFitMs = 0.0, decodeFitMinMs = 0.0, decodeFitMaxMs = 0.0, simulateMs = 0.0;
    long validPixels = 0;
};

Expected<Run> runSetting(const WallConfig& wall, const calibration::SimRig& rig,
                         const calibration::SimMapping& mapping, const Setting& s, int repeats) {
    const display::PatternConfig patterns{wall.tileWidth, wall.tileHeight, s.phasePeriod,
                                          s.phaseSteps};
    auto layout = display::patternLayout(patterns);
    if (!layout) {
        return layout.error();
    }
    calibration::SimulatedCameraSource camera(rig, mapping);
    auto display = calibration::SimulatedPatternDisplay::create(wall, patterns, camera);
    if (!display) {
        return display.error();
    }
    Run run;
    // Each axis shows a plane and its inverse for every Gray plane it keeps.
    run.patternsShown = layout->count() - 4 * s.grayDropped;
    const double sim0 = processCpuMs();
    std::vector<std::vector<GreyImage>> captures(static_cast<size_t>(wall.nodeCount()));
    for (int id = 0; id < wall.nodeCount(); ++id) {
        for (int k = 0; k < layout->count(); ++k) {
            SPECULUM_TRY((*display)->show(id, display::patternSpecAt(*layout, k)));
            auto frame = camera.capture();
            if (!frame) {
                return frame.error();
            }
            captures[static_cast<size_t>(id)].push_back(std::move(frame).value());
        }
    }
    run.simulateMs = processCpuMs() - sim0;
    calibration::MeasureOptions measure;
    measure.phasePeriod = s.phasePeriod;
    measure.phaseSteps = s.phaseSteps;
    measure.decode.droppedGrayPlanes = s.grayDropped;
    std::vector<double> times;
    for (int r = 0; r < repeats; ++r) {
        const double t0 = processCpuMs();
        std::vector<calibration::CorrespondenceMap> decoded;
        for (const auto& c : captures) {
            auto d = calibration::decodeStructuredLight(patterns, c, measure.decode);
            if (!d) {
                return d.error();
            }
            decoded.push_back(std::move(d).value());
        }
        auto fitted = calibration::fitProjectors(wall, mapping.domePoints, decoded,
                                                 rig.nominalProjectors, measure);
        if (!fitted) {
            return fitted.error();
        }
        times.push_back(processCpuMs() - t0);
        if (r == 0) {
            run.measured = std::move(fitted).value();
            for (const auto& d : decoded) {
                for (const auto& p : d.pixels) {
                    run.validPixels += p.flag == calibration::CorrespondenceFlag::Valid;
                }
            }
        }
    }
    run.decodeFitMs = median(times);
    run.decodeFitMinMs = *std::min_element(times.begin(), times.end());
    run.decodeFitMaxMs = *std::max_element(times.begin(), times.end());
    for (const auto& m : run.measured) {
        calibration::ProjectorReport report;
        report.id = m.id;
        SPECULUM_TRY(
            calibration::compareWithTruth(wall, rig, m.id, m.table, m.renderFrustum, report));
        run.reports.push_back(report);
    }
    return run;
}

// The node's warp pass for each mesh spacing on a full-size tile of `native` (projector 0's
// table at the wall's native size), interleaved round by round: median and range of the
// pass's process CPU time, ms.
struct WarpTime {
    double median = 0.0, min = 0.0, max = 0.0;
};

Expected<std::map<int, WarpTime>> timeWarpPass(const WallConfig& nativeWall,
                                               const display::WarpLut& native,
                                               const std::vector<int>& meshes, int rounds) {
    auto context = node::GlContext::createHeadless();
    if (!context) {
        return context.error();
    }
    auto nominal = display::nominalDomeProjection(nativeWall, 0);
    if (!nominal) {
        return nominal.error();
    }
    const Scene scene = defaultScene();
    const Frustum frustum = display::rigFrustumToWorld(nominal->rigFrustum, scene.cameraAt(0.0));
    std::vector<std::unique_ptr<node::Renderer>> renderers;
    for (int n : meshes) {
        display::RenderSettings settings;
        settings.warpMesh = n;
        auto r = node::Renderer::create(scene, settings);
        if (!r) {
            return r.error();
        }
        r.value()->setWarp(native);
        renderers.push_back(std::move(r).value());
    }
    std::vector<std::vector<double>> ms(meshes.size());
    for (int round = 0; round < rounds + 1; ++round) {
        for (size_t k = 0; k < meshes.size(); ++k) {
            const node::RenderStats stats =
                renderers[k]->render(frustum, nativeWall.tileWidth, nativeWall.tileHeight);
            for (const auto& p : stats.passes) {
                // Round 0 warms up (shader compile, first upload).
                if (p.name == "warp" && p.ran && round > 0) {
                    ms[k].push_back(static_cast<double>(p.cpuMicros) * 1e-3);
                }
            }
        }
    }
    std::map<int, WarpTime> out;
    for (size_t k = 0; k < meshes.size(); ++k) {
        if (ms[k].empty()) {
            return makeError("timeWarpPass: the warp pass did not run for mesh " +
                             std::to_string(meshes[k]));
        }
        out[meshes[k]] = {median(ms[k]), *std::min_element(ms[k].begin(), ms[k].end()),
                          *std::max_element(ms[k].begin(), ms[k].end())};
    }
    return out;
}

} // namespace

int main(int argc, char** argv) {
    CLI::App app{"Calibration accuracy versus time on the simulated rig (CSV)"};
    cli::ProgramOptions programOptions(app, "speculum-bench-calibration");
    std::string wallFile = "deploy/config/paper-dome.toml";
    std::vector<std::string> rigFiles{"deploy/config/sim-rig.toml"};
    std::string csvFile = "calibration.csv";
    int scale = 8;
    int repeats = 3;
    int warpRounds = 15;
    double captureMs = 50.0;
    bool quick = false;
    std::vector<std::string> sweeps{"gray", "steps", "period", "camera", "mesh"};
    app.add_option("--wall", wallFile, "Dome wall config")->capture_default_str();
    app.add_option("--rig", rigFiles, "Simulated rig(s); repeat for several")
        ->capture_default_str();
    app.add_option("--scale", scale,
                   "Divide the projectors' pixel sizes (errors are reported "
                   "in native px: the run's px times this)")
        ->check(CLI::Range(1, 64))
        ->capture_default_str();
    app.add_option("--repeats", repeats, "Decode + fit repeats per setting (median)")
        ->check(CLI::Range(1, 100))
        ->capture_default_str();
    app.add_option("--warp-rounds", warpRounds, "Interleaved warp-pass rounds per mesh spacing")
        ->check(CLI::Range(1, 1000))
        ->capture_default_str();
    app.add_option("--capture-ms", captureMs,
                   "A real rig's time per pattern, ms (default 50: 3 frames at 60 Hz to "
                   "settle and expose)")
        ->check(CLI::Range(0.0, 10000.0))
        ->capture_default_str();
    app.add_option("--sweeps", sweeps, "Which knobs: gray steps period camera mesh")
        ->check(CLI::IsMember({"gray", "steps", "period", "camera", "mesh"}))
        ->capture_default_str();
    app.add_flag("--quick", quick,
                 "Fewer settings (gray 0/3, steps 4/8, period 16, camera 1, "
                 "mesh 0/16/64), one repeat");
    app.add_option("--csv", csvFile, "Output CSV")->capture_default_str();
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    if (auto s = programOptions.applyLogLevel(); !s) {
        std::cerr << s.error().message << "\n";
        return 1;
    }
    if (quick) {
        repeats = 1;
        warpRounds = std::min(warpRounds, 5);
    }
    auto want = [&](const char* s) {
        return std::find(sweeps.begin(), sweeps.end(), s) != sweeps.end();
    };

    auto loaded = loadWallConfig(wallFile);
    if (!loaded) {
        std::cerr << loaded.error().message << "\n";
        return 1;
    }
    if (loaded->screenType != ScreenType::Dome) {
        std::cerr << wallFile << ": speculum-bench-calibration needs a dome wall\n";
        return 1;
    }
    const WallConfig wall = scale > 1 ? loaded->scaledDown(scale) : loaded.value();

    // The sweep: the default, then each knob moved alone.
    const Setting base;
    std::vector<Setting> settings{{"default"}};
    auto add = [&](const char* sweep, auto edit) {
        Setting s = base;
        s.sweep = sweep;
        edit(s);
        settings.push_back(s);
    };
    if (want("gray")) {
        for (int k : quick ? std::vector<int>{3} : std::vector<int>{2, 3, 4}) {
            add("gray", [k](Setting& s) { s.grayDropped = k; });
        }
    }
    if (want("steps")) {
        // 3 steps: refused by the pattern layout (kMinPatternSteps), no residual for the noise.
        for (int n : quick ? std::vector<int>{8} : std::vector<int>{6, 8}) {
            add("steps", [n](Setting& s) { s.phaseSteps = n; });
        }
    }
    if (want("period") && !quick) {
        for (int p : {8, 32}) {
            add("period", [p](Setting& s) { s.phasePeriod = p; });
        }
    }
    if (want("camera") && !quick) {
        for (double f : {0.5, 2.0}) {
            add("camera", [f](Setting& s) { s.cameraScale = f; });
        }
    }
    const std::vector<int> meshes =
        quick ? std::vector<int>{0, 16, 64} : std::vector<int>{0, 8, 16, 32, 64};

    std::ofstream csv(csvFile);
    if (!csv) {
        std::cerr << "cannot write " << csvFile << "\n";
        return 1;
    }
    csv << "rig,sweep,gray_dropped,phase_steps,phase_period,camera_width,camera_height,"
           "warp_mesh,patterns,capture_s,decode_fit_ms,decode_fit_min_ms,decode_fit_max_ms,"
           "simulate_ms,valid_camera_px,compared_px,rms_px,p99_px,max_px,mesh_rms_px,"
           "mesh_p99_px,mesh_max_px,mesh_dimmed_px,warp_pass_ms,warp_pass_min_ms,"
           "warp_pass_max_ms,scale,capture_ms_per_pattern\n";
    csv << std::setprecision(6);
    const double toNative = scale;
    for (const std::string& rigFile : rigFiles) {
        const std::string rigName = std::filesystem::path(rigFile).stem().string();
        std::map<double, std::pair<calibration::SimRig, calibration::SimMapping>> rigs;
        for (const Setting& s : settings) {
            auto it = rigs.find(s.cameraScale);
            if (it == rigs.end()) {
                auto rig = calibration::loadRig(rigFile, wall, s.cameraScale);
                if (!rig) {
                    std::cerr << rig.error().message << "\n";
                    return 1;
                }
                calibration::SimMapping mapping = calibration::buildSimMapping(rig.value());
                it = rigs.emplace(s.cameraScale,
                                  std::make_pair(std::move(rig).value(), std::move(mapping)))
                         .first;
            }
            const auto& [rig, mapping] = it->second;
            auto run = runSetting(wall, rig, mapping, s, repeats);
            if (!run) {
                std::cerr << rigName << " " << s.sweep << ": " << run.error().message << "\n";
                return 1;
            }
            const Errors e = pooled(run->reports, toNative);
            const double captureS = run->patternsShown * wall.nodeCount() * captureMs * 1e-3;
            std::cerr << rigName << " " << s.sweep << " gray-" << s.grayDropped << " steps "
                      << s.phaseSteps << " period " << s.phasePeriod << " camera "
                      << mapping.cameraWidth << "x" << mapping.cameraHeight << ": "
                      << run->patternsShown << " patterns/projector, decode+fit " << std::fixed
                      << std::setprecision(0) << run->decodeFitMs << " ms, RMS "
                      << std::setprecision(4) << e.rms << " p99 " << e.p99 << " max " << e.max
                      << " native px\n"
                      << std::defaultfloat;
            auto row = [&](int mesh, const MeshError& m, const WarpTime* w) {
                csv << rigName << "," << (mesh > 0 ? "mesh" : s.sweep) << "," << s.grayDropped
                    << "," << s.phaseSteps << "," << s.phasePeriod << "," << mapping.cameraWidth
                    << "," << mapping.cameraHeight << "," << mesh << "," << run->patternsShown
                    << "," << captureS << "," << run->decodeFitMs << "," << run->decodeFitMinMs
                    << "," << run->decodeFitMaxMs << "," << run->simulateMs << ","
                    << run->validPixels << "," << e.compared << "," << e.rms << "," << e.p99 << ","
                    << e.max << "," << m.rms << "," << m.p99 << "," << m.max << "," << m.dimmed
                    << ",";
                if (w) {
                    csv << w->median << "," << w->min << "," << w->max;
                } else {
                    csv << ",,";
                }
                csv << "," << scale << "," << captureMs << "\n";
            };
            if (s.sweep != "default" || !want("mesh")) {
                row(0, {}, nullptr);
                continue;
            }
            // The mesh sweep starts from the default's tables at the wall's native size (the
            // node applies them there): the error each spacing adds, pooled over projectors,
            // and the warp pass's time on projector 0's.
            std::vector<display::WarpLut> native;
            for (const auto& m : run->measured) {
                native.push_back(
                    display::resampleWarp(m.table, loaded->tileWidth, loaded->tileHeight));
            }
            auto times = timeWarpPass(loaded.value(), native.front(), meshes, warpRounds);
            if (!times) {
                std::cerr << "warp pass: " << times.error().message << "\n";
                return 1;
            }
            for (int mesh : meshes) {
                MeshError pooledMesh;
                if (mesh > 0) {
                    double sum = 0.0;
                    long n = 0;
                    for (const auto& t : native) {
                        const MeshError m = meshError(t, mesh);
                        sum += m.rms * m.rms * static_cast<double>(m.compared);
                        n += m.compared;
                        pooledMesh.p99 = std::max(pooledMesh.p99, m.p99);
                        pooledMesh.max = std::max(pooledMesh.max, m.max);
                        pooledMesh.dimmed += m.dimmed;
                    }
                    pooledMesh.rms = std::sqrt(sum / static_cast<double>(std::max(1L, n)));
                }
                const WarpTime& w = times->at(mesh);
                std::cerr << "  warp_mesh " << mesh << ": warp pass " << std::fixed
                          << std::setprecision(2) << w.median << " ms (" << w.min << ".." << w.max
                          << "), adds RMS " << std::setprecision(4) << pooledMesh.rms << " max "
                          << pooledMesh.max << " native px, " << pooledMesh.dimmed
                          << " px dimmed at the edge\n"
                          << std::defaultfloat;
                row(mesh, pooledMesh, &w);
            }
        }
    }
    std::cerr << "wrote " << csvFile << "\n";
    return 0;
}
