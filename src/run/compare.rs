//! One scenario under several controllers, side by side: each a run (with
//! its MCAP and trace when there is an output folder), the metrics written
//! after every run, then the tables and plots. `imstwin compare` and the
//! Python package's `compare` both go through [`compare`].

use super::{run_scenario, Controllers, Machine, RunOptions, RunOutcome, StopFlag};
use crate::error::{Error, Result};
use crate::log::Trace;
use crate::output::Inputs;
use crate::output::{self, OutputPlan};
use crate::scenario::LoadedScenario;
use crate::sim::Metrics;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One controller of a comparison.
pub struct CompareEntry<'a, 'f> {
    /// Its name in the outputs (`NAME.mcap`, the tables' rows).
    pub name: String,
    /// The scenario, its `controller.kind` the name.
    pub loaded: LoadedScenario,
    pub controllers: Controllers<'a, 'f>,
}

/// How a comparison runs and what it writes.
pub struct CompareOptions<'a> {
    /// Where the files go (`NAME.mcap`, `metrics.json`, `table.md`, the
    /// PNG plots); none: metrics only.
    pub out_dir: Option<&'a Path>,
    /// Runs per controller on seeds base..base+N (the first one with its
    /// files, the others metrics only), with paired statistics when > 1.
    pub seeds: usize,
    pub progress: bool,
    pub stop: Option<&'a StopFlag>,
    pub command_line: String,
    /// The MCAPs' encoding.
    pub encoding: crate::log::Encoding,
    /// End the comparison at the first run that stopped early (a
    /// numerical failure, a signal); else only at a signal.
    pub stop_at_failure: bool,
}

/// Called after each controller's run with its outcome and whether
/// `metrics.json` could be written: `Ok(false)` ends the comparison there.
pub type OnRun<'a> = dyn FnMut(&str, &RunOutcome, &Result<()>) -> Result<bool> + 'a;

/// What a comparison gives back.
#[derive(Debug, Default)]
pub struct CompareOutcome {
    /// The metrics of each controller's first run.
    pub metrics: BTreeMap<String, Metrics>,
    /// The first run that stopped early and ended the comparison.
    pub stopped: Option<Error>,
    /// The first MCAP that could not be written (the runs went on).
    pub write_error: Option<Error>,
}

/// Every file a comparison writes in `out_dir` for controllers `names` on
/// a machine with joints `joints`, named for messages as `what`'s (e.g.
/// `--out-dir's NAME.mcap`).
pub fn compare_outputs(
    out_dir: &Path,
    names: &[&str],
    joints: &[String],
    seeds: usize,
    what: &str,
) -> Vec<(String, PathBuf)> {
    let mut files: Vec<String> = names.iter().map(|c| format!("{c}.mcap")).collect();
    files.extend(["metrics.json".to_string(), "table.md".to_string()]);
    if seeds > 1 {
        files.push("seeds.json".into());
    }
    for j in joints {
        for kind in crate::log::report::JOINT_PLOTS {
            files.push(format!("{kind}_{j}.png"));
        }
    }
    files.push("energy.png".into());
    files
        .into_iter()
        .map(|f| (format!("{what}'s {f}"), out_dir.join(f)))
        .collect()
}

/// No output of a comparison may be one of its inputs, and no input may
/// be a PNG in the output folder (every PNG there is a plot).
pub fn check_compare_outputs(
    out_dir: &Path,
    loaded: &LoadedScenario,
    outs: &[(String, PathBuf)],
    what: &str,
) -> Result<()> {
    let outputs: Vec<(&str, &Path)> = outs
        .iter()
        .map(|(w, p)| (w.as_str(), p.as_path()))
        .collect();
    if let Ok(m) = std::fs::metadata(out_dir) {
        if !m.is_dir() {
            return Err(Error::Usage(format!(
                "{what} {}: is {}, not a folder",
                out_dir.display(),
                crate::input::kind_of(&m.file_type())
            )));
        }
    }
    output::check(&Inputs::of_run(loaded)?, &outputs)?;
    let inputs: [(&str, &Path); 2] = [("scenario", &loaded.path), ("MJCF", &loaded.mjcf_path)];
    let dir = output::canonical(out_dir);
    for (input, p) in inputs {
        let c = output::canonical(p);
        if c.parent() == Some(dir.as_path()) && c.extension().is_some_and(|e| e == "png") {
            return Err(Error::Usage(format!(
                "{input} {} is in {what} {}, where compare writes its plots; choose another folder",
                p.display(),
                out_dir.display()
            )));
        }
    }
    Ok(())
}

/// The output folder made and the comparison's files planned by the
/// output layer (checked against `loaded`'s inputs and locked), until the
/// plan is dropped.
pub fn lock_compare_outputs(
    out_dir: &Path,
    loaded: &LoadedScenario,
    outs: &[(String, PathBuf)],
    command_line: &str,
) -> Result<OutputPlan> {
    std::fs::create_dir_all(out_dir).map_err(|e| Error::output(out_dir, e))?;
    let outputs: Vec<(&str, &Path)> = outs
        .iter()
        .map(|(w, p)| (w.as_str(), p.as_path()))
        .collect();
    output::plan(&Inputs::of_run(loaded)?, &outputs, command_line)
}

enum Kind {
    Registry,
    Factory,
}

