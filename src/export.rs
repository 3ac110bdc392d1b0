//! `imstwin export FILE.mcap --format parquet|csv --out DIR`: the run as
//! tables, for pandas, polars, R or a spreadsheet. Reads every encoding the
//! recorder writes (JSON, protobuf, ROS 2 CDR: [`crate::log::decode`]).
//!
//! Tables (file stem from the topic, `/control/boom` -> `control.boom`):
//!
//! - one row per message of each channel, nested objects joined with `.`,
//!   arrays of numbers into one column per element named by the message's
//!   `name` array when it has one (`/joint_states`: `position.boom_rad`),
//!   arrays of transforms keyed by their `child_frame_id`
//!   (`/tf`: `transforms.boom.translation.x_m`);
//! - every other array of objects as its own long table, one row per
//!   element (`scene.entities.cubes`: one row per box, with the message's
//!   `log_time_ns`, and the index and `id` of each enclosing element:
//!   `entities_index`, `entities_id`); a line's points one row per point
//!   (`reference_path.entities.lines.points`);
//! - `signals`: the flat 100 Hz channels (`/control/*`, `/hydraulics/*`,
//!   `/energy`) and `/joint_states` joined on `log_time_ns`, columns
//!   prefixed with their table's name.
//!
//! Every table starts with `log_time_ns` (MCAP log time, simulated ns) and
//! `t_s` (the same time in s: `log_time_ns / 1e9`).
//!
//! Units: a column's name ends with its unit (`_m`, `_rad`, `_mm_s`, ...:
//! [`foxglove::unit_of_field`](crate::log::foxglove::unit_of_field)) from
//! the field's own name, the JSON Schema's description (`"... [rad]"`), or
//! what the message type's definition says ([`known_unit`]: Foxglove's and
//! ROS's positions in m, joint angles in rad); dimensionless numbers
//! (quaternion components, colours, valve commands) have none. Parquet
//! files carry the units per column (field metadata `unit`, and a `units`
//! JSON in the file's key-value metadata) with the run's metadata: the
//! MCAP's `imstwin` record (scenario, its SHA-256, seed, controller,
//! version, command line, encoding), the channel, schema and encoding.
//!
//! Values: every number exactly the decoded message's (bit for bit);
//! integers (Int64) where the schema or the value says so, floats
//! (Float64), booleans, text; absent values (JSON `null`, a NaN on the
//! wire: what a controller does not compute) are nulls. Bytes (the PNG of
//! a snapshot) as base64 text.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};

use crate::error::{Error, Result};
use crate::log::decode::{Decoder, Node};
use crate::log::foxglove::unit_of_field;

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

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Text(String),
}

/// One table: columns in first-seen order, their units, rows of cells.
#[derive(Default)]
pub struct Table {
    pub columns: Vec<String>,
    index: BTreeMap<String, usize>,
    pub units: BTreeMap<String, String>,
    /// Columns the schema declares integer (a float then stays a float).
    integer: BTreeMap<String, bool>,
    /// rows[r][c]; shorter rows are padded with nulls.
    pub rows: Vec<Vec<Cell>>,
    /// Channel, schema and message encoding, for the file's metadata.
    pub source: BTreeMap<String, String>,
}

impl Table {
    fn column(&mut self, name: &str) -> usize {
        match self.index.get(name) {
            Some(&c) => c,
            None => {
                let c = self.columns.len();
                self.columns.push(name.to_string());
                self.index.insert(name.to_string(), c);
                c
            }
        }
    }

    fn push(&mut self, cells: Vec<(String, Cell, Option<String>)>) {
        let mut row = vec![Cell::Null; self.columns.len()];
        for (name, value, unit) in cells {
            let c = self.column(&name);
            if row.len() <= c {
                row.resize(c + 1, Cell::Null);
            }
            if let Some(u) = unit {
                self.units.entry(name.clone()).or_insert(u);
            }
            if let Cell::Int(_) = value {
                self.integer.entry(name).or_insert(true);
            }
            row[c] = value;
        }
        self.rows.push(row);
    }

