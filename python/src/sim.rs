//! `imstwin.Sim`'s compiled part: one episode of a scenario under an
//! outside agent. The twin steps in Rust up to each control tick, stops
//! after its sensors are sampled (`Twin::begin_tick`), hands the
//! measurements to Python, and finishes the tick's step with the agent's
//! commands (`Twin::apply_commands`): exactly the built-in controller's
//! path, with the commands from Python.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use imstwin::app;
use imstwin::control::{Command, JointController, Measurement, Reference, Telemetry};
use imstwin::error::Error;
use imstwin::hydraulics::P_ATM;
use imstwin::mujoco::render::{RenderSpec, RenderWorker};
use imstwin::mujoco::Model;
use imstwin::output;
use imstwin::registry::Setup;
use imstwin::run::{cylinder_glyphs, RecorderSink, Run, Sink};
use imstwin::scenario::LoadedScenario;
use imstwin::sim::bounds;
use imstwin::sim::Twin;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{check_output, json_to_py, load, telemetry_from_dict, to_py_err};

/// The episode runs, ended at the scenario's end, or failed.
const RUNNING: u8 = 0;
const TRUNCATED: u8 = 1;
const FAILED: u8 = 2;
/// After `close()`: no more steps.
const CLOSED: u8 = 3;

/// Per joint in the observation: the measurement's fields, then the
/// piston reference's.
const OBS_FIELDS: [&str; 8] = [
    "t",
    "position_m",
    "p_a_pa",
    "p_b_pa",
    "p_s_pa",
    "ref_position_m",
    "ref_velocity_m_s",
    "ref_accel_m_s2",
];
/// The privileged state: these first, then `TRUTH_JOINT` per joint.
const TRUTH_GLOBAL: [&str; 7] = [
    "t_s",
    "supply_pressure_pa",
    "pump_energy_j",
    "useful_work_j",
    "throttle_loss_j",
    "relief_loss_j",
    "payload_kg",
];
const TRUTH_JOINT: [&str; 15] = [
    "q_rad",
    "qd_rad_s",
    "q_ref_rad",
    "qd_ref_rad_s",
    "x_m",
    "v_m_s",
    "x_ref_m",
    "v_ref_m_s",
    "p_a_pa",
    "p_b_pa",
    "spool_a",
    "spool_b",
    "flow_a_m3_s",
    "flow_b_m3_s",
    "force_n",
];

/// The agent's place among the twin's controllers: never asked for a
/// command (the Sim applies the agent's), it reports the telemetry the
/// agent gave last to the metrics.
struct Agent {
    last: Arc<Mutex<Telemetry>>,
}

impl JointController for Agent {
    fn update(&mut self, _m: &Measurement, _r: &Reference) -> Command {
        Command::default()
    }
    fn telemetry(&self) -> Telemetry {
        *self.last.lock().unwrap_or_else(|p| p.into_inner())
    }
    fn funnel_violations(&self) -> u64 {
        self.telemetry().funnel_violations
    }
    fn name(&self) -> &'static str {
        "python-agent"
    }
}

struct Inner {
    /// What the Sim was made of (path, text, name, overrides), to reload
    /// with an episode's own overrides.
    source: (Option<PathBuf>, Option<String>, String, Vec<String>),
    /// The scenario with the Sim's overrides (the episodes' default).
    base: LoadedScenario,
    /// The full model: the URDF's geometry in the episode logs.
    model: Model,
    /// The lean model of the same MJCF the twin steps (no visual geoms),
    /// as `imstwin run` does: same physics, metrics bit for bit.
    physics: Model,
    /// The current episode's scenario (`base`, or it with the episode's
    /// overrides).
    loaded: LoadedScenario,
    agent: String,
    /// The picture maker of `render`, started at the first picture.
    render: Option<RenderWorker>,
    joints: Vec<String>,
    steps: u64,
    /// The episode: the library's run of the twin, its MCAP a sink.
    run: Option<Run<'static>>,
    /// The episode's outputs are not finished yet.
    open: bool,
    status: u8,
    failure: Option<String>,
    slots: Vec<Arc<Mutex<Telemetry>>>,
    nominal: Vec<serde_json::Value>,
    commands: Vec<Command>,
    telemetry: Vec<Telemetry>,
    out: Option<String>,
    episode: u64,
    command_line: String,
    /// The Gymnasium env's view (`set_env_bounds`): the observation's
    /// bounds, and the energy ledger at the last observation.
    env: Option<EnvView>,
}

