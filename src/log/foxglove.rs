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

// ---------------------------------------------------------------------------
// The twin's own flat channels: schemas with units and descriptions.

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

// ---------------------------------------------------------------------------
// Floats with the precision the signals carry.

/// Decimal places per kind of logged signal, in the unit of its field name.
/// Each is finer than what the signal carries (sensor noise and resolution,
/// `/work/shared/spec/rig-datasheets.md`), so rounding never hides a real
/// change, but drops the 10-12 digits of float noise beyond it:
pub mod precision {
    /// Piston positions [mm]: 1 um, 100 x finer than the 0.1 mm step of an
    /// encoder draw-wire sensor and 500 x finer than the cable sensors'
    /// ±0.5 mm noise.
    pub const POSITION_MM: u32 = 3;
    /// Piston speeds [mm/s]: 1 um/s.
    pub const VELOCITY_MM_S: u32 = 3;
    /// Lengths and speeds in metres [m], [m/s]: 1 um, 1 um/s.
    pub const POSITION_M: u32 = 6;
    /// Joint angles [deg]: 1e-4 deg = 1.7 urad, 5 um at the 3 m boom.
    pub const ANGLE_DEG: u32 = 4;
    /// Pressures [MPa]: 100 Pa, 10 x finer than the 1 kPa quantum of the
    /// pressure sensor model and 700 x finer than the ±0.07 MPa noise.
    pub const PRESSURE_MPA: u32 = 4;
    /// Flows [L/min]: 1 mL/min (a closed edge leaks ~0.1 L/min).
    pub const FLOW_LPM: u32 = 3;
    /// Spool positions and valve commands [-1, 1]: 1e-4 of full stroke.
    pub const FRACTION: u32 = 4;
    /// Forces [kN]: 1 N.
    pub const FORCE_KN: u32 = 3;
    /// Forces [N]: 1 N (100 Pa, the pressure step, on the 0.01 m^2 of a
    /// 110 mm bore is 1 N).
    pub const FORCE_N: u32 = 0;
    /// Dimensionless error surfaces (`s1`): 1e-6 (1 um for C2's metres).
    pub const SURFACE: u32 = 6;
    /// Counts and mode codes: whole numbers.
    pub const COUNT: u32 = 0;
    /// Positions in the 3-D view [m]: 1 mm (drawn geometry; /tf and
    /// /joint_states keep full precision).
    pub const DRAWING_M: u32 = 3;
    /// Quaternion components and colours in the 3-D view: 1e-4.
    pub const DRAWING_UNIT: u32 = 4;
    /// Energies [J]: 0.01 J (a dig cycle moves ~1e5 J).
    pub const ENERGY_J: u32 = 2;
    /// Masses [kg]: 1 g.
    pub const MASS_KG: u32 = 3;
    /// Times [s]: 1 us (the physics step is 1 ms).
    pub const TIME_S: u32 = 6;
}

/// `x` rounded to `decimals` places (half away from zero), as the double
/// nearest to that decimal, so that serde_json's shortest representation
/// prints at most `decimals` places (`0.1 + 0.2` -> `0.3`). Non-finite
/// values and values too large to round (|x| 10^decimals >= 2^53, where
/// every double is already an integer multiple of the step) pass through.
pub fn round_decimals(x: f64, decimals: u32) -> f64 {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let Some(&scale) = POW10.get(decimals as usize) else {
        return x;
    };
    let scaled = x * scale;
    if !scaled.is_finite() || scaled.abs() >= 9_007_199_254_740_992.0 {
        return x;
    }
    // n / 10^d: both exact, and IEEE division rounds correctly, so this is
    // the double nearest the decimal n * 10^-d.
    let rounded = scaled.round() / scale;
    if rounded == 0.0 {
        0.0
    } else {
        rounded
    }
}

/// A number serialised with `D` decimal places (see [`round_decimals`]);
/// NaN and infinities as `null`. Use as a field type,
/// `pressure_a_mpa: Fixed<{ precision::PRESSURE_MPA }>`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Fixed<const D: u32>(pub f64);

impl<const D: u32> Serialize for Fixed<D> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let x = round_decimals(self.0, D);
        if x.is_finite() {
            serializer.serialize_f64(x)
        } else {
            serializer.serialize_none()
        }
    }
}

