#include "speculum/warpboard/usb_boards.h"

#include "speculum/warpboard/wire_format.h"

#include <libusb.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <optional>
#include <thread>

namespace speculum::warpboard {

namespace {

using Clock = std::chrono::steady_clock;

// Polling interval without hotplug: a board plugged in is seen within a tenth of a second,
// and listing devices that often costs nothing measurable.
constexpr std::chrono::milliseconds kPollInterval{100};
// Without hotplug, how often a node in a show checks that its board is still listed: the list
// is read from sysfs (a few hundred microseconds), too much for every frame at 60 Hz.
constexpr std::chrono::milliseconds kDeparturePoll{1000};

std::string hex4(std::uint16_t v) {
    char s[8];
    std::snprintf(s, sizeof(s), "%04x", v);
    return s;
}

// The libusb context, shared by UsbBoards and the transports it opened, so a transport never
// outlives the context its handle belongs to.
struct Context {
    libusb_context* ctx = nullptr;
    ~Context() {
        if (ctx) {
            libusb_exit(ctx);
        }
    }
};

struct Departure {
    std::uint8_t bus = 0;
    std::uint8_t address = 0;
    bool left = false;
};

class UsbTransport final : public BoardTransport {
public:
    UsbTransport(std::shared_ptr<Context> context, libusb_device_handle* handle,
                 std::shared_ptr<Departure> departure, std::string description,
                 UsbTimeouts timeouts)
        : mContext(std::move(context)), mHandle(handle), mDeparture(std::move(departure)),
          mDescription(std::move(description)), mTimeouts(timeouts) {}
    ~UsbTransport() override {
        (void)libusb_release_interface(mHandle, kInterface);
        libusb_close(mHandle);
    }

    Expected<std::vector<std::uint8_t>> controlIn(std::uint8_t request, std::uint16_t value,
                                                  std::size_t length) override {
        SPECULUM_CHECK(length <= 4096) << "UsbTransport::controlIn: " << length << " bytes";
        std::vector<std::uint8_t> buffer(length);
        const int r = libusb_control_transfer(mHandle, kRequestTypeIn, request, value, kInterface,
                                              buffer.data(), static_cast<std::uint16_t>(length),
                                              static_cast<unsigned>(mTimeouts.control.count()));
        if (r < 0) {
            return fail("control IN request 0x" + hex4(request), r);
        }
        buffer.resize(static_cast<std::size_t>(r));
        return buffer;
    }

    Status controlOut(std::uint8_t request, std::uint16_t value,
                      std::span<const std::uint8_t> data) override {
        std::vector<std::uint8_t> buffer(data.begin(), data.end());
        const int r =
            libusb_control_transfer(mHandle, kRequestTypeOut, request, value, kInterface,
                                    buffer.data(), static_cast<std::uint16_t>(buffer.size()),
                                    static_cast<unsigned>(mTimeouts.control.count()));
        if (r < 0) {
            return fail("control OUT request 0x" + hex4(request), r).error();
        }
        if (static_cast<std::size_t>(r) != buffer.size()) {
            return makeError("UsbTransport::controlOut: request 0x" + hex4(request) + " took " +
                             std::to_string(r) + " of " + std::to_string(buffer.size()) +
                             " bytes (short transfer)");
        }
        return {};
    }

    Status bulkOut(std::span<const std::uint8_t> data) override {
        int transferred = 0;
        const int r =
            libusb_bulk_transfer(mHandle, kBulkOutEndpoint, const_cast<unsigned char*>(data.data()),
                                 static_cast<int>(data.size()), &transferred,
                                 static_cast<unsigned>(mTimeouts.bulk.count()));
        if (r == LIBUSB_ERROR_PIPE) {
            // The board halted the endpoint (it refused the chunk): clear it so the next
            // upload can start, as the wire format's error recovery says.
            (void)libusb_clear_halt(mHandle, kBulkOutEndpoint);
        }
        if (r < 0) {
            return makeError("UsbTransport::bulkOut: " + std::to_string(data.size()) +
                             "-byte transfer failed after " + std::to_string(transferred) +
                             " bytes: " + noteError(r));
        }
        if (static_cast<std::size_t>(transferred) != data.size()) {
            return makeError("UsbTransport::bulkOut: short transfer, " +
                             std::to_string(transferred) + " of " + std::to_string(data.size()) +
                             " bytes");
        }
        return {};
    }

