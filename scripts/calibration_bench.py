#!/usr/bin/env python3
"""The calibration benchmark of docs/calibration.md (issue 26's targets).

For each seed: a hidden machine drawn within tolerances of the datasheet
machine (the values the calibration must find, passed only to the logs'
`rig-log --set`), a rig log of the excitation path
(scenarios/calibration/excitation.toml) and one of the held-out path
(scenarios/calibration/heldout.toml) with the rig's sensors on their own
noise seeds; `imstwin calibrate` on the excitation log from the datasheet
values (scenarios/calibration/fit.toml, 8 parameters); then the held-out
log predicted by the calibrated twin (open loop on its logged commands, and
closed loop with the PID on its logged reference) and, for contrast, by
the datasheet twin. Prints markdown tables and writes DIR/bench.json.

    python3 scripts/calibration_bench.py --seeds 10 --out /tmp/calbench
    python3 scripts/calibration_bench.py --seeds 10 --nuisance --out /tmp/calbench-n

--nuisance also draws parameters the calibration does not fit (air content,
dead volumes, valve laps, viscous friction and its pressure dependence),
as a machine built to tolerance varies them too.

Targets (issue 26): bulk modulus within 5 %, seal Coulomb level within
10 %, each valve's flow gain within 3 %, the payload within 2 % (or
reported unidentifiable with the reason); the held-out path predicted
within 1.5x the stroke sensors' noise (RMS) and within 0.2 MPa on the
pressures; a 6-parameter calibration of a 12 s log under 2 minutes on
2 cores (timed on seed 1's log with scenarios/calibration/fit6.toml).
"""

import argparse
import json
import os
import random
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CAL = os.path.join(ROOT, "scenarios", "calibration")
JOINTS = ["boom", "arm", "bucket"]
RATED_FLOW = {"boom": 75.0, "arm": 75.0, "bucket": 50.0}

# The hidden machine's tolerances: stated assumptions (the datasheet gives
# none for these parts; docs/calibration.md, "The synthetic rig").
def hidden_draw(rng, nuisance):
    h = {"machine.fluid.oil_bulk_modulus_pa": 1.5e9 * rng.uniform(0.85, 1.15)}
    for j in JOINTS:
        h[f"machine.{j}.cylinder.friction.coulomb_n"] = 1500.0 * rng.uniform(0.7, 1.3)
    for j in JOINTS:
        h[f"machine.{j}.valve.rated_flow_lpm"] = RATED_FLOW[j] * rng.uniform(0.92, 1.08)
    h["payload.mass_kg"] = rng.uniform(200.0, 800.0)
    n = {}
    if nuisance:
        n["machine.fluid.air_fraction"] = 0.005 * rng.uniform(0.6, 1.4)
        for j in JOINTS:
            n[f"machine.{j}.cylinder.dead_volume_a_m3"] = 3.0e-4 * rng.uniform(0.85, 1.15)
            n[f"machine.{j}.cylinder.dead_volume_b_m3"] = 3.0e-4 * rng.uniform(0.85, 1.15)
            n[f"machine.{j}.valve.overlap_fraction"] = 0.10 * rng.uniform(0.9, 1.1)
            n[f"machine.{j}.cylinder.friction.viscous_n_s_per_m"] = 3000.0 * rng.uniform(0.7, 1.3)
            n[f"machine.{j}.cylinder.friction.coulomb_per_pa"] = 4.0e-5 * rng.uniform(0.7, 1.3)
    return h, n


TARGET = {
    "machine.fluid.oil_bulk_modulus_pa": 5.0,
    "coulomb_n": 10.0,
    "rated_flow_lpm": 3.0,
    "payload.mass_kg": 2.0,
}


def target_of(key):
    for k, v in TARGET.items():
        if key == k or key.endswith(k):
            return v
    return None


def sets(d):
    out = []
    for k, v in d.items():
        out += ["--set", f"{k}={v!r}"]
    return out


def run(cmd, log=None):
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t0
    if log:
        with open(log, "w") as f:
            f.write(p.stdout + p.stderr)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stdout}\n{p.stderr}")
    return wall


def replay_fit(exe, log, mapfile, extra, out):
    run([exe, "replay", log, "--map", mapfile, "--out-dir", out] + extra)
    with open(os.path.join(out, "fit.json")) as f:
        return json.load(f)


