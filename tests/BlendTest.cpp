// Overlap blend weights and the stitched preview.
#include "speculum/display/stitch.h"
#include "test_support.h"

#include <gtest/gtest.h>

using namespace speculum;

TEST(BlendTest, WeightsSumToOneEverywhereAndNeverVanish) {
    WallConfig wall = planarWall().scaledDown(8);
    std::vector<double> sum(static_cast<size_t>(wall.totalWidth()) * wall.totalHeight(), 0.0);
    double minWeight = 1.0;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        auto w = display::tileBlendWeights(wall, id);
        PixelRect r = wall.tileRect(id);
        for (int y = 0; y < r.height; ++y) {
            for (int x = 0; x < r.width; ++x) {
                float v = w[static_cast<size_t>(y) * r.width + x];
                minWeight = std::min(minWeight, double(v));
                sum[static_cast<size_t>(y + r.y) * wall.totalWidth() + x + r.x] += v;
            }
        }
    }
    for (double s : sum) {
        // Complementary smoothstep ramps in float: the sum is 1 up to float rounding.
        ASSERT_NEAR(s, 1.0, 1e-6);
    }
    EXPECT_GT(minWeight, 0.0) << "weights sampled at pixel centres are never exactly 0";
}

TEST(BlendTest, StitchingCropsOfOneImageGivesItBack) {
    WallConfig wall = planarWall().scaledDown(8);
    ImageRGBA8 whole{wall.totalWidth(), wall.totalHeight(), {}};
    whole.pixels.resize(static_cast<size_t>(whole.width) * whole.height * 4);
    for (int y = 0; y < whole.height; ++y) {
        for (int x = 0; x < whole.width; ++x) {
            auto* p = whole.at(x, y);
            p[0] = static_cast<std::uint8_t>(x * 7);
            p[1] = static_cast<std::uint8_t>(y * 5);
            p[2] = static_cast<std::uint8_t>((x ^ y) & 255);
            p[3] = 255;
        }
    }
    std::vector<ImageRGBA8> tiles;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        PixelRect r = wall.tileRect(id);
        ImageRGBA8 t{r.width, r.height, std::vector<std::uint8_t>(size_t(r.width) * r.height * 4)};
        for (int y = 0; y < r.height; ++y) {
            std::copy_n(whole.at(r.x, r.y + y), r.width * 4, t.at(0, y));
        }
        tiles.push_back(std::move(t));
    }
    ImageRGBA8 stitched = display::stitchWall(wall, tiles);
    // Equal inputs in the overlaps blend to themselves; sRGB->linear->sRGB round-trips exactly.
    EXPECT_TRUE(test::imagesMatch(stitched, whole, {0, 0, 0.0}, "blend-identity"));
}
