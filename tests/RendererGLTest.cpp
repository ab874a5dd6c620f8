// Renderer on llvmpipe at reduced resolution: the default scene looks like a scene, the sky
// matches its CPU formula, degenerate normals and far-from-origin coordinates are harmless, and
// the pass timings are reported.

#include "speculum/common/frustum.h"
#include "speculum/common/mesh.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "sky_reference.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <glm/glm.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace speculum {
namespace {

using node::Renderer;

class RendererGLTest : public test::GlTest {
protected:
    std::unique_ptr<Renderer> makeRenderer(const Scene& scene) {
        auto r = Renderer::create(scene);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        return r.ok() ? std::move(r.value()) : nullptr;
    }
};

using test::displayByte;
using test::pixelDirection;
using test::proceduralSky;

// Pixel (column, row from the top) where a world point lands.
glm::ivec2 projectToPixel(const Frustum& f, const glm::dvec3& world, int width, int height) {
    glm::dvec4 clip = f.projection * f.view * glm::dvec4(world, 1.0);
    glm::dvec3 ndc = glm::dvec3(clip) / clip.w;
    int x = static_cast<int>(std::floor((ndc.x * 0.5 + 0.5) * width));
    int y = height - 1 - static_cast<int>(std::floor((ndc.y * 0.5 + 0.5) * height));
    return {x, y};
}

// Pixels a NaN could have produced: magenta is what output.glsl writes for non-finite colours,
// pure black is what a NaN turns into where it slips past that check (nothing in the procedural
// scenes is black: the sky and the ambient light never reach zero).
long suspiciousPixels(const ImageRGBA8& img, bool countBlack = true) {
    long n = 0;
    for (int y = 0; y < img.height; ++y) {
        for (int x = 0; x < img.width; ++x) {
            const std::uint8_t* p = img.at(x, y);
            bool magenta = p[0] == 255 && p[1] == 0 && p[2] == 255;
            bool black = p[0] == 0 && p[1] == 0 && p[2] == 0;
            n += (magenta || (countBlack && black)) ? 1 : 0;
        }
    }
    return n;
}

// Logged so tolerance changes can be judged against what was measured.
void logDiff(const char* what, const ImageRGBA8& a, const ImageRGBA8& b, int threshold) {
    ImageDiff d = compareImages(a, b, threshold);
    std::printf("%s: %ld pixels > %d levels, max %d, mean %.5f\n", what, d.pixelsOverThreshold,
                threshold, d.maxChannelDiff, d.meanAbsDiff);
}

TEST_F(RendererGLTest, ContextReportsCaps) {
    auto caps = mContext->caps();
    EXPECT_FALSE(caps.renderer.empty());
    EXPECT_NE(caps.version.find("4.5"), std::string::npos) << caps.version;
    EXPECT_GE(caps.maxTextureSize, 2048);
    EXPECT_GE(caps.maxCubeMapSize, 2048);
    EXPECT_TRUE(caps.timerQuery);
    EXPECT_TRUE(caps.imageLoadStore);
    EXPECT_FALSE(mContext->hasWindow());
    EXPECT_TRUE(mContext->windowOpen());
}

TEST_F(RendererGLTest, DefaultSceneTileIsNotBlankAndLooksRight) {
    Scene scene = defaultScene();
    WallConfig wall = planarWall().scaledDown(4);
    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);
    CameraPose camera = scene.cameraAt(0.0);
    auto dir = test::outputDir("RendererGLTest");

    // The whole wall, for looking at.
    Frustum wf = wallFrustum(wall, camera);
    renderer->render(wf, wall.totalWidth(), wall.totalHeight());
    ImageRGBA8 whole = renderer->readback();
    ASSERT_TRUE(writeImage(whole, dir / "default-wall.png").ok());
    // A sky, a floor, objects: far from uniform. 0.2 is well below what the view gives (~0.7)
    // and far above a sky-only or single-colour failure (0).
    EXPECT_GT(nonUniformFraction(whole), 0.2);
    EXPECT_EQ(suspiciousPixels(whole), 0);

