//! How a run's messages are written on the wire: one [`Encoding`] per
//! file, every channel in it.
//!
//! - [`Encoding::Protobuf`]: Foxglove's own protobuf
//!   schemas for the `foxglove.*` channels (the `foxglove` crate's
//!   messages and descriptors), protobuf schemas of the twin's own messages
//!   (`imstwin.Control`, ...; [`protobuf`]) for the rest.
//! - [`Encoding::Json`] (the CLI's and the library's default, which the
//!   tests and the Python package read as JSON): JSON messages with JSON
//!   Schemas (the shapes of [`foxglove`](super::foxglove)); readable as text.
//! - [`Encoding::Ros2`]: the standard ROS 2 messages in CDR with `ros2msg`
//!   schemas (`sensor_msgs/msg/JointState`, `tf2_msgs/msg/TFMessage`,
//!   `std_msgs/msg/String`, `sensor_msgs/msg/CompressedImage`,
//!   `rcl_interfaces/msg/Log`, Foxglove's `foxglove_msgs/msg/SceneUpdate`)
//!   and the twin's own messages as `.msg` definitions (`imstwin_msgs/msg/Control`,
//!   ...; [`ros2`]), so ROS 2 tools can play the file.
//!
//! Numbers: the binary encodings carry IEEE doubles. A field written with
//! a resolution (docs/mcap.md) is rounded to the largest power of two not
//! above it ([`round_binary`]: 2^-10 mm for the 1 um of a position), so the
//! double is exact and its low mantissa bytes are zero, which the chunk
//! compression takes almost for free; JSON rounds to the decimal
//! resolution itself (fewer digits). Either way the value is within half
//! the documented resolution of the twin's. A NaN (a value a controller
//! does not compute) is written as NaN in the binary encodings and `null`
//! in JSON; the export reads both as null.

pub mod protobuf;
pub mod ros2;

use super::foxglove::{
    CompressedImage, FoxgloveSchema, FrameTransforms, Log, RobotDescription, SceneUpdate,
};
use super::messages::JointStateMsg;
use std::borrow::Cow;

/// The wire format of every channel of one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Encoding {
    /// Protobuf (Foxglove's schemas for the `foxglove.*` channels).
    Protobuf,
    /// JSON with JSON Schemas (the default).
    #[default]
    Json,
    /// ROS 2 CDR with `ros2msg` schemas.
    Ros2,
}

impl Encoding {
    /// Every encoding, as the command line names them.
    pub const NAMES: [&'static str; 3] = ["protobuf", "json", "ros2"];

    pub fn name(self) -> &'static str {
        match self {
            Encoding::Protobuf => "protobuf",
            Encoding::Json => "json",
            Encoding::Ros2 => "ros2",
        }
    }
}

impl std::fmt::Display for Encoding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Encoding {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "protobuf" => Ok(Encoding::Protobuf),
            "json" => Ok(Encoding::Json),
            "ros2" => Ok(Encoding::Ros2),
            other => Err(format!(
                "--encoding {other:?}: allowed are {}",
                Encoding::NAMES.join(", ")
            )),
        }
    }
}

/// A channel's schema as MCAP stores it.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemaSpec {
    pub name: String,
    /// `jsonschema`, `protobuf` or `ros2msg`.
    pub encoding: &'static str,
    pub data: Cow<'static, [u8]>,
    /// The channel's message encoding: `json`, `protobuf` or `cdr`.
    pub message_encoding: &'static str,
}

/// One field of a flat message of numbers (`/control/<joint>`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlatField {
    pub name: &'static str,
    /// Decimal places of its resolution (`None`: in full).
    pub decimals: Option<u32>,
    /// A whole number (a count or a code): an integer on the wire.
    pub integer: bool,
}

/// A flat message type: its schema name (`imstwin.Control`), fields in
/// wire order.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatSchema {
    pub name: &'static str,
    pub fields: Vec<FlatField>,
}

impl FlatSchema {
    /// The package-less type name: `Control` of `imstwin.Control`.
    pub fn short_name(&self) -> &'static str {
        self.name.rsplit('.').next().unwrap_or(self.name)
    }
}

/// What kind of message a channel carries.
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    RobotDescription,
    FrameTransforms,
    JointState,
    Flat(FlatSchema),
    SceneUpdate,
    CompressedImage,
    Log,
}

/// A flat message as the encoders read it: its JSON (with the decimal
/// rounding) and its values at full precision, in wire order.
pub trait FlatValues {
    fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()>;
    fn flat_values(&self) -> Vec<f64>;
}

