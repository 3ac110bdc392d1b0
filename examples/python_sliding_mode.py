"""A textbook sliding-mode controller in Python beside C1 on flat ground.

Each joint: sliding surface s = e + lambda * integral(e) on the piston
position error e = x_ref - x [m]; the spool opening is flow feed-forward
(the reference velocity over the valve's flow gain at the nominal pressure
drop) plus a boundary-layer switching term k * sat(s / phi). Both ports are
driven from that one opening like a 4/3 valve (u_a = u, u_b = -u).

Run:  python3 examples/python_sliding_mode.py [duration_s] [out_dir]
Prints the MAE per joint [deg] of both controllers, and the real-time
factor; with out_dir, writes what `imstwin compare` writes there (c1.mcap,
smc.mcap, metrics.json, table.md and the PNG plots).
"""

import math
import sys
from pathlib import Path

import imstwin

ROOT = Path(__file__).resolve().parents[1]


class SlidingMode:
    name = "smc"

    def __init__(self, lam_per_s=2.0, k=0.6, phi_m=0.01, dp_pa=6.0e6):
        self.lam_per_s = lam_per_s  # integral weight of the surface [1/s]
        self.k = k  # switching gain [-] (spool fraction)
        self.phi_m = phi_m  # boundary layer [m]
        self.dp_pa = dp_pa  # edge pressure drop the feed-forward assumes [Pa]
        self.state = {}

    def reset(self, joint, nominal):
        # Feed-forward gain: A / (kv sqrt(dp)) per unit velocity [1/(m/s)].
        ff_ext = nominal["area_a_m2"] / (nominal["kv_a"] * math.sqrt(self.dp_pa))
        ff_ret = nominal["area_b_m2"] / (nominal["kv_b"] * math.sqrt(self.dp_pa))
        self.state[joint] = {"ff": (ff_ext, ff_ret), "int_e": 0.0, "dt": nominal["dt_s"]}

    def tick(self, joint, m, r):
        st = self.state[joint]
        e = r.position_m - m.position_m
        st["int_e"] = max(-0.05, min(0.05, st["int_e"] + e * st["dt"]))
        s = e + self.lam_per_s * st["int_e"]
        ff = st["ff"][0] if r.velocity_m_s >= 0 else st["ff"][1]
        u = ff * r.velocity_m_s + self.k * max(-1.0, min(1.0, s / self.phi_m))
        u = max(-1.0, min(1.0, u))
        return (u, -u)


def main():
    duration = float(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] != "-" else None
    out_dir = sys.argv[2] if len(sys.argv) > 2 else None
    overrides = {} if duration is None else {"duration": duration, "snapshots.times": []}
    scenario = ROOT / "scenarios" / "flat-ground.toml"
    all_m = imstwin.compare(scenario, ["c1", SlidingMode()], overrides, out_dir=out_dir)
    joints = list(all_m["c1"]["joints"])
    print("controller  " + "  ".join(f"{j + ' MAE[deg]':>16}" for j in joints) + "  real time")
    for name, m in all_m.items():
        maes = "  ".join(f"{m['joints'][j]['mae_deg']:>16.4f}" for j in joints)
        print(f"{name:<10}  {maes}  {m['realtime_factor']:8.0f}x")


if __name__ == "__main__":
    main()
