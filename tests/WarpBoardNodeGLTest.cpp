// A node whose projector has warp_output = "usb:...": with the (emulated) board its frames skip
// the warp and colour passes and say so, and the board holds exactly the node's warp table; a
// board unplugged mid-upload leaves the node warping on the GPU. Runs under umockdev-wrapper
// (tests/CMakeLists.txt); without the preload every test skips.
#include "emulated_usb_board.h"
#include "gl_test.h"
#include "test_support.h"
#include "tile_frames.h"

#include "speculum/common/scene.h"
#include "speculum/display/tile_projection.h"
#include "speculum/protocol/frame_packing.h"
#include "speculum/warpboard/warp_board.h"

#include <gtest/gtest.h>

namespace speculum::test {
namespace {

class WarpBoardNodeGLTest : public GlTest {
protected:
    void SetUp() override {
        if (!preloadActive()) {
            GTEST_SKIP() << "umockdev's preload library is not active: run this test through "
                            "umockdev-wrapper (ctest does, except in sanitizer builds) to emulate "
                            "the USB board";
        }
        GlTest::SetUp();
        if (HasFatalFailure()) {
            return;
        }
        // Scale 8: a 128x96 projector, the nominal dome warp; the smallest maps.
        mWall = defaultWall().scaledDown(8);
        mWall.projectors[0].warpOutput =
            WarpOutput{WarpOutput::Kind::Usb, warpboard::kDefaultVendorId,
                       warpboard::kDefaultProductId, "ABC123", ""};
        mSettings.envResolution = display::kMinEnvResolution;
    }

    // One frame of a node made for the wall, as the node makes it after the scene arrived.
    Expected<protocol::FrameDoneMsg> renderFrame() {
        auto frames = node::TileFrames::create(defaultScene(), mSettings, mWall, 0, {});
        if (!frames) {
            return frames.error();
        }
        protocol::FrameMsg frame;
        frame.camera = protocol::toCameraMsg(defaultScene().cameraAt(0.0));
        auto reply = (*frames)->render(frame, {}, std::chrono::steady_clock::now());
        if (!reply) {
            return reply.error();
        }
        return reply->done;
    }

    static const protocol::PassTimingMsg* pass(const protocol::FrameDoneMsg& done,
                                               const std::string& name) {
        for (const auto& p : done.passes) {
            if (p.name == name) {
                return &p;
            }
        }
        return nullptr;
    }

    WallConfig mWall;
    display::RenderSettings mSettings;
};

TEST_F(WarpBoardNodeGLTest, NodeWithBoardSkipsItsWarpPassAndUploadsItsTable) {
    EmulatedBoard board;
    ASSERT_TRUE(board.attached && board.added) << board.attachError;
    auto done = renderFrame();
    ASSERT_TRUE(done.ok()) << done.error().message;
    const protocol::PassTimingMsg* warp = pass(*done, "warp");
    ASSERT_NE(warp, nullptr);
    EXPECT_EQ(warp->note, "warp on USB board ABC123");
    const protocol::PassTimingMsg* colour = pass(*done, "colour");
    ASSERT_NE(colour, nullptr);
    EXPECT_EQ(colour->note, "warp on USB board ABC123");

    auto projection = display::TileProjection::create(mWall, 0);
    ASSERT_TRUE(projection.ok());
    ASSERT_TRUE(projection->warp().has_value());
    auto tables = warpboard::makeBoardTables(*projection->warp(), nullptr);
    ASSERT_TRUE(tables.ok());
    for (const warpboard::BoardTable& t : *tables) {
        auto active = board.model->active(t.kind);
        ASSERT_TRUE(active.has_value()) << warpboard::tableKindName(t.kind);
        EXPECT_EQ(active->bytes, t.bytes) << warpboard::tableKindName(t.kind);
    }
}

TEST_F(WarpBoardNodeGLTest, UnplugMidUploadFallsBackToTheGpuWarp) {
    EmulatedBoard board;
    ASSERT_TRUE(board.attached && board.added) << board.attachError;
    board.unplugAfterBulk(2);
    auto done = renderFrame();
    ASSERT_TRUE(done.ok()) << done.error().message;
    const protocol::PassTimingMsg* warp = pass(*done, "warp");
    ASSERT_NE(warp, nullptr);
    EXPECT_EQ(warp->note, "") << "the warp pass must run on the GPU";
    EXPECT_FALSE(board.model->active(warpboard::TableKind::Warp).has_value());
}

} // namespace
} // namespace speculum::test
