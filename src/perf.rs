//! Speed: `bench`, the full twin against bare `mj_step` of the same model,
//! its own share split into hydraulics, control and bookkeeping, logged and
//! rendered runs, the same at a 2 ms step, and peak memory per phase.
//! (The sweep is in `sweep.rs`; both build on the run helpers in `app.rs`,
//! which import neither.)
//!
//! How the twin's share is split without timers inside the step (which
//! would cost more than some of what they time): the run is recorded once
//! (piston positions and speeds, valve commands) and then
//! - *hydraulics*: the circuit as it was at t = 0 is replayed over the
//!   recorded inputs, `Circuit::advance_with` per step (the same arithmetic on
//!   the same numbers: the replay must end in the twin's final pressures bit
//!   for bit, or the bench fails);
//! - *control*: the twin is run again with controllers that return the
//!   recorded commands (the same trajectory, bit for bit, checked); the
//!   difference of the two runs is the controllers' own cost;
//! - *bookkeeping*: the rest of the step after MuJoCo (the bare step),
//!   hydraulics and control: sample, metrics, ledgers, friction, sensors,
//!   reference, bounds.

use crate::app::{find_shipped, load_model, load_physics_model, load_scenario};
use crate::control::{Command, JointController, Measurement, Reference as PistonRef, Telemetry};
use crate::error::{Error, Result};
use crate::mujoco::{Data, Model};
use crate::output;
use crate::run::{
    run_scenario, Controllers, Machine, Products, Run, RunOptions, Sink, SinkOutput, StopFlag,
};
use crate::scenario::LoadedScenario;
use crate::sim::{CylinderMap, JointIds, Twin};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// What `bench --json` prints. Times are the best of `repetitions`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub scenario: String,
    pub simulated_s: f64,
    pub physics_dt: f64,
    pub repetitions: usize,
    /// Simulated seconds per wall second, full twin on the lean model,
    /// logging off.
    pub realtime_factor: f64,
    /// Wall time of one full twin step, the one `Run` stepping it without
    /// sinks [us].
    pub step_us: f64,
    /// One bare `mj_step` of the lean physics model the twin steps, holding
    /// the front still, contact gating on as in the twin [us].
    pub bare_mj_step_us: f64,
    /// The same with contact gating off (MuJoCo's collision stage every
    /// step) [us].
    pub bare_mj_step_us_ungated: f64,
    /// Bare `mj_step` of the full model (visual geoms included), gating
    /// off: what the twin stepped before the lean model [us].
    pub bare_mj_step_us_full: f64,
    /// step_us - bare_mj_step_us: the twin's own share [us] ...
    pub twin_share_us: f64,
    /// ... of which the hydraulic circuit (replayed `Circuit::advance`) [us],
    pub hydraulics_us: f64,
    /// the controllers (the run minus a run replaying their commands) [us],
    pub control_us: f64,
    /// and the rest: sample, metrics, ledgers, friction, sensors, reference
    /// [us].
    pub bookkeeping_us: f64,
    /// The soil (terrain and cutting: `terrain::Soil::step`) replayed over
    /// the run's bucket poses, per physics step averaged over the run [us]
    /// (0 without soil); the replay ends in the run's soil bit for bit.
    pub soil_us: f64,
    /// Share of the twin's steps whose contact stage was skipped (gated).
    pub contact_stage_skipped: f64,
    /// step_us / bare_mj_step_us.
    pub overhead_ratio: f64,
    /// A whole run without logging through the same path as the logged
    /// ones (`run::run_scenario`: twin built, run, metrics; best wall clock):
    /// the baseline the logged figures compare with.
    pub realtime_factor_unlogged_run: f64,
    /// Full MCAP logging (lean model steps, URDF from the full model),
    /// the MCAP written on its writer thread (the default): wall clock of
    /// the whole run, creating and finishing the file included.
    pub realtime_factor_logged: f64,
    pub step_us_logged: f64,
    /// The same logged runs, simulated s per CPU s of the step loop's own
    /// thread (what logging costs the one core the loop runs on; mean over
    /// the repetitions, where the wall-clock figures take the best) ...
    pub realtime_factor_logged_loop_cpu: f64,
    /// ... and per CPU s of the whole process (writer thread included;
    /// `/proc/self/stat` counts 10 ms ticks: null when no tick was counted).
    pub realtime_factor_logged_process_cpu: f64,
    /// The same with the MCAP written inline on the step loop's thread
    /// (`IMSTWIN_MCAP_WRITER=inline`): what the writer thread buys.
    pub realtime_factor_logged_inline: f64,
    pub mcap_bytes: u64,
    /// The run with MCAP logging and the scenario's snapshots (the README's
    /// main command): simulated s per wall s of the step loop (the render
    /// worker's wait is reported apart) ...
    pub realtime_factor_rendered: f64,
    /// ... and the wall time of that whole run, waiting for the last
    /// picture included [s].
    pub rendered_run_wall_s: f64,
    /// simulated_s / rendered_run_wall_s.
    pub realtime_factor_rendered_wall: f64,
    /// The unlogged twin and the bare lean step at a 2 ms physics step
    /// (control period and hydraulic sub-step unchanged).
    pub realtime_factor_2ms: f64,
    pub step_us_2ms: f64,
    pub bare_mj_step_us_2ms: f64,
    pub realtime_factor_logged_2ms: f64,
    /// Peak resident memory [MB] (VmHWM, reset between phases through
    /// /proc/self/clear_refs where the kernel allows): unlogged runs, logged
    /// runs, the rendered run.
    pub peak_rss_mb_unlogged: f64,
    pub peak_rss_mb_logged: f64,
    pub peak_rss_mb_rendered: f64,
    /// Whether the phases' peaks could be reset (else each is the process's
    /// peak so far).
    pub peak_rss_reset: bool,
    /// The largest peak of the bench [MB]: the process' peak so far.
    pub peak_rss_mb: f64,
    /// One snapshot PNG: the first (OSMesa/llvmpipe context included) and a
    /// later one [ms].
    pub snapshot_first_ms: f64,
    pub snapshot_ms: f64,
    /// The bare lean gated step measured again at the bench's start and at
    /// its end [us], and the spread of the three (start, middle, end):
    /// max / min - 1. Nothing of ours changes between them, so a spread
    /// above [`HOST_DRIFT_WARN`] means the host under the machine was not
    /// quiet and the figures are not comparable with each other.
    pub bare_mj_step_us_start: f64,
    pub bare_mj_step_us_end: f64,
    pub host_drift: f64,
    pub machine: String,
    /// The 1-minute load average before the bench (a busy machine slows
    /// every figure).
    pub load_average_1min: f64,
}

