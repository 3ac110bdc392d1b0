#!/usr/bin/env python3
"""The held-out evaluation of issue 21's "Done when" (docs/heldout.md).

Runs every scenario of scenarios/heldout/ (never tuned on) under C1, the
PID and the two C2 readings on the same seeds, and prints per file:

- the true MAE per joint, mean and 95 % t-interval over the seeds, C1 and
  PID, the paired C1 / PID ratio, and the verdict of the criteria (C1's
  joint-mean MAE no worse than the PID's, no joint worse than 1.5x);
- C1's funnel violations (all, and outside its own saturation), the time
  the pump's flow was shared, the ledgers' closure (hydraulic and
  mechanical balance errors, coupling error);
- the C2 readings' true MAE (reported as they are);

then C1's flat-ground MAE over ten as-built machines against the exact
datasheet machine (`machine.build = "datasheet"`).

Usage: scripts/heldout_eval.py [--seeds N] [--jobs J] [--bin PATH]
       [--files a.toml,b.toml] [--machines N] [--skip-machines] [--skip-files]
Exit code 1 when a criterion fails, so the script can gate a change.
"""

import argparse
import concurrent.futures as cf
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELDOUT = os.path.join(ROOT, "scenarios", "heldout")
JOINTS = ["boom", "arm", "bucket"]
# Two-sided 95 % Student-t quantiles, df = 1..30 (the table of src/stats.rs).
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
        2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
        2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]
MAE_RATIO_MEAN = 1.0   # C1's joint-mean true MAE / the PID's, at most
MAE_RATIO_JOINT = 1.5  # C1's true MAE / the PID's on any joint, at most
LEDGER = 1.0e-3        # |balance error| of both ledgers, at most


def interval(x):
    n = len(x)
    m = sum(x) / n
    if n < 2:
        return m, float("nan")
    sd = math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1))
    t = T975[n - 2] if n - 1 <= 30 else 1.96
    return m, t * sd / math.sqrt(n)


def fmt(mi, digits=4):
    m, h = mi
    if math.isnan(h):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {h:.{digits}f}"


# The pump's flow is shared when it runs at full displacement: the default
# SYDFEE-71 at 1500 rpm, 106.5 L/min (the held-out files keep the default
# pump); within 1.5 % of it counts as saturated.
PUMP_MAX_LPM = 71.0 * 1500.0 / 1000.0
PUMP_SATURATED_LPM = 0.985 * PUMP_MAX_LPM


def violations_outside_pump_saturation(binary, mcap, workdir):
    """Per joint: the controller's funnel violations (its own counter, /control)
    that happened at ticks where the pump was not at full flow (/hydraulics/supply)."""
    csv_dir = os.path.join(workdir, "csv")
    subprocess.run([binary, "export", mcap, "--format", "csv", "--out", csv_dir],
                   capture_output=True, check=True)
    with open(os.path.join(csv_dir, "hydraulics.supply.csv")) as f:
        supply = {r["t_s"]: float(r["q_pump_lpm"]) for r in csv.DictReader(f)}
    out = {}
    for j in JOINTS:
        n, prev = 0, 0.0
        with open(os.path.join(csv_dir, f"control.{j}.csv")) as f:
            for r in csv.DictReader(f):
                v = float(r["funnel_violations"])
                if v > prev and supply.get(r["t_s"], 0.0) < PUMP_SATURATED_LPM:
                    n += int(v - prev)
                prev = v
        out[j] = n
    return out


def run(binary, scenario, controller, seed, extra, log=False):
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "m.json")
        cmd = [binary, "run", scenario, "--controller", controller, "--quiet",
               "--metrics", out, "--set", f"seed={seed}", "--set", "snapshots.times=[]"]
        cmd += [a for s in extra for a in ("--set", s)]
        if log:
            cmd += ["--out", os.path.join(d, "run.mcap")]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}\n{p.stderr}")
        with open(out) as f:
            m = json.load(f)
        if log:
            m["violations_pump_free"] = violations_outside_pump_saturation(
                binary, os.path.join(d, "run.mcap"), d)
        return m


def run_all(binary, jobs, tasks):
    """tasks: {key: (scenario, controller, seed, extra)} -> {key: metrics}"""
    with cf.ThreadPoolExecutor(max_workers=jobs) as ex:
        futs = {k: ex.submit(run, binary, *v) for k, v in tasks.items()}
        return {k: f.result() for k, f in futs.items()}


def base_seed(path):
    for line in open(path):
        s = line.split("#")[0].strip()
        if s.startswith("seed"):
            return int(s.split("=")[1])
    return 0


