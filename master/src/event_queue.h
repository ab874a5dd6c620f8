#pragma once
// What the reader threads hand the master's main thread: one event per message received or per
// connection lost, in arrival order. The only state the two kinds of thread share.

#include "speculum/common/expected.h"
#include "speculum/protocol/messages.h"

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>

namespace speculum::master {

using Clock = std::chrono::steady_clock;

inline double msBetween(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

struct Event {
    std::size_t connection;              // index of the connection in the cluster's list
    Expected<protocol::Message> message; // an error: the connection is gone (and why)
    Clock::time_point at;                // arrival, for the barrier's wait times
};

// Filled by the reader threads, drained by the main thread.
class EventQueue {
public:
    void push(Event e) {
        {
            std::lock_guard lock(mMutex);
            mEvents.push_back(std::move(e));
        }
        mCond.notify_one();
    }
    // The oldest event, or nullopt once `deadline` passed with none.
    std::optional<Event> popUntil(Clock::time_point deadline) {
        std::unique_lock lock(mMutex);
        if (!mCond.wait_until(lock, deadline, [&] { return !mEvents.empty(); })) {
            return std::nullopt;
        }
        Event e = std::move(mEvents.front());
        mEvents.pop_front();
        return e;
    }

private:
    std::mutex mMutex;
    std::condition_variable mCond;
    std::deque<Event> mEvents;
};

} // namespace speculum::master
