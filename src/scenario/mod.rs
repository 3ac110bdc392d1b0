//! Scenario files: one TOML file describes one experiment.
//!
//! Parsing is strict: unknown keys, wrong types and out-of-range values are
//! rejected with the file, the key path, the value and the allowed range.
//! `--set key.path=value` overrides any key before validation.

mod as_built;
mod check;
mod config;
mod include;
pub use include::included_files;
mod joints;
mod nominal;
pub mod physical;
mod soil;
mod tree;

pub use as_built::{
    unit_draw, BodyDraw, Build, Drawer, FluidDraw, JointDraw, MachineDraw, Tolerances,
};
pub use check::Check;
pub use config::*;
pub use joints::{builtin_joints, JointParams, Joints, MACHINE_KEYS, NOMINAL_KEYS};
pub use nominal::{
    nominal_supply_pa, rated_payload_density_kg_m3, NominalConfig, NominalJoint, NominalShared,
    NOMINAL_BULK_MODULUS_AT_PA,
};
pub use soil::{ClassValues, SoilClass, SoilConfig, TerrainConfig};

use std::path::{Path, PathBuf};

/// A problem with a scenario file or an override. Always the user's input.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read: {message}")]
    Read { file: String, message: String },
    #[error("{file}: {message}")]
    Syntax { file: String, message: String },
    #[error("{file}: key `{key}`: {message}")]
    Key {
        file: String,
        key: String,
        message: String,
    },
    #[error("{file}: key `{key}` = {value}: {allowed}")]
    Range {
        file: String,
        key: String,
        value: String,
        allowed: String,
    },
    #[error("{file}: --set {arg}: {message}")]
    Override {
        file: String,
        arg: String,
        message: String,
    },
    /// SIGINT or SIGTERM while waiting for a FIFO's writer (exit 130).
    #[error("{file}: interrupted by signal while waiting to read it; nothing was run")]
    Interrupted { file: String },
    /// A joint looked up by name that has no table (after
    /// [`Scenario::check_joints`] has passed this cannot happen).
    #[error("key `{key}`: {message}")]
    Joint { key: String, message: String },
}

/// A parsed, validated scenario and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    pub scenario: Scenario,
    /// The scenario file as given.
    pub path: PathBuf,
    /// The file's text (attached to the MCAP log).
    pub text: String,
    /// The overrides applied, as given.
    pub overrides: Vec<String>,
    /// The MJCF path resolved against the scenario file's folder.
    pub mjcf_path: PathBuf,
}

impl LoadedScenario {
    /// File name without folder and extension, e.g. `flat-ground`.
    pub fn stem(&self) -> String {
        self.path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into())
    }
}

/// The text of the file at `path` (bounded, through the input layer).
fn read_own_text(path: &Path) -> Result<String, ScenarioError> {
    let file = path.display().to_string();
    crate::input::read_text(path, crate::input::MAX_TEXT_BYTES).map_err(|e| match e {
        crate::input::InputError::Interrupted { file } => ScenarioError::Interrupted { file },
        crate::input::InputError::Bad { message, .. } => ScenarioError::Read {
            file: file.clone(),
            message,
        },
    })
}

/// The text of the scenario file at `path`, with the files its top-level
/// `include` names merged in (`include.rs`).
pub fn read_text(path: &Path) -> Result<String, ScenarioError> {
    let text = read_own_text(path)?;
    include::resolve(path, &text)
}

