// The libusb backend against an emulated board: umockdev's testbed provides the sysfs device
// (descriptors, bus, port) and answers usbdevfs ioctls on /dev/bus/usb/001/002, where the
// handler (emulated_usb_board.h) hands each URB to the device model. libusb runs unmodified:
// enumeration, hotplug, open, claim, control and bulk transfers, errors. Runs under
// umockdev-wrapper (tests/CMakeLists.txt); without the preload every test skips.
#include "emulated_usb_board.h"
#include "warp_board_model.h"

#include "speculum/warpboard/board_output.h"
#include "speculum/warpboard/board_tool.h"
#include "test_support.h"
#include "speculum/warpboard/usb_boards.h"
#include "speculum/warpboard/warp_board.h"

#include <gtest/gtest.h>
#include <libusb.h>

#include <cmath>
#include <sstream>
#include <thread>

namespace speculum::test {
namespace {

using namespace speculum::warpboard;
using namespace std::chrono_literals;

class WarpBoardUsbTest : public ::testing::Test {
protected:
    void SetUp() override {
        if (!preloadActive()) {
            GTEST_SKIP() << "umockdev's preload library is not active: run this test through "
                            "umockdev-wrapper (ctest does, except in sanitizer builds) to emulate "
                            "the USB board";
        }
    }
};

WarpOutput referenceBoard(const std::string& serial = "") {
    return WarpOutput{WarpOutput::Kind::Usb, kDefaultVendorId, kDefaultProductId, serial, ""};
}

std::vector<BoardTable> sampleTables(float shift) {
    display::WarpLut warp = display::WarpLut::identity(64, 48);
    for (size_t i = 0; i < warp.data.size(); i += 3) {
        warp.data[i] += shift;
    }
    warp.data[0] = std::nanf("");
    display::ColourCorrection colour;
    colour.width = 64;
    colour.height = 48;
    colour.alpha.assign(64 * 48, 0.5f);
    colour.matrix[1] = 0.125f;
    auto tables = makeBoardTables(warp, &colour);
    EXPECT_TRUE(tables.ok());
    return tables.value();
}

void expectActive(const WarpBoardModel& model, const std::vector<BoardTable>& tables) {
    for (const BoardTable& t : tables) {
        auto active = model.active(t.kind);
        ASSERT_TRUE(active.has_value()) << tableKindName(t.kind);
        EXPECT_EQ(active->bytes, t.bytes) << tableKindName(t.kind);
    }
}

TEST_F(WarpBoardUsbTest, EnumeratesTheScriptedBoardByHotplugAndByPolling) {
    EmulatedBoard board;
    ASSERT_TRUE(board.attached && board.added) << board.attachError;
    for (Discovery mode : {Discovery::Auto, Discovery::Poll}) {
        auto boards = UsbBoards::create(mode);
        ASSERT_TRUE(boards.ok()) << boards.error().message;
        EXPECT_EQ((*boards)->usesHotplug(),
                  mode == Discovery::Auto && libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG));
        auto found = (*boards)->find(referenceBoard(), 2s);
        ASSERT_TRUE(found.ok()) << found.error().message;
        ASSERT_EQ(found->size(), 1u) << "hotplug: " << (*boards)->usesHotplug();
        EXPECT_EQ(found->front().bus, 1);
        EXPECT_EQ(found->front().address, 2);
        EXPECT_EQ(found->front().port, "1-3");
        EXPECT_EQ(found->front().serial, "ABC123");
        auto other = (*boards)->find(referenceBoard("XYZ"), 0ms);
        ASSERT_TRUE(other.ok());
        EXPECT_TRUE(other->empty());
    }
}

TEST_F(WarpBoardUsbTest, NoDeviceIsAClearError) {
    UMockdevTestbed* empty = umockdev_testbed_new();
    auto boards = UsbBoards::create();
    ASSERT_TRUE(boards.ok());
    auto open = (*boards)->openOne(referenceBoard("ABC123"), 100ms);
    ASSERT_FALSE(open.ok());
    EXPECT_NE(open.error().message.find("no warp board matching usb:1d50:6099:serial=ABC123"),
              std::string::npos)
        << open.error().message;
    g_object_unref(empty);
}

TEST_F(WarpBoardUsbTest, FullUploadOverUsbIsVerifiedByReadBack) {
    EmulatedBoard emulated;
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    const std::vector<BoardTable> tables = sampleTables(0.01f);
    auto out = BoardOutput::attach(referenceBoard("ABC123"), tables, 2s);
    ASSERT_TRUE(out.ok()) << out.error().message;
    EXPECT_EQ((*out)->note(), "warp on USB board ABC123");
    EXPECT_FALSE((*out)->report().unchanged);
    EXPECT_EQ(emulated.model->chunksAccepted(), (*out)->report().chunks);
    expectActive(*emulated.model, tables);
    for (const BoardTable& t : tables) {
        auto stored = (*out)->board().storedHash(t.kind);
        ASSERT_TRUE(stored.ok()) << stored.error().message;
        EXPECT_EQ(stored->sha256, t.sha256());
    }
    // Unchanged tables: the read-back hashes match and nothing is sent again.
    ASSERT_TRUE((*out)->update(tables).ok());
    EXPECT_TRUE((*out)->report().unchanged);
    EXPECT_EQ(emulated.model->generation(), 1u);
}

TEST_F(WarpBoardUsbTest, FailedBulkTransferLeavesThePreviousTables) {
    EmulatedBoard emulated;
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    const std::vector<BoardTable> before = sampleTables(0.01f);
    auto out = BoardOutput::attach(referenceBoard(), before, 2s);
    ASSERT_TRUE(out.ok()) << out.error().message;
    emulated.model->stallBulkAfter(2);
    auto s = (*out)->update(sampleTables(0.02f));
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().message.find("chunk 2"), std::string::npos) << s.error().message;
    EXPECT_NE(s.error().message.find("stalled"), std::string::npos) << s.error().message;
    expectActive(*emulated.model, before);
    EXPECT_EQ(emulated.model->generation(), 1u);
}