    /// The cell at row `r`, column `c`.
    pub fn cell(&self, r: usize, c: usize) -> &Cell {
        self.rows[r].get(c).unwrap_or(&Cell::Null)
    }
}

/// Units that JSON Schema descriptions declare, by property path: the text
/// in the last `[...]` of a description (`"... [rad]"`).
fn schema_units(schema: &serde_json::Value, prefix: &str, out: &mut BTreeMap<String, String>) {
    if let Some(props) = schema.get("properties").and_then(|p| p.as_object()) {
        for (name, sub) in props {
            let path = if prefix.is_empty() {
                name.clone()
            } else {
                format!("{prefix}.{name}")
            };
            let d = sub
                .get("description")
                .and_then(|d| d.as_str())
                .unwrap_or("");
            let unit = match (d.rfind('['), d.rfind(']')) {
                (Some(a), Some(b)) if b > a + 1 => Some(d[a + 1..b].trim().to_string()),
                // `sensor_msgs/JointState`'s arrays: the description is the unit.
                _ if ["rad", "rad/s", "N m"].contains(&d) => Some(d.to_string()),
                _ => None,
            };
            if let Some(u) = unit {
                out.insert(path.clone(), u);
            }
            schema_units(sub, &path, out);
            if let Some(items) = sub.get("items") {
                schema_units(items, &path, out);
            }
        }
    }
}

/// What the message types' definitions say of their fields' units (the
/// wire does not carry them): Foxglove's and ROS's positions, sizes and
/// translations in m, joint states in rad, rad/s, N m. `path` is the
/// field's path without array indices (`transforms.translation.x`).
pub fn known_unit(schema: &str, path: &str) -> Option<&'static str> {
    let leaf_parent = path.rsplit('.').nth(1).unwrap_or("");
    let joint_state = schema.contains("JointState");
    if joint_state {
        return match path.split('.').next() {
            Some("position") => Some("rad"),
            Some("velocity") => Some("rad/s"),
            Some("effort") => Some("N m"),
            _ => None,
        };
    }
    let is_xyz = path.ends_with(".x") || path.ends_with(".y") || path.ends_with(".z");
    match leaf_parent {
        "translation" | "position" | "size" | "points" if is_xyz => Some("m"),
        _ if path.ends_with("thickness") => Some("m"),
        _ => None,
    }
}

/// The column suffix of a unit (`N m` -> `n_m`, `rad/s` -> `rad_s`),
/// `None` for a dimensionless one.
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

/// How the leaves of one channel's messages are named and typed.
struct Naming {
    schema: String,
    json_units: BTreeMap<String, String>,
}

impl Naming {
    /// The unit of the leaf at `schema_path` named `leaf`.
    fn unit(&self, leaf: &str, schema_path: &str) -> Option<String> {
        if let Some(u) = unit_of_field(leaf) {
            return Some(u.to_string());
        }
        if let Some(u) = self.json_units.get(schema_path) {
            return Some(u.clone());
        }
        known_unit(&self.schema, schema_path).map(str::to_string)
    }

    /// The column name of a leaf: `path` plus the unit's suffix when its
    /// name does not carry it already.
    fn column(&self, path: &str, leaf: &str, schema_path: &str) -> (String, Option<String>) {
        let unit = self.unit(leaf, schema_path);
        let suffix = if unit_of_field(leaf).is_some() {
            None
        } else {
            unit.as_deref().and_then(suffix_for_unit)
        };
        let name = match suffix {
            Some(s) => format!("{path}_{s}"),
            None => path.to_string(),
        };
        (name, unit)
    }
}

fn join(a: &str, b: &str) -> String {
    if a.is_empty() {
        b.to_string()
    } else {
        format!("{a}.{b}")
    }
}

