// The paper's method on llvmpipe: a tile shaded from the region-restricted environment map must
// be identical (0 differing pixels) to the tile shaded from a fully generated map, for every
// granularity, several scenes and all six tiles; passes a tile does not need must not run; and
// the measured region fractions follow the paper's Fig. 2 (thin disk << sphere, one tile <<
// the whole view).
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <iostream>

using namespace speculum;
using display::RegionMode;

namespace {

const char* kSphere = R"([[object]]
name = "mirror_ball"
mesh = "sphere"
radius = 1.0
segments = 96
rings = 48
material = "chrome"
position = [0.0, 1.0, -1.0]

)";

// A large sphere seen almost edge-on at its rim: grazing reflections, straddling cube edges.
const char* kGrazing = R"([[object]]
name = "mirror_big"
mesh = "sphere"
radius = 2.5
segments = 128
rings = 64
material = "chrome"
position = [1.8, 1.0, -2.5]

)";

Scene parse(const std::string& toml) {
    auto s = parseScene(toml, "RegionGLTest", ".");
    SPECULUM_CHECK(s.ok()) << s.error().message;
    return std::move(s.value());
}

class RegionGLTest : public test::GlTest {
protected:
    struct Result {
        ImageRGBA8 image;
        node::RenderStats stats;
    };

    // sampleStep 0: the settings' default (the reduced-rate guess).
    Result render(const Scene& scene, RegionMode mode, int tile, const CameraPose& camera,
                  int res = 128, int sampleStep = 0,
                  display::EnvFormat format = display::EnvFormat::Rgba16F,
                  display::EnvFilter filter = display::EnvFilter::Linear,
                  bool verifyTexels = false) {
        display::RenderSettings settings;
        settings.regionVerifyTexels = verifyTexels;
        settings.region = mode;
        settings.envFormat = format;
        settings.envFilter = filter;
        settings.envResolution = res;
        if (sampleStep > 0) {
            settings.regionSampleStep = sampleStep;
        }
        auto r = node::Renderer::create(scene, settings);
        SPECULUM_CHECK(r.ok()) << r.error().message;
        WallConfig wall = planarWall().scaledDown(4);
        Frustum f = tile < 0 ? wallFrustum(wall, camera) : tileFrustum(wall, tile, camera);
        int w = tile < 0 ? wall.totalWidth() : wall.tileWidth;
        int h = tile < 0 ? wall.totalHeight() : wall.tileHeight;
        Result out;
        out.stats = r.value()->render(f, w, h);
        out.image = r.value()->readback();
        return out;
    }

    // The tile a fresh renderer with a full map draws for the same settings, objects at time t
    // and frustum: what an incremental region map must equal, pixel for pixel.
    ImageRGBA8 freshFullMap(const Scene& scene, display::RenderSettings settings, double t,
                            const Frustum& f, const WallConfig& wall) {
        settings.region = RegionMode::Full;
        auto fresh = node::Renderer::create(scene, settings);
        SPECULUM_CHECK(fresh.ok()) << fresh.error().message;
        for (std::size_t i = 0; i < scene.objects.size(); ++i) {
            fresh.value()->setModelMatrix(i, scene.objects[i].modelAt(t));
        }
        fresh.value()->render(f, wall.tileWidth, wall.tileHeight);
        return fresh.value()->readback();
    }

    const node::PassTiming* pass(const node::RenderStats& s, const std::string& name) {
        for (const auto& p : s.passes) {
            if (p.name == name) {
                return &p;
            }
        }
        return nullptr;
    }
};

} // namespace