/// CPU time this thread has run [s] (`/proc/thread-self/schedstat`, ns).
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|t| t.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// CPU time of the whole process, every thread, user + system [s]
/// (`/proc/self/stat`, clock ticks of 1/100 s).
fn process_cpu_s() -> f64 {
    let Ok(t) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name in parentheses: utime and stime are
    // fields 14 and 15, i.e. 12 and 13 after ")".
    let rest = t.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|x| x.parse().ok())
        .collect();
    if f.len() == 2 {
        (f[0] + f[1]) / 100.0
    } else {
        f64::NAN
    }
}

/// Runs `f` with `IMSTWIN_MCAP_WRITER` set to `mode`, then restores the
/// variable. The bench is single-threaded between its measurements (every
/// writer thread of an earlier run has been joined), so no thread reads
/// the environment while it changes.
fn with_writer_mode<T>(mode: &str, f: impl FnOnce() -> T) -> T {
    const VAR: &str = "IMSTWIN_MCAP_WRITER";
    let before = std::env::var_os(VAR);
    std::env::set_var(VAR, mode);
    let out = f();
    match before {
        Some(v) => std::env::set_var(VAR, v),
        None => std::env::remove_var(VAR),
    }
    out
}

/// Spread of the bare step over the bench above which it warns.
pub const HOST_DRIFT_WARN: f64 = 0.10;

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}

