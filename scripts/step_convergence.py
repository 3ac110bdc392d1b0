#!/usr/bin/env python3
"""Step convergence of every shipped closed-loop scenario (docs/hydraulics.md,
"Convergence at the shipped step"): each controller's MAE per joint and the
pump energy at the shipped step against a quarter of it (the hydraulic
sub-step with it), paired by seed, mean of the relative change with its 95 %
interval (Student t).

    python3 scripts/step_convergence.py [--seeds 12] [--coarse 0.001] [--fine 0.00025]
        [--controllers pid,c1,c2] [--set KEY=VALUE ...] [--bin target/release/imstwin]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = ["flat-ground.toml", "complex.toml", "dig-cycle.toml"]
# Two-sided 95 % Student t quantiles by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
       9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131}


def run(binary, scenario, controller, seed, dt, extra, out):
    sub = min(dt, 0.0005)
    cmd = [binary, "run", os.path.join(ROOT, "scenarios", scenario), "--controller", controller,
           "--metrics", out, "--quiet", "--set", f"seed={seed}", "--set", "snapshots.times=[]",
           "--set", f"sim.physics_dt={dt}", "--set", f"sim.hydraulic_substep={sub}"]
    for kv in extra:
        cmd += ["--set", kv]
    subprocess.run(cmd, check=True, capture_output=True)
    return json.load(open(out))


def interval(xs):
    m = statistics.mean(xs)
    if len(xs) < 2:
        return m, float("nan")
    return m, T95.get(len(xs) - 1, 1.96) * statistics.stdev(xs) / len(xs) ** 0.5


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--coarse", type=float, default=0.001)
    ap.add_argument("--fine", type=float, default=0.00025)
    ap.add_argument("--controllers", default="pid,c1,c2")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/imstwin"))
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="imstwin-conv-")
    print(f"| scenario | ctrl | boom MAE | arm MAE | bucket MAE | pump energy |")
    print("|---|---|---|---|---|---|")
    for s in SCENARIOS:
        for c in a.controllers.split(","):
            rel = {k: [] for k in ["boom", "arm", "bucket", "pump"]}
            for seed in range(1, a.seeds + 1):
                m1 = run(a.bin, s, c, seed, a.coarse, a.set, os.path.join(tmp, "c.json"))
                m2 = run(a.bin, s, c, seed, a.fine, a.set, os.path.join(tmp, "f.json"))
                for j in ["boom", "arm", "bucket"]:
                    rel[j].append(100 * (m1["joints"][j]["mae_deg"] / m2["joints"][j]["mae_deg"] - 1))
                rel["pump"].append(100 * (m1["energy"]["pump_j"] / m2["energy"]["pump_j"] - 1))
            cells = []
            for k in ["boom", "arm", "bucket", "pump"]:
                m, h = interval(rel[k])
                cells.append(f"{m:+.2f} ± {h:.2f} %")
            print(f"| {s[:-5]} | {c} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    sys.exit(main())
