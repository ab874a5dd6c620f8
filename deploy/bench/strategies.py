#!/usr/bin/env python3
"""Benchmark of the environment-map strategies (Koike §5.2) on the real cluster.

Runs deploy/simulate.sh (master + one speculum-node per projector on localhost) once per
strategy and sweep point, strategies interleaved round-robin within every repeat, and collects
each run's model.csv (written by the master: measured inputs, measured comm/compute, the paper's
and the refined model's predictions for every strategy and node count). The formulas live only
in the master (master/src/cost_model.cpp): this script reads its numbers and plots them.

Writes OUT/strategies.md, OUT/strategies.csv and one PNG per sweep (OUT/sweep-<name>.png), plus
OUT/runs/<cell>/<strategy>-r<k>/ (each run's stats and model files).
"""

import argparse
import collections
import csv
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STRATEGIES = ["broadcast", "split", "local", "local_mirror_tiles", "region"]
# Run in each cell beside the fixed strategies: the master's own pick (--env-strategy auto),
# judged against the fastest fixed strategy the same cell measured.
AUTO = "auto"
RUNS = STRATEGIES + [AUTO]
AUTO_PICK = re.compile(r"auto picks (\w+) from frame (\d+) on")
# auto measures the region method's frames, settles, may try another strategy (kAutoSettleFrames
# and kAutoAbandonRatio in master/include/speculum/master/cost_model.h) and then runs its pick:
# its runs are at least this long, so its measured median is of what it settles on.
AUTO_MIN_FRAMES = 12
BASE = {"scene": "default", "env_res": 256, "link": "100M", "env": "own", "nodes": 6,
        "wall": "dome", "shader": 0}
SCENES = {
    "default": None,  # the built-in default scene (mirror ball)
    "thin-disk": ROOT / "deploy/scenes/thin-disk.toml",
    "partly-in-view": ROOT / "deploy/scenes/mirror-partly-in-view.toml",
    "heavy": ROOT / "deploy/scenes/heavy.toml",
    "moving-mirror": ROOT / "deploy/scenes/moving-mirror.toml",
}
# One factor at a time around BASE: (sweep name, factor, values, x-axis label).
SWEEPS = [
    ("e", "scene", ["default", "partly-in-view", "thin-disk"], "scene (mirror region e)"),
    ("res", "env_res", [128, 256, 512, 1024], "cube face resolution (texels)"),
    ("link", "link", ["100M", "1G", "0"], "link rate (0 = unlimited)"),
    ("env", "env", ["own", "heavy"], "environment cost"),
    ("nodes", "nodes", [2, 4, 6, 8], "nodes M (planar wall, one 1024x768 tile each)"),
    ("gen", "shader", [0, 100, 300, 1000],
     "environment shader cost (env_shader_cost; mirror moving, links unlimited)"),
]
# Sweeps around a base of their own: where the region method cannot keep texels (the mirror
# moves, so its map is renewed whole every frame) and the links are fast, the generation's
# cost decides between rendering faces locally and sharing them (the paper's trade-off); auto
# needs frames to measure, settle (kAutoSettleFrames) and then run its pick, so those runs are
# longer.
SWEEP_BASE = {"gen": {"scene": "moving-mirror", "link": "0", "frames": 12}}
QUICK_SWEEPS = {"e": ["default", "thin-disk"], "res": [128, 256], "nodes": [2, 6]}
# (columns, rows) of the dome wall for each node count.
GRIDS = {1: (1, 1), 2: (2, 1), 3: (3, 1), 4: (2, 2), 6: (3, 2), 8: (4, 2), 9: (3, 3), 12: (4, 3)}


def log(msg):
    print(f"bench-strategies: {msg}", flush=True)


def master_accepts(master, flags):
    """Whether speculum-master knows these flags (asked with --query nodes, which exits at once)."""
    r = subprocess.run([str(master), *flags, "--query", "nodes"], capture_output=True, text=True)
    return r.returncode == 0


# A show drops a node later than node_timeout_ms (2 s) in a frame; relaying 256² faces or more
# through the master at 100 Mbit/s takes longer than that every frame (1024² broadcast: ~23 s),
# which is the cost being measured, not a fault, and a node waiting at the barrier meanwhile
# hears nothing from its master. The bench's walls wait that long.
BENCH_TIMEOUT_MS = 180000
WAITS = ("frame_timeout_ms", "node_timeout_ms", "node_idle_timeout_ms", "exchange_timeout_ms")