    for (int id = 0; id < wall.nodeCount(); ++id) {
        Frustum f = tileFrustum(wall, id, camera);
        renderer->render(f, wall.tileWidth, wall.tileHeight);
        ImageRGBA8 tile = renderer->readback();
        ASSERT_EQ(tile.width, wall.tileWidth);
        ASSERT_EQ(tile.height, wall.tileHeight);
        (void)writeImage(tile, dir / ("default-tile" + std::to_string(id) + ".png"));
        EXPECT_EQ(suspiciousPixels(tile), 0) << "tile " << id;
    }

    // The red ball's centre is lit (not sky) and red. It is a diffuse sphere facing the camera:
    // red clearly dominates, and nothing of the sky's blue-white survives there.
    const SceneObject* red = nullptr;
    for (const auto& o : scene.objects) {
        if (o.name == "red_ball") {
            red = &o;
        }
    }
    ASSERT_NE(red, nullptr) << "default scene lost its red_ball";
    glm::dvec3 centre = glm::dvec3(red->modelAt(0.0)[3]);
    glm::ivec2 px = projectToPixel(wf, centre, whole.width, whole.height);
    ASSERT_TRUE(px.x >= 0 && px.x < whole.width && px.y >= 0 && px.y < whole.height);
    const std::uint8_t* c = whole.at(px.x, px.y);
    EXPECT_GT(c[0], 60) << "red ball centre too dark";
    EXPECT_GT(c[0], c[1] + 40);
    EXPECT_GT(c[0], c[2] + 40);

    // Tilted up 30 degrees the top rows clear the back wall (its top edge is ~15 degrees up
    // from here) and nothing else stands that high: those pixels are sky and must be the CPU
    // formula's colour. +-3 levels: float vs double, the GPU's pow/exp approximations and its
    // float->unorm rounding.
    CameraPose up = camera;
    up.pitchDeg = 30.0;
    Frustum uf = wallFrustum(wall, up);
    renderer->render(uf, wall.totalWidth(), wall.totalHeight());
    ImageRGBA8 upImage = renderer->readback();
    (void)writeImage(upImage, dir / "default-wall-up.png");
    const double radius = glm::radians(double(scene.sky.sunSizeDeg)) * 0.5;
    const double pixelAngle = (uf.top - uf.bottom) / uf.nearPlane / upImage.height;
    for (int x : {5, upImage.width / 2, upImage.width - 5}) {
        for (int y : {0, 10}) {
            glm::dvec3 d = pixelDirection(uf, x, y, upImage.width, upImage.height);
            glm::dvec3 e =
                proceduralSky(scene.sky, d, std::cos(radius), std::cos(radius + 1.5 * pixelAngle));
            const std::uint8_t* p = upImage.at(x, y);
            for (int ch = 0; ch < 3; ++ch) {
                EXPECT_NEAR(p[ch], displayByte(e[ch]), 3)
                    << "sky pixel (" << x << ", " << y << ") channel " << ch;
            }
        }
    }
}