fn leaf_cell(v: &Node) -> Cell {
    match v {
        Node::Null => Cell::Null,
        Node::Bool(b) => Cell::Bool(*b),
        Node::Int(i) => Cell::Int(*i),
        Node::Float(x) if x.is_nan() => Cell::Null,
        Node::Float(x) => Cell::Float(*x),
        Node::Str(s) => Cell::Text(s.clone()),
        Node::Bytes(b) => {
            use base64::Engine as _;
            Cell::Text(base64::engine::general_purpose::STANDARD.encode(b))
        }
        Node::List(_) | Node::Map(_) => Cell::Null,
    }
}

/// Keys of the ancestors of a long table's rows: `(column, cell)`.
type Keys = Vec<(String, Cell, Option<String>)>;

/// The rows `value` gives: its own row's cells go to `row`; each array of
/// objects (but transforms keyed by `child_frame_id`) becomes rows of the
/// child table `<table>.<path>` in `children`, keyed by `keys` and the
/// element's index (and `id`).
#[allow(clippy::too_many_arguments)]
fn flatten(
    value: &Node,
    path: &str,
    schema_path: &str,
    naming: &Naming,
    table: &str,
    keys: &Keys,
    row: &mut Keys,
    children: &mut BTreeMap<String, Vec<Keys>>,
) {
    match value {
        Node::Map(map) => {
            let names: Option<Vec<&str>> =
                map.iter()
                    .find(|(k, _)| k == "name")
                    .and_then(|(_, v)| match v {
                        Node::List(l) => l.iter().map(Node::as_str).collect(),
                        _ => None,
                    });
            for (key, sub) in map {
                let sub_path = join(path, key);
                let sub_schema = join(schema_path, key);
                match (sub, &names) {
                    (Node::List(items), Some(names))
                        if key != "name"
                            && items.len() == names.len()
                            && items
                                .iter()
                                .all(|v| !matches!(v, Node::Map(_) | Node::List(_))) =>
                    {
                        for (n, item) in names.iter().zip(items) {
                            let (col, unit) =
                                naming.column(&format!("{sub_path}.{n}"), key, &sub_schema);
                            row.push((col, leaf_cell(item), unit));
                        }
                    }
                    _ => flatten(
                        sub,
                        &sub_path,
                        &sub_schema,
                        naming,
                        table,
                        keys,
                        row,
                        children,
                    ),
                }
            }
        }
        Node::List(items) if items.iter().any(|v| matches!(v, Node::Map(_))) => {
            let frames: Option<Vec<&str>> = items
                .iter()
                .map(|v| v.get("child_frame_id").and_then(Node::as_str))
                .collect();
            if let Some(frames) = frames
                .filter(|f| f.iter().collect::<std::collections::BTreeSet<_>>().len() == f.len())
            {
                for (f, item) in frames.iter().zip(items) {
                    flatten(
                        item,
                        &format!("{path}.{f}"),
                        schema_path,
                        naming,
                        table,
                        keys,
                        row,
                        children,
                    );
                }
                return;
            }
            let array = path.rsplit('.').next().unwrap_or(path).to_string();
            let child = join(table, path);
            for (i, item) in items.iter().enumerate() {
                let mut k = keys.clone();
                k.push((format!("{array}_index"), Cell::Int(i as i64), None));
                if let Some(id) = item.get("id").and_then(Node::as_str) {
                    k.push((format!("{array}_id"), Cell::Text(id.to_string()), None));
                }
                let mut own = k.clone();
                flatten(
                    item,
                    "",
                    schema_path,
                    naming,
                    &child,
                    &k,
                    &mut own,
                    children,
                );
                children.entry(child.clone()).or_default().push(own);
            }
        }
        Node::List(items) => {
            let leaf = path.rsplit('.').next().unwrap_or(path);
            for (i, item) in items.iter().enumerate() {
                let (col, unit) = naming.column(&format!("{path}.{i}"), leaf, schema_path);
                row.push((col, leaf_cell(item), unit));
            }
        }
        scalar => {
            let leaf = path.rsplit('.').next().unwrap_or(path);
            let (col, unit) = if matches!(scalar, Node::Float(_) | Node::Int(_) | Node::Null) {
                naming.column(path, leaf, schema_path)
            } else {
                (path.to_string(), None)
            };
            row.push((col, leaf_cell(scalar), unit));
        }
    }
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

/// The run's tables and metadata.
pub struct Export {
    pub tables: BTreeMap<String, Table>,
    /// The MCAP's `imstwin` metadata record.
    pub metadata: BTreeMap<String, String>,
}

/// Whether a topic is one of the flat signal channels `signals` joins.
fn is_signal(topic: &str) -> bool {
    topic.starts_with("/control/")
        || topic.starts_with("/hydraulics/")
        || topic == "/energy"
        || topic == "/joint_states"
}

/// Reads every message of `bytes` (an MCAP) into tables.
pub fn tables(bytes: &[u8], name: &str) -> Result<Export> {
    let bad_input = |what: String| Error::Usage(format!("{name}: {what}"));
    let stream =
        mcap::MessageStream::new(bytes).map_err(|e| bad_input(format!("not an MCAP file: {e}")))?;
    let mut out: BTreeMap<String, Table> = BTreeMap::new();
    let mut decoders: BTreeMap<u16, (Decoder, Naming)> = BTreeMap::new();
    for message in stream {
        let message =
            message.map_err(|e| bad_input(format!("not an MCAP file, or a damaged one: {e}")))?;
        let ch = &message.channel;
        let topic = ch.topic.clone();
        if let std::collections::btree_map::Entry::Vacant(slot) = decoders.entry(ch.id) {
            let schema = ch.schema.as_ref();
            let dec = Decoder::new(
                &ch.message_encoding,
                schema.map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..])),
            )
            .map_err(|e| bad_input(format!("channel {topic}: {e}")))?;
            let mut json_units = BTreeMap::new();
            if let Some(s) = schema.filter(|s| s.encoding == "jsonschema") {
                if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&s.data) {
                    schema_units(&v, "", &mut json_units);
                }
            }
            let schema_name = schema.map(|s| s.name.clone()).unwrap_or_default();
            slot.insert((
                dec,
                Naming {
                    schema: schema_name.clone(),
                    json_units,
                },
            ));
            let t = out.entry(table_name(&topic)).or_default();
            t.source.insert("channel".into(), topic.clone());
            t.source.insert("schema".into(), schema_name);
            t.source
                .insert("message_encoding".into(), ch.message_encoding.clone());
        }
        let (dec, naming) = &decoders[&ch.id];
        let value = dec.decode(&message.data).map_err(|e| {
            bad_input(format!(
                "channel {topic}, message {}: {e}",
                message.sequence
            ))
        })?;
        let keys: Keys = vec![
            (
                "log_time_ns".into(),
                Cell::Int(message.log_time as i64),
                Some("ns".into()),
            ),
            (
                "t_s".into(),
                Cell::Float(message.log_time as f64 * 1e-9),
                Some("s".into()),
            ),
        ];
        let stem = table_name(&topic);
        let mut row = keys[..1].to_vec();
        let mut children = BTreeMap::new();
        flatten(
            &value,
            "",
            "",
            naming,
            &stem,
            &keys,
            &mut row,
            &mut children,
        );
        // The log time in s, unless the message has its own `t_s` (the
        // twin's flat messages: equal to it to 1 us).
        if !row.iter().any(|(c, _, _)| c == "t_s") {
            row.insert(1, keys[1].clone());
        }
        out.get_mut(&stem).expect("registered").push(row);
        for (child, rows) in children {
            let t = out.entry(child).or_default();
            if t.source.is_empty() {
                t.source.insert("channel".into(), topic.clone());
                t.source.insert("schema".into(), naming.schema.clone());
            }
            for r in rows {
                t.push(r);
            }
        }
    }
    // Rows in log-time order (stable): a file may hold messages written
    // after later ones; readers index by log time.
    for table in out.values_mut() {
        table.rows.sort_by_key(|row| match row.first() {
            Some(Cell::Int(t)) => *t,
            _ => 0,
        });
    }
    let signals = signals_table(&out);
    if !signals.rows.is_empty() {
        out.insert("signals".into(), signals);
    }
    let metadata = read_metadata(bytes);
    Ok(Export {
        tables: out,
        metadata,
    })
}