TEST_F(RegionGLTest, RegionMapTilesAreIdenticalToFullMapTiles) {
    struct Case {
        std::string name;
        std::string mirror;
        CameraPose camera;
    };
    CameraPose front;
    front.position = {0.0, 1.6, 5.5};
    front.pitchDeg = -8.0;
    CameraPose side; // the mirror partly off the tiles, seen from the side and above
    side.position = {2.5, 2.8, 3.0};
    side.yawDeg = 30.0;
    side.pitchDeg = -25.0;
    std::vector<Case> cases = {{"sphere", kSphere, front},
                               {"sphere-side", kSphere, side},
                               {"disk", "", front},
                               {"grazing", kGrazing, front}};
    const RegionMode modes[] = {RegionMode::Texel, RegionMode::Block8, RegionMode::FaceBox,
                                RegionMode::WholeFace};
    auto dir = test::outputDir("RegionGLTest");
    int tilesWithMirror = 0;
    for (const Case& c : cases) {
        Scene scene =
            parse(c.mirror.empty() ? thinDiskSceneToml() : defaultSceneWithMirror(c.mirror));
        for (int tile = 0; tile < 6; ++tile) {
            Result full = render(scene, RegionMode::Full, tile, c.camera);
            bool mirrorInTile = !full.stats.env.empty();
            tilesWithMirror += mirrorInTile;
            // Every granularity with the default (guessed, verified) region, and the texel
            // granularity identified first at the full rate.
            for (int k = 0; k < 5; ++k) {
                const RegionMode mode = k < 4 ? modes[k] : RegionMode::Texel;
                const int step = k < 4 ? 0 : 1;
                Result region = render(scene, mode, tile, c.camera, 128, step);
                std::string name = c.name + "-tile" + std::to_string(tile) + "-" +
                                   display::regionModeName(mode) + (step == 1 ? "-fullrate" : "");
                // Exact: every texel the shading pass reads with a non-zero weight was
                // generated, so not a single pixel may differ.
                EXPECT_TRUE(test::imagesMatch(region.image, full.image, {0, 0, 0.0}, name));
                ASSERT_EQ(region.stats.env.size(), full.stats.env.size()) << name;
                for (size_t i = 0; i < region.stats.env.size(); ++i) {
                    const auto& env = region.stats.env[i];
                    // 0 where the mirror's bounds reach into the tile but no pixel shows it.
                    EXPECT_GE(env.e, 0.0) << name;
                    EXPECT_LE(env.e, 1.0) << name;
                    // Fragments shaded while generating (overdraw included): never more than
                    // for the full map, and fewer whenever the region is smaller.
                    EXPECT_LE(env.shadedTexels, full.stats.env[i].shadedTexels) << name;
                    if (mode == RegionMode::Texel && env.e < 0.9) {
                        EXPECT_LT(env.shadedTexels, full.stats.env[i].shadedTexels) << name;
                    }
                }
            }
            if (tile == 1) {
                (void)writeImage(full.image, dir / (c.name + "-tile1.png"));
            }
        }
    }
    EXPECT_GT(tilesWithMirror, 8) << "the cases must put mirrors in many tiles";
}