TEST_F(RendererGLTest, SkyMatchesCpuFormulaEverywhere) {
    Scene scene = defaultScene();
    scene.objects.clear();
    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);
    // Looking up towards the sun so the image holds the zenith gradient, the glow and the disk.
    CameraPose camera;
    camera.position = {0.0, 1.6, 0.0};
    glm::dvec3 sun = glm::normalize(glm::dvec3(scene.sky.sunDirection));
    camera.yawDeg = glm::degrees(std::atan2(-sun.x, -sun.z));
    camera.pitchDeg = glm::degrees(std::asin(sun.y)) - 15.0;
    WallConfig wall = planarWall().scaledDown(4);
    Frustum f = wallFrustum(wall, camera);
    const int w = wall.totalWidth(), h = wall.totalHeight();
    renderer->render(f, w, h);
    ImageRGBA8 img = renderer->readback();
    (void)writeImage(img, test::outputDir("RendererGLTest") / "sky-only.png");

    const double radius = glm::radians(double(scene.sky.sunSizeDeg)) * 0.5;
    const double pixelAngle = (f.top - f.bottom) / f.nearPlane / h;
    long compared = 0, bad = 0, sunPixels = 0;
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            glm::dvec3 d = pixelDirection(f, x, y, w, h);
            double angle = std::acos(std::clamp(glm::dot(d, sun), -1.0, 1.0));
            // The disk's antialiased rim is a steep ramp: float rounding moves it by a fraction
            // of a pixel, which is many levels. Skip 3 pixels either side of it.
            if (std::abs(angle - radius) < 3.0 * pixelAngle) {
                continue;
            }
            sunPixels += angle < radius ? 1 : 0;
            glm::dvec3 e =
                proceduralSky(scene.sky, d, std::cos(radius), std::cos(radius + 1.5 * pixelAngle));
            const std::uint8_t* p = img.at(x, y);
            ++compared;
            for (int ch = 0; ch < 3; ++ch) {
                if (std::abs(int(p[ch]) - displayByte(e[ch])) > 3) {
                    ++bad;
                    break;
                }
            }
        }
    }
    EXPECT_GT(sunPixels, 0) << "the view was meant to contain the sun disk";
    EXPECT_GT(compared, long(w) * h * 9 / 10);
    EXPECT_EQ(bad, 0) << "of " << compared << " pixels compared";
}

// A unit box; the normals are exactly its face normals, so zeroing them must change nothing:
// the shader falls back to the triangle's geometric normal.
TEST_F(RendererGLTest, DegenerateNormalsFallBackToFaceNormal) {
    Scene scene = defaultScene();
    scene.objects.clear();
    SceneObject box;
    box.name = "box";
    box.mesh.kind = MeshKind::Box;
    box.mesh.size = glm::dvec3(1.0);
    box.material = "blue";
    box.transform.position = {0.0, 1.0, -1.0};
    box.transform.rotationDeg = {20.0, 35.0, 0.0};
    scene.objects.push_back(box);
    SceneObject ball;
    ball.name = "ball";
    ball.mesh.kind = MeshKind::Sphere;
    ball.mesh.radius = 0.6;
    ball.material = "red";
    ball.transform.position = {1.6, 1.0, -1.0};
    scene.objects.push_back(ball);
    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);

    CameraPose camera;
    camera.position = {0.5, 1.4, 3.0};
    WallConfig wall = planarWall().scaledDown(4);
    Frustum f = wallFrustum(wall, camera);
    const int w = wall.totalWidth(), h = wall.totalHeight();
    renderer->render(f, w, h);
    ImageRGBA8 reference = renderer->readback();

    Mesh boxMesh = makeBox(glm::vec3(1.0f), false);
    for (auto& v : boxMesh.vertices) {
        v.normal = glm::vec3(0.0f);
    }
    renderer->setMesh(0, boxMesh);
    // Every 5th sphere vertex zeroed: interpolated normals there shrink towards zero but keep
    // the neighbours' direction, and the vertex itself falls back to the face normal.
    Mesh ballMesh = makeSphere(0.6f, ball.mesh.segments, ball.mesh.rings);
    for (std::size_t i = 0; i < ballMesh.vertices.size(); i += 5) {
        ballMesh.vertices[i].normal = glm::vec3(0.0f);
    }
    renderer->setMesh(1, ballMesh);
    renderer->render(f, w, h);
    ImageRGBA8 degenerate = renderer->readback();
    auto dir = test::outputDir("RendererGLTest");
    (void)writeImage(reference, dir / "degenerate-reference.png");
    (void)writeImage(degenerate, dir / "degenerate.png");

    EXPECT_EQ(suspiciousPixels(degenerate), 0);
    // The face normal from screen-space derivatives equals the box's normal to float rounding
    // (a level or two). The sphere's zeroed vertices tilt the shading locally: measured ~1,900
    // pixels over 2 levels, at most 19, mean 0.034. Limits: no pixel off by more than 30 levels
    // (black or NaN spreading would be 100+), mean below 0.2 (~6x what was measured).
    test::GoldenLimits limits;
    limits.pixelThreshold = 30;
    limits.maxDifferentPixels = 0;
    limits.maxMeanAbsDiff = 0.2;
    logDiff("degenerate normals vs reference", degenerate, reference, 2);
    EXPECT_TRUE(test::imagesMatch(degenerate, reference, limits, "degenerate-normals"));
}

