#!/usr/bin/env bash
# What uniformity costs in light: the photometric calibration's luminance target swept over its
# gradient bound (speculum-calibrate --luminance-gradient, the most the target may fall per
# metre of screen), on the shipped photometric dome rig and on held-out rigs drawn as
# deploy/check-heldout-rigs.sh draws them. Per rig and bound: the share of the reachable white
# the target keeps (the calibration's own figure, no ground truth), the corrected wall's mean
# level, seam steps and natural gradient against the simulator's truth, and the eye view
# (speculum-eye-view) nominal against calibrated, as shown and after one gain. Writes
# DIR/luminance.md, luminance.csv and luminance.png (rig files, logs and views beside them, never
# into the repo). Builds first.
#
#   deploy/bench-luminance.sh [--gradients "0 0.15 0.5 2 1000"] [--rigs shipped,1,3]
#                             [--wall dome|planar] [--scale S] [--jobs J] [--out DIR]
#                             [--no-install]
# --rigs: "shipped" (deploy/config/sim-rig-photometric.toml, or the planar one) and held-out rig
#   indices (1 = the strong pose error; the seeds of check-heldout-rigs.sh). --scale: the
#   calibration's pixel divisor (default 8: 1-4 min per calibration on a 2-core machine).
#   --jobs: calibrations run side by side (default 2). --out: default out/luminance.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/bench.sh
source "$ROOT/deploy/lib/bench.sh"
# shellcheck source=lib/heldout.sh
source "$ROOT/deploy/lib/heldout.sh"
GRADIENTS="0 0.15 0.5 2 1000"
RIGLIST="shipped,1,3"
WALL_KIND=dome
SCALE=8
JOBS=2
OUT="$ROOT/out/luminance"
INSTALL=1
while [ $# -gt 0 ]; do
    case "$1" in
        --gradients) GRADIENTS="$2"; shift 2 ;;
        --rigs) RIGLIST="$2"; shift 2 ;;
        --wall) WALL_KIND="$2"; shift 2 ;;
        --scale) SCALE="$2"; shift 2 ;;
        --jobs) JOBS="$2"; shift 2 ;;
        --out) OUT="$(realpath -m "$2")"; shift 2 ;;
        --no-install) INSTALL=0; shift ;;
        -h|--help) script_help "$0"; exit 0 ;;
        *) echo "bench-luminance.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done
require_counts bench-luminance.sh "--scale:$SCALE" "--jobs:$JOBS"
for g in $GRADIENTS; do
    if ! awk -v g="$g" 'BEGIN { exit !(g ~ /^[0-9]+(\.[0-9]+)?$/ && g + 0 <= 1000) }'; then
        echo "bench-luminance.sh: --gradients lists numbers in [0, 1000] per metre, not '$g'" >&2
        exit 2
    fi
done
case "$WALL_KIND" in
    dome) WALL="$ROOT/deploy/config/paper-dome.toml"
          SHIPPED="$ROOT/deploy/config/sim-rig-photometric.toml" ;;
    planar) WALL="$ROOT/deploy/config/paper-wall.toml"
            SHIPPED="$ROOT/deploy/config/sim-rig-planar-photometric.toml" ;;
    *) echo "bench-luminance.sh: --wall is dome or planar, not '$WALL_KIND'" >&2; exit 2 ;;
esac
IFS=, read -r -a rigs <<<"$RIGLIST"
for r in "${rigs[@]}"; do
    case "$r" in
        shipped) ;;
        '' | *[!0-9]* | 0)
            echo "bench-luminance.sh: --rigs lists 'shipped' and indices >= 1, not '$r'" >&2
            exit 2 ;;
    esac
done
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
build_targets "$ROOT" "$BUILD" "$INSTALL" speculum-calibrate speculum-eye-view
CALIBRATE="$BUILD/calibration/app/speculum-calibrate"
EYE_VIEW="$BUILD/calibration/eval/speculum-eye-view"
mkdir -p "$OUT"

