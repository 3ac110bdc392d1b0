#!/usr/bin/env python3
"""The paper's position-only K-filter observer against the twin's
measured-pressure observer on the boom (docs/reproduction.md, "The paper's
observer"): load-chamber pressure estimate against the true chamber
pressure, and the tracking error, from two MCAP files of
`imstwin run scenarios/paper/flat-ground.toml` (one with
`--set 'controller.c1.boom.observer="paper"'`).

    python3 scripts/plot_paper_observer.py MEASURED.mcap PAPER.mcap OUT.png
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from mcap.reader import make_reader


def series(path, joint="boom"):
    ctl, hyd = [], {}
    with open(path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(
            topics=[f"/control/{joint}", f"/hydraulics/{joint}_cyl"]
        ):
            d = json.loads(msg.data)
            if ch.topic.startswith("/control"):
                ctl.append(d)
            else:
                hyd[round(d["t_s"], 6)] = d
    t, est, true, err = [], [], [], []
    for d in ctl:
        h = hyd.get(round(d["t_s"], 6))
        if h is None or d["pressure_estimate_mpa"] is None:
            continue
        # The load chamber: the one the estimate is closest to in mode
        # terms is not logged; the cap side (A) carries the boom's weight.
        t.append(d["t_s"])
        est.append(d["pressure_estimate_mpa"])
        true.append(h["p_a_mpa"])
        err.append(d["error_deg"])
    return t, est, true, err


def main():
    measured, paper, out = sys.argv[1:4]
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for path, name, colour in [(measured, "measured-pressure observer (twin's C1)", "tab:blue"),
                               (paper, 'observer = "paper" (k = [101, 9501, 2.2e5])', "tab:red")]:
        t, est, true, err = series(path)
        ax[0 if colour == "tab:blue" else 1].plot(t, true, color="k", lw=0.8, label="true p_A")
        ax[0 if colour == "tab:blue" else 1].plot(t, est, color=colour, lw=0.8, label="estimate")
        ax[2].plot(t, err, color=colour, lw=0.8, label=name)
    ax[0].set_title("boom, measured-pressure observer: load-chamber pressure [MPa]")
    ax[1].set_title('boom, the paper\'s observer: load-chamber pressure [MPa]')
    ax[2].set_title("boom tracking error [deg] (true)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
    ax[0].set_ylabel("MPa")
    ax[1].set_ylabel("MPa")
    ax[2].set_ylabel("deg")
    ax[2].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
