"""Speed of the vector env against the single env (steps per second of
control periods), on flat ground.

    python3 examples/vector_speed.py [num_envs] [steps] [repeats]

`imstwin.gym.make_vec(num_envs)` steps every env's physics for the period
in Rust on rayon's threads (one per core) with the GIL released, and makes
the observations and rewards of all envs in a few numpy operations; the
single env (`imstwin.gym.ExcavatorEnv`) steps one. Both with random
actions (valves moving), timed over `steps` steps after a reset (the reset
not timed), best of `repeats`, the three measured in turn in each repeat. Also the vector env with
`parallel=False` (the same work on one thread) to show what the threads
bring. Prints the env-steps per second and the speed-ups.
"""

import os
import sys
import time

import numpy as np

import imstwin.gym


def time_single(env, acts):
    env.reset(seed=1)
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(acts) / (time.perf_counter() - t0)


def time_vec(envs, acts, cpu=None):
    envs.reset(seed=1)
    t0, c0 = time.perf_counter(), time.process_time()
    for a in acts:
        envs.step(a)
    wall = time.perf_counter() - t0
    if cpu is not None:
        # CPU seconds of all the process's threads per wall second: 2 when
        # both cores step at once, 1 when only one does.
        cpu.append((time.process_time() - c0) / wall)
    return acts.shape[0] * acts.shape[1] / wall


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    cores = len(os.sched_getaffinity(0))
    single = imstwin.gym.ExcavatorEnv()
    serial = imstwin.gym.make_vec(n, parallel=False)
    threaded = imstwin.gym.make_vec(n, parallel=True)
    rng = np.random.default_rng(0)
    acts1 = rng.uniform(-0.3, 0.3, size=(steps, single.action_space.shape[0]))
    actsn = rng.uniform(-0.3, 0.3, size=(steps, n, single.action_space.shape[0]))
    best = {"single": 0.0, "serial": 0.0, "threads": 0.0}
    cpu = []
    load = os.getloadavg()[0]
    # Interleaved, so that a change of the machine's load hits all three.
    for _ in range(repeats):
        best["single"] = max(best["single"], time_single(single, acts1))
        best["serial"] = max(best["serial"], time_vec(serial, actsn))
        best["threads"] = max(best["threads"], time_vec(threaded, actsn, cpu))
    s = best["single"]
    print(f"{cores} cores, load average {load:.1f} before, best of {repeats} interleaved, {steps} steps")
    print(f"single env                 {s:9.0f} env-steps/s")
    print(f"make_vec({n}), one thread   {best['serial']:9.0f} env-steps/s  speed-up {best['serial'] / s:.2f}x")
    print(
        f"make_vec({n}), threads      {best['threads']:9.0f} env-steps/s  speed-up {best['threads'] / s:.2f}x"
        f"  (CPU/wall {max(cpu):.2f})"
    )


if __name__ == "__main__":
    main()
