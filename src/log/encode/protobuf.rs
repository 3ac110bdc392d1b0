//! Protobuf: Foxglove's schemas (the `foxglove` crate's generated messages
//! and their file descriptor sets) for the `foxglove.*` channels, and
//! descriptor sets built here for the twin's own messages:
//!
//! - `imstwin.RobotDescription { string data = 1; }`
//! - `imstwin.JointState { imstwin.Header header = 1; repeated string name = 2;
//!   repeated double position = 3; repeated double velocity = 4; repeated double effort = 5; }`
//!   with `imstwin.Header { imstwin.Time stamp = 1; string frame_id = 2; }`,
//!   `imstwin.Time { uint32 sec = 1; uint32 nsec = 2; }` (ROS's shape)
//! - `imstwin.Control`, `imstwin.Hydraulics`, `imstwin.Supply`,
//!   `imstwin.Energy`: field k (from 1) of the flat message, `double`, or
//!   `sint64` for counts and codes.
//!
//! proto3 leaves a zero out of the wire; a reader fills it back in. A NaN
//! is written as a NaN.

use super::{FlatSchema, Kind, Msg, SchemaSpec};
use crate::log::foxglove as fx;
use foxglove::messages as pb;
use foxglove::Encode as _;
use prost::encoding::{encode_key, encode_varint, WireType};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, FieldDescriptorProto, FieldOptions, FileDescriptorProto, FileDescriptorSet,
};
use std::borrow::Cow;

fn foxglove_schema(s: Option<foxglove::Schema>) -> SchemaSpec {
    let s = s.expect("the foxglove crate gives every message a schema");
    SchemaSpec {
        name: s.name.clone(),
        encoding: "protobuf",
        data: Cow::Owned(s.data.into_owned()),
        message_encoding: "protobuf",
    }
}

fn field(
    name: &str,
    number: i32,
    label: Label,
    ty: Type,
    type_name: Option<&str>,
) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(label as i32),
        r#type: Some(ty as i32),
        type_name: type_name.map(str::to_string),
        json_name: Some(name.to_string()),
        options: (label == Label::Repeated && matches!(ty, Type::Double)).then(|| FieldOptions {
            packed: Some(true),
            ..FieldOptions::default()
        }),
        ..FieldDescriptorProto::default()
    }
}

fn message(name: &str, fields: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.to_string()),
        field: fields,
        ..DescriptorProto::default()
    }
}

/// A file descriptor set of one file `imstwin/<file>.proto` in package
/// `imstwin` holding `messages`.
fn descriptor_set(file: &str, messages: Vec<DescriptorProto>) -> Vec<u8> {
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some(format!("imstwin/{file}.proto")),
            package: Some("imstwin".into()),
            message_type: messages,
            syntax: Some("proto3".into()),
            ..FileDescriptorProto::default()
        }],
    }
    .encode_to_vec()
}

fn own(name: &str, data: Vec<u8>) -> SchemaSpec {
    SchemaSpec {
        name: name.to_string(),
        encoding: "protobuf",
        data: Cow::Owned(data),
        message_encoding: "protobuf",
    }
}

/// The descriptor of a flat message.
pub fn flat_descriptor(f: &FlatSchema) -> Vec<u8> {
    let fields = f
        .fields
        .iter()
        .enumerate()
        .map(|(k, x)| {
            let ty = if x.integer {
                Type::Sint64
            } else {
                Type::Double
            };
            field(x.name, k as i32 + 1, Label::Optional, ty, None)
        })
        .collect();
    descriptor_set(f.short_name(), vec![message(f.short_name(), fields)])
}

