#include "speculum/protocol/channel.h"

#include "speculum/protocol/wire.h"

#include <asio.hpp>

#include <poll.h>
#include <sys/socket.h>
#include <sys/uio.h>

#include <cerrno>
#include <cstring>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

namespace speculum::protocol {

Channel::~Channel() = default;

namespace {

std::string preAuthAllowedText(bool fromNode, bool fromMaster) {
    std::string text;
    for (MessageType type :
         {MessageType::Challenge, MessageType::Hello, MessageType::Config, MessageType::Error}) {
        const bool fromEither = type == MessageType::Error;
        const bool allowed = fromEither || (type == MessageType::Hello ? fromNode : fromMaster);
        if (allowed) {
            text += (text.empty() ? "" : ", ") + std::string(messageTypeName(type)) + " (" +
                    std::to_string(maxPreAuthPayloadBytes(type)) + " bytes)";
        }
    }
    return text;
}

} // namespace

void Channel::enableSessionAuth(const SessionKeys& keys) {
    std::lock_guard lock(mAuthMutex);
    SPECULUM_CHECK(!mAuthEnabled) << "Channel::enableSessionAuth: already enabled";
    mKeys = keys;
    mAuthEnabled = true;
}

void Channel::setSendStallTimeout(std::chrono::milliseconds timeout) {
    SPECULUM_CHECK(timeout.count() > 0)
        << "Channel::setSendStallTimeout: " << timeout.count() << " ms";
    mSendStallMs.store(timeout.count());
}

std::chrono::milliseconds Channel::sendStallTimeout() const {
    return std::chrono::milliseconds(mSendStallMs.load());
}

bool Channel::sessionAuthEnabled() const {
    std::lock_guard lock(mAuthMutex);
    return mAuthEnabled;
}

void Channel::sealFrame(std::vector<std::uint8_t>& frame) {
    SPECULUM_CHECK(frame.size() >= kFrameHeaderBytes) << "Channel::sealFrame: no header";
    const std::span<std::uint8_t> bytes(frame);
    if (const auto tag =
            sealHeader(bytes.first(kFrameHeaderBytes), bytes.subspan(kFrameHeaderBytes))) {
        frame.insert(frame.end(), tag->begin(), tag->end());
    }
    // After the checksums: a flipped byte the receiver must catch.
    if (takeCorruptNext() && frame.size() > kFrameHeaderBytes) {
        frame[kFrameHeaderBytes + (frame.size() - kFrameHeaderBytes) / 2] ^= 0x5a;
    }
}

std::optional<FrameTag> Channel::sealHeader(std::span<std::uint8_t> header,
                                            std::span<const std::uint8_t> payload) {
    SPECULUM_CHECK(header.size() == kFrameHeaderBytes)
        << "Channel::sealHeader: a " << header.size() << "-byte header";
    Digest key{};
    std::uint64_t sequence = 0;
    {
        // Only the state is read under the lock: the HMAC of a large TILE takes milliseconds,
        // and the receiving thread must not wait for it. The caller's send lock keeps the
        // sequence numbers in wire order.
        std::lock_guard lock(mAuthMutex);
        if (!mAuthEnabled) {
            return std::nullopt;
        }
        key = mKeys.send;
        sequence = mSendSequence++;
    }
    // The flag is part of the tagged header, so stripping it (to pass the frame off as a
    // pre-auth one) cannot keep the tag valid.
    header[7] = static_cast<std::uint8_t>(header[7] | (kTaggedFrameFlag >> 8));
    return frameTag(key, sequence, header, payload);
}

Expected<std::size_t> Channel::admitFrame(const FrameHeader& header) {
    std::lock_guard lock(mAuthMutex);
    const char* type = messageTypeName(header.type);
    if (mAuthEnabled) {
        if (header.tagged) {
            return kFrameTagBytes;
        }
        if (header.type == MessageType::Error && !mReceivedTagged &&
            header.payloadLength <= maxPreAuthPayloadBytes(MessageType::Error)) {
            return std::size_t{0};
        }
        return makeError(std::string("Channel::receive: frame MAC check failed (forged, replayed "
                                     "or corrupted frame): untagged ") +
                         type + " frame after session authentication");
    }
    if (header.tagged) {
        return makeError(std::string("Channel::receive: tagged ") + type +
                         " frame before the session was authenticated");
    }
    const bool fromNode = mHandshakePeer != HandshakePeer::Master;
    const bool fromMaster = mHandshakePeer != HandshakePeer::Node;
    bool allowed = false;
    switch (header.type) {
    case MessageType::Error:
        allowed = true;
        break;
    case MessageType::Hello:
        allowed = fromNode;
        break;
    case MessageType::Challenge:
    case MessageType::Config:
        allowed = fromMaster;
        break;
    default:
        break;
    }
    if (!allowed || header.payloadLength > maxPreAuthPayloadBytes(header.type)) {
        return makeError(std::string("Channel::receive: ") + type + " frame of " +
                         std::to_string(header.payloadLength) +
                         " payload bytes before the session was authenticated; until then only " +
                         preAuthAllowedText(fromNode, fromMaster) + " are accepted");
    }
    return std::size_t{0};
}

Status Channel::verifyFrame(std::span<const std::uint8_t> headerBytes, const FrameHeader& header,
                            std::span<const std::uint8_t> payload,
                            std::span<const std::uint8_t> tag) {
    if (!header.tagged) {
        return {};
    }
    Digest key{};
    std::uint64_t sequence = 0;
    {
        // One receiver at a time (the Channel contract), so the sequence cannot move between
        // here and the increment below; the lock only guards against enableSessionAuth.
        std::lock_guard lock(mAuthMutex);
        SPECULUM_CHECK(mAuthEnabled && tag.size() == kFrameTagBytes)
            << "Channel::verifyFrame: frame was not admitted";
        key = mKeys.receive;
        sequence = mReceiveSequence;
    }
    FrameTag got{};
    std::copy(tag.begin(), tag.end(), got.begin());
    if (!frameTagEqual(got, frameTag(key, sequence, headerBytes, payload))) {
        return makeError(std::string("Channel::receive: frame MAC check failed (forged, replayed "
                                     "or corrupted frame): ") +
                         messageTypeName(header.type) + " frame number " +
                         std::to_string(sequence) + " from the peer");
    }
    std::lock_guard lock(mAuthMutex);
    ++mReceiveSequence;
    mReceivedTagged = true;
    return {};
}

namespace {

using asio::ip::tcp;
using Clock = std::chrono::steady_clock;

// ---- loopback ----

struct LoopbackShared {
    std::mutex mutex;
    std::condition_variable cv;
    std::deque<std::vector<std::uint8_t>> inbox[2];
    bool closed[2] = {false, false};
};

class LoopbackChannel final : public Channel {
public:
    LoopbackChannel(std::shared_ptr<LoopbackShared> shared, int side)
        : Channel(HandshakePeer::Any), mShared(std::move(shared)), mSide(side) {}
    ~LoopbackChannel() override { close(); }

