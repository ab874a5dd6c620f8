// Channels: the loopback pair and TCP on 127.0.0.1. Every blocking step is bounded, so a bug
// shows up as a failure, not a hung suite.

#include "speculum/protocol/channel.h"
#include "speculum/protocol/wire.h"
#include "wire_bytes.h"
#include "test_support.h"

#include <asio.hpp>
#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace speculum::protocol {
namespace {

using namespace std::chrono_literals;
using test::Bytes;

std::vector<Message> someMessages() {
    FrameMsg frame;
    frame.frameNumber = 3;
    frame.transforms.resize(2);
    frame.transforms[1].matrix.fill(2.0);
    return {ChallengeMsg{Nonce{1, 2, 3}, "cluster"}, frame, TileMsg{3, 4, 4, Bytes(64, 9)},
            SwapMsg{3}, ByeMsg{"done"}};
}

// A raw socket for sending bytes no Channel would send.
struct RawClient {
    asio::io_context io;
    asio::ip::tcp::socket socket{io};
    explicit RawClient(int port) {
        socket.connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
    }
    void write(const Bytes& bytes) { asio::write(socket, asio::buffer(bytes)); }
};

Expected<Message> receiveWithin(Channel& channel, std::chrono::milliseconds limit) {
    auto future = std::async(std::launch::async, [&channel] { return channel.receive(); });
    if (future.wait_for(limit) != std::future_status::ready) {
        channel.close(); // unblock so the future can be joined
        future.wait();
        return makeError("test: receive() did not return within the limit");
    }
    return future.get();
}

TEST(ChannelLoopback, ExchangesMessagesBothWaysWithExactByteCounts) {
    auto [a, b] = makeLoopbackPair();
    test::authenticatePair(*a, *b);
    std::uint64_t expected = 0;
    for (const auto& m : someMessages()) {
        ASSERT_TRUE(a->send(m));
        expected += encodeMessage(m).size() + kFrameTagBytes;
        auto got = b->receive();
        ASSERT_TRUE(got) << got.error().message;
        EXPECT_TRUE(*got == m);
        ASSERT_TRUE(b->send(m));
        auto back = a->receive();
        ASSERT_TRUE(back) << back.error().message;
        EXPECT_TRUE(*back == m);
    }
    EXPECT_EQ(a->bytesSent(), expected);
    EXPECT_EQ(b->bytesReceived(), expected);
    EXPECT_EQ(b->bytesSent(), expected);
    EXPECT_EQ(a->bytesReceived(), expected);
    EXPECT_EQ(a->peer(), "loopback:b");
}

TEST(ChannelLoopback, CloseIsSeenByBothEnds) {
    auto [a, b] = makeLoopbackPair();
    test::authenticatePair(*a, *b);
    ASSERT_TRUE(a->send(SwapMsg{1}));
    a->close();
    a->close(); // idempotent
    auto queued = b->receive();
    ASSERT_TRUE(queued) << "messages sent before close are still delivered";
    auto gone = b->receive();
    ASSERT_FALSE(gone);
    EXPECT_ERROR_HAS(gone.error().message, "closed by peer");
    auto local = a->receive();
    ASSERT_FALSE(local);
    EXPECT_ERROR_HAS(local.error().message, "closed locally");
    EXPECT_FALSE(a->send(SwapMsg{2}));
    EXPECT_ERROR_HAS(b->send(SwapMsg{2}).error().message, "closed by peer");
}

TEST(ChannelLoopback, CloseFromAnotherThreadUnblocksReceive) {
    auto [a, b] = makeLoopbackPair();
    auto future = std::async(std::launch::async, [&a] { return a->receive(); });
    std::this_thread::sleep_for(30ms);
    a->close();
    ASSERT_EQ(future.wait_for(2s), std::future_status::ready);
    auto result = future.get();
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "closed locally");
}

