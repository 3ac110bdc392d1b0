#!/usr/bin/env python3
"""Metrics of two imstwin binaries, number for number.

Runs every shipped scenario (scenarios/*.toml, scenarios/paper/*.toml,
scenarios/heldout/*.toml, scenarios/payload/*.toml and the calibration's
two scenarios) through `imstwin run --metrics` (the scenario's own
controller) and `imstwin compare` (every built-in controller, its
metrics.json), with each binary,
and compares the metrics JSON leaf by leaf: every number must have the same
bits (floats compared as IEEE doubles, so -0.0 != 0.0 and NaN is only equal
to NaN), every string and flag must be equal, and both sides must have the
same keys. Then the files byte for byte, but for the wall clock fields
(`wall_s`, `realtime_factor`), which differ from run to run and are skipped
in both comparisons.

It also runs the replay and the rig log of flat-ground: `replay` of the
run's own MCAP through scenarios/calibration/twin-mcap.map.toml (its
fit.json byte for byte, its replay.mcap as the runs' MCAPs are compared
below, the metrics attachment included) and `rig-log` (the CSV and the
map byte for byte).

    python3 scripts/metrics_identity.py --base BIN_OF_MAIN --new target/release/imstwin
    python3 scripts/metrics_identity.py --record DIR --new BIN      # keep a baseline
    python3 scripts/metrics_identity.py --baseline DIR --new BIN    # compare against it

With --mcap, `run --out` also writes each scenario's MCAP (snapshots
included), and the two binaries' files must hold the same messages, byte
for byte, on every topic but `/log` (whose lines carry wall-clock
timings: only their count is compared), and the same attachments (the
metrics attachment compared as the metrics are).

Exit 0 when every number is identical, 1 otherwise (each difference is
printed with its scenario, command and key path).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SKIP = {"wall_s", "realtime_factor"}
CONTROLLERS = "c1,c2,c2-matched,c1-no-rp,c1-no-fls,pid,open-loop"


def scenarios() -> list[Path]:
    sc = ROOT / "scenarios"
    calibration = [sc / "calibration" / "excitation.toml", sc / "calibration" / "heldout.toml"]
    return (
        sorted(sc.glob("*.toml"))
        + sorted((sc / "paper").glob("*.toml"))
        + sorted((sc / "heldout").glob("*.toml"))
        + sorted((sc / "payload").glob("*.toml"))
        + calibration
    )


def key_of(s: Path) -> str:
    return str(s.relative_to(ROOT / "scenarios")).replace("/", "__").removesuffix(".toml")


def record(binary: Path, out: Path, mcap: bool = False) -> None:
    """The metrics of every scenario under `binary`, as OUT/<scenario>.run.json
    and OUT/<scenario>.compare.json (and with `mcap`, OUT/<scenario>.mcap)."""
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, IMSTWIN_HOME=str(ROOT))
    for s in scenarios():
        k = key_of(s)
        log = ["--out", str(out / f"{k}.mcap")] if mcap else []
        subprocess.run(
            [str(binary), "run", str(s), "--quiet", "--metrics", str(out / f"{k}.run.json"), *log],
            check=True, stdout=subprocess.DEVNULL, env=env,
        )
        with tempfile.TemporaryDirectory() as d:
            # No pictures: the snapshots do not enter the metrics.
            subprocess.run(
                [str(binary), "compare", str(s), "--quiet", "--controllers", CONTROLLERS,
                 "--out-dir", d, "--set", "snapshots.times=[]"],
                check=True, stdout=subprocess.DEVNULL, env=env,
            )
            shutil.copy(Path(d) / "metrics.json", out / f"{k}.compare.json")
    record_replay(binary, out)


def record_replay(binary: Path, out: Path) -> None:
    """The replay of flat-ground's own MCAP (OUT/replay.fit.json,
    OUT/replay.mcap) and its rig log (OUT/riglog.csv, OUT/riglog.map.txt),
    made in a scratch folder under names relative to it (the fit and the map
    name their inputs as given)."""
    env = dict(os.environ, IMSTWIN_HOME=str(ROOT))
    flat = ROOT / "scenarios" / "flat-ground.toml"
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)

        def run(*args: str) -> None:
            subprocess.run([str(binary.resolve()), *args], check=True, stdout=subprocess.DEVNULL, env=env, cwd=d)

        run("run", str(flat), "--quiet", "--out", "run.mcap", "--set", "snapshots.times=[]")
        run("replay", "run.mcap", "--map", str(ROOT / "scenarios" / "calibration" / "twin-mcap.map.toml"),
            "--out-dir", "replay")
        shutil.copy(d / "replay" / "fit.json", out / "replay.fit.json")
        shutil.copy(d / "replay" / "replay.mcap", out / "replay.mcap")
        run("rig-log", str(flat), "--out", "riglog.csv", "--map-out", "riglog.map.toml")
        shutil.copy(d / "riglog.csv", out / "riglog.csv")
        # The map names the log and the scenario relative to itself; kept as text.
        shutil.copy(d / "riglog.map.toml", out / "riglog.map.txt")


def bits(x: float) -> int:
    return struct.unpack("<q", struct.pack("<d", x))[0]


def diff(a, b, path: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in SKIP:
                continue
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'new' if k not in a else 'base'}")
                continue
            diff(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} entries in base, {len(b)} in new")
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", out)
    elif isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        if a != b:
            out.append(f"{path}: {a!r} in base, {b!r} in new")
    else:
        fa, fb = float(a), float(b)
        same = (math.isnan(fa) and math.isnan(fb)) or bits(fa) == bits(fb)
        if not same or type(a) is not type(b):
            out.append(f"{path}: {a!r} in base, {b!r} in new")


def mcap_contents(path: Path):
    """(messages by topic except /log, count of /log lines, attachments)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f)
        msgs: dict[str, list[tuple[int, bytes]]] = {}
        logs = 0
        for _, channel, m in r.iter_messages():
            if channel.topic == "/log":
                logs += 1
            else:
                msgs.setdefault(channel.topic, []).append((m.log_time, bytes(m.data)))
        attachments = {a.name: bytes(a.data) for a in r.iter_attachments()}
    return msgs, logs, attachments


