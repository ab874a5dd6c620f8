#!/usr/bin/env bash
# The calibration's accuracy claims (README "Held-out rigs") checked on simulated rigs nobody
# tuned to: each held-out rig is a shipped rig file (deploy/config/sim-rig*.toml) with what a
# different real rig would change drawn afresh: the seed (none used elsewhere in the repo), the
# camera's size and field of view, the projectors' lens distortion and pose error, and on the
# photometric rigs the projectors' gamma, black, white, crosstalk and vignetting ranges, the
# camera's response and exposure. Rig 1 of each kind has the strong pose error (1 deg, 2 cm).
# Per dome rig: the photometric rig calibrated with the rig's camera (gamma, matrix, seam, black),
# the noise-free and the noisy rig with the camera pose estimated (warp RMS, pose against truth);
# per planar rig: the noise-free rig with the pose estimated from fiducials found exactly and
# 0.1 px off, and the planar photometric rig as the dome's; the eye view (speculum-eye-view) nominal against calibrated after each. Writes the
# rig files, logs and DIR/heldout.md (one table: rig, figure, value, target, met / not met) into
# the output folder, never into the repo. Builds first.
#
#   deploy/check-heldout-rigs.sh [--rigs N | --rigs I,J,...] [--scale S] [--out DIR]
#                                [--kinds dome,planar] [--no-install]
# --rigs: held-out rigs per wall kind, N = rigs 1..N (default 3: 10-13 min on a loaded 2-core
#   machine, 2-4 min per dome rig, 1-3 min per planar rig at --scale 8), or a list of rig indices
#   (e.g. 5,6: rigs nobody has looked at yet; the seeds are deploy/lib/heldout.sh's). --scale: the calibration's pixel divisor
#   (default 8). --out: default out/heldout (git-ignored).
# Exit status 0 whatever the figures (the table says which targets are not met); 1 when a run
# itself fails (its log is named).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/bench.sh
source "$ROOT/deploy/lib/bench.sh"
# shellcheck source=lib/heldout.sh
source "$ROOT/deploy/lib/heldout.sh"
RIGS=3
SCALE=8
OUT="$ROOT/out/heldout"
KINDS="dome,planar"
INSTALL=1
while [ $# -gt 0 ]; do
    case "$1" in
        --rigs) RIGS="$2"; shift 2 ;;
        --scale) SCALE="$2"; shift 2 ;;
        --out) OUT="$(realpath -m "$2")"; shift 2 ;;
        --kinds) KINDS="$2"; shift 2 ;;
        --no-install) INSTALL=0; shift ;;
        -h|--help) script_help "$0"; exit 0 ;;
        *) echo "check-heldout-rigs.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done
require_counts check-heldout-rigs.sh "--scale:$SCALE"
IFS=, read -r -a rig_indices <<<"$RIGS"
[ "${#rig_indices[@]}" -gt 0 ] || require_counts check-heldout-rigs.sh "--rigs:"
for r in "${rig_indices[@]}"; do
    require_counts check-heldout-rigs.sh "--rigs:$r"
done
if [ "${#rig_indices[@]}" -eq 1 ]; then
    mapfile -t rig_indices < <(seq 1 "$RIGS")
fi
IFS=, read -r -a kinds <<<"$KINDS"
for k in "${kinds[@]}"; do
    case "$k" in
        dome | planar) ;;
        *) echo "check-heldout-rigs.sh: --kinds lists 'dome' and/or 'planar', not '$k'" >&2; exit 2 ;;
    esac
done
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
build_targets "$ROOT" "$BUILD" "$INSTALL" speculum-calibrate speculum-eye-view
CALIBRATE="$BUILD/calibration/app/speculum-calibrate"
EYE_VIEW="$BUILD/calibration/eval/speculum-eye-view"
CONFIG="$ROOT/deploy/config"
DOME="$CONFIG/paper-dome.toml"
PLANAR="$CONFIG/paper-wall.toml"
mkdir -p "$OUT"
TABLE="$OUT/heldout.md"
ROWS="$OUT/rows.md"
: >"$ROWS"
RIGLIST="$OUT/rigs.md"
: >"$RIGLIST"


row() { # rig figure value target verdict
    printf '| %s | %s | %s | %s | %s |\n' "$1" "$2" "$3" "$4" "$5" >>"$ROWS"
}
verdict() { # value op bound -> "met" / "**not met**" (an empty value: the log lacks it)
    if [ -n "$1" ] && awk -v v="$1" -v b="$3" -v op="$2" \
        'BEGIN { exit !((op == "<=") ? v + 0 <= b + 0 : v + 0 < b + 0) }'; then
        echo met
    else
        echo "**not met**"
    fi
}
check() { # rig figure value op bound: a row with its target and verdict
    row "$1" "$2" "${3:-missing}" "$([ "$4" = "<=" ] && echo "≤" || echo "<") $5" \
        "$(verdict "$3" "$4" "$5")"
}

