#pragma once
// A warp board emulated for libusb: umockdev's testbed provides the sysfs device (descriptors,
// bus 1, port 1-3, address 2) and answers the usbdevfs ioctls on /dev/bus/usb/001/002, where
// the handler hands each URB to the device model (warp_board_model.h). libusb runs unmodified.
// Only works in a process started with umockdev's preload library (umockdev-wrapper): see
// preloadActive(). Header-only: only the tests that link umockdev include it.

#include "warp_board_model.h"

#include <umockdev.h>

#include <linux/ioctl.h>
#include <linux/usbdevice_fs.h>

#include <cerrno>
#include <cstddef>
#include <cstring>
#include <deque>
#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace speculum::test {

// Device, configuration, interface (class 0xff, one endpoint) and bulk OUT endpoint 0x01 of
// the reference board (1d50:6099, strings 1-3, serial at index 3).
inline constexpr const char* kDescriptors = "12010002ff00004050"
                                            "1d9960000101020301"
                                            "0902190001010080320904000001ff000000"
                                            "07050102000200";

inline constexpr const char* kBoardSysfsPath = "/sys/devices/pci0000:00/0000:00:14.0/usb1/1-3";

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
        for (Pending& p : held) {
            umockdev_ioctl_data_unref(p.urb);
        }
    }

    // From now the board accepts bulk URBs but never completes them (a hung board).
    void hangBulk() {
        std::lock_guard lock(mutex);
        holdBulk = true;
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
        case USBDEVFS_DISCARDURB: {
            // libusb cancels a URB that timed out; only held ones are still in flight. A
            // discarded URB is reaped with -ENOENT, as the kernel does.
            const auto address = reinterpret_cast<gulong>(*reinterpret_cast<void**>(arg->data));
            for (auto it = held.begin(); it != held.end(); ++it) {
                if (it->urb->client_addr == address) {
                    it->status = -ENOENT;
                    it->actualLength = 0;
                    completed.push_back(std::move(*it));
                    held.erase(it);
                    umockdev_ioctl_client_complete(client, 0, 0);
                    return TRUE;
                }
            }
            umockdev_ioctl_client_complete(client, -1, EINVAL);
            return TRUE;
        }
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
        } else if (urb->type == USBDEVFS_URB_TYPE_BULK &&
                   urb->endpoint == warpboard::kBulkOutEndpoint) {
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
            if (holdBulk) {
                // Never answered: the host's timeout must end the transfer.
                p.actualLength = 0;
                umockdev_ioctl_data_unref(buffer);
                held.push_back(std::move(p));
                umockdev_ioctl_client_complete(client, 0, 0);
                return TRUE;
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
    std::deque<Pending> held;
    bool holdBulk = false;
    int unplugAfter = -1;
    bool gone = false;
};

// umockdev_in_mock_environment() in 0.17 also wants UMOCKDEV_DIR, which only a testbed sets:
// what matters here is that the preload library is mapped into this process.
inline bool preloadActive() {
    std::ifstream maps("/proc/self/maps");
    std::string line;
    while (std::getline(maps, line)) {
        if (line.find("libumockdev-preload") != std::string::npos) {
            return true;
        }
    }
    return false;
}

} // namespace speculum::test
