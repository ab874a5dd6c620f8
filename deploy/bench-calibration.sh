#!/usr/bin/env bash
# Calibration accuracy versus time on the simulated rig (README "Calibration accuracy versus
# time"): Gray planes, phase steps, phase period, camera resolution and warp mesh swept one at a
# time; errors against the simulator's truth, capture + decode + fit time, the warp pass's time.
# Writes out/bench-calibration/calibration.{csv,md,png}. Builds first.
#
#   deploy/bench-calibration.sh [--quick] [--scale S] [--repeats R] [--capture-ms MS]
#                               [--rig FILE]... [--out DIR] [--csv FILE (plot only)]
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
for a in "$@"; do
    case "$a" in
        -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exec python3 "$ROOT/deploy/bench/calibration.py" --help ;;
    esac
done
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD" --target speculum-bench-calibration
# Debian's python3-matplotlib belongs to the system interpreter, not to a pyenv or venv one.
PY=python3
[ -x /usr/bin/python3 ] && PY=/usr/bin/python3
# llvmpipe's threads: the warp pass is timed in process CPU time, which counts them all.
LP_NUM_THREADS="${LP_NUM_THREADS:-2}" exec "$PY" "$ROOT/deploy/bench/calibration.py" --build "$BUILD" "$@"