// The map's format and filter (RenderSettings::envFormat, envFilter) at 64 texels a face: in
// RGBA8 the region map is exact as in RGBA16F (the region does not depend on the texels'
// encoding), at the default guessed region, at the full-rate one and in blocks; with mipmap the
// region covers every lookup's LOD footprint, and the tile equals the one shaded from a full
// mipmapped map, in texels and in blocks; at a face size that is not a power of two the region
// method makes the whole map (the pass says so). The variants must also differ from the
// half-float, level-0 tile, or the settings did nothing.
TEST_F(RegionGLTest, RegionMapTilesAreIdenticalInEveryEnvFormatAndFilter) {
    using display::EnvFilter;
    using display::EnvFormat;
    CameraPose front;
    front.position = {0.0, 1.6, 5.5};
    front.pitchDeg = -8.0;
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"sphere", kSphere}, {"disk", ""}, {"grazing", kGrazing}};
    constexpr int kRes = 64;
    int rgba8Differs = 0, mipmapDiffers = 0, mipmapRegionSmaller = 0;
    for (const auto& [caseName, mirror] : cases) {
        Scene scene = parse(mirror.empty() ? thinDiskSceneToml() : defaultSceneWithMirror(mirror));
        for (int tile : {1, 4}) {
            const std::string at = caseName + "-tile" + std::to_string(tile) + "-res64";
            Result half = render(scene, RegionMode::Full, tile, front, kRes);
            Result full8 = render(scene, RegionMode::Full, tile, front, kRes, 0, EnvFormat::Rgba8);
            rgba8Differs += compareImages(full8.image, half.image, 0).pixelsOverThreshold > 0;
            for (const auto& [mode, step] :
                 {std::pair{RegionMode::Texel, 0}, std::pair{RegionMode::Texel, 1},
                  std::pair{RegionMode::Block8, 0}}) {
                Result region = render(scene, mode, tile, front, kRes, step, EnvFormat::Rgba8);
                EXPECT_TRUE(test::imagesMatch(region.image, full8.image, {0, 0, 0.0},
                                              at + "-rgba8-" + display::regionModeName(mode) +
                                                  (step == 1 ? "-fullrate" : "")));
            }
            for (EnvFormat format : {EnvFormat::Rgba16F, EnvFormat::Rgba8}) {
                Result fullMip = render(scene, RegionMode::Full, tile, front, kRes, 0, format,
                                        EnvFilter::Mipmap);
                for (RegionMode mode : {RegionMode::Texel, RegionMode::Block8}) {
                    const std::string name = at + "-mipmap-" + display::envFormatName(format) +
                                             "-" + display::regionModeName(mode);
                    Result regionMip =
                        render(scene, mode, tile, front, kRes, 0, format, EnvFilter::Mipmap);
                    EXPECT_TRUE(
                        test::imagesMatch(regionMip.image, fullMip.image, {0, 0, 0.0}, name));
                    ASSERT_EQ(regionMip.stats.env.size(), fullMip.stats.env.size()) << name;
                    if (!regionMip.stats.env.empty()) {
                        const auto& env = regionMip.stats.env[0];
                        EXPECT_TRUE(pass(regionMip.stats, "region")->ran) << name;
                        EXPECT_LE(env.shadedTexels, fullMip.stats.env[0].shadedTexels) << name;
                        mipmapRegionSmaller += mode == RegionMode::Texel && env.e < 0.9;
                    }
                }
                if (format == EnvFormat::Rgba16F) {
                    mipmapDiffers +=
                        compareImages(fullMip.image, half.image, 0).pixelsOverThreshold > 0;
                }
            }
        }
    }
    EXPECT_GT(rgba8Differs, 0) << "RGBA8 maps gave the same tiles as RGBA16F ones";
    EXPECT_GT(mipmapDiffers, 0) << "mipmapped maps gave the same tiles as level-0 ones";
    EXPECT_GT(mipmapRegionSmaller, 0) << "the mipmapped region was never smaller than the map";

    // 48 texels a face: no power of two, so the region method makes the whole map.
    Scene scene = parse(defaultSceneWithMirror(kSphere));
    Result fullMip =
        render(scene, RegionMode::Full, 1, front, 48, 0, EnvFormat::Rgba16F, EnvFilter::Mipmap);
    Result regionMip =
        render(scene, RegionMode::Texel, 1, front, 48, 0, EnvFormat::Rgba16F, EnvFilter::Mipmap);
    EXPECT_TRUE(test::imagesMatch(regionMip.image, fullMip.image, {0, 0, 0.0}, "mipmap-res48"));
    ASSERT_EQ(regionMip.stats.env.size(), 1u);
    EXPECT_FALSE(pass(regionMip.stats, "region")->ran);
    EXPECT_EQ(pass(regionMip.stats, "region")->note,
              "env_filter mipmap: region method falls back to the full map");
    EXPECT_DOUBLE_EQ(regionMip.stats.env[0].e, 1.0);
}