impl<'de, const D: u32> Deserialize<'de> for Fixed<D> {
    fn deserialize<De: Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        Ok(Fixed(
            Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN),
        ))
    }
}

/// `serialize_with` helpers for plain `f64` fields:
/// `#[serde(serialize_with = "crate::log::foxglove::fixed::<3, _>")]`.
pub fn fixed<const D: u32, S: Serializer>(x: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    Fixed::<D>(*x).serialize(serializer)
}

// ---------------------------------------------------------------------------
// The hydraulic cylinders in the 3-D view (`foxglove.SceneUpdate`).

/// An RGBA colour, components in [0, 1] (`foxglove.Color`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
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

/// What the 3-D view needs to draw one hydraulic cylinder at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct CylinderDrawing {
    /// Entity id, e.g. `boom_cyl`.
    pub name: String,
    /// Barrel (cap-end) pin and rod-end pin in `world` [m] (MuJoCo `site_xpos`).
    pub barrel_pin_m: [f64; 3],
    pub rod_pin_m: [f64; 3],
    /// Pin-to-pin length fully retracted [m] and stroke [m] (the tendon range).
    pub retracted_m: f64,
    pub stroke_m: f64,
    /// Bore and rod diameters [m].
    pub bore_m: f64,
    pub rod_m: f64,
    /// Cap-side (A) and rod-side (B) chamber pressures [Pa].
    pub p_a_pa: f64,
    pub p_b_pa: f64,
}

/// Colour of a chamber at `p_pa` on a blue (0 Pa) -> red (`p_max_pa`) scale,
/// clamped; NaN is grey.
pub fn pressure_color(p_pa: f64, p_max_pa: f64) -> Color {
    if !p_pa.is_finite() || p_max_pa.is_nan() || p_max_pa <= 0.0 {
        return Color {
            r: 0.5,
            g: 0.5,
            b: 0.5,
            a: 1.0,
        };
    }
    let s = (p_pa / p_max_pa).clamp(0.0, 1.0);
    Color {
        r: 0.15 + 0.85 * s,
        g: 0.25 * (1.0 - s) + 0.15,
        b: 0.9 * (1.0 - s) + 0.1,
        a: 1.0,
    }
}

/// Distance from the rod-end pin to the barrel's mouth when fully
/// extended, and from the barrel pin to the barrel's cap, as a fraction of
/// the retracted length [-]: where the eyes and the gland sit.
pub const CYLINDER_EYE_FRACTION: f64 = 0.08;

