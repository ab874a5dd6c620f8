// A named hard case for env_filter mipmap: a small mirror ball whose reflections sweep the whole
// sphere of directions in a few dozen pixels, so its lookups sample coarse levels (LOD >= 2) and
// cross every cube edge and corner there. Seamless filtering must blend across the faces at
// every level: no seam or crack (a black or clamped texel) may show. The reference is the
// analytic sky along the same reflection vector (ray-sphere on the CPU, sky.glsl's port), in a
// sky smooth enough that the mip chain's blur stays within the stated tolerance; and the region
// method (which makes the whole map under mipmap) must equal the full map pixel for pixel.
#include "speculum/common/frustum.h"
#include "speculum/common/image.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "sky_reference.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

using namespace speculum;

namespace {

class CubeSeamsUnderMipmappingGLTest : public test::GlTest {};

constexpr double kRadius = 1.0;
constexpr int kEnvRes = 128;
constexpr int kTolerance = 7; // display levels (8-bit), see the comparison
const glm::dvec3 kCenter{0.0, 1.5, -14.0};

Scene mirrorOnlyScene() {
    auto parsed = parseScene(defaultSceneWithMirror(R"([[object]]
name = "ball"
mesh = "sphere"
radius = 1.0
segments = 96
rings = 48
material = "chrome"
position = [0.0, 1.5, -14.0]
)"),
                             "CubeSeamsUnderMipmappingGLTest", ".");
    SPECULUM_CHECK(parsed.ok()) << parsed.error().message;
    Scene scene = std::move(parsed.value());
    std::erase_if(scene.objects, [](const SceneObject& o) { return o.name != "ball"; });
    // A smooth sky: no sun (its disk and glow would be blurred by many levels, rightly), the
    // ground the horizon's colour, so radiance varies only as sqrt(y) above the horizon.
    scene.sky.sunColor = glm::vec3(0.0f);
    scene.sky.zenith = glm::vec3(0.03f, 0.08f, 0.4f);
    scene.sky.horizon = glm::vec3(0.8f, 0.8f, 0.8f);
    scene.sky.ground = scene.sky.horizon;
    return scene;
}

struct Frame {
    ImageRGBA8 image;
    node::RenderStats stats;
};

Frame renderBall(const Scene& scene, const Frustum& f, int w, int h, display::RegionMode mode,
                 display::EnvFormat format, display::EnvFilter filter) {
    display::RenderSettings settings;
    settings.region = mode;
    settings.envResolution = kEnvRes;
    settings.envFormat = format;
    settings.envFilter = filter;
    auto r = node::Renderer::create(scene, settings);
    SPECULUM_CHECK(r.ok()) << r.error().message;
    Frame out;
    out.stats = r.value()->render(f, w, h);
    out.image = r.value()->readback();
    return out;
}

// The reflection of the view ray through pixel (x, y) off the analytic ball; false where the
// ray misses it or grazes it (the tessellated rim's normals differ from the sphere's there).
bool reflectionAt(const Frustum& f, int x, int y, int w, int h, glm::dvec3& r) {
    const glm::dvec3 d = test::pixelDirection(f, x, y, w, h);
    const glm::dvec3 oc = f.eyeWorld - kCenter;
    const double b = glm::dot(oc, d);
    const double disc = b * b - (glm::dot(oc, oc) - kRadius * kRadius);
    if (disc <= 0.0) {
        return false;
    }
    const glm::dvec3 n = glm::normalize(f.eyeWorld + (-b - std::sqrt(disc)) * d - kCenter);
    if (-glm::dot(d, n) < 0.35) {
        return false;
    }
    r = glm::reflect(d, n);
    return true;
}

} // namespace

