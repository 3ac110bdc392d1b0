#!/usr/bin/env python3
"""Summarise an MCAP file and check it with the reference Python reader.

    python3 tests/check_mcap.py RUN.mcap [REQUIRED_TOPIC ...]

Prints channels (topic, schema, encodings, message counts), attachments and
metadata. Fails (exit 1) when a required topic is missing or has no message,
when a JSON message does not parse, or when a foxglove.CompressedImage's
data is not base64 of an image of its format. Exit 2: the file cannot be read.

Needs `pip install mcap` (which brings zstandard and lz4).
"""

import argparse
import base64
import binascii
import json
import sys
from collections import Counter

try:
    from mcap.reader import make_reader
except ImportError:
    print("check_mcap.py: the Python package 'mcap' is missing (pip install mcap)", file=sys.stderr)
    sys.exit(2)

# First bytes of each image format Foxglove decodes.
IMAGE_MAGIC = {
    "png": b"\x89PNG\r\n\x1a\n",
    "jpeg": b"\xff\xd8\xff",
    "webp": b"RIFF",
}


def check_image(message: dict) -> str | None:
    """Why a decoded foxglove.CompressedImage is wrong, or None."""
    try:
        data = base64.b64decode(message.get("data", ""), validate=True)
    except (binascii.Error, ValueError) as e:
        return f"data is not base64: {e}"
    fmt = message.get("format", "")
    magic = IMAGE_MAGIC.get(fmt)
    if magic is None:
        return f"format {fmt!r} is not one of {sorted(IMAGE_MAGIC)}"
    if not data.startswith(magic):
        return f"data does not start like a {fmt} file"
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mcap", help="MCAP file to check")
    parser.add_argument("topics", nargs="*", help="topics that must have messages")
    args = parser.parse_args()

    counts: Counter[str] = Counter()
    channels = {}
    problems: list[str] = []
    try:
        with open(args.mcap, "rb") as f:
            reader = make_reader(f)
            header = reader.get_header()
            summary = reader.get_summary()
            for schema, channel, message in reader.iter_messages():
                counts[channel.topic] += 1
                channels[channel.topic] = (schema, channel)
                if channel.message_encoding != "json":
                    continue
                try:
                    decoded = json.loads(message.data)
                except ValueError as e:
                    problems.append(f"{channel.topic} @ {message.log_time} ns: JSON does not parse: {e}")
                    continue
                if schema is not None and schema.name == "foxglove.CompressedImage":
                    why = check_image(decoded)
                    if why:
                        problems.append(f"{channel.topic} @ {message.log_time} ns: {why}")
            attachments = list(reader.iter_attachments())
            metadata = list(reader.iter_metadata())
    except Exception as e:  # the reader raises several types for a bad file
        print(f"{args.mcap}: cannot read: {type(e).__name__}: {e}", file=sys.stderr)
        return 2

    # Channels declared in the summary but never written show up with 0.
    if summary is not None:
        for channel in summary.channels.values():
            if channel.topic not in channels:
                channels[channel.topic] = (summary.schemas.get(channel.schema_id), channel)

    print(f"file: {args.mcap}")
    print(f"library: {header.library!r}, profile: {header.profile!r}")
    if summary is not None and summary.statistics is not None:
        s = summary.statistics
        print(
            f"messages: {s.message_count}, channels: {s.channel_count}, schemas: {s.schema_count}, "
            f"chunks: {s.chunk_count}, time: {s.message_start_time} .. {s.message_end_time} ns"
        )
    else:
        print("no summary section (unfinished file?)")
    print("channels:")
    for topic in sorted(channels):
        schema, channel = channels[topic]
        schema_text = f"{schema.name} ({schema.encoding})" if schema is not None else "no schema"
        print(f"  {topic:28s} {counts[topic]:7d} msgs  {channel.message_encoding:5s} {schema_text}")
    print("attachments:")
    for a in attachments:
        print(f"  {a.name!r} {a.media_type!r} {len(a.data)} bytes @ {a.log_time} ns")
    print("metadata:")
    for m in metadata:
        print(f"  {m.name!r}: {dict(m.metadata)}")

    for topic in args.topics:
        if counts[topic] == 0:
            state = "has no messages" if topic in channels else "is missing"
            problems.append(f"required topic {topic} {state}")

    if problems:
        print(f"FAILED: {len(problems)} problem(s):")
        for p in problems:
            print(f"  {p}")
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