/// Run each entry on `machine` in turn; with an output folder, each run's
/// MCAP and trace, `metrics.json` after every run (so a later failure
/// loses nothing), then `table.md` and the plots of the runs made. A run
/// that cannot be built (bad input) ends the comparison with its error,
/// after the tables and plots of the runs before it.
pub fn compare(
    machine: &Machine,
    entries: Vec<CompareEntry>,
    opts: &CompareOptions,
    on_run: &mut OnRun,
) -> Result<CompareOutcome> {
    let mut out = CompareOutcome::default();
    let mut traces: Vec<(String, Trace)> = Vec::new();
    let mut per_seed: BTreeMap<String, Vec<Metrics>> = BTreeMap::new();
    let mut built = Ok(());
    // The return-pressure set points the C1 family was given (Table 2's
    // inputs), from the first entry's scenario.
    let mut setpoint_source: Option<LoadedScenario> = None;
    for CompareEntry {
        name,
        loaded,
        controllers,
    } in entries
    {
        if setpoint_source.is_none() {
            setpoint_source = Some(loaded.clone());
        }
        let controllers_kind = match &controllers {
            Controllers::Registry => Kind::Registry,
            Controllers::Factory { .. } => Kind::Factory,
        };
        let mcap = opts.out_dir.map(|d| d.join(format!("{name}.mcap")));
        let ran = run_scenario(
            machine,
            &loaded,
            &RunOptions {
                mcap: mcap.as_deref(),
                progress: opts.progress,
                stop: opts.stop,
                command_line: opts.command_line.clone(),
                trace: opts.out_dir.is_some(),
                snapshots: true,
                log: crate::log::recorder::LogOptions {
                    encoding: opts.encoding,
                    live: None,
                },
                realtime: false,
            },
            controllers,
        );
        let outcome = match ran {
            Ok(o) => o,
            Err(e) => {
                built = Err(e);
                break;
            }
        };
        out.metrics.insert(name.clone(), outcome.metrics.clone());
        if let Some(t) = &outcome.trace {
            traces.push((name.clone(), t.clone()));
        }
        let written = match opts.out_dir {
            Some(d) => output::write_json(&d.join("metrics.json"), &out.metrics),
            None => Ok(()),
        };
        let go_on = on_run(&name, &outcome, &written)?;
        written?;
        let RunOutcome {
            metrics,
            stopped,
            write_error,
            ..
        } = outcome;
        if let Some(e) = write_error {
            out.write_error.get_or_insert(e);
        }
        let stop = match stopped {
            Some(e @ Error::Interrupted { .. }) => Some(e),
            Some(e) if opts.stop_at_failure => Some(e),
            _ => None,
        };
        if stop.is_some() || !go_on {
            out.stopped = stop;
            break;
        }
        // The same controller on the next seeds, metrics only.
        let mut runs = vec![metrics];
        for k in 1..opts.seeds as u64 {
            if !matches!(controllers_kind, Kind::Registry) {
                return Err(Error::Usage(format!(
                    "{name}: runs on more seeds need a built-in controller"
                )));
            }
            let mut l = loaded.clone();
            l.scenario.seed = loaded.scenario.seed.wrapping_add(k);
            let o = run_scenario(
                machine,
                &l,
                &RunOptions {
                    mcap: None,
                    progress: false,
                    stop: opts.stop,
                    command_line: opts.command_line.clone(),
                    trace: false,
                    snapshots: false,
                    log: Default::default(),
                    realtime: false,
                },
                Controllers::Registry,
            )?;
            runs.push(o.metrics);
            if let Some(e) = o.stopped {
                out.stopped = Some(e);
                break;
            }
        }
        per_seed.insert(name, runs);
        if out.stopped.is_some() {
            break;
        }
    }
    // The runs compared are one experiment under each controller, run k
    // of each on the same seed.
    check_paired(&per_seed).map_err(Error::Sweep)?;
    if let Some(dir) = opts.out_dir {
        let setpoints: crate::log::report::Setpoints = match &setpoint_source {
            Some(l) => out
                .metrics
                .values()
                .flat_map(|m| m.joints.keys())
                .filter_map(|j| {
                    let p = l.scenario.controller.c1.joint(j).ok()?;
                    Some((j.clone(), p.return_pressure.setpoint_pa / 1e6))
                })
                .collect(),
            None => Default::default(),
        };
        let mut table = crate::log::report::table_markdown_with(&out.metrics, Some(&setpoints));
        if opts.seeds > 1 {
            table += &crate::log::report::seeds_markdown(&per_seed, Some(&setpoints));
            output::write_json(
                &dir.join("seeds.json"),
                &crate::log::report::seeds_json(&per_seed),
            )?;
        }
        output::write_atomic(&dir.join("table.md"), table.as_bytes())?;
        if !traces.is_empty() {
            crate::log::report::plots(dir, &traces, &out.metrics)
                .map_err(|e| Error::output(dir, e))?;
        }
    }
    built.map(|_| out)
}

/// Runs of a comparison, paired: the same experiment under each
/// controller, run `k` of every controller on the same seed. The message
/// names the controller, the run and the field that differs.
pub fn check_paired(per_controller: &BTreeMap<String, Vec<Metrics>>) -> Result<(), String> {
    let mut first: Option<(&str, &[Metrics])> = None;
    for (c, runs) in per_controller {
        let Some((c0, runs0)) = first else {
            first = Some((c, runs));
            continue;
        };
        for (k, (a, b)) in runs0.iter().zip(runs.iter()).enumerate() {
            let (Some(ia), Some(ib)) = (&a.identity, &b.identity) else {
                return Err(format!("run {k} of {c0} or {c} has no identity"));
            };
            if let Some(m) = ia.mismatch_but_controller(ib) {
                return Err(format!(
                    "run {k} of {c0} and of {c} are not the same experiment: {m}"
                ));
            }
        }
    }
    Ok(())
}