/// What the Gymnasium env's observation and info need beyond the Sim's.
struct EnvView {
    low: Vec<f64>,
    high: Vec<f64>,
    last_pump_j: f64,
    last_throttle_j: f64,
}

impl Drop for Inner {
    /// An episode's MCAP is finished (marked interrupted) when the Sim goes
    /// away mid-episode, e.g. after an exception in the agent's loop.
    fn drop(&mut self) {
        self.finish_episode(None);
    }
}

/// One scenario under an outside agent, an episode per `reset`.
#[pyclass(module = "imstwin._core")]
pub(crate) struct SimCore {
    inner: Mutex<Inner>,
}

/// The Sim's state. Never waited for: a thread blocked here would hold the
/// GIL that the stepping thread needs back (deadlock).
fn lock(m: &Mutex<Inner>) -> PyResult<std::sync::MutexGuard<'_, Inner>> {
    match m.try_lock() {
        Ok(g) => Ok(g),
        Err(std::sync::TryLockError::Poisoned(p)) => Ok(p.into_inner()),
        Err(std::sync::TryLockError::WouldBlock) => Err(PyRuntimeError::new_err(
            "Sim: in use by another thread (a Sim steps one episode from one thread at a time)",
        )),
    }
}

/// `(status, observation, privileged state)` after a reset or a step.
type StepOut = (u8, Vec<f64>, Vec<f64>);

