"""Watches a live run the way Foxglove does: connects to the server with the
`foxglove.websocket.v1` subprotocol (Python's `websockets`), reads
serverInfo and the advertised channels, subscribes to /tf, /joint_states
and /control/boom, and decodes their binary messages with the advertised
protobuf schemas (google.protobuf from the file descriptor sets).

Usage: python3 tests/check_live.py ws://HOST:PORT SECONDS
Exit 0 when it decoded messages of all three with increasing log times,
paced by the wall clock (the run is --realtime) and plausible values."""
import asyncio
import base64
import json
import struct
import sys
import time

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

url, seconds = sys.argv[1], float(sys.argv[2])


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def message_class(schema_name, schema_b64):
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


async def main():
    async with websockets.connect(url, subprotocols=["foxglove.websocket.v1"], max_size=None) as ws:
        if ws.subprotocol != "foxglove.websocket.v1":
            fail(f"subprotocol {ws.subprotocol!r}")
        info = json.loads(await ws.recv())
        if info.get("op") != "serverInfo":
            fail(f"first message {info}")
        channels = {}
        want = ["/tf", "/joint_states", "/control/boom"]
        deadline = time.monotonic() + 10
        while not all(t in channels for t in want):
            if time.monotonic() > deadline:
                fail(f"advertised only {sorted(channels)}")
            m = await ws.recv()
            if isinstance(m, str):
                v = json.loads(m)
                if v.get("op") == "advertise":
                    for c in v["channels"]:
                        channels[c["topic"]] = c
        subs = {}
        for k, topic in enumerate(want):
            c = channels[topic]
            if c["encoding"] != "protobuf" or c["schemaEncoding"] != "protobuf":
                fail(f"{topic}: {c['encoding']} / {c['schemaEncoding']}")
            subs[k] = (topic, message_class(c["schemaName"], c["schema"]))
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": k, "channelId": channels[t]["id"]} for k, (t, _) in subs.items()]}))
        got = {t: [] for t in want}
        times = []
        start = time.monotonic()
        while time.monotonic() - start < seconds:
            try:
                m = await asyncio.wait_for(ws.recv(), timeout=2)
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(m, str):
                continue
            op = m[0]
            if op == 2:
                times.append((time.monotonic(), struct.unpack_from("<Q", m, 1)[0]))
            elif op == 1:
                sub, t_ns = struct.unpack_from("<IQ", m, 1)
                topic, cls = subs[sub]
                got[topic].append((t_ns, time.monotonic(), cls.FromString(m[13:])))
        for topic, msgs in got.items():
            if len(msgs) < 5:
                fail(f"{topic}: {len(msgs)} messages decoded")
            ts = [t for t, _, _ in msgs]
            if ts != sorted(ts):
                fail(f"{topic}: log times not increasing")
        tf = got["/tf"][-1][2]
        frames = {t.child_frame_id for t in tf.transforms}
        if not {"boom", "arm", "bucket"} <= frames:
            fail(f"/tf frames {frames}")
        js = got["/joint_states"][-1][2]
        if list(js.name)[:3] != ["boom", "arm", "bucket"] or not all(abs(q) < 3.2 for q in js.position):
            fail(f"/joint_states {js}")
        c = got["/control/boom"][-1][2]
        if not (0.0 < c.truth_mm < 2000.0) or not (-1.0 <= c.u_a <= 1.0):
            fail(f"/control/boom {c}")
        # Paced by the wall clock: simulated time advances like the wall's
        # (within 30 % over the watched span and half a second of lag).
        (w0, s0), (w1, s1) = times[0], times[-1]
        sim, wall = (s1 - s0) / 1e9, w1 - w0
        if wall < 0.5 or not (0.7 * wall <= sim <= 1.3 * wall + 0.5):
            fail(f"{sim:.2f} s simulated in {wall:.2f} s of wall clock")
        print(f"live OK: {', '.join(f'{t} {len(v)}' for t, v in got.items())} messages; "
              f"{sim:.2f} s simulated in {wall:.2f} s")


asyncio.run(main())
