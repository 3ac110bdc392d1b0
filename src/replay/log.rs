//! Reading a log (CSV, Parquet, MCAP) into the columns a map names, and
//! checking it: time present and increasing, no gap or run of missing
//! values longer than `log.max_gap_s`, commands within [-1, 1]. Every
//! error names the log file, the row and the column (exit code 2).
//!
//! Short gaps (documented in docs/calibration.md): a row missing in the
//! log, or a missing value (empty cell, `NaN`, JSON `null`) in a column,
//! is bridged when the time from the last value before it to the first
//! after it is at most `log.max_gap_s`: a command holds its last value, a
//! measured signal leaves those rows out of the fit. A longer gap is an
//! error.

use super::map::{ColumnSpec, Map};
use super::units::Quantity;
use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A log's file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Csv,
    Parquet,
    Mcap,
}

impl Format {
    /// From the map's `log.format`, else the file's extension.
    pub fn of(path: &Path, given: Option<&str>) -> Result<Format> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        match given.unwrap_or(ext.as_str()) {
            "csv" | "txt" => Ok(Format::Csv),
            "parquet" | "pq" => Ok(Format::Parquet),
            "mcap" => Ok(Format::Mcap),
            other => Err(Error::Inconsistent {
                file: path.display().to_string(),
                message: format!(
                    "log format {other:?} unknown: the file's extension or the map's log.format must be csv, parquet or mcap"
                ),
            }),
        }
    }
}

/// The named columns of a log, one value per row (NaN where missing).
#[derive(Debug, Clone)]
pub struct RawLog {
    pub path: PathBuf,
    pub format: Format,
    pub rows: usize,
    pub columns: BTreeMap<String, Vec<f64>>,
}

impl RawLog {
    /// How row `i` (0-based) is named in messages.
    pub fn row_name(&self, i: usize) -> String {
        match self.format {
            Format::Csv => format!("row {} (line {} of the file)", i + 1, i + 2),
            Format::Parquet => format!("row {}", i + 1),
            Format::Mcap => format!("row {} (message {} of the time topic)", i + 1, i + 1),
        }
    }
}

fn log_error(path: &Path, message: impl std::fmt::Display) -> Error {
    Error::Inconsistent {
        file: path.display().to_string(),
        message: message.to_string(),
    }
}

/// Read the columns `names` of the log at `path` (the first of `names` is
/// the time column: in an MCAP it decides the rows).
pub fn read_raw(path: &Path, format: Format, names: &[String], delimiter: u8) -> Result<RawLog> {
    let columns = match format {
        Format::Csv => read_csv(path, names, delimiter)?,
        Format::Parquet => read_parquet(path, names)?,
        Format::Mcap => read_mcap(path, names)?,
    };
    let rows = columns.values().next().map_or(0, Vec::len);
    Ok(RawLog {
        path: path.to_path_buf(),
        format,
        rows,
        columns,
    })
}

/// The columns of a file that lacks `name`, for the message.
fn missing(path: &Path, name: &str, have: &[String]) -> Error {
    let mut shown: Vec<&str> = have.iter().map(String::as_str).take(40).collect();
    if have.len() > 40 {
        shown.push("...");
    }
    log_error(
        path,
        format!(
            "the map names column {name:?}, which the log does not have (it has: {})",
            shown.join(", ")
        ),
    )
}

fn parse_cell(text: &str) -> Option<f64> {
    let t = text.trim();
    if t.is_empty() || t.eq_ignore_ascii_case("nan") || t.eq_ignore_ascii_case("null") || t == "NA"
    {
        return Some(f64::NAN);
    }
    t.parse::<f64>().ok()
}

