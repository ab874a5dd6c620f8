#!/usr/bin/env bash
# The test command: installs what the build needs (Debian 12 packages), builds everything with
# warnings as errors, and runs the whole CTest suite (CPU tests and *GLTest on llvmpipe).
#   deploy/test.sh [--no-install] [ctest args...]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
if [ "${1:-}" = "--no-install" ]; then
    shift
else
    bash "$ROOT/deploy/install-deps.sh"
fi
JOBS=$(nproc)
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build "$BUILD" -j "$JOBS"
cd "$BUILD"
ctest --output-on-failure -j "$JOBS" --timeout 600 "$@"
