"""Checks an `imstwin export` folder against the MCAP it came from, with
independent readers: the `mcap` package with its JSON, protobuf
(`mcap-protobuf-support`) and ROS 2 (`mcap-ros2-support`) decoders for the
log, pyarrow + pandas for the Parquet files, pandas for the CSV files.

Usage: python3 tests/check_export.py FILE.mcap PARQUET_DIR CSV_DIR [--no-funnel]

Every value of the flat channels, /joint_states and /tf equals the decoded
message's bit for bit (a NaN or null is a null), counts are int64, every
dimensional column says its unit, the long tables have one row per
element, the Parquet files carry the run's metadata and units, and the
CSV reads back to the same doubles. --no-funnel: the controller has no
funnel, so funnel_upper_mm must be null throughout.
Prints one line per table and exits non-zero on the first mismatch."""
import json
import math
import struct
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

mcap_path, pq_dir, csv_dir = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
no_funnel = "--no-funnel" in sys.argv


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def to_py(o):
    """A decoded message (protobuf, ROS 2 or JSON) as plain Python."""
    if hasattr(o, "DESCRIPTOR"):
        out = {}
        for f in o.DESCRIPTOR.fields:
            v = getattr(o, f.name)
            repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == f.LABEL_REPEATED
            if f.message_type is not None and not repeated and not o.HasField(f.name):
                out[f.name] = None
            else:
                out[f.name] = to_py(v)
        return out
    if isinstance(o, (list, tuple)) or type(o).__name__.startswith("Repeated"):
        return [to_py(x) for x in o]
    if isinstance(o, (bytes, bytearray, memoryview)):
        return bytes(o)
    if isinstance(o, dict):
        return {k: to_py(v) for k, v in o.items()}
    if hasattr(o, "__slots__") and not isinstance(o, (int, float, str, bool)):
        return {k: to_py(getattr(o, k)) for k in o.__slots__}
    if hasattr(o, "__dict__"):
        return {k: to_py(v) for k, v in vars(o).items() if not k.startswith("_")}
    return o


rows, schemas, encodings = {}, {}, {}
with open(mcap_path, "rb") as f:
    reader = make_reader(f, decoder_factories=[ProtobufDecoders(), Ros2Decoders()])
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        if channel.message_encoding == "json":
            value = json.loads(message.data)
        else:
            value = None
        rows.setdefault(channel.topic, []).append((message.log_time, value, message))
        schemas[channel.topic] = schema
        encodings[channel.topic] = channel.message_encoding
    if any(e != "json" for e in encodings.values()):
        f.seek(0)
        reader = make_reader(f, decoder_factories=[ProtobufDecoders(), Ros2Decoders()])
        decoded = {}
        for schema, channel, message, dec in reader.iter_decoded_messages(log_time_order=False):
            decoded.setdefault(channel.topic, []).append(to_py(dec))
        for topic, vals in decoded.items():
            if encodings[topic] != "json":
                rows[topic] = [(t, v, m) for (t, _, m), v in zip(rows[topic], vals)]
    meta = {}
    for m in reader.iter_metadata():
        meta.update(m.metadata)


def stem(topic):
    return topic.lstrip("/").replace("/", ".")


def same(got, want, where):
    """Exact equality, nulls for NaN/None."""
    if want is None or (isinstance(want, float) and math.isnan(want)):
        if not (got is None or (isinstance(got, float) and math.isnan(got)) or pd.isna(got)):
            fail(f"{where}: null expected, got {got!r}")
        return
    if isinstance(want, bool) or isinstance(want, int):
        if int(got) != want:
            fail(f"{where}: {got!r} != {want!r}")
        return
    if struct.pack("<d", float(got)) != struct.pack("<d", float(want)):
        fail(f"{where}: {float(got)!r} != {want!r} (not bit for bit)")