    Status send(const Message& message) override {
        auto frame = tryEncodeMessage(message);
        if (!frame) {
            return makeError("LoopbackChannel::send to " + peer() + ": " + frame.error().message);
        }
        return sendOwned(std::move(frame).value());
    }

    Status sendEncoded(std::span<const std::uint8_t> encoded) override {
        SPECULUM_CHECK(encoded.size() >= kFrameHeaderBytes)
            << "LoopbackChannel::sendEncoded: " << encoded.size() << " bytes, no header";
        std::vector<std::uint8_t> frame;
        frame.reserve(encoded.size() + kFrameTagBytes);
        frame.assign(encoded.begin(), encoded.end());
        return sendOwned(std::move(frame));
    }

    Status sendOwned(std::vector<std::uint8_t> frame) {
        const std::size_t size = frame.size();
        if (mShaper.shape().active()) {
            mShaper.beforeMessage();
            for (std::size_t off = 0; off < size; off += LinkShaper::kChunkBytes) {
                mShaper.beforeChunk(std::min(LinkShaper::kChunkBytes, size - off));
            }
        }
        std::size_t sent = 0;
        {
            // Tagging under the send lock keeps sequence numbers in the inbox's order.
            std::lock_guard sendLock(mSendMutex);
            sealFrame(frame);
            sent = frame.size();
            std::lock_guard lock(mShared->mutex);
            if (mShared->closed[mSide]) {
                return makeError("LoopbackChannel::send to " + peer() + ": channel closed locally");
            }
            if (mShared->closed[1 - mSide]) {
                return makeError("LoopbackChannel::send to " + peer() + ": closed by peer");
            }
            mShared->inbox[1 - mSide].push_back(std::move(frame));
        }
        mShared->cv.notify_all();
        mBytesSent += sent;
        return {};
    }