pub fn schema(kind: &Kind) -> SchemaSpec {
    match kind {
        Kind::FrameTransforms => foxglove_schema(pb::FrameTransforms::get_schema()),
        Kind::SceneUpdate => foxglove_schema(pb::SceneUpdate::get_schema()),
        Kind::CompressedImage => foxglove_schema(pb::CompressedImage::get_schema()),
        Kind::Log => foxglove_schema(pb::Log::get_schema()),
        Kind::RobotDescription => own(
            "imstwin.RobotDescription",
            descriptor_set(
                "RobotDescription",
                vec![message(
                    "RobotDescription",
                    vec![field("data", 1, Label::Optional, Type::String, None)],
                )],
            ),
        ),
        Kind::JointState => {
            let repeated_double = |n: &str, k| field(n, k, Label::Repeated, Type::Double, None);
            own(
                "imstwin.JointState",
                descriptor_set(
                    "JointState",
                    vec![
                        message(
                            "Time",
                            vec![
                                field("sec", 1, Label::Optional, Type::Uint32, None),
                                field("nsec", 2, Label::Optional, Type::Uint32, None),
                            ],
                        ),
                        message(
                            "Header",
                            vec![
                                field(
                                    "stamp",
                                    1,
                                    Label::Optional,
                                    Type::Message,
                                    Some(".imstwin.Time"),
                                ),
                                field("frame_id", 2, Label::Optional, Type::String, None),
                            ],
                        ),
                        message(
                            "JointState",
                            vec![
                                field(
                                    "header",
                                    1,
                                    Label::Optional,
                                    Type::Message,
                                    Some(".imstwin.Header"),
                                ),
                                field("name", 2, Label::Repeated, Type::String, None),
                                repeated_double("position", 3),
                                repeated_double("velocity", 4),
                                repeated_double("effort", 5),
                            ],
                        ),
                    ],
                ),
            )
        }
        Kind::Flat(f) => own(f.name, flat_descriptor(f)),
    }
}

fn ts(t: fx::Timestamp) -> Option<pb::Timestamp> {
    Some(pb::Timestamp::new(
        u32::try_from(t.sec).unwrap_or(u32::MAX),
        t.nsec,
    ))
}

fn v3(v: fx::Vector3) -> Option<pb::Vector3> {
    Some(pb::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    })
}

fn quat(q: fx::Quaternion) -> Option<pb::Quaternion> {
    Some(pb::Quaternion {
        x: q.x,
        y: q.y,
        z: q.z,
        w: q.w,
    })
}

fn pose(p: &fx::Pose) -> Option<pb::Pose> {
    Some(pb::Pose {
        position: v3(p.position),
        orientation: quat(p.orientation),
    })
}

fn color(c: fx::Color) -> Option<pb::Color> {
    Some(pb::Color {
        r: c.r,
        g: c.g,
        b: c.b,
        a: c.a,
    })
}

/// Our `/tf` message as Foxglove's protobuf message.
pub fn frame_transforms(m: &fx::FrameTransforms) -> pb::FrameTransforms {
    pb::FrameTransforms {
        transforms: m
            .transforms
            .iter()
            .map(|t| pb::FrameTransform {
                timestamp: ts(t.timestamp),
                parent_frame_id: t.parent_frame_id.clone(),
                child_frame_id: t.child_frame_id.clone(),
                translation: v3(t.translation),
                rotation: quat(t.rotation),
            })
            .collect(),
    }
}

/// Our scene message as Foxglove's protobuf message.
pub fn scene_update(m: &fx::SceneUpdate) -> pb::SceneUpdate {
    pb::SceneUpdate {
        deletions: m
            .deletions
            .iter()
            .map(|d| pb::SceneEntityDeletion {
                timestamp: ts(d.timestamp),
                r#type: i32::from(d.kind),
                id: d.id.clone(),
            })
            .collect(),
        entities: m
            .entities
            .iter()
            .map(|e| pb::SceneEntity {
                timestamp: ts(e.timestamp),
                frame_id: e.frame_id.clone(),
                id: e.id.clone(),
                lifetime: Some(pb::Duration::new(e.lifetime.sec, e.lifetime.nsec)),
                frame_locked: e.frame_locked,
                metadata: e
                    .metadata
                    .iter()
                    .map(|kv| pb::KeyValuePair {
                        key: kv.key.clone(),
                        value: kv.value.clone(),
                    })
                    .collect(),
                cubes: e
                    .cubes
                    .iter()
                    .map(|c| pb::CubePrimitive {
                        pose: pose(&c.pose),
                        size: v3(c.size),
                        color: color(c.color),
                    })
                    .collect(),
                cylinders: e
                    .cylinders
                    .iter()
                    .map(|c| pb::CylinderPrimitive {
                        pose: pose(&c.pose),
                        size: v3(c.size),
                        bottom_scale: c.bottom_scale,
                        top_scale: c.top_scale,
                        color: color(c.color),
                    })
                    .collect(),
                lines: e
                    .lines
                    .iter()
                    .map(|l| pb::LinePrimitive {
                        r#type: i32::from(l.kind),
                        pose: pose(&l.pose),
                        thickness: l.thickness,
                        scale_invariant: l.scale_invariant,
                        points: l
                            .points
                            .iter()
                            .map(|p| pb::Point3 {
                                x: p.x,
                                y: p.y,
                                z: p.z,
                            })
                            .collect(),
                        color: color(l.color),
                        colors: l.colors.iter().filter_map(|c| color(*c)).collect(),
                        indices: l.indices.clone(),
                    })
                    .collect(),
                ..pb::SceneEntity::default()
            })
            .collect(),
    }
}