impl Inner {
    fn run(&mut self) -> PyResult<&mut Run<'static>> {
        self.run
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("Sim: call reset(seed) before step"))
    }

    /// Step up to the next control tick (or the scenario's end) and begin
    /// it: the sensors sampled, the commands awaited.
    fn advance(&mut self) -> Result<u8, Error> {
        let steps = self.steps;
        let Some(run) = self.run.as_mut() else {
            return Ok(FAILED);
        };
        while run.twin().step_index() < steps && !run.twin().tick_next() {
            run.step()?;
        }
        // At the end too: the final observation is the sensors at t = duration.
        run.begin_tick()?;
        Ok(if run.twin().step_index() >= steps {
            TRUNCATED
        } else {
            RUNNING
        })
    }

    /// The end of a step: a numerical failure ends the episode; then the
    /// episode's outputs are finished when it ended.
    fn settle(&mut self, r: Result<u8, Error>) -> PyResult<u8> {
        let mut stopped = None;
        self.status = match r {
            Ok(s) => s,
            Err(e @ Error::Numerical { .. }) | Err(e @ Error::Mujoco(_)) => {
                self.failure = Some(e.to_string());
                stopped = Some(e);
                FAILED
            }
            Err(e) => return Err(to_py_err(e)),
        };
        if self.status != RUNNING {
            self.finish_episode(stopped);
        }
        Ok(self.status)
    }

    fn metrics(&self) -> PyResult<imstwin::sim::Metrics> {
        let run = self
            .run
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("Sim: no episode yet: call reset(seed)"))?;
        Ok(run.metrics())
    }

    /// End the episode and finish its outputs (the MCAP renamed from
    /// `.partial`), once: `stopped` says why it ended early; `None` for an
    /// episode still running means it was cut short (a reset, a close, the
    /// Sim dropped): interrupted. What an output lacks is said on stderr.
    fn finish_episode(&mut self, stopped: Option<Error>) {
        if !self.open {
            return;
        }
        self.open = false;
        let Some(run) = self.run.as_mut() else {
            return;
        };
        let stopped = match (stopped, self.status) {
            (Some(e), _) => Some(e),
            (None, RUNNING) => Some(Error::Interrupted {
                time: run.twin().time(),
            }),
            (None, _) => None,
        };
        run.end(stopped);
        let outcome = run.finish_outputs();
        outcome.print_warnings();
        if let Some(e) = &outcome.write_error {
            output::eprint(&format!(
                "imstwin: writing the episode's MCAP failed: {e}; the episode's metrics say so\n"
            ));
        }
    }

    /// Check an agent's commands (and telemetry) and hold them for the
    /// step.
    fn prepare_step(
        &mut self,
        commands: &[f64],
        telemetry: Option<&[Option<Bound<'_, PyDict>>]>,
    ) -> PyResult<()> {
        self.run()?;
        let n = self.joints.len();
        if self.status != RUNNING {
            return Err(PyRuntimeError::new_err(format!(
                "Sim.step: the episode is over ({}): call reset(seed)",
                match (&self.failure, self.status) {
                    (Some(f), _) => format!("failed: {f}"),
                    (None, CLOSED) => "closed".into(),
                    (None, _) => "truncated at the scenario's end".into(),
                }
            )));
        }
        if commands.len() != 2 * n {
            return Err(PyValueError::new_err(format!(
                "commands: {} numbers given; allowed: {} ([u_a, u_b] per joint, in the order {}), each in [-1, 1]",
                commands.len(),
                2 * n,
                self.joints.join(", ")
            )));
        }
        for (j, c) in self.commands.iter_mut().enumerate() {
            *c = Command {
                u_a: commands[2 * j],
                u_b: commands[2 * j + 1],
            };
        }
        if let Some(tel) = telemetry {
            if tel.len() != n {
                return Err(PyValueError::new_err(format!(
                    "telemetry: {} entries given; allowed: {n} (a dict or None per joint)",
                    tel.len()
                )));
            }
            for (j, d) in tel.iter().enumerate() {
                if let Some(d) = d {
                    let t = telemetry_from_dict(d, &self.joints[j])?;
                    self.telemetry[j] = t;
                    *self.slots[j].lock().unwrap_or_else(|p| p.into_inner()) = t;
                }
            }
        }
        Ok(())
    }

    /// The held commands applied for one control period (no Python in it).
    fn step_physics(&mut self) -> Result<u8, Error> {
        let Some(run) = self.run.as_mut() else {
            return Ok(FAILED);
        };
        run.apply_commands(&self.commands, &self.telemetry)?;
        self.advance()
    }

    /// A picture of the twin now (the full model, the scenario's camera and
    /// picture size, the cylinders and the scene's overlay), as RGB rows
    /// top-down: the OSMesa renderer of the snapshots, on its own thread.
    fn render_rgb(&mut self) -> Result<(u32, u32, Vec<u8>), String> {
        let sc = &self.loaded.scenario;
        if self.render.is_none() {
            let cylinders = cylinder_glyphs(&self.model, &self.loaded.mjcf_path, sc)
                .map_err(|e| e.to_string())?;
            let (ow, oh) = self.model.offscreen_size();
            let (w, h) = (sc.snapshots.width, sc.snapshots.height);
            if w == 0 || h == 0 || w > ow || h > oh {
                return Err(format!(
                    "snapshots.width/height = {w}x{h}: allowed 1x1 .. {ow}x{oh}, the model's offscreen buffer"
                ));
            }
            let spec = RenderSpec {
                mjcf: self.loaded.mjcf_path.clone(),
                width: w,
                height: h,
                camera: Some(sc.snapshots.camera.clone()),
                cylinders,
            };
            self.render = Some(RenderWorker::spawn(spec).map_err(|e| e.to_string())?);
        }
        let run = self
            .run
            .as_ref()
            .ok_or("Sim.render: call reset(seed) first")?;
        let twin = run.twin();
        let overlay = match twin.scene_setup() {
            Ok(setup) => imstwin::sim::sample::render_overlay(&setup, twin.sample()),
            Err(_) => Default::default(),
        };
        let worker = self.render.as_mut().ok_or("no renderer")?;
        worker
            .submit_with(twin.data().pose(), overlay)
            .map_err(|e| e.to_string())?;
        let started = Instant::now();
        let frame = loop {
            if let Some(f) = worker.ready().pop() {
                break f;
            }
            if started.elapsed().as_secs_f64() > 60.0 {
                return Err("the renderer gave no picture within 60 s".into());
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        };
        let png_bytes = frame.png.map_err(|e| e.to_string())?;
        let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
        let mut buf = vec![0u8; reader.output_buffer_size().ok_or("PNG too large")?];
        let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
        if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
            return Err(format!(
                "the renderer's PNG is {:?} {:?}, not 8-bit RGB",
                info.color_type, info.bit_depth
            ));
        }
        buf.truncate(info.buffer_size());
        Ok((info.width, info.height, buf))
    }

    /// The Gymnasium env's observation (per joint: measured piston
    /// position [m], reference [m], measured - reference [mm], reference
    /// velocity [m/s] and acceleration [m/s^2], chamber pressures [MPa];
    /// then the measured supply pressure [MPa] and t / duration), clipped
    /// to its bounds; then its info: t [s], per joint the true error q -
    /// q_ref [deg], the pump's energy and the throttling loss since the
    /// last observation [J]. Appended to `obs` and `info`.
    fn env_observe(&mut self, obs: &mut Vec<f64>, info: &mut Vec<f64>) {
        let duration = self.loaded.scenario.duration;
        let Some(run) = self.run.as_ref() else {
            return;
        };
        let twin = run.twin();
        let s = twin.sample();
        let start = obs.len();
        let mut p_s = 0.0;
        for (k, j) in s.joints.iter().enumerate() {
            let (m, r) = (&j.measurement, &j.controller_reference);
            if k == 0 {
                p_s = m.p_s_pa;
            }
            obs.extend_from_slice(&[
                m.position_m,
                r.position_m,
                (m.position_m - r.position_m) * 1e3,
                r.velocity_m_s,
                r.accel_m_s2,
                m.p_a_pa * 1e-6,
                m.p_b_pa * 1e-6,
            ]);
        }
        obs.push(p_s * 1e-6);
        obs.push(s.t_s / duration);
        let e = twin.circuit().energy_ledger();
        info.push(s.t_s);
        for j in &s.joints {
            info.push((j.q_rad - j.q_ref_rad).to_degrees());
        }
        if let Some(v) = self.env.as_mut() {
            for (x, (lo, hi)) in obs[start..].iter_mut().zip(v.low.iter().zip(&v.high)) {
                *x = x.clamp(*lo, *hi);
            }
            info.push(e.pump_j - v.last_pump_j);
            info.push(e.throttle_j - v.last_throttle_j);
            v.last_pump_j = e.pump_j;
            v.last_throttle_j = e.throttle_j;
        } else {
            info.extend_from_slice(&[0.0, 0.0]);
        }
    }

    /// After a reset: the ledger's start is the episode's.
    fn env_restart(&mut self) {
        if let (Some(v), Some(run)) = (self.env.as_mut(), self.run.as_ref()) {
            let e = run.twin().circuit().energy_ledger();
            v.last_pump_j = e.pump_j;
            v.last_throttle_j = e.throttle_j;
        }
    }

    fn observation(&self) -> StepOut {
        let mut obs = Vec::with_capacity(self.joints.len() * OBS_FIELDS.len());
        let mut truth =
            Vec::with_capacity(TRUTH_GLOBAL.len() + self.joints.len() * TRUTH_JOINT.len());
        if let Some(twin) = self.run.as_ref().map(Run::twin) {
            let s = twin.sample();
            for j in &s.joints {
                let (m, r) = (&j.measurement, &j.controller_reference);
                obs.extend_from_slice(&[
                    m.t,
                    m.position_m,
                    m.p_a_pa,
                    m.p_b_pa,
                    m.p_s_pa,
                    r.position_m,
                    r.velocity_m_s,
                    r.accel_m_s2,
                ]);
            }
            let e = twin.circuit().energy_ledger();
            truth.extend_from_slice(&[
                s.t_s,
                s.supply.pressure_pa,
                e.pump_j,
                e.useful_work_j,
                e.throttle_j,
                e.relief_j,
                s.payload_kg,
            ]);
            for j in &s.joints {
                truth.extend_from_slice(&[
                    j.q_rad,
                    j.qd_rad_s,
                    j.q_ref_rad,
                    j.qd_ref_rad_s,
                    j.x_m,
                    j.v_m_s,
                    j.x_ref.position_m,
                    j.x_ref.velocity_m_s,
                    j.p_a_pa,
                    j.p_b_pa,
                    j.spool_a,
                    j.spool_b,
                    j.flow_a_m3_s,
                    j.flow_b_m3_s,
                    j.force_n,
                ]);
            }
        }
        (self.status, obs, truth)
    }
}

