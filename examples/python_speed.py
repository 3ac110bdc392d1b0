"""Speed of the Python paths (issue 16's figures), on flat ground.

1. Real-time factor of a trivial Python controller (valves closed) at the
   scenario's 100 Hz control rate, against the built-in `open-loop` and
   `c1`: the difference is the cost of crossing into Python at each tick.
2. Control periods per second through the step API: `imstwin.Sim` (dict
   observations) and the Gymnasium env `imstwin/Excavator-v0` (numpy
   observations, reward), with a proportional policy on the observation
   (numpy, a few operations a step) so that the valves move.

One core: the twin is single-threaded and the GIL is held by the Python
loop (the physics steps release it). Run:

    python3 examples/python_speed.py [repeats]
"""

import sys
import time
from pathlib import Path

import numpy as np

import imstwin

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "flat-ground.toml"


class Trivial:
    name = "trivial"

    def reset(self, joint, nominal):
        pass

    def tick(self, joint, measurement, reference):
        return (0.0, 0.0)


def realtime(repeats):
    hz = 1.0 / imstwin.load(SCENARIO)["sim"]["control_dt"]
    for c in [Trivial(), "open-loop", "c1"]:
        best = max(imstwin.run(SCENARIO, c)["realtime_factor"] for _ in range(repeats))
        name = c if isinstance(c, str) else c.name + " (Python)"
        print(f"run   {name:<26} best of {repeats}: {best:6.0f}x real time (control at {hz:.0f} Hz)")


def sim_rate(repeats):
    sim = imstwin.Sim(SCENARIO)
    best = 0.0
    for k in range(repeats):
        sim.reset(k)
        n, t0 = 0, time.perf_counter()
        while not sim.done:
            sim.step([0.0] * 6)
            n += 1
        best = max(best, n / (time.perf_counter() - t0))
    print(f"Sim   closed valves              best of {repeats}: {best:6.0f} control periods/s")


def env_rate(repeats):
    import imstwin.gym

    env = imstwin.gym.ExcavatorEnv(SCENARIO)
    n_j = len(env.joints)
    k_obs = len(imstwin.gym.OBS_JOINT)
    err = [i * k_obs + imstwin.gym.OBS_JOINT.index("error_mm") for i in range(n_j)]
    for label, policy in [
        ("zero action", lambda obs: np.zeros(2 * n_j, np.float32)),
        # u = +-k e on both ports: a proportional policy [1/mm].
        ("P policy (numpy)", lambda obs: np.clip(np.repeat(0.05 * obs[err], 2) * np.tile([1.0, -1.0], n_j), -1, 1).astype(np.float32)),
    ]:
        best = 0.0
        for k in range(repeats):
            obs, _ = env.reset(seed=k)
            n, done, t0 = 0, False, time.perf_counter()
            while not done:
                obs, r, term, trunc, _ = env.step(policy(obs))
                n += 1
                done = term or trunc
            best = max(best, n / (time.perf_counter() - t0))
        mae = env.metrics()["joints"]["arm"]["mae_deg"]
        print(f"gym   {label:<26} best of {repeats}: {best:6.0f} control periods/s ({best * env.sim.control_dt_s:.0f}x real time; arm MAE {mae:.2f} deg)")


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    realtime(repeats)
    sim_rate(repeats)
    env_rate(repeats)


if __name__ == "__main__":
    main()
