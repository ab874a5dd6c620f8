// Per-frame authentication of a channel (Channel::enableSessionAuth) and what a channel reads
// before it: forged, replayed, reordered and reflected frames are refused, and an
// unauthenticated peer cannot make a channel allocate more than a handshake message. Frames are
// captured as a real Channel writes them to a raw socket, then played to a real Channel over
// TCP, as an on-path attacker would.

#include "speculum/protocol/auth.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/wire.h"
#include "wire_bytes.h"
#include "test_support.h"

#include <asio.hpp>
#include <gtest/gtest.h>

#include <openssl/evp.h>

#include <unistd.h>

#include <chrono>
#include <fstream>
#include <future>
#include <iostream>
#include <string>
#include <vector>

namespace speculum::protocol {
namespace {

using namespace std::chrono_literals;
using test::Bytes;

const std::string kSecret = "channel-auth-test-secret-0123456789";
const Nonce kServerNonce{7, 7, 7};
const Nonce kClientNonce{9, 9, 9};

SessionKeys keysOf(Role role, const std::string& secret = kSecret) {
    return deriveSessionKeys(secret, kServerNonce, kClientNonce, 2, role);
}

// A raw socket for writing bytes no honest Channel would write.
struct RawClient {
    asio::io_context io;
    asio::ip::tcp::socket socket{io};
    explicit RawClient(int port) {
        socket.connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
    }
    void write(const Bytes& bytes) { asio::write(socket, asio::buffer(bytes)); }
    // True when the other end closed the connection within 2 s.
    bool seesEof() {
        auto eof = std::async(std::launch::async, [this] {
            std::array<std::uint8_t, 64> buffer{};
            asio::error_code ec;
            while (!ec) {
                socket.read_some(asio::buffer(buffer), ec);
            }
            return ec;
        });
        if (eof.wait_for(2s) != std::future_status::ready) {
            socket.shutdown(asio::ip::tcp::socket::shutdown_both);
            return false;
        }
        return static_cast<bool>(eof.get());
    }
};

// Each message as the bytes a Channel with `keys` puts on the wire, in order: the channel
// connects to a plain socket, which records what arrives. Messages from `encodedFrom` on go
// through sendEncoded, the rest through send.
std::vector<Bytes> capture(const SessionKeys& keys, const std::vector<Message>& messages,
                           std::size_t encodedFrom = SIZE_MAX) {
    asio::io_context io;
    asio::ip::tcp::acceptor acceptor(io, {asio::ip::make_address("127.0.0.1"), 0});
    auto client = connectTcp("127.0.0.1", acceptor.local_endpoint().port(), 2s);
    EXPECT_TRUE(client) << client.error().message;
    asio::ip::tcp::socket raw(io);
    acceptor.accept(raw);
    (*client)->enableSessionAuth(keys);
    std::vector<Bytes> frames;
    for (std::size_t i = 0; i < messages.size(); ++i) {
        const Message& m = messages[i];
        EXPECT_TRUE(i < encodedFrom ? (*client)->send(m)
                                    : (*client)->sendEncoded(encodeMessage(m)));
        Bytes frame(encodeMessage(m).size() + kFrameTagBytes);
        asio::read(raw, asio::buffer(frame));
        frames.push_back(std::move(frame));
    }
    return frames;
}

Expected<Message> receiveWithin(Channel& channel, std::chrono::milliseconds limit) {
    auto future = std::async(std::launch::async, [&channel] { return channel.receive(); });
    if (future.wait_for(limit) != std::future_status::ready) {
        channel.close();
        future.wait();
        return makeError("test: receive() did not return within the limit");
    }
    return future.get();
}

// The master's side of a connection from a raw client, authenticated as after a HELLO.
struct Victim {
    Expected<TcpListener> listener = TcpListener::listen("127.0.0.1", 0);
    std::unique_ptr<RawClient> raw;
    std::unique_ptr<Channel> channel;
    explicit Victim(bool authenticated) {
        EXPECT_TRUE(listener) << listener.error().message;
        raw = std::make_unique<RawClient>(listener->port());
        auto accepted = listener->accept(2s);
        EXPECT_TRUE(accepted) << accepted.error().message;
        channel = std::move(accepted).value();
        if (authenticated) {
            channel->enableSessionAuth(keysOf(Role::Master));
        }
    }
};

void expectMacFailure(const Expected<Message>& result) {
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "frame MAC check failed");
    EXPECT_ERROR_HAS(result.error().message, "forged, replayed or corrupted frame");
}

std::size_t residentBytes() {
    std::ifstream statm("/proc/self/statm");
    std::size_t size = 0;
    std::size_t resident = 0;
    statm >> size >> resident;
    return resident * static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
}

TEST(ChannelAuthTest, KeysAreDirectionalAndBoundToEverythingTheHandshakeExchanged) {
    const SessionKeys master = keysOf(Role::Master);
    const SessionKeys node = keysOf(Role::Node);
    EXPECT_EQ(master.send, node.receive);
    EXPECT_EQ(master.receive, node.send);
    EXPECT_NE(master.send, master.receive);
    EXPECT_NE(master.send,
              deriveSessionKeys(kSecret, kServerNonce, kClientNonce, 3, Role::Master).send);
    EXPECT_NE(master.send,
              deriveSessionKeys(kSecret, kClientNonce, kServerNonce, 2, Role::Master).send);
    EXPECT_NE(master.send, keysOf(Role::Master, kSecret + "x").send);
    const Bytes header(kFrameHeaderBytes, 1);
    const Bytes payload(100, 2);
    const FrameTag tag = frameTag(master.send, 0, header, payload);
    EXPECT_EQ(tag, frameTag(master.send, 0, header, payload));
    EXPECT_NE(tag, frameTag(master.send, 1, header, payload));
    EXPECT_NE(tag, frameTag(master.receive, 0, header, payload));
    // Known answer, by another OpenSSL interface: AES-256-GCM of nothing, with the header and
    // payload as additional data and the sequence (here 5) as the IV, gives the tag.
    Bytes all = header;
    all.insert(all.end(), payload.begin(), payload.end());
    std::array<unsigned char, 12> iv{5};
    FrameTag expected{};
    EVP_CIPHER_CTX* ctx = EVP_CIPHER_CTX_new();
    ASSERT_NE(ctx, nullptr);
    int n = 0;
    const bool ok =
        EVP_EncryptInit_ex(ctx, EVP_aes_256_gcm(), nullptr, nullptr, nullptr) == 1 &&
        EVP_CIPHER_CTX_ctrl(ctx, EVP_CTRL_GCM_SET_IVLEN, static_cast<int>(iv.size()), nullptr) ==
            1 &&
        EVP_EncryptInit_ex(ctx, nullptr, nullptr, master.send.data(), iv.data()) == 1 &&
        EVP_EncryptUpdate(ctx, nullptr, &n, all.data(), static_cast<int>(all.size())) == 1 &&
        EVP_EncryptFinal_ex(ctx, nullptr, &n) == 1 &&
        EVP_CIPHER_CTX_ctrl(ctx, EVP_CTRL_GCM_GET_TAG, static_cast<int>(expected.size()),
                            expected.data()) == 1;
    EVP_CIPHER_CTX_free(ctx);
    ASSERT_TRUE(ok);
    EXPECT_EQ(frameTag(master.send, 5, header, payload), expected);
    EXPECT_NE(tag, expected);
}

TEST(ChannelAuthTest, HonestTaggedFramesPassInOrder) {
    const std::vector<Message> messages = {SwapMsg{1}, ByeMsg{"done"}};
    const auto frames = capture(keysOf(Role::Node), messages);
    Victim v(true);
    for (const Bytes& f : frames) {
        v.raw->write(f);
    }
    for (const Message& m : messages) {
        auto got = receiveWithin(*v.channel, 2000ms);
        ASSERT_TRUE(got) << got.error().message;
        EXPECT_TRUE(*got == m);
    }
}

// The master relays a face to several nodes from one encoding: each channel seals its own
// header and tag (its keys, its sequence), puts on the wire what send() would, and leaves the
// shared frame as it was.
TEST(ChannelAuthTest, OneEncodingSentOnSeveralChannelsIsSealedByEach) {
    EnvFaceMsg face;
    face.frameNumber = 3;
    face.resolution = 16;
    face.texels.assign(16 * 16 * 8, 0); // RGBA16F
    for (std::size_t i = 0; i < face.texels.size(); ++i) {
        face.texels[i] = static_cast<std::uint8_t>(i * 7);
    }
    const Bytes encoded = encodeMessage(face);
    const Bytes pristine = encoded;
    // On the wire: after one send() (sequence 0), sendEncoded gives the bytes a second send()
    // gives, sequence 1 included.
    EXPECT_EQ(capture(keysOf(Role::Node), {SwapMsg{1}, face}, 1),
              capture(keysOf(Role::Node), {SwapMsg{1}, face}));
    // Received and checked on two TCP channels and a loopback pair, each with its own keys.
    for (int id : {2, 5}) {
        auto [server, client] = test::connectTcpPair();
        ASSERT_TRUE(server && client);
        test::authenticatePair(*client, *server, id);
        for (int k = 0; k < 2; ++k) {
            ASSERT_TRUE(client->sendEncoded(encoded));
            auto got = receiveWithin(*server, 2000ms);
            ASSERT_TRUE(got) << got.error().message;
            EXPECT_TRUE(*got == Message{face});
        }
    }
    auto [a, b] = makeLoopbackPair();
    test::authenticatePair(*a, *b);
    ASSERT_TRUE(a->sendEncoded(encoded));
    auto got = b->receive();
    ASSERT_TRUE(got) << got.error().message;
    EXPECT_TRUE(*got == Message{face});
    EXPECT_EQ(encoded, pristine);
}

TEST(ChannelAuthTest, ForgedFrameWithValidCrcIsRejected) {
    // No tag at all: a BYE as the old protocol sent it.
    {
        Victim v(true);
        v.raw->write(encodeMessage(ByeMsg{"forged"}));
        expectMacFailure(receiveWithin(*v.channel, 2000ms));
        EXPECT_TRUE(v.raw->seesEof()) << "the channel must close after a failed check";
    }
    // Flagged as tagged, with a tag made without the key.
    {
        Victim v(true);
        FrameHeader h;
        const Bytes untagged = encodeMessage(ByeMsg{"forged"});
        const Bytes payload(untagged.begin() + kFrameHeaderBytes, untagged.end());
        h.type = MessageType::Bye;
        h.payloadLength = static_cast<std::uint32_t>(payload.size());
        h.payloadCrc = crc32(payload);
        h.tagged = true;
        const auto head = encodeHeader(h);
        Bytes frame(head.begin(), head.end());
        frame.insert(frame.end(), payload.begin(), payload.end());
        frame.insert(frame.end(), kFrameTagBytes, 0xA5);
        v.raw->write(frame);
        expectMacFailure(receiveWithin(*v.channel, 2000ms));
    }
    // An honest frame with one payload byte changed and its CRC fixed: the tag catches it.
    {
        Victim v(true);
        Bytes frame = capture(keysOf(Role::Node), {ByeMsg{"honest"}}).front();
        frame[frame.size() - kFrameTagBytes - 3] ^= 0x01;
        const Bytes body(frame.begin(), frame.end() - static_cast<std::ptrdiff_t>(kFrameTagBytes));
        Bytes fixed = body;
        test::fixCrc(fixed);
        std::copy(fixed.begin(), fixed.begin() + kFrameHeaderBytes, frame.begin());
        v.raw->write(frame);
        expectMacFailure(receiveWithin(*v.channel, 2000ms));
    }
}

TEST(ChannelAuthTest, ReplayedFrameIsRejected) {
    const auto frames = capture(keysOf(Role::Node), {SwapMsg{41}});
    Victim v(true);
    v.raw->write(frames[0]);
    auto first = receiveWithin(*v.channel, 2000ms);
    ASSERT_TRUE(first) << first.error().message;
    v.raw->write(frames[0]); // the same bytes again
    expectMacFailure(receiveWithin(*v.channel, 2000ms));
    // On a new connection (new nonces, so new keys) the recorded frame fails as well.
    Victim other(false);
    other.channel->enableSessionAuth(
        deriveSessionKeys(kSecret, Nonce{1}, kClientNonce, 2, Role::Master));
    other.raw->write(frames[0]);
    expectMacFailure(receiveWithin(*other.channel, 2000ms));
}

TEST(ChannelAuthTest, ReorderedPairIsRejected) {
    const auto frames = capture(keysOf(Role::Node), {SwapMsg{1}, SwapMsg{2}});
    Victim v(true);
    v.raw->write(frames[1]);
    v.raw->write(frames[0]);
    expectMacFailure(receiveWithin(*v.channel, 2000ms));
}

TEST(ChannelAuthTest, DroppedFrameIsNoticedOnTheNext) {
    const auto frames = capture(keysOf(Role::Node), {SwapMsg{1}, SwapMsg{2}});
    Victim v(true);
    v.raw->write(frames[1]);
    expectMacFailure(receiveWithin(*v.channel, 2000ms));
}

TEST(ChannelAuthTest, FrameReflectedFromTheOtherDirectionIsRejected) {
    // What the master sent (its send key), played back to the master as if the node sent it.
    const auto frames = capture(keysOf(Role::Master), {SwapMsg{5}});
    Victim v(true);
    v.raw->write(frames[0]);
    expectMacFailure(receiveWithin(*v.channel, 2000ms));
}

TEST(ChannelAuthTest, WrongSecretFramesFailTheCheck) {
    const auto frames =
        capture(keysOf(Role::Node, "not-the-cluster-secret-at-all-0000"), {SceneRequestMsg{true}});
    Victim v(true);
    v.raw->write(frames[0]);
    expectMacFailure(receiveWithin(*v.channel, 2000ms));
}

TEST(ChannelAuthTest, UntaggedErrorIsHeardOnlyBeforeTheFirstTaggedFrame) {
    // The refusal of a master that could not tag (the node's HELLO had the wrong secret).
    {
        Victim v(true);
        v.raw->write(encodeMessage(ErrorMsg{ErrorCode::AuthFailed, "wrong secret"}));
        auto got = receiveWithin(*v.channel, 2000ms);
        ASSERT_TRUE(got) << got.error().message;
        EXPECT_TRUE(std::holds_alternative<ErrorMsg>(*got));
    }
    {
        Victim v(true);
        v.raw->write(capture(keysOf(Role::Node), {SwapMsg{1}}).front());
        ASSERT_TRUE(receiveWithin(*v.channel, 2000ms));
        v.raw->write(encodeMessage(ErrorMsg{ErrorCode::AuthFailed, "injected"}));
        expectMacFailure(receiveWithin(*v.channel, 2000ms));
    }
}

TEST(ChannelAuthTest, LoopbackPairTagsAndChecksAsTcpDoes) {
    auto [master, node] = makeLoopbackPair();
    // Before authentication a loopback end reads handshake types only.
    ASSERT_TRUE(master->send(SwapMsg{1}));
    auto refused = node->receive();
    ASSERT_FALSE(refused);
    EXPECT_ERROR_HAS(refused.error().message, "SWAP frame");
    EXPECT_ERROR_HAS(refused.error().message, "before the session was authenticated");

    auto [a, b] = makeLoopbackPair();
    a->enableSessionAuth(keysOf(Role::Master));
    b->enableSessionAuth(keysOf(Role::Node));
    ASSERT_TRUE(a->send(SwapMsg{7}));
    auto got = b->receive();
    ASSERT_TRUE(got) << got.error().message;
    EXPECT_TRUE(*got == Message{SwapMsg{7}});
    EXPECT_EQ(a->bytesSent(), encodeMessage(SwapMsg{7}).size() + kFrameTagBytes);

    auto [c, d] = makeLoopbackPair();
    c->enableSessionAuth(keysOf(Role::Master));
    d->enableSessionAuth(keysOf(Role::Master)); // the wrong direction's keys
    ASSERT_TRUE(c->send(SwapMsg{7}));
    expectMacFailure(d->receive());
}

TEST(ChannelAuthTest, HandshakeMessagesOfTheLargestValidSizeFitThePreAuthLimits) {
    const std::string longest(kMaxStringChars, 'v');
    HelloMsg hello;
    hello.caps = GlCaps{longest, longest, longest, 1, 1, true, true, true};
    EXPECT_LE(encodeMessage(hello).size() - kFrameHeaderBytes,
              maxPreAuthPayloadBytes(MessageType::Hello));
    EXPECT_LE(encodeMessage(ChallengeMsg{Nonce{}, longest}).size() - kFrameHeaderBytes,
              maxPreAuthPayloadBytes(MessageType::Challenge));
    EXPECT_LE(encodeMessage(ErrorMsg{ErrorCode::Unknown, longest}).size() - kFrameHeaderBytes,
              maxPreAuthPayloadBytes(MessageType::Error));
    for (MessageType t : {MessageType::Tile, MessageType::Frame, MessageType::Swap,
                          MessageType::Bye, MessageType::SceneChunk, MessageType::EnvFace}) {
        EXPECT_EQ(maxPreAuthPayloadBytes(t), 0u) << messageTypeName(t);
    }
}

TEST(ChannelAuthTest, PreHelloFramesOfOtherTypesAreRefusedOnTheHeader) {
    // A valid SWAP (CRC and all) before HELLO: refused by type, naming it and what is allowed.
    {
        Victim v(false);
        v.raw->write(encodeMessage(SwapMsg{1}));
        auto result = receiveWithin(*v.channel, 2000ms);
        ASSERT_FALSE(result);
        EXPECT_ERROR_HAS(result.error().message, "SWAP frame");
        EXPECT_ERROR_HAS(result.error().message, "HELLO (16384 bytes)");
        EXPECT_TRUE(v.raw->seesEof());
    }
    // A CONFIG is read only by a node, from the master it dialled; the master refuses one.
    {
        Victim v(false);
        FrameHeader h;
        h.type = MessageType::Config;
        h.payloadLength = 1u << 20;
        const auto head = encodeHeader(h);
        v.raw->write(Bytes(head.begin(), head.end()));
        auto result = receiveWithin(*v.channel, 2000ms);
        ASSERT_FALSE(result);
        EXPECT_ERROR_HAS(result.error().message, "CONFIG frame of 1048576 payload bytes");
    }
    // A HELLO header over its limit.
    {
        Victim v(false);
        FrameHeader h;
        h.type = MessageType::Hello;
        h.payloadLength = (16u << 10) + 1;
        const auto head = encodeHeader(h);
        v.raw->write(Bytes(head.begin(), head.end()));
        auto result = receiveWithin(*v.channel, 2000ms);
        ASSERT_FALSE(result);
        EXPECT_ERROR_HAS(result.error().message, "HELLO frame of 16385 payload bytes");
    }
}

TEST(ChannelAuthTest, GarbageBeforeHelloClosesTheChannel) {
    Victim v(false);
    Bytes garbage(200, 0x41);
    v.raw->write(garbage);
    auto result = receiveWithin(*v.channel, 2000ms);
    ASSERT_FALSE(result);
    EXPECT_ERROR_HAS(result.error().message, "bad magic");
    EXPECT_TRUE(v.raw->seesEof());
}

// 100 connections each send a 16-byte header that claims a 64 MiB TILE and keep the connection
// open, as an attacker without the secret would. Each accepted channel must refuse the header
// at once; resident memory, measured with all 100 still open, must not grow by more than
// 16 MiB (before the limits, each claimed payload was allocated: 6.4 GB).
TEST(ChannelAuthTest, HundredPreHelloTileHeadersCostNoMemory) {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    ASSERT_TRUE(listener) << listener.error().message;
    FrameHeader h;
    h.type = MessageType::Tile;
    h.payloadLength = 64u << 20;
    const auto head = encodeHeader(h);
    const Bytes header(head.begin(), head.end());

    constexpr int kConnections = 100;
    std::vector<std::unique_ptr<RawClient>> attackers;
    std::vector<std::unique_ptr<Channel>> channels;
    // Warm up allocator and thread machinery so the baseline is not its first use.
    {
        RawClient warm(listener->port());
        auto ch = listener->accept(2s);
        ASSERT_TRUE(ch);
        (void)receiveWithin(**ch, 100ms);
    }
    const std::size_t before = residentBytes();
    int refused = 0;
    for (int i = 0; i < kConnections; ++i) {
        attackers.push_back(std::make_unique<RawClient>(listener->port()));
        auto ch = listener->accept(2s);
        ASSERT_TRUE(ch) << ch.error().message;
        attackers.back()->write(header);
        auto result = receiveWithin(**ch, 2000ms);
        ASSERT_FALSE(result);
        if (result.error().message.find("TILE frame of 67108864 payload bytes before the session "
                                        "was authenticated") != std::string::npos) {
            ++refused;
        }
        channels.push_back(std::move(ch).value());
    }
    const std::size_t after = residentBytes();
    EXPECT_EQ(refused, kConnections);
    const double grownMiB = (static_cast<double>(after) - static_cast<double>(before)) / 1048576.0;
    std::cout << "RSS before " << before / 1048576.0 << " MiB, after " << kConnections
              << " pre-HELLO 64 MiB TILE headers " << after / 1048576.0 << " MiB (grew " << grownMiB
              << " MiB)\n";
    EXPECT_LT(grownMiB, 16.0);
}

} // namespace
} // namespace speculum::protocol