    Expected<Message> receive() override {
        auto m = receiveUntil(std::nullopt);
        if (!m) {
            return m.error();
        }
        return std::move(**m);
    }

    Expected<std::optional<Message>> receiveWithin(std::chrono::milliseconds timeout) override {
        return receiveUntil(Clock::now() + timeout);
    }

    Expected<std::optional<Message>> receiveUntil(std::optional<Clock::time_point> deadline) {
        std::vector<std::uint8_t> frame;
        {
            std::unique_lock lock(mShared->mutex);
            auto& inbox = mShared->inbox[mSide];
            const auto ready = [&] {
                return mShared->closed[mSide] || !inbox.empty() || mShared->closed[1 - mSide];
            };
            if (!deadline) {
                mShared->cv.wait(lock, ready);
            } else if (!mShared->cv.wait_until(lock, *deadline, ready)) {
                return std::optional<Message>{};
            }
            if (mShared->closed[mSide]) {
                return makeError("LoopbackChannel::receive from " + peer() +
                                 ": channel closed locally");
            }
            if (inbox.empty()) {
                return makeError("LoopbackChannel::receive from " + peer() + ": closed by peer");
            }
            frame = std::move(inbox.front());
            inbox.pop_front();
        }
        mBytesReceived += frame.size();
        auto message = openFrame(frame);
        if (!message) {
            close();
            return makeError("LoopbackChannel::receive from " + peer() +
                             ": bad frame, closing: " + message.error().message);
        }
        return std::optional<Message>{std::move(message).value()};
    }

    void close() override {
        {
            std::lock_guard lock(mShared->mutex);
            mShared->closed[mSide] = true;
        }
        mShared->cv.notify_all();
    }

    std::string peer() const override { return mSide == 0 ? "loopback:b" : "loopback:a"; }
    std::uint64_t bytesSent() const override { return mBytesSent; }
    std::uint64_t bytesReceived() const override { return mBytesReceived; }

private:
    // The same checks, in the same order, as TcpChannel::receive, on a frame that is all there.
    Expected<Message> openFrame(std::span<const std::uint8_t> frame) {
        if (frame.size() < kFrameHeaderBytes) {
            return makeError("truncated frame of " + std::to_string(frame.size()) + " bytes");
        }
        const auto headerBytes = frame.first(kFrameHeaderBytes);
        auto header = parseHeader(headerBytes);
        if (!header) {
            return header.error();
        }
        auto tagBytes = admitFrame(*header);
        if (!tagBytes) {
            return tagBytes.error();
        }
        if (frame.size() != kFrameHeaderBytes + header->payloadLength + *tagBytes) {
            return makeError(std::string(messageTypeName(header->type)) + " frame of " +
                             std::to_string(frame.size()) + " bytes, its header says " +
                             std::to_string(kFrameHeaderBytes + header->payloadLength + *tagBytes));
        }
        const auto payload = frame.subspan(kFrameHeaderBytes, header->payloadLength);
        if (auto s = verifyFrame(headerBytes, *header, payload,
                                 frame.subspan(kFrameHeaderBytes + header->payloadLength));
            !s) {
            return s.error();
        }
        return decodeFrame(*header, payload);
    }

    std::shared_ptr<LoopbackShared> mShared;
    int mSide;
    std::mutex mSendMutex;
    std::atomic<std::uint64_t> mBytesSent{0};
    std::atomic<std::uint64_t> mBytesReceived{0};
};

// ---- TCP ----

std::string endpointText(const tcp::endpoint& endpoint) {
    const auto address = endpoint.address();
    const std::string host =
        address.is_v6() ? "[" + address.to_string() + "]" : address.to_string();
    return host + ":" + std::to_string(endpoint.port());
}

bool isPeerGone(const asio::error_code& ec) {
    return ec == asio::error::eof || ec == asio::error::connection_reset ||
           ec == asio::error::broken_pipe || ec == asio::error::connection_aborted;
}

// Sockets are used with blocking reads and writes; each channel owns its io_context so a
// channel's lifetime does not depend on the listener or connector that made it.
class TcpChannel final : public Channel {
public:
    TcpChannel(std::unique_ptr<asio::io_context> io, tcp::socket socket, HandshakePeer peer)
        : Channel(peer), mIo(std::move(io)), mSocket(std::move(socket)) {
        asio::error_code ec;
        const auto remote = mSocket.remote_endpoint(ec);
        mPeer = ec ? std::string("unknown peer") : endpointText(remote);
        mSocket.set_option(tcp::no_delay(true), ec);
    }
    ~TcpChannel() override {
        close();
        asio::error_code ec;
        mSocket.close(ec);
    }