fn read_csv(path: &Path, names: &[String], delimiter: u8) -> Result<BTreeMap<String, Vec<f64>>> {
    let mut rdr = csv::ReaderBuilder::new()
        .delimiter(delimiter)
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| log_error(path, format!("cannot read: {e}")))?;
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| log_error(path, format!("cannot read the header line: {e}")))?
        .iter()
        .map(str::to_string)
        .collect();
    let mut idx = Vec::with_capacity(names.len());
    for n in names {
        match header.iter().position(|h| h == n) {
            Some(i) => idx.push(i),
            None => return Err(missing(path, n, &header)),
        }
    }
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut rec = csv::StringRecord::new();
    let mut row = 0usize;
    loop {
        match rdr.read_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(log_error(path, format!("row {}: {e}", row + 1))),
        }
        for (k, &i) in idx.iter().enumerate() {
            let cell = rec.get(i).unwrap_or("");
            let v = parse_cell(cell).ok_or_else(|| {
                log_error(
                    path,
                    format!(
                        "row {} (line {}), column {:?}: {:?} is not a number",
                        row + 1,
                        rec.position().map_or(row + 2, |p| p.line() as usize),
                        names[k],
                        cell
                    ),
                )
            })?;
            cols[k].push(v);
        }
        row += 1;
    }
    Ok(names.iter().cloned().zip(cols).collect())
}

fn read_parquet(path: &Path, names: &[String]) -> Result<BTreeMap<String, Vec<f64>>> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{
        Float32Type, Float64Type, Int16Type, Int32Type, Int64Type, Int8Type, UInt16Type,
        UInt32Type, UInt64Type, UInt8Type,
    };
    use arrow_array::Array;
    use arrow_schema::DataType;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let file =
        std::fs::File::open(path).map_err(|e| log_error(path, format!("cannot read: {e}")))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| log_error(path, format!("not a Parquet file, or a damaged one: {e}")))?;
    let schema = builder.schema().clone();
    let have: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    let mut idx = Vec::new();
    for n in names {
        match have.iter().position(|h| h == n) {
            Some(i) => idx.push(i),
            None => return Err(missing(path, n, &have)),
        }
    }
    let reader = builder
        .build()
        .map_err(|e| log_error(path, format!("cannot read: {e}")))?;
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for batch in reader {
        let batch = batch.map_err(|e| log_error(path, format!("cannot read a row group: {e}")))?;
        for (k, &i) in idx.iter().enumerate() {
            let a = batch.column(i);
            let n = a.len();
            macro_rules! prim {
                ($t:ty) => {{
                    let p = a.as_primitive::<$t>();
                    (0..n)
                        .map(|r| {
                            if p.is_null(r) {
                                f64::NAN
                            } else {
                                p.value(r) as f64
                            }
                        })
                        .collect::<Vec<f64>>()
                }};
            }
            let v: Vec<f64> = match a.data_type() {
                DataType::Float64 => prim!(Float64Type),
                DataType::Float32 => prim!(Float32Type),
                DataType::Int64 => prim!(Int64Type),
                DataType::Int32 => prim!(Int32Type),
                DataType::Int16 => prim!(Int16Type),
                DataType::Int8 => prim!(Int8Type),
                DataType::UInt64 => prim!(UInt64Type),
                DataType::UInt32 => prim!(UInt32Type),
                DataType::UInt16 => prim!(UInt16Type),
                DataType::UInt8 => prim!(UInt8Type),
                DataType::Boolean => {
                    let b = a.as_boolean();
                    (0..n)
                        .map(|r| {
                            if b.is_null(r) {
                                f64::NAN
                            } else {
                                b.value(r) as u8 as f64
                            }
                        })
                        .collect()
                }
                DataType::Null => vec![f64::NAN; n],
                other => {
                    return Err(log_error(
                        path,
                        format!(
                            "column {:?} is of type {other}; a log's columns must be numbers",
                            names[k]
                        ),
                    ))
                }
            };
            cols[k].extend(v);
        }
    }
    Ok(names.iter().cloned().zip(cols).collect())
}

/// `TOPIC:FIELD` of an MCAP column.
fn split_topic<'a>(path: &Path, name: &'a str) -> Result<(&'a str, &'a str)> {
    name.rsplit_once(':')
        .filter(|(t, f)| !t.is_empty() && !f.is_empty())
        .ok_or_else(|| {
            log_error(
                path,
                format!("column {name:?}: an MCAP column is TOPIC:FIELD, e.g. \"/control/boom:u_a\" or \"/control/boom:log_time\""),
            )
        })
}

