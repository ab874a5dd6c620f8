#pragma once
// Finding and opening warp boards with libusb-1.0. Where libusb can report hotplug events
// (LIBUSB_CAP_HAS_HOTPLUG: Linux with udev or netlink) boards are found by a hotplug callback,
// which also sees a board plugged in while the node waits and one unplugged later; otherwise
// the device list is polled. Every transfer has a timeout.
//
// Owned by one thread (the node's main thread); the hotplug callbacks run inside its calls.

#include "speculum/common/expected.h"
#include "speculum/common/wall.h"
#include "speculum/warpboard/board_transport.h"

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace speculum::warpboard {

// Where a board was found.
struct UsbBoardEntry {
    std::uint8_t bus = 0;
    std::uint8_t address = 0;
    std::string port; // "1-4.2"
    std::uint16_t vendorId = 0;
    std::uint16_t productId = 0;
    std::string serial; // the device's serial string; empty if it has none or it was unreadable
    std::string describe() const;
};

enum class Discovery { Auto, Hotplug, Poll };

struct UsbTimeouts {
    std::chrono::milliseconds control{1000};
    // Per chunk: 64 KiB at full speed (12 Mbit/s) takes ~50 ms; 2 s is a board that hangs.
    std::chrono::milliseconds bulk{2000};
};

// The udev rule a user installs when opening a board is refused (EACCES).
inline constexpr const char* kUdevRuleFile = "/etc/udev/rules.d/70-speculum-warp-board.rules";

class UsbBoards {
public:
    // Errors name UsbBoards::create: libusb_init failed.
    static Expected<std::unique_ptr<UsbBoards>> create(Discovery discovery = Discovery::Auto,
                                                       UsbTimeouts timeouts = {});
    ~UsbBoards();
    UsbBoards(const UsbBoards&) = delete;
    UsbBoards& operator=(const UsbBoards&) = delete;

    // Whether hotplug callbacks are in use (else the device list is polled).
    bool usesHotplug() const;

    // Boards matching `selector` (vendor/product id; serial and port where given), waiting up
    // to `wait` for at least one to appear. An empty list is not an error. Errors name
    // UsbBoards::find: libusb failures other than "no device".
    Expected<std::vector<UsbBoardEntry>> find(const WarpOutput& selector,
                                              std::chrono::milliseconds wait);
    // Opens and claims interface 0. Errors name UsbBoards::open and say what to do: permission
    // denied (install the udev rule), busy (another process holds it), gone.
    Expected<std::unique_ptr<BoardTransport>> open(const UsbBoardEntry& entry);
    // find, then open exactly one: several matches without a serial or port is an error that
    // lists them; none is "no warp board matching ...".
    Expected<std::unique_ptr<BoardTransport>> openOne(const WarpOutput& selector,
                                                      std::chrono::milliseconds wait);

    // Handles pending USB events without blocking; returns true once a board this object
    // opened has been unplugged since (hotplug: at once; polling: the device list, read at most
    // once a second).
    bool departed();

private:
    UsbBoards();
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

// The message for a libusb error code, with what the user should do for the common ones.
std::string describeUsbError(int libusbError);

} // namespace speculum::warpboard