TEST_F(CubeSeamsUnderMipmappingGLTest, MirrorBallAtCoarseLodsShowsNoSeamsOrCracks) {
    using display::EnvFilter;
    using display::EnvFormat;
    using display::RegionMode;
    const Scene scene = mirrorOnlyScene();
    const glm::dvec3 chrome(scene.findMaterial("chrome")->color);
    const WallConfig wall = planarWall().scaledDown(8);
    CameraPose camera;
    camera.position = {0.0, 1.5, 0.0};
    const Frustum f = wallFrustum(wall, camera);
    const int w = wall.totalWidth(), h = wall.totalHeight();
    auto dir = test::outputDir("CubeSeamsUnderMipmappingGLTest");

    for (EnvFormat format : {EnvFormat::Rgba16F, EnvFormat::Rgba8}) {
        const std::string name = display::envFormatName(format);
        SCOPED_TRACE(name);
        Frame mip = renderBall(scene, f, w, h, RegionMode::Full, format, EnvFilter::Mipmap);
        Frame region = renderBall(scene, f, w, h, RegionMode::Texel, format, EnvFilter::Mipmap);
        Frame level0 = renderBall(scene, f, w, h, RegionMode::Full, format, EnvFilter::Linear);
        ASSERT_EQ(mip.stats.env.size(), 1u);
        // The region method falls back to the whole map under mipmap: the same pixels.
        EXPECT_TRUE(test::imagesMatch(region.image, mip.image, {0, 0, 0.0}, "region-" + name));
        // The ball cut in half by the frame's edge, its quads there and at the silhouette
        // partly helper lanes: the region must still shade every pixel as the full map does.
        {
            CameraPose turned = camera;
            Frustum cut = f;
            for (double yaw = 0.0; yaw < 90.0; yaw += 0.25) {
                turned.yawDeg = yaw;
                cut = wallFrustum(wall, turned);
                const glm::dvec4 clip = cut.projection * cut.view * glm::dvec4(kCenter, 1.0);
                if (clip.x / clip.w >= 1.0) {
                    break;
                }
            }
            Frame halfFull =
                renderBall(scene, cut, w, h, RegionMode::Full, format, EnvFilter::Mipmap);
            Frame halfRegion =
                renderBall(scene, cut, w, h, RegionMode::Texel, format, EnvFilter::Mipmap);
            EXPECT_TRUE(test::imagesMatch(halfRegion.image, halfFull.image, {0, 0, 0.0},
                                          "half-ball-region-" + name));
            ASSERT_EQ(halfRegion.stats.env.size(), 1u);
            std::printf("%s: half ball: region e %.3f, %d faces skipped\n", name.c_str(),
                        halfRegion.stats.env[0].e, halfRegion.stats.env[0].facesSkipped);
            // Its silhouette's and the frame edge's quads take their LOD from helper lanes
            // (llvmpipe: one LOD per quad), up to the coarsest levels: the region then holds
            // most of the map. Without the quad's largest LOD 39-42 pixels differed here.
        }

        ImageRGBA8 expected = mip.image;
        long compared = 0, bad = 0, coarse = 0, nearEdge = 0, nearCorner = 0;
        int worst = 0, worstLevel0 = 0;
        for (int y = 1; y + 1 < h; ++y) {
            for (int x = 1; x + 1 < w; ++x) {
                glm::dvec3 r, rx, ry;
                // The neighbours too: the quad's derivatives need them, and they give the LOD.
                if (!reflectionAt(f, x, y, w, h, r) || !reflectionAt(f, x + 1, y, w, h, rx) ||
                    !reflectionAt(f, x, y + 1, w, h, ry)) {
                    continue;
                }
                // Well above the horizon (sqrt(y)'s kink at 0 is blurred by the coarse levels
                // the test is about, rightly).
                if (r.y < 0.35) {
                    continue;
                }
                const glm::dvec3 a = glm::abs(r);
                const double hi = std::max({a.x, a.y, a.z}), lo = std::min({a.x, a.y, a.z});
                const double mid = a.x + a.y + a.z - hi - lo;
                nearEdge += mid > 0.9 * hi;
                nearCorner += lo > 0.7 * hi;
                // Texels per pixel, roughly: the lookup's angle change times texels per radian
                // at the face's centre (kEnvRes texels over pi/2).
                const double angle = std::max(glm::length(rx - r), glm::length(ry - r));
                coarse += std::log2(angle * kEnvRes / (std::acos(-1.0) / 2.0)) >= 2.0;
                const glm::dvec3 e = chrome * test::proceduralSky(scene.sky, r, 1.0, 1.0);
                std::uint8_t* want = expected.at(x, y);
                const std::uint8_t* got = mip.image.at(x, y);
                const std::uint8_t* got0 = level0.image.at(x, y);
                int diff = 0, diff0 = 0;
                for (int ch = 0; ch < 3; ++ch) {
                    const int byte = test::displayByte(e[ch]);
                    want[ch] = static_cast<std::uint8_t>(byte);
                    diff = std::max(diff, std::abs(int(got[ch]) - byte));
                    diff0 = std::max(diff0, std::abs(int(got0[ch]) - byte));
                }
                ++compared;
                worst = std::max(worst, diff);
                worstLevel0 = std::max(worstLevel0, diff0);
                // 7 levels: the mip chain's box filters blur sqrt(y) over up to ~20 degrees
                // (measured on llvmpipe: worst 4 levels in rgba16f, 5 in rgba8); with seamless
                // filtering off the edges clamp and the worst is 12-13 levels, and without the
                // mip chain (levels left black) 179: either fails here.
                bad += diff > kTolerance;
            }
        }
        std::printf("%s: %ld pixels compared (%ld at LOD >= 2, %ld near a cube edge, %ld near a "
                    "corner): worst %d levels (level 0 only: %d), %ld over %d\n",
                    name.c_str(), compared, coarse, nearEdge, nearCorner, worst, worstLevel0, bad,
                    kTolerance);
        EXPECT_GT(compared, 300);
        EXPECT_GT(coarse, compared / 2) << "the ball must be sampled at coarse LODs";
        EXPECT_GT(nearEdge, 20);
        EXPECT_GT(nearCorner, 5);
        EXPECT_EQ(bad, 0) << "of " << compared;
        // The mip chain is really sampled: the level-0 tile differs.
        EXPECT_GT(compareImages(mip.image, level0.image, 0).pixelsOverThreshold, 100);
        if (bad > 0) {
            (void)writeImage(mip.image, dir / ("mip-" + name + ".png"));
            (void)writeImage(expected, dir / ("expected-" + name + ".png"));
            (void)writeImage(compareImages(mip.image, expected, kTolerance).diffImage,
                             dir / ("diff-" + name + ".png"));
        }
    }
}
