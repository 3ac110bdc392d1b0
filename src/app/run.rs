//! `imstwin run`: one scenario, its MCAP, metrics JSON and summary table.

use super::{
    check_model, command_line, load_model, load_physics_model, load_scenario, summary_table,
    write_json, RunOptions, RunOutcome, StopFlag,
};
use crate::error::{Error, Result};
use crate::log::live::LiveHub;
use crate::log::recorder::LogOptions;
use crate::output;
use crate::output::Inputs;
use crate::run::{run_scenario, Controllers, Machine};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub struct RunArgs {
    pub scenario: PathBuf,
    pub controller: Option<String>,
    pub out: Option<PathBuf>,
    pub metrics: Option<PathBuf>,
    pub set: Vec<String>,
    pub progress: bool,
    pub stop: StopFlag,
    /// The MCAP's encoding.
    pub encoding: crate::log::Encoding,
    /// Serve the run to Foxglove on this address (`host:port`).
    pub live: Option<String>,
    /// Pace the run to the wall clock.
    pub realtime: bool,
}

/// Start the live view on `addr` (exit 2 if it cannot listen), saying
/// where on stderr.
pub fn start_live(addr: &str) -> Result<Arc<LiveHub>> {
    let hub = LiveHub::start(addr).map_err(|e| Error::Usage(format!("--live {addr}: {e}")))?;
    output::eprint(&format!(
        "live view: ws://{} (Foxglove: Open connection, Foxglove WebSocket)\n",
        hub.addr()
    ));
    Ok(hub)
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
    let live = a.live.as_deref().map(start_live).transpose()?;
    let outcome = run_scenario(
        &Machine {
            physics: &physics,
            full: &model,
        },
        &loaded,
        &RunOptions {
            mcap: a.out.as_deref(),
            // The bar and a live view's address share stderr: no bar.
            progress: a.progress && live.is_none(),
            stop: Some(&a.stop),
            command_line: cmd.clone(),
            trace: false,
            snapshots: true,
            log: LogOptions {
                encoding: a.encoding,
                live,
            },
            realtime: a.realtime,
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
