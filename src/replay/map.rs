//! `MAP.toml`: which column of a log is what, in which unit, and which twin
//! replays it. See `docs/calibration.md` for the layout with an example.
//!
//! ```toml
//! [log]
//! time = { column = "t", unit = "s" }
//! max_gap_s = 0.1                       # longer gaps (or NaN runs) are errors
//!
//! [twin]
//! scenario = "my-rig.toml"              # relative to this file
//! set = ["seed=3"]                      # overrides, as `run --set`
//! controller = "open-loop"              # or a controller name: closed loop on the logged reference
//! pose = "log"                          # or "scenario"
//! pressures = "log"                     # or "holding"
//! initial_average_s = 0.5               # the initial state averaged over the log's first 0.5 s
//!
//! [joints.boom]
//! u_a = { column = "boom_ua" }          # unit "1" (default) or "%"
//! u_b = { column = "boom_ub" }
//! stroke = { column = "boom_x", unit = "mm", latency_s = 0.01, noise = 0.29 }
//! p_a = { column = "boom_pa", unit = "bar" }
//! p_b = { column = "boom_pb", unit = "bar" }
//!
//! [supply]
//! pressure = { column = "ps", unit = "MPa" }
//! ```
//!
//! In an MCAP a column is `TOPIC:FIELD` (`/control/boom:u_a`,
//! `/joint_states:position.boom`: an array element by its index or by the
//! message's `name` array) and the time column `TOPIC:log_time` or a field
//! holding seconds.

use super::units::{self, Quantity, Unit};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One column of the log and how to read it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Column {
    /// The column's name (CSV header, Parquet column, `TOPIC:FIELD` in an MCAP).
    pub column: String,
    /// Its unit (see `units.rs`); commands default to "1".
    #[serde(default)]
    pub unit: Option<String>,
    /// `value = raw * scale + offset`, in `unit`.
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
    /// The value logged at t was sampled at `t - latency_s` [s].
    #[serde(default)]
    pub latency_s: f64,
    /// Standard deviation of the sensor's noise, in `unit` (default:
    /// estimated from the log's second differences).
    #[serde(default)]
    pub noise: Option<f64>,
}

fn one() -> f64 {
    1.0
}

/// A column resolved against its quantity.
#[derive(Debug, Clone)]
pub struct ColumnSpec {
    /// Where in the map it was named, e.g. `joints.boom.stroke`.
    pub key: String,
    pub column: Column,
    pub quantity: Quantity,
    pub unit: Unit,
}

impl ColumnSpec {
    /// The SI value of a raw cell.
    pub fn si(&self, raw: f64) -> f64 {
        self.unit
            .to_si(raw * self.column.scale + self.column.offset)
    }
    /// The noise in SI, if the map gives it.
    pub fn noise_si(&self) -> Option<f64> {
        self.column.noise.map(|n| n * self.unit.factor)
    }
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSection {
    /// `csv`, `parquet` or `mcap` (default: from the file's extension).
    #[serde(default)]
    pub format: Option<String>,
    /// CSV field separator, one character (default `,`).
    #[serde(default)]
    pub delimiter: Option<String>,
    pub time: Column,
    /// Longest gap between rows, or run of missing values in a column,
    /// that is bridged [s] (commands held, the rows left out of the fit).
    #[serde(default = "default_max_gap")]
    pub max_gap_s: f64,
    /// Replay only the rows in [start_s, end_s] of the log's time.
    #[serde(default)]
    pub start_s: Option<f64>,
    #[serde(default)]
    pub end_s: Option<f64>,
}

fn default_max_gap() -> f64 {
    0.1
}

/// How the twin's initial pose is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialPose {
    /// From the log's first strokes or angles (averaged over
    /// `initial_average_s`); the scenario's path is not used.
    #[default]
    Log,
    /// The scenario's own start and reference.
    Scenario,
}

/// How the twin's initial chamber pressures are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialPressures {
    /// The log's first pressures (averaged over `initial_average_s`).
    #[default]
    Log,
    /// The pressures that hold the initial pose at rest (the twin's own
    /// start: the low chamber at tank + 0.3 MPa).
    Holding,
}

/// `[twin]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwinSection {
    /// The scenario describing the machine (relative to the map file).
    pub scenario: PathBuf,
    /// Overrides of it, as `run --set`.
    #[serde(default)]
    pub set: Vec<String>,
    /// `open-loop`: the logged valve commands drive the twin; a controller
    /// name: it runs closed loop on the logged reference.
    #[serde(default = "default_controller")]
    pub controller: String,
    #[serde(default)]
    pub pose: InitialPose,
    #[serde(default)]
    pub pressures: InitialPressures,
    /// Average the initial state over the log's first seconds (a machine
    /// at rest), 0 = the first row.
    #[serde(default)]
    pub initial_average_s: f64,
}

fn default_controller() -> String {
    "open-loop".into()
}

