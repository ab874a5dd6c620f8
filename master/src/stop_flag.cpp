#include "stop_flag.h"

#include "speculum/master/calibration_session.h"
#include "speculum/master/master.h"

#include <atomic>

namespace speculum::master {

namespace {
// Atomic, lock-free: set from a signal handler, read by the main thread.
std::atomic<bool> gStopRequested{false};
} // namespace

void requestStop() {
    gStopRequested = true;
}

bool stopRequested() {
    return gStopRequested;
}

void clearStopRequest() {
    gStopRequested = false;
}

} // namespace speculum::master
