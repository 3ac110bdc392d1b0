//! `imstwin export FILE.mcap --format parquet|csv --out DIR`: one table per
//! channel, for pandas, polars, R or a spreadsheet.
//!
//! Generic over the JSON channels: every message is flattened into columns,
//! nested objects joined with `.` (`translation.x_m`), arrays of scalars
//! into one column per element, named by the message's sibling `name` array
//! when there is one (`/joint_states`: `position.boom_rad`), else by index
//! (`position.0`); arrays of objects are keyed by their `child_frame_id`,
//! `id` or `name` when those are unique (`/tf`: `transforms.boom.translation.x_m`),
//! else by index. Every table starts with `log_time_ns` (MCAP log time,
//! simulated ns) and `t_s`.
//!
//! Units: a leaf whose name has no unit suffix gets the one its schema's
//! description declares (`"... [rad]"` -> `_rad`; see
//! [`foxglove::unit_of_field`](crate::log::foxglove::unit_of_field) for the
//! suffixes), so every numeric column says its unit when the writer
//! documented one.
//!
//! Types: a column whose values are all integers is Int64, all numbers
//! Float64, all booleans Boolean, else Utf8 (other JSON as its text);
//! `null` (the writer's NaN) is a null. Parquet files are zstd-compressed.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use serde_json::Value;

use crate::error::{Error, Result};

/// Output format of [`export`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Parquet,
    Csv,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "parquet" => Ok(Format::Parquet),
            "csv" => Ok(Format::Csv),
            other => Err(format!("--format {other:?}: allowed are parquet, csv")),
        }
    }
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Parquet => "parquet",
            Format::Csv => "csv",
        }
    }
}

/// One channel's rows as flattened cells, columns in first-seen order.
#[derive(Default)]
struct Table {
    columns: Vec<String>,
    index: BTreeMap<String, usize>,
    /// rows[r][c]; shorter rows are padded with nulls.
    rows: Vec<Vec<Value>>,
}

impl Table {
    fn push(&mut self, cells: Vec<(String, Value)>) {
        let mut row = vec![Value::Null; self.columns.len()];
        for (name, value) in cells {
            let c = match self.index.get(&name) {
                Some(&c) => c,
                None => {
                    let c = self.columns.len();
                    self.columns.push(name.clone());
                    self.index.insert(name, c);
                    row.push(Value::Null);
                    c
                }
            };
            row[c] = value;
        }
        self.rows.push(row);
    }
}

/// Units that schema descriptions declare, by property path, from a JSON
/// Schema: `"description": "... [rad]"` on a number (or number array).
fn schema_units(schema: &Value, prefix: &str, out: &mut BTreeMap<String, String>) {
    if let Some(props) = schema.get("properties").and_then(Value::as_object) {
        for (name, sub) in props {
            let path = if prefix.is_empty() {
                name.clone()
            } else {
                format!("{prefix}.{name}")
            };
            if let Some(unit) = sub
                .get("description")
                .and_then(Value::as_str)
                .and_then(unit_in_brackets)
            {
                out.insert(path.clone(), unit.to_string());
            }
            schema_units(sub, &path, out);
            if let Some(items) = sub.get("items") {
                schema_units(items, &format!("{path}[]"), out);
            }
        }
    }
}

/// The text in the last `[...]` of a description, e.g. `rad` of `"... [rad]"`.
fn unit_in_brackets(text: &str) -> Option<&str> {
    let end = text.rfind(']')?;
    let start = text[..end].rfind('[')?;
    let unit = text[start + 1..end].trim();
    (!unit.is_empty()).then_some(unit)
}

/// Column suffix for a unit, `None` for dimensionless ones.
fn suffix_for_unit(unit: &str) -> Option<String> {
    let s = match unit {
        "1" | "-" | "" => return None,
        "N m" => "n_m".to_string(),
        "m^2" => "m2".to_string(),
        "L/min" => "lpm".to_string(),
        other => other
            .to_lowercase()
            .replace(['/', ' '], "_")
            .replace('^', ""),
    };
    Some(s)
}

