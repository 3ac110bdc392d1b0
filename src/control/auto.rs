//! `AutoOr<T>`: a config value that is either the word `"auto"` or a number.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Either `"auto"` (the controller derives the value, documented per key) or a fixed value.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum AutoOr<T> {
    #[default]
    Auto,
    Value(T),
}

impl<T: Copy> AutoOr<T> {
    /// The fixed value, or `auto()` computed on demand.
    pub fn resolve(&self, auto: impl FnOnce() -> T) -> T {
        match self {
            AutoOr::Auto => auto(),
            AutoOr::Value(v) => *v,
        }
    }
    pub fn value(&self) -> Option<T> {
        match self {
            AutoOr::Auto => None,
            AutoOr::Value(v) => Some(*v),
        }
    }
}

impl<T: Serialize> Serialize for AutoOr<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AutoOr::Auto => s.serialize_str("auto"),
            AutoOr::Value(v) => v.serialize(s),
        }
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for AutoOr<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr<T> {
            Word(String),
            Value(T),
        }
        match Repr::<T>::deserialize(d)? {
            Repr::Word(w) if w == "auto" => Ok(AutoOr::Auto),
            Repr::Word(w) => Err(serde::de::Error::custom(format!(
                "expected \"auto\" or a number, got \"{w}\""
            ))),
            Repr::Value(v) => Ok(AutoOr::Value(v)),
        }
    }
}
