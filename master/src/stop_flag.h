#pragma once
// The stop request (requestStop(), from signal handlers) that every waiting loop of the master
// polls. stopRequested() and requestStop() are public (master.h, calibration_session.h).

namespace speculum::master {

// A new run or session starts without the previous one's request.
void clearStopRequest();
// Also declared in calibration_session.h, for speculum-calibrate.
bool stopRequested();

} // namespace speculum::master