    Status send(const Message& message) override {
        auto frame = tryEncodeMessage(message);
        if (!frame) {
            return makeError("TcpChannel::send to " + mPeer + ": " + frame.error().message);
        }
        return sendEncoded(*frame);
    }

    // The header is sealed in a copy and header, payload and tag go out in one gathered write,
    // so the payload is never copied here, whichever buffer it lives in.
    Status sendEncoded(std::span<const std::uint8_t> frame) override {
        SPECULUM_CHECK(frame.size() >= kFrameHeaderBytes)
            << "TcpChannel::sendEncoded: " << frame.size() << " bytes, no header";
        const bool shaped = mShaper.shape().active();
        if (shaped) {
            mShaper.beforeMessage();
        }
        std::lock_guard lock(mSendMutex);
        if (mClosed) {
            return makeError("TcpChannel::send to " + mPeer + ": channel closed locally");
        }
        std::array<std::uint8_t, kFrameHeaderBytes> head{};
        std::copy_n(frame.begin(), kFrameHeaderBytes, head.begin());
        std::span<const std::uint8_t> payload = frame.subspan(kFrameHeaderBytes);
        std::optional<FrameTag> sealed = sealHeader(head, payload);
        const std::span<std::uint8_t> tag =
            sealed ? std::span<std::uint8_t>(*sealed) : std::span<std::uint8_t>();
        std::vector<std::uint8_t> corrupted;
        if (takeCorruptNext()) {
            // After the checksums: a flipped byte the receiver must catch.
            if (payload.empty() && !tag.empty()) {
                tag[tag.size() / 2] ^= 0x5a;
            } else if (!payload.empty()) {
                corrupted.assign(payload.begin(), payload.end());
                corrupted[corrupted.size() / 2] ^= 0x5a;
                payload = corrupted;
            }
        }
        const std::size_t total = head.size() + payload.size() + tag.size();
        const LinkShape shape = mShaper.shape();
        double floorRate = kSendFloorBytesPerSec;
        if (shape.rateBitsPerSec > 0) {
            floorRate = std::min(floorRate, static_cast<double>(shape.rateBitsPerSec) / 16.0);
        }
        const auto stall = sendStallTimeout();
        const auto deadline =
            Clock::now() + stall +
            std::chrono::duration_cast<Clock::duration>(
                std::chrono::duration<double>(static_cast<double>(total) / floorRate));
        Status status;
        std::size_t written = 0;
        if (!shaped) {
            status = writeAll(
                {std::span<const std::uint8_t>(head), payload, std::span<const std::uint8_t>(tag)},
                stall, deadline, written);
        } else {
            // A shaped link is slow by design: one contiguous copy keeps the chunking simple.
            std::vector<std::uint8_t> whole(head.begin(), head.end());
            whole.insert(whole.end(), payload.begin(), payload.end());
            whole.insert(whole.end(), tag.begin(), tag.end());
            for (std::size_t off = 0; off < whole.size() && status;) {
                const std::size_t n = std::min(LinkShaper::kChunkBytes, whole.size() - off);
                mShaper.beforeChunk(n);
                std::size_t w = 0;
                status = writeAll({std::span<const std::uint8_t>(whole).subspan(off, n)}, stall,
                                  deadline, w);
                written += w;
                off += w;
            }
        }
        mBytesSent += written;
        if (!status) {
            const bool wasClosed = mClosed;
            close();
            if (wasClosed) {
                return makeError("TcpChannel::send to " + mPeer + ": channel closed locally");
            }
            return makeError("TcpChannel::send to " + mPeer + ": " + status.error().message + " (" +
                             std::to_string(written) + " of " + std::to_string(total) +
                             " bytes sent); closing");
        }
        return {};
    }

