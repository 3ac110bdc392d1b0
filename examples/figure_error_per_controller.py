"""The paper's Figures 7/8 (tracking error of each joint, one curve per
controller) from a compare folder, through the Parquet export.

    imstwin compare scenarios/flat-ground.toml --out-dir out/cmp
    python3 examples/figure_error_per_controller.py out/cmp [--unit mm|deg]

(or the folder of `imstwin.compare(..., out_dir=...)`). For every
`<controller>.mcap` in the folder this exports its tables with
`imstwin.export` (the library's export, the one `imstwin export <mcap>
--format parquet --out <folder>/<controller>` runs; unless that folder
exists), reads `control.<joint>.parquet` with pandas and
draws, per joint, the error (`error_mm`, piston, default; or `error_deg`,
joint angle) against `t_s`, with the prescribed-performance funnel of the
first controller that has one (`funnel_upper_mm`, `funnel_lower_mm`).
Writes <folder>/error_per_controller.png. Needs the imstwin package,
pandas, pyarrow, matplotlib. The error is measured (here: true) minus the
reference (docs/mcap.md, "Sign convention").
"""
import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

import json

import imstwin


def joints_of(folder: Path) -> list[str]:
    """The machine's actuated joints, in its order: the keys of the first
    controller's metrics in compare's metrics.json."""
    metrics = json.loads((folder / "metrics.json").read_text())
    return list(next(iter(metrics.values()))["joints"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--unit", choices=["mm", "deg"], default="mm")
    args = ap.parse_args()
    runs = sorted(args.folder.glob("*.mcap"))
    if not runs:
        raise SystemExit(f"{args.folder}: no *.mcap (run `imstwin compare ... --out-dir {args.folder}`)")
    joints = joints_of(args.folder)
    fig, axes = plt.subplots(len(joints), 1, sharex=True, figsize=(8, 7))
    funnel_drawn = set()
    for mcap in runs:
        controller = mcap.stem
        tables = args.folder / controller
        if not tables.is_dir():
            imstwin.export(mcap, tables, format="parquet")
        for ax, joint in zip(axes, joints):
            df = pd.read_parquet(tables / f"control.{joint}.parquet")
            ax.plot(df["t_s"], df[f"error_{args.unit}"], label=controller, lw=1)
            if args.unit == "mm" and joint not in funnel_drawn and df["funnel_upper_mm"].notna().any():
                ax.plot(df["t_s"], df["funnel_upper_mm"], "k--", lw=0.8, label=f"funnel ({controller})")
                ax.plot(df["t_s"], df["funnel_lower_mm"], "k--", lw=0.8)
                funnel_drawn.add(joint)
    unit = "mm (piston)" if args.unit == "mm" else "deg (joint)"
    for ax, joint in zip(axes, joints):
        ax.set_ylabel(f"{joint} error [{unit.split()[0]}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Tracking error per controller, {unit}")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    out = args.folder / "error_per_controller.png"
    fig.savefig(out, dpi=120)
    print(out)


if __name__ == "__main__":
    main()
