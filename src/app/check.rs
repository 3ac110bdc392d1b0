//! `imstwin check`: parse and validate a scenario against its model, run nothing.

use super::{check_model, load_model, load_scenario, model_error};
use crate::error::Result;
use crate::output;
use crate::sim::Twin;
use std::path::Path;

pub fn check(scenario: &Path, set: &[String]) -> Result<()> {
    let loaded = load_scenario(scenario, set, None)?;
    // Every file the run would read is there and readable as a file.
    crate::input::Inputs::of_run(&loaded)?;
    let model = load_model(&loaded.mjcf_path)?;
    check_model(&model, &loaded)?;
    let file = loaded.path.display().to_string();
    for c in crate::registry::CONTROLLERS {
        let mut sc = loaded.scenario.clone();
        sc.controller.kind = c.to_string();
        Twin::new(&model, &sc, c, &file).map_err(|e| model_error(&loaded.mjcf_path, e))?;
    }
    output::print(&format!(
        "{}: ok ({} s, controller {})\n",
        file, loaded.scenario.duration, loaded.scenario.controller.kind
    ))
}
