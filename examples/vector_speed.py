"""Speed of the vector env against the single env (steps per second of
control periods), on flat ground.

    python3 examples/vector_speed.py [num_envs] [steps] [repeats]

`imstwin.gym.make_vec(num_envs)` steps every env's physics for the period
in Rust on rayon's threads (one per core) with the GIL released, and makes
the observations and rewards of all envs in a few numpy operations; the
single env (`imstwin.gym.ExcavatorEnv`) steps one. Both with the same
random actions (valves moving), timed over `steps` steps after a reset
(the reset not timed), best of `repeats`. Also the vector env with
`parallel=False` (the same work on one thread) to show what the threads
bring. Prints the env-steps per second and the speed-ups.
"""

import os
import sys
import time

import numpy as np

import imstwin.gym


def rate_single(steps, repeats):
    env = imstwin.gym.ExcavatorEnv()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.3, 0.3, size=(steps, env.action_space.shape[0]))
    best = 0.0
    for _ in range(repeats):
        env.reset(seed=1)
        t0 = time.perf_counter()
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def rate_vec(n, steps, repeats, parallel):
    envs = imstwin.gym.make_vec(n, parallel=parallel)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.3, 0.3, size=(steps, n, envs.single_action_space.shape[0]))
    best = 0.0
    for _ in range(repeats):
        envs.reset(seed=1)
        t0 = time.perf_counter()
        for a in acts:
            envs.step(a)
        best = max(best, n * steps / (time.perf_counter() - t0))
    envs.close()
    return best


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    cores = len(os.sched_getaffinity(0))
    single = rate_single(steps, repeats)
    serial = rate_vec(n, steps, repeats, parallel=False)
    threaded = rate_vec(n, steps, repeats, parallel=True)
    print(f"{cores} cores, load average {os.getloadavg()[0]:.1f}, best of {repeats}, {steps} steps")
    print(f"single env                 {single:9.0f} env-steps/s")
    print(f"make_vec({n}), one thread   {serial:9.0f} env-steps/s  speed-up {serial / single:.2f}x")
    print(f"make_vec({n}), threads      {threaded:9.0f} env-steps/s  speed-up {threaded / single:.2f}x")


if __name__ == "__main__":
    main()
