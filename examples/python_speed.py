"""Real-time factor of the Python controller path (issue 16's speed figure).

A trivial Python controller (valves closed) at the scenario's 100 Hz
control rate on flat ground, against the built-in `open-loop` and `c1`:
the difference is the cost of crossing into Python at each tick.

Run:  python3 examples/python_speed.py [repeats]
"""

import sys
from pathlib import Path

import imstwin

ROOT = Path(__file__).resolve().parents[1]


class Trivial:
    name = "trivial"

    def reset(self, joint, nominal):
        pass

    def tick(self, joint, measurement, reference):
        return (0.0, 0.0)


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    scenario = ROOT / "scenarios" / "flat-ground.toml"
    hz = 1.0 / imstwin.load(scenario)["sim"]["control_dt"]
    for c in [Trivial(), "open-loop", "c1"]:
        best = max(imstwin.run(scenario, c)["realtime_factor"] for _ in range(repeats))
        name = c if isinstance(c, str) else c.name + " (Python)"
        print(f"{name:<18} best of {repeats}: {best:6.0f}x real time (control at {hz:.0f} Hz)")


if __name__ == "__main__":
    main()
