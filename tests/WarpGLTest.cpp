// The warp stage (the paper's PA99 board on the GPU) and its table files.
#include "speculum/display/dome_projection.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/color.h"
#include "speculum/display/dome_view.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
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
    mRenderer->setWarp(display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight));
    EXPECT_FALSE(mRenderer->warpActive());
    stats = mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    EXPECT_FALSE(warpPass(stats)->ran);
}

// warp_output = "usb:...": the board after the graphics card warps, so the node sends the
// unwarped tile and both passes say where they went; back on the GPU when the board is lost.
TEST_F(WarpGLTest, WarpOnUsbBoardIsNotRunHereAndTheStatsSaySo) {
    display::WarpLut lut = display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight);
    lut.at(0, 0)[0] = 0.5f;
    mRenderer->setWarp(lut);
    mRenderer->clearWarp();
    mRenderer->setWarpElsewhere("warp on USB board ABC123");
    auto stats = mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    ASSERT_NE(warpPass(stats), nullptr);
    EXPECT_FALSE(warpPass(stats)->ran);
    EXPECT_EQ(warpPass(stats)->note, "warp on USB board ABC123");
    EXPECT_EQ(stats.passes.back().name, "colour");
    EXPECT_EQ(stats.passes.back().note, "warp on USB board ABC123");
    EXPECT_EQ(mRenderer->readback().pixels, mRenderer->readbackTile().pixels);

    mRenderer->setWarpElsewhere("");
    mRenderer->setWarp(lut);
    stats = mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    EXPECT_TRUE(warpPass(stats)->ran);
    EXPECT_EQ(warpPass(stats)->note, "");
}

TEST_F(WarpGLTest, ShiftedTableMovesPixelsExactlyAndMasksOffScreen) {
    (void)mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    ImageRGBA8 tile = mRenderer->readback();
    ASSERT_GT(nonUniformFraction(tile), 0.2);
    // Projector pixel (x, y) shows tile pixel (x + 5, y - 3); the last 5 columns and first 3
    // rows fall off the tile (confidence 0); one pixel is NaN (off the screen).
    display::WarpLut lut = display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight);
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

