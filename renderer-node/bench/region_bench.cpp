// speculum-bench-region: what the paper's region method costs and saves, per tile, measured on
// this machine's GL (llvmpipe in CI). Not a test: it prints a table (and writes it as Markdown
// and CSV with --out). All timings are process CPU time to glFinish per pass, medians with
// quartiles over --runs renders in one process, the variants compared interleaved run by run;
// per tile the region and map are forced to be redone each run, and --walk measures the
// incremental update over a walk through the scene.
#include "speculum/cli/program_options.h"
#include "speculum/common/statistics.h"
#include "speculum/display/tile_projection.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/check.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/renderer.h"

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <epoxy/gl.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <chrono>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

using namespace speculum;
using display::RegionMode;

namespace {

// Quartiles as the tables print them.
struct Stat : Quartiles {
    std::string text() const {
        std::ostringstream o;
        o << std::fixed << std::setprecision(2) << median << " [" << p25 << "-" << p75 << "]";
        return o.str();
    }
    std::string csv() const {
        std::ostringstream o;
        o << median << "," << p25 << "," << p75;
        return o.str();
    }
};

Stat stat(const std::vector<double>& v) {
    return {quartiles(v)};
}

struct Row {
    std::string scene;
    int res = 0;
    int tile = 0;
    std::string shader;
    // e: the exact region's share of the map (a full-rate identify, untimed); eGuess: the
    // share the timed variant generated (its guess, when the sample step guesses).
    double e = 0, eGuess = 0, facesSkipped = 0, mirrorDepthMs = 0;
    // The mirrors' shading with its lookups' texels written (the guess's verification) minus
    // the same shading for the full map: region work done inside the mirror pass.
    double mirrorExtraMs = 0;
    int repairs = 0; // runs whose guess missed texels
    Stat region, genRegion, genFull;
};

// The cluster's environment work over a walk through the scene, frame by frame: every tile of
// the wall rendered with the region method (incremental: texels kept while valid) and with the
// full map of the tiles that show a mirror, interleaved tile by tile; the paper's literal
// strategy 3 is six full generations a frame. Three walks: the scene as it animates (objects
// move, camera turns `yawPerFrame` degrees a frame), the camera alone moving (objects frozen),
// and nothing moving.
template <class MakeRenderer>
int runWalk(std::vector<std::pair<std::string, Scene>>& scenes,
            std::vector<display::TileProjection>& tiles, const WallConfig& wall, int frames,
            const std::vector<int>& resolutions, const std::vector<int>& costs, double yawPerFrame,
            const std::string& out, MakeRenderer makeRenderer) {
    std::ostringstream md, csv;
    md << "| scene | shader | res | walk | region: region + env ms/frame, mean (median "
          "[p25-p75]) | of which region pass | of which mirror depth | "
          "shading extra ms/frame | mirror tiles, full map: env ms/frame, mean (median [p25-p75]) "
          "| literal strategy 3: 6 x "
          "full gen (the animated walk's) ms/frame | region / mirror tiles | (region - depth) / "
          "mirror tiles | region / "
          "literal | (region + extra) / literal | env / full regen | repairs / mirror "
          "tile-frames |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    csv << "scene,shader,res,walk,region_ms,mirror_depth_ms,mirror_tiles_ms,literal_ms,"
           "env_ms,full_gen_ms,region_pass_ms,shading_extra_ms\n";
    const char* walks[] = {"animated", "camera only", "static"};
    for (int cost : costs) {
        for (auto& [sceneName, scene] : scenes) {
            for (int res : resolutions) {
                double animatedFullGen = 0.0; // ms of one full generation, animated walk
                for (int w = 0; w < 3; ++w) {
                    std::vector<std::unique_ptr<node::Renderer>> region, full;
                    for (std::size_t t = 0; t < tiles.size(); ++t) {
                        region.push_back(makeRenderer(scene, RegionMode::Texel, res, cost, false));
                        full.push_back(makeRenderer(scene, RegionMode::Full, res, cost, false));
                    }
                    std::vector<double> regionMs, passMs, depthMs, fullMs, envMs, genMs, extraMs;
                    int misses = 0, shownIn = 0; // repairs over frames 1.., tile-frames shown
                    for (int k = 0; k <= frames; ++k) {
                        const double time = w == 0 ? k / scene.fps : 0.0;
                        CameraPose camera = scene.cameraAt(w == 2 ? 0.0 : k / scene.fps);
                        camera.yawDeg += w == 2 ? 0.0 : yawPerFrame * k;
                        double r = 0, d = 0, fm = 0, env = 0, gen = 0, extra = 0, pass = 0;
                        if (k == 1) {
                            misses = 0;
                            shownIn = 0;
                        }
                        int genTiles = 0;
                        for (std::size_t t = 0; t < tiles.size(); ++t) {
                            Frustum f = tiles[t].frustum(camera);
                            for (auto* rr : {region[t].get(), full[t].get()}) {
                                for (std::size_t i = 0; i < scene.objects.size(); ++i) {
                                    rr->setModelMatrix(i, scene.objects[i].modelAt(time));
                                }
                            }
                            auto s = region[t]->render(f, wall.tileWidth, wall.tileHeight);
                            auto sf = full[t]->render(f, wall.tileWidth, wall.tileHeight);
                            r += s.passCpuMs("region") + s.passCpuMs("env");
                            for (const auto& probe : s.env) {
                                misses += probe.regionMissed;
                                shownIn += 1;
                            }
                            env += s.passCpuMs("env");
                            pass += s.passCpuMs("region");
                            if (!s.env.empty()) {
                                d += std::max(0.0, sf.passCpuMs("opaque") - s.passCpuMs("opaque"));
                                extra += s.passCpuMs("mirror") - sf.passCpuMs("mirror");
                            }
                            fm += sf.passCpuMs("env");
                            if (sf.passCpuMs("env") > 0) {
                                gen += sf.passCpuMs("env");
                                ++genTiles;
                            }
                        }
                        if (k == 0) {
                            continue; // JIT and first maps
                        }
                        regionMs.push_back(r);
                        passMs.push_back(pass);
                        depthMs.push_back(d);
                        fullMs.push_back(fm);
                        envMs.push_back(env);
                        extraMs.push_back(extra);
                        if (genTiles > 0) {
                            genMs.push_back(gen / genTiles);
                        }
                    }
                    // Literal strategy 3 regenerates all six maps every frame whatever moved;
                    // the full-map renderer of a walk where nothing in the environment moves
                    // makes its map once, so every walk of a scene and resolution takes the
                    // full generation the animated walk (w == 0, run first) measured.
                    if (w == 0) {
                        animatedFullGen = genMs.empty() ? 0.0 : median(genMs);
                    }
                    const double fullGen = animatedFullGen;
                    // Per-frame work comes in frames that guess and frames that keep the
                    // guess (EnvProbe::guessDue): the walk's cost is the mean over its frames.
                    auto mean = [](const std::vector<double>& v) {
                        double sum = 0.0;
                        for (double x : v) {
                            sum += x;
                        }
                        return v.empty() ? 0.0 : sum / static_cast<double>(v.size());
                    };
                    const Stat rs = stat(regionMs), fs = stat(fullMs);
                    const double regionMean = mean(regionMs), mirrorTiles = mean(fullMs);
                    const double extra = mean(extraMs);
                    auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
                    const double depth = mean(depthMs);
                    md << std::fixed << std::setprecision(2) << "| " << sceneName << " | "
                       << (cost == 0 ? "cheap" : "x" + std::to_string(cost)) << " | " << res
                       << " | " << walks[w] << " | " << regionMean << " (" << rs.text() << ") | "
                       << mean(passMs) << " | " << depth << " | " << extra << " | " << mirrorTiles
                       << " (" << fs.text() << ") | " << 6.0 * fullGen << " | "
                       << ratio(regionMean, mirrorTiles) << " | "
                       << ratio(regionMean - depth, mirrorTiles) << " | "
                       << ratio(regionMean, 6.0 * fullGen) << " | "
                       << ratio(regionMean + extra, 6.0 * fullGen) << " | "
                       << ratio(mean(envMs), fullGen) << " | " << misses << " / " << shownIn
                       << " |\n";
                    csv << sceneName << "," << cost << "," << res << "," << walks[w] << ","
                        << regionMean << "," << depth << "," << mirrorTiles << "," << 6.0 * fullGen
                        << "," << mean(envMs) << "," << fullGen << "," << mean(passMs) << ","
                        << extra << "\n";
                    std::cerr << "." << std::flush;
                }
            }
        }
    }
    std::cerr << "\n";
    std::cout << "walk of " << frames << " frames per row, " << tiles.size() << " tiles "
              << wall.tileWidth << "x" << wall.tileHeight
              << ", cluster sums of process CPU ms per frame, mean over frames (median [p25-p75]); "
                 "ratios of the means\n"
              << md.str();
    if (!out.empty()) {
        std::ofstream(out + "-walk.md") << md.str();
        std::ofstream(out + "-walk.csv") << csv.str();
    }
    return 0;
}

// The environment map's format and filter (RenderSettings::envFormat, envFilter): per variant,
// the cluster's sums over the tiles that show a mirror, region and map redone every run, the
// variants interleaved tile by tile and run by run. Region: texel granularity (with mipmap it
// falls back to the full map); full: region mode full.
template <class MakeRenderer>
int runFormats(std::vector<std::pair<std::string, Scene>>& scenes,
               std::vector<display::TileProjection>& tiles, const WallConfig& wall, int runs,
               const std::vector<int>& resolutions, const std::vector<int>& costs,
               const std::string& out, MakeRenderer makeRenderer) {
    struct Variant {
        display::EnvFormat format;
        display::EnvFilter filter;
    };
    const Variant variants[] = {{display::EnvFormat::Rgba16F, display::EnvFilter::Linear},
                                {display::EnvFormat::Rgba8, display::EnvFilter::Linear},
                                {display::EnvFormat::Rgba16F, display::EnvFilter::Mipmap},
                                {display::EnvFormat::Rgba8, display::EnvFilter::Mipmap}};
    std::ostringstream md, csv;
    md << "| scene | shader | res | format | filter | region: region pass ms | region: env ms | "
          "region: mirror ms | full: env ms | full: mirror ms | region env / rgba16f-linear | "
          "full env / rgba16f-linear |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    csv << "scene,shader,res,format,filter,region_ms,region_env_ms,region_mirror_ms,full_env_ms,"
           "full_mirror_ms\n";
    for (int cost : costs) {
        for (auto& [sceneName, scene] : scenes) {
            const CameraPose camera = scene.cameraAt(0.0);
            for (int res : resolutions) {
                constexpr std::size_t kVariants = std::size(variants);
                std::array<std::vector<std::unique_ptr<node::Renderer>>, kVariants> region, full;
                std::vector<Frustum> frusta;
                for (const display::TileProjection& t : tiles) {
                    frusta.push_back(t.frustum(camera));
                }
                for (std::size_t v = 0; v < kVariants; ++v) {
                    for (std::size_t t = 0; t < tiles.size(); ++t) {
                        region[v].push_back(makeRenderer(scene, RegionMode::Texel, res, cost, true,
                                                         variants[v].format, variants[v].filter));
                        full[v].push_back(makeRenderer(scene, RegionMode::Full, res, cost, true,
                                                       variants[v].format, variants[v].filter));
                    }
                }
                // Warm-up (shader JIT) and which tiles show a mirror.
                std::vector<std::size_t> mirrorTiles;
                for (std::size_t t = 0; t < tiles.size(); ++t) {
                    bool shows = false;
                    for (std::size_t v = 0; v < kVariants; ++v) {
                        auto s = region[v][t]->render(frusta[t], wall.tileWidth, wall.tileHeight);
                        (void)full[v][t]->render(frusta[t], wall.tileWidth, wall.tileHeight);
                        shows = shows || !s.env.empty();
                    }
                    if (shows) {
                        mirrorTiles.push_back(t);
                    }
                }
                struct Series {
                    std::vector<double> region, env, mirror, fullEnv, fullMirror;
                };
                std::array<Series, kVariants> series;
                for (int i = 0; i < runs; ++i) {
                    std::array<double, 5> zero{};
                    std::array<std::array<double, 5>, kVariants> sum;
                    sum.fill(zero);
                    for (std::size_t t : mirrorTiles) {
                        for (std::size_t v = 0; v < kVariants; ++v) {
                            auto s =
                                region[v][t]->render(frusta[t], wall.tileWidth, wall.tileHeight);
                            auto sf =
                                full[v][t]->render(frusta[t], wall.tileWidth, wall.tileHeight);
                            sum[v][0] += s.passCpuMs("region");
                            sum[v][1] += s.passCpuMs("env");
                            sum[v][2] += s.passCpuMs("mirror");
                            sum[v][3] += sf.passCpuMs("env");
                            sum[v][4] += sf.passCpuMs("mirror");
                        }
                    }
                    for (std::size_t v = 0; v < kVariants; ++v) {
                        series[v].region.push_back(sum[v][0]);
                        series[v].env.push_back(sum[v][1]);
                        series[v].mirror.push_back(sum[v][2]);
                        series[v].fullEnv.push_back(sum[v][3]);
                        series[v].fullMirror.push_back(sum[v][4]);
                    }
                    std::cerr << "." << std::flush;
                }
                const std::string shader = cost == 0 ? "cheap" : "x" + std::to_string(cost);
                for (std::size_t v = 0; v < kVariants; ++v) {
                    const Series& x = series[v];
                    auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
                    md << std::fixed << std::setprecision(2) << "| " << sceneName << " | " << shader
                       << " | " << res << " | " << display::envFormatName(variants[v].format)
                       << " | " << display::envFilterName(variants[v].filter) << " | "
                       << stat(x.region).text() << " | " << stat(x.env).text() << " | "
                       << stat(x.mirror).text() << " | " << stat(x.fullEnv).text() << " | "
                       << stat(x.fullMirror).text() << " | "
                       << ratio(median(x.env), median(series[0].env)) << " | "
                       << ratio(median(x.fullEnv), median(series[0].fullEnv)) << " |\n";
                    csv << sceneName << "," << shader << "," << res << ","
                        << display::envFormatName(variants[v].format) << ","
                        << display::envFilterName(variants[v].filter) << "," << median(x.region)
                        << "," << median(x.env) << "," << median(x.mirror) << ","
                        << median(x.fullEnv) << "," << median(x.fullMirror) << "\n";
                }
                md << "| | | | " << mirrorTiles.size() << " mirror tiles | | | | | | | | |\n";
            }
        }
    }
    std::cerr << "\n";
    std::cout << "tiles " << wall.tileWidth << "x" << wall.tileHeight
              << ", cluster sums over the mirror tiles of process CPU ms per pass to glFinish, "
                 "median [p25-p75] of "
              << runs << " interleaved runs\n"
              << md.str();
    if (!out.empty()) {
        std::ofstream(out + "-formats.md") << md.str();
        std::ofstream(out + "-formats.csv") << csv.str();
    }
    return 0;
}

} // namespace

