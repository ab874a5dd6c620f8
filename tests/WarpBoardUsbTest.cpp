// The libusb backend against an emulated board: umockdev's testbed provides the sysfs device
// (descriptors, bus, port) and answers usbdevfs ioctls on /dev/bus/usb/001/002, where the
// handler below hands each URB to the device model. libusb runs unmodified: enumeration,
// hotplug, open, claim, control and bulk transfers, errors. Runs under umockdev-wrapper
// (tests/CMakeLists.txt); without the preload every test skips.
#include "warp_board_model.h"

#include "speculum/warpboard/board_output.h"
#include "speculum/warpboard/board_tool.h"
#include "test_support.h"
#include "speculum/warpboard/usb_boards.h"
#include "speculum/warpboard/warp_board.h"

#include <gtest/gtest.h>
#include <libusb.h>
#include <umockdev.h>

#include <linux/ioctl.h>
#include <linux/usbdevice_fs.h>

#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <deque>
#include <fstream>
#include <mutex>
#include <sstream>

namespace speculum::test {
namespace {

using namespace speculum::warpboard;
using namespace std::chrono_literals;

// Device, configuration, interface (class 0xff, one endpoint) and bulk OUT endpoint 0x01 of
// the reference board (1d50:6099, strings 1-3, serial at index 3).
constexpr const char* kDescriptors = "12010002ff00004050"
                                     "1d9960000101020301"
                                     "0902190001010080320904000001ff000000"
                                     "07050102000200";

class EmulatedBoard {
public:
    EmulatedBoard() : EmulatedBoard(WarpBoardModelConfig{}) {}
    explicit EmulatedBoard(WarpBoardModelConfig config)
        : model(std::make_shared<WarpBoardModel>(config)) {
        testbed = umockdev_testbed_new();
        handler = umockdev_ioctl_base_new();
        g_signal_connect_after(handler, "handle-ioctl", G_CALLBACK(&EmulatedBoard::onIoctl), this);
        // The ioctl socket first, then the device, so libusb can open it once it sees it.
        GError* error = nullptr;
        attached = umockdev_testbed_attach_ioctl(testbed, "/dev/bus/usb/001/002", handler, &error);
        if (error) {
            attachError = error->message;
            g_error_free(error);
        }
        const std::string description = std::string("P: /devices/pci0000:00/0000:00:14.0/usb1/1-3\n"
                                                    "N: bus/usb/001/002\n"
                                                    "E: SUBSYSTEM=usb\n"
                                                    "E: DEVTYPE=usb_device\n"
                                                    "E: DRIVER=usb\n"
                                                    "E: BUSNUM=001\n"
                                                    "E: DEVNUM=002\n"
                                                    "E: DEVNAME=/dev/bus/usb/001/002\n"
                                                    "A: busnum=1\\n\n"
                                                    "A: devnum=2\\n\n"
                                                    "A: bConfigurationValue=1\\n\n"
                                                    "A: speed=480\\n\n"
                                                    "H: descriptors=") +
                                        kDescriptors + "\n";
        GError* addError = nullptr;
        added = umockdev_testbed_add_from_string(testbed, description.c_str(), &addError);
        if (addError) {
            attachError += addError->message;
            g_error_free(addError);
        }
    }
    ~EmulatedBoard() {
        g_clear_object(&handler);
        g_clear_object(&testbed);
        for (Pending& p : completed) {
            umockdev_ioctl_data_unref(p.urb);
        }
    }

    // From now, after `n` more bulk transfers, every URB fails with ENODEV (the kernel's answer
    // for an unplugged device).
    void unplugAfterBulk(int n) {
        std::lock_guard lock(mutex);
        unplugAfter = n;
    }

    std::shared_ptr<WarpBoardModel> model;
    UMockdevTestbed* testbed = nullptr;
    UMockdevIoctlBase* handler = nullptr;
    bool attached = false;
    bool added = false;
    std::string attachError;

private:
    struct Pending {
        UMockdevIoctlData* urb;
        int status;
        int actualLength;
        std::vector<std::uint8_t> in; // control IN data, after the SETUP packet
    };

    static gboolean onIoctl(UMockdevIoctlBase*, UMockdevIoctlClient* client, gpointer self) {
        return static_cast<EmulatedBoard*>(self)->handle(client);
    }

