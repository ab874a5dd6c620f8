#pragma once
// Process CPU time (every thread of the node, llvmpipe's rasteriser threads included): what the
// renderer's pass times and the exchange's face work are measured in.
#include <cstdint>
#include <ctime>

namespace speculum::node {

inline std::uint64_t processCpuMicros() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u +
           static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

} // namespace speculum::node