/// The `/cylinders` message: one entity per cylinder in frame `world`, a
/// barrel from the barrel pin and a rod from the rod pin, along the pin
/// line, the barrel coloured by the cap-side pressure and the rod by the
/// rod-side pressure ([`pressure_color`] up to `p_max_pa`).
///
/// Geometry: with `e = CYLINDER_EYE_FRACTION * retracted` the barrel spans
/// `[e, retracted - e]` from the barrel pin and the rod `[0, stroke + e]`
/// back from the rod pin, so the rod just reaches the barrel mouth at full
/// extension and sits inside it otherwise. A cylinder whose pins coincide
/// or are not finite is left out.
pub fn cylinder_scene(
    timestamp: Timestamp,
    cylinders: &[CylinderDrawing],
    p_max_pa: f64,
) -> SceneUpdate {
    let entities = cylinders
        .iter()
        .filter_map(|c| {
            let d = [
                c.rod_pin_m[0] - c.barrel_pin_m[0],
                c.rod_pin_m[1] - c.barrel_pin_m[1],
                c.rod_pin_m[2] - c.barrel_pin_m[2],
            ];
            let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if !(length.is_finite() && length > 1e-9) {
                return None;
            }
            let u = d.map(|v| v / length);
            let orientation = z_to(u);
            let eye = CYLINDER_EYE_FRACTION * c.retracted_m;
            let along = |from: [f64; 3], dir: f64, s: f64| Vector3 {
                x: from[0] + dir * s * u[0],
                y: from[1] + dir * s * u[1],
                z: from[2] + dir * s * u[2],
            };
            let barrel_len = (c.retracted_m - 2.0 * eye).max(0.0);
            let rod_len = c.stroke_m + eye;
            let barrel = CylinderPrimitive {
                pose: Pose {
                    position: along(c.barrel_pin_m, 1.0, eye + 0.5 * barrel_len),
                    orientation,
                },
                size: Vector3 {
                    x: c.bore_m * 1.25,
                    y: c.bore_m * 1.25,
                    z: barrel_len,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: pressure_color(c.p_a_pa, p_max_pa),
            };
            let rod = CylinderPrimitive {
                pose: Pose {
                    position: along(c.rod_pin_m, -1.0, 0.5 * rod_len),
                    orientation,
                },
                size: Vector3 {
                    x: c.rod_m,
                    y: c.rod_m,
                    z: rod_len,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: pressure_color(c.p_b_pa, p_max_pa),
            };
            Some(SceneEntity {
                timestamp,
                frame_id: "world".to_string(),
                id: c.name.clone(),
                lifetime: Duration::default(),
                frame_locked: false,
                metadata: vec![
                    KeyValuePair {
                        key: "p_a_mpa".into(),
                        value: format!("{:.3}", c.p_a_pa / 1e6),
                    },
                    KeyValuePair {
                        key: "p_b_mpa".into(),
                        value: format!("{:.3}", c.p_b_pa / 1e6),
                    },
                    KeyValuePair {
                        key: "length_m".into(),
                        value: format!("{length:.4}"),
                    },
                ],
                cylinders: vec![barrel, rod],
                ..SceneEntity::default()
            })
        })
        .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The rotation taking +z onto the unit vector `u` (shortest arc).
fn z_to(u: [f64; 3]) -> Quaternion {
    // q = (1 + z.u, z x u), normalised; z x u = (-u_y, u_x, 0).
    let w = 1.0 + u[2];
    if w < 1e-12 {
        // u = -z: half a turn about x.
        return Quaternion {
            x: 1.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
    }
    let (x, y) = (-u[1], u[0]);
    let n = (w * w + x * x + y * y).sqrt();
    Quaternion {
        x: x / n,
        y: y / n,
        z: 0.0,
        w: w / n,
    }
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

/// The soil bed as drawn (display only): its depth below the ground [m],
/// its extent along world x [m] and to each side of y = 0 [m] -- larger
/// than the views' field, so it stands in for the floor the pictures hide
/// to show the cut below it.
pub const SOIL_BED_DEPTH_M: f64 = 0.6;
pub const SOIL_BED_X_M: [f64; 2] = [-8.0, 16.0];
pub const SOIL_BED_HALF_WIDTH_M: f64 = 10.0;
/// Thickness of the dark layer drawn on the floor of the cut [m].
pub const CUT_LAYER_M: f64 = 0.03;

/// What a box of the soil bed is: a flank beside the cut band, the band's
/// soil (lighter, so that the cut shows as a notch in its cross-section
/// against the flank behind it), or the floor of the cut (darker).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoilPart {
    Flank,
    Band,
    CutFloor,
}

impl SoilPart {
    pub fn color(self) -> Color {
        match self {
            SoilPart::Flank => SOIL_COLOR,
            SoilPart::Band => BAND_COLOR,
            SoilPart::CutFloor => CUT_COLOR,
        }
    }
}

/// The band of soil the bucket works in (its cross-section in the pictures).
pub const BAND_COLOR: Color = Color {
    r: 0.72,
    g: 0.58,
    b: 0.40,
    a: 1.0,
};

/// Undisturbed soil and the floor of the cut (darker: freshly cut).
pub const SOIL_COLOR: Color = Color {
    r: 0.55,
    g: 0.42,
    b: 0.27,
    a: 1.0,
};
pub const CUT_COLOR: Color = Color {
    r: 0.36,
    g: 0.25,
    b: 0.15,
    a: 1.0,
};
/// The payload (loose soil in the bucket) and the reference tip path.
pub const PAYLOAD_COLOR: Color = Color {
    r: 0.62,
    g: 0.47,
    b: 0.30,
    a: 1.0,
};
pub const PATH_COLOR: Color = Color {
    r: 0.1,
    g: 0.8,
    b: 0.2,
    a: 1.0,
};

/// What the 3-D view and the pictures draw of the soil: the ground height,
/// the cut band (width and centre y) and the profile as runs
/// `(x_start, x_end, surface_z)` [m] along world x (from
/// `SoilCut::runs`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SoilDrawing {
    pub ground_z_m: f64,
    pub band_width_m: f64,
    pub band_y_m: f64,
    pub runs: Vec<(f64, f64, f64)>,
}

impl SoilDrawing {
    /// The soil bed as boxes `(centre, size, cut?)` in world [m], all
    /// from [`SOIL_BED_DEPTH_M`] below the ground: two flanks at the ground
    /// height beside the cut band over [`SOIL_BED_X_M`], the band beyond
    /// the profile at the ground height, and per run of the band a box up
    /// to the run's surface height, its top [`CUT_LAYER_M`] a
    /// [`SoilPart::CutFloor`] where the run is below the ground.
    pub fn boxes(&self) -> Vec<([f64; 3], [f64; 3], SoilPart)> {
        let (Some(first), Some(last)) = (self.runs.first(), self.runs.last()) else {
            return Vec::new();
        };
        let [xa, xb] = SOIL_BED_X_M;
        let bottom = self.ground_z_m - SOIL_BED_DEPTH_M;
        let top = self.ground_z_m;
        let half = 0.5 * self.band_width_m;
        let mut out = Vec::new();
        for (ya, yb) in [
            (-SOIL_BED_HALF_WIDTH_M, self.band_y_m - half),
            (self.band_y_m + half, SOIL_BED_HALF_WIDTH_M),
        ] {
            if yb > ya {
                out.push((
                    [0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (top + bottom)],
                    [xb - xa, yb - ya, top - bottom],
                    SoilPart::Flank,
                ));
            }
        }
        let y = self.band_y_m;
        let w = self.band_width_m;
        let slab = |x0: f64, x1: f64, z0: f64, z1: f64, part: SoilPart| {
            (
                [0.5 * (x0 + x1), y, 0.5 * (z0 + z1)],
                [x1 - x0, w, z1 - z0],
                part,
            )
        };
        for (x0, x1) in [(xa, first.0), (last.1, xb)] {
            if x1 > x0 {
                out.push(slab(x0, x1, bottom, top, SoilPart::Band));
            }
        }
        for &(x0, x1, z) in &self.runs {
            let z_top = z.min(top);
            if z_top >= top {
                out.push(slab(x0, x1, bottom, top, SoilPart::Band));
            } else if z_top > bottom {
                let floor = (z_top - CUT_LAYER_M).max(bottom);
                if floor > bottom {
                    out.push(slab(x0, x1, bottom, floor, SoilPart::Band));
                }
                out.push(slab(x0, x1, floor, z_top, SoilPart::CutFloor));
            }
        }
        out
    }
}

/// The `/scene` message: the soil bed with the cut (entity `soil`, frame
/// `world`) and the payload as a box of its volume in the bucket (entity
/// `payload`, frame `payload`, frame-locked so it moves with the bucket;
/// deleted when the bucket is empty). `payload_size_m` all zero = empty.
pub fn work_scene(
    timestamp: Timestamp,
    soil: Option<&SoilDrawing>,
    payload_size_m: [f64; 3],
) -> SceneUpdate {
    let mut entities = Vec::new();
    let mut deletions = Vec::new();
    if let Some(s) = soil {
        let cubes = s
            .boxes()
            .into_iter()
            .map(|(c, size, part)| CubePrimitive {
                pose: Pose {
                    position: c.into(),
                    orientation: Quaternion::IDENTITY,
                },
                size: size.into(),
                color: part.color(),
            })
            .collect();
        entities.push(SceneEntity {
            timestamp,
            frame_id: "world".into(),
            id: "soil".into(),
            metadata: vec![KeyValuePair {
                key: "ground_z_m".into(),
                value: format!("{:.3}", s.ground_z_m),
            }],
            cubes,
            ..SceneEntity::default()
        });
    }
    if payload_size_m.iter().all(|v| *v > 0.0) {
        entities.push(SceneEntity {
            timestamp,
            frame_id: "payload".into(),
            id: "payload".into(),
            frame_locked: true,
            cubes: vec![CubePrimitive {
                pose: Pose::default(),
                size: payload_size_m.into(),
                color: PAYLOAD_COLOR,
            }],
            ..SceneEntity::default()
        });
    } else {
        deletions.push(SceneEntityDeletion {
            timestamp,
            kind: 0,
            id: "payload".into(),
        });
    }
    SceneUpdate {
        deletions,
        entities,
    }
}

/// The `/reference_path` message: the reference bucket-tip path in
/// `world` as a line strip (entity `reference_tip_path`), drawn once.
pub fn path_scene(timestamp: Timestamp, points_m: &[[f64; 3]]) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp,
            frame_id: "world".into(),
            id: "reference_tip_path".into(),
            lines: vec![LinePrimitive {
                kind: 0,
                pose: Pose::default(),
                thickness: 0.02,
                scale_invariant: false,
                points: points_m.iter().map(|&p| p.into()).collect(),
                color: PATH_COLOR,
                colors: Vec::new(),
                indices: Vec::new(),
            }],
            ..SceneEntity::default()
        }],
    }
}

