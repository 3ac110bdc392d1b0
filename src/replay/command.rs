//! `imstwin replay LOG --map MAP.toml`: the twin driven by a log, its fit
//! per signal, overlay plots and the MCAP with both.

use super::drive::Replayer;
use super::fit::{fit_signal, noises, pairs, Pairs};
use super::log as rlog;
use super::map::Map;
use super::output::{self, FitReport};
use crate::app::{self, StopFlag};
use crate::error::{Error, Result};
use crate::output::{check_distinct, OutputLock};
use crate::run::{RecorderSink, Sink};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The arguments of `imstwin replay`.
pub struct ReplayArgs {
    pub log: PathBuf,
    pub map: PathBuf,
    /// Folder for replay.mcap, fit.json, fit.md and the overlay PNGs.
    pub out_dir: Option<PathBuf>,
    /// Overrides after the map's `[twin] set`.
    pub set: Vec<String>,
    /// Compare from this twin time on [s] (the start transient left out).
    pub from_s: f64,
    pub stop: StopFlag,
}

/// The map, the checked log and the scenario's MJCF path, before any model
/// is loaded.
pub fn read_inputs(
    log: &Path,
    map: &Path,
    set: &[String],
) -> Result<(Map, rlog::ReplayLog, PathBuf)> {
    let map = Map::load(map)?;
    let log = rlog::load(log, &map)?;
    let mut sets = map.file.twin.set.clone();
    sets.extend_from_slice(set);
    let loaded = crate::scenario::load(&map.scenario_path, &sets).map_err(|e| match e {
        crate::scenario::ScenarioError::Read { file, message } => Error::Inconsistent {
            file: map.path.display().to_string(),
            message: format!("key `twin.scenario`: cannot read {file}: {message}"),
        },
        other => other.into(),
    })?;
    Ok((map, log, loaded.mjcf_path))
}

/// The fit of every compared signal from `from_s` on.
pub fn fits(
    rep: &Replayer,
    sim: &super::drive::Simulated,
    from_s: f64,
) -> (Vec<Pairs>, Vec<super::fit::SignalFit>) {
    let noise = noises(rep);
    let mut all = Vec::new();
    let mut fits = Vec::new();
    for (c, (n, est)) in rep.compared.iter().zip(noise) {
        let p = pairs(rep, sim, c, from_s);
        fits.push(fit_signal(c, &p, n, est, rep.log.t0_log_s));
        all.push(p);
    }
    (all, fits)
}