// The reduced-rate guess at every sample step: whatever it misses, the mirror's shading finds and
// repairs, so the tile equals the one shaded from a full map pixel for pixel, in every scene and
// tile; at 512 texels a face (the texels finer than the samples) as well as at 128.
TEST_F(RegionGLTest, ReducedRateGuessTilesAreIdenticalToFullMapTiles) {
    CameraPose front;
    front.position = {0.0, 1.6, 5.5};
    front.pitchDeg = -8.0;
    CameraPose side;
    side.position = {2.5, 2.8, 3.0};
    side.yawDeg = 30.0;
    side.pitchDeg = -25.0;
    const std::vector<std::pair<std::string, std::pair<std::string, CameraPose>>> cases = {
        {"sphere", {kSphere, front}},
        {"sphere-side", {kSphere, side}},
        {"disk", {"", front}},
        {"grazing", {kGrazing, front}}};
    int repaired = 0;
    for (const auto& [caseName, c] : cases) {
        Scene scene =
            parse(c.first.empty() ? thinDiskSceneToml() : defaultSceneWithMirror(c.first));
        for (int res : {128, 512}) {
            for (int tile = 0; tile < 6; ++tile) {
                Result full = render(scene, RegionMode::Full, tile, c.second, res);
                for (int step : {2, 4, 8, 16}) {
                    if (res == 512 && step != 8) {
                        continue; // the default step only: a 512 map is the dear part
                    }
                    Result guessed = render(scene, RegionMode::Texel, tile, c.second, res, step);
                    const std::string name = caseName + "-tile" + std::to_string(tile) + "-res" +
                                             std::to_string(res) + "-step" + std::to_string(step);
                    EXPECT_TRUE(test::imagesMatch(guessed.image, full.image, {0, 0, 0.0}, name));
                    for (const auto& env : guessed.stats.env) {
                        repaired += env.regionMissed;
                    }
                }
            }
        }
    }
    // The coarse steps miss texels somewhere (found by the shading's own check): the repair
    // path ran, and its tiles are among those that matched.
    EXPECT_GT(repaired, 0);
}

// region_verify_texels: every lookup's texel written, read back and marked instead of the
// shading's own check. The same guess, so the same tiles: identical to the full map's.
TEST_F(RegionGLTest, GuessVerifiedByReadBackTexelsGivesTheSameTiles) {
    CameraPose front;
    front.position = {0.0, 1.6, 5.5};
    front.pitchDeg = -8.0;
    for (const std::string& mirror : {std::string(kSphere), std::string(kGrazing)}) {
        Scene scene = parse(defaultSceneWithMirror(mirror));
        for (int tile = 0; tile < 6; ++tile) {
            Result full = render(scene, RegionMode::Full, tile, front);
            for (int step : {4, 16}) {
                Result checked = render(scene, RegionMode::Texel, tile, front, 128, step);
                Result read = render(scene, RegionMode::Texel, tile, front, 128, step,
                                     display::EnvFormat::Rgba16F, display::EnvFilter::Linear, true);
                const std::string name = std::string(mirror == kSphere ? "sphere" : "grazing") +
                                         "-tile" + std::to_string(tile) + "-step" +
                                         std::to_string(step);
                EXPECT_TRUE(test::imagesMatch(read.image, full.image, {0, 0, 0.0}, name + "-read"));
                EXPECT_TRUE(test::imagesMatch(checked.image, read.image, {0, 0, 0.0}, name));
                ASSERT_EQ(checked.stats.env.size(), read.stats.env.size()) << name;
                for (std::size_t i = 0; i < read.stats.env.size(); ++i) {
                    // Both check the same lookups against the same texels.
                    EXPECT_EQ(checked.stats.env[i].regionMissed, read.stats.env[i].regionMissed)
                        << name;
                }
            }
        }
    }
}

// The thin disk's rim is thinner than a block of 8 x 8 pixels: only its hard edges, drawn as
// lines, put it in the guess. With them the guess holds every texel the shading reads, so no
// tile needs a repair.
TEST_F(RegionGLTest, HardEdgesPutTheThinDiskRimInTheGuess) {
    CameraPose front;
    front.position = {0.0, 1.6, 5.5};
    front.pitchDeg = -8.0;
    Scene disk = parse(thinDiskSceneToml());
    int shown = 0;
    for (int tile = 0; tile < 6; ++tile) {
        Result r = render(disk, RegionMode::Texel, tile, front, 256, 8);
        for (const auto& env : r.stats.env) {
            shown += env.mirrorPixels > 0;
            EXPECT_FALSE(env.regionMissed) << "tile " << tile;
        }
    }
    EXPECT_GT(shown, 0);
}

