#pragma once
// Message channels: a framed, checked byte stream to one peer (wire.h does the framing). TCP for
// the cluster, an in-process loopback pair (same bytes, same checks) for tests and for running
// master and node in one process.

#include "speculum/common/expected.h"
#include "speculum/protocol/link_shaper.h"
#include "speculum/protocol/messages.h"

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>

namespace speculum::protocol {

class Channel {
public:
    virtual ~Channel();

    // Thread-safe against other send() calls and one concurrent receive(). Fails on a closed
    // channel, a socket error (the channel is then closed) or a message over the wire limits.
    virtual Status send(const Message& message) = 0;
    // Blocks for the next message. Errors: the peer went away ("closed by peer"), close() was
    // called ("closed locally"), or a bad frame arrived, which closes the channel because the
    // stream can no longer be trusted; the message says which check failed.
    virtual Expected<Message> receive() = 0;
    // As receive(), but gives up (std::nullopt) when no frame has started to arrive within
    // `timeout`; a frame that has started is read to its end (its sender is mid-write).
    virtual Expected<std::optional<Message>> receiveWithin(std::chrono::milliseconds timeout) = 0;
    // Idempotent; unblocks a receive() or send() in another thread.
    virtual void close() = 0;

    // Shapes this end's sends from now on (link_shaper.h); the default shapes nothing.
    void setLinkShape(const LinkShape& shape) { mShaper.set(shape); }
    LinkShape linkShape() const { return mShaper.shape(); }

    virtual std::string peer() const = 0;
    // Bytes on the wire, frame headers included.
    virtual std::uint64_t bytesSent() const = 0;
    virtual std::uint64_t bytesReceived() const = 0;

protected:
    // Every implementation's send path: the latency once per message, then each chunk's credit.
    LinkShaper mShaper;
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
