//! Streams a twin's run into an MCAP file that opens in Foxglove: the URDF,
//! /tf (moving bodies) and /tf_static (welded bodies, once at the start),
//! /joint_states (shaped like ROS sensor_msgs/JointState), per-joint control,
//! per-cylinder hydraulics, supply, energy, snapshots and a log, with the
//! scenario and MJCF attached. Everything comes from the twin's per-step
//! [`Sample`] (at its own instant) and, once, its [`MachineInfo`]; nothing
//! here reads MuJoCo. Every numeric field name carries its unit.

use super::foxglove::{
    number_object_schema, CompressedImage, FoxgloveSchema, FrameTransform, FrameTransforms, Log,
    LogLevel, Quaternion, RobotDescription, Timestamp, Vector3,
};
use super::mcap_writer::{ChannelId, McapLog};
use super::urdf::{body_pose_in_parent, urdf_from_bodies};
use super::LogError;
use crate::scenario::LoadedScenario;
use crate::sim::{MachineInfo, Metrics, Sample};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const M3S_TO_LPM: f64 = 60_000.0;

/// /control/JOINT: tracking in piston coordinates and joint angle, and
/// what the controller saw and answered (held from its last tick).
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlMsg {
    pub t_s: f64,
    /// Reference, measured and true piston position, true - reference [mm].
    pub reference_mm: f64,
    pub measured_mm: f64,
    pub truth_mm: f64,
    pub error_mm: f64,
    pub funnel_upper_mm: f64,
    pub funnel_lower_mm: f64,
    pub velocity_estimate_mm_s: f64,
    pub velocity_true_mm_s: f64,
    pub reference_velocity_mm_s: f64,
    pub pressure_estimate_mpa: f64,
    pub pressure_target_mpa: f64,
    pub load_force_estimate_n: f64,
    /// Valve commands [-1, 1] (dimensionless).
    pub u_a: f64,
    pub u_b: f64,
    pub q_ref_deg: f64,
    pub q_deg: f64,
    pub error_deg: f64,
    /// First error surface (dimensionless for C1, m for C2).
    pub s1: f64,
    /// IMS mode code (see `Telemetry::mode`).
    pub mode: f64,
    pub return_setpoint_mpa: f64,
    pub return_pressure_mpa: f64,
    /// Count so far.
    pub funnel_violations: f64,
}

/// /hydraulics/NAME_cyl: one cylinder and its two port valves.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HydraulicsMsg {
    pub t_s: f64,
    pub p_a_mpa: f64,
    pub p_b_mpa: f64,
    pub q_a_lpm: f64,
    pub q_b_lpm: f64,
    /// Spool positions [-1, 1] (dimensionless).
    pub spool_a: f64,
    pub spool_b: f64,
    /// Pin force, pressure force `A_A p_A - A_B p_B`, friction [N].
    pub force_n: f64,
    pub pressure_force_n: f64,
    pub friction_n: f64,
    pub position_mm: f64,
    pub velocity_mm_s: f64,
}

/// /hydraulics/supply.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SupplyMsg {
    pub t_s: f64,
    pub p_s_mpa: f64,
    pub q_pump_lpm: f64,
    pub q_relief_lpm: f64,
    pub target_mpa: f64,
    pub payload_kg: f64,
}

/// /energy: the hydraulic ledger since the start [J].
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnergyMsg {
    pub t_s: f64,
    pub pump_j: f64,
    pub useful_work_j: f64,
    pub throttle_loss_j: f64,
    pub relief_loss_j: f64,
    pub leakage_loss_j: f64,
    pub stored_change_j: f64,
    /// Fraction of the pump energy (dimensionless).
    pub balance_error: f64,
}

/// ROS std_msgs/Header.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct Header {
    pub stamp: Timestamp,
    pub frame_id: String,
}

