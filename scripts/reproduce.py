#!/usr/bin/env python3
"""The reproduction of Li & Qi 2025 (docs/reproduction.md), as commands.

    python3 scripts/reproduce.py table1 [--seeds 10] [--write] [--set KEY=VALUE ...]
    python3 scripts/reproduce.py calibration [--seeds 5] [--set KEY=VALUE ...]

`table1` runs scenarios/paper/flat-ground.toml under c1, c2 (the paper's
C2) and c2-literal on seeds 1..N, prints the paper's Table 1 cells (measured
MAE, STD of |e|, ITAE of boom and arm) as mean +- 95 % t-interval with the
ratio to the paper, and the C1-over-C2 improvement per reading, paired per
seed. With `--write` it stores the intervals in tests/data/paper-table1.json,
the one place the reproduction guard (tests/reproduction.rs) takes its bands
from; docs/reproduction.md quotes the same numbers (the guard checks that).

`calibration` prints every cell of the calibration grid: sensor band read as
Gaussian (band = 3 sigma) or uniform, latency 10 or 20 ms, seal Coulomb force
1 or 1.5 x 1500 N; C1 on flat ground, N seeds each; objective = the sum over
the six C1 cells of Table 1 of ln(twin / paper)^2, sorted by it.

`--set` passes scenario overrides to every run (for instance
`--set machine.build="datasheet"` to pin a plant) and is recorded in the
JSON, so that the guard runs what the bands were made on. The binary is
target/release/imstwin, or $IMSTWIN.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("IMSTWIN", os.path.join(ROOT, "target", "release", "imstwin"))
FLAT = os.path.join("scenarios", "paper", "flat-ground.toml")
BANDS = os.path.join(ROOT, "tests", "data", "paper-table1.json")

# Li & Qi 2025, Table 1 (flat ground): MAE [deg], STD [deg], ITAE [deg s].
PAPER = {
    ("boom", "c1"): (0.03, 0.02, 1.5),
    ("boom", "c2"): (0.11, 0.08, 8.2),
    ("arm", "c1"): (0.05, 0.03, 2.1),
    ("arm", "c2"): (0.15, 0.10, 12.5),
}
# The paper's C1-over-C2 improvement [%]: MAE, STD, ITAE.
PAPER_GAIN = {"boom": (73, 75, 82), "arm": (67, 70, 83)}
METRICS = ("measured_mae_deg", "measured_std_abs_deg", "measured_itae_deg_s")
LABELS = ("MAE [deg]", "STD of |e| [deg]", "ITAE [deg s]")
DIGITS = (4, 4, 3)
JOINTS = ("boom", "arm")
# Two-sided 95 % Student t quantiles, df = 1..30.
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
        2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
        2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def interval(xs):
    """Mean, sample standard deviation and 95 % t half-width."""
    n = len(xs)
    mean = sum(xs) / n
    if n < 2:
        return mean, 0.0, 0.0
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    t = T975[min(n - 1, len(T975)) - 1]
    return mean, sd, t * sd / math.sqrt(n)


def run(controller, seed, sets, scenario=FLAT):
    """One run's metrics JSON (no MCAP)."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "m.json")
        cmd = [BIN, "run", scenario, "--controller", controller, "--quiet",
               "--metrics", out, "--set", f"seed={seed}"]
        for s in sets:
            cmd += ["--set", s]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"{' '.join(cmd)}: exit {p.returncode}\n{p.stderr}")
        with open(out) as f:
            return json.load(f)