// Where the thin disk's two faces meet at its rim, a pixel holds fragments of both at the same
// depth, reflecting different directions. The full-rate region pass must keep the fragment the
// shading keeps (the last drawn, LEQUAL): found on full-size tiles, where rim pixels are exact
// ties; the reduced tiles above have none.
TEST_F(RegionGLTest, FullRateRegionKeepsTheFragmentTheShadingKeepsAtTheThinDisksRim) {
    Scene disk = parse(thinDiskSceneToml());
    const CameraPose camera = disk.cameraAt(0.0);
    const WallConfig wall = planarWall();
    int mirrorPixels = 0;
    for (int tile : {1, 4}) {
        ImageRGBA8 images[2];
        for (int k = 0; k < 2; ++k) {
            display::RenderSettings settings;
            settings.envResolution = 256;
            settings.region = k == 0 ? RegionMode::Full : RegionMode::Texel;
            settings.regionSampleStep = 1;
            auto r = node::Renderer::create(disk, settings);
            ASSERT_TRUE(r.ok()) << r.error().message;
            auto stats =
                r.value()->render(tileFrustum(wall, tile, camera), wall.tileWidth, wall.tileHeight);
            for (const auto& env : stats.env) {
                mirrorPixels += k == 1 ? static_cast<int>(env.mirrorPixels) : 0;
            }
            images[k] = r.value()->readback();
        }
        EXPECT_TRUE(test::imagesMatch(images[1], images[0], {0, 0, 0.0},
                                      "disk-rim-fullrate-tile" + std::to_string(tile)));
    }
    EXPECT_GT(mirrorPixels, 100000) << "the disk must fill much of tiles 1 and 4";
}

TEST_F(RegionGLTest, MirrorPixelsShowTheEnvironmentNotBlack) {
    CameraPose camera;
    camera.position = {0.0, 1.6, 5.5};
    camera.pitchDeg = -8.0;
    Result r = render(defaultScene(), RegionMode::Texel, 1, camera);
    // Tile 1 is the top centre: the mirror ball's upper half. Its centre pixel reflects the
    // scene behind the viewer and the sky, never the cleared (black) map.
    const std::uint8_t* p = r.image.at(r.image.width / 2, r.image.height - 20);
    EXPECT_GT(int(p[0]) + p[1] + p[2], 60);
    EXPECT_GT(nonUniformFraction(r.image), 0.3);
}

TEST_F(RegionGLTest, TilesWithoutAMirrorRunNoEnvironmentPasses) {
    CameraPose camera;
    camera.position = {0.0, 1.6, 5.5};
    camera.pitchDeg = -8.0;
    for (int tile : {0, 3}) { // left column: the mirror ball is in the centre column
        Result r = render(defaultScene(), RegionMode::Texel, tile, camera);
        EXPECT_TRUE(r.stats.env.empty());
        for (const char* name : {"region", "env"}) {
            const auto* p = pass(r.stats, name);
            ASSERT_NE(p, nullptr) << name;
            EXPECT_FALSE(p->ran) << name;
            EXPECT_EQ(p->note, "no mirror in this tile");
        }
    }
}