rig_file() { # name -> the rig file (held-out ones written into OUT)
    if [ "$1" = shipped ]; then
        echo "$SHIPPED"
    else
        echo "$OUT/$WALL_KIND-ph-$1.toml"
    fi
}
# The held-out rig files, and one line per rig for the table's header.
rigs_text=""
for r in "${rigs[@]}"; do
    if [ "$r" = shipped ]; then
        rigs_text="$rigs_text- shipped: $(basename "$SHIPPED")"$'\n'
    else
        heldout_draw "$r"
        heldout_photometric_rig "$WALL_KIND" "$(rig_file "$r")"
        fov=$([ "$WALL_KIND" = dome ] && echo "$FOV" || echo "$PFOV")
        # shellcheck disable=SC2153 # ROT and the other draw variables: heldout_draw's eval
        rigs_text="$rigs_text- $r: held-out $WALL_KIND-ph-$r, seed $SEED, camera ${CAM}² ${fov}°, pose error ${ROT}° / ${TRANS} m, white ±$WHITE, vignetting $PVIG"$'\n'
    fi
done

# one RIG GRADIENT: calibrate at that bound, then the eye view; logs in OUT/RIG-gGRADIENT*.
one() {
    local r="$1" g="$2" name="$WALL_KIND-$1-g$2" t0=$SECONDS
    if ! "$CALIBRATE" --wall "$WALL" --rig "$(rig_file "$r")" --scale "$SCALE" \
        --luminance-gradient "$g" --out "$OUT/$name" >"$OUT/$name.log" 2>&1; then
        echo "bench-luminance.sh: $name: calibration failed ($OUT/$name.log): $(tail -1 "$OUT/$name.log")" >&2
        return 1
    fi
    if ! "$EYE_VIEW" --wall "$WALL" --rig "$(rig_file "$r")" --scale "$SCALE" \
        --calibrated "$OUT/$name/calibrated-wall.toml" --frame 150 --camera-size 256 \
        --out "$OUT/$name-eye" >"$OUT/$name-eye.log" 2>&1; then
        echo "bench-luminance.sh: $name: eye view failed ($OUT/$name-eye.log)" >&2
        return 1
    fi
    echo "bench-luminance.sh: $name: $((SECONDS - t0)) s" >&2
}

FAILED=0
pids=()
for r in "${rigs[@]}"; do
    for g in $GRADIENTS; do
        while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do
            wait -n || FAILED=1
        done
        one "$r" "$g" &
        pids+=($!)
    done
done
for p in "${pids[@]}"; do
    wait "$p" || FAILED=1
done

CSV="$OUT/luminance.csv"
echo "wall,rig,gradient_per_m,kept_percent,mean_level,seam_p99_percent,seam_max_percent,interior_p99_percent,black_percent,eye_single_nominal,eye_single_calibrated,eye_single_gain_nominal,eye_single_gain_calibrated,eye_all_nominal,eye_all_calibrated,eye_all_gain_nominal,eye_all_gain_calibrated" >"$CSV"
for r in "${rigs[@]}"; do
    for g in $GRADIENTS; do
        name="$WALL_KIND-$r-g$g"
        log="$OUT/$name.log" eye="$OUT/$name-eye/report.txt"
        [ -f "$eye" ] || continue
        kept=$(sed -n 's/^luminance target: .* keeps \([0-9.]*\) %.*/\1/p' "$log" | head -1)
        level=$(sed -n 's/^corrected: .* mean level \([0-9.]*\);.*/\1/p' "$log" | head -1)
        interior=$(sed -n 's/^corrected: .*away from borders p99 \([0-9.]*\) %.*/\1/p' "$log" |
            head -1)
        row="$WALL_KIND,$r,$g,$kept,$level,$(seam "$log" p99),$(seam "$log" max),$interior"
        row="$row,$(seam "$log" black)"
        for s in 1 5 2 3; do
            row="$row,$(eye_mean "$eye" $s 1),$(eye_mean "$eye" $s 2)"
        done
        echo "$row" >>"$CSV"
    done
done
RIGS_TEXT="$rigs_text" COMMAND="deploy/bench-luminance.sh --gradients \"$GRADIENTS\" --rigs $RIGLIST --wall $WALL_KIND --scale $SCALE" \
    python_for_plots "$ROOT/deploy/bench/luminance.py" "$CSV" "$OUT/luminance.md" "$OUT/luminance.png"
echo "bench-luminance.sh: wrote $OUT/luminance.md, $CSV, $OUT/luminance.png" >&2
exit "$FAILED"
