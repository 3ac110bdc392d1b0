//! Loading a run's inputs: the scenario (with `--controller`), the MJCF
//! (full and lean), the checks of the model against the scenario, and the
//! cylinder glyphs of the pictures.

use crate::error::{Error, Result};
use crate::mujoco::{MjError, Model, ObjKind};
use crate::registry::CONTROLLERS;
use crate::scenario::{self, LoadedScenario};
use std::path::{Path, PathBuf};

/// Checks of the model against the scenario that the twin itself does not
/// make: the MJCF's actuated joints follow the cylinder name contract and
/// each cylinder tendon has a range (the stroke), and the snapshot camera
/// exists when snapshots are asked for.
pub fn check_model(model: &Model, loaded: &LoadedScenario) -> Result<()> {
    let file = loaded.mjcf_path.display().to_string();
    for ids in crate::sim::discover_joints(model, &file)? {
        let name = model.name(ObjKind::Tendon, ids.tendon);
        if model.tendon_limited()[ids.tendon] == 0 {
            return Err(Error::Inconsistent {
                file,
                message: format!(
                    "tendon '{name}' is unlimited: the twin takes the cylinder's stroke from the tendon's range; give it limited=\"true\" range=\"RETRACTED EXTENDED\" (m)"
                ),
            });
        }
    }
    let sc = &loaded.scenario;
    if !sc.snapshots.times.is_empty() && model.id(ObjKind::Camera, &sc.snapshots.camera).is_err() {
        return Err(Error::Inconsistent {
            file: loaded.path.display().to_string(),
            message: format!(
                "key `snapshots.camera` = \"{}\": the model {} has no camera of that name (it has: {})",
                sc.snapshots.camera,
                file,
                camera_names(model)
            ),
        });
    }
    Ok(())
}

pub(crate) fn camera_names(model: &Model) -> String {
    // mj_id2name gives NULL (here "") past the last camera.
    let names: Vec<String> = (0..256)
        .map(|i| model.name(ObjKind::Camera, i))
        .filter(|n| !n.is_empty())
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

pub fn load_model(path: &Path) -> Result<Model> {
    Model::from_xml(path).map_err(|source| Error::Model {
        file: match included_file(path, &source) {
            Some(inc) => format!(
                "{} (in its included file {})",
                path.display(),
                inc.display()
            ),
            None => path.display().to_string(),
        },
        source,
    })
}

// lean model: the physics model without visual-only geoms (same bodies,
// masses and ids; bitwise-identical steps without contact, tests/lean_model.rs).
// MCAP runs step it too (the URDF's geoms from the full model, `run::Machine`).
pub fn load_physics_model(path: &Path) -> Result<Model> {
    Model::load_physics(path).map_err(|source| Error::Model {
        file: path.display().to_string(),
        source,
    })
}

/// MuJoCo reports an error inside an `<include>`d file as "Include error:
/// ... Element 'include', line N" of the including file, without the
/// included file's name: find it on that line.
fn included_file(path: &Path, e: &MjError) -> Option<PathBuf> {
    let MjError::Load { message, .. } = e else {
        return None;
    };
    if !message.contains("Include error") {
        return None;
    }
    let line: usize = message
        .split("Element 'include', line ")
        .nth(1)?
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()?;
    let text = crate::input::read_text(path, crate::input::MAX_TEXT_BYTES).ok()?;
    let l = text.lines().nth(line.checked_sub(1)?)?;
    let file = l.split("file=\"").nth(1)?.split('"').next()?;
    Some(path.parent().unwrap_or(Path::new(".")).join(file))
}

/// Load a scenario, apply `--controller` (checked) and return it.
pub fn load_scenario(
    path: &Path,
    set: &[String],
    controller: Option<&str>,
) -> Result<LoadedScenario> {
    let loaded = scenario::load(path, set)?;
    with_controller(loaded, controller)
}

/// A scenario given as TOML text (not read from a file), named `path` in
/// messages; a relative `machine.mjcf` resolves against `base`. Then as
/// [`load_scenario`].
pub fn load_scenario_text(
    text: &str,
    path: &Path,
    base: &Path,
    set: &[String],
    controller: Option<&str>,
) -> Result<LoadedScenario> {
    let sc = scenario::parse(text, &path.display().to_string(), set)?;
    let mjcf_path = if sc.machine.mjcf.is_absolute() {
        sc.machine.mjcf.clone()
    } else {
        base.join(&sc.machine.mjcf)
    };
    let loaded = LoadedScenario {
        scenario: sc,
        path: path.to_path_buf(),
        text: text.to_string(),
        overrides: set.to_vec(),
        mjcf_path,
    };
    with_controller(loaded, controller)
}

/// The scenario's controller kind checked, or replaced by `--controller`
/// (checked).
fn with_controller(mut loaded: LoadedScenario, controller: Option<&str>) -> Result<LoadedScenario> {
    crate::registry::check_kind(&loaded)?;
    if let Some(c) = controller {
        if !CONTROLLERS.contains(&c) {
            return Err(Error::Usage(format!(
                "--controller {c}: allowed: {}",
                CONTROLLERS.join(", ")
            )));
        }
        loaded.scenario.controller.kind = c.to_string();
    }
    Ok(loaded)
}
