//! Reads a message of any encoding the recorder writes (JSON, protobuf,
//! ROS 2 CDR) back into one tree, [`Node`], from the channel's own schema:
//! field order kept, every double exactly as on the wire (JSON through
//! serde_json's correctly rounding parser), integers as integers, `null`
//! and NaN as [`Node::Null`].
//!
//! Protobuf through the schema's file descriptor set (any message, not only
//! the twin's); CDR through the `ros2msg` definition text (the types the
//! schema defines, with the primitives of the ROS 2 IDL).

use std::collections::BTreeMap;

/// A decoded value.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<Node>),
    Map(Vec<(String, Node)>),
}

impl Node {
    pub fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Node::Str(s) => Some(s),
            _ => None,
        }
    }
    /// The number, as a double.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Node::Float(x) => Some(*x),
            Node::Int(i) => Some(*i as f64),
            _ => None,
        }
    }
}

// ---------------------------------------------------------------------------
// JSON

impl<'de> serde::Deserialize<'de> for Node {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Node, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Node;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("JSON")
            }
            fn visit_unit<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_none<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_bool<E>(self, b: bool) -> Result<Node, E> {
                Ok(Node::Bool(b))
            }
            fn visit_i64<E>(self, i: i64) -> Result<Node, E> {
                Ok(Node::Int(i))
            }
            fn visit_u64<E: serde::de::Error>(self, u: u64) -> Result<Node, E> {
                Ok(i64::try_from(u).map_or(Node::Float(u as f64), Node::Int))
            }
            fn visit_f64<E>(self, x: f64) -> Result<Node, E> {
                Ok(Node::Float(x))
            }
            fn visit_str<E>(self, s: &str) -> Result<Node, E> {
                Ok(Node::Str(s.to_string()))
            }
            fn visit_string<E>(self, s: String) -> Result<Node, E> {
                Ok(Node::Str(s))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<Node, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = a.next_element()? {
                    v.push(x);
                }
                Ok(Node::List(v))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut a: A) -> Result<Node, A::Error> {
                let mut v = Vec::new();
                while let Some((k, x)) = a.next_entry::<String, Node>()? {
                    v.push((k, x));
                }
                Ok(Node::Map(v))
            }
        }
        d.deserialize_any(V)
    }
}

// ---------------------------------------------------------------------------
// Protobuf

use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FileDescriptorSet};

/// The message types of a file descriptor set, by full name (`.pkg.Msg`).
pub struct ProtoSchema {
    types: BTreeMap<String, DescriptorProto>,
    root: String,
}

impl ProtoSchema {
    pub fn new(name: &str, descriptor_set: &[u8]) -> Result<ProtoSchema, String> {
        let set = FileDescriptorSet::decode(descriptor_set).map_err(|e| e.to_string())?;
        let mut types = BTreeMap::new();
        fn add(prefix: &str, m: &DescriptorProto, types: &mut BTreeMap<String, DescriptorProto>) {
            let full = format!("{prefix}.{}", m.name());
            for n in &m.nested_type {
                add(&full, n, types);
            }
            types.insert(full, m.clone());
        }
        for f in &set.file {
            let pkg = if f.package().is_empty() {
                String::new()
            } else {
                format!(".{}", f.package())
            };
            for m in &f.message_type {
                add(&pkg, m, &mut types);
            }
        }
        let root = format!(".{name}");
        if !types.contains_key(&root) {
            return Err(format!("the schema has no message {name}"));
        }
        Ok(ProtoSchema { types, root })
    }

    pub fn decode(&self, data: &[u8]) -> Result<Node, String> {
        self.message(&self.root, data)
    }

