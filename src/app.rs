//! The commands behind the CLI (kept out of main.rs so tests can call them).

use crate::error::{Error, Result};
use crate::log::recorder::LogOptions;
use crate::log::{Recorder, Trace};
use crate::mujoco::render::{CylinderGlyph, RenderSpec, RenderWorker, Renderer};
use crate::mujoco::{Data, MjError, Model, ObjKind};
use crate::output::{self, check_distinct, partial_path, OutputLock};
use crate::scenario::{self, LoadedScenario, Scenario, JOINTS};
use crate::sim::{Metrics, Twin};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Set by SIGINT/SIGTERM; runs check it every step.
pub type StopFlag = Arc<AtomicBool>;

/// Install SIGINT/SIGTERM handlers that set the returned flag.
pub fn install_signal_handlers() -> StopFlag {
    let flag: StopFlag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // A second installation fails (tests call this repeatedly); the flag
    // then never trips, which is what a test without signals wants.
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
    flag
}

/// A shipped file (`mjcf/scene.xml`, `scenarios/flat-ground.toml`) for a
/// command's default: looked up in `$IMSTWIN_HOME`, the current folder,
/// `<exe>/../share/imstwin` and the folders above the executable (a
/// checkout's `target/release/imstwin`), never at a path fixed at build
/// time. Exit 2 listing the places tried when none has it.
pub fn find_shipped(rel: &str) -> Result<PathBuf> {
    let mut places: Vec<PathBuf> = Vec::new();
    if let Some(home) = std::env::var_os("IMSTWIN_HOME") {
        places.push(PathBuf::from(home));
    }
    if let Ok(cwd) = std::env::current_dir() {
        places.push(cwd);
    }
    if let Some(exe_dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        places.push(exe_dir.join("../share/imstwin"));
        places.extend(exe_dir.ancestors().take(4).map(Path::to_path_buf));
    }
    for p in &places {
        let c = p.join(rel);
        if c.is_file() {
            return Ok(c);
        }
    }
    Err(Error::Usage(format!(
        "no {rel} found in {}; give the file explicitly or set IMSTWIN_HOME to the folder holding mjcf/ and scenarios/",
        places
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )))
}

/// The shipped scene (for the no-scenario snapshot).
pub fn default_scene() -> Result<PathBuf> {
    find_shipped("mjcf/scene.xml")
}

/// A name the twin looks up in the MJCF and does not find is the model
/// file's fault: exit 2 naming the file.
pub fn model_error(mjcf: &Path, e: Error) -> Error {
    match e {
        Error::Mujoco(source @ MjError::NotFound { .. }) => Error::Model {
            file: mjcf.display().to_string(),
            source,
        },
        other => other,
    }
}

