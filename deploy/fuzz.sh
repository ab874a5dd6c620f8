#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan, one per decoder: tests/fuzz/) into a build
# tree of their own and runs each for a bounded time from its committed seed corpus. Fails on
# any crash, leak, sanitizer report or input that takes over 10 s; the input that did it is
# left in build-fuzz/artifacts/ (replay: build-fuzz/tests/fuzz/<target> <file>).
#   deploy/fuzz.sh [--seconds N] [--jobs J] [--make-seeds]
#     --seconds N    per target (default 30)
#     --jobs J       build jobs (default: the number of cores)
#     --make-seeds   rewrite the binary seeds of tests/fuzz/corpus (after a wire format change)
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD="${SPECULUM_FUZZ_BUILD_DIR:-$ROOT/build-fuzz}"
SECONDS_EACH=30
JOBS=$(nproc)
MAKE_SEEDS=0
while [ $# -gt 0 ]; do
    case "$1" in
    --seconds) SECONDS_EACH="$2"; shift 2 ;;
    --jobs) JOBS="$2"; shift 2 ;;
    --make-seeds) MAKE_SEEDS=1; shift ;;
    -h | --help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "fuzz.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
TARGETS="fuzz_wire fuzz_toml fuzz_pfm fuzz_obj fuzz_hdr fuzz_bundle fuzz_mpcdi"

# Only the libraries the targets link are built: no tests, benchmarks or GL programs.
CC=clang CXX=clang++ cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DSPECULUM_FUZZ=ON -DSPECULUM_WITH_SANITIZERS=ON -DSPECULUM_WITH_TESTS=OFF \
    -DSPECULUM_WITH_BENCHMARKS=OFF >/dev/null
cmake --build "$BUILD" -j "$JOBS" --target speculum-fuzz-targets speculum-fuzz-make-seeds

if [ "$MAKE_SEEDS" = 1 ]; then
    "$BUILD/tests/fuzz/speculum-fuzz-make-seeds" "$ROOT/tests/fuzz/corpus"
fi

ARTIFACTS="$BUILD/artifacts"
mkdir -p "$ARTIFACTS"
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
failed=""
for t in $TARGETS; do
    # New inputs go to a scratch folder; the committed corpus is only read.
    scratch=$(mktemp -d)
    echo "== $t: ${SECONDS_EACH} s"
    if ! "$BUILD/tests/fuzz/$t" -max_total_time="$SECONDS_EACH" -timeout=10 -rss_limit_mb=2048 \
        -print_final_stats=1 -artifact_prefix="$ARTIFACTS/$t-" "$scratch" \
        "$ROOT/tests/fuzz/corpus/$t" >"$ARTIFACTS/$t.log" 2>&1; then
        failed="$failed $t"
        tail -n 40 "$ARTIFACTS/$t.log"
    else
        grep -E "^stat::number_of_executed_units|^#[0-9]+.*DONE" "$ARTIFACTS/$t.log" | tail -n 2 || true
    fi
    rm -rf "$scratch"
done
if [ -n "$failed" ]; then
    echo "fuzz.sh: FAILED:$failed (inputs and logs in $ARTIFACTS)" >&2
    exit 1
fi
echo "fuzz.sh: all targets ran ${SECONDS_EACH} s without a finding"
