// The shipped dome config loads, is a dome, and every projector of it reaches the dome.
#include "speculum/display/dome_projection.h"
#include "test_walls.h"

#include <gtest/gtest.h>

using namespace speculum;

TEST(DomeConfigTest, ShippedPaperDomeLoadsAndEveryProjectorLightsTheDome) {
    auto wall = loadWallConfig(test::paperDomeFile());
    ASSERT_TRUE(wall) << wall.error().message;
    EXPECT_EQ(wall->screenType, ScreenType::Dome);
    EXPECT_EQ(wall->totalWidth(), 2868);
    EXPECT_EQ(wall->totalHeight(), 1460);
    WallConfig small = wall->scaledDown(8);
    for (int id = 0; id < small.nodeCount(); ++id) {
        auto proj = display::nominalDomeProjection(small, id);
        ASSERT_TRUE(proj) << proj.error().message;
        EXPECT_GT(proj->confidentPixels, small.tileWidth * small.tileHeight / 2) << "node " << id;
    }
}
