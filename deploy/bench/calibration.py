#!/usr/bin/env python3
"""Calibration accuracy versus time, on the simulated rig.

Runs speculum-bench-calibration (calibration/bench/calibration_bench.cpp: the sweep, the
errors against the simulator's truth and the timings are all measured there) and turns its CSV
into OUT/calibration.md (one table per rig) and OUT/calibration.png (time against error for
every setting, the Pareto front drawn, and the warp mesh's pass time against the error it adds).
"""

import argparse
import csv
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def log(msg):
    print(f"bench-calibration: {msg}", flush=True)


def label(r):
    s = r["sweep"]
    if s == "default":
        return "default"
    if s == "gray":
        return f"gray -{r['gray_dropped']}"
    if s == "steps":
        return f"{r['phase_steps']} steps"
    if s == "period":
        return f"period {r['phase_period']}"
    if s == "camera":
        return f"camera {r['camera_width']}x{r['camera_height']}"
    if s == "mesh":
        return f"mesh {r['warp_mesh']}"
    return s


def fnum(v, digits=3):
    return f"{float(v):.{digits}f}" if v not in ("", None) else ""


def total_s(r):
    return float(r["capture_s"]) + float(r["decode_fit_ms"]) / 1e3


def pareto(points):
    """Indices of the points no other point beats in both time and error (lower is better)."""
    front = []
    for i, (t, e) in enumerate(points):
        if not any((t2 <= t and e2 <= e) and (t2 < t or e2 < e) for t2, e2 in points):
            front.append(i)
    return sorted(front, key=lambda i: points[i][0])


