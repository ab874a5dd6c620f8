#!/usr/bin/env bash
# Benchmark of the environment-map strategies (Koike §5.2) on the real local cluster: every
# strategy, interleaved, across sweeps of e (scene), cube resolution, link rate, environment cost
# and node count; measured vs the master's cost model (paper and refined). Writes
# out/bench-strategies/strategies.md, strategies.csv and sweep-*.png. Builds first.
#
#   deploy/bench-strategies.sh [--quick] [--frames K] [--scale S] [--repeats R]
#                              [--sweeps e res link env nodes gen] [--out DIR] [--no-install]
#                              [--replot]   (tabulate and plot the runs already in --out)
set -euo pipefail

# shellcheck source=lib/bench.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/bench.sh"
bench_main "${BASH_SOURCE[0]}" strategies.py 1 speculum-master speculum-node -- "$@"