/// Flattens `value` into `(column, cell)` pairs (module doc).
fn flatten(
    value: &Value,
    path: &str,
    schema_path: &str,
    units: &BTreeMap<String, String>,
    out: &mut Vec<(String, Value)>,
) {
    let join = |a: &str, b: &str| {
        if a.is_empty() {
            b.to_string()
        } else {
            format!("{a}.{b}")
        }
    };
    match value {
        Value::Object(map) => {
            let names: Option<Vec<String>> =
                map.get("name").and_then(Value::as_array).and_then(|a| {
                    let n: Vec<String> = a
                        .iter()
                        .filter_map(|v| v.as_str().map(str::to_string))
                        .collect();
                    let unique: std::collections::BTreeSet<_> = n.iter().collect();
                    (n.len() == a.len() && unique.len() == n.len()).then_some(n)
                });
            for (key, sub) in map {
                let sub_path = join(path, key);
                let sub_schema = join(schema_path, key);
                match (sub, &names) {
                    (Value::Array(items), Some(names))
                        if key != "name"
                            && items.len() == names.len()
                            && items.iter().all(|v| !v.is_object()) =>
                    {
                        let suffix = leaf_suffix(key, &sub_schema, units);
                        for (n, item) in names.iter().zip(items) {
                            out.push((format!("{sub_path}.{n}{suffix}"), item.clone()));
                        }
                    }
                    _ => flatten(sub, &sub_path, &sub_schema, units, out),
                }
            }
        }
        Value::Array(items) => {
            let item_schema = format!("{schema_path}[]");
            let keys = object_keys(items);
            for (i, item) in items.iter().enumerate() {
                let label = keys
                    .as_ref()
                    .map_or_else(|| i.to_string(), |k| k[i].clone());
                if item.is_object() || item.is_array() {
                    flatten(item, &format!("{path}.{label}"), &item_schema, units, out);
                } else {
                    let leaf = path.rsplit('.').next().unwrap_or(path);
                    let suffix = leaf_suffix(leaf, schema_path, units);
                    out.push((format!("{path}.{label}{suffix}"), item.clone()));
                }
            }
        }
        scalar => {
            let leaf = path.rsplit('.').next().unwrap_or(path);
            let suffix = if scalar.is_number() || scalar.is_null() {
                leaf_suffix(leaf, schema_path, units)
            } else {
                String::new()
            };
            out.push((format!("{path}{suffix}"), scalar.clone()));
        }
    }
}

/// `_unit` to append to a leaf named `leaf` whose schema path is
/// `schema_path`, or "" when its name already has a unit or none is known.
fn leaf_suffix(leaf: &str, schema_path: &str, units: &BTreeMap<String, String>) -> String {
    if crate::log::foxglove::unit_of_field(leaf).is_some() {
        return String::new();
    }
    units
        .get(schema_path)
        .and_then(|u| suffix_for_unit(u))
        .map(|s| format!("_{s}"))
        .unwrap_or_default()
}

/// Labels for an array of objects: a unique `child_frame_id`, `id` or `name`.
fn object_keys(items: &[Value]) -> Option<Vec<String>> {
    if items.is_empty() || !items.iter().all(Value::is_object) {
        return None;
    }
    for key in ["child_frame_id", "id", "name"] {
        let labels: Option<Vec<String>> = items
            .iter()
            .map(|v| v.get(key).and_then(Value::as_str).map(str::to_string))
            .collect();
        if let Some(labels) = labels {
            let unique: std::collections::BTreeSet<_> = labels.iter().collect();
            if unique.len() == labels.len() && labels.iter().all(|l| !l.is_empty()) {
                return Some(labels);
            }
        }
    }
    None
}