pub fn replay(a: &ReplayArgs) -> Result<()> {
    if !(a.from_s >= 0.0 && a.from_s.is_finite()) {
        return Err(Error::Usage(format!("--from {}: allowed >= 0 s", a.from_s)));
    }
    let (map, log, mjcf) = read_inputs(&a.log, &a.map, &a.set)?;
    if a.from_s >= log.span_s() {
        return Err(Error::Usage(format!(
            "--from {}: the log spans {} s; allowed [0, {})",
            a.from_s,
            log.span_s(),
            log.span_s()
        )));
    }
    let outs: Vec<(String, PathBuf)> = match &a.out_dir {
        Some(d) => {
            let mut v = vec![
                ("--out-dir's replay.mcap".to_string(), d.join("replay.mcap")),
                ("--out-dir's fit.json".to_string(), d.join("fit.json")),
                ("--out-dir's fit.md".to_string(), d.join("fit.md")),
                // Written only when replay.mcap cannot be (docs/data-safety.md).
                (
                    "--out-dir's metrics.json".to_string(),
                    d.join("metrics.json"),
                ),
            ];
            let mut groups: Vec<String> = log.joints.iter().map(|j| j.name.clone()).collect();
            if log.supply_pressure.is_some() {
                groups.push("supply".into());
            }
            for g in groups {
                v.push((
                    format!("--out-dir's overlay_{g}.png"),
                    d.join(format!("overlay_{g}.png")),
                ));
            }
            v
        }
        None => Vec::new(),
    };
    let scenario_path = map.scenario_path.clone();
    let inputs: Vec<(&str, &Path)> = vec![
        ("log", a.log.as_path()),
        ("map", a.map.as_path()),
        ("scenario", scenario_path.as_path()),
        ("MJCF", mjcf.as_path()),
    ];
    let outputs: Vec<(&str, &Path)> = outs
        .iter()
        .map(|(w, p)| (w.as_str(), p.as_path()))
        .collect();
    check_distinct(&inputs, &outputs)?;
    let physics = app::load_physics_model(&mjcf)?;
    let rep = Replayer::new(map, log, &physics)?;
    let loaded = rep.scenario(&a.set)?;
    let cmd = app::command_line();
    let _locks = outs
        .iter()
        .filter(|(_, p)| p.extension().is_some_and(|e| e != "png"))
        .map(|(_, p)| OutputLock::acquire(p, &cmd))
        .collect::<Result<Vec<_>>>()?;
    let twin = rep.twin(&loaded)?;
    // The twin's MCAP (combined with the log's signals into replay.mcap
    // below) is a sink of the replay's run: if it fails, the run, the fit
    // and the metrics go on without it.
    let twin_mcap = a.out_dir.as_ref().map(|d| d.join("replay.twin.mcap"));
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let (Some(d), Some(tmp)) = (&a.out_dir, &twin_mcap) {
        std::fs::create_dir_all(d).map_err(|e| Error::output(d, e))?;
        let full = app::load_model(&mjcf)?;
        sinks.push(Box::new(RecorderSink::new(tmp, &loaded, Some(&full), &cmd)));
    }
    let (sim, outcome) = rep.replay_with(&loaded, twin, sinks, Some(&a.stop));
    if let Some(Error::Interrupted { time }) = outcome.stopped {
        if outcome.write_error.is_none() {
            if let Some(tmp) = &twin_mcap {
                let _ = std::fs::remove_file(tmp);
            }
        }
        return Err(Error::Interrupted { time });
    }
    outcome.print_warnings();
    let (pairs, signals) = fits(&rep, &sim, a.from_s);
    let report = FitReport {
        log: a.log.display().to_string(),
        map: a.map.display().to_string(),
        scenario: rep.scenario_path.display().to_string(),
        overrides: loaded.overrides.clone(),
        controller: rep.map.file.twin.controller.clone(),
        rows: rep.log.t.len(),
        span_s: rep.log.span_s(),
        from_s: a.from_s,
        signals,
        failure: sim.failure.clone(),
        notes: rep.log.notes.clone(),
    };
    let mut metrics_written = None;
    if let (Some(d), Some(tmp)) = (&a.out_dir, &twin_mcap) {
        if outcome.write_error.is_none() {
            let mut meta = BTreeMap::new();
            meta.insert("log".into(), a.log.display().to_string());
            meta.insert("map".into(), a.map.display().to_string());
            meta.insert("command_line".into(), cmd.clone());
            output::combined_mcap(&d.join("replay.mcap"), tmp, &rep, &pairs, &report, &meta)?;
        } else {
            // The metrics the MCAP would have carried, marked with its failure.
            metrics_written = Some(crate::output::write_json(
                &d.join("metrics.json"),
                &outcome.metrics,
            ));
        }
        crate::output::write_json(&d.join("fit.json"), &report)?;
        crate::output::write_atomic(&d.join("fit.md"), output::markdown(&report).as_bytes())?;
        output::plots(d, &rep, &pairs, "overlay_")?;
    }
    crate::output::print(&output::table(&report))?;
    if let Some(d) = &a.out_dir {
        match &outcome.write_error {
            None => crate::output::print(&format!(
                "wrote {}/{{replay.mcap, fit.json, fit.md, overlay_*.png}}\n",
                d.display()
            ))?,
            Some(_) => crate::output::print(&format!(
                "wrote {}/{{metrics.json, fit.json, fit.md, overlay_*.png}} (no replay.mcap)\n",
                d.display()
            ))?,
        }
    }
    if let (Some(d), Some(written)) = (&a.out_dir, metrics_written) {
        app::report_write_failure(&outcome, Some(&d.join("metrics.json")), written.is_ok());
        written?;
    }
    if let Some(e) = outcome.write_error {
        return Err(e);
    }
    match sim.failure {
        Some(f) => Err(Error::Numerical {
            time: sim.t.last().copied().unwrap_or(0.0),
            message: f,
        }),
        None => Ok(()),
    }
}