    Expected<Message> receive() override {
        std::array<std::uint8_t, kFrameHeaderBytes> head{};
        if (auto s = readExact(head.data(), head.size(), "frame header", true); !s) {
            return s.error();
        }
        auto header = parseHeader(head);
        if (!header) {
            return badFrame(header.error().message);
        }
        // Decided on the header as it arrives, not when receive() was entered: the master's
        // reader thread is already waiting here when the join thread enables authentication.
        auto tagBytes = admitFrame(*header);
        if (!tagBytes) {
            return badFrame(tagBytes.error().message);
        }
        // Safe to allocate: parseHeader bounded the length by the per-type limit, admitFrame by
        // the handshake's limits before authentication.
        std::vector<std::uint8_t> body(header->payloadLength + *tagBytes);
        if (auto s = readExact(body.data(), body.size(),
                               std::string(messageTypeName(header->type)) + " payload", false);
            !s) {
            return s.error();
        }
        const std::span<const std::uint8_t> payload(body.data(), header->payloadLength);
        if (auto s = verifyFrame(head, *header, payload,
                                 std::span<const std::uint8_t>(body).subspan(payload.size()));
            !s) {
            return badFrame(s.error().message);
        }
        auto message = decodeFrame(*header, payload);
        if (!message) {
            return badFrame(message.error().message);
        }
        return message;
    }

    Expected<std::optional<Message>> receiveWithin(std::chrono::milliseconds timeout) override {
        if (mClosed) {
            return makeError("TcpChannel::receive from " + mPeer + ": channel closed locally");
        }
        pollfd pfd{};
        pfd.fd = mSocket.native_handle();
        pfd.events = POLLIN;
        const int ready = ::poll(&pfd, 1, static_cast<int>(timeout.count()));
        if (ready == 0 || (ready < 0 && errno == EINTR)) {
            return std::optional<Message>{}; // the caller's deadline decides whether to go on
        }
        if (ready < 0) {
            return makeError("TcpChannel::receive from " + mPeer +
                             ": poll failed: " + std::strerror(errno));
        }
        // Readable, hung up or failed: receive() reports which.
        auto m = receive();
        if (!m) {
            return m.error();
        }
        return std::optional<Message>{std::move(m).value()};
    }

    void close() override {
        std::lock_guard lock(mCloseMutex);
        if (mClosed.exchange(true)) {
            return;
        }
        // shutdown, not close: the descriptor stays valid for a thread blocked in read or write,
        // which then returns instead of racing a reused descriptor number.
        asio::error_code ec;
        mSocket.shutdown(tcp::socket::shutdown_both, ec);
    }

    std::string peer() const override { return mPeer; }
    std::uint64_t bytesSent() const override { return mBytesSent; }
    std::uint64_t bytesReceived() const override { return mBytesReceived; }

private:
    // Every byte of `parts`, in order, never blocking in the kernel: sendmsg with MSG_DONTWAIT
    // (the descriptor stays blocking for the reader thread) and poll in between, so a peer that
    // takes nothing for `stall`, or not everything by `deadline`, ends the wait.
    Status writeAll(std::vector<std::span<const std::uint8_t>> parts,
                    std::chrono::milliseconds stall, Clock::time_point deadline,
                    std::size_t& written) {
        written = 0;
        std::size_t first = 0; // the first part with bytes left
        while (true) {
            while (first < parts.size() && parts[first].empty()) {
                ++first;
            }
            if (first == parts.size()) {
                return {};
            }
            std::array<iovec, 4> iov{};
            std::size_t count = 0;
            for (std::size_t i = first; i < parts.size() && count < iov.size(); ++i) {
                iov[count].iov_base = const_cast<std::uint8_t*>(parts[i].data());
                iov[count].iov_len = parts[i].size();
                ++count;
            }
            msghdr msg{};
            msg.msg_iov = iov.data();
            msg.msg_iovlen = count;
            const ssize_t n = ::sendmsg(mSocket.native_handle(), &msg, MSG_DONTWAIT | MSG_NOSIGNAL);
            if (n > 0) {
                written += static_cast<std::size_t>(n);
                auto left = static_cast<std::size_t>(n);
                for (std::size_t i = first; i < parts.size() && left > 0; ++i) {
                    const std::size_t take = std::min(left, parts[i].size());
                    parts[i] = parts[i].subspan(take);
                    left -= take;
                }
                continue;
            }
            if (n < 0 && errno == EINTR) {
                continue;
            }
            if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
                const int err = errno;
                if (err == EPIPE || err == ECONNRESET) {
                    return makeError(std::string("closed by peer (") + std::strerror(err) + ")");
                }
                return makeError(std::string("socket error: ") + std::strerror(err));
            }
            const auto now = Clock::now();
            const std::string notReading = "(not reading: frozen or hostile)";
            if (now >= deadline) {
                return makeError("the peer did not take the frame in time " + notReading);
            }
            const bool stallFirst = deadline - now > stall;
            const auto wait = stallFirst ? Clock::duration(stall) : deadline - now;
            pollfd pfd{};
            pfd.fd = mSocket.native_handle();
            pfd.events = POLLOUT;
            const int ms =
                static_cast<int>(std::chrono::ceil<std::chrono::milliseconds>(wait).count());
            const int ready = ::poll(&pfd, 1, ms);
            if (ready < 0 && errno != EINTR) {
                return makeError(std::string("poll failed: ") + std::strerror(errno));
            }
            if (ready == 0 && stallFirst) {
                return makeError("the peer took no bytes for " + std::to_string(stall.count()) +
                                 " ms " + notReading);
            }
            if (mClosed) {
                return makeError("channel closed locally");
            }
        }
    }

