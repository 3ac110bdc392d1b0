"""Reads an `imstwin run --encoding ros2` MCAP with two ROS 2 readers:
`mcap-ros2-support` (the mcap package's CDR decoder, from each channel's
ros2msg schema) and `rosbags` (its own CDR reader and message parser, the
standard types from its ROS 2 Humble type store, the twin's own from the
file's definitions).

Usage: python3 tests/check_ros2.py FILE.mcap
Exit 0 when both decode every message of every channel and agree, and the
standard types are the standard ones."""
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

path = Path(sys.argv[1])


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


STANDARD = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/snapshot": "sensor_msgs/msg/CompressedImage",
    "/log": "rcl_interfaces/msg/Log",
}
first = {}
counts = {}
with open(path, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    if reader.get_header().profile != "ros2":
        fail(f"profile {reader.get_header().profile!r}")
    for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
        if channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
            fail(f"{channel.topic}: {channel.message_encoding} / {schema.encoding}")
        if channel.topic in STANDARD and schema.name != STANDARD[channel.topic]:
            fail(f"{channel.topic}: {schema.name}, expected {STANDARD[channel.topic]}")
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        first.setdefault(channel.topic, decoded)
print("mcap-ros2-support:", ", ".join(f"{t} {n}" for t, n in sorted(counts.items())))
js = first["/joint_states"]
if list(js.name)[:3] != ["boom", "arm", "bucket"] or len(js.position) != len(js.name):
    fail(f"/joint_states: {js}")
if not first["/robot_description"].data.startswith("<?xml") and "<robot" not in first["/robot_description"].data:
    fail("/robot_description is not a URDF")
tf = first["/tf"].transforms
if {t.child_frame_id for t in tf} < {"boom", "arm", "bucket"}:
    fail(f"/tf: {[t.child_frame_id for t in tf]}")

store = get_typestore(Stores.ROS2_HUMBLE)
n = {}
with AnyReader([path], default_typestore=store) as r:
    # The twin's own types come from the file's definitions.
    for c in r.connections:
        if c.topic not in STANDARD and c.msgtype not in store.types:
            from rosbags.typesys import get_types_from_msg
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
    for c, t, raw in r.messages():
        m = store.deserialize_cdr(raw, c.msgtype)
        n[c.topic] = n.get(c.topic, 0) + 1
        if c.topic == "/joint_states" and n[c.topic] == 1:
            if list(m.name) != list(js.name) or list(m.position) != list(js.position):
                fail("rosbags and mcap-ros2-support disagree on /joint_states")
        if c.topic == "/control/boom" and n[c.topic] == 1:
            ref = first["/control/boom"]
            for field in ("u_a", "u_b", "truth_mm", "mode"):
                if getattr(m, field) != getattr(ref, field):
                    fail(f"/control/boom.{field}: {getattr(m, field)} != {getattr(ref, field)}")
if n != counts:
    fail(f"rosbags read {n}, mcap-ros2-support {counts}")
print("rosbags:", sum(n.values()), "messages")
print("ros2 OK")