TEST_F(RegionGLTest, StaticSceneDoesNoEnvironmentWorkAfterItsFirstFrame) {
    Scene scene = defaultScene();
    display::RenderSettings settings;
    settings.envResolution = 128;
    auto r = node::Renderer::create(scene, settings);
    ASSERT_TRUE(r.ok());
    WallConfig wall = planarWall().scaledDown(4);
    CameraPose camera = scene.cameraAt(0.0);
    auto first = r.value()->render(tileFrustum(wall, 1, camera), wall.tileWidth, wall.tileHeight);
    ASSERT_TRUE(pass(first, "region")->ran);
    ASSERT_TRUE(pass(first, "env")->ran);
    ImageRGBA8 a = r.value()->readback();
    auto second = r.value()->render(tileFrustum(wall, 1, camera), wall.tileWidth, wall.tileHeight);
    EXPECT_FALSE(pass(second, "region")->ran);
    EXPECT_EQ(pass(second, "region")->note, "view and objects unchanged");
    EXPECT_FALSE(pass(second, "env")->ran);
    EXPECT_TRUE(test::imagesMatch(r.value()->readback(), a, {0, 0, 0.0}, "static-second-frame"));
    // The camera moves: the region is identified again; the map renders only texels it did
    // not hold yet (none here: the new region lies in cells rendered already), and the tile
    // still equals one shaded from a full map.
    camera.position.x += 0.3;
    auto third = r.value()->render(tileFrustum(wall, 1, camera), wall.tileWidth, wall.tileHeight);
    EXPECT_TRUE(pass(third, "region")->ran);
    ASSERT_EQ(third.env.size(), 1u);
    EXPECT_LT(third.env[0].renderedTexels, first.env[0].renderedTexels);
    Result full = render(scene, RegionMode::Full, 1, camera);
    EXPECT_TRUE(test::imagesMatch(r.value()->readback(), full.image, {0, 0, 0.0}, "static-moved"));
}

// The update policy keeps texels from frame to frame and renders only what became needed or
// was covered by something that moved. Over a walk of the default scene (camera moving about
// 1 degree a frame, objects bobbing and spinning) every frame's tile must still equal the tile
// shaded from a freshly generated full map, for the sphere and the grazing big sphere, in every
// tile that shows the mirror, and the incremental frames must render a fraction of the map.
TEST_F(RegionGLTest, IncrementalUpdateEqualsAFullMapEveryFrame) {
    const std::vector<std::pair<std::string, std::string>> cases = {{"sphere", kSphere},
                                                                    {"grazing", kGrazing}};
    auto dir = test::outputDir("RegionGLTest");
    WallConfig wall = planarWall().scaledDown(4);
    for (const auto& [name, mirror] : cases) {
        Scene scene = parse(defaultSceneWithMirror(mirror));
        for (int tile : {1, 4}) {
            display::RenderSettings settings;
            settings.envResolution = 128;
            auto incremental = node::Renderer::create(scene, settings);
            ASSERT_TRUE(incremental.ok()) << incremental.error().message;
            std::uint64_t later = 0, firstFrame = 0;
            const int frames = 8;
            for (int k = 0; k < frames; ++k) {
                const double t = 0.6 * k; // 18 frames of the scene's 30 fps apart
                CameraPose camera = scene.cameraAt(t);
                camera.yawDeg += 1.0 * k; // plus a turn of 1 degree a frame
                Frustum f = tileFrustum(wall, tile, camera);
                for (std::size_t i = 0; i < scene.objects.size(); ++i) {
                    incremental.value()->setModelMatrix(i, scene.objects[i].modelAt(t));
                }
                auto stats = incremental.value()->render(f, wall.tileWidth, wall.tileHeight);
                ImageRGBA8 image = incremental.value()->readback();

                const ImageRGBA8 full = freshFullMap(scene, settings, t, f, wall);
                const std::string label = name + "-incremental-tile" + std::to_string(tile) +
                                          "-frame" + std::to_string(k);
                EXPECT_TRUE(test::imagesMatch(image, full, {0, 0, 0.0}, label));
                ASSERT_EQ(stats.env.size(), 1u) << label;
                (k == 0 ? firstFrame : later) += stats.env[0].renderedTexels;
            }
            // Objects move every frame, so something is rendered, but far less than anew.
            EXPECT_GT(later, 0u) << name << " tile " << tile;
            EXPECT_LT(later / (frames - 1), firstFrame / 2) << name << " tile " << tile;
        }
    }
}