// The same scene and camera, all shifted by 1e5 m: camera-relative double-precision matrices
// make the two renders agree. A float-only pipeline would quantise positions to ~8 mm there.
TEST_F(RendererGLTest, FarFromOriginMatchesOrigin) {
    Scene scene = defaultScene();
    WallConfig wall = planarWall().scaledDown(4);
    CameraPose camera = scene.cameraAt(0.0);
    const glm::dvec3 offset(1.0e5, 0.0, -1.0e5);

    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);
    Frustum f0 = tileFrustum(wall, 1, camera);
    renderer->render(f0, wall.tileWidth, wall.tileHeight);
    ImageRGBA8 atOrigin = renderer->readback();

    for (std::size_t i = 0; i < scene.objects.size(); ++i) {
        glm::dmat4 m = scene.objects[i].modelAt(0.0);
        m[3] += glm::dvec4(offset, 0.0);
        renderer->setModelMatrix(i, m);
    }
    CameraPose far = camera;
    far.position += offset;
    Frustum f1 = tileFrustum(wall, 1, far);
    renderer->render(f1, wall.tileWidth, wall.tileHeight);
    ImageRGBA8 atFar = renderer->readback();
    (void)writeImage(atFar, test::outputDir("RendererGLTest") / "far-from-origin.png");

    // Offsets are multiples of the checker period and exact in double; what is left is the
    // rounding of 1e5 + x in the frustum and model matrices (~1e-11 m). Measured: bit-identical.
    // Allowed: 20 silhouette pixels flipping (another Mesa may round the float matrices
    // differently), mean 0.01. A float-only pipeline misplaces vertices by up to ~4 mm here,
    // which moves every silhouette by a pixel or more: thousands of pixels.
    test::GoldenLimits limits;
    limits.pixelThreshold = 0;
    limits.maxDifferentPixels = 20;
    limits.maxMeanAbsDiff = 0.01;
    logDiff("1e5 from origin vs origin", atFar, atOrigin, 0);
    EXPECT_TRUE(test::imagesMatch(atFar, atOrigin, limits, "far-from-origin"));
}

