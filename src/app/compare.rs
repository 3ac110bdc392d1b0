//! `imstwin compare`: one scenario under several controllers (and seeds):
//! metrics, tables and plots ([`crate::run::compare`]).

use super::{
    check_model, command_line, load_model, load_physics_model, load_scenario, report_write_failure,
    summary_table, StopFlag,
};
use crate::error::{Error, Result};
use crate::output;
use crate::run::{
    check_compare_outputs, compare_outputs, lock_compare_outputs, CompareEntry, CompareOptions,
    Controllers, Machine,
};
use std::path::Path;

/// Most seeds `compare --seeds` runs per controller.
pub const MAX_SEEDS: usize = 1000;

#[allow(clippy::too_many_arguments)]
pub fn compare(
    scenario: &Path,
    controllers: &[String],
    out_dir: &Path,
    set: &[String],
    progress: bool,
    stop: StopFlag,
    seeds: usize,
    encoding: crate::log::Encoding,
) -> Result<()> {
    if seeds == 0 || seeds > MAX_SEEDS {
        return Err(Error::Usage(format!(
            "--seeds {seeds}: allowed range is [1, {MAX_SEEDS}] (every run's metrics are kept for the paired statistics; larger studies: `imstwin sweep`)"
        )));
    }
    if controllers.is_empty() {
        return Err(Error::Usage(
            "--controllers: give at least one controller".into(),
        ));
    }
    for (i, c) in controllers.iter().enumerate() {
        if controllers[..i].contains(c) {
            return Err(Error::Usage(format!(
                "--controllers {}: {c} is named twice (each controller runs once and writes {c}.mcap)",
                controllers.join(",")
            )));
        }
    }
    // Check every name before running anything.
    let mut runs = Vec::new();
    for c in controllers {
        runs.push((c.clone(), load_scenario(scenario, set, Some(c))?));
    }
    let loaded0 = &runs[0].1;
    // Every file compare writes, against the inputs: those named for the
    // controllers first, then with the plots of the MJCF's joints.
    let names: Vec<&str> = controllers.iter().map(String::as_str).collect();
    let outs = compare_outputs(out_dir, &names, &[], seeds, "--out-dir");
    check_compare_outputs(out_dir, loaded0, &outs, "--out-dir")?;
    let model = load_model(&loaded0.mjcf_path)?;
    check_model(&model, loaded0)?;
    let joints = crate::sim::machine::joint_names(&model, &loaded0.mjcf_path)?;
    let outs = compare_outputs(out_dir, &names, &joints, seeds, "--out-dir");
    check_compare_outputs(out_dir, loaded0, &outs, "--out-dir")?;
    // The lean model steps; the full one describes the machine.
    let physics = load_physics_model(&loaded0.mjcf_path)?;
    let cmd = command_line();
    let _plan = lock_compare_outputs(out_dir, loaded0, &outs, &cmd)?;
    let metrics_path = out_dir.join("metrics.json");
    let entries = runs
        .into_iter()
        .map(|(name, loaded)| CompareEntry {
            name,
            loaded,
            controllers: Controllers::Registry,
        })
        .collect();
    let outcome = crate::run::compare(
        &Machine {
            physics: &physics,
            full: &model,
        },
        entries,
        &CompareOptions {
            out_dir: Some(out_dir),
            seeds,
            progress,
            stop: Some(&stop),
            command_line: cmd.clone(),
            encoding,
            stop_at_failure: true,
        },
        &mut |_, o, written| {
            output::print(&summary_table(&o.metrics))?;
            o.print_warnings();
            report_write_failure(o, Some(&metrics_path), written.is_ok());
            Ok(true)
        },
    )?;
    output::print(&format!(
        "wrote {}/{{metrics.json, table.md, *.mcap, *.png}}\n",
        out_dir.display()
    ))?;
    if let Some(e) = outcome.write_error {
        return Err(e);
    }
    match outcome.stopped {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