    fn message(&self, name: &str, mut data: &[u8]) -> Result<Node, String> {
        let d = self
            .types
            .get(name)
            .ok_or_else(|| format!("no type {name}"))?;
        // Every field, in declaration order, with proto3's defaults.
        let mut values: Vec<(String, Node)> = d
            .field
            .iter()
            .map(|f| {
                let v = if f.label() == Label::Repeated {
                    Node::List(Vec::new())
                } else {
                    self.default(f)
                };
                (f.name().to_string(), v)
            })
            .collect();
        while !data.is_empty() {
            let key = prost::encoding::decode_varint(&mut data).map_err(|e| e.to_string())?;
            let (tag, wire) = ((key >> 3) as i32, (key & 7) as u8);
            let Some(k) = d.field.iter().position(|f| f.number() == tag) else {
                skip(wire, &mut data)?;
                continue;
            };
            let f = &d.field[k];
            let repeated = f.label() == Label::Repeated;
            let mut items = Vec::new();
            if wire == 2 && repeated && packable(f.r#type()) {
                let len =
                    prost::encoding::decode_varint(&mut data).map_err(|e| e.to_string())? as usize;
                let (mut packed, rest) = data.split_at(len.min(data.len()));
                data = rest;
                while !packed.is_empty() {
                    items.push(self.scalar(f, wire_of(f.r#type()), &mut packed)?);
                }
            } else {
                items.push(self.scalar(f, wire, &mut data)?);
            }
            let slot = &mut values[k].1;
            if repeated {
                if let Node::List(l) = slot {
                    l.extend(items);
                }
            } else if let Some(v) = items.pop() {
                *slot = v;
            }
        }
        Ok(Node::Map(values))
    }

    fn default(&self, f: &prost_types::FieldDescriptorProto) -> Node {
        match f.r#type() {
            Type::Double | Type::Float => Node::Float(0.0),
            Type::Bool => Node::Bool(false),
            Type::String => Node::Str(String::new()),
            Type::Bytes => Node::Bytes(Vec::new()),
            Type::Message | Type::Group => Node::Null,
            _ => Node::Int(0),
        }
    }

    fn scalar(
        &self,
        f: &prost_types::FieldDescriptorProto,
        wire: u8,
        data: &mut &[u8],
    ) -> Result<Node, String> {
        let take = |data: &mut &[u8], n: usize| -> Result<Vec<u8>, String> {
            if data.len() < n {
                return Err("truncated".into());
            }
            let (a, b) = data.split_at(n);
            *data = b;
            Ok(a.to_vec())
        };
        let varint =
            |data: &mut &[u8]| prost::encoding::decode_varint(data).map_err(|e| e.to_string());
        Ok(match (f.r#type(), wire) {
            (Type::Double, 1) => {
                let b = take(data, 8)?;
                float(f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
            }
            (Type::Float, 5) => {
                let b = take(data, 4)?;
                float(f64::from(f32::from_le_bytes(
                    b.try_into().unwrap_or([0; 4]),
                )))
            }
            (Type::Sint32 | Type::Sint64, 0) => {
                let u = varint(data)?;
                Node::Int(((u >> 1) as i64) ^ -((u & 1) as i64))
            }
            (Type::Int32 | Type::Int64 | Type::Enum, 0) => Node::Int(varint(data)? as i64),
            (Type::Uint32 | Type::Uint64, 0) => {
                let u = varint(data)?;
                i64::try_from(u).map_or(Node::Float(u as f64), Node::Int)
            }
            (Type::Bool, 0) => Node::Bool(varint(data)? != 0),
            (Type::Fixed64 | Type::Sfixed64, 1) => {
                let b = take(data, 8)?;
                Node::Int(i64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
            }
            (Type::Fixed32 | Type::Sfixed32, 5) => {
                let b = take(data, 4)?;
                Node::Int(i64::from(i32::from_le_bytes(
                    b.try_into().unwrap_or([0; 4]),
                )))
            }
            (Type::String, 2) => {
                let n = varint(data)? as usize;
                Node::Str(String::from_utf8_lossy(&take(data, n)?).into_owned())
            }
            (Type::Bytes, 2) => {
                let n = varint(data)? as usize;
                Node::Bytes(take(data, n)?)
            }
            (Type::Message, 2) => {
                let n = varint(data)? as usize;
                self.message(f.type_name(), &take(data, n)?)?
            }
            (ty, w) => return Err(format!("field {}: {ty:?} with wire type {w}", f.name())),
        })
    }
}

fn float(x: f64) -> Node {
    if x.is_nan() {
        Node::Null
    } else {
        Node::Float(x)
    }
}

fn packable(t: Type) -> bool {
    !matches!(t, Type::String | Type::Bytes | Type::Message | Type::Group)
}

fn wire_of(t: Type) -> u8 {
    match t {
        Type::Double | Type::Fixed64 | Type::Sfixed64 => 1,
        Type::Float | Type::Fixed32 | Type::Sfixed32 => 5,
        _ => 0,
    }
}

fn skip(wire: u8, data: &mut &[u8]) -> Result<(), String> {
    let n = match wire {
        0 => {
            prost::encoding::decode_varint(data).map_err(|e| e.to_string())?;
            0
        }
        1 => 8,
        5 => 4,
        2 => prost::encoding::decode_varint(data).map_err(|e| e.to_string())? as usize,
        w => return Err(format!("wire type {w}")),
    };
    if data.len() < n {
        return Err("truncated".into());
    }
    *data = &data[n..];
    Ok(())
}

// ---------------------------------------------------------------------------
// ROS 2 CDR

/// One field of a `.msg` definition.
#[derive(Debug, Clone)]
struct MsgField {
    name: String,
    ty: String,
    /// `None`: not an array; `Some(None)`: unbounded sequence; `Some(Some(n))`: fixed array.
    array: Option<Option<usize>>,
}

/// The types of a `ros2msg` schema.
pub struct Ros2Schema {
    types: BTreeMap<String, Vec<MsgField>>,
    root: String,
}

/// `pkg/msg/Type` and `pkg/Type` name the same type.
fn short_type(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", t] => format!("{pkg}/{t}"),
        _ => name.to_string(),
    }
}

impl Ros2Schema {
    pub fn new(name: &str, text: &str) -> Result<Ros2Schema, String> {
        let mut types = BTreeMap::new();
        let root = short_type(name);
        let pkg_of = |t: &str| t.split('/').next().unwrap_or("").to_string();
        let mut current = root.clone();
        let mut fields = Vec::new();
        for line in text.lines() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.starts_with("====") {
                types.insert(std::mem::take(&mut current), std::mem::take(&mut fields));
                continue;
            }
            if let Some(t) = line.strip_prefix("MSG:") {
                current = short_type(t.trim());
                continue;
            }
            let mut words = line.split_whitespace();
            let (Some(ty), Some(fname)) = (words.next(), words.next()) else {
                continue;
            };
            // Constants: `TYPE NAME=VALUE`.
            if fname.contains('=') || words.clone().next().is_some_and(|w| w.starts_with('=')) {
                continue;
            }
            let (base, array) = match ty.find('[') {
                Some(i) => {
                    let inside = ty[i + 1..].trim_end_matches(']');
                    let n = inside.trim_start_matches("<=").parse::<usize>().ok();
                    let fixed = if inside.starts_with("<=") { None } else { n };
                    (&ty[..i], Some(fixed))
                }
                None => (ty, None),
            };
            let base = match base {
                "Header" => "std_msgs/Header".to_string(),
                b if b.contains('/') => short_type(b),
                b if is_primitive(b) => b.to_string(),
                b => format!("{}/{b}", pkg_of(&current)),
            };
            fields.push(MsgField {
                name: fname.to_string(),
                ty: base,
                array,
            });
        }
        types.insert(current, fields);
        if !types.contains_key(&root) {
            return Err(format!("the schema does not define {name}"));
        }
        Ok(Ros2Schema { types, root })
    }

    pub fn decode(&self, data: &[u8]) -> Result<Node, String> {
        if data.len() < 4 {
            return Err("no CDR header".into());
        }
        if data[1] != 0x01 {
            return Err("only little-endian CDR is read".into());
        }
        let mut r = CdrReader {
            data: &data[4..],
            pos: 0,
        };
        self.read_type(&self.root, &mut r)
    }

    fn read_type(&self, ty: &str, r: &mut CdrReader) -> Result<Node, String> {
        let fields = self
            .types
            .get(ty)
            .ok_or_else(|| format!("no type {ty} in the schema"))?;
        let mut out = Vec::with_capacity(fields.len());
        for f in fields {
            let v = match f.array {
                None => self.read_one(&f.ty, r)?,
                Some(n) => {
                    let n = match n {
                        Some(n) => n,
                        None => r.u32()? as usize,
                    };
                    if f.ty == "uint8" || f.ty == "byte" {
                        Node::Bytes(r.take(n)?.to_vec())
                    } else {
                        let mut items = Vec::with_capacity(n.min(1 << 16));
                        for _ in 0..n {
                            items.push(self.read_one(&f.ty, r)?);
                        }
                        Node::List(items)
                    }
                }
            };
            out.push((f.name.clone(), v));
        }
        Ok(Node::Map(out))
    }

    fn read_one(&self, ty: &str, r: &mut CdrReader) -> Result<Node, String> {
        Ok(match ty {
            "bool" => Node::Bool(r.take(1)?[0] != 0),
            "byte" | "uint8" | "char" => Node::Int(i64::from(r.take(1)?[0])),
            "int8" => Node::Int(i64::from(r.take(1)?[0] as i8)),
            "int16" => Node::Int(i64::from(i16::from_le_bytes(r.fixed::<2>()?))),
            "uint16" => Node::Int(i64::from(u16::from_le_bytes(r.fixed::<2>()?))),
            "int32" => Node::Int(i64::from(i32::from_le_bytes(r.fixed::<4>()?))),
            "uint32" => Node::Int(i64::from(r.u32()?)),
            "int64" => Node::Int(i64::from_le_bytes(r.fixed::<8>()?)),
            "uint64" => {
                let u = u64::from_le_bytes(r.fixed::<8>()?);
                i64::try_from(u).map_or(Node::Float(u as f64), Node::Int)
            }
            "float32" => float(f64::from(f32::from_le_bytes(r.fixed::<4>()?))),
            "float64" => float(f64::from_le_bytes(r.fixed::<8>()?)),
            "string" | "wstring" => {
                let n = r.u32()? as usize;
                let b = r.take(n)?;
                let b = b.strip_suffix(&[0]).unwrap_or(b);
                Node::Str(String::from_utf8_lossy(b).into_owned())
            }
            "builtin_interfaces/Time" | "builtin_interfaces/Duration"
                if !self.types.contains_key(ty) =>
            {
                let sec = i32::from_le_bytes(r.fixed::<4>()?);
                let nsec = r.u32()?;
                Node::Map(vec![
                    ("sec".into(), Node::Int(i64::from(sec))),
                    ("nanosec".into(), Node::Int(i64::from(nsec))),
                ])
            }
            t => self.read_type(t, r)?,
        })
    }
}

fn is_primitive(t: &str) -> bool {
    matches!(
        t,
        "bool"
            | "byte"
            | "char"
            | "int8"
            | "uint8"
            | "int16"
            | "uint16"
            | "int32"
            | "uint32"
            | "int64"
            | "uint64"
            | "float32"
            | "float64"
            | "string"
            | "wstring"
    )
}

struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    fn align(&mut self, n: usize) {
        self.pos = self.pos.div_ceil(n) * n;
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.pos + n > self.data.len() {
            return Err("truncated CDR".into());
        }
        let b = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(b)
    }
    fn fixed<const N: usize>(&mut self) -> Result<[u8; N], String> {
        self.align(N);
        let b = self.take(N)?;
        Ok(b.try_into().unwrap_or([0; N]))
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.fixed::<4>()?))
    }
}