TEST(ChannelLoopback, SendRefusesMessagesOverTheLimits) {
    auto [a, b] = makeLoopbackPair();
    auto s = a->send(ByeMsg{std::string(kMaxStringChars + 1, 'x')});
    ASSERT_FALSE(s);
    EXPECT_ERROR_HAS(s.error().message, "BYE reason");
    EXPECT_EQ(a->bytesSent(), 0u);
}

TEST(ChannelTcp, ExchangesMessagesBothWaysWithExactByteCounts) {
    auto [server, client] = test::connectTcpPair();
    ASSERT_TRUE(server && client);
    EXPECT_NE(server->peer().find("127.0.0.1:"), std::string::npos) << server->peer();
    test::authenticatePair(*server, *client);
    std::uint64_t expected = 0;
    for (const auto& m : someMessages()) {
        expected += encodeMessage(m).size() + kFrameTagBytes;
        ASSERT_TRUE(client->send(m));
        auto got = receiveWithin(*server, 2000ms);
        ASSERT_TRUE(got) << got.error().message;
        EXPECT_TRUE(*got == m);
        ASSERT_TRUE(server->send(m));
        auto back = receiveWithin(*client, 2000ms);
        ASSERT_TRUE(back) << back.error().message;
        EXPECT_TRUE(*back == m);
    }
    EXPECT_EQ(client->bytesSent(), expected);
    EXPECT_EQ(server->bytesReceived(), expected);
    EXPECT_EQ(server->bytesSent(), expected);
    EXPECT_EQ(client->bytesReceived(), expected);
}

TEST(ChannelTcp, LargeTileAndConcurrentSenders) {
    auto [server, client] = test::connectTcpPair();
    ASSERT_TRUE(server && client);
    test::authenticatePair(*server, *client);
    TileMsg tile{1, 512, 512, Bytes(512 * 512 * 4)};
    for (std::size_t i = 0; i < tile.rgba.size(); ++i) {
        tile.rgba[i] = static_cast<std::uint8_t>(i * 31);
    }
    constexpr int kPerThread = 50;
    auto sender = [&client, &tile](std::uint64_t base) {
        for (int i = 0; i < kPerThread; ++i) {
            if (i % 10 == 0) {
                EXPECT_TRUE(client->send(tile));
            } else {
                EXPECT_TRUE(client->send(SwapMsg{base + static_cast<std::uint64_t>(i)}));
            }
        }
    };
    std::thread t1(sender, 0);
    std::thread t2(sender, 1000);
    int tiles = 0;
    for (int i = 0; i < 2 * kPerThread; ++i) {
        auto got = receiveWithin(*server, 5000ms);
        ASSERT_TRUE(got) << got.error().message;
        if (auto* t = std::get_if<TileMsg>(&*got)) {
            EXPECT_TRUE(*t == tile);
            ++tiles;
        }
    }
    t1.join();
    t2.join();
    EXPECT_EQ(tiles, 10);
    EXPECT_EQ(server->bytesReceived(), client->bytesSent());
}