/// Read, parse, override and validate a scenario file (its `include`s
/// merged in first; `LoadedScenario::text` is then the merged scenario).
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let file = path.display().to_string();
    // Read once (a FIFO gives its text once), then its includes merged in.
    let own = read_own_text(path)?;
    let text = include::resolve(path, &own)?;
    let included = text != own;
    let scenario = parse(&text, &file, overrides).map_err(|e| match e {
        // Lines and columns of the merged text would point nowhere in the files.
        ScenarioError::Key { file, key, message } if included => ScenarioError::Key {
            file,
            key,
            message: match message.rfind(" (line ") {
                Some(i) => message[..i].to_string(),
                None => message,
            },
        },
        other => other,
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mjcf_path = if scenario.machine.mjcf.is_absolute() {
        scenario.machine.mjcf.clone()
    } else {
        base.join(&scenario.machine.mjcf)
    };
    Ok(LoadedScenario {
        scenario,
        path: path.to_path_buf(),
        text,
        overrides: overrides.to_vec(),
        mjcf_path,
    })
}

/// Parse scenario text (named `file` in messages), apply overrides, merge
/// onto the defaults, resolve the nominal model, validate.
///
/// Every table of the file (and every `--set`) merges onto the defaults of
/// what it overrides: `[machine.arm.valve]` onto the arm's valve, not onto
/// some type-wide default. Steps: (1) syntax, then the overrides; (2)
/// keys that are refused outright (`machine.<joint>.cylinder.stroke_m`,
/// `sensors.seed`, scalars where a joint table belongs, incomplete tables
/// of joints without defaults); (3) the deep merge onto the serialized
/// defaults and the typed pass that builds the scenario (an error there is
/// located in the text, line and column, when the file as written fails
/// at the same key); (4)
/// `[controller.nominal]` merged onto the frozen plant values; (5) every
/// key of the file must be in the result (nothing silently ignored); (6)
/// range checks.
pub fn parse(text: &str, file: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    let syntax = |e: toml::de::Error| ScenarioError::Syntax {
        file: file.to_string(),
        message: e.to_string().trim_end().to_string(),
    };
    let key_error = |path: String, e: toml::de::Error| {
        let msg = e.message().to_string();
        ScenarioError::Key {
            file: file.to_string(),
            key: if path == "." {
                "(top level)".into()
            } else {
                path
            },
            message: msg.trim_end().to_string(),
        }
    };
    let mut user: toml::Table = toml::from_str(text).map_err(syntax)?;
    for arg in overrides {
        apply_override(&mut user, arg).map_err(|e| match e {
            ScenarioError::Override { arg, message, .. } => ScenarioError::Override {
                file: file.to_string(),
                arg,
                message,
            },
            other => other,
        })?;
    }
    // A typed pass over a tree; the error keeps its key path.
    let typed = |tree: toml::Table| -> Result<Scenario, (String, ScenarioError)> {
        serde_path_to_error::deserialize(toml::Value::Table(tree)).map_err(|e| {
            let path = e.path().to_string();
            (path.clone(), key_error(path, e.into_inner()))
        })
    };
    // The same error, located in the text (line and column), when the
    // file as written fails at the same key (no overrides only: they are
    // not in the text).
    let located = |path: &str, merged: ScenarioError| -> ScenarioError {
        if !overrides.is_empty() {
            return merged;
        }
        let Ok(de) = toml::de::Deserializer::parse(text) else {
            return merged;
        };
        match serde_path_to_error::deserialize::<_, Scenario>(de) {
            Err(e) if e.path().to_string() == path => {
                let inner = e.into_inner();
                match inner.span() {
                    Some(span) => {
                        let (line, col) = line_col(text, span.start);
                        let mut err = key_error(path.to_string(), inner);
                        if let ScenarioError::Key { message, .. } = &mut err {
                            *message = format!("{message} (line {line}, column {col})");
                        }
                        err
                    }
                    None => merged,
                }
            }
            _ => merged,
        }
    };
    // (2)
    refuse(&user, file)?;
    // (3) Merge onto the defaults (without the nominal, which depends on
    // the merged plant).
    let mut nominal_user = tree::table_mut(&mut user, &["controller"])
        .and_then(|c| c.remove("nominal"))
        .map(|v| match v {
            toml::Value::Table(t) => Ok(t),
            other => Err(ScenarioError::Key {
                file: file.to_string(),
                key: "controller.nominal".into(),
                message: format!("expected a table, found a {}", other.type_str()),
            }),
        })
        .transpose()?;
    let mut merged = defaults_tree();
    not_a_table(tree::shape_conflict(&merged, &user), "", file)?;
    tree::merge(&mut merged, &user);
    let mut scenario = typed(merged).map_err(|(path, e)| located(&path, e))?;
    // (4) The nominal: the plant as it is now, then the file's table on it.
    scenario.freeze_nominal();
    if let Some(nu) = nominal_user.take() {
        for (name, v) in &nu {
            if v.is_table() && !scenario.controller.nominal.joints.contains_key(name) {
                return Err(ScenarioError::Key {
                    file: file.to_string(),
                    key: format!("controller.nominal.{name}"),
                    message: format!("there is no [machine.{name}] to take the nominal model from"),
                });
            }
        }
        let mut base = to_table(&scenario.controller.nominal, file)?;
        not_a_table(
            tree::shape_conflict(&base, &nu),
            "controller.nominal.",
            file,
        )?;
        tree::merge(&mut base, &nu);
        scenario.controller.nominal = serde_path_to_error::deserialize(toml::Value::Table(base))
            .map_err(|e| {
                let path = e.path().to_string();
                key_error(format!("controller.nominal.{path}"), e.into_inner())
            })?;
        // Restore it for the check below.
        if let Some(c) = tree::table_mut(&mut user, &["controller"]) {
            c.insert("nominal".into(), toml::Value::Table(nu));
        }
    }
    // (5) Nothing the file says may be dropped on the way, and every
    // table of the result was written as a table.
    let out = to_table(&scenario, file)?;
    not_a_table(tree::shape_conflict(&out, &user), "", file)?;
    for (path, _) in tree::leaves(&user) {
        if tree::get(&out, &path).is_none() {
            let key = tree::dotted(&path);
            let message = if path[0] == "trajectory" {
                let kind = tree::get(&out, &["trajectory".into(), "kind".into()])
                    .map(|v| v.to_string())
                    .unwrap_or_default();
                format!("not a key of trajectory kind = {kind}; it would be ignored")
            } else {
                "nothing reads this key; it would be ignored".into()
            };
            return Err(ScenarioError::Key {
                file: file.to_string(),
                key,
                message,
            });
        }
    }
    // (6)
    let mut check = Check::new(file);
    check.set_user_keys(
        tree::leaves(&user)
            .into_iter()
            .map(|(p, _)| tree::dotted(&p))
            .collect(),
    );
    scenario.validate(&mut check);
    check.finish()?;
    Ok(scenario)
}

/// A table written as something else (an array, a number) is refused:
/// read by position it would set the table's first keys silently.
fn not_a_table(
    conflict: Option<(Vec<String>, &'static str)>,
    prefix: &str,
    file: &str,
) -> Result<(), ScenarioError> {
    match conflict {
        None => Ok(()),
        Some((path, found)) => {
            let key = format!("{prefix}{}", crate::numbers::dotted(&path));
            Err(ScenarioError::Key {
                file: file.to_string(),
                message: format!(
                    "is a table, written as {} {found}: write its keys, [{key}] with `name = value` \
                     lines or `{{ name = value, ... }}` (a table is never read by position)",
                    if found.starts_with(['a', 'i']) { "an" } else { "a" }
                ),
                key,
            })
        }
    }
}

/// The scenario as a TOML table, in the layout of the file (what `parse`
/// reads back to the same scenario).
pub fn to_table<T: serde::Serialize>(value: &T, file: &str) -> Result<toml::Table, ScenarioError> {
    match toml::Value::try_from(value) {
        Ok(toml::Value::Table(t)) => Ok(t),
        Ok(other) => Err(ScenarioError::Syntax {
            file: file.to_string(),
            message: format!("serializes to a {}, not a table", other.type_str()),
        }),
        Err(e) => Err(ScenarioError::Syntax {
            file: file.to_string(),
            message: format!("cannot serialize: {e}"),
        }),
    }
}

/// The defaults every file merges onto: [`Scenario::minimal`] serialized,
/// without `duration` (which a file must give) and without the nominal
/// model (which follows the merged plant).
fn defaults_tree() -> toml::Table {
    let mut s = Scenario::minimal();
    s.controller.nominal = NominalConfig::default();
    let mut t = to_table(&s, "(defaults)").expect("the default scenario serializes to TOML");
    t.remove("duration");
    if let Some(c) = tree::table_mut(&mut t, &["controller"]) {
        c.remove("nominal");
    }
    t
}

/// Keys refused before the merge.
fn refuse(user: &toml::Table, file: &str) -> Result<(), ScenarioError> {
    let err = |key: String, message: String| ScenarioError::Key {
        file: file.to_string(),
        key,
        message,
    };
    if tree::table(user, &["sensors"]).is_some_and(|t| t.contains_key("seed")) {
        return Err(err(
            "sensors.seed".into(),
            "the sensors' noise streams are seeded from the top-level `seed`; remove this key"
                .into(),
        ));
    }
    // The sweep's machine is the as-built draw of each run's seed.
    if let Some(sw) = tree::table(user, &["sweep"]) {
        for (key, tol) in [
            ("bulk_modulus_rel", "oil_bulk_modulus_rel"),
            ("friction_rel", "coulomb_rel and viscous_rel"),
            ("valve_gain_rel", "valve_flow_rel"),
        ] {
            if sw.contains_key(key) {
                return Err(err(
                    format!("sweep.{key}"),
                    format!(
                        "each sweep run draws an as-built machine from its seed within \
                         [machine.tolerances] ({tol}; docs/as-built.md); remove this key"
                    ),
                ));
            }
        }
    }
    // Facts of the valve are the nominal model's, not the C1 table's.
    if let Some(c1) = tree::table(user, &["controller", "c1"]) {
        for (name, jt) in c1 {
            let Some(valve) = jt.as_table().and_then(|j| tree::table(j, &["valve"])) else {
                continue;
            };
            for (key, from) in FACT_KEYS_OF_THE_VALVE_LAYER {
                if valve.contains_key(*key) {
                    return Err(err(
                        format!("controller.c1.{name}.valve.{key}"),
                        format!(
                            "a fact of the valve, not a gain: it follows from \
                             [controller.nominal.{name}] {from} (default: the machine's valve); \
                             remove this key"
                        ),
                    ));
                }
            }
        }
    }
    // Joint tables: shared keys aside, every entry is a joint and must be
    // a table; a joint without defaults must be complete.
    let maps: [(&[&str], &[&str], Option<toml::Table>); 5] = [
        (
            &["machine"],
            &MACHINE_KEYS,
            type_leaves(&ActuatorConfig::boom()),
        ),
        (
            &["controller", "c1"],
            &[],
            type_leaves(&crate::control::C1Params::default()),
        ),
        (
            &["controller", "pid"],
            &[],
            type_leaves(&crate::control::PidParams::default()),
        ),
        (
            &["controller", "open_loop"],
            &[],
            type_leaves(&crate::control::OpenLoopParams::default()),
        ),
        (&["controller", "nominal"], &NOMINAL_KEYS, None),
    ];
    for (at, shared, complete) in maps {
        let Some(t) = tree::table(user, at) else {
            continue;
        };
        let prefix = at.join(".");
        for (name, v) in t {
            if shared.contains(&name.as_str()) {
                continue;
            }
            let key = format!("{prefix}.{name}");
            let Some(jt) = v.as_table() else {
                let also = if shared.is_empty() {
                    String::new()
                } else {
                    format!("not one of {} and ", shared.join(", "))
                };
                return Err(err(
                    key,
                    format!(
                        "{also}not a joint table (found a {}; joint tables look like [{prefix}.{name}])",
                        v.type_str()
                    ),
                ));
            };
            if at == ["machine"] {
                if let Some(s) = tree::table(jt, &["cylinder"]).and_then(|c| c.get("stroke_m")) {
                    return Err(err(
                        format!("{key}.cylinder.stroke_m"),
                        format!(
                            "= {s}: the stroke comes from the MJCF tendon range ({name}_cyl); remove this key"
                        ),
                    ));
                }
            }
            if builtin_joints().any(|j| j == name) {
                continue;
            }
            if let Some(full) = &complete {
                for (path, _) in tree::leaves(full) {
                    if tree::get(jt, &path).is_none() {
                        return Err(err(
                            format!("{key}.{}", tree::dotted(&path)),
                            format!(
                                "missing: joint `{name}` has no built-in defaults (joints with defaults: {}), \
                                 so [{key}] must give every key",
                                builtin_joints().collect::<Vec<_>>().join(", ")
                            ),
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}

/// The valve layer's facts and the `[controller.nominal.<joint>]` keys
/// they follow from.
const FACT_KEYS_OF_THE_VALVE_LAYER: &[(&str, &str)] = &[
    (
        "command_deadband",
        "overlap_fraction and overlap_compensation, (lap - jump)/(1 - jump)",
    ),
    ("transition_pressure_pa", "transition_pressure_pa"),
    ("deadband_ramp", "compensation_ramp"),
];

/// Every key of a type's table (from a value of it).
fn type_leaves<T: serde::Serialize>(v: &T) -> Option<toml::Table> {
    to_table(v, "(defaults)").ok()
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|i| offset - i).unwrap_or(offset + 1);
    (line, col)
}

/// Apply `key.path=value`: the value is read as a TOML value (number, bool,
/// string in quotes, array, inline table) or, failing that, a bare string.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ScenarioError> {
    let bad = |message: String| ScenarioError::Override {
        file: String::new(),
        arg: arg.to_string(),
        message,
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| bad("expected key.path=value".into()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(bad("the key path is empty or has an empty part".into()));
    }
    let raw = raw.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("key v was just parsed"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    let mut node = table;
    for part in &parts[..parts.len() - 1] {
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = match entry {
            toml::Value::Table(t) => t,
            other => {
                return Err(bad(format!(
                    "`{part}` is a {} in the file, not a table",
                    other.type_str()
                )))
            }
        };
    }
    node.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}