// ---------------------------------------------------------------------------

/// A channel's decoder, from its schema.
pub enum Decoder {
    Json,
    Protobuf(ProtoSchema),
    Ros2(Ros2Schema),
}

impl Decoder {
    /// The decoder of a channel with `message_encoding` and `schema`
    /// (`name`, `encoding`, `data`).
    pub fn new(
        message_encoding: &str,
        schema: Option<(&str, &str, &[u8])>,
    ) -> Result<Decoder, String> {
        match (message_encoding, schema) {
            ("json", _) => Ok(Decoder::Json),
            ("protobuf", Some((name, "protobuf", data))) => {
                Ok(Decoder::Protobuf(ProtoSchema::new(name, data)?))
            }
            ("cdr", Some((name, "ros2msg", data))) => Ok(Decoder::Ros2(Ros2Schema::new(
                name,
                &String::from_utf8_lossy(data),
            )?)),
            (enc, s) => Err(format!(
                "message encoding {enc:?} with schema encoding {:?}: this reader takes json, protobuf and cdr (ros2msg)",
                s.map(|s| s.1).unwrap_or("none")
            )),
        }
    }

    pub fn decode(&self, data: &[u8]) -> Result<Node, String> {
        match self {
            Decoder::Json => serde_json::from_slice(data).map_err(|e| e.to_string()),
            Decoder::Protobuf(s) => s.decode(data),
            Decoder::Ros2(s) => s.decode(data),
        }
    }
}
