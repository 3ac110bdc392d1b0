//! One run of a scenario with its outputs (MCAP, trace, pictures, progress).

use super::{cylinder_glyphs, model_error, StopFlag};
use crate::error::{Error, Result};
use crate::log::{Recorder, Trace};
use crate::mujoco::render::{RenderSpec, RenderWorker};
use crate::mujoco::Model;
use crate::output::{self, partial_path};
use crate::scenario::LoadedScenario;
use crate::sim::{Metrics, Twin};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

/// What to do alongside one run.
pub struct RunOptions<'a> {
    pub mcap: Option<&'a Path>,
    pub progress: bool,
    pub stop: Option<&'a StopFlag>,
    pub command_line: String,
    /// Keep a decimated trace in memory for plots.
    pub trace: bool,
    /// Render the scenario's snapshots (needs an MCAP to carry them).
    pub snapshots: bool,
}

/// How one run ended.
pub struct RunOutcome {
    pub metrics: Metrics,
    pub trace: Option<Trace>,
    /// Why it stopped early (numerical failure, interrupt), if it did.
    pub stopped: Option<Error>,
    /// Messages in the finished MCAP, read back from the file's summary.
    pub mcap_messages: u64,
    /// Writing the MCAP failed (disk full, `ulimit -f`, ...): the run went on
    /// without it and its metrics are marked failed; the data written so far
    /// is in `mcap_partial`.
    pub write_error: Option<Error>,
    /// Where an MCAP that could not be finished was left.
    pub mcap_partial: Option<PathBuf>,
}

/// Run one scenario to its end (or to a failure or a signal). Bad input is
/// `Err`; a run that starts always finishes its MCAP and returns its
/// metrics, with `stopped` saying why it ended early.
pub fn run_loaded(model: &Model, loaded: &LoadedScenario, opts: &RunOptions) -> Result<RunOutcome> {
    let kind = loaded.scenario.controller.kind.clone();
    run_loaded_with(
        model,
        loaded,
        opts,
        &mut |s| crate::registry::build(&kind, s),
        &|| None,
    )
}

// python: [`run_loaded`] with the controllers `factory` makes (the Python
// package's own controllers), named `scenario.controller.kind`.
/// [`run_loaded`] with each joint's controller from `factory`. When the
/// stop flag is set and `controller_failure` gives a message, the run ends
/// as failed with it (metrics `failure`), not as interrupted.
pub fn run_loaded_with(
    model: &Model,
    loaded: &LoadedScenario,
    opts: &RunOptions,
    factory: &mut crate::sim::ControllerFactory<'_>,
    controller_failure: &dyn Fn() -> Option<String>,
) -> Result<RunOutcome> {
    run_loaded_with_on(model, model, loaded, opts, factory, controller_failure)
}

// perf: the lean physics model steps, the full one describes the machine.
/// [`run_loaded`] stepping `physics` (the lean model, [`load_physics_model`])
/// while the logs' URDF geometry and the pictures come from `full`
/// ([`load_model`] of the same MJCF): logged and rendered runs get the lean
/// model's speed with the full model's pictures. The two must have the same
/// physics ([`Model::check_same_physics`]); the metrics are those of a run
/// on `full` (tests/speed.rs).
pub fn run_loaded_on(
    physics: &Model,
    full: &Model,
    loaded: &LoadedScenario,
    opts: &RunOptions,
) -> Result<RunOutcome> {
    let kind = loaded.scenario.controller.kind.clone();
    run_loaded_with_on(
        physics,
        full,
        loaded,
        opts,
        &mut |s| crate::registry::build(&kind, s),
        &|| None,
    )
}

/// The twin's [`MachineInfo`](crate::sim::MachineInfo) with the geometry of
/// the URDF from `full` (the twin may step the lean model, which lacks the
/// visual geoms); bodies, joints, limits and masses stay the twin's, which
/// are `full`'s when the two have the same physics.
pub fn machine_info_for_logs(twin: &Twin, full: &Model) -> crate::sim::MachineInfo {
    let mut info = twin.machine_info().clone();
    let bodies = crate::sim::machine::bodies_from_model(full, &Default::default());
    for (b, f) in info.bodies.iter_mut().zip(bodies) {
        b.geoms = f.geoms;
    }
    info
}

