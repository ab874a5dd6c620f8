// The [render] table's warp_mesh key: parsed, written back, and refused when it is not a mesh
// spacing the node draws.
#include "speculum/display/render_settings.h"

#include <gtest/gtest.h>

using namespace speculum;

TEST(RenderSettingsTest, WarpMeshDefaultsToPerPixelAndRoundTrips) {
    auto none = display::parseRenderSettings("[render]\n");
    ASSERT_TRUE(none) << none.error().message;
    EXPECT_EQ(none->warpMesh, 0);
    for (int n : {0, 8, 16, 32, 64}) {
        auto s = display::parseRenderSettings("[render]\nwarp_mesh = " + std::to_string(n) + "\n");
        ASSERT_TRUE(s) << n << ": " << s.error().message;
        EXPECT_EQ(s->warpMesh, n);
        auto back = display::parseRenderSettings(display::renderSettingsToToml(*s));
        ASSERT_TRUE(back) << back.error().message;
        EXPECT_EQ(*back, *s);
    }
    display::RenderSettings s;
    s.warpMesh = 32;
    EXPECT_NE(display::renderSettingsToToml(s).find("warp_mesh = 32\n"), std::string::npos);
}

TEST(RenderSettingsTest, WarpMeshRefusesOtherSpacings) {
    for (const char* bad : {"12", "4", "-8", "128", "1", "\"16\"", "16.5"}) {
        auto s = display::parseRenderSettings(std::string("[render]\nwarp_mesh = ") + bad + "\n");
        ASSERT_FALSE(s) << bad;
        EXPECT_NE(s.error().message.find("warp_mesh"), std::string::npos) << s.error().message;
    }
    auto s = display::parseRenderSettings("[render]\nwarp_mesh = 12\n");
    ASSERT_FALSE(s);
    EXPECT_NE(s.error().message.find("0 (per pixel), 8, 16, 32, 64"), std::string::npos)
        << s.error().message;
    EXPECT_TRUE(display::checkWarpMesh(16));
    EXPECT_FALSE(display::checkWarpMesh(24));
}