// A peer that stops reading (a frozen node, or a hostile one) must not hold the sender: once
// the socket buffers are full, a send that makes no progress for the stall timeout fails with
// the reason, closes the channel, and the next send is refused at once.
TEST(ChannelTcp, SendToAPeerThatStopsReadingFailsAfterTheStallTimeout) {
    auto pair = test::connectTcpPair();
    ASSERT_TRUE(pair.server && pair.client);
    pair.client->setSendStallTimeout(300ms);
    const TileMsg tile{1, 512, 512, Bytes(512 * 512 * 4, 7)}; // 1 MiB a frame
    const auto start = std::chrono::steady_clock::now();
    Status failed;
    int sent = 0;
    // The buffers of both ends hold some MiB at most; the server never reads.
    for (; sent < 400 && failed; ++sent) {
        failed = pair.client->send(tile);
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    ASSERT_FALSE(failed) << "400 MiB went into a peer that reads nothing";
    EXPECT_ERROR_HAS(failed.error().message, "took no bytes for 300 ms");
    EXPECT_ERROR_HAS(failed.error().message, "not reading");
    EXPECT_LT(seconds, 10.0);
    auto again = pair.client->send(SwapMsg{1});
    ASSERT_FALSE(again);
    EXPECT_ERROR_HAS(again.error().message, "closed locally");
}

TEST(ChannelTcp, PeerDisconnectGivesClosedByPeer) {
    auto [server, client] = test::connectTcpPair();
    ASSERT_TRUE(server && client);
    test::authenticatePair(*server, *client);
    ASSERT_TRUE(client->send(SwapMsg{1}));
    client.reset();
    auto first = receiveWithin(*server, 2000ms);
    ASSERT_TRUE(first) << first.error().message;
    auto gone = receiveWithin(*server, 2000ms);
    ASSERT_FALSE(gone);
    EXPECT_ERROR_HAS(gone.error().message, "closed by peer");
    EXPECT_FALSE(server->send(SwapMsg{2})) << "receive closed the channel";
}

TEST(ChannelTcp, PeerDisconnectMidFrameGivesAnError) {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    ASSERT_TRUE(listener);
    for (std::size_t cut : {std::size_t{5}, std::size_t{16}, std::size_t{20}}) {
        auto raw = std::make_unique<RawClient>(listener->port());
        auto server = listener->accept(2s);
        ASSERT_TRUE(server) << server.error().message;
        const Bytes frame =
            encodeMessage(ErrorMsg{ErrorCode::BadMessage, "a reason long enough to cut"});
        raw->write(Bytes(frame.begin(), frame.begin() + static_cast<std::ptrdiff_t>(cut)));
        raw.reset();
        auto result = receiveWithin(**server, 2000ms);
        ASSERT_FALSE(result);
        EXPECT_ERROR_HAS(result.error().message, "closed by peer mid-frame");
        EXPECT_EQ((*server)->bytesReceived(), cut);
    }
}

// After a bad frame the server must close the socket: the raw client then reads EOF.
void expectClosedWithReason(const Bytes& garbage, const std::string& reason) {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    ASSERT_TRUE(listener);
    RawClient raw(listener->port());
    auto server = listener->accept(2s);
    ASSERT_TRUE(server) << server.error().message;
    raw.write(garbage);
    auto result = receiveWithin(**server, 2000ms);
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "bad frame");
    EXPECT_ERROR_HAS(result.error().message, reason);

    auto eof = std::async(std::launch::async, [&raw] {
        std::array<std::uint8_t, 16> buffer{};
        asio::error_code ec;
        raw.socket.read_some(asio::buffer(buffer), ec);
        return ec;
    });
    if (eof.wait_for(2s) != std::future_status::ready) {
        ADD_FAILURE() << "server did not close the socket after a bad frame";
        raw.socket.shutdown(asio::ip::tcp::socket::shutdown_both);
    }
    EXPECT_TRUE(eof.get()) << "expected EOF or reset on the raw client";
    EXPECT_FALSE((*server)->send(SwapMsg{1}));
}

TEST(ChannelTcp, GarbageBytesCloseTheChannelWithAReason) {
    std::mt19937 rng(99);
    Bytes garbage(64);
    for (auto& b : garbage) {
        b = static_cast<std::uint8_t>(rng());
    }
    garbage[0] = 'G';
    expectClosedWithReason(garbage, "bad magic");
}

TEST(ChannelTcp, HugeLengthIsRejectedWithoutReadingIt) {
    FrameHeader h;
    h.type = MessageType::Tile;
    h.payloadLength = 0xFFFFFFFFu;
    const auto head = encodeHeader(h);
    expectClosedWithReason(Bytes(head.begin(), head.end()), "exceeds");
}

TEST(ChannelTcp, BadChecksumAndVersionCloseTheChannel) {
    Bytes frame = encodeMessage(ErrorMsg{ErrorCode::BadMessage, "x"});
    frame.back() ^= 0x55;
    expectClosedWithReason(frame, "checksum mismatch");
    Bytes version = encodeMessage(ErrorMsg{ErrorCode::BadMessage, "x"});
    version[4] = 9;
    expectClosedWithReason(version, "version mismatch");
    const Bytes payload = {0xFF, 0xFF, 0xFF, 0x7F, 0, 0, 0, 0};
    expectClosedWithReason(test::frameOf(MessageType::Hello, payload), "FlatBuffers verifier");
}