TEST_F(RendererGLTest, ReportsPassTimings) {
    Scene scene = defaultScene();
    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);
    WallConfig wall = planarWall().scaledDown(2);
    Frustum f = tileFrustum(wall, 1, scene.cameraAt(0.0));
    auto stats = renderer->render(f, wall.tileWidth, wall.tileHeight);
    // Execution order: opaque (+ mirror depth), region identification, environment
    // generation, mirrors, sky, warp (skipped: no warp table, planar wall), colour (part of
    // the warp pass; skipped: identity).
    ASSERT_EQ(stats.passes.size(), 7u);
    EXPECT_EQ(stats.passes[6].name, "colour");
    EXPECT_FALSE(stats.passes[6].ran);
    EXPECT_EQ(stats.passes[5].name, "warp");
    EXPECT_FALSE(stats.passes[5].ran);
    stats.passes.pop_back();
    stats.passes.pop_back();
    EXPECT_EQ(stats.passes[0].name, "opaque");
    EXPECT_EQ(stats.passes[1].name, "region");
    EXPECT_EQ(stats.passes[2].name, "env");
    EXPECT_EQ(stats.passes[3].name, "mirror");
    EXPECT_EQ(stats.passes[4].name, "sky");
    for (const auto& p : stats.passes) {
        // Tile 1 shows the mirror ball: every pass runs on the first frame.
        EXPECT_TRUE(p.ran) << p.name << ": " << p.note;
        // Pass times are process CPU time to glFinish; GL_TIME_ELAPSED only where it times a
        // real GPU (llvmpipe's covers a small part of the work, 1 us to 9 ms of a ~30 ms frame,
        // so there it is left at 0 = not measured).
        const std::string gl = mContext->caps().renderer;
        if (gl.find("llvmpipe") == std::string::npos) {
            EXPECT_GT(p.gpuMicros, 0u) << p.name;
        } else {
            EXPECT_EQ(p.gpuMicros, 0u) << p.name;
        }
        EXPECT_GT(p.cpuMicros, 0u) << p.name;
        std::printf("pass %s: gpu %llu us, cpu %llu us\n", p.name.c_str(),
                    static_cast<unsigned long long>(p.gpuMicros),
                    static_cast<unsigned long long>(p.cpuMicros));
    }
    EXPECT_GE(stats.totalCpuMicros, stats.passes[0].cpuMicros + stats.passes[4].cpuMicros);
    // At most one draw per object (the mirror's is its shading), plus the mirror's depth, its
    // reduced-rate region guess and the guess's hard-edge lines, plus the sky triangle
    // (environment-map draws are not counted in the tile's stats); objects whose bounds lie
    // outside the tile are culled (tile 1 misses two of the seven).
    EXPECT_LE(stats.drawCalls, scene.objects.size() + 4);
    EXPECT_GE(stats.drawCalls, 6u);
    EXPECT_GT(stats.triangles, 1000u);
}

// HDR probe sky and an OBJ from the shared assets (skipped without them): the teapot's winding is
// inconsistent and it has no normals, so this exercises two-sided lighting and the probe path.
TEST_F(RendererGLTest, ProbeSkyAndObjMesh) {
    auto assets = test::sharedAssets();
    if (assets.empty() || !std::filesystem::exists(assets / "probes" / "uffizi.hdr") ||
        !std::filesystem::exists(assets / "meshes" / "teapot.obj")) {
        GTEST_SKIP() << "shared assets not available";
    }
    Scene scene = defaultScene();
    scene.sky.type = SkyType::Probe;
    scene.sky.probe = assets / "probes" / "uffizi.hdr";
    scene.sky.exposure = 1.0f;
    for (auto& o : scene.objects) {
        if (o.name == "red_ball") {
            o.mesh = MeshSpec{};
            o.mesh.kind = MeshKind::File;
            o.mesh.file = assets / "meshes" / "teapot.obj";
            o.transform.scale = glm::dvec3(0.35);
            o.transform.position.y = 0.0;
        }
        if (o.name == "back_wall") {
            o.transform.position.y = -10.0; // out of sight: let the probe show
        }
    }
    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);
    WallConfig wall = planarWall().scaledDown(4);
    CameraPose camera = scene.cameraAt(0.0);
    renderer->render(wallFrustum(wall, camera), wall.totalWidth(), wall.totalHeight());
    ImageRGBA8 img = renderer->readback();
    (void)writeImage(img, test::outputDir("RendererGLTest") / "probe-teapot.png");
    EXPECT_GT(nonUniformFraction(img), 0.2); // same reasoning as for the default scene
    // The probe itself has black texels (RGBE zero in dark doorways) that the mirror shows, so
    // only magenta counts here.
    EXPECT_EQ(suspiciousPixels(img, false), 0);
    auto probe = readImageRGBF(scene.sky.probe);
    ASSERT_TRUE(probe.ok());
    long zeroTexels = 0;
    for (std::size_t i = 0; i + 2 < probe->pixels.size(); i += 3) {
        zeroTexels +=
            probe->pixels[i] == 0.0f && probe->pixels[i + 1] == 0.0f && probe->pixels[i + 2] == 0.0f
                ? 1
                : 0;
    }
    std::printf("probe: %ld black texels, %ld black pixels rendered\n", zeroTexels,
                suspiciousPixels(img) - suspiciousPixels(img, false));

    // Missing files are reported with the file's name, not a crash.
    Scene broken = scene;
    broken.sky.probe = assets / "probes" / "no-such-probe.hdr";
    auto failed = Renderer::create(broken);
    ASSERT_FALSE(failed.ok());
    EXPECT_NE(failed.error().message.find("no-such-probe.hdr"), std::string::npos)
        << failed.error().message;
}

