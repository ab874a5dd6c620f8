#!/usr/bin/env bash
# End to end on the simulated rig: measures every projector of the paper's dome with structured
# light through the wall simulator, writes the warp tables and a calibrated wall config, the
# accuracy report against ground truth, and the eye's view of a test grid through the nominal
# and the calibrated warps next to the reference view, with error images; then the eye's view
# of the RENDERED SCENE on the simulated dome (speculum-eye-view: nominal and calibrated warps
# through the rig's true projectors, against a cube-map reference render from the eye) in
# DIR/scene/ (view-*.png, error-*.png, report.txt).
#   deploy/calibrate-sim.sh [--scale S] [--rig FILE] [--out DIR] [--scene FILE] [--frame N]
#                           [--no-install]
# Then: deploy/simulate.sh --wall out/calib/calibrated-wall.toml --scale S
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
SCALE=4
RIG="$ROOT/deploy/config/sim-rig.toml"
OUT="$ROOT/out/calib"
INSTALL=1
SCENE=()
FRAME=0
while [ $# -gt 0 ]; do
    case "$1" in
        --scale) SCALE="$2"; shift 2 ;;
        --rig) RIG="$(realpath "$2")"; shift 2 ;;
        --out) OUT="$(realpath -m "$2")"; shift 2 ;;
        --scene) SCENE=(--scene "$(realpath "$2")"); shift 2 ;;
        --frame) FRAME="$2"; shift 2 ;;
        --no-install) INSTALL=0; shift ;;
        -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "calibrate-sim.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
[ "$INSTALL" = 1 ] && bash "$ROOT/deploy/install-deps.sh"
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD" --target speculum-calibrate speculum-eye-view
"$BUILD/calibration/speculum-calibrate" --wall "$ROOT/deploy/config/paper-dome.toml" \
    --rig "$RIG" --scale "$SCALE" --out "$OUT"
echo "calibrate-sim.sh: tables, report.txt and view/error images in $OUT"
# Headless EGL on llvmpipe, like the nodes.
"$BUILD/renderer-node/speculum-eye-view" --wall "$ROOT/deploy/config/paper-dome.toml" \
    --rig "$RIG" --scale "$SCALE" --calibrated "$OUT/calibrated-wall.toml" \
    --frame "$FRAME" "${SCENE[@]}" --out "$OUT/scene"
echo "calibrate-sim.sh: the rendered scene's eye view (reference, nominal, calibrated) in $OUT/scene"