def patient(wall_text):
    """The wall file's text with the cluster's waits (WAITS) at BENCH_TIMEOUT_MS."""
    text = re.sub(r"(?m)^(" + "|".join(WAITS) + r") = .*\n", "", wall_text)
    waits = "".join(f"{k} = {BENCH_TIMEOUT_MS}\n" for k in WAITS)
    return re.sub(r"(?m)^\[cluster\]\n", "[cluster]\n" + waits, text, count=1)


def wall_for(cfg, walls_dir):
    """The wall of a configuration: the shipped dome (M = 6), or for the node-count sweep a planar
    wall of columns x rows paper tiles (1024x768, the paper's overlaps) at 1 mm per pixel, so each
    projector adds its own patch of wall. The dome's nominal layout cannot take every grid (a 2x1
    dome's cells are 90 degrees wide, more than a pinhole projector can throw), a planar wall can.
    """
    walls_dir.mkdir(parents=True, exist_ok=True)
    if cfg["wall"] == "dome":
        path = walls_dir / "dome.toml"
        path.write_text(patient((ROOT / "deploy/config/paper-dome.toml").read_text()))
        return path
    nodes = cfg["nodes"]
    if nodes not in GRIDS:
        raise SystemExit(f"bench-strategies: no grid for {nodes} nodes (have {sorted(GRIDS)})")
    cols, rows = GRIDS[nodes]
    text = patient((ROOT / "deploy/config/paper-wall.toml").read_text())
    width = (cols * 1024 - (cols - 1) * 102) / 1000.0
    height = (rows * 768 - (rows - 1) * 76) / 1000.0
    text = re.sub(r"(?m)^columns = \d+", f"columns = {cols}", text)
    text = re.sub(r"(?m)^rows = \d+", f"rows = {rows}", text)
    text = re.sub(r"(?m)^width = [0-9.]+", f"width = {width}", text)
    text = re.sub(r"(?m)^height = [0-9.]+", f"height = {height}", text)
    head = text[: re.search(r"(?m)^\[\[projector\]\]", text).start()]
    projectors = "".join(
        f'[[projector]]\nid = {i}\nhost = "127.0.0.1"\ncalibration = ""\n\n' for i in range(nodes)
    )
    path = walls_dir / f"planar-{nodes}.toml"
    path.write_text(head + projectors)
    return path


def read_model_csv(path):
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            rows.append(row)
    return rows


def num(v):
    return float(v) if v not in (None, "") else None


def frame_ms_median(stats_csv):
    """Median frame time (FRAME sent to barrier release) over frames after the first."""
    per_frame = {}
    with open(stats_csv, newline="") as f:
        for row in csv.DictReader(f):
            per_frame[int(row["frame"])] = float(row["frame_ms"])
    frames = sorted(per_frame)
    use = frames[1:] if len(frames) > 1 else frames
    return statistics.median(per_frame[k] for k in use) if use else None


