#pragma once
// Byte-level helpers for wire-format tests: little-endian fields as the encoder writes them, and
// patching a field inside an encoded frame so that only the field is wrong (the CRC is fixed).
// Header-only: the test executables link speculum::protocol, the support library does not.

#include "speculum/protocol/auth.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/wire.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace speculum::test {

using Bytes = std::vector<std::uint8_t>;

// Recomputes the header's CRC over the payload after a patch.
inline void fixCrc(Bytes& frame) {
    const std::uint32_t crc =
        protocol::crc32(std::span(frame).subspan(protocol::kFrameHeaderBytes));
    for (int i = 0; i < 4; ++i) {
        frame[12 + i] = static_cast<std::uint8_t>(crc >> (8 * i));
    }
}

// A frame with a valid header and CRC around `payload`, whatever the payload holds: what a
// test sends where encodeMessage would refuse to write it.
// What the handshake does to a connected pair: both ends derive the session keys (here from a
// fixed secret and nonces) and turn on frame authentication, `master` in the master's role.
inline void authenticatePair(protocol::Channel& master, protocol::Channel& node, int nodeId = 0) {
    const std::string secret = "a-test-secret-of-32-bytes-length";
    const protocol::Nonce server{1, 2, 3};
    const protocol::Nonce client{4, 5, 6};
    master.enableSessionAuth(
        protocol::deriveSessionKeys(secret, server, client, nodeId, protocol::Role::Master));
    node.enableSessionAuth(
        protocol::deriveSessionKeys(secret, server, client, nodeId, protocol::Role::Node));
}

// Two TCP channels connected on 127.0.0.1 (the test fails if they are not): `server` as the
// master accepted it, `client` as a node dialled it.
struct TcpPair {
    std::unique_ptr<protocol::Channel> server;
    std::unique_ptr<protocol::Channel> client;
};

inline TcpPair connectTcpPair() {
    using namespace std::chrono_literals;
    auto listener = protocol::TcpListener::listen("127.0.0.1", 0);
    EXPECT_TRUE(listener) << listener.error().message;
    if (!listener) {
        return {};
    }
    auto client = protocol::connectTcp("127.0.0.1", listener->port(), 2s);
    EXPECT_TRUE(client) << client.error().message;
    auto server = listener->accept(2s);
    EXPECT_TRUE(server) << server.error().message;
    if (!client || !server) {
        return {};
    }
    return {std::move(server).value(), std::move(client).value()};
}

inline Bytes frameOf(protocol::MessageType type, const Bytes& payload) {
    protocol::FrameHeader h;
    h.type = type;
    h.payloadLength = static_cast<std::uint32_t>(payload.size());
    h.payloadCrc = protocol::crc32(payload);
    const auto head = protocol::encodeHeader(h);
    Bytes out(head.begin(), head.end());
    out.insert(out.end(), payload.begin(), payload.end());
    return out;
}

enum class Occurrence {
    First, // the first of possibly several
    Only,  // the test fails on several, so a patch can never hit the wrong field
};

// Replaces an occurrence of `from` in the payload by `to` and fixes the CRC; the test fails if
// there is none.
inline void patchPayload(Bytes& frame, const Bytes& from, const Bytes& to,
                         Occurrence which = Occurrence::First) {
    ASSERT_EQ(from.size(), to.size());
    auto first = std::search(frame.begin() + protocol::kFrameHeaderBytes, frame.end(), from.begin(),
                             from.end());
    ASSERT_NE(first, frame.end()) << "pattern not found in payload";
    if (which == Occurrence::Only) {
        ASSERT_EQ(std::search(first + 1, frame.end(), from.begin(), from.end()), frame.end())
            << "pattern found twice in payload";
    }
    std::copy(to.begin(), to.end(), first);
    fixCrc(frame);
}

inline Bytes le32(std::uint32_t v) {
    return {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8),
            static_cast<std::uint8_t>(v >> 16), static_cast<std::uint8_t>(v >> 24)};
}
inline Bytes le64(std::uint64_t v) {
    Bytes out;
    for (int i = 0; i < 8; ++i) {
        out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
    }
    return out;
}
inline Bytes doubleBytes(double d) {
    return le64(std::bit_cast<std::uint64_t>(d));
}

} // namespace speculum::test
