// THE wall criterion: each tile, rendered with its own off-axis frustum, is the matching crop of
// one render through the whole wall, overlap regions included. If this holds, the projected
// tiles line up and the overlaps blend without ghosting.

#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

namespace speculum {
namespace {

ImageRGBA8 crop(const ImageRGBA8& image, const PixelRect& r) {
    SPECULUM_CHECK(r.x >= 0 && r.y >= 0 && r.x + r.width <= image.width &&
                   r.y + r.height <= image.height)
        << "crop outside the image";
    ImageRGBA8 out;
    out.width = r.width;
    out.height = r.height;
    out.pixels.resize(static_cast<std::size_t>(r.width) * r.height * 4);
    for (int y = 0; y < r.height; ++y) {
        std::memcpy(out.at(0, y), image.at(r.x, r.y + y), static_cast<std::size_t>(r.width) * 4);
    }
    return out;
}

class SeamlessGLTest : public test::GlTest {};

// Needs the fixture's context current.
void checkSeamless(const CameraPose& camera, const std::string& name) {
    Scene scene = defaultScene();
    auto renderer = node::Renderer::create(scene);
    ASSERT_TRUE(renderer.ok()) << renderer.error().message;
    auto& r = *renderer.value();
    WallConfig wall = planarWall().scaledDown(4);
    auto dir = test::outputDir("SeamlessGLTest");

    r.render(wallFrustum(wall, camera), wall.totalWidth(), wall.totalHeight());
    ImageRGBA8 whole = r.readback();
    ASSERT_EQ(whole.width, wall.totalWidth());
    ASSERT_EQ(whole.height, wall.totalHeight());
    (void)writeImage(whole, dir / (name + "-wall.png"));
    // The camera was chosen so the scene fills the wall: a blank render would compare equal.
    ASSERT_GT(nonUniformFraction(whole), 0.2);

    for (int id = 0; id < wall.nodeCount(); ++id) {
        r.render(tileFrustum(wall, id, camera), wall.tileWidth, wall.tileHeight);
        ImageRGBA8 tile = r.readback();
        (void)writeImage(tile, dir / (name + "-tile" + std::to_string(id) + ".png"));
        ImageRGBA8 expected = crop(whole, wall.tileRect(id));
        ImageDiff d = compareImages(tile, expected, 0);
        std::printf("%s tile %d: %ld pixels differ, max %d, mean %.5f\n", name.c_str(), id,
                    d.pixelsOverThreshold, d.maxChannelDiff, d.meanAbsDiff);
        // The two frusta describe the same rays with different float matrices, so a pixel
        // centre's ray differs by ~1e-7 rad: shaded values land on the neighbouring 8-bit level
        // now and then, and a silhouette or checker edge passing that close to a pixel centre
        // could flip the pixel. Measured on llvmpipe (Mesa 22.3), both cameras: 0-29 pixels
        // per tile differ, all by exactly 1 level, mean <= 0.0002; no pixel flipped. Limits
        // just above that: 1 level is free, 4 pixels beyond it (a flipped edge pixel or two on
        // another rasteriser), mean 0.002 (10x measured). A wrong frustum (off by one pixel of
        // shift) fails by thousands of pixels.
        test::GoldenLimits limits;
        limits.pixelThreshold = 1;
        limits.maxDifferentPixels = 4;
        limits.maxMeanAbsDiff = 0.002;
        EXPECT_TRUE(test::imagesMatch(tile, expected, limits, name + "-tile" + std::to_string(id)));
    }
}

// The default scene's first camera: the mirror ball straddles the row seam (tiles 1 and 4), the
// blue box and the torus the right column seam's overlap, the checker floor and the back wall
// run across every seam.
TEST_F(SeamlessGLTest, DefaultCameraTilesMatchWholeWall) {
    checkSeamless(defaultScene().cameraAt(0.0), "default");
}

// Turned and tilted, with roll, so the seams cut objects at odd angles and the frusta are
// strongly asymmetric in every direction.
TEST_F(SeamlessGLTest, RolledCameraTilesMatchWholeWall) {
    CameraPose camera;
    camera.position = {1.5, 1.2, 3.5};
    camera.yawDeg = 18.0;
    camera.pitchDeg = -12.0;
    camera.rollDeg = 7.0;
    checkSeamless(camera, "rolled");
}

} // namespace
} // namespace speculum
