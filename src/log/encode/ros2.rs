//! ROS 2: CDR (little-endian plain CDR, the ROS 2 default) with `ros2msg`
//! schemas, so that `ros2 bag play` and the ROS 2 readers take the file:
//!
//! | channel | type |
//! |---|---|
//! | `/robot_description` | `std_msgs/msg/String` |
//! | `/tf`, `/tf_static` | `tf2_msgs/msg/TFMessage` |
//! | `/joint_states` | `sensor_msgs/msg/JointState` |
//! | `/control/<joint>`, `/hydraulics/*`, `/energy` | `imstwin_msgs/msg/Control`, `Hydraulics`, `Supply`, `Energy` ([`flat_definition`]) |
//! | `/snapshot` | `sensor_msgs/msg/CompressedImage` |
//! | `/log` | `rcl_interfaces/msg/Log` |
//!
//! The 3-D scene (`/cylinders`, `/scene`, `/reference_path`) has no
//! standard ROS 2 message: those channels stay Foxglove protobuf
//! (`foxglove.SceneUpdate`), which Foxglove draws and ROS 2 tools leave
//! aside.

use super::{FlatSchema, Kind, Msg, SchemaSpec};
use crate::log::foxglove as fx;
use std::borrow::Cow;

const SEPARATOR: &str =
    "================================================================================";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

/// A `ros2msg` schema: the type's definition, then each dependency after
/// a separator line and `MSG: pkg/Type`.
fn definition(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s += &format!("{SEPARATOR}\nMSG: {name}\n{text}");
    }
    s
}

/// The `.msg` definition of a flat message: one `float64` (or `int64` for
/// counts and codes) per field.
pub fn flat_definition(f: &FlatSchema) -> String {
    f.fields
        .iter()
        .map(|x| {
            format!(
                "{} {}\n",
                if x.integer { "int64" } else { "float64" },
                x.name
            )
        })
        .collect()
}

fn spec(name: &str, text: String) -> SchemaSpec {
    SchemaSpec {
        name: name.to_string(),
        encoding: "ros2msg",
        data: Cow::Owned(text.into_bytes()),
        message_encoding: "cdr",
    }
}

pub fn schema(kind: &Kind) -> SchemaSpec {
    match kind {
        Kind::RobotDescription => spec("std_msgs/msg/String", "string data\n".into()),
        Kind::FrameTransforms => spec(
            "tf2_msgs/msg/TFMessage",
            definition(
                "geometry_msgs/TransformStamped[] transforms\n",
                &[
                    (
                        "geometry_msgs/TransformStamped",
                        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
                    ),
                    ("std_msgs/Header", HEADER),
                    ("builtin_interfaces/Time", TIME),
                    (
                        "geometry_msgs/Transform",
                        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
                    ),
                    ("geometry_msgs/Vector3", VECTOR3),
                    ("geometry_msgs/Quaternion", QUATERNION),
                ],
            ),
        ),
        Kind::JointState => spec(
            "sensor_msgs/msg/JointState",
            definition(
                "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
                &[("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)],
            ),
        ),
        Kind::Flat(f) => spec(
            &format!("imstwin_msgs/msg/{}", f.short_name()),
            flat_definition(f),
        ),
        Kind::CompressedImage => spec(
            "sensor_msgs/msg/CompressedImage",
            definition(
                "std_msgs/Header header\nstring format\nuint8[] data\n",
                &[("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)],
            ),
        ),
        Kind::Log => spec(
            "rcl_interfaces/msg/Log",
            definition(
                "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n\
                 builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n",
                &[("builtin_interfaces/Time", TIME)],
            ),
        ),
        Kind::SceneUpdate => super::protobuf::schema(kind),
    }
}

/// Plain CDR, little endian, aligned from the end of the 4-byte
/// encapsulation header.
struct Cdr<'a> {
    out: &'a mut Vec<u8>,
}

impl<'a> Cdr<'a> {
    fn new(out: &'a mut Vec<u8>) -> Self {
        out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        Cdr { out }
    }
    fn align(&mut self, n: usize) {
        while !(self.out.len() - 4).is_multiple_of(n) {
            self.out.push(0);
        }
    }
    fn u8(&mut self, x: u8) {
        self.out.push(x);
    }
    fn u32(&mut self, x: u32) {
        self.align(4);
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn i32(&mut self, x: i32) {
        self.align(4);
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn i64(&mut self, x: i64) {
        self.align(8);
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.align(8);
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }
    fn f64s(&mut self, xs: &[f64]) {
        self.u32(xs.len() as u32);
        for &x in xs {
            self.f64(x);
        }
    }
    fn time(&mut self, t: fx::Timestamp) {
        self.i32(i32::try_from(t.sec).unwrap_or(i32::MAX));
        self.u32(t.nsec);
    }
    fn header(&mut self, t: fx::Timestamp, frame_id: &str) {
        self.time(t);
        self.string(frame_id);
    }
}

/// `rcl_interfaces/msg/Log` levels of Foxglove's 1 (debug) .. 5 (fatal).
fn ros_level(l: fx::LogLevel) -> u8 {
    match l {
        fx::LogLevel::Unknown => 0,
        fx::LogLevel::Debug => 10,
        fx::LogLevel::Info => 20,
        fx::LogLevel::Warning => 30,
        fx::LogLevel::Error => 40,
        fx::LogLevel::Fatal => 50,
    }
}

pub fn encode(msg: Msg<'_>, out: &mut Vec<u8>) -> Result<(), String> {
    if let Msg::SceneUpdate(_) = msg {
        return super::protobuf::encode(msg, out);
    }
    let mut c = Cdr::new(out);
    match msg {
        Msg::RobotDescription(m) => c.string(&m.data),
        Msg::FrameTransforms(m) => {
            c.u32(m.transforms.len() as u32);
            for t in &m.transforms {
                c.header(t.timestamp, &t.parent_frame_id);
                c.string(&t.child_frame_id);
                for x in [t.translation.x, t.translation.y, t.translation.z] {
                    c.f64(x);
                }
                for x in [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w] {
                    c.f64(x);
                }
            }
        }
        Msg::JointState(m) => {
            c.header(m.header.stamp, &m.header.frame_id);
            c.u32(m.name.len() as u32);
            for n in &m.name {
                c.string(n);
            }
            c.f64s(&m.position);
            c.f64s(&m.velocity);
            c.f64s(&m.effort);
        }
        Msg::Flat(schema, m) => {
            for (f, x) in schema.fields.iter().zip(m.flat_values()) {
                let x = f.decimals.map_or(x, |d| super::round_binary(x, d));
                if f.integer {
                    // No NaN in an integer: a count that is not there is 0.
                    c.i64(if x.is_finite() { x as i64 } else { 0 });
                } else {
                    c.f64(x);
                }
            }
        }
        Msg::CompressedImage(m) => {
            c.header(m.timestamp, &m.frame_id);
            c.string(&m.format);
            c.u32(m.data.len() as u32);
            c.out.extend_from_slice(&m.data);
        }
        Msg::Log(m) => {
            c.time(m.timestamp);
            c.u8(ros_level(m.level));
            c.string(&m.name);
            c.string(&m.message);
            c.string(&m.file);
            c.string("");
            c.u32(m.line);
        }
        Msg::SceneUpdate(_) => unreachable!("handled above"),
    }
    Ok(())
}