// The GPU warp filters and applies confidence in linear light, exactly as the CPU reference
// display::warpOnCpu does: the same tile through a table with sub-pixel offsets, a slight
// rotation and scale, confidence ramping from 0.2 to 1, a NaN block and a zero-confidence
// strip must come out equal to warpOnCpu's result encoded to 8 bits, within 1 LSB.
TEST_F(WarpGLTest, GpuWarpEqualsCpuWarpInLinearLight) {
    (void)mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    const ImageRGBA8 tile = mRenderer->readbackTile();
    ASSERT_GT(nonUniformFraction(tile), 0.2);
    display::WarpLut lut = display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight);
    const double cx = 0.5 * lut.width, cy = 0.5 * lut.height;
    const double angle = 0.03, scale = 0.93;
    for (int y = 0; y < lut.height; ++y) {
        for (int x = 0; x < lut.width; ++x) {
            // Rotated and scaled about the centre, shifted by (2.37, -1.61) px: every lookup
            // lands between pixel centres at a different sub-pixel phase.
            const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
            const double px = cx + scale * (std::cos(angle) * dx - std::sin(angle) * dy) + 2.37;
            const double py = cy + scale * (std::sin(angle) * dx + std::cos(angle) * dy) - 1.61;
            float* p = lut.at(x, y);
            p[0] = static_cast<float>(px / lut.width);
            p[1] = static_cast<float>(py / lut.height);
            p[2] = static_cast<float>(0.2 + 0.8 * x / (lut.width - 1.0));
            if (x >= 20 && x < 40 && y >= 10 && y < 30) {
                p[1] = std::nanf(""); // unmeasured
            }
            if (y >= lut.height - 4) {
                p[2] = 0.0f; // off the screen
            }
        }
    }
    mRenderer->setWarp(lut);
    (void)mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    const ImageRGBA8 gpu = mRenderer->readback();
    const ImageRGBA8 cpu =
        srgb8ImageFromLinear(display::warpOnCpu(lut, linearImageFromSrgb8(tile)));
    ASSERT_EQ(gpu.width, cpu.width);
    ASSERT_EQ(gpu.height, cpu.height);
    EXPECT_GT(nonUniformFraction(gpu), 0.2) << "a black or flat warp would pass trivially";
    // Filtering the encoded values instead (the warp before it worked in linear light) is
    // what this test must be able to tell apart: it darkens every edge and dims the
    // partial-confidence pixels by a perceptual rather than a physical factor.
    ImageRGBF encoded{tile.width, tile.height,
                      std::vector<float>(static_cast<std::size_t>(tile.width) * tile.height * 3)};
    for (std::size_t i = 0; i < encoded.pixels.size() / 3; ++i) {
        for (std::size_t c = 0; c < 3; ++c) {
            encoded.pixels[i * 3 + c] = tile.pixels[i * 4 + c];
        }
    }
    const ImageRGBF inSrgb = display::warpOnCpu(lut, encoded);
    long srgbOff = 0;
    for (std::size_t i = 0; i < inSrgb.pixels.size() / 3; ++i) {
        for (std::size_t c = 0; c < 3; ++c) {
            const long v = std::lround(inSrgb.pixels[i * 3 + c]);
            srgbOff += std::abs(v - cpu.pixels[i * 4 + c]) > 1;
        }
    }
    EXPECT_GT(srgbOff, 10000) << "the table should separate linear from sRGB filtering";
    long masked = 0, maskedBlack = 0;
    for (int y = 0; y < gpu.height; ++y) {
        for (int x = 0; x < gpu.width; ++x) {
            const float* p = lut.at(x, y);
            if (std::isnan(p[1]) || !(p[2] > 0.0f)) {
                ++masked;
                const std::uint8_t* o = gpu.at(x, y);
                maskedBlack += o[0] == 0 && o[1] == 0 && o[2] == 0;
            }
        }
    }
    EXPECT_EQ(maskedBlack, masked);
    // 1 LSB: both sides compute the same linear-light value and round it once to 8 bits, the
    // CPU from double, the GPU from float through llvmpipe's own sRGB decode, texel-coordinate
    // and weight arithmetic and the shader's polynomial encode. Those differ from the double
    // reference by far less than 1 LSB but not by zero, so a value near a rounding boundary
    // (n + 0.5 LSB) lands on either side. Measured: 10% of channels 1 LSB apart, none 2; at
    // texel centres (the shifted-table test above) the two agree exactly.
    test::GoldenLimits limits;
    limits.pixelThreshold = 1;
    limits.maxDifferentPixels = 0;
    limits.maxMeanAbsDiff = 1.0;
    EXPECT_TRUE(test::imagesMatch(gpu, cpu, limits, "warp-gpu-vs-cpu"));
    long offByOne = 0;
    for (std::size_t i = 0; i < gpu.pixels.size(); ++i) {
        offByOne += gpu.pixels[i] != cpu.pixels[i];
    }
    std::printf("GPU vs CPU warp: %ld of %zu channels differ (by 1)\n", offByOne,
                gpu.pixels.size());
    (void)writeImage(gpu, test::outputDir("WarpGLTest") / "warp-gpu.png");
}

// The shader's sRGB encode (output.glsl: a polynomial in c^(1/8), not pow) against the exact
// curve: lookups at texel centres take the bilinear filter out, so each output channel is
// encode(decode(byte) * confidence) with confidence ramping over (0, 1] across the image, which
// sweeps the encode over many thousands of distinct linear values. The polynomial is within
// 1e-4 LSB of the curve; what still rounds differently from the double reference comes from
// llvmpipe's float decode and product (values within ~1e-3 LSB of a rounding boundary): at
// most 1 LSB.
TEST_F(WarpGLTest, WarpEncodeRoundsLikeTheSrgbCurve) {
    (void)mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    const ImageRGBA8 tile = mRenderer->readbackTile();
    display::WarpLut lut = display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight);
    const double n = static_cast<double>(lut.width) * lut.height;
    for (int y = 0; y < lut.height; ++y) {
        for (int x = 0; x < lut.width; ++x) {
            lut.at(x, y)[2] = static_cast<float>(1.0 - (y * lut.width + x) / n);
        }
    }
    mRenderer->setWarp(lut);
    (void)mRenderer->render(mFrustum, mWall.tileWidth, mWall.tileHeight);
    const ImageRGBA8 gpu = mRenderer->readback();
    const ImageRGBA8 cpu =
        srgb8ImageFromLinear(display::warpOnCpu(lut, linearImageFromSrgb8(tile)));
    ASSERT_EQ(gpu.pixels.size(), cpu.pixels.size());
    long offByOne = 0, worse = 0, channels = 0;
    for (std::size_t i = 0; i < gpu.pixels.size(); ++i) {
        if (i % 4 == 3) {
            continue; // alpha
        }
        const int d = std::abs(int(gpu.pixels[i]) - int(cpu.pixels[i]));
        ++channels;
        offByOne += d == 1;
        worse += d > 1;
    }
    std::printf("encode vs exact curve: %ld of %ld channels 1 LSB apart\n", offByOne, channels);
    EXPECT_EQ(worse, 0);
    // 14%: measured 19,933 of 147,456 channels (13.5%) with this encode and 19,930 with the
    // pow-based one it replaced, so the rate is llvmpipe's decode, not the encode; an encode
    // merely 0.05 LSB from the curve would add several percent more.
    EXPECT_LE(offByOne, channels * 14 / 100) << "of " << channels << " channels";
}

