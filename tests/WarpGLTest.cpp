// The warp stage (the paper's PA99 board on the GPU) and its table files.
#include "speculum/calibration/dome_projection.h"
#include "speculum/calibration/warp_lut.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

using namespace speculum;

namespace {

class WarpGLTest : public test::GlTest {
protected:
    void SetUp() override {
        GlTest::SetUp();
        if (HasFatalFailure()) {
            return;
        }
        auto r = node::Renderer::create(defaultScene());
        ASSERT_TRUE(r.ok()) << r.error().message;
        mRenderer = std::move(r.value());
        mWall = planarWall().scaledDown(4);
        mFrustum = tileFrustum(mWall, 4, defaultScene().cameraAt(0.0));
    }
    const node::PassTiming* warpPass(const node::RenderStats& s) {
        for (const auto& p : s.passes) {
            if (p.name == "warp") {
                return &p;
            }
        }
        return nullptr;
    }
    std::unique_ptr<node::Renderer> mRenderer;
    WallConfig mWall;
    Frustum mFrustum;
};

} // namespace

TEST_F(WarpGLTest, IdentityWarpIsNotRun) {
    auto stats = mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    ASSERT_NE(warpPass(stats), nullptr);
    EXPECT_FALSE(warpPass(stats)->ran);
    EXPECT_EQ(warpPass(stats)->note, "identity: planar wall, ideal projector");
    mRenderer->setWarp(calibration::WarpLut::identity(mWall.tileWidth, mWall.tileHeight));
    EXPECT_FALSE(mRenderer->warpActive());
    stats = mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    EXPECT_FALSE(warpPass(stats)->ran);
}

TEST_F(WarpGLTest, ShiftedTableMovesPixelsExactlyAndMasksOffScreen) {
    (void)mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    ImageRGBA8 tile = mRenderer->readback();
    ASSERT_GT(nonUniformFraction(tile), 0.2);
    // Projector pixel (x, y) shows tile pixel (x + 5, y - 3); the last 5 columns and first 3
    // rows fall off the tile (confidence 0); one pixel is NaN (off the screen).
    calibration::WarpLut lut = calibration::WarpLut::identity(mWall.tileWidth, mWall.tileHeight);
    for (int y = 0; y < lut.height; ++y) {
        for (int x = 0; x < lut.width; ++x) {
            float* p = lut.at(x, y);
            p[0] = (x + 5 + 0.5f) / lut.width;
            p[1] = (y - 3 + 0.5f) / lut.height;
            p[2] = (x + 5 < lut.width && y >= 3) ? 1.0f : 0.0f;
        }
    }
    lut.at(10, 10)[0] = std::nanf("");
    mRenderer->setWarp(lut);
    ASSERT_TRUE(mRenderer->warpActive());
    auto stats = mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    ASSERT_TRUE(warpPass(stats)->ran);
    ImageRGBA8 out = mRenderer->readback();
    ASSERT_EQ(out.width, tile.width);
    long wrong = 0;
    for (int y = 0; y < out.height; ++y) {
        for (int x = 0; x < out.width; ++x) {
            const std::uint8_t* o = out.at(x, y);
            bool masked = x + 5 >= out.width || y < 3 || (x == 10 && y == 10);
            // Sampling exactly at texel centres, bilinear returns the texel itself: exact.
            const std::uint8_t* t = masked ? nullptr : tile.at(x + 5, y - 3);
            for (int c = 0; c < 3; ++c) {
                int expected = masked ? 0 : t[c];
                wrong += o[c] != expected;
            }
        }
    }
    EXPECT_EQ(wrong, 0);
    // The unwarped tile is still there for the stitched preview.
    EXPECT_TRUE(test::imagesMatch(mRenderer->readbackTile(), tile, {0, 0, 0.0}, "warp-tile"));
}

TEST(WarpLutTest, PfmRoundTripsAndRejectsBadFiles) {
    auto dir = test::outputDir("WarpLutTest");
    calibration::WarpLut lut = calibration::WarpLut::identity(7, 5);
    lut.at(3, 2)[0] = 0.25f;
    lut.at(6, 4)[2] = 0.5f;
    ASSERT_TRUE(calibration::writePfm(lut, dir / "lut.pfm"));
    auto back = calibration::readPfm(dir / "lut.pfm");
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->data, lut.data);
    EXPECT_FALSE(back->isIdentity());
    EXPECT_TRUE(calibration::WarpLut::identity(7, 5).isIdentity());
    // Bottom-up files (the MPCDI reference SDK) are flipped on request.
    auto flipped = calibration::readPfm(dir / "lut.pfm", true);
    ASSERT_TRUE(flipped);
    EXPECT_EQ(flipped->at(3, 2)[0], 0.25f); // the middle row stays put
    EXPECT_EQ(flipped->at(6, 0)[2], 0.5f);
    std::ofstream(dir / "truncated.pfm") << "PF\n7 5\n-1.0\n" << std::string(20, 'x');
    auto t = calibration::readPfm(dir / "truncated.pfm");
    ASSERT_FALSE(t);
    EXPECT_NE(t.error().message.find("truncated"), std::string::npos);
    std::ofstream(dir / "grey.pfm") << "Pf\n7 5\n-1.0\n";
    EXPECT_FALSE(calibration::readPfm(dir / "grey.pfm"));
    std::ofstream(dir / "huge.pfm") << "PF\n100000 100000\n-1.0\n";
    EXPECT_FALSE(calibration::readPfm(dir / "huge.pfm"));
    auto missing = calibration::readPfm(dir / "missing.pfm");
    ASSERT_FALSE(missing);
    EXPECT_NE(missing.error().message.find("missing.pfm"), std::string::npos);
}

TEST_F(WarpGLTest, DomeNodeRendersItsPatchThroughTheNominalWarp) {
    WallConfig wall = planarWall().scaledDown(4);
    wall.screenType = ScreenType::Dome;
    wall.eye = glm::dvec3(0.0, 0.1, 0.0);
    auto dome = calibration::nominalDomeProjection(wall, 4);
    ASSERT_TRUE(dome) << dome.error().message;
    mRenderer->setWarp(dome->warp);
    ASSERT_TRUE(mRenderer->warpActive()) << "a dome warp is never the identity";
    auto stats = mRenderer->render(
        calibration::rigFrustumToWorld(dome->rigFrustum, defaultScene().cameraAt(0.0)),
        wall.tileWidth, wall.tileHeight);
    EXPECT_TRUE(warpPass(stats)->ran);
    ImageRGBA8 out = mRenderer->readback();
    (void)writeImage(out, test::outputDir("WarpGLTest") / "dome-tile4.png");
    EXPECT_GT(nonUniformFraction(out), 0.2);
    // Projector pixels whose light misses the dome (below the rim) are black.
    long blackOffDome = 0, offDome = 0;
    for (int y = 0; y < out.height; ++y) {
        for (int x = 0; x < out.width; ++x) {
            if (dome->warp.at(x, y)[2] == 0.0f) {
                ++offDome;
                const std::uint8_t* p = out.at(x, y);
                blackOffDome += p[0] == 0 && p[1] == 0 && p[2] == 0;
            }
        }
    }
    EXPECT_EQ(blackOffDome, offDome);
}