// The reduced-rate guess sees the mirrors alone, from the view: it is kept while only other
// objects move, kept and checked by the shading while the camera turns a little and its eye
// barely moves (EnvProbe::guessDue), and drawn again once the eye has moved. Every frame's tile
// equals the tile shaded from a freshly generated full map, with 0 differing pixels.
TEST_F(RegionGLTest, GuessIsKeptWhileOnlyTheViewBarelyMoves) {
    Scene scene = parse(defaultSceneWithMirror(kSphere));
    WallConfig wall = planarWall().scaledDown(4);
    display::RenderSettings settings;
    settings.envResolution = 128;
    auto incremental = node::Renderer::create(scene, settings);
    ASSERT_TRUE(incremental.ok()) << incremental.error().message;
    struct Step {
        double yawDeg;   // turn since frame 0
        double moveX;    // eye moved since frame 0
        bool guessDrawn; // expected
        const char* what;
    };
    // At 128 texels a face the eye may move half a texel (1/128 rad) as seen from the mirror,
    // ~4 cm at its ~5 m; the scene's objects move between all frames (1/30 s apart).
    const Step steps[] = {{0.0, 0.0, true, "first"},       {0.0, 0.0, false, "objects moved"},
                          {0.3, 0.0, false, "turned 0.3"}, {0.6, 0.001, false, "turned 0.6"},
                          {0.6, 0.2, true, "eye moved"},   {0.9, 0.2, false, "turned again"}};
    int checked = 0;
    for (std::size_t k = 0; k < std::size(steps); ++k) {
        const double t = static_cast<double>(k) / scene.fps;
        CameraPose camera = scene.cameraAt(0.0);
        camera.yawDeg += steps[k].yawDeg;
        camera.position.x += steps[k].moveX;
        Frustum f = tileFrustum(wall, 1, camera);
        for (std::size_t i = 0; i < scene.objects.size(); ++i) {
            incremental.value()->setModelMatrix(i, scene.objects[i].modelAt(t));
        }
        auto stats = incremental.value()->render(f, wall.tileWidth, wall.tileHeight);
        ASSERT_EQ(stats.env.size(), 1u) << steps[k].what;
        EXPECT_EQ(stats.env[0].guessDrawn, steps[k].guessDrawn) << steps[k].what;
        if (k == 1) {
            EXPECT_FALSE(pass(stats, "region")->ran) << steps[k].what;
            EXPECT_EQ(pass(stats, "region")->note,
                      "view and mirrors unchanged (the guess leaves the rest out)");
            EXPECT_TRUE(pass(stats, "env")->ran) << "the moving objects' texels are redone";
        }
        checked += !steps[k].guessDrawn && k > 1;
        const ImageRGBA8 full = freshFullMap(scene, settings, t, f, wall);
        EXPECT_TRUE(test::imagesMatch(incremental.value()->readback(), full, {0, 0, 0.0},
                                      std::string("guess-kept-") + std::to_string(k)))
            << steps[k].what;
    }
    EXPECT_EQ(checked, 3);
}

// A mirror crossing a tile's edge: the camera turning 1 degree a frame brings points of it into
// view that the last guess never sampled. On tiles 2 and 5 of the half-size planar wall the
// sphere enters at the edge, its centre outside the view: such a guess is not allowed the turn
// (EnvProbe::guessDue), so every turned frame draws a new one and no turned check misses (when
// the turn was allowed there, the first turned check missed on each and was repaired; before a
// miss ended the allowance, every other frame). Every frame equals a fresh full map, and some
// guesses still stand through the walk's turns where the mirror lies wholly in view.
TEST_F(RegionGLTest, AMirrorEnteringATileIsNotAllowedTheTurn) {
    Scene scene = defaultScene();
    WallConfig wall = planarWall().scaledDown(2);
    display::RenderSettings settings;
    settings.envResolution = 256;
    int turnedMisses = 0, kept = 0, shown = 0;
    for (int tile = 0; tile < wall.nodeCount(); ++tile) {
        auto incremental = node::Renderer::create(scene, settings);
        ASSERT_TRUE(incremental.ok()) << incremental.error().message;
        for (int k = 0; k < 8; ++k) {
            const double t = k / scene.fps;
            CameraPose camera = scene.cameraAt(t);
            camera.yawDeg += 1.0 * k;
            Frustum f = tileFrustum(wall, tile, camera);
            for (std::size_t i = 0; i < scene.objects.size(); ++i) {
                incremental.value()->setModelMatrix(i, scene.objects[i].modelAt(t));
            }
            auto stats = incremental.value()->render(f, wall.tileWidth, wall.tileHeight);
            for (const auto& env : stats.env) {
                turnedMisses += env.regionMissed && !env.guessDrawn;
                kept += k > 0 && !env.guessDrawn;
                shown += k > 0;
            }
            const ImageRGBA8 full = freshFullMap(scene, settings, t, f, wall);
            EXPECT_TRUE(test::imagesMatch(incremental.value()->readback(), full, {0, 0, 0.0},
                                          "turn-allowance-" + std::to_string(tile) + "-" +
                                              std::to_string(k)))
                << "tile " << tile << " frame " << k;
        }
    }
    EXPECT_EQ(turnedMisses, 0) << "a guess kept through the turn missed";
    EXPECT_GT(kept, 0) << "no guess stood through the walk: every frame guessed anew";
    EXPECT_LT(kept, shown);
}