TEST(WarpLutTest, PfmRoundTripsAndRejectsBadFiles) {
    auto dir = test::outputDir("WarpLutTest");
    display::WarpLut lut = display::WarpLut::identity(7, 5);
    lut.at(3, 2)[0] = 0.25f;
    lut.at(6, 4)[2] = 0.5f;
    ASSERT_TRUE(display::writePfm(lut, dir / "lut.pfm"));
    auto back = display::readPfm(dir / "lut.pfm");
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->data, lut.data);
    EXPECT_FALSE(back->isIdentity());
    EXPECT_TRUE(display::WarpLut::identity(7, 5).isIdentity());
    // Written per the PFM format: little-endian (negative scale), bottom row first, so other
    // readers (OpenImageIO here) see the table the right way up.
    {
        std::ifstream raw(dir / "lut.pfm", std::ios::binary);
        std::string header[3];
        raw >> header[0] >> header[1] >> header[2] >> header[2];
        raw.get();
        EXPECT_EQ(header[0], "PF");
        EXPECT_EQ(header[2], "-1.0");
        std::vector<float> first(7 * 3);
        raw.read(reinterpret_cast<char*>(first.data()), 7 * 3 * sizeof(float));
        EXPECT_EQ(first[6 * 3 + 2], 0.5f); // pixel (6, 4): the bottom row comes first
        EXPECT_FLOAT_EQ(first[1], 4.5f / 5.0f);
    }
    // Files stored top row first (written before the format was followed) read with TopDown.
    auto flipped = display::readPfm(dir / "lut.pfm", display::RowOrder::TopDown);
    ASSERT_TRUE(flipped);
    EXPECT_EQ(flipped->at(3, 2)[0], 0.25f); // the middle row stays put
    EXPECT_EQ(flipped->at(6, 0)[2], 0.5f);
    // Big-endian (positive scale) files read the same.
    {
        std::ofstream be(dir / "big-endian.pfm", std::ios::binary);
        be << "PF\n1 1\n1.0\n";
        const unsigned char bytes[12] = {0x3e, 0x80, 0, 0, 0x3f, 0, 0, 0, 0x3f, 0x80, 0, 0};
        be.write(reinterpret_cast<const char*>(bytes), sizeof(bytes));
    }
    auto big = display::readPfm(dir / "big-endian.pfm");
    ASSERT_TRUE(big) << big.error().message;
    EXPECT_EQ(big->data, (std::vector<float>{0.25f, 0.5f, 1.0f}));
    std::ofstream(dir / "truncated.pfm") << "PF\n7 5\n-1.0\n" << std::string(20, 'x');
    auto t = display::readPfm(dir / "truncated.pfm");
    ASSERT_FALSE(t);
    EXPECT_NE(t.error().message.find("truncated"), std::string::npos);
    std::ofstream(dir / "grey.pfm") << "Pf\n7 5\n-1.0\n";
    EXPECT_FALSE(display::readPfm(dir / "grey.pfm"));
    std::ofstream(dir / "huge.pfm") << "PF\n100000 100000\n-1.0\n";
    EXPECT_FALSE(display::readPfm(dir / "huge.pfm"));
    auto missing = display::readPfm(dir / "missing.pfm");
    ASSERT_FALSE(missing);
    EXPECT_NE(missing.error().message.find("missing.pfm"), std::string::npos);
}

TEST_F(WarpGLTest, DomeNodeRendersItsPatchThroughTheNominalWarp) {
    WallConfig wall = planarWall().scaledDown(4);
    wall.screenType = ScreenType::Dome;
    wall.eye = glm::dvec3(0.0, 0.1, 0.0);
    auto dome = display::nominalDomeProjection(wall, 4);
    ASSERT_TRUE(dome) << dome.error().message;
    mRenderer->setWarp(dome->warp);
    ASSERT_TRUE(mRenderer->warpActive()) << "a dome warp is never the identity";
    auto stats = mRenderer->render(
        display::rigFrustumToWorld(dome->rigFrustum, defaultScene().cameraAt(0.0)), wall.tileWidth,
        wall.tileHeight);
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
