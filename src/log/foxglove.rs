//! Foxglove message types for JSON-encoded MCAP channels, each with the JSON
//! Schema and schema name Foxglove recognises, plus the schema of the twin's
//! own flat channels (`/control/<joint>`, `/hydraulics/<actuator>`, `/energy`).
//!
//! Field names and schema titles follow Foxglove's `jsonschema` definitions
//! (`foxglove.FrameTransforms`, `foxglove.CompressedImage`, `foxglove.Log`).
//! In JSON encoding, `bytes` fields are base64 strings.
//!
//! At 50 Hz, keep one [`FrameTransforms`] and update its poses in place
//! rather than building new strings every message.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A message type with a registered schema: pass these to
/// [`McapLog::channel`](super::McapLog::channel).
pub trait FoxgloveSchema {
    /// Schema name, e.g. `foxglove.FrameTransforms`.
    const NAME: &'static str;
    /// The JSON Schema text.
    const JSON_SCHEMA: &'static str;
}

/// A time as Foxglove writes it: whole seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Serialize, Deserialize)]
pub struct Timestamp {
    /// [s]
    pub sec: u64,
    /// [ns], in `0..1_000_000_000`
    pub nsec: u32,
}

impl Timestamp {
    /// Splits a time in nanoseconds (the MCAP log time) into seconds and nanoseconds.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    /// The time in nanoseconds (saturating past `u64::MAX`, ~584 years).
    pub fn as_ns(&self) -> u64 {
        self.sec
            .saturating_mul(1_000_000_000)
            .saturating_add(u64::from(self.nsec))
    }
}

/// A vector [m] (`foxglove.Vector3`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

/// A rotation (`foxglove.Quaternion`), stored x, y, z, w as Foxglove does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// The identity rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// From MuJoCo's order `[w, x, y, z]` (`xquat`, body `quat`).
    pub fn from_wxyz([w, x, y, z]: [f64; 4]) -> Self {
        Self { x, y, z, w }
    }
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// The pose of `child_frame_id` in `parent_frame_id` (`foxglove.FrameTransform`):
/// a point `p_child` in the child frame is `rotation * p_child + translation`
/// in the parent frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FrameTransform {
    pub timestamp: Timestamp,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    /// Origin of the child frame in the parent frame [m].
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// Several transforms in one message (`foxglove.FrameTransforms`), the
/// schema of `/tf`.
///
/// The twin sends one entry per body: `parent_frame_id` = the parent body's
/// URDF link name, `child_frame_id` = the body's link name, and the pose of
/// the body frame in its parent body's frame (MuJoCo: the body's `pos`/`quat`
/// composed with its joint motion), matching [`urdf_from_bodies`](super::urdf::urdf_from_bodies).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

/// A compressed image (`foxglove.CompressedImage`); `data` is base64 in JSON.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    pub timestamp: Timestamp,
    /// Camera frame (+x right, +y down, +z into the image); may be empty.
    pub frame_id: String,
    /// The encoded image file (PNG bytes for `format` = "png").
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
    /// `png`, `jpeg` or `webp`.
    pub format: String,
}

impl CompressedImage {
    /// A PNG image taken at `timestamp`.
    pub fn png(timestamp: Timestamp, frame_id: &str, png_bytes: Vec<u8>) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.to_string(),
            data: png_bytes,
            format: "png".to_string(),
        }
    }
}

/// Severity of a [`Log`] message; serialized as its integer value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum LogLevel {
    Unknown = 0,
    Debug = 1,
    Info = 2,
    Warning = 3,
    Error = 4,
    Fatal = 5,
}

impl Serialize for LogLevel {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u8(*self as u8)
    }
}

impl<'de> Deserialize<'de> for LogLevel {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        match u8::deserialize(deserializer)? {
            0 => Ok(Self::Unknown),
            1 => Ok(Self::Debug),
            2 => Ok(Self::Info),
            3 => Ok(Self::Warning),
            4 => Ok(Self::Error),
            5 => Ok(Self::Fatal),
            other => Err(serde::de::Error::custom(format!(
                "log level {other} is not in 0..=5"
            ))),
        }
    }
}

/// A log line (`foxglove.Log`), e.g. MuJoCo warnings or controller events on `/log`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    pub timestamp: Timestamp,
    pub level: LogLevel,
    pub message: String,
    /// Process or module name, e.g. `sim` or `control::ppc`.
    pub name: String,
    /// Source file, may be empty.
    pub file: String,
    /// Line in `file`, 0 when unknown.
    pub line: u32,
}

/// The URDF text, on `/robot_description`, where Foxglove's 3D panel reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotDescription {
    pub data: String,
}

/// The `timestamp` property shared by the schemas below.
macro_rules! time_schema {
    ($description:literal) => {
        concat!(
            r#"{"type":"object","title":"time","description":""#,
            $description,
            r#"","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#
        )
    };
}

