//! `imstwin run`: one scenario, its MCAP, metrics JSON and summary table.

use super::{
    check_model, command_line, load_model, load_physics_model, load_scenario, summary_table,
    write_json, RunOptions, RunOutcome, StopFlag,
};
use crate::error::Result;
use crate::output;
use crate::output::Inputs;
use crate::run::{run_scenario, Controllers, Machine};
use std::path::{Path, PathBuf};

pub struct RunArgs {
    pub scenario: PathBuf,
    pub controller: Option<String>,
    pub out: Option<PathBuf>,
    pub metrics: Option<PathBuf>,
    pub set: Vec<String>,
    pub progress: bool,
    pub stop: StopFlag,
}

pub fn run(a: &RunArgs) -> Result<()> {
    let loaded = load_scenario(&a.scenario, &a.set, a.controller.as_deref())?;
    let inputs = Inputs::of_run(&loaded)?;
    let mut outputs: Vec<(&str, &Path)> = Vec::new();
    if let Some(p) = &a.out {
        outputs.push(("--out", p));
    }
    if let Some(p) = &a.metrics {
        outputs.push(("--metrics", p));
    }
    let cmd = command_line();
    let _plan = output::plan(&inputs, &outputs, &cmd)?;
    let model = load_model(&loaded.mjcf_path)?;
    check_model(&model, &loaded)?;
    // The lean model steps; the full one describes the machine.
    let physics = load_physics_model(&loaded.mjcf_path)?;
    let outcome = run_scenario(
        &Machine {
            physics: &physics,
            full: &model,
        },
        &loaded,
        &RunOptions {
            mcap: a.out.as_deref(),
            progress: a.progress,
            stop: Some(&a.stop),
            command_line: cmd.clone(),
            trace: false,
            snapshots: true,
        },
        Controllers::Registry,
    )?;
    outcome.print_warnings();
    let metrics_written = match &a.metrics {
        Some(p) => write_json(p, &outcome.metrics),
        None => Ok(()),
    };
    report_write_failure(&outcome, a.metrics.as_deref(), metrics_written.is_ok());
    output::print(&summary_table(&outcome.metrics))?;
    if let (Some(p), None) = (&a.out, &outcome.write_error) {
        output::print(&format!(
            "MCAP: {} ({} messages)\n",
            p.display(),
            outcome.mcap_messages
        ))?;
    }
    metrics_written?;
    if let Some(e) = outcome.write_error {
        return Err(e);
    }
    match outcome.stopped {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Say on stderr where the data of a run whose MCAP failed went.
pub(crate) fn report_write_failure(outcome: &RunOutcome, metrics: Option<&Path>, metrics_ok: bool) {
    let Some(e) = &outcome.write_error else {
        return;
    };
    let mut text = format!("imstwin: writing the MCAP failed: {e}\n");
    match &outcome.mcap_partial {
        Some(p) => {
            text += &format!(
                "  the log up to the failure is in {} (its finished chunks read linearly; `mcap recover` rebuilds an index)\n",
                p.display()
            )
        }
        None => text += "  no MCAP data could be kept\n",
    }
    match (metrics, metrics_ok) {
        (Some(m), true) => {
            text += &format!(
                "  the run went on without its log; the metrics are in {} marked \"failure\"\n",
                m.display()
            )
        }
        (Some(m), false) => {
            text += &format!(
                "  the metrics could not be written to {} either\n",
                m.display()
            )
        }
        (None, _) => text += "  the run went on without its log; its summary follows on stdout\n",
    }
    output::eprint(&text);
}