int main(int argc, char** argv) {
    CLI::App app{"Region-method benchmark: e, region pass and generation times per tile"};
    speculum::cli::ProgramOptions programOptions(app, "speculum-bench-region");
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
    int sampleStep = display::RenderSettings{}.regionSampleStep;
    app.add_option("--sample-step", sampleStep,
                   "Region sample step: 1 = identify at the full rate, 2..16 = guess from one "
                   "sample per step x step pixels, verified in the mirrors' shading")
        ->check(CLI::IsMember({1, 2, 4, 8, 16}));
    bool verifyTexels = display::RenderSettings{}.regionVerifyTexels;
    app.add_flag("--verify-texels", verifyTexels,
                 "Verify the guess by reading back every lookup's texel (region_verify_texels) "
                 "instead of the shading's own check");
    int walk = 0;
    app.add_option("--walk", walk,
                   "Instead: the cluster's environment work over this many frames of a walk "
                   "(animated, camera only, static)")
        ->check(CLI::Range(2, 1000));
    double yawPerFrame = 1.0;
    app.add_option("--yaw-per-frame", yawPerFrame, "Walk: camera turn per frame, degrees");
    std::string wallName = "dome";
    app.add_option("--wall", wallName, "dome (the paper's, default) | planar | a wall file");
    std::string envFormat = display::envFormatName(display::RenderSettings{}.envFormat);
    app.add_option("--env-format", envFormat,
                   "Cube map texel format of every variant: " + display::envFormatList());
    std::string envFilter = display::envFilterName(display::RenderSettings{}.envFilter);
    app.add_option("--env-filter", envFilter,
                   "Cube map sampling of every variant: " + display::envFilterList());
    bool formats = false;
    app.add_flag("--formats", formats,
                 "Instead: env generation and region pass per map format and filter "
                 "(rgba16f/rgba8 x linear/mipmap), cluster sums over the mirror tiles");
    std::vector<int> onlyTiles;
    app.add_option("--tile", onlyTiles, "Per tile: only these tiles (default: every tile)");
    std::vector<std::string> sceneNames{"sphere", "thin disk"};
    app.add_option("--scene", sceneNames, "Scenes to run: sphere, \"thin disk\" (default both)")
        ->check(CLI::IsMember({"sphere", "thin disk"}));
    bool warp = false;
    app.add_flag("--warp", warp,
                 "Instead: time the warp pass against a plain full-screen copy at tile size");
    SPECULUM_PARSE_COMMAND_LINE(app, argc, argv);
    // Quiet unless asked: the tables are the output.
    spdlog::set_level(spdlog::level::warn);
    if (auto s = programOptions.applyLogLevel(); !s) {
        std::cerr << s.error().message << "\n";
        return 1;
    }

    auto parsedFormat = display::parseEnvFormat(envFormat);
    auto parsedFilter = display::parseEnvFilter(envFilter);
    if (!parsedFormat || !parsedFilter) {
        std::cerr << (parsedFormat ? parsedFilter.error().message : parsedFormat.error().message)
                  << "\n";
        return 1;
    }
    auto gl = node::GlContext::createHeadless();
    if (!gl) {
        std::cerr << gl.error().message << "\n";
        return 1;
    }
    auto loadedWall = wallByName(wallName);
    if (!loadedWall) {
        std::cerr << loadedWall.error().message << "\n";
        return 1;
    }
    WallConfig wall = loadedWall.value();
    wall = wall.scaledDown(scale);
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
                warpMs.push_back(s.passCpuMs("warp"));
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
    std::erase_if(scenes, [&](const auto& s) {
        return std::find(sceneNames.begin(), sceneNames.end(), s.first) == sceneNames.end();
    });

    std::vector<display::TileProjection> tiles;
    for (int t = 0; t < wall.nodeCount(); ++t) {
        auto p = display::TileProjection::create(wall, t, ".");
        if (!p) {
            std::cerr << p.error().message << "\n";
            return 1;
        }
        tiles.push_back(std::move(p.value()));
    }
    auto makeFormatRenderer = [&](const Scene& scene, RegionMode mode, int res, int cost,
                                  bool force, display::EnvFormat format,
                                  display::EnvFilter filter) {
        display::RenderSettings settings;
        settings.region = mode;
        settings.envResolution = res;
        settings.forceEnvUpdate = force;
        settings.envShaderCost = cost;
        settings.regionSampleStep = sampleStep;
        settings.regionVerifyTexels = verifyTexels;
        settings.envFormat = format;
        settings.envFilter = filter;
        auto r = node::Renderer::create(scene, settings);
        SPECULUM_CHECK(r.ok()) << r.error().message;
        return std::move(r.value());
    };
    auto makeRenderer = [&](const Scene& scene, RegionMode mode, int res, int cost, bool force) {
        return makeFormatRenderer(scene, mode, res, cost, force, *parsedFormat, *parsedFilter);
    };
    if (formats) {
        return runFormats(scenes, tiles, wall, runs, resolutions, costs, out, makeFormatRenderer);
    }

    if (walk > 0) {
        return runWalk(scenes, tiles, wall, walk, resolutions, costs, yawPerFrame, out,
                       makeRenderer);
    }

    std::vector<Row> rows;
    for (int cost : costs) {
        for (auto& [sceneName, scene] : scenes) {
            CameraPose camera = scene.cameraAt(0.0);
            for (int res : resolutions) {
                for (int tile = 0; tile < wall.nodeCount(); ++tile) {
                    if (!onlyTiles.empty() &&
                        std::find(onlyTiles.begin(), onlyTiles.end(), tile) == onlyTiles.end()) {
                        continue;
                    }
                    Row row{sceneName, res, tile, cost == 0 ? "cheap" : "x" + std::to_string(cost)};
                    // Both variants in one process, interleaved run by run, so load on the
                    // machine hits them alike; region and map are redone every run.
                    auto texel = makeRenderer(scene, RegionMode::Texel, res, cost, true);
                    auto full = makeRenderer(scene, RegionMode::Full, res, cost, true);
                    Frustum f = tiles[static_cast<std::size_t>(tile)].frustum(camera);
                    (void)texel->render(f, wall.tileWidth, wall.tileHeight); // warm-up: JIT
                    (void)full->render(f, wall.tileWidth, wall.tileHeight);
                    {
                        // The guess's region is a superset of the exact one: e, which the
                        // issue's ratios divide by, comes from identifying at the full rate.
                        const int keep = sampleStep;
                        sampleStep = 1;
                        auto exact = makeRenderer(scene, RegionMode::Texel, res, cost, true);
                        sampleStep = keep;
                        const auto s = exact->render(f, wall.tileWidth, wall.tileHeight);
                        row.e = s.env.empty() ? 0.0 : s.env[0].e;
                    }
                    std::vector<double> region, gen, fullGen, opaqueT, opaqueF, e, skipped, mirrorT,
                        mirrorF;
                    int repairs = 0;
                    for (int i = 0; i < runs; ++i) {
                        auto s = texel->render(f, wall.tileWidth, wall.tileHeight);
                        auto sf = full->render(f, wall.tileWidth, wall.tileHeight);
                        region.push_back(s.passCpuMs("region"));
                        gen.push_back(s.passCpuMs("env"));
                        opaqueT.push_back(s.passCpuMs("opaque"));
                        fullGen.push_back(sf.passCpuMs("env"));
                        opaqueF.push_back(sf.passCpuMs("opaque"));
                        mirrorT.push_back(s.passCpuMs("mirror"));
                        mirrorF.push_back(sf.passCpuMs("mirror"));
                        e.push_back(s.env.empty() ? 0.0 : s.env[0].e);
                        repairs += !s.env.empty() && s.env[0].regionMissed;
                        skipped.push_back(s.env.empty() ? 6.0 : s.env[0].facesSkipped);
                    }
                    row.eGuess = median(e);
                    row.facesSkipped = median(skipped);
                    row.region = stat(region);
                    row.genRegion = stat(gen);
                    row.genFull = stat(fullGen);
                    // The region pass draws the mirrors' depth, which the full-map variant
                    // draws in its opaque pass: the difference is that depth's cost.
                    row.mirrorDepthMs = std::max(0.0, median(opaqueF) - median(opaqueT));
                    row.mirrorExtraMs = median(mirrorT) - median(mirrorF);
                    row.repairs = repairs;
                    rows.push_back(row);
                    std::cerr << "." << std::flush;
                }
            }
        }
    }
    std::cerr << "\n";

    std::ostringstream md;
    md << "| scene | shader | res | tile | e | e of the guess | faces skipped | region pass ms | "
          "of which "
          "mirror depth | shading extra ms | region gen ms | full gen ms | gen / (e x full) | "
          "gen / (e of the guess x full) | (region - depth) / full | (region + extra) / full | "
          "(region + extra + gen) / full | repairs |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    std::ostringstream csv;
    csv << "scene,shader,res,tile,e,e_guess,faces_skipped,region_ms,region_p25,region_p75,mirror_"
           "depth_ms,"
           "shading_extra_ms,region_gen_ms,region_gen_p25,region_gen_p75,full_gen_ms,full_gen_p25,"
           "full_gen_p75,repairs\n";
    for (const Row& r : rows) {
        auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
        md << std::fixed << "| " << r.scene << " | " << r.shader << " | " << r.res << " | "
           << r.tile << " | " << std::setprecision(4) << r.e << " | " << r.eGuess << " | "
           << std::setprecision(0) << r.facesSkipped << " | " << std::setprecision(2)
           << r.region.text() << " | " << r.mirrorDepthMs << " | " << r.mirrorExtraMs << " | "
           << r.genRegion.text() << " | " << r.genFull.text() << " | "
           << ratio(r.genRegion.median, r.e * r.genFull.median) << " | "
           << ratio(r.genRegion.median, r.eGuess * r.genFull.median) << " | "
           << ratio(r.region.median - r.mirrorDepthMs, r.genFull.median) << " | "
           << ratio(r.region.median + r.mirrorExtraMs, r.genFull.median) << " | "
           << ratio(r.region.median + r.mirrorExtraMs + r.genRegion.median, r.genFull.median)
           << " | " << r.repairs << " / " << runs << " |\n";
        csv << r.scene << "," << r.shader << "," << r.res << "," << r.tile << "," << r.e << ","
            << r.eGuess << "," << r.facesSkipped << "," << r.region.csv() << "," << r.mirrorDepthMs
            << "," << r.mirrorExtraMs << "," << r.genRegion.csv() << "," << r.genFull.csv() << ","
            << r.repairs << "\n";
    }
    std::cout << "tiles " << wall.tileWidth << "x" << wall.tileHeight << " (" << wallName
              << "), process CPU ms per pass to glFinish, median [p25-p75] of " << runs
              << " interleaved runs\n"
              << md.str();
    if (!out.empty()) {
        std::ofstream(out + ".md") << md.str();
        std::ofstream(out + ".csv") << csv.str();
    }
    return 0;
}