/// Reset the peak resident set size (Linux: "5" into clear_refs).
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    format!("{cpu}, {cores} cores")
}

/// A controller that returns recorded commands, one per call, in order
/// (the control share's replay).
struct Replay {
    commands: std::vec::IntoIter<Command>,
}

impl JointController for Replay {
    fn update(&mut self, _m: &Measurement, _r: &PistonRef) -> Command {
        self.commands
            .next()
            .unwrap_or(Command { u_a: 0.0, u_b: 0.0 })
    }
    fn telemetry(&self) -> Telemetry {
        Telemetry::default()
    }
    fn funnel_violations(&self) -> u64 {
        0
    }
    fn name(&self) -> &'static str {
        "replay"
    }
}

/// What one recorded unlogged run gives the split.
struct Recording {
    /// The actuated joints, in the machine's order (the order of the
    /// per-joint entries below).
    joints: Vec<String>,
    /// The soil at t = 0 and, per step, the time and bucket pose it got.
    soil0: Option<crate::terrain::Soil>,
    soil_poses: Vec<(f64, crate::terrain::BucketPose)>,
    /// The soil at the end: bucket and terrain mass [kg], terrain revision.
    soil_final: Option<(f64, f64, u64)>,
    /// Per step, per joint: piston position, speed [m, m/s].
    pistons: Vec<(f64, f64)>,
    /// Per tick step: the step index; per joint the command.
    ticks: Vec<u64>,
    commands: Vec<Command>,
    circuit0: crate::hydraulics::Circuit,
    final_pressures: Vec<(f64, f64)>,
    /// Piston positions after the last step [m] (the staggered coupling's
    /// last interval ends there).
    final_x: Vec<f64>,
    final_qpos: Vec<f64>,
    gated: (u64, u64),
    /// The scenario's coupling (the replay displaces the chambers as the run did).
    coupling: crate::scenario::Coupling,
}

/// Wall time [s] of `twin`'s run to its end (`steps` steps) on the one
/// [`Run`], without sinks: the step as every command steps it. `check`
/// gets the twin after its last step.
fn twin_run(
    twin: Twin,
    steps: u64,
    stop: &StopFlag,
    check: impl FnOnce(&Twin) -> Result<()>,
) -> Result<f64> {
    let mut run = Run::start(twin, Vec::new(), "bench", Some(stop), None);
    debug_assert_eq!(run.steps(), steps);
    let t0 = Instant::now();
    run.to_end();
    let wall = t0.elapsed().as_secs_f64();
    match run.stopped() {
        None => {}
        Some(Error::Interrupted { .. }) => {
            return Err(Error::Stopped(
                "bench stopped before its figures were complete; nothing printed".into(),
            ))
        }
        Some(_) => {
            // The twin's own failure, as the step returned it.
            let e = run.finish().stopped;
            return Err(e.unwrap_or_else(|| Error::Stopped("bench: the twin failed".into())));
        }
    }
    check(run.twin())?;
    Ok(wall)
}

/// Per step and joint the piston position and speed, the tick steps, per
/// tick and joint the command, and per step the soil's time and bucket
/// pose: what the replays need of a run.
#[derive(Default)]
struct RecordingSink {
    pistons: Vec<(f64, f64)>,
    ticks: Vec<u64>,
    commands: Vec<Command>,
    soil_poses: Vec<(f64, crate::terrain::BucketPose)>,
}

impl Sink for RecordingSink {
    fn name(&self) -> &'static str {
        "bench recording"
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        let s = twin.sample();
        for j in &s.joints {
            self.pistons.push((j.x_m, j.v_m_s));
        }
        if s.control_tick {
            self.ticks.push(twin.step_index() - 1);
            self.commands.extend(s.joints.iter().map(|j| j.command));
        }
        if let Some(p) = twin.soil_pose() {
            self.soil_poses.push(p);
        }
        Ok(())
    }

    fn finish(
        &mut self,
        _metrics: &crate::sim::Metrics,
        _products: &Products,
    ) -> Result<SinkOutput> {
        Ok(SinkOutput::None)
    }
}