/// /joint_states, shaped like ROS sensor_msgs/JointState: per actuated
/// joint its name, position [rad], velocity [rad/s] and effort [N m] (the
/// cylinder's pin force about the joint), then the passive linkage hinges
/// (four-bar side link and H-link) with effort 0, so the message holds the
/// whole configuration.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct JointStateMsg {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl JointStateMsg {
    pub const NAME: &'static str = "sensor_msgs/JointState";
    pub const JSON_SCHEMA: &'static str = r#"{"title":"sensor_msgs/JointState","type":"object","properties":{"header":{"type":"object","properties":{"stamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"}}},"name":{"type":"array","items":{"type":"string"}},"position":{"type":"array","items":{"type":"number"},"description":"rad"},"velocity":{"type":"array","items":{"type":"number"},"description":"rad/s"},"effort":{"type":"array","items":{"type":"number"},"description":"N m"}}}"#;
}

/// The field names of a message type, in serialisation order.
pub fn fields<T: Serialize + Default>() -> Vec<String> {
    match serde_json::to_value(T::default()) {
        Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// Nanoseconds of simulated time (MCAP log time starts at 0 = run start).
fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

struct Channels {
    tf: ChannelId,
    joint_states: ChannelId,
    control: Vec<ChannelId>,
    hydraulics: Vec<ChannelId>,
    supply: ChannelId,
    energy: ChannelId,
    snapshot: ChannelId,
    log: ChannelId,
}

/// A channel of JSON objects of numbers, with the fields of `T`.
fn number_channel<T: Serialize + Default>(
    mcap: &mut McapLog,
    topic: &str,
    schema: &str,
) -> Result<ChannelId, LogError> {
    let f = fields::<T>();
    let f: Vec<&str> = f.iter().map(|s| s.as_str()).collect();
    mcap.channel(topic, schema, &number_object_schema(schema, &f))
}

/// Writes one run's MCAP as it goes.
pub struct Recorder {
    mcap: McapLog,
    path: PathBuf,
    ch: Channels,
    joint_names: Vec<String>,
    body_names: Vec<String>,
    body_parents: Vec<usize>,
    /// Bodies with a joint of their own (the others are on /tf_static).
    moving_bodies: Vec<usize>,
    next_log_t: f64,
    next_tf_t: f64,
    log_period: f64,
    tf_period: f64,
    messages: u64,
}

impl Recorder {
    /// Create the file, write metadata, attachments, the robot description
    /// and the static transforms.
    pub fn create(
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        command_line: &str,
    ) -> Result<Recorder, LogError> {
        let mut meta = BTreeMap::new();
        meta.insert(
            "imstwin_version".into(),
            env!("CARGO_PKG_VERSION").to_string(),
        );
        meta.insert("scenario".into(), loaded.path.display().to_string());
        meta.insert("controller".into(), controller.to_string());
        meta.insert("seed".into(), loaded.scenario.seed.to_string());
        meta.insert("command_line".into(), command_line.to_string());
        meta.insert("overrides".into(), loaded.overrides.join(" "));
        meta.insert(
            "mujoco_version".into(),
            super::foxglove::mujoco_version_text(machine.mujoco_version),
        );
        meta.insert("git_revision".into(), super::foxglove::git_revision());
        meta.insert(
            "wall_clock_start_utc".into(),
            super::foxglove::utc_rfc3339(std::time::SystemTime::now()),
        );
        let mut mcap = McapLog::create(path, &meta)?;
        let mut messages = 0;

        // What the run was made of.
        mcap.attach(
            &loaded
                .path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            "application/toml",
            loaded.text.as_bytes(),
            0,
            modified_ns(&loaded.path),
        )?;
        if let Some(dir) = loaded.mjcf_path.parent() {
            if let Ok(entries) = std::fs::read_dir(dir) {
                let mut files: Vec<PathBuf> = entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "xml"))
                    .collect();
                files.sort();
                for f in files {
                    if let Ok(bytes) = std::fs::read(&f) {
                        let name = format!(
                            "mjcf/{}",
                            f.file_name().unwrap_or_default().to_string_lossy()
                        );
                        mcap.attach(&name, "application/xml", &bytes, 0, modified_ns(&f))?;
                    }
                }
            }
        }

        let bodies = &machine.bodies;
        let urdf = urdf_from_bodies("excavator", bodies)?;
        let rd = mcap.channel(
            "/robot_description",
            RobotDescription::NAME,
            RobotDescription::JSON_SCHEMA,
        )?;
        mcap.write(rd, 0, &RobotDescription { data: urdf })?;
        messages += 1;

        // Welded bodies: their transform in the parent is the model's own
        // body_pos/body_quat, for the whole run.
        let tf_static = mcap.channel(
            "/tf_static",
            "foxglove.FrameTransforms",
            FrameTransforms::JSON_SCHEMA,
        )?;
        let statics: Vec<FrameTransform> = (1..bodies.len())
            .filter(|&b| machine.body_fixed[b])
            .map(|b| {
                let p = bodies[b].parent.unwrap_or(0);
                transform(
                    Timestamp::from_ns(0),
                    &bodies[p].name,
                    &bodies[b].name,
                    bodies[b].pos,
                    bodies[b].quat,
                )
            })
            .collect();
        mcap.write(
            tf_static,
            0,
            &FrameTransforms {
                transforms: statics,
            },
        )?;
        messages += 1;

        let tf = mcap.channel(
            "/tf",
            "foxglove.FrameTransforms",
            FrameTransforms::JSON_SCHEMA,
        )?;
        let joint_states = mcap.channel(
            "/joint_states",
            JointStateMsg::NAME,
            JointStateMsg::JSON_SCHEMA,
        )?;
        let mut control = Vec::new();
        let mut hydraulics = Vec::new();
        for (joint, cylinder) in machine.joint_names.iter().zip(&machine.cylinder_names) {
            control.push(number_channel::<ControlMsg>(
                &mut mcap,
                &format!("/control/{joint}"),
                "imstwin.Control",
            )?);
            hydraulics.push(number_channel::<HydraulicsMsg>(
                &mut mcap,
                &format!("/hydraulics/{cylinder}"),
                "imstwin.Hydraulics",
            )?);
        }
        let supply =
            number_channel::<SupplyMsg>(&mut mcap, "/hydraulics/supply", "imstwin.Supply")?;
        let energy = number_channel::<EnergyMsg>(&mut mcap, "/energy", "imstwin.Energy")?;
        let snapshot = mcap.channel(
            "/snapshot",
            "foxglove.CompressedImage",
            CompressedImage::JSON_SCHEMA,
        )?;
        let log = mcap.channel("/log", "foxglove.Log", Log::JSON_SCHEMA)?;

        let sim = &loaded.scenario.sim;
        let mut rec = Recorder {
            mcap,
            path: path.to_path_buf(),
            ch: Channels {
                tf,
                joint_states,
                control,
                hydraulics,
                supply,
                energy,
                snapshot,
                log,
            },
            // The actuated joints, then the passive linkage hinges.
            joint_names: machine
                .joint_names
                .iter()
                .chain(&machine.passive_joint_names)
                .cloned()
                .collect(),
            body_names: bodies.iter().map(|b| b.name.clone()).collect(),
            body_parents: bodies.iter().map(|b| b.parent.unwrap_or(0)).collect(),
            moving_bodies: (1..bodies.len())
                .filter(|&b| !machine.body_fixed[b])
                .collect(),
            next_log_t: 0.0,
            next_tf_t: 0.0,
            log_period: 1.0 / sim.log_hz,
            tf_period: 1.0 / sim.tf_hz,
            messages,
        };
        rec.log(
            0.0,
            LogLevel::Info,
            &format!(
                "imstwin {}: {} with {controller}, seed {}, physics dt {} s, control dt {} s",
                env!("CARGO_PKG_VERSION"),
                loaded.path.display(),
                loaded.scenario.seed,
                sim.physics_dt,
                sim.control_dt
            ),
        )?;
        Ok(rec)
    }

    /// Write `msg` on `ch` at `t_ns` and count it.
    fn put<T: Serialize>(&mut self, ch: ChannelId, t_ns: u64, msg: &T) -> Result<(), LogError> {
        self.mcap.write(ch, t_ns, msg)?;
        self.messages += 1;
        Ok(())
    }

    /// Log what is due at the sample's time.
    pub fn record(&mut self, s: &Sample) -> Result<(), LogError> {
        let t = s.t_s;
        let eps = 1e-9;
        if t + eps >= self.next_tf_t {
            self.next_tf_t += self.tf_period;
            self.write_tf(s)?;
        }
        if t + eps >= self.next_log_t {
            self.next_log_t += self.log_period;
            self.write_signals(s)?;
        }
        if let Some(e) = &s.energy {
            let msg = EnergyMsg {
                t_s: t,
                pump_j: e.pump_j,
                useful_work_j: e.useful_work_j,
                throttle_loss_j: e.throttle_loss_j,
                relief_loss_j: e.relief_loss_j,
                leakage_loss_j: e.leakage_loss_j,
                stored_change_j: e.stored_change_j,
                balance_error: e.balance_error,
            };
            self.put(self.ch.energy, ns(t), &msg)?;
        }
        Ok(())
    }

    fn write_tf(&mut self, s: &Sample) -> Result<(), LogError> {
        let timestamp = Timestamp::from_ns(ns(s.t_s));
        let transforms = self
            .moving_bodies
            .iter()
            .map(|&b| {
                let p = self.body_parents[b];
                let (pb, bb) = (&s.bodies[p], &s.bodies[b]);
                let (pos, quat) =
                    body_pose_in_parent(pb.pos_m, pb.quat_wxyz, bb.pos_m, bb.quat_wxyz);
                transform(
                    timestamp,
                    &self.body_names[p],
                    &self.body_names[b],
                    pos,
                    quat,
                )
            })
            .collect();
        self.put(self.ch.tf, ns(s.t_s), &FrameTransforms { transforms })
    }

    fn write_signals(&mut self, s: &Sample) -> Result<(), LogError> {
        let t = s.t_s;
        let time_ns = ns(t);
        let js = JointStateMsg {
            header: Header {
                stamp: Timestamp::from_ns(time_ns),
                frame_id: String::new(),
            },
            name: self.joint_names.clone(),
            position: s
                .joints
                .iter()
                .map(|j| j.q_rad)
                .chain(s.passive_q_rad.iter().copied())
                .collect(),
            velocity: s
                .joints
                .iter()
                .map(|j| j.qd_rad_s)
                .chain(s.passive_qd_rad_s.iter().copied())
                .collect(),
            // Passive hinges carry no actuator: effort 0.
            effort: s
                .joints
                .iter()
                .map(|j| j.effort_n_m)
                .chain(s.passive_q_rad.iter().map(|_| 0.0))
                .collect(),
        };
        self.put(self.ch.joint_states, time_ns, &js)?;
        for (k, j) in s.joints.iter().enumerate() {
            let tel = &j.telemetry;
            let msg = ControlMsg {
                t_s: t,
                reference_mm: j.x_ref.position_m * 1e3,
                measured_mm: j.measurement.position_m * 1e3,
                truth_mm: j.x_m * 1e3,
                error_mm: (j.x_m - j.x_ref.position_m) * 1e3,
                funnel_upper_mm: tel.funnel_upper_m * 1e3,
                funnel_lower_mm: tel.funnel_lower_m * 1e3,
                velocity_estimate_mm_s: tel.velocity_estimate_m_s * 1e3,
                velocity_true_mm_s: j.v_m_s * 1e3,
                reference_velocity_mm_s: j.x_ref.velocity_m_s * 1e3,
                pressure_estimate_mpa: tel.pressure_estimate_pa / 1e6,
                pressure_target_mpa: tel.pressure_target_pa / 1e6,
                load_force_estimate_n: tel.load_force_estimate_n,
                u_a: j.command.u_a,
                u_b: j.command.u_b,
                q_ref_deg: j.q_ref_rad.to_degrees(),
                q_deg: j.q_rad.to_degrees(),
                error_deg: (j.q_rad - j.q_ref_rad).to_degrees(),
                s1: tel.s1,
                mode: tel.mode as f64,
                return_setpoint_mpa: tel.return_setpoint_pa / 1e6,
                return_pressure_mpa: tel.return_pressure_pa / 1e6,
                funnel_violations: tel.funnel_violations as f64,
            };
            self.put(self.ch.control[k], time_ns, &msg)?;
            let msg = HydraulicsMsg {
                t_s: t,
                p_a_mpa: j.p_a_pa / 1e6,
                p_b_mpa: j.p_b_pa / 1e6,
                q_a_lpm: j.flow_a_m3_s * M3S_TO_LPM,
                q_b_lpm: j.flow_b_m3_s * M3S_TO_LPM,
                spool_a: j.spool_a,
                spool_b: j.spool_b,
                force_n: j.force_n,
                pressure_force_n: j.pressure_force_n,
                friction_n: j.friction_n,
                position_mm: j.x_m * 1e3,
                velocity_mm_s: j.v_m_s * 1e3,
            };
            self.put(self.ch.hydraulics[k], time_ns, &msg)?;
        }
        let msg = SupplyMsg {
            t_s: t,
            p_s_mpa: s.supply.pressure_pa / 1e6,
            q_pump_lpm: s.supply.pump_flow_m3_s * M3S_TO_LPM,
            q_relief_lpm: s.supply.relief_flow_m3_s * M3S_TO_LPM,
            target_mpa: s.supply.target_pa / 1e6,
            payload_kg: s.payload_kg,
        };
        self.put(self.ch.supply, time_ns, &msg)
    }

    /// A snapshot picture (PNG bytes) at time `t`.
    pub fn snapshot(&mut self, t: f64, png: Vec<u8>) -> Result<(), LogError> {
        let msg = CompressedImage::png(Timestamp::from_ns(ns(t)), "overview", png);
        self.put(self.ch.snapshot, ns(t), &msg)?;
        self.log(t, LogLevel::Info, &format!("snapshot at t = {t:.3} s"))
    }

    /// A line on /log.
    pub fn log(&mut self, t: f64, level: LogLevel, message: &str) -> Result<(), LogError> {
        let msg = Log {
            timestamp: Timestamp::from_ns(ns(t)),
            level,
            message: message.to_string(),
            name: "imstwin".into(),
            file: String::new(),
            line: 0,
        };
        self.put(self.ch.log, ns(t), &msg)
    }

    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Write the summary (metrics attached, a closing /log line) and
    /// finish the file, checking every step.
    pub fn finish(mut self, t: f64, metrics: &Metrics) -> Result<PathBuf, LogError> {
        let level = if metrics.failure.is_some() {
            LogLevel::Error
        } else if metrics.interrupted {
            LogLevel::Warning
        } else {
            LogLevel::Info
        };
        let what = match (&metrics.failure, metrics.interrupted) {
            (Some(f), _) => format!("run FAILED at t = {t:.3} s: {f}"),
            (None, true) => format!("run INTERRUPTED at t = {t:.3} s"),
            (None, false) => format!("run complete at t = {t:.3} s"),
        };
        self.log(t, level, &what)?;
        let json = serde_json::to_vec_pretty(metrics).unwrap_or_default();
        self.mcap.attach(
            "metrics.json",
            "application/json",
            &json,
            ns(t),
            super::foxglove::unix_ns(std::time::SystemTime::now()),
        )?;
        let path = self.path.clone();
        self.mcap.finish()?;
        Ok(path)
    }
}

/// One frame transform.
fn transform(
    timestamp: Timestamp,
    parent: &str,
    child: &str,
    pos: [f64; 3],
    quat_wxyz: [f64; 4],
) -> FrameTransform {
    FrameTransform {
        timestamp,
        parent_frame_id: parent.to_string(),
        child_frame_id: child.to_string(),
        translation: Vector3 {
            x: pos[0],
            y: pos[1],
            z: pos[2],
        },
        rotation: Quaternion::from_wxyz(quat_wxyz),
    }
}

/// When a file attached to the log was last changed [Unix ns] (0 unknown).
fn modified_ns(path: &Path) -> u64 {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .map(super::foxglove::unix_ns)
        .unwrap_or(0)
}