    bool disconnected() const override { return mGone || (mDeparture && mDeparture->left); }
    std::string describe() const override { return mDescription; }

private:
    std::string noteError(int r) {
        if (r == LIBUSB_ERROR_NO_DEVICE) {
            mGone = true;
        }
        return describeUsbError(r);
    }
    Expected<std::vector<std::uint8_t>> fail(const std::string& what, int r) {
        return makeError("UsbTransport: " + what + ": " + noteError(r));
    }

    std::shared_ptr<Context> mContext;
    libusb_device_handle* mHandle;
    std::shared_ptr<Departure> mDeparture;
    std::string mDescription;
    UsbTimeouts mTimeouts;
    bool mGone = false;
};

} // namespace

std::string describeUsbError(int e) {
    switch (e) {
    case LIBUSB_ERROR_ACCESS:
        return std::string("permission denied (install deploy/udev/70-speculum-warp-board.rules "
                           "as ") +
               kUdevRuleFile +
               ", run `udevadm control --reload && udevadm trigger`, and re-plug the board)";
    case LIBUSB_ERROR_NO_DEVICE:
        return "the board is gone (unplugged or powered off)";
    case LIBUSB_ERROR_BUSY:
        return "the board is busy (another process has claimed it)";
    case LIBUSB_ERROR_TIMEOUT:
        return "timed out";
    case LIBUSB_ERROR_PIPE:
        return "the board stalled the request (it refused it)";
    case LIBUSB_ERROR_OVERFLOW:
        return "the board sent more than was asked for";
    default:
        return std::string(libusb_error_name(e)) + " (" + libusb_strerror(e) + ")";
    }
}

std::string UsbBoardEntry::describe() const {
    return "bus " + std::to_string(bus) + " port " + (port.empty() ? "?" : port) + " (" +
           hex4(vendorId) + ":" + hex4(productId) + (serial.empty() ? "" : ", serial " + serial) +
           ")";
}

struct UsbBoards::Impl {
    std::shared_ptr<Context> context;
    Discovery discovery = Discovery::Poll;
    UsbTimeouts timeouts;
    // Hotplug arrivals since the last find(), referenced until handled.
    std::vector<libusb_device*> arrived;
    std::vector<std::shared_ptr<Departure>> opened;
    Clock::time_point lastPoll{};
    libusb_hotplug_callback_handle leftHandle = 0;
    bool leftRegistered = false;

    static int onArrival(libusb_context*, libusb_device* device, libusb_hotplug_event, void* user) {
        auto* self = static_cast<Impl*>(user);
        self->arrived.push_back(libusb_ref_device(device));
        return 0;
    }
    static int onLeft(libusb_context*, libusb_device* device, libusb_hotplug_event, void* user) {
        auto* self = static_cast<Impl*>(user);
        for (auto& d : self->opened) {
            if (d->bus == libusb_get_bus_number(device) &&
                d->address == libusb_get_device_address(device)) {
                d->left = true;
            }
        }
        return 0;
    }

    void handleEvents(std::chrono::milliseconds upTo) {
        timeval tv{};
        tv.tv_sec = static_cast<time_t>(upTo.count() / 1000);
        tv.tv_usec = static_cast<suseconds_t>((upTo.count() % 1000) * 1000);
        (void)libusb_handle_events_timeout_completed(context->ctx, &tv, nullptr);
    }