/// A double field, written unless its bits are all zero (proto3's default).
fn put_double(tag: u32, x: f64, out: &mut Vec<u8>) {
    if x.to_bits() != 0 {
        encode_key(tag, WireType::SixtyFourBit, out);
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn put_len(tag: u32, bytes: &[u8], out: &mut Vec<u8>) {
    encode_key(tag, WireType::LengthDelimited, out);
    encode_varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

fn put_string(tag: u32, s: &str, out: &mut Vec<u8>) {
    if !s.is_empty() {
        put_len(tag, s.as_bytes(), out);
    }
}

fn put_packed(tag: u32, xs: &[f64], out: &mut Vec<u8>) {
    if xs.is_empty() {
        return;
    }
    encode_key(tag, WireType::LengthDelimited, out);
    encode_varint(8 * xs.len() as u64, out);
    for x in xs {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// A flat message: doubles (NaN written), whole numbers as zigzag varints
/// (a NaN count is left out: read back as absent).
pub fn encode_flat(schema: &FlatSchema, values: &[f64], out: &mut Vec<u8>) {
    for (k, (f, &x)) in schema.fields.iter().zip(values).enumerate() {
        let tag = k as u32 + 1;
        let x = f.decimals.map_or(x, |d| super::round_binary(x, d));
        if f.integer {
            if x.is_finite() && x != 0.0 {
                encode_key(tag, WireType::Varint, out);
                let n = x as i64;
                encode_varint(((n << 1) ^ (n >> 63)) as u64, out);
            }
        } else {
            put_double(tag, x, out);
        }
    }
}

pub fn encode(msg: Msg<'_>, out: &mut Vec<u8>) -> Result<(), String> {
    match msg {
        Msg::RobotDescription(m) => put_string(1, &m.data, out),
        Msg::JointState(m) => {
            let mut stamp = Vec::new();
            if m.header.stamp.sec != 0 {
                encode_key(1, WireType::Varint, &mut stamp);
                encode_varint(m.header.stamp.sec, &mut stamp);
            }
            if m.header.stamp.nsec != 0 {
                encode_key(2, WireType::Varint, &mut stamp);
                encode_varint(u64::from(m.header.stamp.nsec), &mut stamp);
            }
            let mut header = Vec::new();
            put_len(1, &stamp, &mut header);
            put_string(2, &m.header.frame_id, &mut header);
            put_len(1, &header, out);
            for n in &m.name {
                put_len(2, n.as_bytes(), out);
            }
            put_packed(3, &m.position, out);
            put_packed(4, &m.velocity, out);
            put_packed(5, &m.effort, out);
        }
        Msg::Flat(schema, m) => encode_flat(schema, &m.flat_values(), out),
        Msg::FrameTransforms(m) => {
            prost::Message::encode(&frame_transforms(m), out).map_err(|e| e.to_string())?
        }
        Msg::SceneUpdate(m) => {
            prost::Message::encode(&scene_update(m), out).map_err(|e| e.to_string())?
        }
        Msg::CompressedImage(m) => prost::Message::encode(
            &pb::CompressedImage {
                timestamp: ts(m.timestamp),
                frame_id: m.frame_id.clone(),
                data: m.data.clone().into(),
                format: m.format.clone(),
            },
            out,
        )
        .map_err(|e| e.to_string())?,
        Msg::Log(m) => prost::Message::encode(
            &pb::Log {
                timestamp: ts(m.timestamp),
                level: m.level as i32,
                message: m.message.clone(),
                name: m.name.clone(),
                file: m.file.clone(),
                line: m.line,
            },
            out,
        )
        .map_err(|e| e.to_string())?,
    }
    Ok(())
}
