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

# shellcheck source=lib/bench.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/bench.sh"
bench_main "${BASH_SOURCE[0]}" accuracy.py 1 speculum-bench-accuracy -- "$@"