impl FoxgloveSchema for FrameTransforms {
    const NAME: &'static str = "foxglove.FrameTransforms";
    const JSON_SCHEMA: &'static str = concat!(
        r#"{"title":"foxglove.FrameTransforms","description":"An array of FrameTransform messages","type":"object","properties":{"transforms":{"type":"array","description":"Array of transforms","items":{"title":"foxglove.FrameTransform","description":"A transform between two reference frames in 3D space","type":"object","properties":{"timestamp":"#,
        time_schema!("Timestamp of transform"),
        r#","parent_frame_id":{"type":"string","description":"Name of the parent frame"},"child_frame_id":{"type":"string","description":"Name of the child frame"},"translation":{"title":"foxglove.Vector3","description":"Translation component of the transform","type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"title":"foxglove.Quaternion","description":"Rotation component of the transform","type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#
    );
}

impl FoxgloveSchema for CompressedImage {
    const NAME: &'static str = "foxglove.CompressedImage";
    const JSON_SCHEMA: &'static str = concat!(
        r#"{"title":"foxglove.CompressedImage","description":"A compressed image","type":"object","properties":{"timestamp":"#,
        time_schema!("Timestamp of image"),
        r#","frame_id":{"type":"string","description":"Frame of reference for the image"},"data":{"type":"string","contentEncoding":"base64","description":"Compressed image data"},"format":{"type":"string","description":"Image format: webp, jpeg or png"}}}"#
    );
}

impl FoxgloveSchema for Log {
    const NAME: &'static str = "foxglove.Log";
    const JSON_SCHEMA: &'static str = concat!(
        r#"{"title":"foxglove.Log","description":"A log message","type":"object","properties":{"timestamp":"#,
        time_schema!("Timestamp of log message"),
        r#","level":{"title":"foxglove.LogLevel","description":"Log level","oneOf":[{"title":"UNKNOWN","const":0},{"title":"DEBUG","const":1},{"title":"INFO","const":2},{"title":"WARNING","const":3},{"title":"ERROR","const":4},{"title":"FATAL","const":5}]},"message":{"type":"string","description":"Log message"},"name":{"type":"string","description":"Process or node name"},"file":{"type":"string","description":"Filename"},"line":{"type":"integer","minimum":0,"description":"Line number in the file"}}}"#
    );
}

impl FoxgloveSchema for RobotDescription {
    /// Foxglove's URDF layer subscribes to the topic `/robot_description`
    /// and reads its `data` string whatever the schema; the ROS name keeps
    /// other tools that look for a string message happy.
    const NAME: &'static str = "std_msgs/String";
    const JSON_SCHEMA: &'static str = r#"{"title":"std_msgs/String","description":"URDF robot description","type":"object","properties":{"data":{"type":"string","description":"URDF XML"}}}"#;
}

/// `Vec<u8>` as a base64 string (standard alphabet, padded), as Foxglove
/// expects `bytes` fields in JSON.
mod base64_bytes {
    use base64::display::Base64Display;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    use base64::Engine as _;

    pub fn serialize<S: Serializer>(bytes: &[u8], serializer: S) -> Result<S::Ok, S::Error> {
        // Streams the encoding: no intermediate String.
        serializer.collect_str(&Base64Display::new(bytes, &STANDARD))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<u8>, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(deserializer)?;
        STANDARD
            .decode(text.as_bytes())
            .map_err(serde::de::Error::custom)
    }
}

/// The unit a field name's suffix declares (the project's naming rule:
/// `_m`, `_mm`, `_deg`, `_pa`, `_mpa`, `_n`, `_lpm` ...), as written in
/// `docs/mcap.md`; `None` for a name without a unit suffix. The longest
/// matching suffix wins (`velocity_mm_s` is mm/s, not s).
pub fn unit_of_field(name: &str) -> Option<&'static str> {
    const SUFFIXES: &[(&str, &str)] = &[
        ("_n_m_s_per_rad", "N m s/rad"),
        ("_rad_s", "rad/s"),
        ("_deg_s", "deg/s"),
        ("_mm_s", "mm/s"),
        ("_m_s", "m/s"),
        ("_n_m", "N m"),
        ("_kg_m2", "kg m^2"),
        ("_rad", "rad"),
        ("_deg", "deg"),
        ("_mm", "mm"),
        ("_mpa", "MPa"),
        ("_kpa", "kPa"),
        ("_bar", "bar"),
        ("_pa", "Pa"),
        ("_kn", "kN"),
        ("_lpm", "L/min"),
        ("_m3_s", "m^3/s"),
        ("_kj", "kJ"),
        ("_j", "J"),
        ("_kw", "kW"),
        ("_w", "W"),
        ("_kg", "kg"),
        ("_hz", "Hz"),
        ("_ms", "ms"),
        ("_s", "s"),
        ("_m", "m"),
        ("_n", "N"),
        ("_frac", "1"),
        ("_pct", "%"),
        ("_count", "1"),
    ];
    SUFFIXES
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix) && name.len() > suffix.len())
        .map(|(_, unit)| *unit)
}

/// One documented field of a flat number message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldDoc<'a> {
    pub name: &'a str,
    /// What the number is, in a sentence (its unit is added from the name).
    pub description: &'a str,
}

