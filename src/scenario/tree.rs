//! Operations on TOML trees: the deep merge of a scenario file onto the
//! serialized defaults, and the leaf walks behind the strictness checks.
//!
//! A path is a list of keys (a joint name may hold a dot); `dotted` joins
//! it for messages.

use toml::{Table, Value};

/// Tables tagged by `kind` (internally tagged enums): when the file names
/// another kind than the default, its table replaces the default's instead
/// of merging into it (the keys of one kind mean nothing to another).
const TAGGED: [&str; 2] = ["supply", "trajectory"];

/// Merge `over` onto `base`: tables merge key by key, recursively; any
/// other value (number, string, array, an array of tables) replaces.
pub fn merge(base: &mut Table, over: &Table) {
    merge_at(base, over, &mut Vec::new());
}

fn merge_at(base: &mut Table, over: &Table, path: &mut Vec<String>) {
    for (k, v) in over {
        path.push(k.clone());
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => {
                let tagged = path.len() == 1 && TAGGED.contains(&k.as_str());
                let other_kind = tagged
                    && matches!((b.get("kind"), o.get("kind")), (Some(bk), Some(ok)) if bk != ok);
                if other_kind {
                    *b = o.clone();
                } else {
                    merge_at(b, o, path);
                }
            }
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
        path.pop();
    }
}

/// Every leaf of `t` (a value that is not a table; arrays are leaves) with
/// its path.
pub fn leaves(t: &Table) -> Vec<(Vec<String>, Value)> {
    let mut out = Vec::new();
    walk(t, &mut Vec::new(), &mut out);
    out
}

fn walk(t: &Table, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, Value)>) {
    for (k, v) in t {
        path.push(k.clone());
        match v {
            Value::Table(sub) => walk(sub, path, out),
            other => out.push((path.clone(), other.clone())),
        }
        path.pop();
    }
}

/// The value at `path`, if any.
pub fn get<'a>(t: &'a Table, path: &[String]) -> Option<&'a Value> {
    let (first, rest) = path.split_first()?;
    let v = t.get(first)?;
    if rest.is_empty() {
        return Some(v);
    }
    match v {
        Value::Table(sub) => get(sub, rest),
        _ => None,
    }
}

/// The table at `path`, if there is one.
pub fn table<'a>(t: &'a Table, path: &[&str]) -> Option<&'a Table> {
    let mut node = t;
    for p in path {
        node = node.get(*p)?.as_table()?;
    }
    Some(node)
}

/// Mutable table at `path`, if there is one.
pub fn table_mut<'a>(t: &'a mut Table, path: &[&str]) -> Option<&'a mut Table> {
    let mut node = t;
    for p in path {
        node = node.get_mut(*p)?.as_table_mut()?;
    }
    Some(node)
}

/// `a.b.c` for messages.
pub fn dotted(path: &[String]) -> String {
    path.join(".")
}

/// The first place where `over` puts something that is not a table where
/// `shape` has a table (also an array element where `shape`'s element at
/// that place, or its first, is a table), with what was found there. A
/// table must be written as a table: serde would read an array into a
/// table's fields by position (`cylinder = [0.095]` as the bore).
pub fn shape_conflict(shape: &Table, over: &Table) -> Option<(Vec<String>, &'static str)> {
    let mut path = Vec::new();
    table_conflict(shape, over, &mut path)
}

fn table_conflict(
    shape: &Table,
    over: &Table,
    path: &mut Vec<String>,
) -> Option<(Vec<String>, &'static str)> {
    for (k, v) in over {
        if let Some(s) = shape.get(k) {
            path.push(k.clone());
            let found = value_conflict(s, v, path);
            path.pop();
            if found.is_some() {
                return found;
            }
        }
    }
    None
}

fn value_conflict(
    shape: &Value,
    over: &Value,
    path: &mut Vec<String>,
) -> Option<(Vec<String>, &'static str)> {
    match (shape, over) {
        (Value::Table(s), Value::Table(o)) => table_conflict(s, o, path),
        (Value::Table(_), other) => Some((path.clone(), other.type_str())),
        (Value::Array(s), Value::Array(o)) => {
            for (i, ov) in o.iter().enumerate() {
                let Some(sv) = s.get(i).or(s.first()) else {
                    break;
                };
                path.push(format!("[{i}]"));
                let found = value_conflict(sv, ov, path);
                path.pop();
                if found.is_some() {
                    return found;
                }
            }
            None
        }
        _ => None,
    }
}
