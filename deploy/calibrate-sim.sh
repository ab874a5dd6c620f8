#!/usr/bin/env bash
# End to end on the simulated rig: measures every projector of the paper's dome with structured
# light through the wall simulator, writes the warp tables and a calibrated wall config, the
# accuracy report against ground truth, and the eye's view of a test grid through the nominal
# and the calibrated warps next to the reference view, with error images; then the eye's view
# of the RENDERED SCENE on the simulated dome (speculum-eye-view: nominal and calibrated warps
# through the rig's true projectors, against a cube-map reference render from the eye) in
# DIR/scene/ (view-*.png, error-*.png, report.txt).
# --through-nodes: the patterns are shown by six speculum-node processes on localhost (the
# real-wall flow: speculum-calibrate listens like the master), the rig's simulated camera sees
# what each node reports it showed; same outputs.
#   deploy/calibrate-sim.sh [--scale S] [--rig FILE] [--out DIR] [--scene FILE] [--frame N]
#                           [--wall FILE] [--through-nodes] [--threads-per-node T] [--no-install]
# --wall: the wall to calibrate (default deploy/config/paper-dome.toml); a planar wall
# (deploy/config/paper-wall.toml) wants a planar rig, e.g. --rig deploy/config/sim-rig-planar.toml,
# and gets the planar eye view (a pinhole at the eye, README "Planar eye view").
# On the simulated rig speculum-calibrate also measures the projectors' photometry and writes a
# colour correction (blend, black lift, gamut matrix, transfer curves) beside each table;
# --rig deploy/config/sim-rig-photometric.toml gives projectors that differ in gamma, black,
# white and colour. The luminance across a seam: deploy/plot-seam-profile.py DIR/seam-profile.csv
# The output folder is portable (paths relative to calibrated-wall.toml, tables at the
# projectors' native size whatever --scale measured them); it ends by printing the command that
# runs the cluster on it: deploy/simulate.sh --wall DIR/calibrated-wall.toml [--scale S]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=SCRIPTDIR/lib/cluster.sh
. "$ROOT/deploy/lib/cluster.sh"
SCALE=4
RIG="$ROOT/deploy/config/sim-rig.toml"
WALL="$ROOT/deploy/config/paper-dome.toml"
OUT="$ROOT/out/calib"
INSTALL=1
SCENE=()
FRAME=0
THROUGH_NODES=0
THREADS=1 # llvmpipe threads per node: six nodes share this machine's cores
while [ $# -gt 0 ]; do
    case "$1" in
        --scale) SCALE="$2"; shift 2 ;;
        --rig) RIG="$(realpath "$2")"; shift 2 ;;
        --wall) WALL="$(realpath "$2")"; shift 2 ;;
        --out) OUT="$(realpath -m "$2")"; shift 2 ;;
        --scene) SCENE=(--scene "$(realpath "$2")"); shift 2 ;;
        --frame) FRAME="$2"; shift 2 ;;
        --through-nodes) THROUGH_NODES=1; shift ;;
        --threads-per-node) THREADS="$2"; shift 2 ;;
        --no-install) INSTALL=0; shift ;;
        -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 0 ;;
        *) echo "calibrate-sim.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
[ "$INSTALL" = 1 ] && bash "$ROOT/deploy/install-deps.sh"
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
if [ "$THROUGH_NODES" = 1 ]; then
    cmake --build "$BUILD" --target speculum-calibrate speculum-eye-view speculum-node \
        speculum-master
else
    cmake --build "$BUILD" --target speculum-calibrate speculum-eye-view
fi
CALIBRATE="$BUILD/calibration/app/speculum-calibrate"

if [ "$THROUGH_NODES" = 1 ]; then
    # As deploy/simulate.sh (deploy/lib/cluster.sh): the cluster secret, the nodes, cleanup.
    cluster_secret calibrate-sim.sh "$BUILD/master/speculum-master" "$WALL"
    mkdir -p "$OUT"
    cluster_traps "calibrate-sim.sh: interrupted, stopping the calibration"
    # The rig's camera mapping is built before it listens: allow for a large camera.
    if ! cluster_listen 1200 "$CALIBRATE" --wall "$WALL" --through-nodes --rig "$RIG" \
        --scale "$SCALE" --out "$OUT" --port 0 --port-file "$PORT_FILE"; then
        echo "calibrate-sim.sh: speculum-calibrate did not start listening (exit $RC)" >&2
        exit 1
    fi
    cluster_start_nodes "$BUILD" "$WALL" "$THREADS"
    cluster_wait "$LISTENER"
    if [ "$RC" != 0 ]; then
        echo "calibrate-sim.sh: speculum-calibrate --through-nodes failed (exit $RC)" >&2
        exit "$RC"
    fi
    echo "calibrate-sim.sh: patterns shown by $NODES speculum-node processes"
else
    "$CALIBRATE" --wall "$WALL" --rig "$RIG" --scale "$SCALE" --out "$OUT"
fi
echo "calibrate-sim.sh: tables, report.txt and view/error images in $OUT"
# Headless EGL on llvmpipe, like the nodes.
"$BUILD/calibration/eval/speculum-eye-view" --wall "$WALL" \
    --rig "$RIG" --scale "$SCALE" --calibrated "$OUT/calibrated-wall.toml" \
    --frame "$FRAME" "${SCENE[@]}" --out "$OUT/scene"
echo "calibrate-sim.sh: the rendered scene's eye view (reference, nominal, calibrated) in $OUT/scene"
echo "calibrate-sim.sh: run the cluster with the calibration:" \
    "deploy/simulate.sh --wall $OUT/calibrated-wall.toml --scale $SCALE"
