//! Every number inside a serializable value, with its key path, and the
//! way numbers are shown in messages.
//!
//! The checks that must see every number (the scenario's physical ranges,
//! `scenario::physical`; the finite and bounded check of what a run reports,
//! `sim::limits`) walk the value through [`numbers`] instead of listing
//! fields by hand, so a key or metric added later is never missed. NaN and
//! infinities come through as they are (JSON would turn them into `null`).

use serde::ser::{self, Serialize};

/// One number and where it is: `["energy", "pump_j"]`,
/// `["payload", "point", "[1]"]` (an array element is a segment `[i]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    pub path: Vec<String>,
    pub value: f64,
}

impl Found {
    /// `payload.point[1]`, `machine.arm.cylinder.bore_m`.
    pub fn key(&self) -> String {
        dotted(&self.path)
    }
}

/// A path as written in a scenario or a metrics file: segments joined by
/// `.`, array indices appended (`trajectory.waypoints[2].t`).
pub fn dotted(path: &[String]) -> String {
    let mut s = String::new();
    for p in path {
        if !(s.is_empty() || p.starts_with('[')) {
            s.push('.');
        }
        s.push_str(p);
    }
    s
}

/// Every number of `value` (integers as f64), in serialization order.
/// `None` and strings are skipped; a value that does not serialize gives
/// the numbers found before the failure.
pub fn numbers<T: Serialize + ?Sized>(value: &T) -> Vec<Found> {
    let mut out = Vec::new();
    let mut w = Walker {
        path: Vec::new(),
        out: &mut out,
    };
    let _ = value.serialize(&mut w);
    out
}

/// `v` for a message: exponent form from 1e15 up and below 1e-4 (a 1e300
/// written out is 300 digits), Rust's shortest round-trip form otherwise.
pub fn shown(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e15).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `text` with a long decimal number (what `{}` makes of 1e300) in
/// exponent form; any other text as it is.
pub fn shown_text(text: &str) -> String {
    if text.len() > 17 {
        if let Ok(v) = text.trim().parse::<f64>() {
            return shown(v);
        }
    }
    text.to_string()
}

#[derive(Debug)]
pub struct WalkError(String);

impl std::fmt::Display for WalkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for WalkError {}
impl ser::Error for WalkError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        WalkError(msg.to_string())
    }
}

struct Walker<'a> {
    path: Vec<String>,
    out: &'a mut Vec<Found>,
}

impl Walker<'_> {
    fn push(&mut self, v: f64) {
        self.out.push(Found {
            path: self.path.clone(),
            value: v,
        });
    }
    fn under<T: Serialize + ?Sized>(&mut self, seg: String, v: &T) -> Result<(), WalkError> {
        self.path.push(seg);
        let r = v.serialize(&mut *self);
        self.path.pop();
        r
    }
}

/// A map key as text (string keys as they are, numbers printed).
fn key_text<K: Serialize + ?Sized>(k: &K) -> String {
    match serde_json::to_value(k) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => "?".into(),
    }
}

pub struct Seq<'a, 'b> {
    w: &'a mut Walker<'b>,
    i: usize,
}

pub struct Map<'a, 'b> {
    w: &'a mut Walker<'b>,
    key: String,
    /// Segments pushed for a variant name (popped at the end).
    pushed: bool,
}

macro_rules! number {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, v: $t) -> Result<(), WalkError> {
            self.push(v as f64);
            Ok(())
        })*
    };
}

impl<'a, 'b> ser::Serializer for &'a mut Walker<'b> {
    type Ok = ();
    type Error = WalkError;
    type SerializeSeq = Seq<'a, 'b>;
    type SerializeTuple = Seq<'a, 'b>;
    type SerializeTupleStruct = Seq<'a, 'b>;
    type SerializeTupleVariant = Seq<'a, 'b>;
    type SerializeMap = Map<'a, 'b>;
    type SerializeStruct = Map<'a, 'b>;
    type SerializeStructVariant = Map<'a, 'b>;

    number!(serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
            serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64,
            serialize_f32: f32, serialize_f64: f64);