def table1(args):
    seeds = list(range(1, args.seeds + 1))
    controllers = ("c1", "c2", "c2-literal")
    runs = {c: [run(c, s, args.set) for s in seeds] for c in controllers}
    cells = []
    print(f"Table 1, flat ground, measured signal, seeds {seeds[0]}..{seeds[-1]} (mean ± 95 % t-interval)")
    if args.set:
        print(f"overrides: {' '.join(args.set)}")
    print()
    print("| joint | controller | " + " | ".join(f"{l} (twin / paper = ratio)" for l in LABELS) + " |")
    print("|---|---|---|---|---|")
    for j in JOINTS:
        for c in controllers:
            paper = PAPER[(j, "c1" if c == "c1" else "c2")]
            row = []
            for k, metric in enumerate(METRICS):
                xs = [m["joints"][j][metric] for m in runs[c]]
                mean, sd, hw = interval(xs)
                d = DIGITS[k]
                row.append(f"{mean:.{d}f} ± {hw:.{d}f} / {paper[k]} = **{mean / paper[k]:.2f}**")
                cells.append({"joint": j, "controller": c, "metric": metric,
                              "mean": round(mean, 6), "sd": round(sd, 6),
                              "half_width": round(hw, 6), "n": len(xs),
                              "digits": d, "paper": paper[k]})
            print(f"| {j} | {c} | " + " | ".join(row) + " |")
    print()
    print("C1's improvement over each C2 reading, paired per seed: 100 (1 - c1 / c2) [%]")
    print()
    print("| joint | reading | " + " | ".join(f"{l} twin [%] (paper)" for l in ("MAE", "STD of |e|", "ITAE")) + " |")
    print("|---|---|---|---|---|")
    for j in JOINTS:
        for c in ("c2", "c2-literal"):
            row = []
            for k, metric in enumerate(METRICS):
                g = [100.0 * (1.0 - a["joints"][j][metric] / b["joints"][j][metric])
                     for a, b in zip(runs["c1"], runs[c])]
                mean, _, hw = interval(g)
                row.append(f"{mean:.1f} ± {hw:.1f} ({PAPER_GAIN[j][k]})")
            print(f"| {j} | {c} | " + " | ".join(row) + " |")
    if args.write:
        data = {
            "what": "Table 1 of docs/reproduction.md: the twin's measured MAE, STD of |e| and ITAE of "
                    "boom and arm under c1, c2 and c2-literal on scenarios/paper/flat-ground.toml, "
                    "mean, sample sd and 95 % t half-width over the seeds. Written by "
                    "`python3 scripts/reproduce.py table1 --write`; read by tests/reproduction.rs.",
            "scenario": FLAT,
            "set": args.set,
            "seeds": seeds,
            "cells": cells,
        }
        with open(BANDS, "w") as f:
            json.dump(data, f, indent=1)
            f.write("\n")
        print(f"\nwrote {os.path.relpath(BANDS, ROOT)}")


def calibration(args):
    seeds = list(range(1, args.seeds + 1))
    rows = []
    for shape in ("gaussian3_sigma", "uniform"):
        for latency in (0.01, 0.02):
            for seal in (1.0, 1.5):
                sets = list(args.set) + [f"sensors.noise_shape=\"{shape}\"",
                                         f"sensors.latency_s={latency}"]
                for j in ("boom", "arm", "bucket"):
                    sets.append(f"machine.{j}.cylinder.friction.coulomb_n={1500.0 * seal}")
                ms = [run("c1", s, sets) for s in seeds]
                ratios = {}
                obj = 0.0
                for j in JOINTS:
                    for k, metric in enumerate(METRICS):
                        mean = sum(m["joints"][j][metric] for m in ms) / len(ms)
                        r = mean / PAPER[(j, "c1")][k]
                        ratios[(j, k)] = r
                        obj += math.log(r) ** 2
                rows.append((obj, shape, latency, seal, ratios))
    rows.sort(key=lambda r: r[0])
    print(f"Calibration grid: C1, flat ground, seeds {seeds[0]}..{seeds[-1]}; objective = sum over the six cells of ln(twin/paper)^2")
    if args.set:
        print(f"overrides: {' '.join(args.set)}")
    print()
    print("| reading | latency | seal | objective | boom MAE / STD / ITAE ratio | arm MAE / STD / ITAE ratio |")
    print("|---|---|---|---|---|---|")
    for obj, shape, latency, seal, r in rows:
        name = "Gaussian 3 sigma" if shape == "gaussian3_sigma" else "uniform"
        b = " / ".join(f"{r[('boom', k)]:.2f}" for k in range(3))
        a = " / ".join(f"{r[('arm', k)]:.2f}" for k in range(3))
        print(f"| {name} | {latency * 1e3:.0f} ms | {seal:g}x | {obj:.3f} | {b} | {a} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("table1", help="Table 1 intervals (and the guard's bands with --write)")
    t.add_argument("--seeds", type=int, default=10)
    t.add_argument("--write", action="store_true")
    t.add_argument("--set", action="append", default=[])
    c = sub.add_parser("calibration", help="every cell of the calibration grid")
    c.add_argument("--seeds", type=int, default=5)
    c.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    if args.cmd == "table1":
        if args.seeds < 2:
            sys.exit("--seeds: at least 2 (an interval needs two)")
        table1(args)
    else:
        if args.seeds < 1:
            sys.exit("--seeds: at least 1")
        calibration(args)


if __name__ == "__main__":
    main()