def compare_mcaps(base: Path, new: Path, name: str) -> list[str]:
    out: list[str] = []
    (mb, lb, ab), (mn, ln, an) = mcap_contents(base), mcap_contents(new)
    for topic in sorted(set(mb) | set(mn)):
        a, b = mb.get(topic, []), mn.get(topic, [])
        if a != b:
            first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
            out.append(f"{topic}: {len(a)} messages in base, {len(b)} in new, first difference at message {first}")
    if lb != ln:
        out.append(f"/log: {lb} lines in base, {ln} in new")
    for att in sorted(set(ab) | set(an)):
        if att not in ab or att not in an:
            out.append(f"attachment {att}: only in {'new' if att not in ab else 'base'}")
        elif att == "metrics.json":
            diff(json.loads(ab[att]), json.loads(an[att]), f"attachment {att}", out)
        elif ab[att] != an[att]:
            out.append(f"attachment {att}: differs")
    return out


def without_wall_clock(text: str) -> bytes:
    """The file but for its wall clock lines (`"wall_s": ...`, `"realtime_factor": ...`)."""
    keep = [l for l in text.splitlines(keepends=True) if l.strip().split(":")[0].strip('"') not in SKIP]
    return "".join(keep).encode()


def compare_dirs(base: Path, new: Path) -> int:
    problems = 0
    for name in sorted(p.name for p in base.iterdir() if p.suffix in (".csv", ".txt")):
        same = (new / name).exists() and (base / name).read_bytes() == (new / name).read_bytes()
        problems += not same
        print(f"{name}: {'identical (bytes)' if same else 'differs'}")
    for name in sorted(p.name for p in base.glob("*.mcap")):
        if not (new / name).exists():
            print(f"{name}: missing in new")
            problems += 1
            continue
        out = compare_mcaps(base / name, new / name, name)
        for line in out:
            print(f"{name}: {line}")
        problems += len(out)
        print(f"{name}: {'identical' if not out else f'{len(out)} difference(s)'}")
    names = sorted(p.name for p in base.glob("*.json"))
    if not names:
        print(f"no baseline in {base}", file=sys.stderr)
        return 1
    for name in names:
        if not (new / name).exists():
            print(f"{name}: missing in new")
            problems += 1
            continue
        out: list[str] = []
        diff(json.loads((base / name).read_text()), json.loads((new / name).read_text()), "", out)
        for line in out:
            print(f"{name}: {line}")
        same_bytes = without_wall_clock((base / name).read_text()) == without_wall_clock((new / name).read_text())
        if not same_bytes:
            out.append("the files differ byte for byte (wall clock lines left out)")
            print(f"{name}: {out[-1]}")
        problems += len(out)
        print(f"{name}: {'identical (numbers and bytes)' if not out else f'{len(out)} difference(s)'}")
    return 0 if problems == 0 else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--new", type=Path, required=True, help="the binary under test")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--base", type=Path, help="the binary to compare with (e.g. main's)")
    g.add_argument("--baseline", type=Path, help="a folder recorded with --record")
    g.add_argument("--record", type=Path, help="record the new binary's metrics into this folder")
    ap.add_argument("--mcap", action="store_true", help="also compare the MCAP of each run")
    a = ap.parse_args()
    if a.record:
        record(a.new, a.record, a.mcap)
        return 0
    with tempfile.TemporaryDirectory() as d:
        new = Path(d) / "new"
        record(a.new, new, a.mcap)
        if a.base:
            base = Path(d) / "base"
            record(a.base, base, a.mcap)
        else:
            base = a.baseline
        return compare_dirs(base, new)


if __name__ == "__main__":
    sys.exit(main())
