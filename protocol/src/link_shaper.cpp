#include "speculum/protocol/link_shaper.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <thread>

namespace speculum::protocol {

Expected<std::uint64_t> parseLinkRate(const std::string& text) {
    const auto bad = [&](const std::string& why) {
        return makeError("parseLinkRate: '" + text + "' " + why +
                         " (expected bits/s: 0 = unlimited, or e.g. 50000000, 100M, 1G, 800k)");
    };
    if (text.empty()) {
        return bad("is empty");
    }
    double multiplier = 1.0;
    std::string number = text;
    switch (number.back()) {
    case 'k':
    case 'K':
        multiplier = 1e3;
        break;
    case 'M':
        multiplier = 1e6;
        break;
    case 'G':
        multiplier = 1e9;
        break;
    default:
        break;
    }
    if (multiplier != 1.0) {
        number.pop_back();
    }
    std::size_t used = 0;
    double value = 0.0;
    try {
        value = std::stod(number, &used);
    } catch (const std::exception&) {
        return bad("is not a number");
    }
    if (used != number.size() || !std::isfinite(value) || value < 0.0) {
        return bad("is not a non-negative number");
    }
    const double bits = value * multiplier;
    // 1 Tbit/s: beyond any link this simulates, and far inside uint64.
    if (bits > 1e12) {
        return bad("is above 1T");
    }
    if (bits > 0.0 && bits < 1000.0) {
        return bad("is below 1k (a link that slow would time every frame out)");
    }
    return static_cast<std::uint64_t>(std::llround(bits));
}

std::string linkRateText(std::uint64_t rate) {
    if (rate == 0) {
        return "unlimited";
    }
    std::ostringstream out;
    if (rate >= 1000000000) {
        out << static_cast<double>(rate) / 1e9 << " Gbit/s";
    } else if (rate >= 1000000) {
        out << static_cast<double>(rate) / 1e6 << " Mbit/s";
    } else {
        out << static_cast<double>(rate) / 1e3 << " kbit/s";
    }
    return out.str();
}

std::size_t TokenBucket::defaultBurstBytes(std::uint64_t rate) {
    // 10 ms of the rate: a chunk or two at 100 Mbit/s, small against a frame's faces.
    return std::max<std::size_t>(64u << 10, static_cast<std::size_t>(rate / 8 / 100));
}

TokenBucket::TokenBucket(std::uint64_t rateBitsPerSec, std::size_t burstBytes)
    : mRate(rateBitsPerSec),
      mBurst(burstBytes > 0 ? burstBytes : defaultBurstBytes(rateBitsPerSec)),
      mCredit(static_cast<double>(mBurst)), mLast(Clock::now()) {}

void TokenBucket::reset(std::uint64_t rateBitsPerSec, std::size_t burstBytes) {
    std::lock_guard lock(mMutex);
    mRate = rateBitsPerSec;
    mBurst = burstBytes > 0 ? burstBytes : defaultBurstBytes(rateBitsPerSec);
    mCredit = static_cast<double>(mBurst);
    mLast = Clock::now();
}

std::uint64_t TokenBucket::rate() const {
    std::lock_guard lock(mMutex);
    return mRate;
}

std::size_t TokenBucket::burstBytes() const {
    std::lock_guard lock(mMutex);
    return mBurst;
}

void TokenBucket::acquire(std::size_t bytes) {
    double owed = 0.0;
    double bytesPerSec = 0.0;
    {
        std::lock_guard lock(mMutex);
        if (mRate == 0) {
            return;
        }
        bytesPerSec = static_cast<double>(mRate) / 8.0;
        const auto now = Clock::now();
        const double elapsed = std::chrono::duration<double>(now - mLast).count();
        mLast = now;
        mCredit = std::min(static_cast<double>(mBurst), mCredit + elapsed * bytesPerSec);
        mCredit -= static_cast<double>(bytes);
        owed = -mCredit;
    }
    // Sleeping outside the lock: the credit already accounts for these bytes, so a concurrent
    // sender sees the debt and waits behind it.
    if (owed > 0.0) {
        std::this_thread::sleep_for(std::chrono::duration<double>(owed / bytesPerSec));
    }
}

void LinkShaper::set(const LinkShape& shape) {
    std::lock_guard lock(mMutex);
    mShape = shape;
    mBucket.reset(shape.rateBitsPerSec);
}

LinkShape LinkShaper::shape() const {
    std::lock_guard lock(mMutex);
    return mShape;
}

void LinkShaper::beforeMessage() const {
    const auto latency = shape().latency;
    if (latency.count() > 0) {
        std::this_thread::sleep_for(latency);
    }
}

void LinkShaper::beforeChunk(std::size_t bytes) {
    mBucket.acquire(bytes);
}

} // namespace speculum::protocol