TEST(ChannelTcp, CloseFromAnotherThreadUnblocksReceive) {
    auto [server, client] = test::connectTcpPair();
    ASSERT_TRUE(server && client);
    auto future = std::async(std::launch::async, [&server] { return server->receive(); });
    std::this_thread::sleep_for(50ms);
    const auto start = std::chrono::steady_clock::now();
    server->close();
    ASSERT_EQ(future.wait_for(2s), std::future_status::ready);
    EXPECT_LT(std::chrono::steady_clock::now() - start, 1s);
    auto result = future.get();
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "closed locally");
    server->close(); // idempotent
    EXPECT_ERROR_HAS(server->send(SwapMsg{1}).error().message, "closed locally");
    // The client sees the close as the peer going away.
    auto clientSide = receiveWithin(*client, 2000ms);
    ASSERT_FALSE(clientSide);
    EXPECT_ERROR_HAS(clientSide.error().message, "closed by peer");
}

int unusedPort() {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    EXPECT_TRUE(listener);
    return listener->port(); // closed (and so free again) when the listener goes
}

TEST(ChannelTcp, ConnectToNobodyFailsAfterItsTimeout) {
    const int port = unusedPort();
    const auto start = std::chrono::steady_clock::now();
    auto result = connectTcp("127.0.0.1", port, 350ms);
    const auto elapsed = std::chrono::steady_clock::now() - start;
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "127.0.0.1:" + std::to_string(port));
    EXPECT_ERROR_HAS(result.error().message, "350 ms");
    EXPECT_GE(elapsed, 250ms) << "it should keep retrying until the timeout";
    EXPECT_LT(elapsed, 1500ms);
}

TEST(ChannelTcp, ConnectRetriesUntilTheListenerAppears) {
    const int port = unusedPort();
    auto client =
        std::async(std::launch::async, [port] { return connectTcp("127.0.0.1", port, 3s); });
    std::this_thread::sleep_for(250ms);
    auto listener = TcpListener::listen("127.0.0.1", port);
    ASSERT_TRUE(listener) << listener.error().message;
    auto server = listener->accept(3s);
    ASSERT_TRUE(server) << server.error().message;
    auto channel = client.get();
    ASSERT_TRUE(channel) << channel.error().message;
    test::authenticatePair(**server, **channel);
    ASSERT_TRUE((*channel)->send(SwapMsg{5}));
    auto got = receiveWithin(**server, 2000ms);
    ASSERT_TRUE(got) << got.error().message;
    EXPECT_TRUE(*got == Message{SwapMsg{5}});
}

TEST(ChannelTcp, AcceptTimesOut) {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    ASSERT_TRUE(listener);
    const auto start = std::chrono::steady_clock::now();
    auto result = listener->accept(60ms);
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "no connection within 60 ms");
    EXPECT_LT(std::chrono::steady_clock::now() - start, 1s);
    // Still usable after a timeout.
    auto client = connectTcp("127.0.0.1", listener->port(), 1s);
    ASSERT_TRUE(client);
    EXPECT_TRUE(listener->accept(1s));
    listener->close();
    EXPECT_FALSE(listener->accept(10ms));
}

TEST(ChannelTcp, ListenerIsMovableAndReportsBadAddresses) {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    ASSERT_TRUE(listener);
    TcpListener moved = std::move(listener).value();
    EXPECT_GT(moved.port(), 0);
    auto bad = TcpListener::listen("not-an-ip", 0);
    ASSERT_FALSE(bad);
    EXPECT_ERROR_HAS(bad.error().message, "not-an-ip");
    auto busy = TcpListener::listen("127.0.0.1", moved.port());
    ASSERT_FALSE(busy);
    EXPECT_ERROR_HAS(busy.error().message, "bind");
}

} // namespace
} // namespace speculum::protocol
