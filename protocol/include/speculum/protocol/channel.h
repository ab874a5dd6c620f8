#pragma once
// Message channels: a framed, checked byte stream to one peer (wire.h does the framing). TCP for
// the cluster, an in-process loopback pair (same bytes, same checks) for tests and for running
// master and node in one process.

#include "speculum/common/expected.h"
#include "speculum/protocol/auth.h"
#include "speculum/protocol/link_shaper.h"
#include "speculum/protocol/messages.h"

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace speculum::protocol {

struct FrameHeader;

class Channel {
public:
    // Who is at the other end during the handshake, i.e. which handshake types this end reads
    // before authentication: an accepted TCP connection's peer is a node, a dialled one's the
    // master; Any for the loopback pair, which plays both roles in one process.
    enum class HandshakePeer { Any, Node, Master };

    virtual ~Channel();

    // Thread-safe against other send() calls and one concurrent receive(). Fails on a closed
    // channel, a socket error (the channel is then closed) or a message over the wire limits.
    virtual Status send(const Message& message) = 0;
    // send() for a frame tryEncodeMessage (wire.h) already made, unsealed: a message that goes
    // to several peers (a relayed cube face) is encoded once, and each channel seals a copy of
    // the header and sends the payload from the caller's buffer.
    virtual Status sendEncoded(std::span<const std::uint8_t> frame) = 0;
    // Blocks for the next message. Errors: the peer went away ("closed by peer"), close() was
    // called ("closed locally"), or a bad frame arrived, which closes the channel because the
    // stream can no longer be trusted; the message says which check failed.
    virtual Expected<Message> receive() = 0;
    // As receive(), but gives up (std::nullopt) when no frame has started to arrive within
    // `timeout`; a frame that has started is read to its end (its sender is mid-write).
    virtual Expected<std::optional<Message>> receiveWithin(std::chrono::milliseconds timeout) = 0;
    // Idempotent; unblocks a receive() or send() in another thread.
    virtual void close() = 0;

    // From now on every frame this end sends carries a tag (wire.h) under keys.send, and every
    // frame received must carry a valid one under keys.receive, checked before its payload is
    // decoded; a missing or wrong tag closes the channel ("frame MAC check failed"). Until then
    // receive() reads only the handshake's types, each within maxPreAuthPayloadBytes, and of
    // those only what this end's peer may send (an accepted TCP connection: HELLO and ERROR; a
    // dialled one: CHALLENGE, CONFIG and ERROR). Called once, between the handshake's messages:
    // the node right after it sent HELLO, the master right after it verified HELLO, before
    // CONFIG. One exception after it: an untagged ERROR is still read until the first tagged
    // frame has arrived, so a master that refuses a HELLO (wrong secret: it cannot tag) is
    // heard; it can only end the join, which anyone on the path could do anyway.
    void enableSessionAuth(const SessionKeys& keys);
    bool sessionAuthEnabled() const;

    // Fault injection (--fault corrupt@F): the next frame this end sends goes out with one
    // payload byte flipped after its CRC and tag were computed, as a bad cable or a meddling hop
    // would leave it, so the receiver's own checks must catch it.
    void corruptNextFrame() { mCorruptNext.store(true); }

    // How long a send waits for a peer that takes no more bytes (frozen, or hostile and not
    // reading): past it the send fails, naming the stall, and closes the channel. A send also
    // fails when its frame is not all taken within this plus the frame's bytes at
    // kSendFloorBytesPerSec (half the shaped rate where that is lower), so a peer that takes a
    // byte now and then holds the sender no longer. Without it a frozen node held the master's
    // main thread in a face relay until the node woke (TCP channels only: a loopback pair's
    // queue never blocks).
    static constexpr std::chrono::milliseconds kDefaultSendStallTimeout{10000};
    static constexpr double kSendFloorBytesPerSec = 1e6;
    void setSendStallTimeout(std::chrono::milliseconds timeout);
    std::chrono::milliseconds sendStallTimeout() const;

    // Shapes this end's sends from now on (link_shaper.h); the default shapes nothing.
    void setLinkShape(const LinkShape& shape) { mShaper.set(shape); }
    LinkShape linkShape() const { return mShaper.shape(); }

    virtual std::string peer() const = 0;
    // Bytes on the wire, frame headers included.
    virtual std::uint64_t bytesSent() const = 0;
    virtual std::uint64_t bytesReceived() const = 0;

protected:
    explicit Channel(HandshakePeer peer) : mHandshakePeer(peer) {}

    // Send path, called under the implementation's send lock so that sequence numbers follow the
    // order frames go out: with session auth on, flags the header and appends the tag.
    void sealFrame(std::vector<std::uint8_t>& frame);
    // The same for a header sent apart from its payload: flags `header` (kFrameHeaderBytes) and
    // returns the tag that follows the payload, none with session auth off. Also under the
    // send lock.
    std::optional<FrameTag> sealHeader(std::span<std::uint8_t> header,
                                       std::span<const std::uint8_t> payload);
    // Whether fault injection asked for this frame to be corrupted (corruptNextFrame); clears it.
    bool takeCorruptNext() { return mCorruptNext.exchange(false); }
    // Receive path, on a parsed header and before anything more is read or allocated: the
    // number of tag bytes that follow the payload, or why the frame is refused.
    Expected<std::size_t> admitFrame(const FrameHeader& header);
    // Checks the tag of an admitted frame (a no-op for an untagged one).
    Status verifyFrame(std::span<const std::uint8_t> headerBytes, const FrameHeader& header,
                       std::span<const std::uint8_t> payload, std::span<const std::uint8_t> tag);

    // Every implementation's send path: the latency once per message, then each chunk's credit.
    LinkShaper mShaper;

private:
    const HandshakePeer mHandshakePeer;
    mutable std::mutex mAuthMutex;
    bool mAuthEnabled = false;
    SessionKeys mKeys{};
    std::uint64_t mSendSequence = 0;
    std::uint64_t mReceiveSequence = 0;
    bool mReceivedTagged = false;
    std::atomic<bool> mCorruptNext{false};
    std::atomic<std::int64_t> mSendStallMs{kDefaultSendStallTimeout.count()};
};

// Two connected ends. Messages are really encoded and decoded, so sizes and limits behave as on
// TCP; closing one end makes the other's receive() report "closed by peer" once drained.
std::pair<std::unique_ptr<Channel>, std::unique_ptr<Channel>> makeLoopbackPair();

class TcpListener {
public:
    // Port 0 picks an ephemeral port; see port(). SO_REUSEADDR is set so a restarted master can
    // bind again while old connections sit in TIME_WAIT.
    static Expected<TcpListener> listen(const std::string& address, int port);

    TcpListener(TcpListener&& other) noexcept;
    TcpListener& operator=(TcpListener&& other) noexcept;
    ~TcpListener();

    int port() const;
    // Waits up to `timeout` for one connection. Not to be called concurrently with close().
    Expected<std::unique_ptr<Channel>> accept(std::chrono::milliseconds timeout);
    void close();

private:
    struct Impl;
    explicit TcpListener(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> mImpl;
};

// Retries every 100 ms until `timeout`, so nodes may be started before the master.
Expected<std::unique_ptr<Channel>> connectTcp(const std::string& host, int port,
                                              std::chrono::milliseconds timeout);

} // namespace speculum::protocol