/// File stem of a topic: `/control/boom` -> `control.boom`.
pub fn table_name(topic: &str) -> String {
    let t = topic.trim_start_matches('/').replace('/', ".");
    if t.is_empty() {
        "root".to_string()
    } else {
        t
    }
}

/// Writes one table per channel of `mcap_path` into `out_dir` (created);
/// returns the files written, in topic order.
pub fn export(mcap_path: &Path, format: Format, out_dir: &Path) -> Result<Vec<PathBuf>> {
    let bad_input = |what: String| Error::Usage(format!("{}: {what}", mcap_path.display()));
    // --out is a folder (or will be one): found before the MCAP is read.
    if let Ok(m) = std::fs::metadata(out_dir) {
        if !m.is_dir() {
            return Err(Error::Usage(format!(
                "--out {}: is {}, not a folder: export writes one table per channel into a folder",
                out_dir.display(),
                crate::input::kind_of(&m.file_type())
            )));
        }
    }
    let bytes = crate::input::read(mcap_path, crate::input::MAX_MCAP_BYTES)?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| bad_input(format!("not an MCAP file: {e}")))?;
    let mut tables: BTreeMap<String, Table> = BTreeMap::new();
    let mut units_by_topic: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for message in stream {
        let message =
            message.map_err(|e| bad_input(format!("not an MCAP file, or a damaged one: {e}")))?;
        let topic = message.channel.topic.clone();
        if message.channel.message_encoding != "json" {
            return Err(bad_input(format!(
                "channel {topic}: message encoding {:?}; export reads JSON channels only",
                message.channel.message_encoding
            )));
        }
        let units = units_by_topic.entry(topic.clone()).or_insert_with(|| {
            let mut u = BTreeMap::new();
            if let Some(schema) = &message.channel.schema {
                if let Ok(v) = serde_json::from_slice::<Value>(&schema.data) {
                    schema_units(&v, "", &mut u);
                }
            }
            u
        });
        let value: Value = serde_json::from_slice(&message.data).map_err(|e| {
            bad_input(format!(
                "channel {topic}, message {}: not JSON: {e}",
                message.sequence
            ))
        })?;
        let mut cells = vec![
            ("log_time_ns".to_string(), Value::from(message.log_time)),
            (
                "t_s".to_string(),
                Value::from(message.log_time as f64 * 1e-9),
            ),
        ];
        flatten(&value, "", "", units, &mut cells);
        tables.entry(topic).or_default().push(cells);
    }
    // Rows in log-time order (stable): a file may hold messages written
    // after later ones (snapshots and their /log lines come from the render
    // worker at the end of a run); readers index by log time.
    for table in tables.values_mut() {
        table
            .rows
            .sort_by_key(|row| row.first().and_then(Value::as_u64).unwrap_or(0));
    }
    // Every table against the input (an MCAP named like a table in the
    // folder) and each other, locked, before any is written.
    let paths: Vec<(String, PathBuf)> = tables
        .keys()
        .map(|topic| {
            (
                format!("table of {topic}"),
                out_dir.join(format!("{}.{}", table_name(topic), format.extension())),
            )
        })
        .collect();
    let mut inputs = crate::output::Inputs::new();
    inputs.add("the MCAP", mcap_path);
    std::fs::create_dir_all(out_dir).map_err(|e| Error::output(out_dir, e))?;
    let outputs: Vec<(&str, &Path)> = paths
        .iter()
        .map(|(w, p)| (w.as_str(), p.as_path()))
        .collect();
    let _plan = crate::output::plan(&inputs, &outputs, &crate::output::command_line())?;
    let mut written = Vec::new();
    for (table, (_, path)) in tables.values().zip(paths) {
        match format {
            Format::Parquet => write_parquet(&path, table)?,
            Format::Csv => write_csv(&path, table)?,
        }
        written.push(path);
    }
    Ok(written)
}

