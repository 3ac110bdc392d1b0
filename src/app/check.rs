//! `imstwin check`: parse and validate a scenario against its model, run nothing.

use super::{check_model, load_model, load_scenario, model_error};
use crate::error::Result;
use crate::mujoco::Model;
use crate::output;
use crate::scenario::LoadedScenario;
use crate::sim::Twin;
use std::path::Path;

pub fn check(scenario: &Path, set: &[String]) -> Result<()> {
    let loaded = load_scenario(scenario, set, None)?;
    // Every file the run would read is there and readable as a file.
    crate::output::Inputs::of_run(&loaded)?;
    let model = load_model(&loaded.mjcf_path)?;
    check_model(&model, &loaded)?;
    let file = loaded.path.display().to_string();
    let own = loaded.scenario.controller.kind.clone();
    let refused = check_controllers(&model, &loaded)?;
    let mut text = format!(
        "{}: ok ({} s, controller {})\n",
        file, loaded.scenario.duration, own
    );
    for r in &refused {
        text += &format!("  note: {r}\n");
    }
    output::print(&text)
}

/// Build every controller kind on `loaded`'s machine (none may panic): the
/// scenario's own must build (its error is returned); another may refuse
/// the machine (c1-output's observer where its Routh condition fails, say),
/// and is listed with its reason: `compare` with it would stop there.
pub fn check_controllers(model: &Model, loaded: &LoadedScenario) -> Result<Vec<String>> {
    let file = loaded.path.display().to_string();
    let own = &loaded.scenario.controller.kind;
    let mut refused = Vec::new();
    for c in crate::registry::CONTROLLERS {
        let mut sc = loaded.scenario.clone();
        sc.controller.kind = c.to_string();
        match Twin::new(model, &sc, c, &file).map_err(|e| model_error(&loaded.mjcf_path, e)) {
            Ok(_) => {}
            Err(e) if c == own => return Err(e),
            Err(e) => refused.push(format!("controller {c} cannot run on it: {e}")),
        }
    }
    Ok(refused)
}