/// The flat signal channels joined on `log_time_ns`.
fn signals_table(tables: &BTreeMap<String, Table>) -> Table {
    let mut by_time: BTreeMap<i64, Keys> = BTreeMap::new();
    let mut joined = Table::default();
    for (name, t) in tables {
        if !t.source.get("channel").is_some_and(|c| is_signal(c)) || name.contains(".header") {
            continue;
        }
        // Only the channel's own table (not a child table).
        if t.source.get("channel").map(|c| table_name(c)) != Some(name.clone()) {
            continue;
        }
        for r in 0..t.rows.len() {
            let Cell::Int(time) = t.cell(r, 0).clone() else {
                continue;
            };
            let row = by_time.entry(time).or_insert_with(|| {
                vec![
                    ("log_time_ns".into(), Cell::Int(time), Some("ns".into())),
                    (
                        "t_s".into(),
                        Cell::Float(time as f64 * 1e-9),
                        Some("s".into()),
                    ),
                ]
            });
            for (c, col) in t.columns.iter().enumerate().skip(2) {
                if col == "t_s" || col.starts_with("header.") || col.starts_with("name.") {
                    continue;
                }
                row.push((
                    format!("{name}.{col}"),
                    t.cell(r, c).clone(),
                    t.units.get(col).cloned(),
                ));
            }
        }
    }
    joined.source.insert(
        "channel".into(),
        "/control/*, /hydraulics/*, /energy, /joint_states joined on log_time_ns".into(),
    );
    for (_, row) in by_time {
        joined.push(row);
    }
    joined
}