#[pymethods]
impl SimCore {
    /// The scenario (a path, or TOML text named `<cwd>/NAME.toml`) with
    /// its overrides; `agent` names the agent in the metrics and logs;
    /// `out`, an MCAP path per episode (`{episode}` in it numbers them).
    #[new]
    #[pyo3(signature = (path, text, name, overrides, agent, out, command_line))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        path: Option<PathBuf>,
        text: Option<String>,
        name: String,
        overrides: Vec<String>,
        agent: String,
        out: Option<String>,
        command_line: String,
    ) -> PyResult<Self> {
        let source = (path.clone(), text.clone(), name.clone(), overrides.clone());
        let mut loaded = load(path, text, &name, &overrides, None).map_err(to_py_err)?;
        loaded.scenario.controller.kind = agent.clone();
        if let Some(o) = &out {
            check_output(Path::new(o), &loaded, "out")?;
        }
        let (model, physics, joints) = py
            .detach(|| {
                let model = app::load_model(&loaded.mjcf_path)?;
                app::check_model(&model, &loaded)?;
                let physics = app::load_physics_model(&loaded.mjcf_path)?;
                let joints: Vec<String> =
                    imstwin::sim::actuated_joints(&model, &loaded.mjcf_path.display().to_string())?
                        .into_iter()
                        .map(|j| j.name)
                        .collect();
                Ok::<_, Error>((model, physics, joints))
            })
            .map_err(to_py_err)?;
        let sc = &loaded.scenario;
        let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
        let n = joints.len();
        Ok(SimCore {
            inner: Mutex::new(Inner {
                source,
                base: loaded.clone(),
                model,
                physics,
                loaded,
                agent,
                render: None,
                joints,
                steps,
                run: None,
                open: false,
                status: FAILED,
                failure: None,
                slots: Vec::new(),
                nominal: Vec::new(),
                commands: vec![Command::default(); n],
                telemetry: vec![Telemetry::default(); n],
                out,
                episode: 0,
                command_line,
                env: None,
            }),
        })
    }

    /// A new episode on sensor-noise seed `seed` (None: the scenario's):
    /// the twin built afresh and stepped to its first control tick.
    /// `overrides` (`key=value` as `--set`) apply to this episode only, on
    /// top of the Sim's own; the machine's MJCF stays the Sim's.
    #[pyo3(signature = (seed=None, overrides=None))]
    fn reset(
        &self,
        py: Python<'_>,
        seed: Option<u64>,
        overrides: Option<Vec<String>>,
    ) -> PyResult<StepOut> {
        let mut g = lock(&self.inner)?;
        let inner = &mut *g;
        inner.finish_episode(None);
        // A failed build leaves no episode to step on.
        inner.run = None;
        inner.status = FAILED;
        let episode = match overrides.filter(|o| !o.is_empty()) {
            None => inner.base.clone(),
            Some(extra) => {
                let (path, text, name, base) = &inner.source;
                let all: Vec<String> = base.iter().chain(&extra).cloned().collect();
                let mut l =
                    load(path.clone(), text.clone(), name, &all, None).map_err(to_py_err)?;
                if l.mjcf_path != inner.base.mjcf_path {
                    return Err(PyValueError::new_err(format!(
                        "reset overrides: machine.mjcf = {}: an episode keeps the Sim's model ({}); make another Sim for another machine",
                        l.mjcf_path.display(),
                        inner.base.mjcf_path.display()
                    )));
                }
                l.scenario.controller.kind = inner.agent.clone();
                app::check_model(&inner.model, &l).map_err(to_py_err)?;
                l
            }
        };
        inner.steps = (episode.scenario.duration / episode.scenario.sim.physics_dt).round() as u64;
        inner.loaded = episode;
        let mut sc = inner.loaded.scenario.clone();
        if let Some(s) = seed {
            sc.seed = s;
        }
        let file = inner.loaded.path.display().to_string();
        let mut slots = Vec::new();
        let mut nominal = Vec::new();
        let started = Instant::now();
        let twin = Twin::with_controllers(
            &inner.physics,
            &sc,
            &inner.agent,
            &file,
            &mut |s: &Setup| {
                let mut v = serde_json::to_value(s.nominal).map_err(|e| e.to_string())?;
                v["dt_s"] = serde_json::json!(s.dt_s);
                nominal.push(v);
                let last = Arc::new(Mutex::new(Telemetry::default()));
                slots.push(last.clone());
                Ok(Box::new(Agent { last }))
            },
        )
        .map_err(|e| to_py_err(app::model_error(&inner.loaded.mjcf_path, e)))?;
        inner.episode += 1;
        inner.loaded.scenario.seed = sc.seed;
        let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
        if let Some(o) = &inner.out {
            let dest = PathBuf::from(o.replace("{episode}", &inner.episode.to_string()));
            sinks.push(Box::new(RecorderSink::new(
                &dest,
                &inner.loaded,
                Some(&inner.model),
                &inner.command_line,
            )));
        }
        let mut run = Run::start(twin, sinks, &inner.loaded.stem(), None, None);
        // Its metrics say what produced it, as a run's do.
        run.set_identity(imstwin::identity::Identity::of(&inner.loaded));
        run.add_wall_s(started.elapsed().as_secs_f64());
        inner.run = Some(run);
        inner.open = true;
        inner.slots = slots;
        inner.nominal = nominal;
        inner.failure = None;
        inner.status = RUNNING;
        let r = py.detach(|| inner.advance());
        inner.settle(r)?;
        Ok(inner.observation())
    }

    /// One control period: the agent's port commands `[u_a, u_b]` per
    /// joint, flat in joint order (clamped to [-1, 1], non-finite -> 0, as
    /// every controller's), and optionally a telemetry dict per joint.
    #[pyo3(signature = (commands, telemetry=None))]
    fn step(
        &self,
        py: Python<'_>,
        commands: Vec<f64>,
        telemetry: Option<Vec<Option<Bound<'_, PyDict>>>>,
    ) -> PyResult<StepOut> {
        let mut g = lock(&self.inner)?;
        let inner = &mut *g;
        inner.prepare_step(&commands, telemetry.as_deref())?;
        let r = py.detach(|| inner.step_physics());
        inner.settle(r)?;
        Ok(inner.observation())
    }

    /// A picture of the twin now: `(width, height, rgb bytes)`, rows
    /// top-down (the GIL released while it is drawn).
    fn render(&self, py: Python<'_>) -> PyResult<(u32, u32, Py<pyo3::types::PyBytes>)> {
        let mut g = lock(&self.inner)?;
        let inner = &mut *g;
        let (w, h, rgb) = py
            .detach(|| inner.render_rgb())
            .map_err(PyRuntimeError::new_err)?;
        Ok((w, h, pyo3::types::PyBytes::new(py, &rgb).unbind()))
    }

    /// What bounds the observation: per joint the piston's stroke [m]
    /// (the MJCF's tendon range) and the twin's own limits, beyond which an
    /// episode fails as non-physical: the end-stop overrun [m] and the
    /// gauge pressure range [Pa] (`imstwin::sim::bounds`).
    fn bounds(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let g = lock(&self.inner)?;
        let file = g.loaded.mjcf_path.display().to_string();
        let ids = imstwin::sim::discover_joints(&g.model, &file).map_err(to_py_err)?;
        let ranges = g.model.tendon_range();
        let strokes: Vec<f64> = ids
            .iter()
            .map(|j| ranges[j.tendon][1] - ranges[j.tendon][0])
            .collect();
        let v = serde_json::json!({
            "stroke_m": strokes,
            "overrun_m": bounds::OVERRUN_LIMIT_M,
            "pressure_min_pa": -P_ATM - 1.0,
            "pressure_max_pa": bounds::PRESSURE_LIMIT_PA,
            "sensors": serde_json::to_value(&g.base.scenario.sensors).map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
        });
        json_to_py(py, &v.to_string())
    }

    /// One control period of each Sim, with its `[u_a, u_b]` per joint in
    /// `commands` (flat: the Sims' rows one after another), stepped on the
    /// threads of rayon's pool (`parallel`; else one after another), the
    /// GIL released. Each Sim as its own `step` would, the checks of all
    /// made before any steps. Returns the statuses and, flat in the same
    /// order, the observations and the privileged states.
    #[staticmethod]
    #[pyo3(signature = (sims, commands, parallel=true))]
    fn step_many(
        py: Python<'_>,
        sims: Vec<PyRef<'_, SimCore>>,
        commands: Vec<f64>,
        parallel: bool,
    ) -> PyResult<(Vec<u8>, Vec<f64>, Vec<f64>)> {
        let mut guards = Vec::with_capacity(sims.len());
        for (i, s) in sims.iter().enumerate() {
            if sims[..i].iter().any(|o| std::ptr::eq(&**o, &**s)) {
                return Err(PyValueError::new_err("step_many: a Sim is given twice"));
            }
            guards.push(lock(&s.inner)?);
        }
        let mut inners: Vec<&mut Inner> = guards.iter_mut().map(|g| &mut **g).collect();
        let results = step_all(py, &mut inners, &commands, parallel)?;
        let (mut status, mut obs, mut truth) = (Vec::new(), Vec::new(), Vec::new());
        for (inner, r) in inners.into_iter().zip(results) {
            inner.settle(r)?;
            let (s, o, t) = inner.observation();
            status.push(s);
            obs.extend(o);
            truth.extend(t);
        }
        Ok((status, obs, truth))
    }

    /// The Gymnasium env's observation bounds (`env_*` methods clip to
    /// them).
    fn set_env_bounds(&self, low: Vec<f64>, high: Vec<f64>) -> PyResult<()> {
        let mut g = lock(&self.inner)?;
        let dim = 7 * g.joints.len() + 2;
        if low.len() != dim || high.len() != dim {
            return Err(PyValueError::new_err(format!(
                "set_env_bounds: {} and {} bounds; allowed: {dim}",
                low.len(),
                high.len()
            )));
        }
        g.env = Some(EnvView {
            low,
            high,
            last_pump_j: 0.0,
            last_throttle_j: 0.0,
        });
        Ok(())
    }

    /// `reset`, returning the Gymnasium env's `(status, observation and
    /// info as f64 bytes)` (see `env_observe`).
    #[pyo3(signature = (seed=None, overrides=None))]
    fn env_reset(
        &self,
        py: Python<'_>,
        seed: Option<u64>,
        overrides: Option<Vec<String>>,
    ) -> PyResult<(u8, Py<pyo3::types::PyBytes>)> {
        let (status, _, _) = self.reset(py, seed, overrides)?;
        let mut g = lock(&self.inner)?;
        g.env_restart();
        let (mut obs, mut info) = (Vec::new(), Vec::new());
        g.env_observe(&mut obs, &mut info);
        obs.extend(info);
        Ok((status, f64_bytes(py, &obs)))
    }

    /// `step`, returning the Gymnasium env's `(status, observation and
    /// info as f64 bytes)`.
    fn env_step(
        &self,
        py: Python<'_>,
        commands: Vec<f64>,
    ) -> PyResult<(u8, Py<pyo3::types::PyBytes>)> {
        let mut g = lock(&self.inner)?;
        let inner = &mut *g;
        inner.prepare_step(&commands, None)?;
        let r = py.detach(|| inner.step_physics());
        let status = inner.settle(r)?;
        let (mut obs, mut info) = (Vec::new(), Vec::new());
        inner.env_observe(&mut obs, &mut info);
        obs.extend(info);
        Ok((status, f64_bytes(py, &obs)))
    }

    /// The privileged state now (as `step` returns it).
    fn truth(&self) -> PyResult<Vec<f64>> {
        Ok(lock(&self.inner)?.observation().2)
    }

    /// `step_many` for Gymnasium envs: `(statuses, observations, infos)`,
    /// the last two as f64 bytes, Sim after Sim (see `env_observe`).
    #[staticmethod]
    #[pyo3(signature = (sims, commands, parallel=true))]
    fn env_step_many(
        py: Python<'_>,
        sims: Vec<PyRef<'_, SimCore>>,
        commands: Vec<f64>,
        parallel: bool,
    ) -> PyResult<(
        Py<pyo3::types::PyBytes>,
        Py<pyo3::types::PyBytes>,
        Py<pyo3::types::PyBytes>,
    )> {
        let mut guards = Vec::with_capacity(sims.len());
        for (i, s) in sims.iter().enumerate() {
            if sims[..i].iter().any(|o| std::ptr::eq(&**o, &**s)) {
                return Err(PyValueError::new_err("env_step_many: a Sim is given twice"));
            }
            guards.push(lock(&s.inner)?);
        }
        let mut inners: Vec<&mut Inner> = guards.iter_mut().map(|g| &mut **g).collect();
        let results = step_all(py, &mut inners, &commands, parallel)?;
        let (mut status, mut obs, mut info) = (Vec::new(), Vec::new(), Vec::new());
        for (inner, r) in inners.into_iter().zip(results) {
            status.push(inner.settle(r)?);
            inner.env_observe(&mut obs, &mut info);
        }
        Ok((
            pyo3::types::PyBytes::new(py, &status).unbind(),
            f64_bytes(py, &obs),
            f64_bytes(py, &info),
        ))
    }

    /// The episode's metrics so far (the metrics JSON's contract), as JSON.
    fn metrics_json(&self) -> PyResult<String> {
        let m = lock(&self.inner)?.metrics()?;
        serde_json::to_string(&m).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Finish the episode's MCAP (marked interrupted if the episode runs);
    /// the episode takes no more steps.
    fn close(&self) -> PyResult<()> {
        let mut g = lock(&self.inner)?;
        g.finish_episode(None);
        if g.run.is_some() && g.status == RUNNING {
            g.status = CLOSED;
        }
        Ok(())
    }

    /// The actuated joints, in the order of the commands and observations.
    #[getter]
    fn joints(&self) -> PyResult<Vec<String>> {
        Ok(lock(&self.inner)?.joints.clone())
    }
    /// The control period [s].
    #[getter]
    fn control_dt_s(&self) -> PyResult<f64> {
        Ok(lock(&self.inner)?.loaded.scenario.sim.control_dt)
    }
    /// The physics step [s].
    #[getter]
    fn physics_dt_s(&self) -> PyResult<f64> {
        Ok(lock(&self.inner)?.loaded.scenario.sim.physics_dt)
    }
    /// The scenario's duration [s].
    #[getter]
    fn duration_s(&self) -> PyResult<f64> {
        Ok(lock(&self.inner)?.loaded.scenario.duration)
    }
    /// Physics steps per episode.
    #[getter]
    fn steps(&self) -> PyResult<u64> {
        Ok(lock(&self.inner)?.steps)
    }
    /// The seed of the episode (after a reset) or the scenario's.
    #[getter]
    fn seed(&self) -> PyResult<u64> {
        Ok(lock(&self.inner)?.loaded.scenario.seed)
    }
    /// The numerical failure that ended the episode, if one did.
    #[getter]
    fn failure(&self) -> PyResult<Option<String>> {
        Ok(lock(&self.inner)?.failure.clone())
    }
    /// The scenario's file (or `<cwd>/NAME.toml` of a dict).
    #[getter]
    fn scenario_path(&self) -> PyResult<String> {
        Ok(lock(&self.inner)?.loaded.path.display().to_string())
    }
    /// The controllers' nominal model per joint (as a Python controller's
    /// `reset` gets it), after a reset.
    fn nominal(&self, py: Python<'_>) -> PyResult<Vec<Py<PyAny>>> {
        let g = lock(&self.inner)?;
        g.nominal
            .iter()
            .map(|v| json_to_py(py, &v.to_string()))
            .collect()
    }
    /// Field names of the observation per joint.
    #[staticmethod]
    fn obs_fields() -> Vec<&'static str> {
        OBS_FIELDS.to_vec()
    }
    /// Field names of the privileged state: global, then per joint.
    #[staticmethod]
    fn truth_fields() -> (Vec<&'static str>, Vec<&'static str>) {
        (TRUTH_GLOBAL.to_vec(), TRUTH_JOINT.to_vec())
    }
}

