#!/usr/bin/env python3
"""Accuracy versus time of the render settings (speculum-bench-accuracy), as Pareto plots.

Runs BUILD/renderer-node/speculum-bench-accuracy (unless --csv names a finished run's CSV),
which renders every tile of the wall with each named setting and compares the mirror pixels
with the ray-traced reference (true one-bounce reflections). Writes OUT/accuracy.csv,
OUT/accuracy.md (the benchmark's table, the Pareto front marked) and OUT/accuracy.png: per
cluster frame, process CPU time of the region + env passes against the mirror pixels' error --
left against the truth (parallax included), right against the ideal cube map (the knobs' own
error) -- one marker per setting, coloured by the knob it varies, the Pareto front joined.
"""

import argparse
import csv
import math
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
KNOB_STYLE = {  # knob -> (colour, marker)
    "resolution": ("tab:blue", "o"),
    "full map": ("tab:cyan", "P"),
    "region": ("tab:orange", "s"),
    "sample step": ("tab:green", "^"),
    "format": ("tab:purple", "D"),
    "filter": ("tab:brown", "v"),
    "preset": ("tab:red", "*"),
}


def pareto(rows, cost, err):
    """Rows no other row beats in both cost and error (lower is better in both)."""
    front = []
    for r in rows:
        if not any((o[cost] <= r[cost] and o[err] < r[err]) or
                   (o[cost] < r[cost] and o[err] <= r[err]) for o in rows):
            front.append(r)
    return sorted(front, key=lambda r: r[cost])


def load(path):
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            for k, v in r.items():
                try:
                    r[k] = float(v)
                except ValueError:
                    pass
            rows.append(r)
    return rows


def plot(rows, ideal, out_png, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(14, 6))
    panels = [("de_mean", "mirror pixels' mean CIELAB ΔE76 vs true reflections",
               ideal["de_mean"] if ideal else None),
              ("map_de_mean", "mirror pixels' mean CIELAB ΔE76 vs the ideal cube map", None)]
    for ax, (err, ylabel, floor) in zip(axes, panels):
        seen = set()
        for r in rows:
            colour, marker = KNOB_STYLE.get(r["knob"], ("black", "x"))
            label = r["knob"] if r["knob"] not in seen else None
            seen.add(r["knob"])
            ax.scatter(r["region_env_ms"], r[err], c=colour, marker=marker, s=70, label=label,
                       zorder=3)
            ax.errorbar(r["region_env_ms"], r[err],
                        xerr=[[r["region_env_ms"] - r["region_env_p25"]],
                              [r["region_env_p75"] - r["region_env_ms"]]],
                        fmt="none", ecolor=colour, alpha=0.5, zorder=2)
        front = pareto(rows, "region_env_ms", err)
        for r in rows:
            # Region granularity and sample step change no pixel: their points stack at one
            # error, so only the front, the map sizes and the presets are named.
            if r in front or r["knob"] in ("resolution", "preset"):
                ax.annotate(r["setting"], (r["region_env_ms"], r[err]),
                            textcoords="offset points", xytext=(5, 4 if r["knob"] != "preset"
                                                                else -10), fontsize=7)
        ax.plot([r["region_env_ms"] for r in front], [r[err] for r in front], "k--", lw=1,
                label="Pareto front", zorder=1)
        if floor is not None:
            ax.axhline(floor, color="grey", lw=1, ls=":",
                       label="ideal cube map (parallax only)")
        ax.set_xscale("log")
        ax.set_xlabel("region + env passes, process CPU ms per cluster frame (log)")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=str(ROOT / "build"), help="build folder")
    ap.add_argument("--out", default=str(ROOT / "out/bench-accuracy"), help="output folder")
    ap.add_argument("--csv", help="plot this finished run's CSV instead of running the bench")
    ap.add_argument("--quick", action="store_true",
                    help="fewer settings, tiles at 1/4 size, 2 runs each (a smoke run)")
    ap.add_argument("--scale", type=int, help="divide the tile size by this (default 1)")
    ap.add_argument("--frames", type=int, help="timed runs per setting (default 5)")
    ap.add_argument("--scene", help="scene file (default: the built-in default scene)")
    ap.add_argument("--wall", help="dome (default), planar or a wall file")
    ap.add_argument("--tiles", nargs="*", type=int, help="tiles to render (default: all)")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    prefix = out / "accuracy"
    if a.csv:
        if Path(a.csv).resolve() != Path(str(prefix) + ".csv").resolve():
            shutil.copy(a.csv, str(prefix) + ".csv")
            md = Path(a.csv).with_suffix(".md")
            if md.exists():
                shutil.copy(md, str(prefix) + ".md")
    else:
        exe = Path(a.build) / "renderer-node/speculum-bench-accuracy"
        cmd = [str(exe), "--out", str(prefix)]
        scale = a.scale if a.scale else (4 if a.quick else 1)
        frames = a.frames if a.frames else (2 if a.quick else 5)
        cmd += ["--scale", str(scale), "--frames", str(frames)]
        if a.quick:
            cmd.append("--quick")
        if a.scene:
            cmd += ["--scene", a.scene]
        if a.wall:
            cmd += ["--wall", a.wall]
        if a.tiles:
            cmd += ["--tiles"] + [str(t) for t in a.tiles]
        print(" ".join(cmd), file=sys.stderr)
        subprocess.run(cmd, check=True)
    rows = load(str(prefix) + ".csv")
    ideal = next((r for r in rows if r["knob"] == "parallax floor"), None)
    rows = [r for r in rows if r["knob"] != "parallax floor"]
    md_path = Path(str(prefix) + ".md")
    head = md_path.read_text().split("\n\n")[0] if md_path.exists() else ""
    plot(rows, ideal, str(prefix) + ".png", head[:160] + ("..." if len(head) > 160 else ""))
    # The Pareto fronts, for the README's choice of presets.
    lines = ["", "Pareto front (region + env ms vs mean dE against the truth): " +
             ", ".join(r["setting"] for r in pareto(rows, "region_env_ms", "de_mean")),
             "Pareto front (region + env ms vs mean dE against the ideal cube map): " +
             ", ".join(r["setting"] for r in pareto(rows, "region_env_ms", "map_de_mean")), ""]
    with open(md_path, "a") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))
    print(f"wrote {prefix}.csv, {prefix}.md, {prefix}.png", file=sys.stderr)


if __name__ == "__main__":
    main()
