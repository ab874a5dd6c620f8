#!/usr/bin/env bash
# Calibration accuracy versus time on the simulated rig (README "Calibration accuracy versus
# time"): Gray planes, phase steps, phase period, camera resolution and warp mesh swept one at a
# time; errors against the simulator's truth, capture + decode + fit time, the warp pass's time.
# Writes out/bench-calibration/calibration.{csv,md,png}. Builds first.
#
#   deploy/bench-calibration.sh [--quick] [--scale S] [--repeats R] [--capture-ms MS]
#                               [--rig FILE]... [--out DIR] [--csv FILE (plot only)]
set -euo pipefail

# llvmpipe's threads: the warp pass is timed in process CPU time, which counts them all.
export LP_NUM_THREADS="${LP_NUM_THREADS:-2}"
# shellcheck source=lib/bench.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/bench.sh"
bench_main "${BASH_SOURCE[0]}" calibration.py 0 speculum-bench-calibration -- "$@"