    // The entry for a device if it matches the ids; the serial is read where it can be.
    std::optional<UsbBoardEntry> entryFor(libusb_device* device, const WarpOutput& selector) {
        libusb_device_descriptor desc{};
        if (libusb_get_device_descriptor(device, &desc) != 0 ||
            desc.idVendor != selector.vendorId || desc.idProduct != selector.productId) {
            return std::nullopt;
        }
        UsbBoardEntry e;
        e.bus = libusb_get_bus_number(device);
        e.address = libusb_get_device_address(device);
        e.vendorId = desc.idVendor;
        e.productId = desc.idProduct;
        std::uint8_t ports[8];
        const int n = libusb_get_port_numbers(device, ports, sizeof(ports));
        if (n > 0) {
            e.port = std::to_string(e.bus) + "-";
            for (int i = 0; i < n; ++i) {
                e.port += (i ? "." : "") + std::to_string(ports[i]);
            }
        }
        if (!selector.port.empty() && e.port != selector.port) {
            return std::nullopt;
        }
        if (desc.iSerialNumber != 0) {
            libusb_device_handle* h = nullptr;
            const int r = libusb_open(device, &h);
            if (r == 0) {
                unsigned char text[128] = {};
                const int len = libusb_get_string_descriptor_ascii(h, desc.iSerialNumber, text,
                                                                   sizeof(text) - 1);
                if (len > 0) {
                    e.serial.assign(reinterpret_cast<const char*>(text),
                                    static_cast<std::size_t>(len));
                }
                libusb_close(h);
            } else {
                spdlog::debug("UsbBoards::find: cannot read the serial of {}: {}", e.describe(),
                              describeUsbError(r));
            }
        }
        if (!selector.serial.empty() && e.serial != selector.serial) {
            return std::nullopt;
        }
        return e;
    }
};

UsbBoards::UsbBoards() : mImpl(std::make_unique<Impl>()) {}

UsbBoards::~UsbBoards() {
    if (mImpl->leftRegistered) {
        libusb_hotplug_deregister_callback(mImpl->context->ctx, mImpl->leftHandle);
    }
    for (libusb_device* d : mImpl->arrived) {
        libusb_unref_device(d);
    }
}

Expected<std::unique_ptr<UsbBoards>> UsbBoards::create(Discovery discovery, UsbTimeouts timeouts) {
    std::unique_ptr<UsbBoards> boards(new UsbBoards());
    boards->mImpl->context = std::make_shared<Context>();
    const int r = libusb_init(&boards->mImpl->context->ctx);
    if (r != 0) {
        boards->mImpl->context->ctx = nullptr;
        return makeError("UsbBoards::create: libusb_init: " + describeUsbError(r));
    }
    const bool canHotplug = libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG) != 0;
    if (discovery == Discovery::Hotplug && !canHotplug) {
        return makeError("UsbBoards::create: this libusb has no hotplug support "
                         "(LIBUSB_CAP_HAS_HOTPLUG)");
    }
    boards->mImpl->discovery = discovery == Discovery::Auto
                                   ? (canHotplug ? Discovery::Hotplug : Discovery::Poll)
                                   : discovery;
    boards->mImpl->timeouts = timeouts;
    return boards;
}

bool UsbBoards::usesHotplug() const {
    return mImpl->discovery == Discovery::Hotplug;
}

Expected<std::vector<UsbBoardEntry>> UsbBoards::find(const WarpOutput& selector,
                                                     std::chrono::milliseconds wait) {
    Impl& d = *mImpl;
    const auto deadline = Clock::now() + wait;
    std::vector<UsbBoardEntry> found;
    auto consider = [&](libusb_device* device) {
        if (auto e = d.entryFor(device, selector)) {
            const bool seen = std::any_of(found.begin(), found.end(), [&](const UsbBoardEntry& f) {
                return f.bus == e->bus && f.address == e->address;
            });
            if (!seen) {
                found.push_back(*e);
            }
        }
    };
    if (d.discovery == Discovery::Hotplug) {
        libusb_hotplug_callback_handle handle = 0;
        // ENUMERATE: the callback also sees the boards already plugged in.
        const int r = libusb_hotplug_register_callback(
            d.context->ctx, LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED, LIBUSB_HOTPLUG_ENUMERATE,
            selector.vendorId, selector.productId, LIBUSB_HOTPLUG_MATCH_ANY, &Impl::onArrival, &d,
            &handle);
        if (r != 0) {
            return makeError("UsbBoards::find: libusb_hotplug_register_callback: " +
                             describeUsbError(r));
        }
        while (true) {
            std::vector<libusb_device*> batch;
            batch.swap(d.arrived);
            for (libusb_device* device : batch) {
                consider(device);
                libusb_unref_device(device);
            }
            if (!found.empty() || Clock::now() >= deadline) {
                break;
            }
            d.handleEvents(std::min<std::chrono::milliseconds>(
                kPollInterval,
                std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now())));
        }
        libusb_hotplug_deregister_callback(d.context->ctx, handle);
        return found;
    }
    while (true) {
        libusb_device** list = nullptr;
        const ssize_t n = libusb_get_device_list(d.context->ctx, &list);
        if (n < 0) {
            return makeError("UsbBoards::find: libusb_get_device_list: " +
                             describeUsbError(static_cast<int>(n)));
        }
        for (ssize_t i = 0; i < n; ++i) {
            consider(list[i]);
        }
        libusb_free_device_list(list, 1);
        if (!found.empty() || Clock::now() >= deadline) {
            return found;
        }
        std::this_thread::sleep_for(kPollInterval);
    }
}

