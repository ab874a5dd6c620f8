#!/usr/bin/env bash
# Accuracy versus time of the render settings: speculum-bench-accuracy renders the wall's tiles
# with each named setting (cube resolution, region granularity, region sample step, the quality
# presets) and compares the mirror pixels with the ray-traced reference (true reflections).
# Writes out/bench-accuracy/accuracy.csv, accuracy.md and accuracy.png (Pareto plots). Builds
# first.
#
#   deploy/bench-accuracy.sh [--quick] [--scale S] [--frames K] [--scene F] [--wall F]
#                            [--tiles T...] [--csv FILE] [--out DIR] [--no-install]
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
ARGS=()
INSTALL=1
for a in "$@"; do
    case "$a" in
        --no-install) INSTALL=0 ;;
        -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 0 ;;
        *) ARGS+=("$a") ;;
    esac
done
if [ "$INSTALL" = 1 ]; then
    bash "$ROOT/deploy/install-deps.sh"
fi
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD" --target speculum-bench-accuracy
# Debian's python3-matplotlib belongs to the system interpreter, not to a pyenv or venv one.
PY=python3
[ -x /usr/bin/python3 ] && PY=/usr/bin/python3
exec "$PY" "$ROOT/deploy/bench/accuracy.py" --build "$BUILD" "${ARGS[@]}"