# run NAME LOG COMMAND...: runs a calibration or eye view, its output in LOG; a failure ends
# the check naming the log (a held-out rig that cannot be calibrated is a finding, not noise).
run() {
    local name="$1" log="$2"
    shift 2
    local t0=$SECONDS
    local rc=0
    "$@" >"$log" 2>&1 || rc=$?
    if [ "$rc" != 0 ]; then
        echo "check-heldout-rigs.sh: $name failed (exit $rc, $log): $(tail -1 "$log")" >&2
        row "$name" "run" "failed: $(tail -1 "$log" | tr '|' '/')" "runs" "**not met**"
        return 1
    fi
    echo "check-heldout-rigs.sh: $name: $((SECONDS - t0)) s" >&2
}

# Figures of a speculum-calibrate log: the worst projector's warp RMS and max against the truth.
warp_worst() { # LOG 1|2: the largest RMS (1) or max (2) over the report's projector rows
    awk -F'|' -v f="$2" '/^ +[0-9]+ \| +[0-9]+ \|/ { split($4, a, "/"); if (a[f] + 0 > m) m = a[f] + 0 }
        END { printf "%.3f", m }' "$1"
}
warp_rms() { warp_worst "$1" 1; }
warp_max() { warp_worst "$1" 2; }
pose_error() {
    sed -n 's/^camera pose estimated .*vs the rig.s camera \([0-9.]*\) mm, \([0-9.]*\) deg.*/\1 mm, \2°/p' \
        "$1"
}
gamma_error() { sed -n 's/^against the rig.s truth: gamma max |error| \([0-9.]*\).*/\1/p' "$1"; }
matrix_error() {
    sed -n 's/^against the rig.s truth: .*primaries max |error| \([0-9.]*\).*/\1/p' "$1"
}

# eye_rows NAME RIG WALL CALIBRATED_WALL: speculum-eye-view nominal against calibrated.
eye_rows() {
    local name="$1" rig="$2" wall="$3" calibrated="$4" dir="$OUT/$1-eye"
    run "$name eye view" "$OUT/$name-eye.log" "$EYE_VIEW" --wall "$wall" --rig "$rig" \
        --scale "$SCALE" --calibrated "$calibrated" --frame 150 --camera-size 256 --out "$dir" ||
        return 0
    local s label nominal calibrated_mean
    for s in 1 5 2 3; do
        case $s in
            1) label="eye view DN, pixels lit by one projector, as shown" ;;
            5) label="eye view DN, pixels lit by one projector, after one gain" ;;
            2) label="eye view DN, all lit as shown" ;;
            3) label="eye view DN, all lit after one gain" ;;
        esac
        nominal=$(eye_mean "$dir/report.txt" $s 1)
        calibrated_mean=$(eye_mean "$dir/report.txt" $s 2)
        row "$name" "$label" "$nominal → $calibrated_mean" "calibrated < nominal" \
            "$(verdict "$calibrated_mean" "<" "$nominal")"
    done
}

# photometric_rows NAME WALL: calibrates OUT/NAME.toml with the rig's camera and photometry;
# gamma, matrix, seam and black against their targets, then the eye view.
photometric_rows() {
    local n="$1" wall="$2" l="$OUT/$1.log"
    run "$n" "$l" "$CALIBRATE" --wall "$wall" --rig "$OUT/$n.toml" --scale "$SCALE" \
        --out "$OUT/$n" || return 1
    check "$n" "gamma max abs error" "$(gamma_error "$l")" "<=" 0.02
    check "$n" "colour-matrix max abs error" "$(matrix_error "$l")" "<=" 0.01
    check "$n" "seam step p99 %" "$(seam "$l" p99)" "<=" 1
    check "$n" "seam step max % (known not met at 1/8)" "$(seam "$l" max)" "<=" 1
    check "$n" "black in/out of overlaps %" "$(seam "$l" black)" "<=" 2
    row "$n" "warp RMS px (worst projector), camera known" "$(warp_rms "$l")" "–" reported
    eye_rows "$n" "$OUT/$n.toml" "$wall" "$OUT/$n/calibrated-wall.toml"
}

describe() { # WHAT FOV [photometric]: the rig's parameters, one line of rigs.md
    printf -- '- %s: seed %s, camera %s² %s°, k1 %s, pose error %s° / %s m' "$1" "$SEED" \
        "$CAM" "$2" "$K1" "$ROT" "$TRANS" >>"$RIGLIST"
    if [ "${3:-}" = photometric ]; then
        printf '; gamma %s–%s, black %s–%s, white ±%s, crosstalk %s, ' "$GMIN" "$GMAX" "$BMIN" \
            "$BMAX" "$WHITE" "$XTALK" >>"$RIGLIST"
        printf 'projector vignetting %s, camera response %s, exposure gain %s' "$PVIG" "$CRESP" \
            "$GAIN" >>"$RIGLIST"
    fi
    echo >>"$RIGLIST"
}

