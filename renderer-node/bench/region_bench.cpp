// speculum-bench-region: what the paper's region method costs and saves, per tile, measured on
// this machine's GL (llvmpipe in CI). Not a test: it prints a table (and writes it as Markdown
// and CSV with --out). All timings are medians over --runs renders in one process, CPU time to
// glFinish per pass, with the region and map forced to be redone each run.
#include "speculum/display/warp_lut.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/renderer.h"

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <epoxy/gl.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

using namespace speculum;
using display::RegionMode;

namespace {

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    size_t n = v.size();
    return n == 0 ? 0.0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

double passMs(const node::RenderStats& s, const std::string& name) {
    for (const auto& p : s.passes) {
        if (p.name == name) {
            return p.ran ? static_cast<double>(p.cpuMicros) / 1000.0 : 0.0;
        }
    }
    return 0.0;
}

struct Row {
    std::string scene;
    int res = 0;
    int tile = 0;
    std::string shader;
    double e = 0, facesSkipped = 0, regionMs = 0, genRegionMs = 0, genFullMs = 0, mainMs = 0;
};

} // namespace

int main(int argc, char** argv) {
    CLI::App app{"Region-method benchmark: e, region pass and generation times per tile"};
    int runs = 10;
    int scale = 1;
    std::vector<int> resolutions{256, 512};
    std::vector<int> costs{0};
    std::string out;
    app.add_option("--runs", runs, "Renders per measurement (median)")->check(CLI::Range(3, 1000));
    app.add_option("--scale", scale, "Divide the wall's pixel sizes")->check(CLI::Range(1, 16));
    app.add_option("--res", resolutions, "Cube face sizes");
    app.add_option("--env-cost", costs,
                   "Environment shader cost(s): 0 = the scene's own (cheap) shader, N = N extra "
                   "loop iterations per environment fragment (an expensive shader)");
    app.add_option("--out", out, "Write <out>.md and <out>.csv");
    bool warp = false;
    app.add_flag("--warp", warp,
                 "Instead: time the warp pass against a plain full-screen copy at tile size");
    CLI11_PARSE(app, argc, argv);
    spdlog::set_level(spdlog::level::warn);

    auto gl = node::GlContext::createHeadless();
    if (!gl) {
        std::cerr << gl.error().message << "\n";
        return 1;
    }
    WallConfig wall = planarWall().scaledDown(scale);
    if (warp) {
        // A non-identity table (a 1.5 px shift and a slight zoom): every pixel fetches through
        // the table, as a calibrated projector's would.
        display::WarpLut lut = display::WarpLut::identity(wall.tileWidth, wall.tileHeight);
        for (int y = 0; y < lut.height; ++y) {
            for (int x = 0; x < lut.width; ++x) {
                float* p = lut.at(x, y);
                p[0] = 0.5f + (p[0] - 0.5f) * 0.98f + 1.5f / static_cast<float>(lut.width);
                p[1] = 0.5f + (p[1] - 0.5f) * 0.98f;
            }
        }
        auto r = node::Renderer::create(defaultScene());
        if (!r) {
            std::cerr << r.error().message << "\n";
            return 1;
        }
        Frustum f = tileFrustum(wall, 0, defaultScene().cameraAt(0.0));
        r.value()->setWarp(lut);
        std::vector<double> warpMs, copyMs;
        GLuint dst = 0, dstTex = 0;
        glCreateTextures(GL_TEXTURE_2D, 1, &dstTex);
        glTextureStorage2D(dstTex, 1, GL_RGBA8, wall.tileWidth, wall.tileHeight);
        glCreateFramebuffers(1, &dst);
        glNamedFramebufferTexture(dst, GL_COLOR_ATTACHMENT0, dstTex, 0);
        for (int i = 0; i <= runs; ++i) {
            auto s = r.value()->render(f, wall.tileWidth, wall.tileHeight);
            // A plain copy of the same size, the PA99-less baseline: blit tile -> texture.
            GLint src = 0;
            glGetIntegerv(GL_FRAMEBUFFER_BINDING, &src);
            glFinish();
            auto t0 = std::chrono::steady_clock::now();
            glBlitNamedFramebuffer(static_cast<GLuint>(src), dst, 0, 0, wall.tileWidth,
                                   wall.tileHeight, 0, 0, wall.tileWidth, wall.tileHeight,
                                   GL_COLOR_BUFFER_BIT, GL_NEAREST);
            glFinish();
            double copy =
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                    .count();
            if (i > 0) { // the first run compiles shaders
                warpMs.push_back(passMs(s, "warp"));
                copyMs.push_back(copy);
            }
        }
        std::cout << "warp pass " << wall.tileWidth << "x" << wall.tileHeight << ": median "
                  << median(warpMs) << " ms; plain full-screen copy: median " << median(copyMs)
                  << " ms (" << runs << " runs)\n";
        return 0;
    }
    std::vector<std::pair<std::string, Scene>> scenes;
    scenes.emplace_back("sphere", defaultScene());
    auto disk = parseScene(thinDiskSceneToml(), "thin-disk scene", ".");
    scenes.emplace_back("thin disk", std::move(disk.value()));

    std::vector<Row> rows;
    for (int cost : costs) {
        for (auto& [sceneName, scene] : scenes) {
            CameraPose camera = scene.cameraAt(0.0);
            for (int res : resolutions) {
                for (int tile = 0; tile < wall.nodeCount(); ++tile) {
                    Row row{sceneName, res, tile, cost == 0 ? "cheap" : "x" + std::to_string(cost)};
                    for (RegionMode mode : {RegionMode::Texel, RegionMode::Full}) {
                        display::RenderSettings settings;
                        settings.region = mode;
                        settings.envResolution = res;
                        settings.forceEnvUpdate = true;
                        settings.envShaderCost = cost;
                        auto r = node::Renderer::create(scene, settings);
                        if (!r) {
                            std::cerr << r.error().message << "\n";
                            return 1;
                        }
                        Frustum f = tileFrustum(wall, tile, camera);
                        (void)r.value()->render(f, wall.tileWidth, wall.tileHeight); // warm-up
                        std::vector<double> region, gen, mainPass, e, skipped;
                        for (int i = 0; i < runs; ++i) {
                            auto s = r.value()->render(f, wall.tileWidth, wall.tileHeight);
                            region.push_back(passMs(s, "region"));
                            gen.push_back(passMs(s, "env"));
                            mainPass.push_back(passMs(s, "opaque") + passMs(s, "sky"));
                            e.push_back(s.env.empty() ? 0.0 : s.env[0].e);
                            skipped.push_back(s.env.empty() ? 6.0 : s.env[0].facesSkipped);
                        }
                        if (mode == RegionMode::Texel) {
                            row.e = median(e);
                            row.facesSkipped = median(skipped);
                            row.regionMs = median(region);
                            row.genRegionMs = median(gen);
                            row.mainMs = median(mainPass);
                        } else {
                            row.genFullMs = median(gen);
                        }
                    }
                    rows.push_back(row);
                    std::cerr << "." << std::flush;
                }
            }
        }
    }
    std::cerr << "\n";

    std::ostringstream md;
    md << "| scene | shader | res | tile | e | faces skipped | region pass ms | region gen ms | "
          "full gen ms | gen / (e x full) | region pass / full | (region + gen) / full |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    std::ostringstream csv;
    csv << "scene,shader,res,tile,e,faces_skipped,region_ms,region_gen_ms,full_gen_ms,main_ms\n";
    for (const Row& r : rows) {
        auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
        md << std::fixed << "| " << r.scene << " | " << r.shader << " | " << r.res << " | "
           << r.tile << " | " << std::setprecision(4) << r.e << " | " << std::setprecision(0)
           << r.facesSkipped << " | " << std::setprecision(2) << r.regionMs << " | "
           << r.genRegionMs << " | " << r.genFullMs << " | "
           << ratio(r.genRegionMs, r.e * r.genFullMs) << " | " << ratio(r.regionMs, r.genFullMs)
           << " | " << ratio(r.regionMs + r.genRegionMs, r.genFullMs) << " |\n";
        csv << r.scene << "," << r.shader << "," << r.res << "," << r.tile << "," << r.e << ","
            << r.facesSkipped << "," << r.regionMs << "," << r.genRegionMs << "," << r.genFullMs
            << "," << r.mainMs << "\n";
    }
    std::cout << "tiles " << wall.tileWidth << "x" << wall.tileHeight << ", medians of " << runs
              << " runs\n"
              << md.str();
    if (!out.empty()) {
        std::ofstream(out + ".md") << md.str();
        std::ofstream(out + ".csv") << csv.str();
    }
    return 0;
}
