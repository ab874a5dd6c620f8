# shellcheck shell=bash
# Held-out simulated rigs (sourced by deploy/check-heldout-rigs.sh and
# deploy/bench-luminance.sh): the seeds, the parameter draw, the rig-file editor, and the
# parsers of speculum-calibrate's and speculum-eye-view's reports.

# Seeds no test, rig file or document in the repo uses (1, 3, 7, 8, 11 and 1..20 are taken).
SEEDS=(23 29 41 53 61 67 71 83 89 97)
seed_of() { # rig index (1-based) -> seed
    local i="$1"
    if [ "$i" -le "${#SEEDS[@]}" ]; then
        echo "${SEEDS[$((i - 1))]}"
    else
        echo $((100 + 13 * i))
    fi
}

# draw INDEX SEED: shell assignments of one held-out rig's parameters, uniform in the ranges the
# issue names (gamma 1.8-2.6, black 0.1-0.5 %, white +-20 %) and the brief's (fov 140-160 deg,
# k1 -0.02..-0.08, pose 0.3-1 deg, 0.5-2 cm); rig 1 has the strong pose error (1 deg, 2 cm). The
# camera's size goes round 768, 1024, 1280 by index: mawk's first draws after srand of nearby
# seeds are close (all above 0.66 for 23, 29, 41, 53, 61), so a drawn size was always 1280.
draw() {
    awk -v i="$1" -v seed="$2" 'BEGIN {
        srand(seed); rand(); sizes[0] = 768; sizes[1] = 1024; sizes[2] = 1280
        strong = (i == 1)
        printf "CAM=%d\n", sizes[(i - 1) % 3]
        printf "FOV=%.1f\n", 140 + 20 * rand()
        printf "PFOV=%.1f\n", 62 + 8 * rand()
        printf "K1=%.4f\n", -0.02 - 0.06 * rand()
        if (strong) { printf "ROT=1.0\nTRANS=0.02\n" }
        else { printf "ROT=%.2f\nTRANS=%.4f\n", 0.3 + 0.7 * rand(), 0.005 + 0.015 * rand() }
        printf "GMIN=%.3f\nGMAX=%.3f\n", 1.8 + 0.2 * rand(), 2.6 - 0.2 * rand()
        printf "BMIN=%.4f\nBMAX=%.4f\n", 0.001 + 0.001 * rand(), 0.003 + 0.002 * rand()
        printf "WHITE=%.3f\n", 0.1 + 0.1 * rand()
        printf "XTALK=%.3f\n", 0.02 + 0.04 * rand()
        printf "PVIG=%.3f\n", 0.15 + 0.25 * rand()
        printf "CRESP=%.3f\n", 1.8 + 0.6 * rand()
        printf "GAIN=%.3f\n", 0.7 + 0.3 * rand()
    }'
}

# rig_from SHIPPED OUTFILE EDIT...: SHIPPED with each EDIT applied: "section.key=value" sets the
# key inside [section] (its comment kept; added at the section's end, or a new section, when
# missing); "-section" drops the whole table.
rig_from() {
    local shipped="$1" out="$2"
    shift 2
    awk -v edits="$*" '
        function flush(   k) {
            for (k in want) if (index(k, cur ".") == 1 && !(k in done)) {
                print substr(k, length(cur) + 2) " = " want[k]; done[k] = 1 }
        }
        BEGIN {
            n = split(edits, e, " ")
            for (i = 1; i <= n; ++i) {
                if (substr(e[i], 1, 1) == "-") drop[substr(e[i], 2)] = 1
                else { p = index(e[i], "="); want[substr(e[i], 1, p - 1)] = substr(e[i], p + 1) }
            }
        }
        /^\[/ { flush(); cur = $0; gsub(/[][ ]/, "", cur); skip = (cur in drop); seen[cur] = 1
                if (!skip) print; next }
        skip { next }
        /^[a-z_0-9]+ *=/ { key = $0; sub(/ *=.*/, "", key); k = cur "." key
                        if (k in want) { c = index($0, "#"); rest = c ? "  " substr($0, c) : ""
                                         print key " = " want[k] rest; done[k] = 1; next } }
        { print }
        END {
            flush()
            for (k in want) if (!(k in done)) {
                s = k; sub(/\.[^.]*$/, "", s)
                if (!(s in printed)) { print "[" s "]"; printed[s] = 1 }
                print substr(k, length(s) + 2) " = " want[k] }
        }' "$shipped" >"$out"
}

# heldout_draw INDEX: held-out rig INDEX's SEED, its draw's parameters (draw) and the rig_from
# edits they make: GEOMETRY (seed, camera, pose error, lens) and PHOTOMETRY (the projectors'
# and the camera's photometric effects).
heldout_draw() {
    SEED=$(seed_of "$1")
    eval "$(draw "$1" "$SEED")"
    GEOMETRY="rig.seed=$SEED camera.width=$CAM camera.height=$CAM \
effects.pose_error.rotation_deg=$ROT effects.pose_error.translation_m=$TRANS \
effects.lens_distortion.k1=$K1"
    PHOTOMETRY="effects.projector_gamma.min=$GMIN effects.projector_gamma.max=$GMAX \
effects.projector_black.min=$BMIN effects.projector_black.max=$BMAX \
effects.projector_white.spread=$WHITE effects.projector_crosstalk.amount=$XTALK \
effects.projector_vignetting.strength=$PVIG effects.camera_response.gamma=$CRESP \
effects.exposure.gain=$GAIN"
}

# heldout_photometric_rig dome|planar OUTFILE (after heldout_draw): the shipped photometric rig
# of that wall kind with the draw applied.
heldout_photometric_rig() {
    local config
    config="$(cd "$(dirname "${BASH_SOURCE[0]}")/../config" && pwd)"
    # shellcheck disable=SC2086 # GEOMETRY and PHOTOMETRY are lists of edits
    case "$1" in
        dome) rig_from "$config/sim-rig-photometric.toml" "$2" $GEOMETRY camera.fov_deg="$FOV" \
            $PHOTOMETRY ;;
        planar) rig_from "$config/sim-rig-planar-photometric.toml" "$2" $GEOMETRY \
            camera.fov_deg="$PFOV" $PHOTOMETRY ;;
        *) echo "heldout_photometric_rig: dome or planar, not '$1'" >&2; return 2 ;;
    esac
}

seam() { # log max|p99|black
    sed -n 's/^corrected: .* max \([0-9.]*\) %, p99 \([0-9.]*\) %.*(difference \([0-9.]*\) %).*/\1 \2 \3/p' "$1" |
        awk -v f="$2" '{ print (f == "max") ? $1 : (f == "p99") ? $2 : $3 }'
}
# eye_mean REPORT SECTION LINE: the mean of |view - reference| in the eye view's report; SECTION 1
# = pixels lit by one projector, 2 = all lit as shown, 3 = all lit after one gain per view, 4 =
# overlaps averaged, 5 = pixels lit by one projector after one gain; LINE 1 = nominal, 2 =
# calibrated.
eye_mean() {
    awk -F'|' -v s="$2" -v l="$3" '/^warp +\|/ { ++sec; n = 0; next }
        sec == s && n < 2 { ++n; if (n == l) { gsub(/ /, "", $2); print $2; exit } }' "$1"
}
