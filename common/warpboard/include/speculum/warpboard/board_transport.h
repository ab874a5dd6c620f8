#pragma once
// How the protocol client reaches a board: vendor control requests on interface 0 and bulk OUT
// transfers on endpoint 1. UsbTransport (usb_boards.h) is the libusb one; tests plug the device
// model in directly. Not thread-safe: one owner at a time.

#include "speculum/common/expected.h"

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace speculum::warpboard {

class BoardTransport {
public:
    virtual ~BoardTransport() = default;
    // A vendor IN request of at most `length` bytes; returns what arrived (the caller checks
    // the size). Errors name the request and the USB reason.
    virtual Expected<std::vector<std::uint8_t>> controlIn(std::uint8_t request, std::uint16_t value,
                                                          std::size_t length) = 0;
    virtual Status controlOut(std::uint8_t request, std::uint16_t value,
                              std::span<const std::uint8_t> data) = 0;
    // All of `data` or an error (a short transfer is one).
    virtual Status bulkOut(std::span<const std::uint8_t> data) = 0;
    // After an error: the board is gone (unplugged, powered off), not merely refusing.
    virtual bool disconnected() const = 0;
    // For messages: "bus 1 port 1-4 (1d50:6099)".
    virtual std::string describe() const = 0;
};

} // namespace speculum::warpboard