/// Checks of the model against the scenario that the twin itself does not
/// make: every cylinder tendon has a range (the stroke), and the snapshot
/// camera exists when snapshots are asked for.
pub fn check_model(model: &Model, loaded: &LoadedScenario) -> Result<()> {
    let file = loaded.mjcf_path.display().to_string();
    for j in JOINTS {
        let name = format!("{j}_cyl");
        let t = model
            .id(ObjKind::Tendon, &name)
            .map_err(|e| model_error(&loaded.mjcf_path, e.into()))?;
        if model.tendon_limited()[t] == 0 {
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

fn camera_names(model: &Model) -> String {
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
// MCAP runs step it too ([`run_loaded_on`]: the URDF's geoms from the full model).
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
    let text = std::fs::read_to_string(path).ok()?;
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
    let mut loaded = scenario::load(path, set)?;
    if let Some(c) = controller {
        if !scenario::CONTROLLERS.contains(&c) {
            return Err(Error::Usage(format!(
                "--controller {c}: allowed: {}",
                scenario::CONTROLLERS.join(", ")
            )));
        }
        loaded.scenario.controller.kind = c.to_string();
    }
    Ok(loaded)
}

/// Barrel/rod glyphs for the three cylinders of a machine.
pub fn cylinder_glyphs(model: &Model, scenario: &Scenario) -> Result<Vec<CylinderGlyph>> {
    let mut out = Vec::new();
    for name in JOINTS {
        let cyl = format!("{name}_cyl");
        let t = model.id(ObjKind::Tendon, &cyl)?;
        let [retracted, extended] = model.tendon_range()[t];
        let c = &scenario.machine.actuator(name)?.cylinder;
        out.push(CylinderGlyph {
            barrel_site: model.id(ObjKind::Site, &format!("{cyl}_barrel"))?,
            rod_site: model.id(ObjKind::Site, &format!("{cyl}_rod"))?,
            barrel_radius: c.bore_m / 2.0 + 0.012,
            rod_radius: c.rod_m / 2.0,
            barrel_length: retracted - 0.06,
            rod_length: extended - retracted + 0.08,
        });
    }
    Ok(out)
}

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

/// How a run is logged and paced beyond [`RunOptions`]: the MCAP's encoding
/// and live view ([`LogOptions`]), and `realtime`: the step loop held back
/// to the wall clock (one simulated second per second, for watching).
#[derive(Clone, Default)]
pub struct RunExtras {
    pub log: LogOptions,
    pub realtime: bool,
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
        &mut |s| crate::control::registry::build(&kind, s),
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
        &mut |s| crate::control::registry::build(&kind, s),
        &|| None,
    )
}

/// The twin's [`MachineInfo`](crate::sim::MachineInfo) with the geometry of
/// the URDF from `full` (the twin may step the lean model, which lacks the
/// visual geoms); bodies, joints, limits and masses stay the twin's, which
/// are `full`'s when the two have the same physics.
pub fn machine_info_for_logs(twin: &Twin, full: &Model) -> crate::sim::MachineInfo {
    let mut info = twin.machine_info().clone();
    let bodies = crate::log::urdf::bodies_from_model(full, &Default::default());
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
    run_loaded_ext(
        physics,
        full,
        loaded,
        opts,
        factory,
        controller_failure,
        &RunExtras::default(),
    )
}

/// [`run_loaded_with_on`] logged and paced as `extras` say.
pub fn run_loaded_ext(
    physics: &Model,
    full: &Model,
    loaded: &LoadedScenario,
    opts: &RunOptions,
    factory: &mut crate::sim::ControllerFactory<'_>,
    controller_failure: &dyn Fn() -> Option<String>,
    extras: &RunExtras,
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
    let logged = partial.is_some() || extras.log.live.is_some();
    let info = match (logged, same) {
        (true, false) => Some(machine_info_for_logs(&twin, full)),
        _ => None,
    };
    let mut recorder = if logged {
        match Recorder::create_with_options(
            partial.as_deref(),
            info.as_ref().unwrap_or(twin.machine_info()),
            loaded,
            &controller,
            &opts.command_line,
            &extras.log,
        ) {
            Ok(r) => Some(r),
            Err(e) => {
                write_error = Some(Error::output(
                    partial.as_deref().unwrap_or(Path::new("(live view)")),
                    e,
                ));
                None
            }
        }
    } else {
        None
    };
    // The 3-D view and the pictures: cylinders, soil, cut, payload, path.
    let scene = twin.scene_setup()?;
    if let Some(r) = recorder.as_mut() {
        if let Err(e) = r.set_scene(scene.clone()) {
            write_error = Some(Error::output(
                partial.as_deref().unwrap_or(Path::new("(live view)")),
                e,
            ));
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
        if extras.realtime {
            // Hold the loop to the wall clock: at most 1 ms ahead.
            let ahead = t - started.elapsed().as_secs_f64();
            if ahead > 1e-3 {
                std::thread::sleep(std::time::Duration::from_secs_f64(ahead));
            }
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
    let mut render_note = None;
    if let Some(rend) = renderer {
        let (done, totals) = rend.finish()?;
        frames = done;
        render_note = Some(format!(
            "snapshots: {} rendered off the step loop in {:.3} s (+{:.3} s context setup)",
            totals.frames, totals.render_s, totals.setup_s
        ));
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
    // After the pictures and their /log lines (at their earlier times):
    // /log stays in time order.
    if let (Some(rec), Some(note)) = (recorder.as_mut(), render_note) {
        if let Err(e) = rec.log(twin.time(), crate::log::LogLevel::Info, &note) {
            drop_log(&mut recorder, &mut write_error, partial.as_deref(), e);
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
    match (recorder, &partial, opts.mcap) {
        (Some(r), Some(p), Some(dest)) => {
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
        }
        (Some(r), None, _) => {
            // A live view without a file: its closing line and metrics.
            if let Err(e) = r.finish(twin.time(), &metrics) {
                output::eprint(&format!("live view: {e}\n"));
            }
        }
        _ => {
            if write_error.is_some() {
                mcap_partial = partial.clone().filter(|p| p.exists());
            }
        }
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

/// The process's command line (arguments that are not UTF-8 shown lossily).
pub fn command_line() -> String {
    std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    output::write_json(path, value)
}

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
pub fn start_live(addr: &str) -> Result<std::sync::Arc<crate::log::live::LiveHub>> {
    let hub = crate::log::live::LiveHub::start(addr)
        .map_err(|e| Error::Usage(format!("--live {addr}: {e}")))?;
    output::eprint(&format!(
        "live view: ws://{} (Foxglove: Open connection, Foxglove WebSocket)\n",
        hub.addr()
    ));
    Ok(hub)
}

pub fn run(a: &RunArgs) -> Result<()> {
    let loaded = load_scenario(&a.scenario, &a.set, a.controller.as_deref())?;
    let mut outputs: Vec<(&str, &Path)> = Vec::new();
    if let Some(p) = &a.out {
        outputs.push(("--out", p));
    }
    if let Some(p) = &a.metrics {
        outputs.push(("--metrics", p));
    }
    check_distinct(
        &[("scenario", &loaded.path), ("MJCF", &loaded.mjcf_path)],
        &outputs,
    )?;
    let model = load_model(&loaded.mjcf_path)?;
    check_model(&model, &loaded)?;
    let physics = load_physics_model(&loaded.mjcf_path)?; // perf: lean steps
    let cmd = command_line();
    let _locks = outputs
        .iter()
        .map(|(_, p)| OutputLock::acquire(p, &cmd))
        .collect::<Result<Vec<_>>>()?;
    let live = a.live.as_deref().map(start_live).transpose()?;
    let extras = RunExtras {
        log: LogOptions {
            encoding: a.encoding,
            live: live.clone(),
        },
        realtime: a.realtime,
    };
    let kind = loaded.scenario.controller.kind.clone();
    let outcome = run_loaded_ext(
        &physics,
        &model,
        &loaded,
        &RunOptions {
            mcap: a.out.as_deref(),
            progress: a.progress && live.is_none(),
            stop: Some(&a.stop),
            command_line: cmd.clone(),
            trace: false,
            snapshots: true,
        },
        &mut |s| crate::control::registry::build(&kind, s),
        &|| None,
        &extras,
    )?;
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
fn report_write_failure(outcome: &RunOutcome, metrics: Option<&Path>, metrics_ok: bool) {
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

/// A plain-text summary of one run.
pub fn summary_table(m: &Metrics) -> String {
    let mut s = format!(
        "{} / {}: {:.2} s simulated in {:.2} s wall ({:.0}x real time)\n",
        m.scenario, m.controller, m.duration_s, m.wall_s, m.realtime_factor
    );
    s += "joint    MAE[deg]  STD[deg]  ITAE[deg s]  max[deg]  funnel viol.  return p[MPa]  peak p[MPa]\n";
    for j in JOINTS {
        let jm = &m.joints[j];
        let am = &m.actuators[&format!("{j}_cyl")];
        s += &format!(
            "{:<8} {:>8.4}  {:>8.4}  {:>11.3}  {:>8.4}  {:>12}  {:>13.3}  {:>11.2}\n",
            j,
            jm.mae_deg,
            jm.std_deg,
            jm.itae_deg_s,
            jm.max_abs_deg,
            jm.funnel_violations,
            am.avg_return_pressure_mpa,
            am.peak_pressure_mpa
        );
    }
    let e = &m.energy;
    s += &format!(
        "energy [kJ]: pump {:.2}  work {:.2}  throttle {:.2}  relief {:.2}  leakage {:.3}  stored {:.3}  balance error {:.2e}\n",
        e.pump_j / 1e3,
        e.useful_work_j / 1e3,
        e.throttle_loss_j / 1e3,
        e.relief_loss_j / 1e3,
        e.leakage_loss_j / 1e3,
        e.stored_change_j / 1e3,
        e.balance_error
    );
    s += &format!(
        "supply: mean pressure {:.2} MPa  pump flow saturated {:.2} s  efficiency (cylinder work / pump) {:.1} %\n",
        e.supply_mean_pressure_mpa,
        e.supply_saturated_s,
        100.0 * e.efficiency
    );
    s += &format!(
        "mechanical [kJ]: cylinders {:.2}  friction {:.2}  dKE {:.3}  dPE {:.2}  external {:.2}  balance error {:.2e}\n",
        m.mechanical.cylinder_work_j / 1e3,
        m.mechanical.friction_loss_j / 1e3,
        m.mechanical.kinetic_change_j / 1e3,
        m.mechanical.potential_change_j / 1e3,
        m.mechanical.external_work_j / 1e3,
        m.mechanical.balance_error
    );
    if m.interrupted {
        s += "INTERRUPTED: the figures cover the run up to the signal\n";
    }
    if let Some(f) = &m.failure {
        s += &format!("FAILED: {f}\n");
    }
    s
}

#[allow(clippy::too_many_arguments)]
pub fn compare(
    scenario: &Path,
    controllers: &[String],
    out_dir: &Path,
    set: &[String],
    progress: bool,
    stop: StopFlag,
    seeds: usize, // seeds: runs per controller on seeds base..base+N (1 = today's single run)
    encoding: crate::log::Encoding,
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
        let kind = loaded.scenario.controller.kind.clone();
        let outcome = run_loaded_ext(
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
            &mut |s| crate::control::registry::build(&kind, s),
            &|| None,
            &RunExtras {
                log: LogOptions {
                    encoding,
                    live: None,
                },
                realtime: false,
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

pub struct SnapshotArgs {
    pub scenario: Option<PathBuf>,
    pub out: PathBuf,
    pub width: u32,
    pub height: u32,
    pub time: Option<f64>,
    pub camera: String,
    pub controller: Option<String>,
    pub set: Vec<String>,
    pub stop: StopFlag,
}

pub fn snapshot(a: &SnapshotArgs) -> Result<()> {
    let (loaded, mjcf) = match &a.scenario {
        Some(p) => {
            let loaded = load_scenario(p, &a.set, a.controller.as_deref())?;
            let mjcf = loaded.mjcf_path.clone();
            (Some(loaded), mjcf)
        }
        None => {
            if a.time.is_some() || !a.set.is_empty() || a.controller.is_some() {
                return Err(Error::Usage(
                    "--time, --set and --controller need a scenario".into(),
                ));
            }
            (None, default_scene()?)
        }
    };
    let mut inputs: Vec<(&str, &Path)> = vec![("MJCF", &mjcf)];
    if let Some(l) = &loaded {
        inputs.push(("scenario", &l.path));
    }
    check_distinct(&inputs, &[("--out", &a.out)])?;
    let model = load_model(&mjcf)?;
    let default_sc;
    let sc = match &loaded {
        Some(l) => &l.scenario,
        None => {
            default_sc = Scenario::minimal();
            &default_sc
        }
    };
    if model.id(ObjKind::Camera, &a.camera).is_err() {
        return Err(Error::Usage(format!(
            "--camera {}: the model {} has no camera of that name (it has: {})",
            a.camera,
            mjcf.display(),
            camera_names(&model)
        )));
    }
    let (max_w, max_h) = model.offscreen_size();
    if a.width == 0 || a.height == 0 || a.width > max_w || a.height > max_h {
        return Err(Error::Usage(format!(
            "--width {} --height {}: image size {}x{} must be between 1x1 and the model's offscreen buffer {max_w}x{max_h} (offwidth/offheight in {})",
            a.width,
            a.height,
            a.width,
            a.height,
            mjcf.display()
        )));
    }
    if let (Some(l), Some(t)) = (&loaded, a.time) {
        if !(0.0..=l.scenario.duration).contains(&t) {
            return Err(Error::Usage(format!(
                "--time {t}: allowed range is [0, {}] (the scenario's duration)",
                l.scenario.duration
            )));
        }
    }
    let glyphs = cylinder_glyphs(&model, sc).map_err(|e| model_error(&mjcf, e))?;
    let _lock = OutputLock::acquire(&a.out, &command_line())?;
    let interrupted = |t: f64| -> Result<()> {
        if a.stop.load(Ordering::Relaxed) {
            Err(Error::Stopped(format!(
                "snapshot stopped at t = {t:.3} s of {} s; {} was not written",
                a.time.unwrap_or(0.0),
                a.out.display()
            )))
        } else {
            Ok(())
        }
    };
    let mut renderer = Renderer::new(&model, a.width, a.height)?;
    interrupted(0.0)?;
    let img = match (&loaded, a.time) {
        (Some(l), t) => {
            let t = t.unwrap_or(0.0);
            let mut twin = Twin::new(
                &model,
                &l.scenario,
                &l.scenario.controller.kind,
                &l.path.display().to_string(),
            )
            .map_err(|e| model_error(&mjcf, e))?;
            twin.data_mut().forward()?;
            while twin.time() + 0.5 * twin.physics_dt() < t {
                interrupted(twin.time())?;
                twin.step()?;
            }
            let overlay = crate::sim::sample::render_overlay(&twin.scene_setup()?, twin.sample());
            renderer.render_with(twin.data_mut(), Some(&a.camera), &glyphs, &overlay)?
        }
        (None, _) => {
            let mut data = Data::new(&model)?;
            data.forward()?;
            renderer.render(&mut data, Some(&a.camera), &glyphs)?
        }
    };
    interrupted(a.time.unwrap_or(0.0))?;
    let png = img.encode_png()?;
    output::write_atomic(&a.out, &png)?;
    output::print(&format!(
        "wrote {} ({}x{})\n",
        a.out.display(),
        a.width,
        a.height
    ))
}

pub fn check(scenario: &Path, set: &[String]) -> Result<()> {
    let loaded = load_scenario(scenario, set, None)?;
    let model = load_model(&loaded.mjcf_path)?;
    check_model(&model, &loaded)?;
    let file = loaded.path.display().to_string();
    for c in scenario::CONTROLLERS {
        let mut sc = loaded.scenario.clone();
        sc.controller.kind = c.to_string();
        Twin::new(&model, &sc, c, &file).map_err(|e| model_error(&loaded.mjcf_path, e))?;
    }
    output::print(&format!(
        "{}: ok ({} s, controller {})\n",
        file, loaded.scenario.duration, loaded.scenario.controller.kind
    ))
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
