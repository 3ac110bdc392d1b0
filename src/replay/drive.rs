//! Driving the twin with a log: the scenario the map names (with the
//! replay's overrides), started at the log's initial state, each joint's
//! valves played from the logged commands (open loop), or the named
//! controller closed on the logged reference; the simulated signals kept
//! at every physics step for the comparison with the log.

use super::log::{ReplayLog, SignalLog};
use super::map::{InitialPose, InitialPressures, Map};
use super::units::Quantity;
use crate::control::{Command, JointController, Measurement, Reference, Telemetry};
use crate::error::{Error, Result};
use crate::mujoco::Model;
use crate::registry;
use crate::run::{Products, Run, RunOutcome, Sink, SinkOutput, StopFlag};
use crate::scenario::{self, LoadedScenario, TrajectoryConfig};
use crate::sim::{ActuatedJoint, Metrics, Sample, Twin};
use std::path::PathBuf;
use std::sync::Arc;

/// A command is the logged one whose time is at most this much after the
/// tick [s] (the log's times are rounded to microseconds or nanoseconds).
const TICK_TOL_S: f64 = 1e-7;

/// One joint's logged valve commands, played at the control ticks
/// (zero-order hold on the log's rows).
struct LogPlayer {
    t: Arc<Vec<f64>>,
    u_a: Vec<f64>,
    u_b: Vec<f64>,
}

/// The row in force at time `t`: the last with `t_row <= t` (row 0 before it).
fn row_at(t_rows: &[f64], t: f64) -> usize {
    t_rows
        .partition_point(|&r| r <= t + TICK_TOL_S)
        .saturating_sub(1)
}

impl JointController for LogPlayer {
    fn update(&mut self, m: &Measurement, _r: &Reference) -> Command {
        let i = row_at(&self.t, m.t);
        Command {
            u_a: self.u_a[i],
            u_b: self.u_b[i],
        }
    }
    fn telemetry(&self) -> Telemetry {
        Telemetry {
            blend: 1.0,
            ..Telemetry::default()
        }
    }
    fn funnel_violations(&self) -> u64 {
        0
    }
    fn name(&self) -> &'static str {
        "replay"
    }
}

/// A controller closed on the logged reference (piston coordinates):
/// position interpolated linearly between rows, speed and acceleration by
/// central differences of the logged positions.
struct OnLoggedReference {
    inner: Box<dyn JointController>,
    t: Arc<Vec<f64>>,
    x: Arc<Vec<f64>>,
    v: Arc<Vec<f64>>,
    a: Arc<Vec<f64>>,
}

fn lerp(t_rows: &[f64], y: &[f64], t: f64) -> f64 {
    let n = t_rows.len();
    if t <= t_rows[0] {
        return y[0];
    }
    if t >= t_rows[n - 1] {
        return y[n - 1];
    }
    let k = t_rows
        .partition_point(|&r| r <= t)
        .saturating_sub(1)
        .min(n - 2);
    let w = (t - t_rows[k]) / (t_rows[k + 1] - t_rows[k]);
    y[k] + w * (y[k + 1] - y[k])
}

fn central_difference(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            if b == a {
                0.0
            } else {
                (y[b] - y[a]) / (t[b] - t[a])
            }
        })
        .collect()
}

impl JointController for OnLoggedReference {
    fn update(&mut self, m: &Measurement, _r: &Reference) -> Command {
        let r = Reference {
            position_m: lerp(&self.t, &self.x, m.t),
            velocity_m_s: lerp(&self.t, &self.v, m.t),
            accel_m_s2: lerp(&self.t, &self.a, m.t),
        };
        self.inner.update(m, &r)
    }
    fn telemetry(&self) -> Telemetry {
        self.inner.telemetry()
    }
    fn funnel_violations(&self) -> u64 {
        self.inner.funnel_violations()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
}

/// What the twin did at every physics step (the `Sample` at each step's
/// start, and the state at the end).
#[derive(Debug, Clone, Default)]
pub struct Simulated {
    pub t: Vec<f64>,
    /// Per model joint: piston stroke [m], joint angle [rad], p_A, p_B [Pa].
    pub x: Vec<Vec<f64>>,
    pub q: Vec<Vec<f64>>,
    pub p_a: Vec<Vec<f64>>,
    pub p_b: Vec<Vec<f64>>,
    pub p_s: Vec<f64>,
    /// Why the simulation stopped before the log's end, if it did.
    pub failure: Option<String>,
}

/// The replay's signals as a sink of its run: the sample at every step's
/// start and the state at the end.
#[derive(Default)]
struct SimulatedSink {
    sim: Simulated,
}

impl Sink for SimulatedSink {
    fn name(&self) -> &'static str {
        "replay's signals"
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        self.sim.push(twin.sample());
        Ok(())
    }