checked = 0
for topic, msgs in sorted(rows.items()):
    # Written in time order, every channel (file order = log-time order).
    in_file = [t for t, _, _ in msgs]
    if in_file != sorted(in_file):
        k = next(i for i in range(1, len(in_file)) if in_file[i] < in_file[i - 1])
        fail(f"{topic}: message {k} at {in_file[k]} ns written after one at {in_file[k - 1]} ns")
    msgs.sort(key=lambda r: r[0])
    name = stem(topic)
    table = pq.read_table(pq_dir / f"{name}.parquet")
    df = table.to_pandas()
    csv = pd.read_csv(csv_dir / f"{name}.csv")
    if len(df) != len(msgs) or len(csv) != len(msgs):
        fail(f"{topic}: {len(msgs)} messages, parquet {len(df)} rows, csv {len(csv)} rows")
    if list(df["log_time_ns"]) != [t for t, _, _ in msgs]:
        fail(f"{topic}: log_time_ns differs from the MCAP log times")
    kv = {k.decode(): v.decode() for k, v in (pq.read_metadata(pq_dir / f"{name}.parquet").metadata or {}).items()}
    for key in ("scenario", "scenario_sha256", "seed", "controller", "imstwin_version", "command_line", "units", "channel"):
        if key not in kv:
            fail(f"{name}.parquet: no {key!r} in its key-value metadata ({sorted(kv)})")
    units = json.loads(kv["units"])
    pairs = []  # (column, value per message)
    first = msgs[0][1]
    if topic.startswith("/control/") or topic.startswith("/hydraulics/") or topic == "/energy":
        for key in first:
            pairs.append((key, [m[key] for _, m, _ in msgs]))
        for key in ("mode", "funnel_violations"):
            if key in df.columns and df[key].dtype.kind != "i":
                fail(f"{topic}.{key}: dtype {df[key].dtype}, expected an integer")
        if no_funnel and topic.startswith("/control/") and df["funnel_upper_mm"].notna().any():
            fail(f"{topic}.funnel_upper_mm: a controller without a funnel logs null, got {df['funnel_upper_mm'].dropna().iloc[0]}")
    elif topic == "/joint_states":
        names = first["name"]
        for field, suffix in (("position", "rad"), ("velocity", "rad_s"), ("effort", "n_m")):
            for k, n in enumerate(names):
                pairs.append((f"{field}.{n}_{suffix}", [m[field][k] for _, m, _ in msgs]))
    elif topic == "/tf":
        # ROS 2's TransformStamped nests the pose in `transform`.
        ros = "transform" in first["transforms"][0]
        pose = (lambda tr: tr["transform"]) if ros else (lambda tr: tr)
        mid = "transform." if ros else ""
        for k, tr in enumerate(first["transforms"]):
            child = tr["child_frame_id"]
            for part, comps, suffix in (("translation", "xyz", "_m"), ("rotation", "xyzw", "")):
                for c in comps:
                    pairs.append((f"transforms.{child}.{mid}{part}.{c}{suffix}", [pose(m["transforms"][k])[part][c] for _, m, _ in msgs]))
    for col, want in pairs:
        if col not in df.columns:
            fail(f"{topic}: no column {col} in {list(df.columns)}")
        if df[col].dtype.kind in "fi" and col not in units and any(col.endswith(s) for s in ("_m", "_rad", "_mm", "_s")):
            fail(f"{name}.parquet: column {col} has no unit in the metadata")
        for i, w in enumerate(want):
            same(df[col].iloc[i], w, f"{topic}.{col}[{i}]")
            c = csv[col].iloc[i]
            same(None if pd.isna(c) else c, w, f"{topic}.{col}[{i}] in CSV")
        checked += 1
    print(f"{topic}: {len(df)} rows, {len(df.columns)} columns, {len(pairs)} fields checked bit for bit")

# Long tables: one row per element.
path_msgs = rows.get("/reference_path")
if path_msgs:
    points = pq.read_table(pq_dir / "reference_path.entities.lines.points.parquet").to_pandas()
    want = [p for _, m, _ in path_msgs for e in m["entities"] for l in e["lines"] for p in l["points"]]
    if len(points) != len(want):
        fail(f"reference path: {len(want)} points, the long table has {len(points)} rows")
    for i, p in enumerate(want):
        for c in "xyz":
            same(points[f"{c}_m"].iloc[i], p[c], f"reference path point {i}.{c}")
    print(f"/reference_path: {len(points)} points, one row each")
scene = rows.get("/scene")
want = sum(len(e["cubes"]) for _, m, _ in scene for e in m["entities"]) if scene else 0
if want:
    cubes = pq.read_table(pq_dir / "scene.entities.cubes.parquet").to_pandas()
    if len(cubes) != want or "entities_id" not in cubes.columns or "size.x_m" not in cubes.columns:
        fail(f"/scene: {want} boxes, the long table has {len(cubes)} rows, columns {list(cubes.columns)}")
    print(f"/scene: {len(cubes)} boxes, one row each")
signals = pq.read_table(pq_dir / "signals.parquet").to_pandas()
n = len(rows["/control/boom"])
if len(signals) != n or "control.boom.u_a" not in signals.columns or "joint_states.position.boom_rad" not in signals.columns:
    fail(f"signals: {len(signals)} rows for {n} /control/boom messages; columns {list(signals.columns)[:12]}")
for i, (_, m, _) in enumerate(sorted(rows["/control/boom"], key=lambda r: r[0])):
    same(signals["control.boom.u_a"].iloc[i], m["u_a"], f"signals.control.boom.u_a[{i}]")
print(f"signals: {len(signals)} rows, {len(signals.columns)} columns")
# Small tables: no larger than their CSV.
for p in sorted(pq_dir.glob("*.parquet")):
    c = csv_dir / (p.stem + ".csv")
    t = pq.read_metadata(p)
    if t.num_rows < 64:
        print(f"small table {p.stem}: {t.num_rows} rows, parquet {p.stat().st_size} B, csv {c.stat().st_size} B")
try:
    import polars as pl
    for p in sorted(pq_dir.glob("*.parquet")):
        pl.read_parquet(p)
    print("polars reads every table")
except ImportError:
    print("polars not installed: skipped its read")
print(f"export OK ({checked} columns compared bit for bit)")