fn record_run(
    lean: &Model,
    loaded: &LoadedScenario,
    steps: u64,
    stop: &StopFlag,
) -> Result<Recording> {
    let sc = &loaded.scenario;
    let file = loaded.path.display().to_string();
    let twin = Twin::new(lean, sc, &sc.controller.kind, &file)?;
    let circuit0 = twin.circuit().clone();
    let soil0 = twin.soil().cloned();
    let coupling = sc.sim.coupling;
    let mut rec = RecordingSink::default();
    let mut run = Run::start(
        twin,
        vec![Box::new(&mut rec)],
        &loaded.stem(),
        Some(stop),
        None,
    );
    run.to_end();
    if let Some(e) = run.stopped() {
        return Err(match e {
            Error::Interrupted { .. } => Error::Stopped(
                "bench stopped before its figures were complete; nothing printed".into(),
            ),
            other => Error::Numerical {
                time: run.twin().time(),
                message: other.to_string(),
            },
        });
    }
    debug_assert_eq!(run.twin().step_index(), steps);
    let twin = run.twin();
    let n = twin.joints().len();
    let final_pressures = (0..n)
        .map(|j| {
            let s = twin.circuit().actuator_state(j);
            (s.p_a_pa, s.p_b_pa)
        })
        .collect();
    let final_x = twin.piston_positions().to_vec();
    let final_qpos = twin.data().qpos().to_vec();
    let joints = twin.joints().iter().map(|j| j.name.clone()).collect();
    let gated = twin.data().contact_gating_counts().unwrap_or((0, 0));
    let soil_final = twin
        .soil()
        .map(|s| (s.bucket_kg(), s.grid().mass_kg(), s.grid().revision));
    drop(run);
    let RecordingSink {
        pistons,
        ticks,
        commands,
        soil_poses,
    } = rec;
    Ok(Recording {
        joints,
        soil0,
        soil_poses,
        soil_final,
        pistons,
        ticks,
        commands,
        circuit0,
        final_pressures,
        final_x,
        final_qpos,
        gated,
        coupling,
    })
}

