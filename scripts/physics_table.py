#!/usr/bin/env python3
"""Every shipped scenario under c1 and pid, seeds 1-3: MAE per joint, both
ledger balances, coupling_error, peak chamber pressures. Prints a table and
writes the raw metrics under OUT/ (docs/hydraulics.md, "Coupling" and
"End stops" quote its output).

    python3 scripts/physics_table.py OUT [--bin target/release/imstwin] [--set KEY=VALUE ...]
"""
import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = [
    "flat-ground.toml",
    "complex.toml",
    "dig-cycle.toml",
    "saturation.toml",
    "paper/flat-ground.toml",
    "paper/complex.toml",
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/imstwin"))
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--controllers", default="c1,pid")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for s in SCENARIOS:
        for c in a.controllers.split(","):
            for seed in a.seeds.split(","):
                name = f"{s.replace('/', '_')[:-5]}_{c}_{seed}.json"
                path = os.path.join(a.out, name)
                cmd = [a.bin, "run", os.path.join(ROOT, "scenarios", s), "--controller", c,
                       "--metrics", path, "--quiet", "--set", f"seed={seed}",
                       "--set", "snapshots.times=[]"]
                for kv in a.set:
                    cmd += ["--set", kv]
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode != 0:
                    print(f"{s} {c} {seed}: exit {r.returncode}: {r.stderr.strip()[:300]}")
                    continue
                m = json.load(open(path))
                j = m["joints"]
                rows.append((s, c, seed, j["boom"]["mae_deg"], j["arm"]["mae_deg"],
                             j["bucket"]["mae_deg"], m["energy"]["balance_error"],
                             m["mechanical"]["balance_error"], m["mechanical"]["coupling_error"]))
    print(f"{'scenario':24} {'ctrl':4} {'seed':4} {'boom':>8} {'arm':>8} {'bucket':>8} "
          f"{'hyd bal':>10} {'mech bal':>10} {'coupling':>10}")
    for r in rows:
        print(f"{r[0]:24} {r[1]:4} {r[2]:4} {r[3]:8.4f} {r[4]:8.4f} {r[5]:8.4f} "
              f"{r[6]:10.2e} {r[7]:10.2e} {r[8]:10.2e}")


if __name__ == "__main__":
    sys.exit(main())