/// Round every drawn number of a scene to the display precision:
/// positions and sizes to [`precision::DRAWING_M`], quaternions and colours
/// to [`precision::DRAWING_UNIT`].
pub fn round_scene(scene: &mut SceneUpdate) {
    round_scene_with(scene, round_decimals);
}

/// As [`round_scene`], with `round(x, decimals)` (the encoding's rounding,
/// [`crate::log::encode::rounder`]).
pub fn round_scene_with(scene: &mut SceneUpdate, round: fn(f64, u32) -> f64) {
    let m = |x: &mut f64| *x = round(*x, precision::DRAWING_M);
    let u = |x: &mut f64| *x = round(*x, precision::DRAWING_UNIT);
    let v3 = |v: &mut Vector3| {
        m(&mut v.x);
        m(&mut v.y);
        m(&mut v.z);
    };
    let pose = |p: &mut Pose| {
        v3(&mut p.position);
        let q = &mut p.orientation;
        for c in [&mut q.x, &mut q.y, &mut q.z, &mut q.w] {
            u(c);
        }
    };
    let color = |c: &mut Color| {
        for k in [&mut c.r, &mut c.g, &mut c.b, &mut c.a] {
            u(k);
        }
    };
    for e in &mut scene.entities {
        for c in &mut e.cylinders {
            pose(&mut c.pose);
            v3(&mut c.size);
            color(&mut c.color);
        }
        for c in &mut e.cubes {
            pose(&mut c.pose);
            v3(&mut c.size);
            color(&mut c.color);
        }
        for l in &mut e.lines {
            pose(&mut l.pose);
            l.points.iter_mut().for_each(v3);
            color(&mut l.color);
        }
    }
}

