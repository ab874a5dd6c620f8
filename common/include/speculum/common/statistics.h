#pragma once
// Order statistics of measured samples (timings, errors): one definition for the master's
// stats, the cost model and the benchmarks, so a "median" or "p95" means the same everywhere.

#include <vector>

namespace speculum {

// The middle value, the mean of the two middle ones for an even count; 0 for no samples (a
// table cell with nothing measured, which the callers label).
double median(std::vector<double> values);
// Quantile q in [0, 1], linearly interpolated between the two nearest ranks (q = 0.5 is the
// median); 0 for no samples.
double quantile(std::vector<double> values, double q);
// Percentile p in [0, 100] by nearest rank: a value that occurred, never an interpolation
// between two (a p95 frame time is a frame that happened); 0 for no samples.
double percentileNearestRank(std::vector<double> values, double p);

// The median with the quartiles (interpolated): the spread a reader needs to trust a ratio.
struct Quartiles {
    double median = 0.0, p25 = 0.0, p75 = 0.0;
};
Quartiles quartiles(const std::vector<double>& values);

} // namespace speculum