/// The circuit replayed over the recording; wall time [s].
fn replay_hydraulics(rec: &Recording, dt: f64, n: usize) -> Result<f64> {
    let mut c = rec.circuit0.clone();
    let steps = rec.pistons.len() / n.max(1);
    let mut x = vec![0.0; n];
    let mut v = vec![0.0; n];
    let mut v_disp = vec![0.0; n];
    let mut f = vec![0.0; n];
    let mut tick = 0;
    let t0 = Instant::now();
    for k in 0..steps {
        if tick < rec.ticks.len() && rec.ticks[tick] == k as u64 {
            for j in 0..n {
                let cmd = rec.commands[tick * n + j];
                c.set_command(j, cmd.u_a, cmd.u_b);
            }
            tick += 1;
        }
        if rec.coupling.trails() {
            // The interval [t_k, t_k+1] MuJoCo took, as the twin displaces it.
            for j in 0..n {
                x[j] = rec.pistons[k * n + j].0;
                let end = if k + 1 < steps {
                    rec.pistons[(k + 1) * n + j].0
                } else {
                    rec.final_x[j]
                };
                v_disp[j] = (end - x[j]) / dt;
            }
            c.advance_with(dt, &x, &v_disp, &v_disp, &mut f);
        } else {
            for j in 0..n {
                let prev = (k > 0).then(|| rec.pistons[(k - 1) * n + j].1);
                (x[j], v[j]) = rec.pistons[k * n + j];
                v_disp[j] = rec.coupling.displacement_m_s(v[j], prev);
            }
            c.advance_with(dt, &x, &v, &v_disp, &mut f);
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    std::hint::black_box(&f);
    for (j, &(pa, pb)) in rec.final_pressures.iter().enumerate() {
        let s = c.actuator_state(j);
        if s.p_a_pa.to_bits() != pa.to_bits() || s.p_b_pa.to_bits() != pb.to_bits() {
            return Err(Error::Numerical {
                time: steps as f64 * dt,
                message: "bench: the hydraulic replay left other pressures than the run".into(),
            });
        }
    }
    Ok(wall)
}

/// The soil replayed over the recorded bucket poses; wall [s] (0 without
/// soil). The replay must end where the run's soil did, bit for bit.
fn replay_soil(rec: &Recording, dt: f64) -> Result<f64> {
    let Some(soil0) = &rec.soil0 else {
        return Ok(0.0);
    };
    let mut soil = soil0.clone();
    let mut sink = [0.0; 3];
    let t0 = Instant::now();
    for (t, pose) in &rec.soil_poses {
        let f = soil.step(*t, dt, pose);
        sink[0] += f[0];
    }
    let wall = t0.elapsed().as_secs_f64();
    std::hint::black_box(&sink);
    let got = (
        soil.bucket_kg(),
        soil.grid().mass_kg(),
        soil.grid().revision,
    );
    if let Some(want) = rec.soil_final {
        if got.0.to_bits() != want.0.to_bits()
            || got.1.to_bits() != want.1.to_bits()
            || got.2 != want.2
        {
            return Err(Error::Numerical {
                time: rec.soil_poses.last().map_or(0.0, |p| p.0),
                message: "bench: the soil replay left another terrain than the run".into(),
            });
        }
    }
    Ok(wall)
}

/// The twin with controllers that replay the recorded commands; wall [s].
fn replay_control(
    lean: &Model,
    loaded: &LoadedScenario,
    rec: &Recording,
    steps: u64,
    stop: &StopFlag,
) -> Result<f64> {
    let sc = &loaded.scenario;
    let file = loaded.path.display().to_string();
    let n = rec.final_pressures.len();
    let mut factory = |s: &crate::registry::Setup| {
        let j = rec
            .joints
            .iter()
            .position(|name| name == s.joint)
            .ok_or_else(|| format!("bench replay: unknown joint {}", s.joint))?;
        let commands: Vec<Command> = rec.commands.iter().skip(j).step_by(n).copied().collect();
        Ok(Box::new(Replay {
            commands: commands.into_iter(),
        }) as Box<dyn JointController>)
    };
    let twin = Twin::with_controllers(lean, sc, &sc.controller.kind, &file, &mut factory)?;
    twin_run(twin, steps, stop, |twin| {
        if twin.data().qpos() != rec.final_qpos.as_slice() {
            return Err(Error::Numerical {
                time: twin.time(),
                message: "bench: the run replaying the commands left the run's trajectory".into(),
            });
        }
        Ok(())
    })
}

/// Bare `mj_step` [us] of `model` at `dt`, holding the front still with
/// constant gravity-balancing forces so it does the same kind of work.
fn bare_step_us(
    model: &Model,
    dt: f64,
    steps: u64,
    reps: usize,
    gating: bool,
    stop: &StopFlag,
) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let mut d = Data::with_private_model(model)?;
        d.private_model_mut()?.set_timestep(dt);
        d.set_contact_gating(gating);
        d.forward()?;
        let ids: Vec<JointIds> = crate::sim::discover_joints(d.model(), "the bench's model")?;
        for id in &ids {
            // four-bar: the holding force through the chain (the bucket
            // tendon spans the side link, not the bucket hinge).
            let f = CylinderMap::build(d.model(), id, 181)?.holding_force_n(&d, id);
            d.ctrl_mut()[id.actuator] = f;
        }
        let t0 = Instant::now();
        for k in 0..steps {
            if k % 4096 == 0 && stop.load(Ordering::Relaxed) {
                return Err(Error::Stopped(
                    "bench stopped before its figures were complete; nothing printed".into(),
                ));
            }
            d.step()?;
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    Ok(best / steps as f64 * 1e6)
}

/// Best wall time [s] of `reps` runs through `run::run_scenario`.
fn timed_runs(
    lean: &Model,
    full: &Model,
    loaded: &LoadedScenario,
    opts: &RunOptions,
    reps: usize,
) -> Result<(f64, f64)> {
    let mut best = f64::INFINITY;
    let mut loop_rtf = 0.0f64;
    for _ in 0..reps {
        let t0 = Instant::now();
        let machine = Machine {
            physics: lean,
            full,
        };
        let out = run_scenario(&machine, loaded, opts, Controllers::Registry);
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                if let Some(p) = opts.mcap {
                    let _ = std::fs::remove_file(p);
                }
                return Err(e);
            }
        };
        if let Some(e) = out.stopped.or(out.write_error) {
            if let Some(p) = opts.mcap {
                let _ = std::fs::remove_file(p);
                let _ = std::fs::remove_file(output::partial_path(p));
            }
            return Err(e);
        }
        best = best.min(t0.elapsed().as_secs_f64());
        loop_rtf = loop_rtf.max(out.metrics.realtime_factor);
    }
    Ok((best, loop_rtf))
}