/// The number at `field` (dotted; array elements by index or by the
/// message's `name` array) in `msg`: NaN for JSON null, None if absent.
fn json_field(msg: &serde_json::Value, field: &str) -> Option<f64> {
    use serde_json::Value;
    let mut node = msg;
    let mut parent: Option<&Value> = None;
    for part in field.split('.') {
        let next = match node {
            Value::Object(m) => m.get(part),
            Value::Array(a) => match part.parse::<usize>() {
                Ok(i) => a.get(i),
                Err(_) => parent
                    .and_then(|p| p.get("name"))
                    .and_then(Value::as_array)
                    .and_then(|names| names.iter().position(|n| n.as_str() == Some(part)))
                    .and_then(|i| a.get(i)),
            },
            _ => None,
        }?;
        parent = Some(node);
        node = next;
    }
    match node {
        Value::Number(n) => n.as_f64(),
        Value::Null => Some(f64::NAN),
        Value::Bool(b) => Some(*b as u8 as f64),
        _ => None,
    }
}

fn read_mcap(path: &Path, names: &[String]) -> Result<BTreeMap<String, Vec<f64>>> {
    let bytes = std::fs::read(path).map_err(|e| log_error(path, format!("cannot read: {e}")))?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| log_error(path, format!("not an MCAP file: {e}")))?;
    let mut topics: BTreeMap<&str, Vec<(u64, serde_json::Value)>> = BTreeMap::new();
    let mut fields = Vec::new();
    for n in names {
        let (t, f) = split_topic(path, n)?;
        topics.entry(t).or_default();
        fields.push((t, f));
    }
    let mut seen_topics = std::collections::BTreeSet::new();
    for message in stream {
        let message = message
            .map_err(|e| log_error(path, format!("not an MCAP file, or a damaged one: {e}")))?;
        let topic = message.channel.topic.as_str();
        seen_topics.insert(topic.to_string());
        let Some(list) = topics.get_mut(topic) else {
            continue;
        };
        if message.channel.message_encoding != "json" {
            return Err(log_error(
                path,
                format!(
                    "topic {topic}: message encoding {:?}; replay reads JSON channels only",
                    message.channel.message_encoding
                ),
            ));
        }
        let v: serde_json::Value = serde_json::from_slice(&message.data).map_err(|e| {
            log_error(
                path,
                format!("topic {topic}, message {}: not JSON: {e}", message.sequence),
            )
        })?;
        list.push((message.log_time, v));
    }
    for (t, list) in topics.iter_mut() {
        if list.is_empty() {
            let have: Vec<String> = seen_topics.iter().cloned().collect();
            return Err(log_error(
                path,
                format!(
                    "the map names topic {t}, which the MCAP does not have (it has: {})",
                    have.join(", ")
                ),
            ));
        }
        list.sort_by_key(|(lt, _)| *lt);
    }
    // The rows: the time column's topic's messages.
    let (time_topic, _) = fields[0];
    let row_times: Vec<u64> = topics[time_topic].iter().map(|(lt, _)| *lt).collect();
    let tol = {
        let mut d: Vec<u64> = row_times.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_unstable();
        d.get(d.len() / 2).copied().unwrap_or(0) / 2
    };
    let mut out = BTreeMap::new();
    for (n, (t, f)) in names.iter().zip(&fields) {
        let list = &topics[t];
        let mut found_any = false;
        let values: Vec<f64> = row_times
            .iter()
            .map(|&rt| {
                let msg = if *t == time_topic {
                    list.binary_search_by_key(&rt, |(lt, _)| *lt)
                        .ok()
                        .map(|i| &list[i].1)
                } else {
                    nearest(list, rt, tol)
                };
                let v = msg.and_then(|m| {
                    if *f == "log_time" {
                        Some(rt as f64)
                    } else {
                        json_field(m, f)
                    }
                });
                found_any |= v.is_some();
                v.unwrap_or(f64::NAN)
            })
            .collect();
        if !found_any {
            let example: Vec<String> = list
                .first()
                .and_then(|(_, m)| m.as_object())
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default();
            return Err(log_error(
                path,
                format!(
                    "the map names column {n:?}: topic {t} has no field {f:?} (its fields: {})",
                    example.join(", ")
                ),
            ));
        }
        out.insert(n.clone(), values);
    }
    Ok(out)
}

