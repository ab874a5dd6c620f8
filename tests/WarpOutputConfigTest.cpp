// The per-projector warp_output key: the GPU pass or a USB board, string or table form, parsed
// strictly, written back by the canonical TOML.
#include "speculum/common/wall.h"
#include "speculum/warpboard/board_tool.h"
#include "speculum/warpboard/wire_format.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>

namespace speculum {
namespace {

std::string wallWith(const std::string& projector0) {
    return "[wall]\ncolumns = 2\nrows = 1\n\n[[projector]]\nid = 0\n" + projector0 +
           "\n[[projector]]\nid = 1\n";
}

TEST(WallConfigWarpOutputTest, DefaultIsTheGpuPass) {
    auto wall = parseWallConfig(wallWith(""), "test");
    ASSERT_TRUE(wall.ok()) << wall.error().message;
    EXPECT_EQ(wall->projectors[0].warpOutput.kind, WarpOutput::Kind::Gpu);
}

TEST(WallConfigWarpOutputTest, StringFormNamesBoardBySerialOrPort) {
    auto wall = parseWallConfig(wallWith("warp_output = \"usb:1d50:6099:serial=ABC123\""), "t");
    ASSERT_TRUE(wall.ok()) << wall.error().message;
    const WarpOutput& o = wall->projectors[0].warpOutput;
    EXPECT_EQ(o.kind, WarpOutput::Kind::Usb);
    EXPECT_EQ(o.vendorId, 0x1d50);
    EXPECT_EQ(o.productId, 0x6099);
    EXPECT_EQ(o.serial, "ABC123");
    EXPECT_EQ(wall->projectors[1].warpOutput.kind, WarpOutput::Kind::Gpu);

    auto byPort = parseWarpOutput("usb:1D50:6099:port=1-4.2", "k");
    ASSERT_TRUE(byPort.ok()) << byPort.error().message;
    EXPECT_EQ(byPort->port, "1-4.2");
    EXPECT_EQ(formatWarpOutput(*byPort), "usb:1d50:6099:port=1-4.2");
}

TEST(WallConfigWarpOutputTest, TableFormIsTheSame) {
    auto wall = parseWallConfig(
        wallWith("[projector.warp_output]\nkind = \"usb\"\nvid = 0x1d50\npid = 0x6099\n"
                 "serial = \"ABC123\"\n"),
        "t");
    ASSERT_TRUE(wall.ok()) << wall.error().message;
    EXPECT_EQ(formatWarpOutput(wall->projectors[0].warpOutput), "usb:1d50:6099:serial=ABC123");
}

TEST(WallConfigWarpOutputTest, CanonicalTomlKeepsTheBoard) {
    auto wall = parseWallConfig(wallWith("warp_output = \"usb:1d50:6099:serial=ABC123\""), "t");
    ASSERT_TRUE(wall.ok());
    auto again = parseWallConfig(wallConfigToToml(*wall), "canonical");
    ASSERT_TRUE(again.ok()) << again.error().message;
    EXPECT_EQ(again->projectors[0].warpOutput, wall->projectors[0].warpOutput);
}

TEST(WallConfigWarpOutputTest, MistakesNameTheKey) {
    const struct {
        std::string text;
        std::string expect;
    } cases[] = {
        {"warp_output = \"usb:1d50\"", "projector[0].warp_output"},
        {"warp_output = \"usb:1d5:6099\"", "vendor id \"1d5\""},
        {"warp_output = \"usb:1d50:6099:serail=X\"", "unknown field \"serail=X\""},
        {"warp_output = \"usb:1d50:6099:port=4\"", "bus-port path"},
        {"warp_output = \"hdmi\"", "unknown output \"hdmi\""},
        {"warp_output = 3", "must be a string"},
        {"[projector.warp_output]\nkind = \"usb\"\nvid = 0x1d50\n", "warp_output.pid"},
        {"[projector.warp_output]\nkind = \"usb\"\nvid = 70000\npid = 1\n", "warp_output.vid"},
        {"[projector.warp_output]\nkind = \"gpu\"\nserial = \"X\"\n", "takes no vid"},
        {"[projector.warp_output]\nkind = \"usb\"\nvid = 1\npid = 1\nserila = \"X\"\n", "serila"},
    };
    for (const auto& c : cases) {
        auto wall = parseWallConfig(wallWith(c.text), "test");
        ASSERT_FALSE(wall.ok()) << c.text;
        EXPECT_NE(wall.error().message.find(c.expect), std::string::npos)
            << c.text << " -> " << wall.error().message;
    }
}

// speculum-node --board-info / --board-upload: --board, else the wall's board for --id, else
// any board with the reference ids.
TEST(WallConfigWarpOutputTest, BoardCommandsFindTheirBoard) {
    const auto file = test::outputDir("BoardCommandsFindTheirBoard") / "wall.toml";
    std::ofstream(file) << wallWith("warp_output = \"usb:1d50:6099:serial=N0\"");
    auto fromWall = warpboard::selectBoard("", file, 0);
    ASSERT_TRUE(fromWall.ok()) << fromWall.error().message;
    EXPECT_EQ(fromWall->serial, "N0");
    auto gpuProjector = warpboard::selectBoard("", file, 1);
    ASSERT_TRUE(gpuProjector.ok());
    EXPECT_EQ(gpuProjector->vendorId, warpboard::kDefaultVendorId);
    EXPECT_EQ(gpuProjector->serial, "");
    auto given = warpboard::selectBoard("usb:1234:abcd:port=2-1", file, 0);
    ASSERT_TRUE(given.ok());
    EXPECT_EQ(given->productId, 0xabcd);
    auto gpu = warpboard::selectBoard("gpu", {}, 0);
    ASSERT_FALSE(gpu.ok());
    EXPECT_NE(gpu.error().message.find("names no board"), std::string::npos);
}

} // namespace
} // namespace speculum
