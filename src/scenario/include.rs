//! `include = ["calibrated.toml", ...]` at the top of a scenario file: the
//! included files (paths relative to the including file) are merged first,
//! in order, and the including file's own keys last, so that they win;
//! tables merge key by key, any other value replaces (as the merge onto
//! the defaults, `tree.rs`). An included file may include others; a cycle
//! is refused. What `imstwin calibrate` writes is such a file.

use super::tree;
use super::ScenarioError;
use std::path::{Path, PathBuf};

/// Includes deeper than this are refused (a cycle is refused by name first).
const MAX_DEPTH: usize = 16;

/// The scenario text of `path` with its includes merged in (the text as it
/// is when the file has no `include`, or does not parse: `parse` then says
/// where).
pub fn resolve(path: &Path, text: &str) -> Result<String, ScenarioError> {
    let Ok(table) = toml::from_str::<toml::Table>(text) else {
        return Ok(text.to_string());
    };
    if !table.contains_key("include") {
        return Ok(text.to_string());
    }
    let mut chain = Vec::new();
    let merged = merged(path, table, &mut chain)?;
    toml::to_string(&merged).map_err(|e| ScenarioError::Syntax {
        file: path.display().to_string(),
        message: format!("the scenario with its includes does not serialize: {e}"),
    })
}

/// Every file `path` includes, directly or through its includes, in the
/// order they are merged (none when it has no `include`; a file that cannot
/// be read or parsed is listed and not followed: loading reports it).
pub fn included_files(path: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    collect(path, &mut out, 0);
    out
}

fn collect(path: &Path, out: &mut Vec<PathBuf>, depth: usize) {
    // Only a regular file is read again (a FIFO's text was read once, by
    // the load; its includes are not listed).
    if depth >= MAX_DEPTH || !std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
        return;
    }
    let Ok(text) = crate::input::read_text(path, crate::input::MAX_TEXT_BYTES) else {
        return;
    };
    let Ok(table) = toml::from_str::<toml::Table>(&text) else {
        return;
    };
    let Some(toml::Value::Array(list)) = table.get("include") else {
        return;
    };
    let base = path.parent().unwrap_or(Path::new("."));
    for name in list.iter().filter_map(|v| v.as_str()) {
        let p = base.join(name);
        if out.contains(&p) {
            continue;
        }
        out.push(p.clone());
        collect(&p, out, depth + 1);
    }
}

fn merged(
    path: &Path,
    mut table: toml::Table,
    chain: &mut Vec<PathBuf>,
) -> Result<toml::Table, ScenarioError> {
    let file = path.display().to_string();
    let key_err = |message: String| ScenarioError::Key {
        file: file.clone(),
        key: "include".into(),
        message,
    };
    let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    if chain.contains(&canonical) {
        return Err(key_err(format!(
            "{} includes itself (through {})",
            path.display(),
            chain
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(" -> ")
        )));
    }
    if chain.len() >= MAX_DEPTH {
        return Err(key_err(format!("includes nested deeper than {MAX_DEPTH}")));
    }
    chain.push(canonical);
    let list = match table.remove("include") {
        None => Vec::new(),
        Some(toml::Value::Array(a)) => a
            .into_iter()
            .enumerate()
            .map(|(i, v)| match v {
                toml::Value::String(s) => Ok(s),
                other => Err(ScenarioError::Key {
                    file: file.clone(),
                    key: format!("include[{i}]"),
                    message: format!(
                        "expected a file name (a string), found a {}",
                        other.type_str()
                    ),
                }),
            })
            .collect::<Result<Vec<_>, _>>()?,
        Some(other) => {
            return Err(key_err(format!(
                "expected an array of file names, found a {}",
                other.type_str()
            )))
        }
    };
    let base = path.parent().unwrap_or(Path::new("."));
    let mut out = toml::Table::new();
    for (i, name) in list.iter().enumerate() {
        let p = base.join(name);
        let text = crate::input::read_text(&p, crate::input::MAX_TEXT_BYTES).map_err(|e| {
            ScenarioError::Key {
                file: file.clone(),
                key: format!("include[{i}]"),
                message: format!("cannot read {}: {e}", p.display()),
            }
        })?;
        let t: toml::Table = toml::from_str(&text).map_err(|e| ScenarioError::Syntax {
            file: p.display().to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let t = merged(&p, t, chain)?;
        tree::merge(&mut out, &t);
    }
    chain.pop();
    tree::merge(&mut out, &table);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::load;
    use std::path::PathBuf;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("imstwin-include-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("frag")).unwrap();
        d
    }

    /// The included fragment's keys apply, the including file's own keys
    /// win over them, `--set` over both; a cycle is refused by name.
    #[test]
    fn an_include_merges_under_the_file_and_a_cycle_is_refused() {
        let d = dir("merge");
        std::fs::write(
            d.join("frag/cal.toml"),
            "[machine.boom.valve]\nrated_flow_lpm = 70.5\n[payload]\nmass_kg = 100.0\n",
        )
        .unwrap();
        let main = d.join("main.toml");
        std::fs::write(
            &main,
            "include = [\"frag/cal.toml\"]\nduration = 1.0\n[payload]\nmass_kg = 200.0\n",
        )
        .unwrap();
        let l = load(&main, &[]).unwrap();
        let boom = l.scenario.machine.actuator("boom").unwrap();
        assert_eq!(boom.valve.rated_flow_lpm, 70.5);
        assert_eq!(l.scenario.payload.mass_kg, 200.0);
        // The rest of the boom's valve is its default (a merge, not a replace).
        let default = crate::scenario::ActuatorConfig::boom();
        assert_eq!(
            boom.valve.spool_frequency_hz,
            default.valve.spool_frequency_hz
        );
        let l = load(&main, &["machine.boom.valve.rated_flow_lpm=60".into()]).unwrap();
        assert_eq!(
            l.scenario
                .machine
                .actuator("boom")
                .unwrap()
                .valve
                .rated_flow_lpm,
            60.0
        );
        // A cycle.
        std::fs::write(d.join("frag/cal.toml"), "include = [\"../main.toml\"]\n").unwrap();
        let e = load(&main, &[]).unwrap_err().to_string();
        assert!(
            e.contains("includes itself") && e.contains("main.toml"),
            "{e}"
        );
        // Not an array of strings.
        std::fs::write(&main, "include = \"frag/cal.toml\"\nduration = 1.0\n").unwrap();
        let e = load(&main, &[]).unwrap_err().to_string();
        assert!(e.contains("key `include`") && e.contains("array"), "{e}");
        // A file that is not there.
        std::fs::write(&main, "include = [\"frag/none.toml\"]\nduration = 1.0\n").unwrap();
        let e = load(&main, &[]).unwrap_err().to_string();
        assert!(e.contains("include[0]") && e.contains("none.toml"), "{e}");
    }
}