/// The message of `list` (sorted by log time) nearest to `t`, within `tol` ns.
fn nearest(list: &[(u64, serde_json::Value)], t: u64, tol: u64) -> Option<&serde_json::Value> {
    let i = list.partition_point(|(lt, _)| *lt < t);
    let mut best: Option<(u64, &serde_json::Value)> = None;
    for k in [i.wrapping_sub(1), i] {
        if let Some((lt, m)) = list.get(k) {
            let d = lt.abs_diff(t);
            if d <= tol && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, m));
            }
        }
    }
    best.map(|(_, m)| m)
}

/// One measured (or reference) signal, in SI, on the log's rows.
#[derive(Debug, Clone)]
pub struct SignalLog {
    /// `boom.stroke`, `arm.p_a`, `supply.pressure`, `bucket.reference`.
    pub name: String,
    pub spec: ColumnSpec,
    /// SI values (NaN where missing).
    pub values: Vec<f64>,
}

impl SignalLog {
    pub fn quantity(&self) -> Quantity {
        self.spec.quantity
    }
    pub fn latency_s(&self) -> f64 {
        self.spec.column.latency_s
    }
}

/// One joint's columns on the log's rows.
#[derive(Debug, Clone)]
pub struct JointLog {
    pub name: String,
    /// Valve commands of ports A and B (missing values held), if logged.
    pub commands: Option<(Vec<f64>, Vec<f64>)>,
    /// Measured stroke (Length) or joint angle (Angle).
    pub position: Option<SignalLog>,
    pub p_a: Option<SignalLog>,
    pub p_b: Option<SignalLog>,
    /// The logged reference, stroke (Length) or angle (Angle).
    pub reference: Option<SignalLog>,
}

/// A log read through its map and checked: the rows of the replay window,
/// time from 0 at its first row.
#[derive(Debug, Clone)]
pub struct ReplayLog {
    pub path: PathBuf,
    /// Twin time of each row [s]: log time minus the first row's.
    pub t: Vec<f64>,
    /// The log's time of the first row [s].
    pub t0_log_s: f64,
    pub joints: Vec<JointLog>,
    pub supply_pressure: Option<SignalLog>,
    /// What was bridged or left out, for the report.
    pub notes: Vec<String>,
}

