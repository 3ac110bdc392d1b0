#!/usr/bin/env python3
"""The calibration of docs/reproduction.md as a rerunnable recipe: how the
rig's sensor band is read and its I/O latency, fitted on C1's six Table 1
cells (flat ground, the measured signal: boom and arm MAE, STD of |e|,
ITAE; Li & Qi 2025), and nothing else.

Grid: noise shape {Gaussian with the band as 3 sigma, uniform over the
band} x latency {10, 20} ms x seal Coulomb force {1, 1.5} x 1500 N; each
cell is C1 on scenarios/paper/flat-ground.toml over `--seeds` seeds (1..N,
the scenario's seed and the next ones, as `compare --seeds`); objective the
sum over the six cells of ln(twin / paper)^2 of the seed means. Prints
every grid cell, best first, and writes the per-seed metrics to --out.

    python3 scripts/reproduction_calibration.py --seeds 5 --out /tmp/repro-cal

Why a grid and not `imstwin calibrate`: the paper publishes summary
statistics of its rig, not a log of it, and one of the three choices (how a
datasheet's +- band is read) is not a number; `calibrate` fits a replay to
a log (docs/calibration.md).
"""

import argparse
import concurrent.futures as cf
import itertools
import json
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIO = os.path.join(ROOT, "scenarios", "paper", "flat-ground.toml")
# Li & Qi 2025, Table 1, C1 (deg, deg, deg s).
PAPER = {
    ("boom", "mae"): 0.03, ("boom", "std"): 0.02, ("boom", "itae"): 1.5,
    ("arm", "mae"): 0.05, ("arm", "std"): 0.03, ("arm", "itae"): 2.1,
}
METRIC = {"mae": "measured_mae_deg", "std": "measured_std_abs_deg", "itae": "measured_itae_deg_s"}
SHAPES = [("gaussian3_sigma", "Gaussian 3 sigma"), ("uniform", "uniform")]
LATENCIES = [0.01, 0.02]
SEALS = [1.0, 1.5]


def one(exe, out, shape, latency, seal, seed):
    path = os.path.join(out, f"{shape}-{int(latency * 1000)}ms-{seal}x-seed{seed}.json")
    sets = [f"sensors.noise_shape={shape}", f"sensors.latency_s={latency}", f"seed={seed}",
            "snapshots.times=[]"]
    for j in ("boom", "arm", "bucket"):
        sets.append(f"machine.{j}.cylinder.friction.coulomb_n={1500.0 * seal}")
    cmd = [exe, "run", SCENARIO, "--controller", "c1", "--quiet", "--metrics", path]
    for s in sets:
        cmd += ["--set", s]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{p.stderr}")
    with open(path) as f:
        return json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", required=True)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--imstwin", default=os.path.join(ROOT, "target", "release", "imstwin"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cells = list(itertools.product(SHAPES, LATENCIES, SEALS))
    jobs = {}
    with cf.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        for (shape, _), lat, seal in cells:
            for seed in range(1, a.seeds + 1):
                jobs[(shape, lat, seal, seed)] = ex.submit(one, a.imstwin, a.out, shape, lat, seal, seed)
    rows = []
    for (shape, label), lat, seal in cells:
        ms = [jobs[(shape, lat, seal, s)].result() for s in range(1, a.seeds + 1)]
        ratio = {}
        for (joint, m), paper in PAPER.items():
            mean = sum(x["joints"][joint][METRIC[m]] for x in ms) / len(ms)
            ratio[(joint, m)] = mean / paper
        objective = sum(math.log(r) ** 2 for r in ratio.values())
        rows.append((objective, label, lat, seal, ratio))
    rows.sort(key=lambda r: r[0])
    print(f"C1 on scenarios/paper/flat-ground.toml, {a.seeds} seeds per cell; ratios twin / paper "
          "(measured signal), objective sum of ln(ratio)^2 over the six cells\n")
    print("| reading | latency | seal | objective | boom MAE / STD / ITAE ratio | arm MAE / STD / ITAE ratio |")
    print("|---|---|---|---|---|---|")
    for obj, label, lat, seal, r in rows:
        b = " / ".join(f"{r[('boom', m)]:.2f}" for m in ("mae", "std", "itae"))
        c = " / ".join(f"{r[('arm', m)]:.2f}" for m in ("mae", "std", "itae"))
        print(f"| {label} | {int(lat * 1000)} ms | {seal}x | {obj:.3f} | {b} | {c} |")
    with open(os.path.join(a.out, "grid.json"), "w") as f:
        json.dump([{"objective": o, "reading": l, "latency_s": t, "seal": s,
                    "ratios": {f"{j}.{m}": v for (j, m), v in r.items()}} for o, l, t, s, r in rows], f, indent=1)


if __name__ == "__main__":
    main()