class Bench:
    def __init__(self, args):
        self.args = args
        self.out = Path(args.out).resolve()
        self.build = Path(args.build).resolve()
        self.master = self.build / "master/speculum-master"
        self.link_ok = master_accepts(self.master, ["--link-rate", "100M"])
        self.strategy_ok = master_accepts(self.master, ["--env-strategy", "split"])
        self.runs = {}  # config key -> list of run results
        self.messages = []

    def note(self, msg):
        log(msg)
        self.messages.append(msg)

    def config(self, factor, value, sweep=None):
        cfg = dict(BASE) | SWEEP_BASE.get(sweep, {})
        cfg[factor] = value
        if factor == "nodes":
            cfg["wall"] = "planar"
        return cfg

    def config_key(self, cfg):
        return tuple(sorted(cfg.items()))

    def cell_name(self, cfg):
        return "_".join(f"{k}-{cfg[k]}" for k in sorted(cfg))

    def run_one(self, cfg, strategy, repeat):
        run_dir = self.out / "runs" / self.cell_name(cfg) / f"{strategy}-r{repeat}"
        run_dir.mkdir(parents=True, exist_ok=True)
        cmd = [
            "bash", str(ROOT / "deploy/simulate.sh"), "--no-install",
            "--frames", str(max(self.args.frames, cfg.get("frames", 0),
                                AUTO_MIN_FRAMES if strategy == AUTO else 0)),
            "--scale", str(self.args.scale),
            "--out", str(run_dir), "--env-res", str(cfg["env_res"]),
            "--wall", str(wall_for(cfg, self.out / "walls")),
            "--threads-per-node", str(self.args.threads_per_node),
            "--master-arg", "--no-capture",
            "--master-arg", "--env-strategy", "--master-arg", strategy,
        ]
        scene = SCENES["heavy"] if cfg["env"] == "heavy" else SCENES[cfg["scene"]]
        if scene is not None:
            cmd += ["--scene", str(scene)]
        if cfg["shader"]:
            render = self.out / "walls" / f"shader-{cfg['shader']}.toml"
            render.write_text(f"[render]\nenv_shader_cost = {cfg['shader']}\n")
            cmd += ["--render", str(render)]
        if self.link_ok:
            cmd += ["--master-arg", "--link-rate", "--master-arg", str(cfg["link"])]
        env = dict(os.environ, SPECULUM_BUILD_DIR=str(self.build))
        t0 = time.time()
        if self.args.replot:
            # The run's files as an earlier bench left them under --out.
            rc = 0 if (run_dir / "model.csv").exists() else 1
        else:
            with open(run_dir / "run.log", "w") as logf:
                rc = subprocess.run(cmd, stdout=logf, stderr=subprocess.STDOUT,
                                    env=env).returncode
        model = run_dir / "model.csv"
        if rc != 0 or not model.exists():
            self.note(f"run failed (exit {rc}): {run_dir}/run.log")
            return None
        # A run that lost a node measured a smaller cluster (and strategies that need every
        # node ran as local): not this cell's strategy.
        drops = re.search(r"membership: (\d+) drops", (run_dir / "stats.txt").read_text())
        if drops and int(drops.group(1)) > 0:
            self.note(f"run left out: {drops.group(1)} node(s) dropped ({run_dir}/stats.txt)")
            return None
        rows = read_model_csv(model)
        measured = next(r for r in rows if r["kind"] == "measured")
        # What auto ran: the region method until its first decision, then each pick the master
        # logged, in order.
        picks = AUTO_PICK.findall((run_dir / "run.log").read_text(errors="replace"))
        auto_ran = []
        for p in (["region"] + [p for p, _ in picks]) if strategy == AUTO else []:
            if not auto_ran or auto_ran[-1] != p:
                auto_ran.append(p)

        def predicted(kind):
            for r in rows:
                if r["kind"] == kind and r["strategy"] == strategy and int(r["nodes"]) == cfg["nodes"]:
                    return num(r["cluster_ms"])
            return None

        result = {
            "strategy": strategy,
            "comm_ms": num(measured["comm_ms"]),
            "comm_p95_ms": num(measured["comm_p95_ms"]),
            "compute_ms": num(measured["compute_ms"]),
            "compute_p95_ms": num(measured["compute_p95_ms"]),
            "measured_ms": num(measured["cluster_ms"]) if measured["comm_ms"] != "" else None,
            "paper_ms": predicted("paper"),
            "refined_ms": predicted("refined"),
            "model_pick": measured["auto_pick"],
            "auto_ran": auto_ran,
            "e_max": num(measured.get("e_max")),
            "frame_ms": frame_ms_median(run_dir / "stats.csv"),
            "rows": rows,
        }
        log(f"  {self.cell_name(cfg)} {strategy} r{repeat}: compute {result['compute_ms']} ms, "
            f"comm {result['comm_ms']} ms, refined {result['refined_ms']} ms "
            f"({time.time() - t0:.0f} s)")
        return result

    def cells(self):
        """The sweep points to run, base first, each config once (sweeps share the base)."""
        sweeps = []
        for name, factor, values, label in SWEEPS:
            if self.args.quick:
                if name not in QUICK_SWEEPS:
                    continue
                values = QUICK_SWEEPS[name]
            if self.args.sweeps and name not in self.args.sweeps:
                continue
            if name == "link" and not self.link_ok:
                self.note("link-rate sweep skipped: speculum-master rejects --link-rate "
                          "(the token-bucket shaping has not landed in this build)")
                continue
            sweeps.append((name, factor, values, label))
        return sweeps

    def run(self):
        if not self.strategy_ok:
            raise SystemExit("bench-strategies: speculum-master rejects --env-strategy")
        if not self.link_ok:
            self.note("--link-rate not supported by this master: every run is unshaped, N is "
                      "the model's stated assumption unless the nodes measure it")
        sweeps = self.cells()
        configs = []
        for name, factor, values, _ in sweeps:
            for v in values:
                cfg = self.config(factor, v, name)
                if self.config_key(cfg) not in [self.config_key(c) for c in configs]:
                    configs.append(cfg)
        total = len(configs) * len(RUNS) * self.args.repeats
        log(f"{len(configs)} configurations x {len(RUNS)} strategies (auto included) x "
            f"{self.args.repeats} repeats = {total} runs, {self.args.frames} frames each, "
            f"scale {self.args.scale}")
        # Interleaved: every repeat runs every configuration's strategies in turn, the order
        # rotated per repeat, so drift on a shared machine spreads over all strategies alike.
        for r in range(self.args.repeats):
            for cfg in configs:
                order = RUNS[r % len(RUNS):] + RUNS[: r % len(RUNS)]
                for s in order:
                    res = self.run_one(cfg, s, r)
                    if res:
                        self.runs.setdefault(self.config_key(cfg), []).append(res)
        silent = sorted({x["strategy"] for rs in self.runs.values() for x in rs
                         if x["strategy"] in ("broadcast", "split") and x["comm_ms"] is None})
        if silent:
            self.note(f"{', '.join(silent)} ran without any exchange.* metric: the nodes of this "
                      "build exchange no faces, so those rows' measured compute is whatever the "
                      "nodes rendered, and comm is not measured")
        return sweeps, configs

    # ---- aggregation --------------------------------------------------------------------

    def cell_rows(self, cfg):
        """One row per strategy and one for auto: medians over repeats; what auto ran in its own
        runs (its last pick, the most common over repeats) and whether that was the fastest fixed
        strategy this cell measured."""
        results = self.runs.get(self.config_key(cfg), [])
        rows = []
        for s in RUNS:
            rs = [x for x in results if x["strategy"] == s]
            if not rs:
                continue

            def med(key):
                vals = [x[key] for x in rs if x[key] is not None]
                return statistics.median(vals) if vals else None

            rows.append({k: med(k) for k in ["comm_ms", "comm_p95_ms", "compute_ms",
                                             "compute_p95_ms", "measured_ms", "paper_ms",
                                             "refined_ms", "frame_ms"]} | {"strategy": s,
                                                                          "repeats": len(rs)})
        picks = collections.Counter(x["auto_ran"][-1] for x in results if x["auto_ran"])
        auto = picks.most_common(1)[0][0] if picks else ""
        switches = sorted({" > ".join(x["auto_ran"]) for x in results if x["auto_ran"]})
        fixed = [r for r in rows if r["strategy"] != AUTO and r["measured_ms"] is not None]
        best = min(fixed, key=lambda r: r["measured_ms"]) if fixed else None
        fastest = best["strategy"] if best else ""
        auto_row = next((r for r in rows if r["strategy"] == AUTO), None)
        auto_ms = auto_row["measured_ms"] if auto_row else None
        for r in rows:
            r["auto_pick"] = auto
            r["auto_ran"] = "; ".join(switches)
            r["measured_fastest"] = fastest
            r["auto_was_fastest"] = (auto == fastest) if fastest and auto else None
            r["auto_over_fastest"] = (auto_ms / best["measured_ms"]
                                      if auto_ms and best and best["measured_ms"] else None)
        return rows

    def write(self, sweeps, configs):
        fields = ["sweep", "value", "strategy", "repeats", "paper_ms", "refined_ms", "comm_ms",
                  "comm_p95_ms", "compute_ms", "compute_p95_ms", "measured_ms", "frame_ms",
                  "paper_over_measured", "refined_over_measured", "auto_pick", "auto_ran",
                  "measured_fastest", "auto_was_fastest", "auto_over_fastest"]
        table = []
        for name, factor, values, _ in sweeps:
            for v in values:
                cfg = self.config(factor, v, name)
                for r in self.cell_rows(cfg):
                    m = r["measured_ms"]
                    r["paper_over_measured"] = r["paper_ms"] / m if m and r["paper_ms"] else None
                    r["refined_over_measured"] = (r["refined_ms"] / m
                                                  if m and r["refined_ms"] else None)
                    table.append({"sweep": name, "value": v} | r)
        with open(self.out / "strategies.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            w.writeheader()
            for row in table:
                w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in fields})

        def fmt(v, p=2):
            if v is None:
                return "n/m"
            if isinstance(v, bool):
                return "yes" if v else "no"
            if isinstance(v, float):
                return f"{v:.{p}f}"
            return str(v)

        with open(self.out / "strategies.md", "w") as f:
            f.write("# Environment-map strategies: measured vs predicted\n\n")
            # The command a person runs (deploy/bench-strategies.sh adds --build itself).
            argv, shown = sys.argv[1:], []
            while argv:
                a = argv.pop(0)
                if a == "--build":
                    argv = argv[1:]
                elif a != "--replot":
                    shown.append(a)
            f.write(f"`deploy/bench-strategies.sh {' '.join(shown)}`: {self.args.frames} "
                    f"frames a run (medians over frames after the first, then over "
                    f"{self.args.repeats} interleaved repeats), scale {self.args.scale}, "
                    f"base: default dome scene, env-res 256, 100 Mbit/s, own shading, M = 6 "
                    "(the gen sweep: the mirror moving, links unlimited, at least 12 frames). "
                    "Predictions and measurements from each run's model.csv (the master's cost "
                    "model); times are ms per frame: compute = the slowest node's region + "
                    "generation CPU time, comm = what the exchange's wall time adds to it (per "
                    "frame, the most any node's compute + exchange took, less the slowest "
                    "compute); measured = comm + compute; n/m = not measured.\n\n")
            for msg in self.messages:
                f.write(f"- {msg}\n")
            f.write("\n| sweep | value | strategy | paper ms | refined ms | comm ms (p95) | "
                    "compute ms (p95) | measured ms | frame ms | paper/meas | refined/meas | "
                    "auto's pick | fastest | auto right | auto / fastest |\n")
            f.write("|" + "---|" * 15 + "\n")
            for r in table:
                f.write(f"| {r['sweep']} | {r['value']} | {r['strategy']} | "
                        f"{fmt(r['paper_ms'])} | {fmt(r['refined_ms'])} | "
                        f"{fmt(r['comm_ms'])} ({fmt(r['comm_p95_ms'])}) | "
                        f"{fmt(r['compute_ms'])} ({fmt(r['compute_p95_ms'])}) | "
                        f"{fmt(r['measured_ms'])} | {fmt(r['frame_ms'])} | "
                        f"{fmt(r['paper_over_measured'])} | {fmt(r['refined_over_measured'])} | "
                        f"{r['auto_pick']} | {r['measured_fastest']} | "
                        f"{fmt(r['auto_was_fastest'])} | {fmt(r['auto_over_fastest'])} |\n")
            f.write("\nauto's pick: the strategy `--env-strategy auto` ran last in its own run "
                    "of the cell (the most common over repeats); what it ran in order, per cell: "
                    + "; ".join(sorted({f"{r['sweep']} {r['value']}: {r['auto_ran']}"
                                        for r in table if r["auto_ran"]})) + ". auto right: "
                    "that pick is the fixed strategy the cell measured fastest; auto / fastest: "
                    "auto's measured time over the fastest fixed strategy's.\n")
            f.write("\nPlots: " + ", ".join(f"`sweep-{s[0]}.png`" for s in sweeps) + "\n")
        log(f"wrote {self.out / 'strategies.md'} and {self.out / 'strategies.csv'}")
        return table

    # ---- plots ----------------------------------------------------------------------------

    def plot(self, sweeps, table):
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            self.note("no plots: python3-matplotlib is not installed (deploy/install-deps.sh)")
            return
        colors = dict(zip(RUNS, ["tab:blue", "tab:orange", "tab:green", "tab:purple",
                                 "tab:red", "black"]))
        for name, factor, values, label in sweeps:
            fig, ax = plt.subplots(figsize=(12, 6))
            xs = list(range(len(values)))
            for s in RUNS:
                rows = {str(r["value"]): r for r in table if r["sweep"] == name
                        and r["strategy"] == s}
                for key, style, marker, what in [("measured_ms", "-", "o", "measured"),
                                                 ("refined_ms", "--", "s", "refined"),
                                                 ("paper_ms", ":", "^", "paper")]:
                    pts = [(x, rows[str(v)][key]) for x, v in zip(xs, values)
                           if str(v) in rows and rows[str(v)][key] is not None]
                    if pts:
                        ax.plot([p[0] for p in pts], [p[1] for p in pts], linestyle=style,
                                marker=marker, color=colors[s], label=f"{s} {what}")
            if name == "nodes":
                self.plot_extrapolation(ax, values)
                xs = ax.get_xticks()
            else:
                ax.set_xticks(xs)
                ax.set_xticklabels([self.tick_label(factor, v) for v in values])
            ax.set_xlabel(label)
            ax.set_ylabel("time per frame (ms): comm + slowest node's compute")
            ax.set_yscale("log")
            ax.set_title(f"Environment-map strategies across {label}\n"
                         "measured (solid, o) vs refined model (dashed, s) vs paper §5.2 "
                         "(dotted, ^)", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      borderaxespad=0.0)
            fig.tight_layout()
            path = self.out / f"sweep-{name}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            log(f"wrote {path}")

    def tick_label(self, factor, value):
        """The sweep value; for scenes also the largest e a node measured (the factor varied)."""
        if factor == "shader":
            return "scene's own" if value == 0 else f"x{value}"
        if factor != "scene":
            return str(value)
        es = [x["e_max"] for x in self.runs.get(self.config_key(self.config(factor, value)), [])
              if x["e_max"] is not None]
        return f"{value}\ne max {statistics.median(es):.4f}" if es else str(value)

    def plot_extrapolation(self, ax, values):
        """The M sweep on a log node axis, with the base run's model extrapolated to 96 nodes."""
        ax.set_xscale("log")
        # Each strategy's line comes from its own M = 6 run (its measured inputs).
        base = self.runs.get(self.config_key(self.config("nodes", 6)), [])
        colors = dict(zip(STRATEGIES, ["tab:blue", "tab:orange", "tab:green", "tab:purple",
                                       "tab:red"]))
        # Measured points were plotted at indices; redraw them at their node counts.
        for line in list(ax.get_lines()):
            xdata = [values[int(i)] for i in line.get_xdata()]
            line.set_xdata(xdata)
        for s in STRATEGIES:
            own = [x for x in base if x["strategy"] == s]
            if own:
                pts = sorted((int(r["nodes"]), float(r["cluster_ms"])) for r in own[0]["rows"]
                             if r["kind"] == "refined" and r["strategy"] == s)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], linestyle="-.",
                            color=colors[s], alpha=0.5,
                            label=f"{s} refined, extrapolated from the M=6 run")
        # The relay's copies in parallel (direct links or a threaded relay), against the
        # implemented one-after-another relay whose comm grows with M - 1.
        for s in ("broadcast", "split"):
            own = [x for x in base if x["strategy"] == s]
            if own:
                pts = sorted((int(r["nodes"]), float(r["cluster_ms"])) for r in own[0]["rows"]
                             if r["kind"] == "refined_parallel_links" and r["strategy"] == s)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], linestyle=(0, (1, 3)),
                            color=colors[s], alpha=0.6,
                            label=f"{s} refined, relay copies in parallel")
        ax.set_xticks([2, 4, 6, 8, 24, 96])
        ax.set_xticklabels(["2", "4", "6", "8", "24", "96"])
        ax.text(0.30, 0.28,
                "grows with M: relay egress ((M-1)·6E at the master's measured rate), local's work M·6E/P;\n"
                "split's per-node E·ceil(6/M) shrinks to E and stays there beyond M = 6;\n"
                "region / local_mirror_tiles: per-tile e and mirror pixels shrink with tile size",
                transform=ax.transAxes, fontsize=7, va="bottom",
                bbox=dict(facecolor="white", alpha=0.8, edgecolor="none"))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--scale", type=int, default=1, help="divide every pixel size")
    p.add_argument("--repeats", type=int, default=1, help="interleaved rounds of all strategies")
    p.add_argument("--quick", action="store_true",
                   help="scale 8, 2 frames, a subset of the sweeps (e, res, nodes)")
    p.add_argument("--sweeps", nargs="*", choices=[s[0] for s in SWEEPS],
                   help="only these sweeps: e res link env nodes gen")
    p.add_argument("--out", default=str(ROOT / "out/bench-strategies"))
    p.add_argument("--build", default=os.environ.get("SPECULUM_BUILD_DIR", str(ROOT / "build")))
    p.add_argument("--threads-per-node", type=int, default=1)
    p.add_argument("--replot", action="store_true",
                   help="run nothing: tabulate and plot the runs an earlier bench left in --out "
                        "(the same sweeps and frames)")
    args = p.parse_args()
    if args.quick:
        args.scale, args.frames = 8, 2
    Path(args.out).mkdir(parents=True, exist_ok=True)
    bench = Bench(args)
    sweeps, configs = bench.run()
    table = bench.write(sweeps, configs)
    bench.plot(sweeps, table)
    # The .md was written before the plots: refresh it if plotting added a message.
    bench.write(sweeps, configs)


if __name__ == "__main__":
    main()