/// A JSON Schema for a flat object whose properties are all numbers, such
/// as the twin's `/control/<joint>` or `/energy` messages: every property
/// is `["number", "null"]` (serde_json writes a non-finite value as `null`,
/// which shows as a gap in Foxglove's plots) and carries a description with
/// the unit its name's suffix declares ([`unit_of_field`]).
pub fn number_object_schema(title: &str, fields: &[&str]) -> String {
    let docs: Vec<FieldDoc> = fields
        .iter()
        .map(|name| FieldDoc {
            name,
            description: "",
        })
        .collect();
    documented_object_schema(title, "", &docs)
}

/// The JSON Schema of a flat message type: numbers (`integer` for counts
/// and codes), each `null` where absent, with the unit its name declares.
pub fn flat_json_schema(f: &crate::log::encode::FlatSchema) -> String {
    let properties: serde_json::Map<String, serde_json::Value> = f
        .fields
        .iter()
        .map(|x| {
            let unit = unit_of_field(x.name).unwrap_or("1");
            let ty = if x.integer { "integer" } else { "number" };
            (
                x.name.to_string(),
                serde_json::json!({ "type": [ty, "null"], "description": format!("{} [{unit}]", x.name) }),
            )
        })
        .collect();
    serde_json::json!({ "title": f.name, "type": "object", "properties": properties }).to_string()
}

/// As [`number_object_schema`], with a description of the message and of
/// each field.
pub fn documented_object_schema(title: &str, description: &str, fields: &[FieldDoc]) -> String {
    let properties: serde_json::Map<String, serde_json::Value> = fields
        .iter()
        .map(|f| {
            let unit = unit_of_field(f.name).unwrap_or("1");
            let text = if f.description.is_empty() {
                format!("{} [{unit}]", f.name)
            } else {
                format!("{} [{unit}]", f.description)
            };
            (
                f.name.to_string(),
                serde_json::json!({ "type": ["number", "null"], "description": text }),
            )
        })
        .collect();
    let mut schema = serde_json::json!({
        "title": title,
        "type": "object",
        "properties": properties,
    });
    if !description.is_empty() {
        schema["description"] = serde_json::Value::String(description.to_string());
    }
    schema.to_string()
}

/// An RGBA colour, components in [0, 1] (`foxglove.Color`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

impl From<[f64; 4]> for Color {
    fn from([r, g, b, a]: [f64; 4]) -> Self {
        Self { r, g, b, a }
    }
}

/// A position and orientation (`foxglove.Pose`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// A cylinder along its z axis, centred on `pose` (`foxglove.CylinderPrimitive`):
/// `size.x`, `size.y` are the diameters [m] at the base, `size.z` the length [m].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CylinderPrimitive {
    pub pose: Pose,
    pub size: Vector3,
    /// Diameter of the bottom (-z) face relative to `size` [-].
    pub bottom_scale: f64,
    /// Diameter of the top (+z) face relative to `size` [-].
    pub top_scale: f64,
    pub color: Color,
}

/// A duration (`foxglove.Duration`), 0 = forever for a lifetime.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nsec: u32,
}

/// A key/value pair on an entity (`foxglove.KeyValuePair`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// One entity of a scene (`foxglove.SceneEntity`): the twin draws
/// cylinders, cubes and lines; the other primitive lists are written empty,
/// as the schema lists them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneEntity {
    pub timestamp: Timestamp,
    pub frame_id: String,
    /// Same id = replaces the entity of an earlier message.
    pub id: String,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<serde_json::Value>,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Vec<serde_json::Value>,
    pub cylinders: Vec<CylinderPrimitive>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<serde_json::Value>,
    pub texts: Vec<serde_json::Value>,
    pub models: Vec<serde_json::Value>,
}

/// Entities to add or replace (`foxglove.SceneUpdate`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneUpdate {
    pub deletions: Vec<SceneEntityDeletion>,
    pub entities: Vec<SceneEntity>,
}

impl FoxgloveSchema for SceneUpdate {
    const NAME: &'static str = "foxglove.SceneUpdate";
    const JSON_SCHEMA: &'static str = include_str!("schemas/foxglove.SceneUpdate.json");
}

/// A box centred on `pose` (`foxglove.CubePrimitive`), `size` its full
/// edge lengths [m].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CubePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

/// A polyline (`foxglove.LinePrimitive`); `type` 0 = line strip.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LinePrimitive {
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    /// Line width [m] (or pixels when `scale_invariant`).
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Vector3>,
    pub color: Color,
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

/// Removes entities (`foxglove.SceneEntityDeletion`): `type` 0 = the one
/// with `id`, 1 = all.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneEntityDeletion {
    pub timestamp: Timestamp,
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_from_field_names() {
        assert_eq!(unit_of_field("velocity_true_mm_s"), Some("mm/s"));
        assert_eq!(unit_of_field("p_a_mpa"), Some("MPa"));
        assert_eq!(unit_of_field("spool_a"), None);
    }
}
