#pragma once
// Link shaping for the cluster's channels: a token-bucket rate limit and a one-way latency on
// the send path, so one machine can stand in for the paper's 100BASE-T (or any other link) when
// the face exchange is measured. Both ends of a link shape their own sends, so both directions
// are shaped.
//
// The bucket holds `burstBytes` of credit (defaultBurstBytes: 10 ms of the rate, at least
// 64 KiB) and refills at the rate; a send takes credit for its bytes and, when the credit goes
// negative, sleeps until it is back to zero. Over any span longer than the burst the bytes
// sent are rate x time + burst at most, which holds a rate to well within 1 % over a few MB.
// The latency is applied per message before its first byte leaves, by the sending thread: a
// sender does not pipeline messages behind one another the way a real link's propagation
// delay would (good enough for a frame's handful of large faces; wrong for many tiny ones).

#include "speculum/common/expected.h"

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>

namespace speculum::protocol {

struct LinkShape {
    std::uint64_t rateBitsPerSec = 0; // 0 = unlimited
    std::chrono::microseconds latency{0};

    bool active() const { return rateBitsPerSec > 0 || latency.count() > 0; }
    friend bool operator==(const LinkShape&, const LinkShape&) = default;
};

// "0", "50000000", "100M", "1G", "2.5M", "800k" (decimal SI multiples of bits/s). Errors name
// parseLinkRate and the text.
Expected<std::uint64_t> parseLinkRate(const std::string& text);
// "unlimited", "100 Mbit/s", "1.5 Gbit/s": for logs.
std::string linkRateText(std::uint64_t rateBitsPerSec);

class TokenBucket {
public:
    static std::size_t defaultBurstBytes(std::uint64_t rateBitsPerSec);

    // rate 0: acquire() never waits. burstBytes 0: defaultBurstBytes(rate).
    explicit TokenBucket(std::uint64_t rateBitsPerSec = 0, std::size_t burstBytes = 0);

    // A new rate (and burst, 0: the default for it), with a full bucket. Thread-safe.
    void reset(std::uint64_t rateBitsPerSec, std::size_t burstBytes = 0);
    std::uint64_t rate() const;
    std::size_t burstBytes() const;
    // Blocks until `bytes` may leave at the rate (any size: a send larger than the burst waits
    // for its deficit). Thread-safe: concurrent senders share the link's rate.
    void acquire(std::size_t bytes);

private:
    using Clock = std::chrono::steady_clock;
    std::uint64_t mRate;
    std::size_t mBurst;
    mutable std::mutex mMutex;
    double mCredit; // bytes; negative: owed
    Clock::time_point mLast;
};

// What a channel's send path does with a LinkShape: chunks of at most kChunkBytes each take
// their credit before they are written, so a large message leaves at the rate instead of in
// one burst after a long sleep.
class LinkShaper {
public:
    static constexpr std::size_t kChunkBytes = 16u << 10;

    void set(const LinkShape& shape);
    LinkShape shape() const;
    // Before a message of `bytes` leaves: the latency. Not under the channel's send lock.
    void beforeMessage() const;
    // Before a chunk of `bytes` is written.
    void beforeChunk(std::size_t bytes);

private:
    mutable std::mutex mMutex;
    LinkShape mShape;
    TokenBucket mBucket;
};

} // namespace speculum::protocol
