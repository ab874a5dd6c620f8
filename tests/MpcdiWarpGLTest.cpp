// A node warping with an MPCDI file: the wall config names "wall.mpcdi#projector-<id>" instead
// of node<id>.pfm, and the node's warp pass (TileProjection -> Renderer, as TileFrames does it)
// shows the same pixels as with Speculum's own table and colour files, for both profiles.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/interchange.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/tile_projection.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace speculum;

namespace {

class MpcdiWarpGLTest : public test::GlTest {};

// The node's warp pass for tile `id` of `wall` (files beside `dir`), as TileFrames sets it up.
ImageRGBA8 warpedTile(node::Renderer& r, const WallConfig& wall, int id,
                      const std::filesystem::path& dir) {
    auto p = display::TileProjection::create(wall, id, dir);
    EXPECT_TRUE(p) << p.error().message;
    if (!p) {
        return {};
    }
    r.setWarp(*p->warp());
    if (p->colour()) {
        EXPECT_TRUE(r.setColourCorrection(*p->colour()));
    } else {
        r.clearColourCorrection();
    }
    (void)r.render(p->frustum(defaultScene().cameraAt(0.0)), wall.tileWidth, wall.tileHeight);
    return r.readback();
}

} // namespace

TEST_F(MpcdiWarpGLTest, NodeWarpWithAnImportedMpcdiEqualsTheNativeTable) {
    auto renderer = node::Renderer::create(defaultScene());
    ASSERT_TRUE(renderer) << renderer.error().message;
    const WallConfig wall = test::domeWall({.scaleDivisor = 8});
    const auto dir = test::outputDir("MpcdiWarpGLTest");
    // Measured-looking tables (nominal, bent by a pixel) and a blend ramp with a black lift.
    std::vector<std::pair<int, display::WarpLut>> tables;
    std::vector<std::pair<int, display::ColourCorrection>> colours;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        auto dome = display::nominalDomeProjection(wall, id);
        ASSERT_TRUE(dome) << dome.error().message;
        display::WarpLut lut = dome->warp;
        display::ColourCorrection c{lut.width, lut.height};
        c.alpha.assign(static_cast<size_t>(lut.width) * lut.height, 1.0f);
        c.beta.assign(c.alpha.size(), 0.0f);
        for (int y = 0; y < lut.height; ++y) {
            for (int x = 0; x < lut.width; ++x) {
                float* e = lut.at(x, y);
                if (e[2] > 0.0f) {
                    e[0] += 1.0f / lut.width * std::sin(0.2f * y);
                } else {
                    e[0] = e[1] = std::nanf("");
                }
                c.alpha[static_cast<size_t>(y) * lut.width + x] = 0.3f + 0.7f * x / lut.width;
                c.beta[static_cast<size_t>(y) * lut.width + x] = 0.02f * y / lut.height;
            }
        }
        tables.emplace_back(id, lut);
        colours.emplace_back(id, c);
    }
    auto native = calibration::writeCalibratedTables(wall, tables, colours, dir);
    ASSERT_TRUE(native) << native.error().message;
    auto nativeWall = loadWallConfig(*native);
    ASSERT_TRUE(nativeWall) << nativeWall.error().message;
    for (auto profile : {display::MpcdiProfile::TwoD, display::MpcdiProfile::ThreeD}) {
        const std::string name = display::mpcdiProfileName(profile);
        const auto mpcdi = dir / ("wall-" + name + ".mpcdi");
        auto exported = calibration::exportMpcdi(*native, mpcdi, profile);
        ASSERT_TRUE(exported) << exported.error().message;
        WallConfig viaMpcdi = *nativeWall;
        for (ProjectorConfig& p : viaMpcdi.projectors) {
            p.calibration = mpcdi.filename().string() + "#projector-" + std::to_string(p.id);
        }
        for (int id : {1, 3}) {
            const ImageRGBA8 a = warpedTile(**renderer, *nativeWall, id, dir);
            const ImageRGBA8 b = warpedTile(**renderer, viaMpcdi, id, dir);
            ASSERT_GT(nonUniformFraction(a), 0.2) << "a black or flat tile would pass trivially";
            // The warps agree to 6e-8 of a tile and the 16-bit maps to 1/131070: a pixel may
            // round the other way (1 LSB), none may differ by more.
            EXPECT_TRUE(
                test::imagesMatch(b, a, {1, 0, 0.01}, "mpcdi-" + name + "-" + std::to_string(id)));
        }
    }
    // And the table is really applied: the nominal warp shows other pixels.
    WallConfig nominal = *nativeWall;
    for (ProjectorConfig& p : nominal.projectors) {
        p.calibration.clear();
    }
    const ImageRGBA8 n = warpedTile(**renderer, nominal, 1, dir);
    const ImageRGBA8 a = warpedTile(**renderer, *nativeWall, 1, dir);
    EXPECT_GT(compareImages(n, a, 8).pixelsOverThreshold, 1000);
}
