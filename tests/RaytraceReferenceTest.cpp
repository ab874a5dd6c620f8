// The ray-traced reference on its own (no GL): far-from-origin scenes, the display transform's
// edge cases, and the masks the comparisons use.

#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/raytrace/compare.h"
#include "speculum/raytrace/reference.h"
#include "speculum/raytrace/sky.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

namespace speculum {
namespace {

using raytrace::compareMasked;
using raytrace::ReferenceImage;
using raytrace::ReferenceRenderer;

Scene translated(Scene s, const glm::dvec3& by) {
    for (auto& o : s.objects) {
        o.transform.position += by;
    }
    for (auto& k : s.cameraPath) {
        k.pose.position += by;
    }
    return s;
}

ReferenceImage renderTile(const Scene& scene, int tile, int scaleDown) {
    WallConfig wall = planarWall().scaledDown(scaleDown);
    auto r = ReferenceRenderer::create(scene);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    Frustum f = tileFrustum(wall, tile, scene.cameraAt(0.0));
    return r.value().render(f, wall.tileWidth, wall.tileHeight);
}

TEST(RaytraceReferenceTest, SelfIntersectionEpsilonAt1e5Units) {
    // 1e5 is a whole number of checker periods (2 m): the floor's pattern lines up too.
    const glm::dvec3 far{1e5, 0.0, -1e5};
    Scene scene = defaultScene();
    ReferenceImage home = renderTile(scene, 4, 4);
    ReferenceImage away = renderTile(translated(scene, far), 4, 4);
    ASSERT_EQ(home.object, away.object) << "the same pixels should hit the same objects";
    const raytrace::PixelMask mirror =
        raytrace::maskMinus(raytrace::mirrorMask(home), raytrace::silhouetteMask(home));
    raytrace::MaskedDiff d = compareMasked(away.image, home.image, mirror, 1);
    std::printf("mirror pixels at 1e5 vs at the origin: %ld pixels, %ld over 1 level, max %d, "
                "mean %.4f; self hits %llu / %llu\n",
                d.pixels, d.overThreshold, d.maxChannelDiff, d.meanAbsDiff,
                static_cast<unsigned long long>(away.stats.selfHits),
                static_cast<unsigned long long>(away.stats.mirrorPixels));
    ASSERT_GT(d.pixels, 1000);
    // The frame is eye-relative, so only the double subtraction of the eye differs: vertices
    // come out within a float ulp of the untranslated ones, which moves a reflection by a
    // fraction of a level (a pixel whose value sits on a rounding boundary may step by one).
    EXPECT_LE(d.maxChannelDiff, 1);
    EXPECT_LT(d.overThreshold, d.pixels / 1000 + 1);
    // No acne: a convex mirror's reflected rays never find the mirror again.
    EXPECT_EQ(away.stats.selfHits, 0u);
    EXPECT_EQ(home.stats.selfHits, 0u);
    EXPECT_EQ(away.stats.nonFinite, 0u);
    // The whole image agrees too (floor, objects, sky), silhouettes aside.
    raytrace::MaskedDiff all =
        compareMasked(away.image, home.image, raytrace::interiorNonMirrorMask(home), 1);
    EXPECT_LE(all.maxChannelDiff, 1);
}

TEST(RaytraceReferenceTest, OffsetScalesWithMagnitude) {
    // 2^-16 relative: 128 float ulps of the coordinate, with a floor at the eye.
    EXPECT_DOUBLE_EQ(raytrace::selfIntersectionOffset(65536.0), 1.0);
    EXPECT_DOUBLE_EQ(raytrace::selfIntersectionOffset(10.0), 10.0 / 65536.0);
    EXPECT_GT(raytrace::selfIntersectionOffset(0.0), 0.0);
    const double ulp = std::nextafter(10.0f, 20.0f) - 10.0f;
    EXPECT_GT(raytrace::selfIntersectionOffset(10.0), 100.0 * ulp);
}

TEST(RaytraceReferenceTest, DisplayColorShowsNonFiniteAsMagenta) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    auto c = raytrace::displayColor({nan, 0.5, 0.5});
    EXPECT_EQ(c[0], 255);
    EXPECT_EQ(c[1], 0);
    EXPECT_EQ(c[2], 255);
    auto w = raytrace::displayColor({1e9, 0.0, -1.0});
    EXPECT_EQ(w[0], 255); // the shoulder reaches 1 asymptotically
    EXPECT_EQ(w[1], 0);
    EXPECT_EQ(w[2], 0); // negative radiance clamps to black
    // Identity below the knee: 0.5 linear is sRGB 188.
    EXPECT_EQ(raytrace::displayByte(0.5), 188);
}

TEST(RaytraceReferenceTest, SkyOnlyHasNoMirrorPixelsAndNoObjects) {
    Scene scene = defaultScene();
    scene.objects.clear();
    ReferenceImage img = renderTile(scene, 1, 8);
    for (std::size_t i = 0; i < img.object.size(); ++i) {
        ASSERT_EQ(img.object[i], -1);
        ASSERT_EQ(img.mirror[i], 0);
    }
    EXPECT_GT(nonUniformFraction(img.image), 0.05); // the gradient towards the zenith
}

} // namespace
} // namespace speculum