/// `[joints.<name>]`: a joint's columns, by the MJCF joint name.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointColumns {
    /// Valve command of port A / B, in [-1, 1] (`u > 0` meters in).
    #[serde(default)]
    pub u_a: Option<Column>,
    #[serde(default)]
    pub u_b: Option<Column>,
    /// One command for a coupled valve: `u_a = command`, `u_b = -command`.
    #[serde(default)]
    pub command: Option<Column>,
    /// Measured piston stroke (from retracted) or joint angle.
    #[serde(default)]
    pub stroke: Option<Column>,
    #[serde(default)]
    pub angle: Option<Column>,
    /// Measured chamber pressures (A cap side, B rod side).
    #[serde(default)]
    pub p_a: Option<Column>,
    #[serde(default)]
    pub p_b: Option<Column>,
    /// The logged reference (closed loop): a stroke or a joint angle.
    #[serde(default)]
    pub reference: Option<Column>,
    #[serde(default)]
    pub reference_angle: Option<Column>,
}

/// `[supply]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupplyColumns {
    /// Measured supply (pump) pressure: compared with the twin's.
    #[serde(default)]
    pub pressure: Option<Column>,
}

/// The whole map file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapFile {
    pub log: LogSection,
    pub twin: TwinSection,
    #[serde(default)]
    pub joints: BTreeMap<String, JointColumns>,
    #[serde(default)]
    pub supply: SupplyColumns,
}

/// A map file read and checked.
#[derive(Debug, Clone)]
pub struct Map {
    pub path: PathBuf,
    pub file: MapFile,
    pub time: ColumnSpec,
    /// The scenario path resolved against the map's folder.
    pub scenario_path: PathBuf,
}

/// Bad map: exit 2 naming the map file and the key.
fn bad(path: &Path, key: &str, message: impl std::fmt::Display) -> crate::error::Error {
    crate::error::Error::Inconsistent {
        file: path.display().to_string(),
        message: format!("key `{key}`: {message}"),
    }
}

impl Map {
    /// Read and check `path`.
    pub fn load(path: &Path) -> crate::error::Result<Map> {
        let text =
            std::fs::read_to_string(path).map_err(|e| crate::error::Error::Inconsistent {
                file: path.display().to_string(),
                message: format!("cannot read the map: {e}"),
            })?;
        let de = toml::de::Deserializer::parse(&text).map_err(|e| {
            crate::error::Error::Inconsistent {
                file: path.display().to_string(),
                message: e.to_string().trim_end().to_string(),
            }
        })?;
        let file: MapFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            bad(path, &key, e.into_inner().message().trim_end())
        })?;
        Map::from_file(path, file)
    }

    /// Check a parsed map (`path` names it in errors).
    pub fn from_file(path: &Path, file: MapFile) -> crate::error::Result<Map> {
        let time = spec(path, "log.time", &file.log.time, Quantity::Time)?;
        let l = &file.log;
        if !(l.max_gap_s > 0.0 && l.max_gap_s.is_finite()) {
            return Err(bad(
                path,
                "log.max_gap_s",
                format!("= {}: allowed > 0 s", l.max_gap_s),
            ));
        }
        if let Some(d) = &l.delimiter {
            if d.chars().count() != 1 || !d.is_ascii() {
                return Err(bad(
                    path,
                    "log.delimiter",
                    format!("= {d:?}: one ASCII character"),
                ));
            }
        }
        if let Some(f) = &l.format {
            if !["csv", "parquet", "mcap"].contains(&f.as_str()) {
                return Err(bad(
                    path,
                    "log.format",
                    format!("= {f:?}: allowed csv, parquet, mcap"),
                ));
            }
        }
        if let (Some(a), Some(b)) = (l.start_s, l.end_s) {
            if b <= a {
                return Err(bad(
                    path,
                    "log.end_s",
                    format!("= {b}: must be > log.start_s = {a}"),
                ));
            }
        }
        let t = &file.twin;
        if !(0.0..=60.0).contains(&t.initial_average_s) {
            return Err(bad(
                path,
                "twin.initial_average_s",
                format!("= {}: allowed [0, 60] s", t.initial_average_s),
            ));
        }
        let kinds = crate::registry::CONTROLLERS;
        if !kinds.contains(&t.controller.as_str()) {
            return Err(bad(
                path,
                "twin.controller",
                format!("= {:?}: allowed {}", t.controller, kinds.join(", ")),
            ));
        }
        if file.joints.is_empty() {
            return Err(bad(
                path,
                "joints",
                "no [joints.<name>] table: name at least one joint's columns",
            ));
        }
        let closed = t.controller != "open-loop";
        for (name, j) in &file.joints {
            let k = |f: &str| format!("joints.{name}.{f}");
            for (f, c, q) in j.columns() {
                spec(path, &k(f), c, q)?;
            }
            match (&j.u_a, &j.u_b, &j.command) {
                (Some(_), Some(_), None) | (None, None, Some(_)) => {}
                (_, _, Some(_)) => {
                    return Err(bad(path, &k("command"), "give either u_a and u_b or command, not both"))
                }
                _ if closed => {}
                _ => {
                    return Err(bad(
                        path,
                        &k("u_a"),
                        "an open-loop replay needs both valve commands (u_a and u_b) or one coupled `command`",
                    ))
                }
            }
            if j.stroke.is_some() && j.angle.is_some() {
                return Err(bad(
                    path,
                    &k("angle"),
                    "give the stroke or the angle, not both",
                ));
            }
            if j.reference.is_some() && j.reference_angle.is_some() {
                return Err(bad(
                    path,
                    &k("reference_angle"),
                    "give reference or reference_angle, not both",
                ));
            }
            if closed && j.reference.is_none() && j.reference_angle.is_none() {
                return Err(bad(
                    path,
                    &k("reference"),
                    format!("a closed-loop replay (twin.controller = {:?}) needs the logged reference of every joint", t.controller),
                ));
            }
            if t.pose == InitialPose::Log && j.stroke.is_none() && j.angle.is_none() {
                return Err(bad(
                    path,
                    &k("stroke"),
                    "twin.pose = \"log\" starts the twin at the logged pose: give the stroke or the angle (or twin.pose = \"scenario\")",
                ));
            }
            if t.pressures == InitialPressures::Log && (j.p_a.is_none() || j.p_b.is_none()) {
                return Err(bad(
                    path,
                    &k(if j.p_a.is_none() { "p_a" } else { "p_b" }),
                    "twin.pressures = \"log\" starts the twin at the logged pressures: give p_a and p_b (or twin.pressures = \"holding\")",
                ));
            }
        }
        if let Some(c) = &file.supply.pressure {
            spec(path, "supply.pressure", c, Quantity::Pressure)?;
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let scenario_path = if t.scenario.is_absolute() {
            t.scenario.clone()
        } else {
            base.join(&t.scenario)
        };
        Ok(Map {
            path: path.to_path_buf(),
            time,
            scenario_path,
            file,
        })
    }

    /// The resolved spec of a column the map names (`key` as in messages).
    pub fn spec(&self, key: &str, c: &Column, q: Quantity) -> crate::error::Result<ColumnSpec> {
        spec(&self.path, key, c, q)
    }

    /// Every column name the map reads.
    pub fn column_names(&self) -> Vec<String> {
        let mut v = vec![self.file.log.time.column.clone()];
        for j in self.file.joints.values() {
            for (_, c, _) in j.columns() {
                v.push(c.column.clone());
            }
        }
        if let Some(c) = &self.file.supply.pressure {
            v.push(c.column.clone());
        }
        v.sort();
        v.dedup();
        v
    }
}

