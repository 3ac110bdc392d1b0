"""Checks an `imstwin export` folder against the MCAP it came from, with
independent readers: the `mcap` package for the log, pyarrow + pandas for
the Parquet files, pandas for the CSV files.
Usage: python3 tests/check_export.py FILE.mcap PARQUET_DIR CSV_DIR
Prints one line per table and exits non-zero on the first mismatch."""
import json
import math
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
from mcap.reader import make_reader

mcap_path, pq_dir, csv_dir = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
rows = {}
with open(mcap_path, "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        rows.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))

def stem(topic):
    return topic.lstrip("/").replace("/", ".")

def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)

for topic, msgs in sorted(rows.items()):
    table = pq.read_table(pq_dir / f"{stem(topic)}.parquet")
    df = table.to_pandas()
    csv = pd.read_csv(csv_dir / f"{stem(topic)}.csv")
    if len(df) != len(msgs) or len(csv) != len(msgs):
        fail(f"{topic}: {len(msgs)} messages, parquet {len(df)} rows, csv {len(csv)} rows")
    if list(df["log_time_ns"]) != [t for t, _ in msgs]:
        fail(f"{topic}: log_time_ns differs from the MCAP log times")
    # Every top-level numeric field of the message is a float/int column
    # with the same values (null for the writer's NaN), under its own name or
    # its name plus the unit suffix the schema declared.
    checked = 0
    for key, value in msgs[0][1].items():
        if not (isinstance(value, (int, float)) or value is None) or isinstance(value, bool):
            continue
        cols = [c for c in df.columns if c == key or c.startswith(key + "_")]
        col = key if key in df.columns else (cols[0] if cols else None)
        if col is None:
            fail(f"{topic}: field {key} has no column in {list(df.columns)}")
        if df[col].dtype.kind not in "fi":
            fail(f"{topic}.{col}: dtype {df[col].dtype}, expected a number")
        for i, (_, m) in enumerate(msgs):
            want, got = m.get(key), df[col].iloc[i]
            if want is None:
                if not (got is None or (isinstance(got, float) and math.isnan(got))):
                    fail(f"{topic}.{col}[{i}]: null expected, got {got}")
            elif got != want and not (isinstance(got, float) and abs(got - want) <= 1e-12 * abs(want)):
                fail(f"{topic}.{col}[{i}]: {got} != {want}")
            csv_got = csv[col].iloc[i]
            if want is not None and abs(float(csv_got) - want) > 1e-12 * max(abs(want), 1e-300):
                fail(f"{topic}.{col}[{i}] in CSV: {csv_got} != {want}")
        checked += 1
    print(f"{topic}: {len(df)} rows, {len(df.columns)} columns, {checked} numeric fields checked")
try:
    import polars as pl
    for p in sorted(pq_dir.glob("*.parquet")):
        pl.read_parquet(p)
    print("polars reads every table")
except ImportError:
    print("polars not installed: skipped its read")
print("export OK")