// The region pass packs a lookup's texel and its mirror's slot into one 32-bit integer: at
// 8192 texels a face 26 + 3 bits name the texel, so 3 bits (7 mirrors) are left. An eighth
// mirror is refused at creation with the reason, before any map is allocated.
TEST_F(RendererGLTest, MoreMirrorsThanTheRegionPassCanTellApartAreRefused) {
    Scene scene = defaultScene();
    const auto ball = std::find_if(scene.objects.begin(), scene.objects.end(),
                                   [](const SceneObject& o) { return o.material == "chrome"; });
    ASSERT_NE(ball, scene.objects.end());
    const SceneObject mirror = *ball;
    for (int k = 1; k < 8; ++k) {
        scene.objects.push_back(mirror);
        scene.objects.back().name += "_" + std::to_string(k);
    }
    display::RenderSettings settings;
    settings.envResolution = 8192;
    auto refused = Renderer::create(scene, settings);
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("8 mirrors"), std::string::npos)
        << refused.error().message;
    EXPECT_NE(refused.error().message.find("at most 7"), std::string::npos)
        << refused.error().message;
    settings.envResolution = 64; // 12 + 3 bits: 131,071 mirrors
    auto accepted = Renderer::create(scene, settings);
    EXPECT_TRUE(accepted.ok()) << (accepted.ok() ? "" : accepted.error().message);
}

// Not a pass/fail check: the number quoted for a full-size tile. Enable with
// SPECULUM_TIMING=1 (LP_NUM_THREADS picks the rasteriser thread count).
TEST_F(RendererGLTest, FullTileTiming) {
    if (!std::getenv("SPECULUM_TIMING")) {
        GTEST_SKIP() << "set SPECULUM_TIMING=1 to time a 1024x768 tile";
    }
    Scene scene = defaultScene();
    auto renderer = makeRenderer(scene);
    ASSERT_TRUE(renderer);
    WallConfig wall = planarWall();
    Frustum f = tileFrustum(wall, 1, scene.cameraAt(0.0));
    renderer->render(f, wall.tileWidth, wall.tileHeight); // warm-up: shader JIT, allocation
    const int frames = 10;
    double total = 0.0, best = 1e30, sky = 0.0, opaque = 0.0;
    for (int i = 0; i < frames; ++i) {
        auto stats = renderer->render(f, wall.tileWidth, wall.tileHeight);
        total += stats.totalCpuMicros / 1000.0;
        best = std::min(best, stats.totalCpuMicros / 1000.0);
        opaque += stats.passes[0].cpuMicros / 1000.0;
        sky += stats.passes[4].cpuMicros / 1000.0;
    }
    const char* threads = std::getenv("LP_NUM_THREADS");
    std::printf("1024x768 default scene, LP_NUM_THREADS=%s: render mean %.2f ms, best "
                "%.2f ms (process CPU: opaque %.2f ms, sky %.2f ms)\n",
                threads ? threads : "unset", total / frames, best, opaque / frames, sky / frames);
    (void)writeImage(renderer->readback(), test::outputDir("RendererGLTest") / "tile-1024.png");

    // The sky alone over the full tile, for comparison.
    scene.objects.clear();
    auto skyOnly = makeRenderer(scene);
    ASSERT_TRUE(skyOnly);
    skyOnly->render(f, wall.tileWidth, wall.tileHeight);
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < frames; ++i) {
        skyOnly->render(f, wall.tileWidth, wall.tileHeight);
    }
    std::printf(
        "1024x768 sky only: %.2f ms\n",
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() /
            frames);
}

} // namespace
} // namespace speculum