def evaluate_file(binary, jobs, path, seeds, controllers):
    s0 = base_seed(path)
    tasks = {(c, k): (path, c, s0 + k, [], c == "c1") for c in controllers for k in range(seeds)}
    res = run_all(binary, jobs, tasks)
    name = os.path.basename(path)
    ok = True
    lines = [f"### {name} ({seeds} seeds from {s0})", ""]
    lines.append("| joint | C1 true MAE [deg] | PID true MAE [deg] | C1 / PID (paired) | "
                 "C1 violations: all (pump not saturated) | c2 true MAE | c2-matched true MAE |")
    lines.append("|---|---|---|---|---|---|---|")
    mean_c1 = [0.0] * seeds
    mean_pid = [0.0] * seeds
    for j in JOINTS:
        c1 = [res[("c1", k)]["joints"][j]["mae_deg"] for k in range(seeds)]
        pid = [res[("pid", k)]["joints"][j]["mae_deg"] for k in range(seeds)]
        ratio = [a / b for a, b in zip(c1, pid)]
        for k in range(seeds):
            mean_c1[k] += c1[k] / len(JOINTS)
            mean_pid[k] += pid[k] / len(JOINTS)
        viol = [res[("c1", k)]["joints"][j]["funnel_violations"] for k in range(seeds)]
        out = [res[("c1", k)]["violations_pump_free"][j] for k in range(seeds)]
        c2 = [res[("c2", k)]["joints"][j]["mae_deg"] for k in range(seeds)] if "c2" in controllers else None
        c2m = ([res[("c2-matched", k)]["joints"][j]["mae_deg"] for k in range(seeds)]
               if "c2-matched" in controllers else None)
        r = interval(ratio)
        verdict = "" if r[0] <= MAE_RATIO_JOINT else " **FAIL**"
        ok &= r[0] <= MAE_RATIO_JOINT
        if sum(out) > 0:
            ok = False
            verdict += " **VIOLATIONS**"
        lines.append(
            f"| {j} | {fmt(interval(c1))} | {fmt(interval(pid))} | {fmt(r, 2)}{verdict} | "
            f"{sum(viol)} ({sum(out)}) | {fmt(interval(c2)) if c2 else '-'} | "
            f"{fmt(interval(c2m)) if c2m else '-'} |")
    rm = interval([a / b for a, b in zip(mean_c1, mean_pid)])
    ok &= rm[0] <= MAE_RATIO_MEAN
    lines.append(f"| mean | {fmt(interval(mean_c1))} | {fmt(interval(mean_pid))} | {fmt(rm, 2)}"
                 f"{'' if rm[0] <= MAE_RATIO_MEAN else ' **FAIL**'} | | | |")
    led = []
    for c in ("c1", "pid"):
        hyd = max(abs(res[(c, k)]["energy"]["balance_error"]) for k in range(seeds))
        mech = max(abs(res[(c, k)]["mechanical"]["balance_error"]) for k in range(seeds))
        coup = max(abs(res[(c, k)]["mechanical"]["coupling_error"]) for k in range(seeds))
        sat = max(res[(c, k)]["energy"]["supply_saturated_s"] for k in range(seeds))
        good = hyd <= LEDGER and mech <= LEDGER
        ok &= good
        led.append(f"{c}: |hydraulic| {hyd:.1e}, |mechanical| {mech:.1e}, |coupling| {coup:.1e}, "
                   f"pump shared {sat:.2f} s{'' if good else ' **LEDGER**'}")
    lines.append("")
    lines.append("Ledgers (worst seed): " + "; ".join(led))
    lines.append("")
    return ok, "\n".join(lines)


def machines(binary, jobs, n, seeds):
    """C1 on flat ground: n as-built machines (seeds 1..n, the machine and the
    noise drawn from the seed) against the datasheet machine on the same seeds."""
    fg = os.path.join(ROOT, "scenarios", "flat-ground.toml")
    tasks = {}
    for k in range(n):
        tasks[("built", k)] = (fg, "c1", 1 + k, ["machine.build=as-built"])
        tasks[("exact", k)] = (fg, "c1", 1 + k, ["machine.build=datasheet"])
    res = run_all(binary, jobs, tasks)
    lines = [f"### C1 on flat ground: {n} as-built machines against the datasheet machine (seeds 1..{n})",
             "",
             "| joint | as-built MAE [deg] | datasheet MAE [deg] | ratio (paired) | worst ratio |",
             "|---|---|---|---|---|"]
    ok = True
    for j in JOINTS + ["mean"]:
        def get(key, k):
            js = res[(key, k)]["joints"]
            if j == "mean":
                return sum(js[x]["mae_deg"] for x in JOINTS) / len(JOINTS)
            return js[j]["mae_deg"]
        b = [get("built", k) for k in range(n)]
        e = [get("exact", k) for k in range(n)]
        r = [x / y for x, y in zip(b, e)]
        good = interval(r)[0] <= 1.3
        ok &= good
        lines.append(f"| {j} | {fmt(interval(b))} | {fmt(interval(e))} | {fmt(interval(r), 2)}"
                     f"{'' if good else ' **FAIL**'} | {max(r):.2f} |")
    lines.append("")
    return ok, "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "imstwin"))
    ap.add_argument("--files", default="")
    ap.add_argument("--controllers", default="c1,pid,c2,c2-matched")
    ap.add_argument("--machines", type=int, default=10)
    ap.add_argument("--skip-machines", action="store_true")
    ap.add_argument("--skip-files", action="store_true")
    a = ap.parse_args()
    files = ([os.path.join(HELDOUT, f) if not os.path.isabs(f) and not os.path.exists(f) else f
              for f in a.files.split(",")] if a.files else
             sorted(os.path.join(HELDOUT, f) for f in os.listdir(HELDOUT) if f.endswith(".toml")))
    controllers = a.controllers.split(",")
    ok = True
    print(f"## Held-out evaluation ({a.seeds} seeds, 95 % t-intervals)\n")
    for f in ([] if a.skip_files else files):
        good, text = evaluate_file(a.bin, a.jobs, f, a.seeds, controllers)
        ok &= good
        print(text, flush=True)
    if not a.skip_machines:
        good, text = machines(a.bin, a.jobs, a.machines, a.seeds)
        ok &= good
        print(text)
    print("all criteria hold" if ok else "SOME CRITERIA FAIL")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