// The same walk with mipmapped maps (64 texels a face, one tile, four frames): texels kept from
// frame to frame and the mip chain made again from level 0 must still equal a fresh full map.
TEST_F(RegionGLTest, IncrementalMipmappedUpdateEqualsAFullMapEveryFrame) {
    Scene scene = parse(defaultSceneWithMirror(kSphere));
    WallConfig wall = planarWall().scaledDown(4);
    display::RenderSettings settings;
    settings.envResolution = 64;
    settings.envFilter = display::EnvFilter::Mipmap;
    auto incremental = node::Renderer::create(scene, settings);
    ASSERT_TRUE(incremental.ok()) << incremental.error().message;
    std::uint64_t later = 0, firstFrame = 0;
    const int frames = 4;
    for (int k = 0; k < frames; ++k) {
        const double t = 0.6 * k;
        CameraPose camera = scene.cameraAt(t);
        camera.yawDeg += 1.0 * k;
        Frustum f = tileFrustum(wall, 1, camera);
        for (std::size_t i = 0; i < scene.objects.size(); ++i) {
            incremental.value()->setModelMatrix(i, scene.objects[i].modelAt(t));
        }
        auto stats = incremental.value()->render(f, wall.tileWidth, wall.tileHeight);
        const ImageRGBA8 full = freshFullMap(scene, settings, t, f, wall);
        EXPECT_TRUE(test::imagesMatch(incremental.value()->readback(), full, {0, 0, 0.0},
                                      "mipmap-incremental-frame" + std::to_string(k)));
        ASSERT_EQ(stats.env.size(), 1u);
        (k == 0 ? firstFrame : later) += stats.env[0].renderedTexels;
    }
    EXPECT_LT(later / (frames - 1), firstFrame) << "texels are kept from frame to frame";
}

TEST_F(RegionGLTest, ThinDiskAndOneTileNeedLessThanSphereAndWholeView) {
    CameraPose camera;
    camera.position = {0.0, 1.6, 5.5};
    camera.pitchDeg = -8.0;
    Scene sphere = parse(defaultSceneWithMirror(kSphere));
    Scene disk = parse(thinDiskSceneToml());
    double eSphereWhole = render(sphere, RegionMode::Texel, -1, camera).stats.env.at(0).e;
    double eDiskWhole = render(disk, RegionMode::Texel, -1, camera).stats.env.at(0).e;
    double eSphereTile1 = render(sphere, RegionMode::Texel, 1, camera).stats.env.at(0).e;
    double eSphereTile4 = render(sphere, RegionMode::Texel, 4, camera).stats.env.at(0).e;
    std::cout << "e: sphere whole view " << eSphereWhole << ", tile 1 " << eSphereTile1
              << ", tile 4 " << eSphereTile4 << "; disk whole view " << eDiskWhole << "\n";
    // Fig. 2: a thin disk reflects a narrow cone of directions; a sphere nearly everything.
    EXPECT_LT(eDiskWhole, 0.25 * eSphereWhole);
    // One tile of the wall shows part of the sphere, so it needs part of its map.
    EXPECT_LT(eSphereTile1, eSphereWhole);
    EXPECT_LT(eSphereTile4, eSphereWhole);
    EXPECT_GT(eSphereWhole, 0.3);
}