/// The column's type from its values (module doc).
fn column_type(table: &Table, c: usize) -> DataType {
    let values = table
        .rows
        .iter()
        .filter_map(|r| r.get(c))
        .filter(|v| !v.is_null());
    let (mut ints, mut nums, mut bools, mut n) = (true, true, true, 0);
    for v in values {
        n += 1;
        ints &= v.is_i64() || v.is_u64() && v.as_u64().is_some_and(|u| u <= i64::MAX as u64);
        nums &= v.is_number();
        bools &= v.is_boolean();
    }
    match (n, ints, nums, bools) {
        (0, ..) => DataType::Float64,
        (_, true, ..) => DataType::Int64,
        (_, _, true, _) => DataType::Float64,
        (_, _, _, true) => DataType::Boolean,
        _ => DataType::Utf8,
    }
}

fn cell(table: &Table, r: usize, c: usize) -> &Value {
    table.rows[r].get(c).unwrap_or(&Value::Null)
}

fn text_of(v: &Value) -> Option<String> {
    match v {
        Value::Null => None,
        Value::String(s) => Some(s.clone()),
        other => Some(other.to_string()),
    }
}

fn record_batch(table: &Table) -> Result<RecordBatch> {
    let n = table.rows.len();
    let mut fields = Vec::with_capacity(table.columns.len());
    let mut arrays: Vec<ArrayRef> = Vec::with_capacity(table.columns.len());
    for (c, name) in table.columns.iter().enumerate() {
        let ty = column_type(table, c);
        let array: ArrayRef = match ty {
            DataType::Int64 => Arc::new(Int64Array::from_iter(
                (0..n).map(|r| cell(table, r, c).as_i64()),
            )),
            DataType::Float64 => Arc::new(Float64Array::from_iter(
                (0..n).map(|r| cell(table, r, c).as_f64()),
            )),
            DataType::Boolean => Arc::new(BooleanArray::from_iter(
                (0..n).map(|r| cell(table, r, c).as_bool()),
            )),
            _ => Arc::new(StringArray::from_iter(
                (0..n).map(|r| text_of(cell(table, r, c))),
            )),
        };
        fields.push(Field::new(name, ty, true));
        arrays.push(array);
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays).map_err(|e| Error::Output {
        path: String::new(),
        message: format!("building the table: {e}"),
    })
}

fn write_parquet(path: &Path, table: &Table) -> Result<()> {
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{Compression, ZstdLevel};
    use parquet::file::properties::WriterProperties;
    let batch = record_batch(table)?;
    let mut out = crate::output::AtomicFile::create(path)?;
    let file = out.file().try_clone().map_err(|e| Error::output(path, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::default()))
        .build();
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(props))
        .map_err(|e| Error::output(path, e))?;
    writer.write(&batch).map_err(|e| Error::output(path, e))?;
    writer.close().map_err(|e| Error::output(path, e))?;
    out.commit()?;
    Ok(())
}

/// RFC 4180 CSV: a header, `,` separators, fields with `,` `"` or line
/// breaks quoted; null as an empty field; numbers as JSON writes them.
fn write_csv(path: &Path, table: &Table) -> Result<()> {
    let mut out = crate::output::AtomicFile::create(path)?;
    let mut w = std::io::BufWriter::new(out.file());
    let quote = |s: &str| {
        if s.contains([',', '"', '\n', '\r']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    };
    let header: Vec<String> = table.columns.iter().map(|c| quote(c)).collect();
    writeln!(w, "{}", header.join(",")).map_err(|e| Error::output(path, e))?;
    for r in 0..table.rows.len() {
        let line: Vec<String> = (0..table.columns.len())
            .map(|c| {
                text_of(cell(table, r, c))
                    .map(|s| quote(&s))
                    .unwrap_or_default()
            })
            .collect();
        writeln!(w, "{}", line.join(",")).map_err(|e| Error::output(path, e))?;
    }
    w.flush().map_err(|e| Error::output(path, e))?;
    drop(w);
    out.commit().map(|_| ())
}