def write_markdown(rows, out, command):
    lines = ["# Calibration accuracy versus time (simulated rig)", "",
             f"Command: `{command}`", ""]
    first = rows[0]
    lines += [f"Projectors calibrated at 1/{first['scale']} of their native size; errors in native "
              f"projector px (the run's px x {first['scale']}) against the simulator's true "
              f"projectors, over every compared pixel of the six projectors. Capture time: "
              f"patterns x 6 projectors x {first['capture_ms_per_pattern']} ms per pattern (a "
              f"real rig's settle + exposure). Decode + fit: process CPU time on this machine, "
              f"median (min..max) of the repeats.", ""]
    for rig in sorted({r["rig"] for r in rows}):
        rr = [r for r in rows if r["rig"] == rig and r["sweep"] != "mesh"]
        lines += [f"## {rig}", "",
                  "| setting | patterns / projector | capture s | decode + fit ms | total s | "
                  "RMS px | p99 px | max px | valid camera px |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rr:
            lines.append(
                f"| {label(r)} | {r['patterns']} | {fnum(r['capture_s'], 1)} | "
                f"{fnum(r['decode_fit_ms'], 0)} ({fnum(r['decode_fit_min_ms'], 0)}.."
                f"{fnum(r['decode_fit_max_ms'], 0)}) | {total_s(r):.1f} | {fnum(r['rms_px'], 4)} | "
                f"{fnum(r['p99_px'], 4)} | {fnum(r['max_px'], 4)} | {r['valid_camera_px']} |")
        mesh = [r for r in rows if r["rig"] == rig and (r["sweep"] == "mesh" or
                                                         (r["sweep"] == "default" and
                                                          r["warp_pass_ms"]))]
        if mesh:
            lines += ["", "Warp mesh (the default's tables at native size, 1024x768; warp pass: "
                      "process CPU time on llvmpipe, interleaved, median (min..max)):", "",
                      "| warp_mesh | warp pass ms | vs per pixel | added RMS px | added p99 px | "
                      "added max px | pixels dimmed at the coverage edge | total RMS px |",
                      "|---:|---:|---:|---:|---:|---:|---:|---:|"]
            base = float(mesh[0]["warp_pass_ms"])
            for r in mesh:
                rms = math.hypot(float(r["rms_px"]), float(r["mesh_rms_px"] or 0))
                lines.append(
                    f"| {r['warp_mesh']} | {fnum(r['warp_pass_ms'], 2)} "
                    f"({fnum(r['warp_pass_min_ms'], 2)}..{fnum(r['warp_pass_max_ms'], 2)}) | "
                    f"{float(r['warp_pass_ms']) / base:.2f}x | {fnum(r['mesh_rms_px'], 4)} | "
                    f"{fnum(r['mesh_p99_px'], 4)} | {fnum(r['mesh_max_px'], 3)} | "
                    f"{r['mesh_dimmed_px']} | {rms:.4f} |")
            lines += ["", "Total RMS: the calibration's and the mesh's added RMS in quadrature "
                      "(independent errors)."]
        lines.append("")
    (out / "calibration.md").write_text("\n".join(lines))


def plot(rows, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.5))
    colours = {"default": "black", "gray": "tab:blue", "steps": "tab:orange",
               "period": "tab:green", "camera": "tab:red"}
    for rig in sorted({r["rig"] for r in rows}):
        rr = [r for r in rows if r["rig"] == rig and r["sweep"] != "mesh"]
        pts = [(total_s(r), float(r["rms_px"])) for r in rr]
        for sweep, colour in colours.items():
            sel = [(p, r) for p, r in zip(pts, rr) if r["sweep"] == sweep]
            if not sel:
                continue
            ax.scatter([p[0] for p, _ in sel], [p[1] for p, _ in sel], color=colour,
                       label=f"{sweep} ({rig})", zorder=3)
            for p, r in sel:
                ax.annotate(label(r), p, textcoords="offset points", xytext=(5, 4), fontsize=8)
        front = pareto(pts)
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "--", color="grey",
                label=f"Pareto front ({rig})", zorder=2)
    ax.set_xlabel("calibration time, s (capture at the stated ms/pattern + decode + fit CPU)")
    ax.set_ylabel("warp error vs truth, RMS native projector px")
    ax.set_title("Structured light: time vs accuracy")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)

    mesh = [r for r in rows if r["sweep"] == "mesh" or (r["sweep"] == "default" and
                                                        r["warp_pass_ms"])]
    if mesh:
        xs = [float(r["warp_pass_ms"]) for r in mesh]
        ys = [math.hypot(float(r["rms_px"]), float(r["mesh_rms_px"] or 0)) for r in mesh]
        lo = [x - float(r["warp_pass_min_ms"]) for x, r in zip(xs, mesh)]
        hi = [float(r["warp_pass_max_ms"]) - x for x, r in zip(xs, mesh)]
        bx.errorbar(xs, ys, xerr=[lo, hi], fmt="o", color="tab:purple", capsize=3,
                    label="warp_mesh N (min..max of the rounds)")
        for x, y, r in zip(xs, ys, mesh):
            bx.annotate("per pixel" if r["warp_mesh"] == "0" else f"mesh {r['warp_mesh']}",
                        (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
        bx.set_xlabel("node warp pass, ms process CPU per frame (llvmpipe, 1024x768)")
        bx.set_ylabel("warp error, RMS native projector px (calibration + mesh)")
        bx.set_title("Warp mesh: pass time vs accuracy")
        bx.set_yscale("log")
        bx.grid(True, alpha=0.3)
        bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "calibration.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default=str(ROOT / "build"))
    ap.add_argument("--out", default=str(ROOT / "out/bench-calibration"))
    ap.add_argument("--quick", action="store_true", help="fewer settings, one repeat")
    ap.add_argument("--scale", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--capture-ms", type=float, default=50.0)
    ap.add_argument("--rig", action="append", help="rig file(s) (default: sim-rig.toml and "
                    "sim-rig-noisy.toml where it exists)")
    ap.add_argument("--csv", help="plot this CSV instead of running the benchmark")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rigs = args.rig or [str(p) for p in (ROOT / "deploy/config/sim-rig.toml",
                                          ROOT / "deploy/config/sim-rig-noisy.toml") if p.exists()]
    csv_file = Path(args.csv) if args.csv else out / "calibration.csv"
    cmd = [str(Path(args.build) / "calibration/bench/speculum-bench-calibration"),
           "--wall", str(ROOT / "deploy/config/paper-dome.toml"), "--scale", str(args.scale),
           "--repeats", str(args.repeats), "--capture-ms", str(args.capture_ms),
           "--csv", str(csv_file)]
    for r in rigs:
        cmd += ["--rig", r]
    if args.quick:
        cmd.append("--quick")
    shown = "deploy/bench-calibration.sh" + (" --quick" if args.quick else "")
    if not args.csv:
        log(" ".join(cmd))
        if subprocess.run(cmd, cwd=ROOT).returncode != 0:
            sys.exit("bench-calibration: speculum-bench-calibration failed")
    with open(csv_file) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"bench-calibration: {csv_file} has no rows")
    write_markdown(rows, out, shown)
    plot(rows, out)
    log(f"wrote {out / 'calibration.md'}, {out / 'calibration.png'}, {csv_file}")


if __name__ == "__main__":
    main()