/// The MCAP's metadata records, merged.
fn read_metadata(bytes: &[u8]) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::new();
    if let Ok(Some(summary)) = mcap::Summary::read(bytes) {
        for i in &summary.metadata_indexes {
            if let Ok(m) = mcap::read::metadata(bytes, i) {
                meta.extend(m.metadata);
            }
        }
    }
    meta
}

/// Writes the tables of `mcap_path` into `out_dir` (created); returns the
/// files written, in name order.
pub fn export(mcap_path: &Path, format: Format, out_dir: &Path) -> Result<Vec<PathBuf>> {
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
    let export = tables(&bytes, &mcap_path.display().to_string())?;
    // Every table against the input (an MCAP named like a table in the
    // folder) and each other, locked, before any is written.
    let paths: Vec<(String, PathBuf)> = export
        .tables
        .keys()
        .map(|name| {
            (
                format!("table {name}"),
                out_dir.join(format!("{name}.{}", format.extension())),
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
    for (table, (_, path)) in export.tables.values().zip(paths) {
        match format {
            Format::Parquet => write_parquet(&path, table, &export.metadata)?,
            Format::Csv => write_csv(&path, table)?,
        }
        written.push(path);
    }
    Ok(written)
}

/// The column's type from its values: Int64 when every value is an
/// integer, Float64 when every one is a number, Boolean, else Utf8.
fn column_type(table: &Table, c: usize) -> DataType {
    let (mut ints, mut nums, mut bools, mut n) = (true, true, true, 0);
    for r in 0..table.rows.len() {
        match table.cell(r, c) {
            Cell::Null => continue,
            Cell::Int(_) => bools = false,
            Cell::Float(_) => {
                ints = false;
                bools = false
            }
            Cell::Bool(_) => {
                ints = false;
                nums = false
            }
            Cell::Text(_) => {
                ints = false;
                nums = false;
                bools = false
            }
        }
        n += 1;
    }
    match (n, ints, nums, bools) {
        (0, ..) => DataType::Float64,
        (_, true, ..) => DataType::Int64,
        (_, _, true, _) => DataType::Float64,
        (_, _, _, true) => DataType::Boolean,
        _ => DataType::Utf8,
    }
}

fn text_of(v: &Cell) -> Option<String> {
    match v {
        Cell::Null => None,
        Cell::Bool(b) => Some(b.to_string()),
        Cell::Int(i) => Some(i.to_string()),
        // The shortest text that parses back to the same double.
        Cell::Float(x) => Some(format!("{x:?}")),
        Cell::Text(s) => Some(s.clone()),
    }
}

/// The table as one Arrow batch, each field with its `unit`.
pub fn record_batch(table: &Table) -> Result<RecordBatch> {
    let n = table.rows.len();
    let mut fields = Vec::with_capacity(table.columns.len());
    let mut arrays: Vec<ArrayRef> = Vec::with_capacity(table.columns.len());
    for (c, name) in table.columns.iter().enumerate() {
        let ty = column_type(table, c);
        let array: ArrayRef = match ty {
            DataType::Int64 => Arc::new(Int64Array::from_iter((0..n).map(
                |r| match table.cell(r, c) {
                    Cell::Int(i) => Some(*i),
                    _ => None,
                },
            ))),
            DataType::Float64 => {
                Arc::new(Float64Array::from_iter((0..n).map(
                    |r| match table.cell(r, c) {
                        Cell::Float(x) => Some(*x),
                        Cell::Int(i) => Some(*i as f64),
                        _ => None,
                    },
                )))
            }
            DataType::Boolean => {
                Arc::new(BooleanArray::from_iter((0..n).map(
                    |r| match table.cell(r, c) {
                        Cell::Bool(b) => Some(*b),
                        _ => None,
                    },
                )))
            }
            _ => Arc::new(StringArray::from_iter(
                (0..n).map(|r| text_of(table.cell(r, c))),
            )),
        };
        let mut field = Field::new(name, ty, true);
        if let Some(u) = table.units.get(name) {
            field = field.with_metadata([("unit".to_string(), u.clone())].into());
        }
        fields.push(field);
        arrays.push(array);
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays).map_err(|e| Error::Output {
        path: String::new(),
        message: format!("building the table: {e}"),
    })
}

/// Rows below which a table is written plainly: no dictionary, no
/// statistics, no compression (their headers outweigh what they save).
const SMALL_TABLE_ROWS: usize = 64;

fn write_parquet(path: &Path, table: &Table, meta: &BTreeMap<String, String>) -> Result<()> {
    use parquet::arrow::arrow_writer::ArrowWriterOptions;
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{Compression, ZstdLevel};
    use parquet::file::metadata::KeyValue;
    use parquet::file::properties::{EnabledStatistics, WriterProperties};
    let batch = record_batch(table)?;
    let small = table.rows.len() < SMALL_TABLE_ROWS;
    let mut kv: Vec<KeyValue> = meta
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    for (k, v) in &table.source {
        kv.push(KeyValue::new(k.clone(), v.clone()));
    }
    kv.push(KeyValue::new(
        "units".to_string(),
        serde_json::to_string(&table.units).unwrap_or_default(),
    ));
    let mut props = WriterProperties::builder()
        .set_key_value_metadata(Some(kv))
        .set_compression(if small {
            Compression::UNCOMPRESSED
        } else {
            Compression::ZSTD(ZstdLevel::default())
        });
    if small {
        props = props
            .set_dictionary_enabled(false)
            .set_statistics_enabled(EnabledStatistics::None);
    }
    let mut out = crate::output::AtomicFile::create(path)?;
    let file = out.file().try_clone().map_err(|e| Error::output(path, e))?;
    let options = ArrowWriterOptions::new()
        .with_properties(props.build())
        .with_skip_arrow_metadata(small);
    let mut writer = ArrowWriter::try_new_with_options(file, batch.schema(), options)
        .map_err(|e| Error::output(path, e))?;
    writer.write(&batch).map_err(|e| Error::output(path, e))?;
    writer.close().map_err(|e| Error::output(path, e))?;
    out.commit()?;
    Ok(())
}

/// RFC 4180 CSV: a header, `,` separators, fields with `,` `"` or line
/// breaks quoted; null as an empty field; floats as the shortest text that
/// reads back to the same double.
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
                text_of(table.cell(r, c))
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