/// One message to encode.
pub enum Msg<'a> {
    RobotDescription(&'a RobotDescription),
    FrameTransforms(&'a FrameTransforms),
    JointState(&'a JointStateMsg),
    Flat(&'a FlatSchema, &'a dyn FlatValues),
    SceneUpdate(&'a SceneUpdate),
    CompressedImage(&'a CompressedImage),
    Log(&'a Log),
}

/// The schema of a channel of `kind` in `encoding`.
pub fn schema(encoding: Encoding, kind: &Kind) -> SchemaSpec {
    match encoding {
        Encoding::Json => json_schema(kind),
        Encoding::Protobuf => protobuf::schema(kind),
        Encoding::Ros2 => ros2::schema(kind),
    }
}

fn json_schema(kind: &Kind) -> SchemaSpec {
    let (name, text): (&str, Cow<'static, str>) = match kind {
        Kind::RobotDescription => (RobotDescription::NAME, RobotDescription::JSON_SCHEMA.into()),
        Kind::FrameTransforms => (FrameTransforms::NAME, FrameTransforms::JSON_SCHEMA.into()),
        Kind::JointState => (JointStateMsg::NAME, JointStateMsg::JSON_SCHEMA.into()),
        Kind::Flat(f) => (f.name, super::foxglove::flat_json_schema(f).into()),
        Kind::SceneUpdate => (SceneUpdate::NAME, SceneUpdate::JSON_SCHEMA.into()),
        Kind::CompressedImage => (CompressedImage::NAME, CompressedImage::JSON_SCHEMA.into()),
        Kind::Log => (Log::NAME, Log::JSON_SCHEMA.into()),
    };
    let data: Cow<'static, [u8]> = match text {
        Cow::Borrowed(s) => Cow::Borrowed(s.as_bytes()),
        Cow::Owned(s) => Cow::Owned(s.into_bytes()),
    };
    SchemaSpec {
        name: name.to_string(),
        encoding: "jsonschema",
        data,
        message_encoding: "json",
    }
}

/// Encode `msg` into `out` (cleared first).
pub fn encode(encoding: Encoding, msg: Msg<'_>, out: &mut Vec<u8>) -> Result<(), String> {
    out.clear();
    match encoding {
        Encoding::Json => {
            let r = match msg {
                Msg::RobotDescription(m) => serde_json::to_writer(&mut *out, m),
                Msg::FrameTransforms(m) => serde_json::to_writer(&mut *out, m),
                Msg::JointState(m) => serde_json::to_writer(&mut *out, m),
                Msg::Flat(_, m) => m.write_json(out),
                Msg::SceneUpdate(m) => serde_json::to_writer(&mut *out, m),
                Msg::CompressedImage(m) => serde_json::to_writer(&mut *out, m),
                Msg::Log(m) => serde_json::to_writer(&mut *out, m),
            };
            r.map_err(|e| e.to_string())
        }
        Encoding::Protobuf => protobuf::encode(msg, out),
        Encoding::Ros2 => ros2::encode(msg, out),
    }
}

/// `x` rounded to the multiple of 2^e nearest to it, with 2^e the largest
/// power of two not above `10^-decimals` (half away from zero); exact in a
/// double. Non-finite values pass through; `-0` becomes `0`.
pub fn round_binary(x: f64, decimals: u32) -> f64 {
    if !x.is_finite() {
        return x;
    }
    // 2^e <= 10^-d  <=>  e <= -d log2(10).
    let e = (-(decimals as f64) * std::f64::consts::LOG2_10).floor() as i32;
    let step = 2f64.powi(e);
    let r = (x / step).round() * step;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// The rounding each encoding applies to a number written with `decimals`.
pub fn rounder(encoding: Encoding) -> fn(f64, u32) -> f64 {
    match encoding {
        Encoding::Json => super::precision::round_decimals,
        Encoding::Protobuf | Encoding::Ros2 => round_binary,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_rounding_is_within_half_the_decimal_step_and_short() {
        for d in 0..7u32 {
            let step = 10f64.powi(-(d as i32));
            let mut x = 0.271_828_f64;
            for k in 0..500 {
                x = (x * 7919.0 + 0.2713).fract();
                let v = (x - 0.5) * 10f64.powi((k % 7) - 2);
                let r = round_binary(v, d);
                assert!((r - v).abs() <= 0.5 * step, "{v} to {d}: {r}");
                // At most 53 - (bits of the binary exponent) significant
                // bits: the mantissa's low bits are zero for |v| < 2^20.
                if v.abs() < 1e3 {
                    assert_eq!(r.to_bits() & 0xff, 0, "{v} to {d}: {r:e}");
                }
            }
        }
        assert_eq!(round_binary(-1e-9, 3).to_bits(), 0);
        assert!(round_binary(f64::NAN, 3).is_nan());
    }
}
