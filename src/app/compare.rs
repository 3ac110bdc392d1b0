//! `imstwin compare`: one scenario under several controllers (and seeds):
//! metrics, tables and plots.

use super::{
    check_model, command_line, load_model, load_physics_model, load_scenario, report_write_failure,
    run_loaded_on, summary_table, write_json, RunOptions, StopFlag,
};
use crate::error::{Error, Result};
use crate::output::{self, check_distinct, OutputLock};
use crate::scenario::JOINTS;
use std::path::{Path, PathBuf};

pub fn compare(
    scenario: &Path,
    controllers: &[String],
    out_dir: &Path,
    set: &[String],
    progress: bool,
    stop: StopFlag,
    seeds: usize, // seeds: runs per controller on seeds base..base+N (1 = today's single run)
) -> Result<()> {
    if seeds == 0 {
        // seeds:
        return Err(Error::Usage("--seeds 0: allowed range is >= 1".into())); // seeds:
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
    // Every file compare writes, against the inputs.
    let mut outs: Vec<(String, PathBuf)> = controllers
        .iter()
        .map(|c| {
            (
                format!("--out-dir's {c}.mcap"),
                out_dir.join(format!("{c}.mcap")),
            )
        })
        .collect();
    for name in ["metrics.json", "table.md"] {
        outs.push((format!("--out-dir's {name}"), out_dir.join(name)));
    }
    for j in JOINTS {
        let name = format!("tracking_{j}.png");
        outs.push((format!("--out-dir's {name}"), out_dir.join(name)));
    }
    let outputs: Vec<(&str, &Path)> = outs
        .iter()
        .map(|(w, p)| (w.as_str(), p.as_path()))
        .collect();
    let inputs: [(&str, &Path); 2] = [("scenario", &loaded0.path), ("MJCF", &loaded0.mjcf_path)];
    check_distinct(&inputs, &outputs)?;
    // Plots are every PNG compare writes: no input may be a PNG in out_dir.
    let dir = output::canonical(out_dir);
    for (what, p) in inputs {
        let c = output::canonical(p);
        if c.parent() == Some(dir.as_path()) && c.extension().is_some_and(|e| e == "png") {
            return Err(Error::Usage(format!(
                "{what} {} is in --out-dir {}, where compare writes its plots; choose another folder",
                p.display(),
                out_dir.display()
            )));
        }
    }
    let model = load_model(&loaded0.mjcf_path)?;
    check_model(&model, loaded0)?;
    let physics = load_physics_model(&loaded0.mjcf_path)?; // perf: lean steps
    std::fs::create_dir_all(out_dir).map_err(|e| Error::output(out_dir, e))?;
    let cmd = command_line();
    let _locks = outs
        .iter()
        .filter(|(_, p)| p.extension().is_some_and(|e| e != "png"))
        .map(|(_, p)| OutputLock::acquire(p, &cmd))
        .collect::<Result<Vec<_>>>()?;
    let mut all = std::collections::BTreeMap::new();
    let mut traces = Vec::new();
    let mut first_stop = None;
    let mut write_error = None;
    let metrics_path = out_dir.join("metrics.json");
    let mut per_seed = std::collections::BTreeMap::new(); // seeds:
    for (c, loaded) in &runs {
        let mcap = out_dir.join(format!("{c}.mcap"));
        let outcome = run_loaded_on(
            &physics,
            &model,
            loaded,
            &RunOptions {
                mcap: Some(&mcap),
                progress,
                stop: Some(&stop),
                command_line: cmd.clone(),
                trace: true,
                snapshots: true,
            },
        )?;
        output::print(&summary_table(&outcome.metrics))?;
        all.insert(c.clone(), outcome.metrics.clone());
        traces.push((c.clone(), outcome.trace.clone().unwrap_or_default()));
        // Write what we have after every run, so a later failure loses nothing.
        let written = write_json(&metrics_path, &all);
        report_write_failure(&outcome, Some(&metrics_path), written.is_ok());
        written?;
        if let Some(e) = outcome.write_error {
            write_error.get_or_insert(e);
        }
        if let Some(e) = outcome.stopped {
            first_stop = Some(e);
            break;
        }
        // seeds: the same controller on the next seeds, metrics only.
        let mut runs_c = vec![outcome.metrics.clone()]; // seeds:
        for k in 1..seeds as u64 {
            let mut l = loaded.clone(); // seeds:
            l.scenario.seed = loaded.scenario.seed.wrapping_add(k); // seeds:
            let o = run_loaded_on(
                &physics,
                &model,
                &l,
                &RunOptions {
                    mcap: None,
                    progress: false,
                    stop: Some(&stop),
                    command_line: command_line(),
                    trace: false,
                    snapshots: false,
                },
            )?; // seeds:
            runs_c.push(o.metrics); // seeds:
            if let Some(e) = o.stopped {
                first_stop = Some(e); // seeds:
                break;
            }
        }
        per_seed.insert(c.clone(), runs_c); // seeds:
        if first_stop.is_some() {
            break; // seeds:
        }
    }
    let mut table = crate::log::report::table_markdown(&all);
    if seeds > 1 {
        table += &crate::log::report::seeds_markdown(&per_seed); // seeds:
        write_json(
            &out_dir.join("seeds.json"),
            &crate::log::report::seeds_json(&per_seed),
        )?; // seeds:
    }
    output::write_atomic(&out_dir.join("table.md"), table.as_bytes())?;
    crate::log::report::plots(out_dir, &traces, &all).map_err(|e| Error::output(out_dir, e))?;
    output::print(&format!(
        "wrote {}/{{metrics.json, table.md, *.mcap, *.png}}\n",
        out_dir.display()
    ))?;
    if let Some(e) = write_error {
        return Err(e);
    }
    match first_stop {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