/// The Sims' commands checked and held (all before any steps), then one
/// control period of each: the first share on this thread, the others on
/// rayon's pool meanwhile (`parallel`; else one after another), the GIL
/// released.
fn step_all(
    py: Python<'_>,
    inners: &mut [&mut Inner],
    commands: &[f64],
    parallel: bool,
) -> PyResult<Vec<Result<u8, Error>>> {
    let per: Vec<usize> = inners.iter().map(|g| 2 * g.joints.len()).collect();
    let total: usize = per.iter().sum();
    if commands.len() != total {
        return Err(PyValueError::new_err(format!(
            "step_many: {} commands given; allowed: {total} ([u_a, u_b] per joint of each Sim)",
            commands.len()
        )));
    }
    let mut at = 0;
    for (g, k) in inners.iter_mut().zip(&per) {
        g.prepare_step(&commands[at..at + k], None)?;
        at += k;
    }
    Ok(py.detach(|| {
        let parts = if parallel {
            rayon::current_num_threads().min(inners.len()).max(1)
        } else {
            1
        };
        if parts == 1 {
            return inners.iter_mut().map(|i| i.step_physics()).collect();
        }
        let per = inners.len().div_ceil(parts);
        let mut chunks: Vec<&mut [&mut Inner]> = inners.chunks_mut(per).collect();
        let mut outs: Vec<Vec<Result<u8, Error>>> = (0..chunks.len()).map(|_| Vec::new()).collect();
        let (first_out, other_outs) = outs.split_at_mut(1);
        let (first, others) = chunks.split_at_mut(1);
        rayon::in_place_scope(|scope| {
            for (chunk, out) in others.iter_mut().zip(other_outs.iter_mut()) {
                scope.spawn(move |_| {
                    *out = chunk.iter_mut().map(|i| i.step_physics()).collect();
                });
            }
            first_out[0] = first[0].iter_mut().map(|i| i.step_physics()).collect();
        });
        outs.into_iter().flatten().collect()
    }))
}

/// f64s as their little-endian bytes (`numpy.frombuffer(b, "<f8")`).
fn f64_bytes(py: Python<'_>, v: &[f64]) -> Py<pyo3::types::PyBytes> {
    let mut b = Vec::with_capacity(8 * v.len());
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
    pyo3::types::PyBytes::new(py, &b).unbind()
}