    fn last(&mut self, sample: &Sample) -> Result<()> {
        self.sim.push(sample);
        Ok(())
    }

    fn finish(&mut self, _metrics: &Metrics, _products: &Products) -> Result<SinkOutput> {
        Ok(SinkOutput::None)
    }
}

impl Simulated {
    fn push(&mut self, s: &Sample) {
        self.t.push(s.t_s);
        let n = s.joints.len();
        for v in [&mut self.x, &mut self.q, &mut self.p_a, &mut self.p_b] {
            v.resize_with(n, Vec::new);
        }
        for (j, js) in s.joints.iter().enumerate() {
            self.x[j].push(js.x_m);
            self.q[j].push(js.q_rad);
            self.p_a[j].push(js.p_a_pa);
            self.p_b[j].push(js.p_b_pa);
        }
        self.p_s.push(s.supply.pressure_pa);
    }

    /// The simulated value of `what` at time `t` [s]: linear between steps,
    /// a step's own value within 1e-7 s of it; NaN past a failure.
    pub fn at(&self, what: &Series, t: f64) -> f64 {
        let y: &[f64] = match *what {
            Series::Stroke(j) => &self.x[j],
            Series::Angle(j) => &self.q[j],
            Series::PA(j) => &self.p_a[j],
            Series::PB(j) => &self.p_b[j],
            Series::Supply => &self.p_s,
        };
        let n = self.t.len();
        if n == 0 {
            return f64::NAN;
        }
        let t = t.max(self.t[0]);
        if t > self.t[n - 1] + 1e-7 {
            return f64::NAN;
        }
        let k = self
            .t
            .partition_point(|&s| s <= t)
            .saturating_sub(1)
            .min(n - 1);
        if (t - self.t[k]).abs() <= 1e-7 || k + 1 >= n {
            return y[k];
        }
        if (self.t[k + 1] - t).abs() <= 1e-7 {
            return y[k + 1];
        }
        let w = (t - self.t[k]) / (self.t[k + 1] - self.t[k]);
        y[k] + w * (y[k + 1] - y[k])
    }
}

/// Which simulated series a measured signal is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Series {
    Stroke(usize),
    Angle(usize),
    PA(usize),
    PB(usize),
    Supply,
}

/// A measured signal of the log with its simulated counterpart.
#[derive(Debug, Clone)]
pub struct Compared {
    pub signal: SignalLog,
    pub series: Series,
}

/// Everything a replay needs besides the plant's parameters: the map, the
/// checked log, the model, the scenario's text, and the log's initial state
/// and reference in the model's joint order.
pub struct Replayer<'m> {
    pub map: Map,
    pub log: ReplayLog,
    /// The physics model the replays step (the lean one).
    pub model: &'m Model,
    pub scenario_path: PathBuf,
    pub scenario_text: String,
    /// The model's actuated joints, in its order.
    pub joints: Vec<ActuatedJoint>,
    /// For each model joint, its index in `log.joints`.
    pub log_index: Vec<usize>,
    /// The initial pose [deg] (`pose = "log"`), written so that its radians
    /// are the log's angles exactly.
    pub initial_pose_deg: Option<Vec<f64>>,
    /// The initial chamber pressures [Pa] (`pressures = "log"`).
    pub initial_pressures: Option<Vec<(f64, f64)>>,
    pub initial_supply_pa: Option<f64>,
    /// The piston reference per model joint (closed loop): x, v, a on the rows.
    reference: Option<Vec<[Arc<Vec<f64>>; 3]>>,
    t_rows: Arc<Vec<f64>>,
    /// The measured signals and what they are compared with.
    pub compared: Vec<Compared>,
}

/// The degrees whose `to_radians` is `q` exactly, when there are such
/// (the scenario's `initial.pose_deg` is in degrees; a replay of the twin's
/// own log must start at its angles to the last bit).
pub fn exact_degrees(q: f64) -> f64 {
    let d = q.to_degrees();
    let (mut up, mut down) = (d, d);
    for _ in 0..16 {
        if up.to_radians() == q {
            return up;
        }
        if down.to_radians() == q {
            return down;
        }
        up = up.next_up();
        down = down.next_down();
    }
    d
}

fn inconsistent(file: &std::path::Path, message: String) -> Error {
    Error::Inconsistent {
        file: file.display().to_string(),
        message,
    }
}