    Status readExact(std::uint8_t* data, std::size_t size, const std::string& what,
                     bool atFrameStart) {
        if (mClosed) {
            return makeError("TcpChannel::receive from " + mPeer + ": channel closed locally");
        }
        asio::error_code ec;
        const std::size_t got = asio::read(mSocket, asio::buffer(data, size), ec);
        mBytesReceived += got;
        if (!ec) {
            return {};
        }
        const bool wasClosed = mClosed;
        close();
        if (wasClosed) {
            return makeError("TcpChannel::receive from " + mPeer + ": channel closed locally");
        }
        std::string reason;
        if (isPeerGone(ec)) {
            reason = "closed by peer";
            if (got > 0 || !atFrameStart) {
                reason += " mid-frame, after " + std::to_string(got) + " of " +
                          std::to_string(size) + " bytes of the " + what;
            }
            if (ec != asio::error::eof) {
                reason += " (" + ec.message() + ")";
            }
        } else {
            reason = "socket error reading the " + what + ": " + ec.message();
        }
        return makeError("TcpChannel::receive from " + mPeer + ": " + reason);
    }

    Error badFrame(const std::string& reason) {
        close();
        return makeError("TcpChannel::receive from " + mPeer + ": bad frame, closing: " + reason);
    }

    std::unique_ptr<asio::io_context> mIo; // before mSocket: the socket must die first
    tcp::socket mSocket;
    std::string mPeer;
    std::mutex mSendMutex;
    std::mutex mCloseMutex;
    std::atomic<bool> mClosed{false};
    std::atomic<std::uint64_t> mBytesSent{0};
    std::atomic<std::uint64_t> mBytesReceived{0};
};

// Runs `io` until `done` or `deadline`; on timeout cancels through `cancel` and drains, so the
// handler (which references the caller's stack) has run before this returns.
template <typename Cancel>
bool runUntil(asio::io_context& io, const bool& done, Clock::time_point deadline, Cancel cancel) {
    io.restart();
    const auto remaining = deadline - Clock::now();
    if (remaining > Clock::duration::zero()) {
        io.run_for(remaining);
    }
    if (done) {
        return true;
    }
    cancel();
    io.restart();
    io.run();
    return false;
}

std::string msText(std::chrono::milliseconds ms) {
    return std::to_string(ms.count()) + " ms";
}

} // namespace

std::pair<std::unique_ptr<Channel>, std::unique_ptr<Channel>> makeLoopbackPair() {
    auto shared = std::make_shared<LoopbackShared>();
    return {std::make_unique<LoopbackChannel>(shared, 0),
            std::make_unique<LoopbackChannel>(shared, 1)};
}

struct TcpListener::Impl {
    asio::io_context io;
    tcp::acceptor acceptor{io};
    std::string address;
    int port = 0;
};

TcpListener::TcpListener(std::unique_ptr<Impl> impl) : mImpl(std::move(impl)) {}
TcpListener::TcpListener(TcpListener&& other) noexcept = default;
TcpListener& TcpListener::operator=(TcpListener&& other) noexcept = default;
TcpListener::~TcpListener() {
    if (mImpl) {
        close();
    }
}