    gboolean handle(UMockdevIoctlClient* client) {
        std::lock_guard lock(mutex);
        const gulong request = umockdev_ioctl_client_get_request(client);
        UMockdevIoctlData* arg = umockdev_ioctl_client_get_arg(client);
        switch (request) {
        case USBDEVFS_GET_CAPABILITIES: {
            UMockdevIoctlData* d = umockdev_ioctl_data_resolve(arg, 0, sizeof(guint32), nullptr);
            *reinterpret_cast<guint32*>(d->data) =
                USBDEVFS_CAP_BULK_CONTINUATION | USBDEVFS_CAP_NO_PACKET_SIZE_LIM |
                USBDEVFS_CAP_REAP_AFTER_DISCONNECT | USBDEVFS_CAP_ZERO_PACKET;
            umockdev_ioctl_data_unref(d);
            umockdev_ioctl_client_complete(client, 0, 0);
            return TRUE;
        }
        case USBDEVFS_CLAIMINTERFACE:
        case USBDEVFS_RELEASEINTERFACE:
        case USBDEVFS_CLEAR_HALT:
        case USBDEVFS_RESETEP:
        case USBDEVFS_DISCONNECT_CLAIM:
            umockdev_ioctl_client_complete(client, gone ? -1 : 0, gone ? ENODEV : 0);
            return TRUE;
        case USBDEVFS_SUBMITURB:
            return submit(client, arg);
        case USBDEVFS_REAPURB:
        case USBDEVFS_REAPURBNDELAY: {
            if (completed.empty()) {
                umockdev_ioctl_client_complete(client, -1, gone ? ENODEV : EAGAIN);
                return TRUE;
            }
            Pending p = std::move(completed.front());
            completed.pop_front();
            auto* urb = reinterpret_cast<usbdevfs_urb*>(p.urb->data);
            urb->status = p.status;
            urb->actual_length = p.actualLength;
            if (!p.in.empty()) {
                std::memcpy(static_cast<std::uint8_t*>(urb->buffer) + 8, p.in.data(), p.in.size());
            }
            UMockdevIoctlData* out = umockdev_ioctl_data_resolve(arg, 0, sizeof(gpointer), nullptr);
            umockdev_ioctl_data_set_ptr(out, 0, p.urb);
            umockdev_ioctl_data_unref(out);
            umockdev_ioctl_data_unref(p.urb);
            umockdev_ioctl_client_complete(client, 0, 0);
            return TRUE;
        }
        case USBDEVFS_DISCARDURB:
            // Every URB completes at submit: there is never one in flight to discard.
            umockdev_ioctl_client_complete(client, -1, EINVAL);
            return TRUE;
        default:
            return FALSE;
        }
    }

    gboolean submit(UMockdevIoctlClient* client, UMockdevIoctlData* arg) {
        UMockdevIoctlData* urbData =
            umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_urb), nullptr);
        auto* urb = reinterpret_cast<usbdevfs_urb*>(urbData->data);
        UMockdevIoctlData* buffer =
            umockdev_ioctl_data_resolve(urbData, offsetof(usbdevfs_urb, buffer),
                                        static_cast<gsize>(urb->buffer_length), nullptr);
        if (gone) {
            umockdev_ioctl_data_unref(buffer);
            umockdev_ioctl_data_unref(urbData);
            umockdev_ioctl_client_complete(client, -1, ENODEV);
            return TRUE;
        }
        std::span<const std::uint8_t> bytes(buffer->data, static_cast<size_t>(urb->buffer_length));
        Pending p{urbData, 0, 0, {}};
        if (urb->type == USBDEVFS_URB_TYPE_CONTROL && bytes.size() >= 8) {
            const auto setup = bytes.first(8);
            const bool in = (setup[0] & 0x80) != 0;
            const size_t length = static_cast<size_t>(setup[6] | (setup[7] << 8));
            auto reply =
                model->control(setup, in ? std::span<const std::uint8_t>()
                                         : bytes.subspan(8, std::min(length, bytes.size() - 8)));
            if (reply.stall) {
                p.status = -EPIPE;
            } else if (in) {
                p.in = std::move(reply.data);
                p.actualLength = static_cast<int>(p.in.size());
            } else {
                p.actualLength = static_cast<int>(length);
            }
        } else if (urb->type == USBDEVFS_URB_TYPE_BULK && urb->endpoint == kBulkOutEndpoint) {
            if (unplugAfter == 0) {
                gone = true;
                umockdev_ioctl_data_unref(buffer);
                umockdev_ioctl_data_unref(urbData);
                umockdev_ioctl_client_complete(client, -1, ENODEV);
                return TRUE;
            }
            if (unplugAfter > 0) {
                --unplugAfter;
            }
            if (model->bulkOut(bytes)) {
                p.actualLength = urb->buffer_length;
            } else {
                p.status = -EPIPE;
            }
        } else {
            p.status = -EPIPE;
        }
        umockdev_ioctl_data_unref(buffer);
        completed.push_back(std::move(p));
        umockdev_ioctl_client_complete(client, 0, 0);
        return TRUE;
    }

    std::mutex mutex;
    std::deque<Pending> completed;
    int unplugAfter = -1;
    bool gone = false;
};

// umockdev_in_mock_environment() in 0.17 also wants UMOCKDEV_DIR, which only a testbed sets:
// what matters here is that the preload library is mapped into this process.
bool preloadActive() {
    std::ifstream maps("/proc/self/maps");
    std::string line;
    while (std::getline(maps, line)) {
        if (line.find("libumockdev-preload") != std::string::npos) {
            return true;
        }
    }
    return false;
}

class WarpBoardUsbTest : public ::testing::Test {
protected:
    void SetUp() override {
        if (!preloadActive()) {
            GTEST_SKIP() << "umockdev's preload library is not active: run this test through "
                            "umockdev-wrapper (ctest does) to emulate the USB board";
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
