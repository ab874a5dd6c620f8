// speculum-bench-frame: CPU time of the dome job's frames, per node and pass, in one process.
// Renders every node's tile of the default dome job (the node's nominal dome frustum moved by
// the frame's camera pose, the scene's animation, then the nominal warp) for frames
// 0..--frames-1, one Renderer per node as the nodes hold them, so maps and regions persist
// across frames exactly as on the cluster. Run it with LP_NUM_THREADS=0: llvmpipe then
// rasterises on the calling thread, so the thread's CPU clock (CLOCK_THREAD_CPUTIME_ID) holds
// all of a frame's work and the per-pass times (wall to glFinish) are CPU times too unless
// the machine is oversubscribed. Not a test: it prints a table.
#include "speculum/cli/program_options.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/statistics.h"
#include "speculum/common/wall.h"
#include "speculum/display/tile_projection.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/renderer.h"

#include <CLI/CLI.hpp>

#include <time.h>

#include <algorithm>
#include <iomanip>
#include <iostream>
#include <map>

using namespace speculum;

namespace {

double threadCpuMs() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

} // namespace

int main(int argc, char** argv) {
    CLI::App app{"Dome job frame cost: CPU ms per node and pass, frames after the first"};
    speculum::cli::ProgramOptions programOptions(app, "speculum-bench-frame");
    int frames = 10;
    int scale = 1;
    std::string wallFile;
    app.add_option("--frames", frames, "frames per node (the first is reported apart)")
        ->check(CLI::Range(2, 10000));
    app.add_option("--scale", scale, "divide every pixel size")->check(CLI::Range(1, 64));
    app.add_option("--wall", wallFile, "dome wall (default: the built-in paper dome)");
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    if (auto s = programOptions.applyLogLevel(); !s) {
        std::cerr << s.error().message << "\n";
        return 1;
    }

    auto loaded = wallFile.empty() ? Expected<WallConfig>(defaultWall()) : loadWallConfig(wallFile);
    if (!loaded) {
        std::cerr << loaded.error().message << "\n";
        return 1;
    }
    const WallConfig wall = scale > 1 ? loaded->scaledDown(scale) : loaded.value();
    auto gl = node::GlContext::createHeadless();
    if (!gl) {
        std::cerr << gl.error().message << "\n";
        return 1;
    }
    const Scene scene = defaultScene();
    std::map<std::string, std::vector<double>> passMs; // summed over nodes, per frame
    std::vector<double> frameCpu(static_cast<size_t>(frames), 0.0);
    double firstCpu = 0.0;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        auto projection = display::TileProjection::create(wall, id);
        auto renderer = node::Renderer::create(scene);
        if (!projection || !renderer) {
            std::cerr << (projection ? renderer.error().message : projection.error().message)
                      << "\n";
            return 1;
        }
        node::Renderer& r = *renderer.value();
        if (projection->warp()) {
            r.setWarp(*projection->warp());
        }
        for (int k = 0; k < frames; ++k) {
            const double t = k / scene.fps;
            for (size_t i = 0; i < scene.objects.size(); ++i) {
                r.setModelMatrix(i, scene.objects[i].modelAt(t));
            }
            const Frustum f = projection->frustum(scene.cameraAt(t));
            const double t0 = threadCpuMs();
            const node::RenderStats s = r.render(f, wall.tileWidth, wall.tileHeight);
            const double cpu = threadCpuMs() - t0;
            if (k == 0) {
                firstCpu += cpu;
                continue;
            }
            frameCpu[static_cast<size_t>(k)] += cpu;
            for (const auto& p : s.passes) {
                auto& v = passMs[p.name];
                v.resize(static_cast<size_t>(frames), 0.0);
                v[static_cast<size_t>(k)] += p.ran ? static_cast<double>(p.cpuMicros) / 1e3 : 0.0;
            }
        }
    }
    frameCpu.erase(frameCpu.begin());
    std::cout << std::fixed << std::setprecision(1);
    std::cout << wall.nodeCount() << " nodes, " << wall.tileWidth << "x" << wall.tileHeight
              << ", frames 1.." << frames - 1 << " (frame 0, with JIT warm-up: " << firstCpu
              << " ms CPU)\n";
    std::cout << "CPU per frame, all nodes: median " << median(frameCpu) << " ms (min "
              << *std::min_element(frameCpu.begin(), frameCpu.end()) << ", max "
              << *std::max_element(frameCpu.begin(), frameCpu.end()) << ")\n";
    for (auto& [name, v] : passMs) {
        v.erase(v.begin());
        std::cout << "  " << std::setw(7) << name << ": median " << median(v)
                  << " ms per frame, all nodes\n";
    }
    return 0;
}
