//! The commands behind the CLI (kept out of main.rs so tests can call them).

use crate::error::{Error, Result};
use crate::log::{Recorder, Trace};
use crate::mujoco::render::{CylinderGlyph, Renderer};
use crate::mujoco::{Data, Model, ObjKind};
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

/// The shipped scene, relative to the crate (for the no-scenario snapshot).
pub fn default_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("mjcf/scene.xml")
}

pub fn load_model(path: &Path) -> Result<Model> {
    Model::from_xml(path).map_err(|source| Error::Model {
        file: path.display().to_string(),
        source,
    })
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
    for (j, name) in JOINTS.iter().enumerate() {
        let cyl = format!("{name}_cyl");
        let t = model.id(ObjKind::Tendon, &cyl)?;
        let [retracted, extended] = model.tendon_range()[t];
        let c = &scenario.machine.actuator(j).cylinder;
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

/// How one run ended.
pub struct RunOutcome {
    pub metrics: Metrics,
    pub trace: Option<Trace>,
    /// Why it stopped early (numerical failure, interrupt), if it did.
    pub stopped: Option<Error>,
    pub mcap_messages: u64,
}

/// Run one scenario to its end (or to a failure or a signal). Bad input is
/// `Err`; a run that starts always finishes its MCAP and returns its
/// metrics, with `stopped` saying why it ended early.
pub fn run_loaded(model: &Model, loaded: &LoadedScenario, opts: &RunOptions) -> Result<RunOutcome> {
    let sc = &loaded.scenario;
    let controller = sc.controller.kind.clone();
    let file = loaded.path.display().to_string();
    let mut twin = Twin::new(model, sc, &controller, &file)?;
    let mut recorder = match opts.mcap {
        Some(p) => Some(
            Recorder::create(
                p,
                twin.machine_info(),
                loaded,
                &controller,
                &opts.command_line,
            )
            .map_err(|e| Error::output(p, e))?,
        ),
        None => None,
    };
    let mut renderer = None;
    let mut glyphs = Vec::new();
    let mut shots: Vec<f64> = if opts.snapshots && recorder.is_some() {
        sc.snapshots.times.clone()
    } else {
        Vec::new()
    };
    shots.sort_by(f64::total_cmp);
    if !shots.is_empty() {
        renderer = Some(
            Renderer::new(model, sc.snapshots.width, sc.snapshots.height).map_err(|e| {
                Error::Inconsistent {
                    file: file.clone(),
                    message: format!("snapshots: {e}"),
                }
            })?,
        );
        glyphs = cylinder_glyphs(model, sc)?;
    }
    let mut trace = opts.trace.then(Trace::default);
    let bar = progress_bar(opts.progress, sc.duration);
    let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
    let started = Instant::now();
    let mut stopped = None;
    let mut next_shot = 0;
    for k in 0..steps {
        if opts.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            stopped = Some(Error::Interrupted { time: twin.time() });
            break;
        }
        if let Err(e) = twin.step() {
            stopped = Some(e);
            break;
        }
        let t = twin.time();
        if let Some(r) = recorder.as_mut() {
            r.record(twin.sample())
                .map_err(|e| Error::output(opts.mcap.unwrap_or(Path::new("")), e))?;
        }
        while next_shot < shots.len() && t + 1e-9 >= shots[next_shot] {
            next_shot += 1;
            if let (Some(rend), Some(rec)) = (renderer.as_mut(), recorder.as_mut()) {
                let camera = sc.snapshots.camera.clone();
                match rend
                    .render(twin.data_mut(), Some(&camera), &glyphs)
                    .and_then(|img| img.encode_png())
                {
                    Ok(png) => rec.snapshot(t, png),
                    Err(e) => rec.log(
                        t,
                        crate::log::LogLevel::Warning,
                        &format!("snapshot failed: {e}"),
                    ),
                }
                .map_err(|e| Error::output(opts.mcap.unwrap_or(Path::new("")), e))?;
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
                r.record(last)
                    .map_err(|e| Error::output(opts.mcap.unwrap_or(Path::new("")), e))?;
            }
            if let Some(tr) = trace.as_mut() {
                tr.record(last);
            }
        }
    }
    let wall = started.elapsed().as_secs_f64();
    let mut metrics = twin.metrics(&loaded.stem(), wall);
    match &stopped {
        Some(Error::Interrupted { .. }) => metrics.interrupted = true,
        Some(e) => metrics.failure = Some(e.to_string()),
        None => {}
    }
    let mut mcap_messages = 0;
    if let Some(r) = recorder {
        mcap_messages = r.messages();
        let path = opts.mcap.unwrap_or(Path::new(""));
        r.finish(twin.time(), &metrics)
            .map_err(|e| Error::output(path, e))?;
    }
    Ok(RunOutcome {
        metrics,
        trace,
        stopped,
        mcap_messages,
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

fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::output(dir, e))?;
    }
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::output(path, e))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::output(path, e))
}

fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::output(dir, e))?;
    }
    Ok(())
}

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
    let model = load_model(&loaded.mjcf_path)?;
    if let Some(p) = &a.out {
        ensure_parent(p)?;
    }
    let outcome = run_loaded(
        &model,
        &loaded,
        &RunOptions {
            mcap: a.out.as_deref(),
            progress: a.progress,
            stop: Some(&a.stop),
            command_line: command_line(),
            trace: false,
            snapshots: true,
        },
    )?;
    if let Some(p) = &a.metrics {
        write_json(p, &outcome.metrics)?;
    }
    print!("{}", summary_table(&outcome.metrics));
    if let Some(p) = &a.out {
        println!("MCAP: {} ({} messages)", p.display(), outcome.mcap_messages);
    }
    match outcome.stopped {
        Some(e) => Err(e),
        None => Ok(()),
    }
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

pub fn compare(
    scenario: &Path,
    controllers: &[String],
    out_dir: &Path,
    set: &[String],
    progress: bool,
    stop: StopFlag,
) -> Result<()> {
    if controllers.is_empty() {
        return Err(Error::Usage(
            "--controllers: give at least one controller".into(),
        ));
    }
    // Check every name before running anything.
    let mut runs = Vec::new();
    for c in controllers {
        runs.push((c.clone(), load_scenario(scenario, set, Some(c))?));
    }
    let model = load_model(&runs[0].1.mjcf_path)?;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::output(out_dir, e))?;
    let mut all = std::collections::BTreeMap::new();
    let mut traces = Vec::new();
    let mut first_stop = None;
    for (c, loaded) in &runs {
        let mcap = out_dir.join(format!("{c}.mcap"));
        let outcome = run_loaded(
            &model,
            loaded,
            &RunOptions {
                mcap: Some(&mcap),
                progress,
                stop: Some(&stop),
                command_line: command_line(),
                trace: true,
                snapshots: true,
            },
        )?;
        print!("{}", summary_table(&outcome.metrics));
        all.insert(c.clone(), outcome.metrics.clone());
        traces.push((c.clone(), outcome.trace.unwrap_or_default()));
        // Write what we have after every run, so a later failure loses nothing.
        write_json(&out_dir.join("metrics.json"), &all)?;
        if let Some(e) = outcome.stopped {
            first_stop = Some(e);
            break;
        }
    }
    let table = crate::log::report::table_markdown(&all);
    std::fs::write(out_dir.join("table.md"), &table)
        .map_err(|e| Error::output(&out_dir.join("table.md"), e))?;
    crate::log::report::plots(out_dir, &traces, &all).map_err(|e| Error::output(out_dir, e))?;
    println!(
        "wrote {}/{{metrics.json, table.md, *.mcap, *.png}}",
        out_dir.display()
    );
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
}

pub fn snapshot(a: &SnapshotArgs) -> Result<()> {
    let (loaded, model) = match &a.scenario {
        Some(p) => {
            let loaded = load_scenario(p, &a.set, a.controller.as_deref())?;
            let model = load_model(&loaded.mjcf_path)?;
            (Some(loaded), model)
        }
        None => {
            if a.time.is_some() || !a.set.is_empty() || a.controller.is_some() {
                return Err(Error::Usage(
                    "--time, --set and --controller need a scenario".into(),
                ));
            }
            (None, load_model(&default_scene())?)
        }
    };
    let default_sc;
    let sc = match &loaded {
        Some(l) => &l.scenario,
        None => {
            default_sc = Scenario::minimal();
            &default_sc
        }
    };
    let glyphs = cylinder_glyphs(&model, sc)?;
    let mut renderer = Renderer::new(&model, a.width, a.height)?;
    ensure_parent(&a.out)?;
    let img = match (&loaded, a.time) {
        (Some(l), t) => {
            let t = t.unwrap_or(0.0);
            if !(0.0..=l.scenario.duration).contains(&t) {
                return Err(Error::Usage(format!(
                    "--time {t}: allowed range is [0, {}] (the scenario's duration)",
                    l.scenario.duration
                )));
            }
            let mut twin = Twin::new(
                &model,
                &l.scenario,
                &l.scenario.controller.kind,
                &l.path.display().to_string(),
            )?;
            twin.data_mut().forward()?;
            while twin.time() + 0.5 * twin.physics_dt() < t {
                twin.step()?;
            }
            renderer.render(twin.data_mut(), Some(&a.camera), &glyphs)?
        }
        (None, _) => {
            let mut data = Data::new(&model)?;
            data.forward()?;
            renderer.render(&mut data, Some(&a.camera), &glyphs)?
        }
    };
    img.write_png(&a.out)
        .map_err(|e| Error::output(&a.out, e))?;
    println!("wrote {} ({}x{})", a.out.display(), a.width, a.height);
    Ok(())
}

pub fn check(scenario: &Path, set: &[String]) -> Result<()> {
    let loaded = load_scenario(scenario, set, None)?;
    let model = load_model(&loaded.mjcf_path)?;
    let file = loaded.path.display().to_string();
    for c in scenario::CONTROLLERS {
        let mut sc = loaded.scenario.clone();
        sc.controller.kind = c.to_string();
        Twin::new(&model, &sc, c, &file)?;
    }
    println!(
        "{}: ok ({} s, controller {})",
        file, loaded.scenario.duration, loaded.scenario.controller.kind
    );
    Ok(())
}

pub use crate::perf::{bench, sweep, SweepArgs};