Expected<std::unique_ptr<BoardTransport>> UsbBoards::open(const UsbBoardEntry& entry) {
    Impl& d = *mImpl;
    const std::string who = "UsbBoards::open (" + entry.describe() + ")";
    libusb_device** list = nullptr;
    const ssize_t n = libusb_get_device_list(d.context->ctx, &list);
    if (n < 0) {
        return makeError(who +
                         ": libusb_get_device_list: " + describeUsbError(static_cast<int>(n)));
    }
    libusb_device* device = nullptr;
    for (ssize_t i = 0; i < n; ++i) {
        if (libusb_get_bus_number(list[i]) == entry.bus &&
            libusb_get_device_address(list[i]) == entry.address) {
            device = list[i];
        }
    }
    libusb_device_handle* handle = nullptr;
    const int r = device ? libusb_open(device, &handle) : LIBUSB_ERROR_NO_DEVICE;
    libusb_free_device_list(list, 1);
    if (r != 0) {
        return makeError(who + ": " + describeUsbError(r));
    }
    if (const int c = libusb_claim_interface(handle, kInterface); c != 0) {
        libusb_close(handle);
        return makeError(who + ": claiming interface 0: " + describeUsbError(c));
    }
    auto departure = std::make_shared<Departure>();
    departure->bus = entry.bus;
    departure->address = entry.address;
    if (d.discovery == Discovery::Hotplug && !d.leftRegistered) {
        if (libusb_hotplug_register_callback(d.context->ctx, LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT, 0,
                                             LIBUSB_HOTPLUG_MATCH_ANY, LIBUSB_HOTPLUG_MATCH_ANY,
                                             LIBUSB_HOTPLUG_MATCH_ANY, &Impl::onLeft, &d,
                                             &d.leftHandle) == 0) {
            d.leftRegistered = true;
        }
    }
    d.opened.push_back(departure);
    return std::unique_ptr<BoardTransport>(std::make_unique<UsbTransport>(
        d.context, handle, std::move(departure), entry.describe(), d.timeouts));
}

Expected<std::unique_ptr<BoardTransport>> UsbBoards::openOne(const WarpOutput& selector,
                                                             std::chrono::milliseconds wait) {
    auto found = find(selector, wait);
    if (!found) {
        return found.error();
    }
    const std::string what = formatWarpOutput(selector);
    if (found->empty()) {
        return makeError("UsbBoards::openOne: no warp board matching " + what +
                         " is plugged in (or its serial could not be read: see `speculum-node "
                         "--board-info` and the udev rule in the README)");
    }
    if (found->size() > 1) {
        std::string list;
        for (const UsbBoardEntry& e : *found) {
            list += (list.empty() ? "" : "; ") + e.describe();
        }
        return makeError("UsbBoards::openOne: " + std::to_string(found->size()) + " boards match " +
                         what + ": " + list + "; name one with serial=... or port=...");
    }
    return open(found->front());
}

bool UsbBoards::departed() {
    Impl& d = *mImpl;
    if (d.discovery == Discovery::Hotplug) {
        d.handleEvents(std::chrono::milliseconds(0));
    } else if (Clock::now() - d.lastPoll >= kDeparturePoll) {
        // Without hotplug events: the opened boards must still be in the device list.
        d.lastPoll = Clock::now();
        libusb_device** list = nullptr;
        const ssize_t n = libusb_get_device_list(d.context->ctx, &list);
        if (n >= 0) {
            for (auto& board : d.opened) {
                bool present = false;
                for (ssize_t i = 0; i < n; ++i) {
                    present = present || (libusb_get_bus_number(list[i]) == board->bus &&
                                          libusb_get_device_address(list[i]) == board->address);
                }
                board->left = board->left || !present;
            }
            libusb_free_device_list(list, 1);
        }
    }
    return std::any_of(d.opened.begin(), d.opened.end(), [](const auto& b) { return b->left; });
}

} // namespace speculum::warpboard