impl JointColumns {
    /// Every column given, with its field name and quantity.
    pub fn columns(&self) -> Vec<(&'static str, &Column, Quantity)> {
        let all = [
            ("u_a", &self.u_a, Quantity::Command),
            ("u_b", &self.u_b, Quantity::Command),
            ("command", &self.command, Quantity::Command),
            ("stroke", &self.stroke, Quantity::Length),
            ("angle", &self.angle, Quantity::Angle),
            ("p_a", &self.p_a, Quantity::Pressure),
            ("p_b", &self.p_b, Quantity::Pressure),
            ("reference", &self.reference, Quantity::Length),
            ("reference_angle", &self.reference_angle, Quantity::Angle),
        ];
        all.into_iter()
            .filter_map(|(f, c, q)| c.as_ref().map(|c| (f, c, q)))
            .collect()
    }
}

fn spec(path: &Path, key: &str, c: &Column, q: Quantity) -> crate::error::Result<ColumnSpec> {
    if c.column.trim().is_empty() {
        return Err(bad(path, &format!("{key}.column"), "empty column name"));
    }
    let unit_text = match (&c.unit, q) {
        (Some(u), _) => u.clone(),
        (None, Quantity::Command) => "1".into(),
        (None, _) => {
            return Err(bad(
                path,
                &format!("{key}.unit"),
                format!("missing: give the column's unit ({})", q.allowed()),
            ))
        }
    };
    let unit = units::parse(q, &unit_text).map_err(|m| bad(path, &format!("{key}.unit"), m))?;
    for (f, v, ok, allowed) in [
        (
            "scale",
            c.scale,
            c.scale.is_finite() && c.scale != 0.0,
            "finite, not 0",
        ),
        ("offset", c.offset, c.offset.is_finite(), "finite"),
        (
            "latency_s",
            c.latency_s,
            (0.0..=1.0).contains(&c.latency_s),
            "[0, 1] s",
        ),
    ] {
        if !ok {
            return Err(bad(
                path,
                &format!("{key}.{f}"),
                format!("= {v}: allowed {allowed}"),
            ));
        }
    }
    if let Some(n) = c.noise {
        if !(n > 0.0 && n.is_finite()) {
            return Err(bad(
                path,
                &format!("{key}.noise"),
                format!("= {n}: allowed > 0 (in {unit_text})"),
            ));
        }
    }
    Ok(ColumnSpec {
        key: key.to_string(),
        column: c.clone(),
        quantity: q,
        unit,
    })
}