FAILED=0
for i in "${rig_indices[@]}"; do
    heldout_draw "$i"
    if [[ ",$KINDS," == *",dome,"* ]]; then
        # shellcheck disable=SC2086 # GEOMETRY is a list of edits
        {
            heldout_photometric_rig dome "$OUT/dome-ph-$i.toml"
            rig_from "$CONFIG/sim-rig-geometric.toml" "$OUT/dome-geo-$i.toml" $GEOMETRY \
                camera.fov_deg="$FOV"
            rig_from "$CONFIG/sim-rig.toml" "$OUT/dome-noisy-$i.toml" $GEOMETRY \
                camera.fov_deg="$FOV" effects.exposure.gain="$GAIN"
        }
        describe "dome-ph-$i (sim-rig-photometric.toml)" "$FOV" photometric
        describe "dome-geo-$i (sim-rig-geometric.toml, noise-free), dome-noisy-$i (sim-rig.toml,\
 exposure gain $GAIN)" "$FOV"

        photometric_rows "dome-ph-$i" "$DOME" || FAILED=1
        for k in geo noisy; do
            n="dome-$k-$i" l="$OUT/dome-$k-$i.log"
            bound=$([ $k = geo ] && echo 0.15 || echo 0.3)
            if run "$n" "$l" "$CALIBRATE" --wall "$DOME" --rig "$OUT/$n.toml" --scale "$SCALE" \
                --camera-pose estimate --no-photometric --out "$OUT/$n"; then
                check "$n" "warp RMS px (worst projector), pose estimated" "$(warp_rms "$l")" \
                    "<=" "$bound"
                row "$n" "warp max px, pose estimated" "$(warp_max "$l")" "–" reported
                row "$n" "camera pose vs truth (guess 5 cm, 3°)" "$(pose_error "$l")" "–" reported
                eye_rows "$n" "$OUT/$n.toml" "$DOME" "$OUT/$n/calibrated-wall.toml"
            else
                FAILED=1
            fi
        done
    fi
    if [[ ",$KINDS," == *",planar,"* ]]; then
        n="planar-$i"
        # shellcheck disable=SC2086
        rig_from "$CONFIG/sim-rig-planar.toml" "$OUT/$n.toml" $GEOMETRY camera.fov_deg="$PFOV" \
            -effects.vignetting -effects.defocus -effects.camera_noise -effects.exposure
        describe "$n (sim-rig-planar.toml, noise-free)" "$PFOV"
        for fe in 0 0.1; do
            m="$n-fiducials-$fe"
            if run "$m" "$OUT/$m.log" "$CALIBRATE" --wall "$PLANAR" --rig "$OUT/$n.toml" \
                --scale "$SCALE" --camera-pose estimate --fiducial-error "$fe" --no-photometric \
                --out "$OUT/$m"; then
                check "$n" "warp RMS px (worst projector), fiducials $fe px off" \
                    "$(warp_rms "$OUT/$m.log")" "<=" 0.1
                row "$n" "camera pose vs truth, fiducials $fe px off" \
                    "$(pose_error "$OUT/$m.log")" "–" reported
            else
                FAILED=1
            fi
        done
        if [ -f "$OUT/$n-fiducials-0.1/calibrated-wall.toml" ]; then
            eye_rows "$n" "$OUT/$n.toml" "$PLANAR" "$OUT/$n-fiducials-0.1/calibrated-wall.toml"
        fi
        heldout_photometric_rig planar "$OUT/planar-ph-$i.toml"
        describe "planar-ph-$i (sim-rig-planar-photometric.toml)" "$PFOV" photometric
        photometric_rows "planar-ph-$i" "$PLANAR" || FAILED=1
    fi
done

{
    echo "# Held-out rigs ($(date -u +%Y-%m-%d), $(nproc) cores, --scale $SCALE)"
    echo
    echo "\`deploy/check-heldout-rigs.sh --rigs $RIGS --scale $SCALE --kinds $KINDS\`; rig files, logs and eye views in $OUT."
    echo
    cat "$RIGLIST"
    echo
    echo "| rig | figure | value | target | |"
    echo "|---|---|---|---|---|"
    cat "$ROWS"
} >"$TABLE"
cat "$TABLE"
echo "check-heldout-rigs.sh: $(grep -c 'not met' "$ROWS" || true) figures not met; the table is $TABLE" >&2
exit "$FAILED"