// ---------------------------------------------------------------------------
// Metadata.

/// The git revision the binary was built from: the `IMSTWIN_GIT_REVISION`
/// variable set at build time (by build.rs: `cargo:rustc-env`), else at run
/// time, else `"unknown"` (a build from a source archive).
pub fn git_revision() -> String {
    option_env!("IMSTWIN_GIT_REVISION")
        .map(str::to_string)
        .or_else(|| std::env::var("IMSTWIN_GIT_REVISION").ok())
        .filter(|s| !s.trim().is_empty())
        .unwrap_or_else(|| "unknown".to_string())
}

/// MuJoCo's integer version (`mj_version()`, e.g. 222) as `2.2.2`.
pub fn mujoco_version_text(version: i32) -> String {
    if version < 100 {
        return version.to_string();
    }
    format!("{}.{}.{}", version / 100, (version / 10) % 10, version % 10)
}

/// Nanoseconds since the Unix epoch of a wall-clock instant, for MCAP
/// attachment `create_time` (0 before 1970).
pub fn unix_ns(t: std::time::SystemTime) -> u64 {
    t.duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos().min(u128::from(u64::MAX)) as u64)
        .unwrap_or(0)
}

/// A wall-clock instant as RFC 3339 UTC with milliseconds,
/// `2026-12-15T17:05:59.123Z` (civil-from-days, no time-zone database).
pub fn utc_rfc3339(t: std::time::SystemTime) -> String {
    let ns = unix_ns(t);
    let secs = (ns / 1_000_000_000) as i64;
    let millis = (ns / 1_000_000) % 1000;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (h, m, s) = (rem / 3600, (rem / 60) % 60, rem % 60);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}.{millis:03}Z")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Logged values round-trip within the precision they are written with:
    /// |parse(json(Fixed<D>(x))) - x| <= 0.5e-D (plus one ulp of x), and
    /// the JSON has at most D decimals.
    #[test]
    fn fixed_precision_round_trips_within_half_a_step() {
        let mut x = 0.123_456_789_f64;
        for d in [2u32, 3, 4, 6] {
            for k in 0..2000 {
                // Deterministic spread over signs and magnitudes 1e-3 .. 1e4.
                x = (x * 7919.0 + 0.271_3).fract();
                let v = (x - 0.5) * 10f64.powi((k % 8) - 3);
                let text = match d {
                    2 => serde_json::to_string(&Fixed::<2>(v)),
                    3 => serde_json::to_string(&Fixed::<3>(v)),
                    4 => serde_json::to_string(&Fixed::<4>(v)),
                    _ => serde_json::to_string(&Fixed::<6>(v)),
                }
                .unwrap();
                let back: f64 = text.parse().unwrap();
                let step = 10f64.powi(-(d as i32));
                assert!(
                    (back - v).abs() <= 0.5 * step + 2.0 * f64::EPSILON * v.abs(),
                    "{v} with {d} decimals wrote {text}"
                );
                // No longer than the number printed with d decimals.
                let fixed_text = format!("{:.*}", d as usize, round_decimals(v, d));
                assert!(
                    text.len() <= fixed_text.len().max(3),
                    "{v} with {d} decimals wrote {text}, longer than {fixed_text}"
                );
            }
        }
        assert_eq!(
            serde_json::to_string(&Fixed::<3>(f64::NAN)).unwrap(),
            "null"
        );
        assert_eq!(
            serde_json::to_string(&Fixed::<1>(0.1 + 0.2)).unwrap(),
            "0.3"
        );
        assert_eq!(round_decimals(-0.0004, 3), 0.0);
    }

    /// The barrel starts an eye from the barrel pin, the rod ends at the rod
    /// pin, both along the pin line (the quaternion turns +z onto it).
    #[test]
    fn cylinder_scene_puts_barrel_and_rod_on_the_pin_line() {
        let c = CylinderDrawing {
            name: "boom_cyl".into(),
            barrel_pin_m: [0.7, 0.0, 0.58],
            rod_pin_m: [1.9, 0.0, 1.6],
            retracted_m: 1.21,
            stroke_m: 0.8,
            bore_m: 0.11,
            rod_m: 0.06,
            p_a_pa: 20e6,
            p_b_pa: 1e6,
        };
        let scene = cylinder_scene(Timestamp::from_ns(5), std::slice::from_ref(&c), 28e6);
        let e = &scene.entities[0];
        assert_eq!((e.id.as_str(), e.frame_id.as_str()), ("boom_cyl", "world"));
        let d: Vec<f64> = (0..3).map(|k| c.rod_pin_m[k] - c.barrel_pin_m[k]).collect();
        let len = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        let u: Vec<f64> = d.iter().map(|v| v / len).collect();
        for cyl in &e.cylinders {
            let q = cyl.pose.orientation;
            // R(q) * z = third column of the rotation matrix.
            let z = [
                2.0 * (q.x * q.z + q.w * q.y),
                2.0 * (q.y * q.z - q.w * q.x),
                1.0 - 2.0 * (q.x * q.x + q.y * q.y),
            ];
            for k in 0..3 {
                assert!((z[k] - u[k]).abs() < 1e-12, "axis {z:?} vs {u:?}");
            }
        }
        let rod = &e.cylinders[1];
        let p = rod.pose.position;
        let end = [p.x, p.y, p.z]
            .iter()
            .zip(&u)
            .map(|(p, u)| p + u * 0.5 * rod.size.z)
            .collect::<Vec<_>>();
        for (e, pin) in end.iter().zip(c.rod_pin_m) {
            assert!((e - pin).abs() < 1e-12);
        }
        assert!((rod.size.z - (c.stroke_m + CYLINDER_EYE_FRACTION * c.retracted_m)).abs() < 1e-12);
        // High cap pressure is redder than the low rod pressure.
        assert!(e.cylinders[0].color.r > e.cylinders[1].color.r);
    }

    #[test]
    fn metadata_texts() {
        assert_eq!(mujoco_version_text(222), "2.2.2");
        let t = std::time::UNIX_EPOCH + std::time::Duration::from_millis(1_797_354_359_123);
        assert_eq!(utc_rfc3339(t), "2026-12-15T17:05:59.123Z");
        assert_eq!(unit_of_field("velocity_true_mm_s"), Some("mm/s"));
        assert_eq!(unit_of_field("p_a_mpa"), Some("MPa"));
        assert_eq!(unit_of_field("spool_a"), None);
    }
}