Expected<TcpListener> TcpListener::listen(const std::string& address, int port) {
    const std::string where = address + ":" + std::to_string(port);
    if (port < 0 || port > 65535) {
        return makeError("TcpListener::listen: port " + std::to_string(port) +
                         " out of range 0..65535");
    }
    auto impl = std::make_unique<Impl>();
    asio::error_code ec;
    const auto ip = asio::ip::make_address(address, ec);
    if (ec) {
        return makeError("TcpListener::listen: '" + address +
                         "' is not an IP address: " + ec.message());
    }
    const tcp::endpoint endpoint(ip, static_cast<unsigned short>(port));
    auto fail = [&](const char* step) {
        return makeError("TcpListener::listen on " + where + ": " + step + ": " + ec.message());
    };
    if (impl->acceptor.open(endpoint.protocol(), ec); ec) {
        return fail("open");
    }
    if (impl->acceptor.set_option(tcp::acceptor::reuse_address(true), ec); ec) {
        return fail("SO_REUSEADDR");
    }
    if (impl->acceptor.bind(endpoint, ec); ec) {
        return fail("bind");
    }
    if (impl->acceptor.listen(asio::socket_base::max_listen_connections, ec); ec) {
        return fail("listen");
    }
    impl->address = address;
    impl->port = impl->acceptor.local_endpoint(ec).port();
    if (ec) {
        return fail("local_endpoint");
    }
    return TcpListener(std::move(impl));
}

int TcpListener::port() const {
    return mImpl ? mImpl->port : 0;
}

Expected<std::unique_ptr<Channel>> TcpListener::accept(std::chrono::milliseconds timeout) {
    if (!mImpl || !mImpl->acceptor.is_open()) {
        return makeError("TcpListener::accept: listener is closed");
    }
    const std::string where = mImpl->address + ":" + std::to_string(mImpl->port);
    auto channelIo = std::make_unique<asio::io_context>();
    tcp::socket socket(*channelIo);
    bool done = false;
    asio::error_code result;
    mImpl->acceptor.async_accept(socket, [&](const asio::error_code& ec) {
        done = true;
        result = ec;
    });
    const bool inTime = runUntil(mImpl->io, done, Clock::now() + timeout, [this] {
        asio::error_code ignored;
        mImpl->acceptor.cancel(ignored);
    });
    if (!inTime) {
        return makeError("TcpListener::accept on " + where + ": no connection within " +
                         msText(timeout));
    }
    if (result) {
        return makeError("TcpListener::accept on " + where + ": " + result.message());
    }
    return std::unique_ptr<Channel>(std::make_unique<TcpChannel>(
        std::move(channelIo), std::move(socket), Channel::HandshakePeer::Node));
}

void TcpListener::close() {
    if (!mImpl) {
        return;
    }
    asio::error_code ec;
    mImpl->acceptor.close(ec);
}

Expected<std::unique_ptr<Channel>> connectTcp(const std::string& host, int port,
                                              std::chrono::milliseconds timeout) {
    const std::string where = host + ":" + std::to_string(port);
    if (port <= 0 || port > 65535) {
        return makeError("connectTcp: port " + std::to_string(port) + " of " + where +
                         " out of range 1..65535");
    }
    const auto deadline = Clock::now() + timeout;
    const auto retryInterval = std::chrono::milliseconds(100);
    std::string lastError = "no attempt made";
    int attempts = 0;
    for (;;) {
        ++attempts;
        auto io = std::make_unique<asio::io_context>();
        tcp::resolver resolver(*io);
        asio::error_code ec;
        const auto endpoints = resolver.resolve(host, std::to_string(port), ec);
        if (ec) {
            lastError = "resolve: " + ec.message();
        } else {
            tcp::socket socket(*io);
            bool done = false;
            asio::error_code result;
            asio::async_connect(socket, endpoints,
                                [&](const asio::error_code& connectEc, const tcp::endpoint&) {
                                    done = true;
                                    result = connectEc;
                                });
            const bool inTime = runUntil(*io, done, deadline, [&socket] {
                asio::error_code ignored;
                socket.close(ignored);
            });
            if (inTime && !result) {
                return std::unique_ptr<Channel>(std::make_unique<TcpChannel>(
                    std::move(io), std::move(socket), Channel::HandshakePeer::Master));
            }
            lastError = inTime ? result.message() : "attempt timed out";
        }
        const auto now = Clock::now();
        if (now + retryInterval >= deadline) {
            break;
        }
        std::this_thread::sleep_for(retryInterval);
    }
    return makeError("connectTcp: could not connect to " + where + " within " + msText(timeout) +
                     " (" + std::to_string(attempts) + " attempts, last: " + lastError + ")");
}

} // namespace speculum::protocol