impl ReplayLog {
    /// The log's duration from the first to the last row [s].
    pub fn span_s(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// Every measured signal (position, pressures, supply), in report order.
    pub fn measured(&self) -> Vec<&SignalLog> {
        let mut v = Vec::new();
        for j in &self.joints {
            v.extend(j.position.iter());
            v.extend(j.p_a.iter());
            v.extend(j.p_b.iter());
        }
        v.extend(self.supply_pressure.iter());
        v
    }

    /// The median row period [s].
    pub fn median_period_s(&self) -> f64 {
        let mut d: Vec<f64> = self.t.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_by(f64::total_cmp);
        d.get(d.len() / 2).copied().unwrap_or(0.0)
    }

    /// Mean of `s` over the rows with `t <= window_s` (at least the first
    /// finite value).
    pub fn initial_value(&self, s: &SignalLog, window_s: f64) -> Option<f64> {
        let vals: Vec<f64> = s
            .values
            .iter()
            .zip(&self.t)
            .filter(|(v, t)| v.is_finite() && **t <= window_s + 1e-9)
            .map(|(v, _)| *v)
            .collect();
        if vals.is_empty() {
            return s
                .values
                .iter()
                .copied()
                .find(|v| v.is_finite())
                .filter(|_| window_s == 0.0);
        }
        Some(vals.iter().sum::<f64>() / vals.len() as f64)
    }
}

/// Read the log at `path` through `map` and check it.
pub fn load(path: &Path, map: &Map) -> Result<ReplayLog> {
    let l = &map.file.log;
    let format = Format::of(path, l.format.as_deref())?;
    let delimiter = l.delimiter.as_deref().map_or(b',', |d| d.as_bytes()[0]);
    // The time column first (an MCAP's rows are its topic's messages).
    let mut names = vec![l.time.column.clone()];
    for n in map.column_names() {
        if !names.contains(&n) {
            names.push(n);
        }
    }
    let raw = read_raw(path, format, &names, delimiter)?;
    resolve(&raw, map)
}

/// Check the raw columns and turn them into a [`ReplayLog`].
pub fn resolve(raw: &RawLog, map: &Map) -> Result<ReplayLog> {
    let path = raw.path.as_path();
    let l = &map.file.log;
    let time_raw = &raw.columns[&l.time.column];
    if raw.rows < 2 {
        return Err(log_error(
            path,
            format!("{} rows: a replay needs at least two", raw.rows),
        ));
    }
    let time: Vec<f64> = time_raw.iter().map(|&v| map.time.si(v)).collect();
    for i in 0..raw.rows {
        if !time[i].is_finite() {
            return Err(log_error(
                path,
                format!(
                    "{}: time column {:?} is missing or not finite",
                    raw.row_name(i),
                    l.time.column
                ),
            ));
        }
        if i > 0 && time[i] <= time[i - 1] {
            return Err(log_error(
                path,
                format!(
                    "{}: time {} s is not after the row before ({} s): time must increase (column {:?})",
                    raw.row_name(i),
                    time[i],
                    time[i - 1],
                    l.time.column
                ),
            ));
        }
    }
    // The window.
    let first = match l.start_s {
        Some(s) => time.partition_point(|&t| t < s),
        None => 0,
    };
    let last = match l.end_s {
        Some(e) => time.partition_point(|&t| t <= e),
        None => raw.rows,
    };
    if last < first + 2 {
        return Err(log_error(
            path,
            format!(
                "log.start_s / log.end_s leave {} rows of the log's {} (time {} .. {} s): a replay needs at least two",
                last.saturating_sub(first),
                raw.rows,
                time[0],
                time[raw.rows - 1]
            ),
        ));
    }
    let rows = first..last;
    let t0 = time[first];
    let t: Vec<f64> = time[rows.clone()].iter().map(|&v| v - t0).collect();
    for i in 1..t.len() {
        let dt = t[i] - t[i - 1];
        if dt > l.max_gap_s + 1e-12 {
            return Err(log_error(
                path,
                format!(
                    "a gap of {dt:.4} s between {} (t = {} s) and {} (t = {} s) is longer than log.max_gap_s = {} s; \
                     raise log.max_gap_s to bridge it, or replay a part with log.start_s / log.end_s",
                    raw.row_name(first + i - 1),
                    time[first + i - 1],
                    raw.row_name(first + i),
                    time[first + i],
                    l.max_gap_s
                ),
            ));
        }
    }
    let mut notes = Vec::new();
    let column_of = |spec: &ColumnSpec| -> Vec<f64> {
        raw.columns[&spec.column.column][rows.clone()]
            .iter()
            .map(|&v| spec.si(v))
            .collect()
    };
    // A run of missing values: None, or the error for a run longer than the gap.
    let check_runs = |spec: &ColumnSpec,
                      v: &[f64],
                      held: bool,
                      notes: &mut Vec<String>|
     -> Result<()> {
        let mut i = 0;
        let mut missing = 0;
        while i < v.len() {
            if v[i].is_finite() {
                i += 1;
                continue;
            }
            let start = i;
            while i < v.len() && !v[i].is_finite() {
                i += 1;
            }
            missing += i - start;
            let before = start.checked_sub(1);
            if held && before.is_none() {
                return Err(log_error(
                    path,
                    format!(
                        "{}, column {:?} ({}): the first value is missing; a command needs a value to start from",
                        raw.row_name(first + start),
                        spec.column.column,
                        spec.key
                    ),
                ));
            }
            let t_from = before.map_or(t[0], |b| t[b]);
            let t_to = if i < v.len() { t[i] } else { t[v.len() - 1] };
            if t_to - t_from > l.max_gap_s + 1e-12 {
                return Err(log_error(
                    path,
                    format!(
                        "{}, column {:?} ({}): {} missing values (NaN or empty) from t = {} s for {:.4} s, \
                         longer than log.max_gap_s = {} s",
                        raw.row_name(first + start),
                        spec.column.column,
                        spec.key,
                        i - start,
                        t[start],
                        t_to - t_from,
                        l.max_gap_s
                    ),
                ));
            }
        }
        if missing > 0 {
            notes.push(format!(
                "{} ({:?}): {missing} missing values {}",
                spec.key,
                spec.column.column,
                if held {
                    "held at the value before"
                } else {
                    "left out of the fit"
                }
            ));
        }
        Ok(())
    };
    let command = |spec: &ColumnSpec, notes: &mut Vec<String>| -> Result<Vec<f64>> {
        let mut v = column_of(spec);
        check_runs(spec, &v, true, notes)?;
        for i in 0..v.len() {
            if !v[i].is_finite() {
                v[i] = v[i - 1];
            } else if v[i].abs() > 1.0 + 1e-9 {
                return Err(log_error(
                    path,
                    format!(
                        "{}, column {:?} ({}): command {} (unit {:?}) is outside [-1, 1]; give the column's unit \
                         (\"%\" for percent) or its scale",
                        raw.row_name(first + i),
                        spec.column.column,
                        spec.key,
                        v[i],
                        spec.column.unit.as_deref().unwrap_or("1")
                    ),
                ));
            }
        }
        Ok(v)
    };
    let signal = |name: String, spec: ColumnSpec, notes: &mut Vec<String>| -> Result<SignalLog> {
        let values = column_of(&spec);
        check_runs(&spec, &values, false, notes)?;
        Ok(SignalLog { name, spec, values })
    };
    let mut joints = Vec::new();
    for (name, jc) in &map.file.joints {
        let k = |f: &str| format!("joints.{name}.{f}");
        let spec_of = |f: &str, c: &super::map::Column, q| map.spec(&k(f), c, q);
        let commands = match (&jc.u_a, &jc.u_b, &jc.command) {
            (Some(a), Some(b), _) => Some((
                command(&spec_of("u_a", a, Quantity::Command)?, &mut notes)?,
                command(&spec_of("u_b", b, Quantity::Command)?, &mut notes)?,
            )),
            (_, _, Some(c)) => {
                let u = command(&spec_of("command", c, Quantity::Command)?, &mut notes)?;
                let neg = u.iter().map(|x| -x).collect();
                Some((u, neg))
            }
            _ => None,
        };
        let position = match (&jc.stroke, &jc.angle) {
            (Some(c), _) => Some(signal(
                format!("{name}.stroke"),
                spec_of("stroke", c, Quantity::Length)?,
                &mut notes,
            )?),
            (_, Some(c)) => Some(signal(
                format!("{name}.angle"),
                spec_of("angle", c, Quantity::Angle)?,
                &mut notes,
            )?),
            _ => None,
        };
        let p_a = jc
            .p_a
            .as_ref()
            .map(|c| {
                signal(
                    format!("{name}.p_a"),
                    spec_of("p_a", c, Quantity::Pressure)?,
                    &mut notes,
                )
            })
            .transpose()?;
        let p_b = jc
            .p_b
            .as_ref()
            .map(|c| {
                signal(
                    format!("{name}.p_b"),
                    spec_of("p_b", c, Quantity::Pressure)?,
                    &mut notes,
                )
            })
            .transpose()?;
        let reference = match (&jc.reference, &jc.reference_angle) {
            (Some(c), _) => Some(signal(
                format!("{name}.reference"),
                spec_of("reference", c, Quantity::Length)?,
                &mut notes,
            )?),
            (_, Some(c)) => Some(signal(
                format!("{name}.reference"),
                spec_of("reference_angle", c, Quantity::Angle)?,
                &mut notes,
            )?),
            _ => None,
        };
        if let Some(r) = &reference {
            if r.values.iter().any(|v| !v.is_finite()) {
                return Err(log_error(
                    path,
                    format!(
                        "column {:?} ({}): the reference may not have missing values",
                        r.spec.column.column, r.spec.key
                    ),
                ));
            }
        }
        joints.push(JointLog {
            name: name.clone(),
            commands,
            position,
            p_a,
            p_b,
            reference,
        });
    }
    let supply_pressure = map
        .file
        .supply
        .pressure
        .as_ref()
        .map(|c| {
            signal(
                "supply.pressure".into(),
                map.spec("supply.pressure", c, Quantity::Pressure)?,
                &mut notes,
            )
        })
        .transpose()?;
    if first > 0 || last < raw.rows {
        notes.push(format!(
            "rows {} .. {} of {} replayed (log time {} .. {} s)",
            first + 1,
            last,
            raw.rows,
            time[first],
            time[last - 1]
        ));
    }
    Ok(ReplayLog {
        path: path.to_path_buf(),
        t,
        t0_log_s: t0,
        joints,
        supply_pressure,
        notes,
    })
}