pub fn bench(scenario: Option<PathBuf>, reps: usize, json: bool, stop: StopFlag) -> Result<()> {
    let path = match scenario {
        Some(p) => p,
        None => find_shipped("scenarios/flat-ground.toml")?,
    };
    if reps == 0 {
        return Err(Error::Usage("--reps 0: allowed range is [1, ...)".into()));
    }
    let load_average_1min = load_average();
    // SIGINT/SIGTERM end the bench between (and inside) its measurements;
    // nothing is printed for an unfinished bench.
    let check_stop = || -> Result<()> {
        if stop.load(Ordering::Relaxed) {
            Err(Error::Stopped(
                "bench stopped before its figures were complete; nothing printed".into(),
            ))
        } else {
            Ok(())
        }
    };
    let loaded = load_scenario(&path, &[], None)?;
    let full = load_model(&loaded.mjcf_path)?;
    let lean = load_physics_model(&loaded.mjcf_path)?;
    crate::app::check_model(&full, &loaded)?;
    let sc = &loaded.scenario;
    let dt = sc.sim.physics_dt;
    let steps = (sc.duration / dt).round() as u64;
    let quiet = |mcap| RunOptions {
        mcap,
        progress: false,
        stop: Some(&stop),
        command_line: "imstwin bench".into(),
        trace: false,
        snapshots: false,
        log: Default::default(),
        realtime: false,
    };
    let peak_rss_reset = reset_peak_rss();
    // The host check: the bare step now, again in the middle and at the end.
    let bare_us_start = bare_step_us(&lean, dt, steps, reps, true, &stop)?;

    // The twin, logging off (plain runs; the recorded run below fills its
    // vectors inside the loop, so it is not the one reported).
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        check_stop()?;
        let file = loaded.path.display().to_string();
        let twin = Twin::new(&lean, sc, &sc.controller.kind, &file)?;
        let wall = twin_run(twin, steps, &stop, |_| Ok(()))?;
        best = best.min(wall);
    }
    let step_us = best / steps as f64 * 1e6;
    check_stop()?;
    let rec = record_run(&lean, &loaded, steps, &stop)?;
    let n = rec.final_pressures.len();
    let mut hyd_best = f64::INFINITY;
    let mut replay_best = f64::INFINITY;
    let mut soil_best = f64::INFINITY;
    for _ in 0..reps {
        check_stop()?;
        hyd_best = hyd_best.min(replay_hydraulics(&rec, dt, n)?);
        soil_best = soil_best.min(replay_soil(&rec, dt)?);
        replay_best = replay_best.min(replay_control(&lean, &loaded, &rec, steps, &stop)?);
    }
    let hydraulics_us = hyd_best / steps as f64 * 1e6;
    let soil_us = soil_best / steps as f64 * 1e6;
    let control_us = ((best - replay_best) / steps as f64 * 1e6).max(0.0);
    let contact_stage_skipped = if rec.gated.0 > 0 {
        rec.gated.1 as f64 / rec.gated.0 as f64
    } else {
        0.0
    };

    let bare_us = bare_step_us(&lean, dt, steps, reps, true, &stop)?;
    let bare_us_ungated = bare_step_us(&lean, dt, steps, reps, false, &stop)?;
    let bare_us_full = bare_step_us(&full, dt, steps, reps, false, &stop)?;
    let peak_rss_mb_unlogged = peak_rss_mb();

    // A whole unlogged run, then full MCAP logging (every channel; the
    // snapshots are timed apart).
    let (unlogged_run_best, _) = timed_runs(&lean, &full, &loaded, &quiet(None), reps)?;
    check_stop()?;
    reset_peak_rss();
    let tmp = std::env::temp_dir().join(format!("imstwin-bench-{}.mcap", std::process::id()));
    let (loop_cpu0, process_cpu0) = (thread_cpu_s(), process_cpu_s());
    let (logged_best, _) = with_writer_mode("thread", || {
        timed_runs(&lean, &full, &loaded, &quiet(Some(&tmp)), reps)
    })?;
    let loop_cpu = (thread_cpu_s() - loop_cpu0) / reps as f64;
    let process_cpu = (process_cpu_s() - process_cpu0) / reps as f64;
    let mcap_bytes = std::fs::metadata(&tmp).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_file(&tmp);
    let peak_rss_mb_logged = peak_rss_mb();
    check_stop()?;
    let (logged_inline_best, _) = with_writer_mode("inline", || {
        timed_runs(&lean, &full, &loaded, &quiet(Some(&tmp)), reps)
    })?;
    let _ = std::fs::remove_file(&tmp);

    // The same at a 2 ms physics step.
    check_stop()?;
    let loaded2 = load_scenario(&path, &["sim.physics_dt=0.002".to_string()], None)?;
    let steps2 = (loaded2.scenario.duration / 0.002).round() as u64;
    let mut best2 = f64::INFINITY;
    for _ in 0..reps {
        check_stop()?;
        let file = loaded2.path.display().to_string();
        let twin = Twin::new(&lean, &loaded2.scenario, &sc.controller.kind, &file)?;
        let wall = twin_run(twin, steps2, &stop, |_| Ok(()))?;
        best2 = best2.min(wall);
    }
    let bare_us_2ms = bare_step_us(&lean, 0.002, steps2, reps, true, &stop)?;
    let (logged2_best, _) = with_writer_mode("thread", || {
        timed_runs(&lean, &full, &loaded2, &quiet(Some(&tmp)), reps)
    })?;
    let _ = std::fs::remove_file(&tmp);

    // The README's main command (MCAP and snapshots), once.
    check_stop()?;
    reset_peak_rss();
    let (rendered_run_wall_s, realtime_factor_rendered) = {
        let mut opts = quiet(Some(&tmp));
        opts.snapshots = true;
        let r = timed_runs(&lean, &full, &loaded, &opts, 1);
        let _ = std::fs::remove_file(&tmp);
        r?
    };
    let peak_rss_mb_rendered = peak_rss_mb();

    check_stop()?;
    // One snapshot: the first (context creation included) and the next.
    let (snapshot_first_ms, snapshot_ms) = {
        let glyphs = crate::app::cylinder_glyphs(&full, &loaded.mjcf_path, sc)?;
        let t0 = Instant::now();
        let mut r =
            crate::mujoco::render::Renderer::new(&full, sc.snapshots.width, sc.snapshots.height)?;
        let mut d = Data::new(&full)?;
        d.forward()?;
        r.render(&mut d, Some(&sc.snapshots.camera), &glyphs)?
            .encode_png()?;
        let first = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        r.render(&mut d, Some(&sc.snapshots.camera), &glyphs)?
            .encode_png()?;
        (first, t1.elapsed().as_secs_f64() * 1e3)
    };

    check_stop()?;
    let bare_us_end = bare_step_us(&lean, dt, steps, reps, true, &stop)?;
    let bares = [bare_us_start, bare_us, bare_us_end];
    let host_drift = bares.iter().cloned().fold(f64::MIN, f64::max)
        / bares.iter().cloned().fold(f64::MAX, f64::min)
        - 1.0;
    let twin_share_us = step_us - bare_us;
    let report = BenchReport {
        scenario: path.display().to_string(),
        simulated_s: sc.duration,
        physics_dt: dt,
        repetitions: reps,
        realtime_factor: sc.duration / best,
        step_us,
        bare_mj_step_us: bare_us,
        bare_mj_step_us_ungated: bare_us_ungated,
        bare_mj_step_us_full: bare_us_full,
        twin_share_us,
        hydraulics_us,
        control_us,
        bookkeeping_us: twin_share_us - hydraulics_us - control_us,
        soil_us,
        contact_stage_skipped,
        overhead_ratio: step_us / bare_us,
        realtime_factor_unlogged_run: sc.duration / unlogged_run_best,
        realtime_factor_logged: sc.duration / logged_best,
        step_us_logged: logged_best / steps as f64 * 1e6,
        realtime_factor_logged_loop_cpu: sc.duration / loop_cpu,
        // Ticks of 10 ms: a bench too short to count one reports null.
        realtime_factor_logged_process_cpu: if process_cpu > 0.0 {
            sc.duration / process_cpu
        } else {
            f64::NAN
        },
        realtime_factor_logged_inline: sc.duration / logged_inline_best,
        mcap_bytes,
        realtime_factor_rendered,
        rendered_run_wall_s,
        realtime_factor_rendered_wall: sc.duration / rendered_run_wall_s,
        realtime_factor_2ms: loaded2.scenario.duration / best2,
        step_us_2ms: best2 / steps2 as f64 * 1e6,
        bare_mj_step_us_2ms: bare_us_2ms,
        realtime_factor_logged_2ms: loaded2.scenario.duration / logged2_best,
        peak_rss_mb_unlogged,
        peak_rss_mb_logged,
        peak_rss_mb_rendered,
        peak_rss_reset,
        peak_rss_mb: peak_rss_mb_unlogged
            .max(peak_rss_mb_logged)
            .max(peak_rss_mb_rendered)
            .max(peak_rss_mb()),
        snapshot_first_ms,
        snapshot_ms,
        bare_mj_step_us_start: bare_us_start,
        bare_mj_step_us_end: bare_us_end,
        host_drift,
        machine: machine(),
        load_average_1min,
    };
    check_stop()?;
    if report.host_drift > HOST_DRIFT_WARN {
        output::eprint(&format!(
            "warning: the bare mj_step moved by {:.0} % during the bench ({:.2} / {:.2} / {:.2} us at \
             its start, middle and end): the host was not quiet, these figures are not comparable; \
             run it again\n",
            report.host_drift * 100.0,
            bare_us_start,
            bare_us,
            bare_us_end
        ));
    }
    if json {
        output::print(&format!(
            "{}\n",
            serde_json::to_string_pretty(&report).map_err(|e| Error::Usage(e.to_string()))?
        ))?;
    } else {
        output::print(&format!(
            "{}: {:.0}x real time ({:.2} us/step: bare lean mj_step {:.2} (ungated {:.2}, full model {:.2}), \
             hydraulics {:.2}, control {:.2}, bookkeeping {:.2}; soil {:.3}), logged {:.0}x (loop thread's CPU {:.0}x, \
             process CPU {:.0}x; inline writer {:.0}x), with snapshots {:.0}x \
             ({:.2} s wall); at 2 ms: {:.0}x ({:.0}x logged); peak RSS {:.1} MB unlogged, {:.1} logged, \
             {:.1} rendered ({}, load {:.2})\n",
            report.scenario,
            report.realtime_factor,
            report.step_us,
            report.bare_mj_step_us,
            report.bare_mj_step_us_ungated,
            report.bare_mj_step_us_full,
            report.hydraulics_us,
            report.control_us,
            report.bookkeeping_us,
            report.soil_us,
            report.realtime_factor_logged,
            report.realtime_factor_logged_loop_cpu,
            report.realtime_factor_logged_process_cpu,
            report.realtime_factor_logged_inline,
            report.realtime_factor_rendered,
            report.rendered_run_wall_s,
            report.realtime_factor_2ms,
            report.realtime_factor_logged_2ms,
            report.peak_rss_mb_unlogged,
            report.peak_rss_mb_logged,
            report.peak_rss_mb_rendered,
            report.machine,
            report.load_average_1min,
        ))?;
    }
    Ok(())
}