impl<'m> Replayer<'m> {
    /// Check the map's joints against `model` and work out the initial
    /// state and the reference from the log.
    pub fn new(map: Map, log: ReplayLog, model: &'m Model) -> Result<Replayer<'m>> {
        let scenario_path = map.scenario_path.clone();
        let scenario_text = std::fs::read_to_string(&scenario_path).map_err(|e| {
            inconsistent(
                &map.path,
                format!(
                    "key `twin.scenario`: cannot read {}: {e}",
                    scenario_path.display()
                ),
            )
        })?;
        let joints = crate::sim::actuated_joints(model, &scenario_path.display().to_string())?;
        let names: Vec<&str> = joints.iter().map(|j| j.name.as_str()).collect();
        for lj in &log.joints {
            if !names.contains(&lj.name.as_str()) {
                return Err(inconsistent(
                    &map.path,
                    format!(
                        "key `joints.{}`: the machine has no actuated joint of that name (its joints: {})",
                        lj.name,
                        names.join(", ")
                    ),
                ));
            }
        }
        let mut log_index = Vec::new();
        for j in &joints {
            match log.joints.iter().position(|l| l.name == j.name) {
                Some(i) => log_index.push(i),
                None => {
                    return Err(inconsistent(
                        &map.path,
                        format!(
                            "no [joints.{}] table: the map must name every actuated joint of the machine ({}); \
                             a joint that was not moved can be given a column of zero commands",
                            j.name,
                            names.join(", ")
                        ),
                    ))
                }
            }
        }
        let twin = &map.file.twin;
        let window = twin.initial_average_s;
        let initial = |s: &SignalLog| -> Result<f64> {
            log.initial_value(s, window).ok_or_else(|| {
                inconsistent(
                    &log.path,
                    format!(
                        "column {:?} ({}): no value in the first {window} s for the twin's initial state",
                        s.spec.column.column, s.spec.key
                    ),
                )
            })
        };
        let mut initial_pose_deg = None;
        if twin.pose == InitialPose::Log {
            let mut pose = Vec::new();
            for (j, &li) in joints.iter().zip(&log_index) {
                let s = log.joints[li]
                    .position
                    .as_ref()
                    .expect("map checked: pose = log has a position");
                let v = initial(s)?;
                let q = match s.quantity() {
                    Quantity::Angle => v,
                    _ => j.map.joint_angle(v + j.map.retracted_m),
                };
                pose.push(exact_degrees(q));
            }
            initial_pose_deg = Some(pose);
        }
        let mut initial_pressures = None;
        if twin.pressures == InitialPressures::Log {
            let mut p = Vec::new();
            for &li in &log_index {
                let lj = &log.joints[li];
                let (a, b) = (lj.p_a.as_ref(), lj.p_b.as_ref());
                let (Some(a), Some(b)) = (a, b) else {
                    unreachable!("map checked: pressures = log has p_a and p_b")
                };
                p.push((initial(a)?, initial(b)?));
            }
            initial_pressures = Some(p);
        }
        let initial_supply_pa = match (&log.supply_pressure, twin.pressures) {
            (Some(s), InitialPressures::Log) => Some(initial(s)?),
            _ => None,
        };
        let t_rows = Arc::new(log.t.clone());
        let reference = if twin.controller != "open-loop" {
            let mut r = Vec::new();
            for (j, &li) in joints.iter().zip(&log_index) {
                let s = log.joints[li]
                    .reference
                    .as_ref()
                    .expect("map checked: closed loop has a reference");
                let x: Vec<f64> = match s.quantity() {
                    Quantity::Angle => s.values.iter().map(|&q| j.map.piston(q).0).collect(),
                    _ => s.values.clone(),
                };
                let v = central_difference(&log.t, &x);
                let a = central_difference(&log.t, &v);
                r.push([Arc::new(x), Arc::new(v), Arc::new(a)]);
            }
            Some(r)
        } else {
            None
        };
        let mut compared = Vec::new();
        for (mj, &li) in log_index.iter().enumerate() {
            let lj = &log.joints[li];
            if let Some(p) = &lj.position {
                let series = match p.quantity() {
                    Quantity::Angle => Series::Angle(mj),
                    _ => Series::Stroke(mj),
                };
                compared.push(Compared {
                    signal: p.clone(),
                    series,
                });
            }
            if let Some(p) = &lj.p_a {
                compared.push(Compared {
                    signal: p.clone(),
                    series: Series::PA(mj),
                });
            }
            if let Some(p) = &lj.p_b {
                compared.push(Compared {
                    signal: p.clone(),
                    series: Series::PB(mj),
                });
            }
        }
        if let Some(p) = &log.supply_pressure {
            compared.push(Compared {
                signal: p.clone(),
                series: Series::Supply,
            });
        }
        Ok(Replayer {
            map,
            log,
            model,
            scenario_path,
            scenario_text,
            joints,
            log_index,
            initial_pose_deg,
            initial_pressures,
            initial_supply_pa,
            reference,
            t_rows,
            compared,
        })
    }

    /// The scenario of a replay with `extra` overrides after the map's own
    /// (the calibration's trial parameters): the log's length, the replay's
    /// controller, the initial pose.
    pub fn scenario(&self, extra: &[String]) -> Result<LoadedScenario> {
        let mut sets = self.map.file.twin.set.clone();
        sets.extend_from_slice(extra);
        let file = self.scenario_path.display().to_string();
        let mut sc = scenario::parse(&self.scenario_text, &file, &sets)?;
        let dt = sc.sim.physics_dt;
        let steps = ((self.log.span_s() / dt) - 1e-9).ceil().max(1.0);
        sc.duration = steps * dt;
        sc.controller.kind = self.map.file.twin.controller.clone();
        // A replay makes no pictures (and its length is the log's).
        sc.snapshots.times.clear();
        if let Some(p) = &self.initial_pose_deg {
            sc.initial.pose_deg = Some(p.clone());
            sc.trajectory = TrajectoryConfig::Hold;
        }
        let base = self
            .scenario_path
            .parent()
            .unwrap_or(std::path::Path::new("."));
        let mjcf_path = if sc.machine.mjcf.is_absolute() {
            sc.machine.mjcf.clone()
        } else {
            base.join(&sc.machine.mjcf)
        };
        Ok(LoadedScenario {
            scenario: sc,
            path: self.scenario_path.clone(),
            text: self.scenario_text.clone(),
            overrides: sets,
            mjcf_path,
        })
    }

    /// Build the replay's twin for `loaded` (from [`Replayer::scenario`]),
    /// at the log's initial state.
    pub fn twin(&self, loaded: &LoadedScenario) -> Result<Twin> {
        let kind = self.map.file.twin.controller.clone();
        let file = loaded.path.display().to_string();
        let joints = &self.joints;
        let log = &self.log;
        let mut factory =
            |s: &registry::Setup| -> std::result::Result<Box<dyn JointController>, String> {
                let mj = joints
                    .iter()
                    .position(|j| j.name == s.joint)
                    .ok_or_else(|| format!("joint {} not in the model", s.joint))?;
                match &self.reference {
                    None => {
                        let lj = &log.joints[self.log_index[mj]];
                        let (u_a, u_b) = lj.commands.clone().ok_or_else(|| {
                            format!(
                                "joints.{}: an open-loop replay needs the logged commands",
                                s.joint
                            )
                        })?;
                        Ok(Box::new(LogPlayer {
                            t: self.t_rows.clone(),
                            u_a,
                            u_b,
                        }))
                    }
                    Some(refs) => {
                        let inner = registry::build(&kind, s)?;
                        let [x, v, a] = &refs[mj];
                        Ok(Box::new(OnLoggedReference {
                            inner,
                            t: self.t_rows.clone(),
                            x: x.clone(),
                            v: v.clone(),
                            a: a.clone(),
                        }))
                    }
                }
            };
        let name = format!("replay ({kind})");
        let mut twin =
            Twin::with_controllers(self.model, &loaded.scenario, &name, &file, &mut factory)
                .map_err(|e| crate::app::model_error(&loaded.mjcf_path, e))?;
        if let Some(p) = &self.initial_pressures {
            for (j, &(a, b)) in p.iter().enumerate() {
                twin.set_initial_pressures(j, a, b)?;
            }
        }
        if let Some(p) = self.initial_supply_pa {
            twin.set_initial_supply_pressure(p)?;
        }
        Ok(twin)
    }

    /// Replay the log on the twin of `loaded` (built by [`Replayer::twin`])
    /// through the one [`Run`], with `sinks` beside the simulated signals
    /// (the replay's MCAP recorder): the signals at every step and at the
    /// end, and the run's outcome. A sink that fails is the outcome's
    /// (`write_error`, `failures`); the signals and the metrics are complete
    /// without it. `stop` ends the run as interrupted.
    pub fn replay_with<'s>(
        &self,
        loaded: &LoadedScenario,
        twin: Twin,
        sinks: Vec<Box<dyn Sink + 's>>,
        stop: Option<&'s StopFlag>,
    ) -> (Simulated, RunOutcome) {
        let mut signals = SimulatedSink::default();
        let outcome = {
            let mut all: Vec<Box<dyn Sink + '_>> = vec![Box::new(&mut signals)];
            all.extend(sinks);
            let mut run = Run::start(twin, all, &loaded.stem(), stop, None);
            run.to_end();
            run.finish()
        };
        let mut sim = signals.sim;
        sim.failure = match &outcome.stopped {
            None | Some(Error::Interrupted { .. }) => None,
            Some(e) => Some(e.to_string()),
        };
        (sim, outcome)
    }

    /// Build the twin for `extra` overrides and replay the log on it
    /// (no logs written): what the calibration evaluates.
    pub fn run(&self, extra: &[String]) -> Result<Simulated> {
        let loaded = self.scenario(extra)?;
        let twin = self.twin(&loaded)?;
        Ok(self.replay_with(&loaded, twin, Vec::new(), None).0)
    }
}
