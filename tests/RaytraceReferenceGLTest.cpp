// The ray-traced reference (common/raytrace) against the GL renderer on llvmpipe at reduced
// resolution: the same pixels where no cube map is involved, the cube map's view where the
// mirror is far from everything (parallax -> 0), and the hard cases of the mirror path.

#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "speculum/raytrace/compare.h"
#include "speculum/raytrace/reference.h"
#include "gl_test.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

namespace speculum {
namespace {

using raytrace::compareMasked;
using raytrace::MaskedDiff;
using raytrace::ReferenceImage;
using raytrace::ReferenceRenderer;
using raytrace::Reflections;

// A quarter of the default 3x2 planar wall: 256x192 tiles, enough pixels on the mirror ball
// (~3,000 in the centre tiles) and a few seconds on two loaded cores.
constexpr int kScaleDown = 4;

class RaytraceReferenceGLTest : public test::GlTest {
protected:
    ImageRGBA8 glTile(const Scene& scene, const Frustum& f, int w, int h,
                      display::RenderSettings settings = {}) {
        auto r = node::Renderer::create(scene, settings);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        if (!r.ok()) {
            return {};
        }
        (void)r.value()->render(f, w, h);
        return r.value()->readbackTile();
    }
    ReferenceImage reference(const Scene& scene, const Frustum& f, int w, int h,
                             Reflections reflections = Reflections::True) {
        auto r = ReferenceRenderer::create(scene);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        if (!r.ok()) {
            return {};
        }
        raytrace::ReferenceOptions o;
        o.reflections = reflections;
        return r.value().render(f, w, h, o);
    }
    // Logged so tolerance changes can be judged against what was measured; on failure the
    // caller writes the images.
    static void log(const char* what, const MaskedDiff& d) {
        std::printf("%s: %ld pixels, %ld over threshold, max %d, mean %.3f levels, PSNR %.2f dB, "
                    "dE mean %.3f p99 %.3f max %.2f\n",
                    what, d.pixels, d.overThreshold, d.maxChannelDiff, d.meanAbsDiff, d.psnr,
                    d.deltaEMean, d.deltaEP99, d.deltaEMax);
    }
    static void save(const std::string& name, const ImageRGBA8& gl, const ImageRGBA8& ref) {
        auto dir = test::outputDir("RaytraceReferenceGLTest");
        (void)writeImage(gl, dir / (name + "-gl.png"));
        (void)writeImage(ref, dir / (name + "-reference.png"));
        (void)writeImage(raytrace::diffImage(gl, ref), dir / (name + "-diff.png"));
    }
};

long suspicious(const ImageRGBA8& img, const raytrace::PixelMask& mask) {
    long n = 0;
    for (std::size_t i = 0; i < mask.size(); ++i) {
        const std::uint8_t* p = &img.pixels[i * 4];
        const bool magenta = p[0] == 255 && p[1] == 0 && p[2] == 255;
        const bool black = p[0] == 0 && p[1] == 0 && p[2] == 0;
        n += mask[i] && (magenta || black) ? 1 : 0;
    }
    return n;
}

// The default scene with every object but the mirror ball scaled by `k` about the ball's
// centre: from the centre the environment looks the same, seen from the ball's surface its
// parallax shrinks as 1/k. The floor is plain diffuse: its checker, minified 40 times, aliases
// in a map sampled without mipmaps (an error of its own, which the accuracy benchmark
// measures), where the reference's ray cone filters it to grey.
Scene environmentScaledAboutMirror(double k) {
    Scene s = defaultScene();
    glm::dvec3 c{0.0};
    for (const auto& o : s.objects) {
        if (o.name == "mirror_ball") {
            c = o.transform.position;
        }
    }
    for (auto& o : s.objects) {
        if (o.name != "mirror_ball") {
            o.transform.position = c + k * (o.transform.position - c);
            o.transform.scale *= k;
            o.animation = {};
        }
    }
    for (auto& m : s.materials) {
        if (m.type == MaterialType::Checker) {
            m.type = MaterialType::Diffuse;
        }
    }
    return s;
}

TEST_F(RaytraceReferenceGLTest, NonMirrorPixelsMatchGlTile) {
    Scene scene = defaultScene();
    WallConfig wall = planarWall().scaledDown(kScaleDown);
    CameraPose camera = scene.cameraAt(0.0);
    for (int tile : {1, 4}) { // the top and bottom centre tiles: sky, objects, floor, mirror
        Frustum f = tileFrustum(wall, tile, camera);
        ImageRGBA8 gl = glTile(scene, f, wall.tileWidth, wall.tileHeight);
        ReferenceImage ref = reference(scene, f, wall.tileWidth, wall.tileHeight);
        ASSERT_EQ(gl.width, ref.image.width);
        // Interior pixels of everything but mirrors: the same shading in float (GPU) and
        // double: the GPU's polynomial sRGB, float rounding of the checker filter, pow200 by
        // squaring -- measured max 1 level over ~26,000 and ~38,000 pixels. 4 levels: margin
        // for another Mesa version.
        MaskedDiff d = compareMasked(gl, ref.image, raytrace::interiorNonMirrorMask(ref), 4);
        log(("tile " + std::to_string(tile) + " interior non-mirror").c_str(), d);
        EXPECT_GT(d.pixels, wall.tileWidth * wall.tileHeight / 2);
        EXPECT_EQ(d.overThreshold, 0) << "tile " << tile;
        EXPECT_LT(d.meanAbsDiff, 0.5) << "tile " << tile;
        // Non-mirror silhouette pixels: the two pick different objects where an edge passes
        // within float rounding of a pixel centre -- measured 0 and 2 of ~900; a small
        // fraction, nothing more. (The mirror's own rim is GrazingReflectionAtMirrorSilhouette.)
        const raytrace::PixelMask edges =
            raytrace::maskMinus(raytrace::silhouetteMask(ref), raytrace::mirrorMask(ref));
        MaskedDiff e = compareMasked(gl, ref.image, edges, 4);
        log(("tile " + std::to_string(tile) + " silhouettes").c_str(), e);
        EXPECT_LT(e.overThreshold, e.pixels / 50 + 1) << "tile " << tile;
        EXPECT_EQ(ref.stats.nonFinite, 0u);
        if (HasFailure()) {
            save("nonmirror-tile" + std::to_string(tile), gl, ref.image);
        }
    }
}

TEST_F(RaytraceReferenceGLTest, MirrorFarFromEverythingMatchesCubeMap) {
    WallConfig wall = planarWall().scaledDown(kScaleDown);
    display::RenderSettings settings;
    settings.region = display::RegionMode::Full;
    settings.envResolution = 512; // fine enough that the map's sampling error is small
    double nearMean = 0.0, farMean = 0.0, farGl = 0.0;
    for (double k : {1.0, 40.0}) {
        Scene scene = environmentScaledAboutMirror(k);
        Frustum f = tileFrustum(wall, 4, scene.cameraAt(0.0)); // bottom centre: the ball
        ReferenceImage truth = reference(scene, f, wall.tileWidth, wall.tileHeight);
        ReferenceImage centre =
            reference(scene, f, wall.tileWidth, wall.tileHeight, Reflections::FromCentre);
        ImageRGBA8 gl = glTile(scene, f, wall.tileWidth, wall.tileHeight, settings);
        const raytrace::PixelMask mirror =
            raytrace::maskMinus(raytrace::mirrorMask(truth), raytrace::silhouetteMask(truth));
        MaskedDiff parallax = compareMasked(centre.image, truth.image, mirror, 4);
        MaskedDiff cube = compareMasked(gl, truth.image, mirror, 4);
        MaskedDiff sampling = compareMasked(gl, centre.image, mirror, 4);
        const std::string at = "k=" + std::to_string(int(k));
        log((at + " parallax (centre vs true)").c_str(), parallax);
        log((at + " cube map vs true").c_str(), cube);
        log((at + " cube map vs centre").c_str(), sampling);
        ASSERT_GT(parallax.pixels, 1000) << "the ball should fill part of the tile";
        (k == 1.0 ? nearMean : farMean) = parallax.meanAbsDiff;
        if (k > 1.0) {
            farGl = cube.meanAbsDiff;
            // The cube map is the centre's view sampled at 512: what remains is its
            // sampling (bilinear from RGBA16F) -- measured 0.38 levels mean.
            EXPECT_LT(sampling.meanAbsDiff, 1.0);
        }
        if (HasFailure()) {
            save("far-" + at, gl, truth.image);
        }
    }
    // Parallax is what the cube map cannot have: large for a ball standing on the floor
    // (measured mean 8.7 levels over the ball), and it shrinks as the environment moves away:
    // 0.26 at k = 40 (1/34). The cube map then matches the truth: measured mean 0.58 levels.
    EXPECT_GT(nearMean, 10.0 * farMean);
    EXPECT_LT(farGl, 1.5);
}

TEST_F(RaytraceReferenceGLTest, GrazingReflectionAtMirrorSilhouette) {
    Scene scene = defaultScene();
    WallConfig wall = planarWall().scaledDown(kScaleDown);
    Frustum f = tileFrustum(wall, 4, scene.cameraAt(0.0));
    display::RenderSettings settings;
    settings.envResolution = 256;
    ImageRGBA8 gl = glTile(scene, f, wall.tileWidth, wall.tileHeight, settings);
    ReferenceImage ref = reference(scene, f, wall.tileWidth, wall.tileHeight);
    // The ball's rim: mirror pixels on a silhouette, where the view grazes the surface and the
    // interpolated normal may reflect below the flat triangle.
    const raytrace::PixelMask rim = [&] {
        raytrace::PixelMask m = raytrace::silhouetteMask(ref);
        for (std::size_t i = 0; i < m.size(); ++i) {
            m[i] = m[i] && ref.mirror[i];
        }
        return m;
    }();
    MaskedDiff d = compareMasked(gl, ref.image, rim, 32);
    log("mirror rim, cube map vs true", d);
    ReferenceImage centre =
        reference(scene, f, wall.tileWidth, wall.tileHeight, Reflections::FromCentre);
    MaskedDiff c = compareMasked(gl, centre.image, rim, 32);
    log("mirror rim, cube map vs centre reflections", c);
    ASSERT_GT(d.pixels, 100);
    EXPECT_EQ(ref.stats.nonFinite, 0u);
    EXPECT_EQ(suspicious(ref.image, rim), 0);
    EXPECT_EQ(suspicious(gl, rim), 0);
    std::printf("bent reflections %llu, self hits %llu of %llu mirror pixels\n",
                static_cast<unsigned long long>(ref.stats.bentReflections),
                static_cast<unsigned long long>(ref.stats.selfHits),
                static_cast<unsigned long long>(ref.stats.mirrorPixels));
    // A convex mirror never sees itself: a self hit would be acne from the bent rays.
    EXPECT_EQ(ref.stats.selfHits, 0u);
    // Bounded: at the rim the reflection looks past the ball at the floor it stands on, and
    // neighbouring pixels reflect directions far apart: the reference's ray cone averages the
    // checker over that spread, the map (no mipmaps) returns one texel's value, so the two
    // differ by up to a checker contrast -- measured mean 40 levels (36 against the
    // parallax-free centre reflections: the difference is filtering, not parallax), max 104
    // over 338 rim pixels. A lookup gone wrong (NaN, a lost face) shows as magenta or black,
    // checked above.
    EXPECT_LT(d.meanAbsDiff, 60.0);
    EXPECT_LT(c.meanAbsDiff, 60.0);
    if (HasFailure()) {
        save("grazing", gl, ref.image);
    }
}

TEST_F(RaytraceReferenceGLTest, MirrorSeenFromInsideItsBoundingSphere) {
    // A 12 m wide mirror wall 3 m in front of the viewer: its bounding sphere (radius ~6.4 m)
    // holds the eye, so the cube map is rendered from a centre behind the viewer's back.
    auto parsed = parseScene(defaultSceneWithMirror(R"([[object]]
name = "mirror_wall"
mesh = "box"
size = [12.0, 5.0, 0.2]
material = "chrome"
position = [0.0, 2.5, 2.5]
)"),
                             "RaytraceReferenceGLTest", ".");
    ASSERT_TRUE(parsed.ok()) << parsed.error().message;
    Scene scene = parsed.value();
    WallConfig wall = planarWall().scaledDown(kScaleDown);
    Frustum f = tileFrustum(wall, 4, scene.cameraAt(0.0));
    ASSERT_LT(glm::length(f.eyeWorld - glm::dvec3(0.0, 2.5, 2.5)), 6.4);
    display::RenderSettings region, full;
    full.region = display::RegionMode::Full;
    ImageRGBA8 a = glTile(scene, f, wall.tileWidth, wall.tileHeight, region);
    ImageRGBA8 b = glTile(scene, f, wall.tileWidth, wall.tileHeight, full);
    ReferenceImage ref = reference(scene, f, wall.tileWidth, wall.tileHeight);
    ReferenceImage again = reference(scene, f, wall.tileWidth, wall.tileHeight);
    const raytrace::PixelMask mirror = raytrace::mirrorMask(ref);
    MaskedDiff d = compareMasked(a, ref.image, mirror, 16);
    log("inside the bounding sphere, cube map vs true", d);
    ASSERT_GT(d.pixels, 1000) << "the mirror wall should fill much of the tile";
    // Stable: the region method equals its full map exactly, the reference is deterministic,
    // and neither shows a NaN (magenta) or a lost lookup (black).
    EXPECT_EQ(a.pixels, b.pixels) << "region and full map differ";
    EXPECT_EQ(ref.image.pixels, again.image.pixels);
    EXPECT_EQ(ref.stats.nonFinite, 0u);
    EXPECT_EQ(suspicious(a, mirror), 0);
    EXPECT_EQ(suspicious(ref.image, mirror), 0);
    // The mirror seen from inside its map's sphere: the centre is 3 m from the eye, so the
    // cube map shows the room from the wrong place (the parallax the reference exists to
    // show): the floor seen from 2.5 m up at the mirror instead of from the viewer's mirror
    // image, measured mean 52 levels, max 104 (a checker contrast).
    EXPECT_LT(d.meanAbsDiff, 80.0);
    if (HasFailure()) {
        save("inside", a, ref.image);
    }
}

} // namespace
} // namespace speculum