TEST_F(WarpBoardUsbTest, UnplugMidUploadIsReportedAndTheBoardKeepsItsTables) {
    EmulatedBoard emulated;
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    const std::vector<BoardTable> before = sampleTables(0.01f);
    auto out = BoardOutput::attach(referenceBoard(), before, 2s);
    ASSERT_TRUE(out.ok()) << out.error().message;
    emulated.unplugAfterBulk(3);
    auto s = (*out)->update(sampleTables(0.02f));
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().message.find("gone"), std::string::npos) << s.error().message;
    EXPECT_NE(s.error().message.find("unplugged during the upload"), std::string::npos)
        << s.error().message;
    // What makes the node warp on the GPU again.
    EXPECT_TRUE((*out)->lost());
    expectActive(*emulated.model, before);
}

// After a good upload the node shows frames; pulling the board out must be noticed (by the
// hotplug callback, or the polled device list) so the node warps on the GPU again.
TEST_F(WarpBoardUsbTest, UnplugDuringTheShowIsNoticed) {
    for (Discovery mode : {Discovery::Auto, Discovery::Poll}) {
        EmulatedBoard emulated;
        ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
        auto out = BoardOutput::attach(referenceBoard(), sampleTables(0.01f), 2s, mode);
        ASSERT_TRUE(out.ok()) << out.error().message;
        EXPECT_FALSE((*out)->lost());
        emulated.unplugAfterBulk(0);
        // The event first, while its properties (BUSNUM, DEVNUM) can still be read, as the
        // kernel's remove uevent carries them.
        umockdev_testbed_uevent(emulated.testbed, kBoardSysfsPath, "remove");
        umockdev_testbed_remove_device(emulated.testbed, kBoardSysfsPath);
        // Up to 3 s: the polled list is read once a second, the hotplug event arrives through
        // libusb's event thread.
        bool lost = false;
        for (int i = 0; i < 300 && !lost; ++i) {
            lost = (*out)->lost();
            std::this_thread::sleep_for(10ms);
        }
        EXPECT_TRUE(lost) << (mode == Discovery::Poll ? "polling" : "hotplug");
    }
}

TEST_F(WarpBoardUsbTest, ShortControlTransferIsRefused) {
    WarpBoardModelConfig config;
    config.capabilitiesReplyBytes = 10;
    EmulatedBoard emulated(config);
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    auto out = BoardOutput::attach(referenceBoard(), sampleTables(0.0f), 2s);
    ASSERT_FALSE(out.ok());
    EXPECT_NE(out.error().message.find("CAPABILITIES is 10 bytes, the wire format's is 16"),
              std::string::npos)
        << out.error().message;
}