/// [`run_loaded_on`] with each joint's controller from `factory`, and
/// `controller_failure` as in [`run_loaded_with`].
pub fn run_loaded_with_on(
    physics: &Model,
    full: &Model,
    loaded: &LoadedScenario,
    opts: &RunOptions,
    factory: &mut crate::sim::ControllerFactory<'_>,
    controller_failure: &dyn Fn() -> Option<String>,
) -> Result<RunOutcome> {
    let model = full;
    let same = std::ptr::eq(physics, full);
    if !same {
        full.check_same_physics(physics)
            .map_err(|source| Error::Model {
                file: loaded.mjcf_path.display().to_string(),
                source,
            })?;
    }
    let sc = &loaded.scenario;
    let controller = sc.controller.kind.clone();
    let file = loaded.path.display().to_string();
    let mut twin = Twin::with_controllers(physics, sc, &controller, &file, factory)
        .map_err(|e| model_error(&loaded.mjcf_path, e))?;
    // The MCAP is written to NAME.partial and renamed onto NAME once finished.
    let partial = opts.mcap.map(partial_path);
    let mut write_error: Option<Error> = None;
    // perf: the URDF's geometry from the full model (the lean one lacks the
    // visual geoms); bodies, joints, limits and masses are the same.
    let info = match (&partial, same) {
        (Some(_), false) => Some(machine_info_for_logs(&twin, full)),
        _ => None,
    };
    let mut recorder = match &partial {
        Some(p) => match Recorder::create(
            p,
            info.as_ref().unwrap_or(twin.machine_info()),
            loaded,
            &controller,
            &opts.command_line,
        ) {
            Ok(r) => Some(r),
            Err(e) => {
                write_error = Some(Error::output(p, e));
                None
            }
        },
        None => None,
    };
    // The 3-D view and the pictures: cylinders, soil, cut, payload, path.
    let scene = twin.scene_setup()?;
    if let (Some(r), Some(p)) = (recorder.as_mut(), &partial) {
        if let Err(e) = r.set_scene(scene.clone()) {
            write_error = Some(Error::output(p, e));
            recorder = None;
        }
    }
    let mut shots: Vec<f64> = if opts.snapshots && recorder.is_some() {
        sc.snapshots.times.clone()
    } else {
        Vec::new()
    };
    shots.sort_by(f64::total_cmp);
    // render worker: pictures of the full model on their own thread (GL
    // context made there at once), from copies of the state.
    let mut renderer = None;
    if !shots.is_empty() {
        let (ow, oh) = model.offscreen_size();
        let (w, h) = (sc.snapshots.width, sc.snapshots.height);
        if w == 0 || h == 0 || w > ow || h > oh {
            return Err(Error::Inconsistent {
                file: file.clone(),
                message: format!(
                    "snapshots.width/height = {w}x{h}: allowed 1x1 .. {ow}x{oh}, the model's offscreen \
                     buffer (<visual><global offwidth offheight> in the MJCF)"
                ),
            });
        }
        renderer = Some(RenderWorker::spawn(RenderSpec {
            mjcf: loaded.mjcf_path.clone(),
            width: w,
            height: h,
            camera: Some(sc.snapshots.camera.clone()),
            cylinders: cylinder_glyphs(model, sc).map_err(|e| model_error(&loaded.mjcf_path, e))?,
        })?);
    }
    let mut trace = opts.trace.then(Trace::default);
    let bar = progress_bar(opts.progress, sc.duration);
    let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
    let started = Instant::now();
    let mut stopped = None;
    let mut next_shot = 0;
    for k in 0..steps {
        if opts.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            let time = twin.time();
            stopped = Some(match controller_failure() {
                Some(message) => Error::Numerical { time, message },
                None => Error::Interrupted { time },
            });
            break;
        }
        if let Err(e) = twin.step() {
            stopped = Some(e);
            break;
        }
        let t = twin.time();
        if let Some(r) = recorder.as_mut() {
            if let Err(e) = r.record(twin.sample()) {
                drop_log(&mut recorder, &mut write_error, partial.as_deref(), e);
            }
        }
        while next_shot < shots.len() && t + 1e-9 >= shots[next_shot] {
            next_shot += 1;
            if let Some(rend) = renderer.as_ref() {
                let overlay = crate::sim::sample::render_overlay(&scene, twin.sample());
                rend.submit_with(twin.data().pose(), overlay)?; // render worker: returns at once
            }
        }
        if let Some(tr) = trace.as_mut() {
            tr.record(twin.sample());
        }
        if let Some(b) = &bar {
            if k % 500 == 0 {
                b.set_position((t * 1000.0) as u64);
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    // The state at the last instant, for the logs (not after a failure).
    if matches!(stopped, None | Some(Error::Interrupted { .. })) {
        if let Ok(last) = twin.final_sample() {
            if let Some(r) = recorder.as_mut() {
                // A write that failed on the writer thread may surface here
                // (or below): as in the loop, the run goes on without the log.
                if let Err(e) = r.record(last) {
                    drop_log(&mut recorder, &mut write_error, partial.as_deref(), e);
                }
            }
            if let Some(tr) = trace.as_mut() {
                tr.record(last);
            }
        }
    }
    let wall = started.elapsed().as_secs_f64();
    // render worker: collect the pictures (the wait is not in `wall`).
    let mut frames = Vec::new();
    if let Some(rend) = renderer {
        let (done, totals) = rend.finish()?;
        frames = done;
        if let Some(rec) = recorder.as_mut() {
            let t = twin.time();
            let note = format!(
                "snapshots: {} rendered off the step loop in {:.3} s (+{:.3} s context setup)",
                totals.frames, totals.render_s, totals.setup_s
            );
            if let Err(e) = rec.log(t, crate::log::LogLevel::Info, &note) {
                drop_log(&mut recorder, &mut write_error, partial.as_deref(), e);
            }
        }
    }
    // A picture that could not be made is said on stderr too (the run and
    // its other outputs stand): once, with how many failed.
    let failed: Vec<String> = frames
        .iter()
        .filter_map(|f| f.png.as_ref().err().map(|e| e.to_string()))
        .collect();
    if let Some(first) = failed.first() {
        output::eprint(&format!(
            "warning: {} of {} snapshots failed (the run's other outputs are complete): {first}\n",
            failed.len(),
            frames.len()
        ));
    }
    if let Some(rec) = recorder.as_mut() {
        for f in frames {
            let written = match f.png {
                Ok(png) => rec.snapshot(f.time, png),
                Err(e) => rec.log(
                    f.time,
                    crate::log::LogLevel::Warning,
                    &format!("snapshot failed: {e}"),
                ),
            };
            if let Err(e) = written {
                drop_log(&mut recorder, &mut write_error, partial.as_deref(), e);
                break;
            }
        }
    }
    let mut metrics = twin.metrics(&loaded.stem(), wall);
    match &stopped {
        Some(Error::Interrupted { .. }) => metrics.interrupted = true,
        Some(e) => metrics.failure = Some(e.to_string()),
        None => {}
    }
    let mark_write_failure = |metrics: &mut Metrics, e: &Error| {
        let text = format!("writing the MCAP failed: {e}");
        metrics.failure = Some(match metrics.failure.take() {
            Some(f) => format!("{f}; {text}"),
            None => text,
        });
    };
    if let Some(e) = &write_error {
        mark_write_failure(&mut metrics, e);
    }
    let mut mcap_messages = 0;
    let mut mcap_partial = None;
    if let (Some(r), Some(p), Some(dest)) = (recorder, &partial, opts.mcap) {
        let finished = r
            .finish(twin.time(), &metrics)
            .map_err(|e| Error::output(p, e))
            .and_then(|_| {
                std::fs::rename(p, dest).map_err(|e| {
                    Error::output(dest, format!("renaming {} onto it: {e}", p.display()))
                })
            });
        match finished {
            Ok(()) => mcap_messages = mcap_message_count(dest)?,
            Err(e) => {
                mark_write_failure(&mut metrics, &e);
                write_error = Some(e);
                mcap_partial = Some(p.clone());
            }
        }
    } else if write_error.is_some() {
        mcap_partial = partial.clone().filter(|p| p.exists());
    }
    Ok(RunOutcome {
        metrics,
        trace,
        stopped,
        mcap_messages,
        write_error,
        mcap_partial,
    })
}

fn progress_bar(enabled: bool, duration: f64) -> Option<indicatif::ProgressBar> {
    if !enabled || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new((duration * 1000.0) as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{bar:40} {pos}/{len} ms simulated  {elapsed} [{eta}]",
    ) {
        bar.set_style(style);
    }
    Some(bar)
}

/// The number of messages in a finished MCAP, from its statistics record.
pub fn mcap_message_count(path: &Path) -> Result<u64> {
    let bytes = std::fs::read(path).map_err(|e| Error::output(path, e))?;
    let summary = mcap::Summary::read(&bytes)
        .map_err(|e| Error::output(path, e))?
        .and_then(|s| s.stats)
        .ok_or_else(|| Error::output(path, "the finished MCAP has no statistics record"))?;
    Ok(summary.message_count)
}

/// A log write that failed during a run: the run finishes without its log
/// (the recorder dropped, which finishes what it can of the file) and the
/// metrics say why.
fn drop_log(
    recorder: &mut Option<Recorder>,
    write_error: &mut Option<Error>,
    partial: Option<&Path>,
    e: crate::log::LogError,
) {
    *write_error = Some(Error::output(partial.unwrap_or(Path::new("")), e));
    *recorder = None;
}