def prediction(fit):
    strokes = [s for s in fit["signals"] if s["signal"].endswith(".stroke")]
    press = [s for s in fit["signals"] if s["unit"] == "MPa"]
    return {
        "stroke_rmse_over_noise_max": max(s["rmse_over_noise"] for s in strokes),
        "stroke_rmse_mm_max": max(s["rmse"] for s in strokes),
        "pressure_rmse_mpa_max": max(s["rmse"] for s in press),
        "chamber_rmse_mpa_max": max(s["rmse"] for s in press if not s["signal"].startswith("supply")),
        "signals": {s["signal"]: s["rmse"] for s in fit["signals"]},
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--out", required=True)
    ap.add_argument("--imstwin", default=os.path.join(ROOT, "target", "release", "imstwin"))
    ap.add_argument("--nuisance", action="store_true")
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--fit", default=os.path.join(CAL, "fit.toml"), help="the FIT.toml of the calibrations")
    a = ap.parse_args()
    exe = a.imstwin
    os.makedirs(a.out, exist_ok=True)
    results = []
    for s in range(a.first, a.first + a.seeds):
        d = os.path.join(a.out, f"seed{s}")
        os.makedirs(d, exist_ok=True)
        rng = random.Random(1000 + s)
        hidden, nuis = hidden_draw(rng, a.nuisance)
        machine = sets(hidden) + sets(nuis)
        exc, held = os.path.join(d, "excitation.csv"), os.path.join(d, "heldout.csv")
        run([exe, "rig-log", os.path.join(CAL, "excitation.toml"), "--out", exc,
             "--map-out", os.path.join(d, "excitation.map.toml"), "--initial-average", "0.9",
             "--set", f"seed={100 + s}"] + machine)
        run([exe, "rig-log", os.path.join(CAL, "heldout.toml"), "--out", held,
             "--map-out", os.path.join(d, "heldout.map.toml"), "--initial-average", "0.9",
             "--set", f"seed={200 + s}"] + machine)
        with open(os.path.join(d, "heldout.map.toml")) as f:
            text = f.read()
        with open(os.path.join(d, "heldout-pid.map.toml"), "w") as f:
            f.write(text.replace('controller = "open-loop"', 'controller = "pid"'))
        wall = run([exe, "calibrate", exc, "--map", os.path.join(d, "excitation.map.toml"),
                    "--fit", a.fit, "--out", os.path.join(d, "calibrated.toml"),
                    "--report", os.path.join(d, "calibrate.json")], log=os.path.join(d, "calibrate.txt"))
        with open(os.path.join(d, "calibrate.json")) as f:
            cal = json.load(f)
        cal_sets = []
        for x in cal["set"]:
            cal_sets += ["--set", x]
        pred = {
            "open_loop": prediction(replay_fit(exe, held, os.path.join(d, "heldout.map.toml"), cal_sets, os.path.join(d, "pred-ol"))),
            "closed_loop_pid": prediction(replay_fit(exe, held, os.path.join(d, "heldout-pid.map.toml"), cal_sets, os.path.join(d, "pred-cl"))),
            "datasheet_open_loop": prediction(replay_fit(exe, held, os.path.join(d, "heldout.map.toml"), [], os.path.join(d, "pred-ds"))),
        }
        est = []
        for e in cal["parameters"]:
            key = e["keys"][0]
            if key not in hidden and key not in nuis:
                continue
            h = hidden.get(key, nuis.get(key))
            err = 100.0 * (e["value"] - h) / h
            est.append({"key": key, "hidden": h, "value": e["value"], "std": e["std"], "err_pct": err,
                        "target_pct": target_of(key), "identifiable": e["identifiable"], "warning": e["warning"]})
        results.append({"seed": s, "hidden": hidden, "nuisance": nuis, "estimates": est, "wall_s": wall,
                        "simulations": cal["simulations"], "termination": cal["termination"],
                        "rms_weighted_residual": cal["rms_weighted_residual"], "prediction": pred})
        print(f"seed {s}: {cal['simulations']} simulations, {wall:.1f} s; worst |err| "
              + ", ".join(f"{x['key'].split('.')[-2] if 'machine.' in x['key'] and x['key'].count('.') > 2 else x['key'].split('.')[-1]} {x['err_pct']:+.2f}%" for x in est),
              file=sys.stderr)
    timing = None
    if not a.no_timing:
        d = os.path.join(a.out, f"seed{a.first}")
        t0 = time.time()
        cpu0 = os.times()
        run([exe, "calibrate", os.path.join(d, "excitation.csv"), "--map", os.path.join(d, "excitation.map.toml"),
             "--fit", os.path.join(CAL, "fit6.toml"), "--out", os.path.join(d, "calibrated6.toml"),
             "--report", os.path.join(d, "calibrate6.json")])
        cpu1 = os.times()
        with open(os.path.join(d, "calibrate6.json")) as f:
            c6 = json.load(f)
        timing = {"wall_s": time.time() - t0,
                  "cpu_s": (cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system),
                  "simulations": c6["simulations"], "cores": os.cpu_count(), "termination": c6["termination"]}
    with open(os.path.join(a.out, "bench.json"), "w") as f:
        json.dump({"nuisance": a.nuisance, "results": results, "timing_6_parameters": timing}, f, indent=1)
    print(report(results, timing, a.nuisance))


def report(results, timing, nuisance):
    out = []
    keys = [e["key"] for e in results[0]["estimates"] if e["target_pct"] is not None]
    short = lambda k: k.replace("machine.", "").replace("cylinder.friction.", "").replace("valve.", "").replace("fluid.", "")
    out.append(f"## Recovered against hidden ({len(results)} seeds{', with nuisance parameters' if nuisance else ''})\n")
    out.append("| seed | " + " | ".join(short(k) for k in keys) + " |")
    out.append("|---" * (len(keys) + 1) + "|")
    for r in results:
        cells = []
        for e in [e for e in r["estimates"] if e["key"] in keys]:
            flag = "" if e["target_pct"] is None or abs(e["err_pct"]) <= e["target_pct"] else " ✗"
            cells.append(f"{e['hidden']:.4g} → {e['value']:.4g} ({e['err_pct']:+.2f} %){flag}")
        out.append(f"| {r['seed']} | " + " | ".join(cells) + " |")
    out.append("\n| parameter | target | mean abs error | largest abs error | seeds within target | within 2 std |")
    out.append("|---|---|---|---|---|---|")
    allkeys = [e["key"] for e in results[0]["estimates"]]
    for i, k in enumerate(allkeys):
        errs = [abs(r["estimates"][i]["err_pct"]) for r in results]
        tgt = results[0]["estimates"][i]["target_pct"]
        inside = sum(1 for e in errs if tgt is None or e <= tgt)
        cover = sum(1 for r in results if abs(r["estimates"][i]["value"] - r["estimates"][i]["hidden"]) <= 2 * r["estimates"][i]["std"])
        out.append(f"| {short(k)} | {'-' if tgt is None else str(tgt) + ' %'} | {sum(errs)/len(errs):.3f} % | {max(errs):.3f} % | {'-' if tgt is None else inside}/{len(errs)} | {cover}/{len(errs)} |")
    warn = [(r["seed"], e["key"], e["warning"]) for r in results for e in r["estimates"] if e["warning"]]
    if warn:
        out.append("\nWarnings: " + "; ".join(f"seed {s} {short(k)}: {w}" for s, k, w in warn))
    out.append("\n## Held-out path predicted (RMS over the 13 s log)\n")
    out.append("| seed | open loop: stroke RMS / noise (worst joint) | open loop: worst pressure RMS [MPa] | PID closed loop: stroke RMS / noise | PID closed loop: worst chamber RMS [MPa] | datasheet twin, open loop: stroke / noise, pressure [MPa] |")
    out.append("|---|---|---|---|---|---|")
    for r in results:
        p = r["prediction"]
        ol, cl, ds = p["open_loop"], p["closed_loop_pid"], p["datasheet_open_loop"]
        out.append(f"| {r['seed']} | {ol['stroke_rmse_over_noise_max']:.2f} | {ol['pressure_rmse_mpa_max']:.4f} | "
                   f"{cl['stroke_rmse_over_noise_max']:.2f} | {cl['chamber_rmse_mpa_max']:.4f} | "
                   f"{ds['stroke_rmse_over_noise_max']:.1f}, {ds['pressure_rmse_mpa_max']:.3f} |")
    ok_s = sum(1 for r in results if r["prediction"]["open_loop"]["stroke_rmse_over_noise_max"] <= 1.5)
    ok_p = sum(1 for r in results if r["prediction"]["open_loop"]["pressure_rmse_mpa_max"] <= 0.2)
    out.append(f"\nOpen-loop prediction within 1.5x the stroke noise on {ok_s}/{len(results)} seeds, within 0.2 MPa on every pressure on {ok_p}/{len(results)}.")
    walls = [r["wall_s"] for r in results]
    out.append(f"\n8-parameter calibrations: {min(walls):.1f} .. {max(walls):.1f} s wall, "
               f"{min(r['simulations'] for r in results)} .. {max(r['simulations'] for r in results)} simulations.")
    if timing:
        out.append(f"6-parameter calibration (fit6.toml, seed {results[0]['seed']}'s 12 s log): {timing['wall_s']:.1f} s wall, "
                   f"{timing['cpu_s']:.1f} s CPU, {timing['simulations']} simulations on {timing['cores']} cores ({timing['termination']}).")
    return "\n".join(out)


if __name__ == "__main__":
    main()