    fn serialize_bool(self, _: bool) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_char(self, _: char) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_str(self, _: &str) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_none(self) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), WalkError> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<(), WalkError> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), WalkError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), WalkError> {
        self.under(variant.to_string(), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Seq<'a, 'b>, WalkError> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Seq<'a, 'b>, WalkError> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Seq<'a, 'b>, WalkError> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Seq<'a, 'b>, WalkError> {
        self.path.push(variant.to_string());
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Map<'a, 'b>, WalkError> {
        Ok(Map {
            w: self,
            key: String::new(),
            pushed: false,
        })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Map<'a, 'b>, WalkError> {
        Ok(Map {
            w: self,
            key: String::new(),
            pushed: false,
        })
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Map<'a, 'b>, WalkError> {
        self.path.push(variant.to_string());
        Ok(Map {
            w: self,
            key: String::new(),
            pushed: true,
        })
    }
}

impl Seq<'_, '_> {
    fn element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), WalkError> {
        let seg = format!("[{}]", self.i);
        self.i += 1;
        self.w.under(seg, v)
    }
}

impl ser::SerializeSeq for Seq<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), WalkError> {
        self.element(v)
    }
    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}
impl ser::SerializeTuple for Seq<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), WalkError> {
        self.element(v)
    }
    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}
impl ser::SerializeTupleStruct for Seq<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), WalkError> {
        self.element(v)
    }
    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}
impl ser::SerializeTupleVariant for Seq<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), WalkError> {
        self.element(v)
    }
    fn end(self) -> Result<(), WalkError> {
        self.w.path.pop();
        Ok(())
    }
}
impl ser::SerializeMap for Map<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, k: &T) -> Result<(), WalkError> {
        self.key = key_text(k);
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), WalkError> {
        let k = std::mem::take(&mut self.key);
        self.w.under(k, v)
    }
    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}
impl ser::SerializeStruct for Map<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), WalkError> {
        self.w.under(key.to_string(), v)
    }
    fn end(self) -> Result<(), WalkError> {
        Ok(())
    }
}
impl ser::SerializeStructVariant for Map<'_, '_> {
    type Ok = ();
    type Error = WalkError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), WalkError> {
        self.w.under(key.to_string(), v)
    }
    fn end(self) -> Result<(), WalkError> {
        if self.pushed {
            self.w.path.pop();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[derive(serde::Serialize)]
    struct Inner {
        x_m: f64,
        tag: String,
        n: u64,
    }
    #[derive(serde::Serialize)]
    #[serde(tag = "kind")]
    enum Tagged {
        A { v: f64 },
    }
    #[derive(serde::Serialize)]
    struct Outer {
        a: Inner,
        list: Vec<f64>,
        map: BTreeMap<String, Inner>,
        none: Option<f64>,
        some: Option<f64>,
        tagged: Tagged,
    }

    #[test]
    fn every_number_with_its_path_nan_and_inf_kept() {
        let mut map = BTreeMap::new();
        map.insert(
            "arm".to_string(),
            Inner {
                x_m: f64::INFINITY,
                tag: "t".into(),
                n: u64::MAX,
            },
        );
        let v = Outer {
            a: Inner {
                x_m: 1.5,
                tag: "x".into(),
                n: 3,
            },
            list: vec![f64::NAN, 2.0],
            map,
            none: None,
            some: Some(-4.0),
            tagged: Tagged::A { v: 7.0 },
        };
        let found: Vec<(String, f64)> = numbers(&v)
            .into_iter()
            .map(|f| (f.key(), f.value))
            .collect();
        let keys: Vec<&str> = found.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            keys,
            [
                "a.x_m",
                "a.n",
                "list[0]",
                "list[1]",
                "map.arm.x_m",
                "map.arm.n",
                "some",
                "tagged.v"
            ]
        );
        assert!(found[2].1.is_nan());
        assert_eq!(found[4].1, f64::INFINITY);
        assert_eq!(found[5].1, u64::MAX as f64);
    }

    #[test]
    fn huge_and_tiny_numbers_are_shown_in_exponent_form() {
        assert_eq!(shown(1e300), "1e300");
        assert_eq!(shown(-2.5e-300), "-2.5e-300");
        assert_eq!(shown(0.095), "0.095");
        assert_eq!(shown(1500.0), "1500");
        assert_eq!(shown(f64::NAN), "NaN");
        assert_eq!(shown_text(&format!("{}", 1e300)), "1e300");
        assert_eq!(shown_text("\"x\""), "\"x\"");
    }
}
