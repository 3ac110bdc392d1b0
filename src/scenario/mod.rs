//! Scenario files: one TOML file describes one experiment.
//!
//! Parsing is strict: unknown keys, wrong types and out-of-range values are
//! rejected with the file, the key path, the value and the allowed range.
//! `--set key.path=value` overrides any key before validation.

mod check;
mod config;

pub use check::Check;
pub use config::*;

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

/// Read, parse, override and validate a scenario file.
pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScenario, ScenarioError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Read {
        file: file.clone(),
        message: e.to_string(),
    })?;
    let scenario = parse(&text, &file, overrides)?;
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

/// Parse scenario text (named `file` in messages), apply overrides, validate.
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
    let scenario: Scenario = if overrides.is_empty() {
        // Straight from the text: messages carry line and column.
        let de = toml::de::Deserializer::parse(text).map_err(syntax)?;
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            match inner.span() {
                Some(span) => {
                    let (line, col) = line_col(text, span.start);
                    let mut err = key_error(path, inner);
                    if let ScenarioError::Key { message, .. } = &mut err {
                        *message = format!("{message} (line {line}, column {col})");
                    }
                    err
                }
                None => key_error(path, inner),
            }
        })?
    } else {
        let mut table: toml::Table = toml::from_str(text).map_err(syntax)?;
        for arg in overrides {
            apply_override(&mut table, arg).map_err(|e| match e {
                ScenarioError::Override { arg, message, .. } => ScenarioError::Override {
                    file: file.to_string(),
                    arg,
                    message,
                },
                other => other,
            })?;
        }
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let path = e.path().to_string();
            key_error(path, e.into_inner())
        })?
    };
    let mut check = Check::new(file);
    scenario.validate(&mut check);
    check.finish()?;
    Ok(scenario)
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
