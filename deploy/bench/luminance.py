#!/usr/bin/env python3
"""Uniformity against brightness: tabulates and plots deploy/bench-luminance.sh's CSV.

usage: luminance.py CSV OUT.md OUT.png  (RIGS_TEXT and COMMAND from the environment)

Every figure comes from the CSV, which the shell script parsed out of speculum-calibrate's and
speculum-eye-view's reports: nothing is re-derived here.
"""

import csv
import os
import sys
from collections import defaultdict


def num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def fmt(v, digits=2):
    return "n/m" if v is None else f"{v:.{digits}f}"


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    src, md_path, png_path = sys.argv[1:]
    with open(src, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"luminance.py: {src} has no rows (every run failed?)")
    by_rig = defaultdict(list)
    for r in rows:
        by_rig[r["rig"]].append(r)
    for rs in by_rig.values():
        rs.sort(key=lambda r: float(r["gradient_per_m"]))

    out = []
    out.append("# Luminance target: uniformity against brightness\n")
    out.append(f"`{os.environ.get('COMMAND', 'deploy/bench-luminance.sh')}`. Rigs:\n")
    out.append(os.environ.get("RIGS_TEXT", "").strip() + "\n")
    out.append(
        "Per rig and gradient bound (the most the target may fall, per metre of screen): kept = "
        "the target's mean over the reachable white's (the calibration's own figure); level = "
        "the corrected wall's mean at mid grey in one projector's white, seam p99 / max = steps "
        "across projector borders, interior p99 = the same statistic away from borders (the "
        "wall's own gradient), all against the simulator's truth; eye view = mean |error| in DN "
        "of 8-bit sRGB against the reference, nominal → calibrated, over pixels one projector "
        "lights and over all lit pixels, as shown and after one exposure gain per view.\n")
    out.append("| rig | bound /m | kept % | level | seam p99 % | seam max % | interior p99 % "
               "| black % | one projector, as shown | one projector, one gain | all lit, as "
               "shown | all lit, one gain |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for rig, rs in by_rig.items():
        for r in rs:
            def pair(a, b):
                na, nb = num(r[a]), num(r[b])
                mark = "" if na is None or nb is None or nb < na else " **loses**"
                return f"{fmt(na)} → {fmt(nb)}{mark}"
            out.append(
                f"| {rig} | {r['gradient_per_m']} | {fmt(num(r['kept_percent']), 1)} | "
                f"{fmt(num(r['mean_level']), 3)} | {fmt(num(r['seam_p99_percent']))} | "
                f"{fmt(num(r['seam_max_percent']))} | {fmt(num(r['interior_p99_percent']))} | "
                f"{fmt(num(r['black_percent']))} | "
                f"{pair('eye_single_nominal', 'eye_single_calibrated')} | "
                f"{pair('eye_single_gain_nominal', 'eye_single_gain_calibrated')} | "
                f"{pair('eye_all_nominal', 'eye_all_calibrated')} | "
                f"{pair('eye_all_gain_nominal', 'eye_all_gain_calibrated')} |")
    with open(md_path, "w") as f:
        f.write("\n".join(out) + "\n")

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("luminance.py: no matplotlib (python3-matplotlib); table only", file=sys.stderr)
        return
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (rig, rs) in enumerate(by_rig.items()):
        c = colours[i % len(colours)]
        # symlog: the bound 0 (flat) sits on the axis with the positive decades.
        x = [float(r["gradient_per_m"]) for r in rs]
        axes[0].plot(x, [num(r["kept_percent"]) for r in rs], "o-", color=c, label=f"rig {rig}")
        axes[1].plot(x, [num(r["interior_p99_percent"]) for r in rs], "o-", color=c,
                     label=f"rig {rig}: interior p99")
        axes[1].plot(x, [num(r["seam_p99_percent"]) for r in rs], "s--", color=c,
                     label=f"rig {rig}: seam p99")
        axes[2].plot(x, [num(r["eye_single_calibrated"]) for r in rs], "o-", color=c,
                     label=f"rig {rig}: calibrated, as shown")
        axes[2].plot(x, [num(r["eye_single_gain_calibrated"]) for r in rs], "s--", color=c,
                     label=f"rig {rig}: calibrated, after one gain")
        axes[2].axhline(num(rs[0]["eye_single_nominal"]), color=c, linestyle=":",
                        label=f"rig {rig}: nominal, as shown")
    axes[0].set_ylabel("light kept: target mean / reachable white mean (%)")
    axes[1].set_ylabel("luminance step, 99th percentile (%)")
    axes[2].set_ylabel("eye view |error|, pixels one projector lights (DN)")
    top = max(float(r["gradient_per_m"]) for r in rows)
    titles = ["What uniformity costs in light", "Uniformity (simulator's truth)",
              "Eye view against the reference"]
    for ax, t in zip(axes, titles):
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlim(0.0, max(top, 0.1) * 1.5)
        ax.set_xlabel("luminance gradient bound, fall per metre of screen (0 = flat)")
        ax.set_title(t)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)


if __name__ == "__main__":
    main()