TEST_F(WarpBoardUsbTest, HungBoardTimesOut) {
    EmulatedBoard emulated;
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    // Short timeouts: the test waits for them.
    auto boards = UsbBoards::create(Discovery::Auto, UsbTimeouts{200ms, 200ms});
    ASSERT_TRUE(boards.ok());
    auto transport = (*boards)->openOne(referenceBoard(), 2s);
    ASSERT_TRUE(transport.ok()) << transport.error().message;
    auto board = WarpBoard::connect(std::move(transport.value()));
    ASSERT_TRUE(board.ok()) << board.error().message;
    emulated.hangBulk();
    const auto start = std::chrono::steady_clock::now();
    auto report = board->upload(sampleTables(0.0f));
    ASSERT_FALSE(report.ok());
    EXPECT_NE(report.error().message.find("warp table chunk 0"), std::string::npos)
        << report.error().message;
    EXPECT_NE(report.error().message.find("timed out"), std::string::npos)
        << report.error().message;
    // One chunk's timeout, then the ABORT: well under the 2 s default.
    EXPECT_LT(std::chrono::steady_clock::now() - start, 1500ms);
    EXPECT_FALSE(emulated.model->active(TableKind::Warp).has_value());
}

TEST_F(WarpBoardUsbTest, WrongFirmwareVersionOverUsb) {
    WarpBoardModel::Config config;
    config.firmware = {0, 9, 0, 0};
    EmulatedBoard emulated(config);
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    auto out = BoardOutput::attach(referenceBoard(), sampleTables(0.0f), 2s);
    ASSERT_FALSE(out.ok());
    EXPECT_NE(out.error().message.find("wrong firmware version"), std::string::npos)
        << out.error().message;
    EXPECT_FALSE(emulated.model->active(TableKind::Warp).has_value());
}

TEST_F(WarpBoardUsbTest, TableLargerThanTheBoardsCapability) {
    WarpBoardModel::Config config;
    config.caps.maxTableBytes = 16 * 1024;
    EmulatedBoard emulated(config);
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    auto out = BoardOutput::attach(referenceBoard(), sampleTables(0.0f), 2s);
    ASSERT_FALSE(out.ok());
    EXPECT_NE(out.error().message.find("more than the board can hold"), std::string::npos)
        << out.error().message;
    EXPECT_EQ(emulated.model->chunksAccepted(), 0);
}

TEST_F(WarpBoardUsbTest, BoardInfoPrintsIdentityFirmwareCapabilitiesAndHashes) {
    EmulatedBoard emulated;
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    std::ostringstream out;
    auto s = printBoardInfo(referenceBoard(), 1s, out);
    ASSERT_TRUE(s.ok()) << s.error().message;
    const std::string text = out.str();
    for (const char* want : {"bus 1 port 1-3 (1d50:6099, serial ABC123)", "model PA99",
                             "firmware 1.2.0 (wire 1)", "max 2048x2048", "LUT depth 4096",
                             "tables warp,alpha,beta,transfer,matrix", "warp: none"}) {
        EXPECT_NE(text.find(want), std::string::npos) << want << " in\n" << text;
    }
}

TEST_F(WarpBoardUsbTest, BoardUploadSendsTheFilesAsRead) {
    EmulatedBoard emulated;
    ASSERT_TRUE(emulated.attached && emulated.added) << emulated.attachError;
    const std::filesystem::path dir = outputDir("BoardUploadSendsTheFilesAsRead");
    const std::filesystem::path warpFile = dir / "node0.pfm";
    display::WarpLut warp = display::WarpLut::identity(40, 30);
    warp.at(3, 4)[1] = 0.25f;
    ASSERT_TRUE(display::writePfm(warp, warpFile).ok());
    display::ColourCorrection colour;
    colour.width = 40;
    colour.height = 30;
    colour.beta.assign(40 * 30, 0.125f);
    ASSERT_TRUE(display::writeColourCorrection(colour, display::colourFileFor(warpFile)).ok());

    std::ostringstream out;
    auto s = uploadBoardTables(referenceBoard("ABC123"), warpFile, false, false, 1s, out);
    ASSERT_TRUE(s.ok()) << s.error().message;
    EXPECT_NE(out.str().find("committed and verified"), std::string::npos) << out.str();
    auto expected = makeBoardTables(warp, &colour);
    ASSERT_TRUE(expected.ok());
    expectActive(*emulated.model, *expected);
}

TEST(WarpBoardUsbErrorsTest, PermissionDeniedNamesTheUdevRule) {
    const std::string text = describeUsbError(LIBUSB_ERROR_ACCESS);
    EXPECT_NE(text.find("permission denied"), std::string::npos);
    EXPECT_NE(text.find("70-speculum-warp-board.rules"), std::string::npos);
    EXPECT_NE(text.find("udevadm"), std::string::npos);
}

} // namespace
} // namespace speculum::test
