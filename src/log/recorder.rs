//! Streams a twin's run into an MCAP file that opens in Foxglove: the URDF,
//! /tf, per-joint control, per-cylinder hydraulics, supply, energy,
//! snapshots and a log, with the scenario and MJCF attached.

use super::foxglove::{
    number_object_schema, CompressedImage, FoxgloveSchema, FrameTransform, FrameTransforms, Log,
    LogLevel, Quaternion, RobotDescription, Timestamp, Vector3,
};
use super::mcap_writer::{ChannelId, McapLog};
use super::urdf::{body_pose_in_parent, urdf_from_bodies, BodyInfo};
use super::LogError;
use crate::mujoco::Model;
use crate::scenario::{LoadedScenario, JOINTS};
use crate::sim::{Metrics, Twin};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const M3S_TO_LPM: f64 = 60_000.0;

#[derive(Serialize, Default)]
struct ControlMsg {
    t: f64,
    /// Piston coordinates [mm].
    reference: f64,
    measured: f64,
    truth: f64,
    error: f64,
    funnel_upper: f64,
    funnel_lower: f64,
    /// [mm/s]
    velocity_estimate: f64,
    velocity_true: f64,
    reference_velocity: f64,
    pressure_estimate_mpa: f64,
    u_a: f64,
    u_b: f64,
    /// Joint angles [deg].
    q_ref_deg: f64,
    q_deg: f64,
    error_deg: f64,
    s1: f64,
    mode: f64,
    return_setpoint_mpa: f64,
    return_pressure_mpa: f64,
    funnel_violations: f64,
}

#[derive(Serialize, Default)]
struct HydraulicsMsg {
    t: f64,
    p_a_mpa: f64,
    p_b_mpa: f64,
    q_a_lpm: f64,
    q_b_lpm: f64,
    spool_a: f64,
    spool_b: f64,
    force_kn: f64,
    friction_kn: f64,
    position_m: f64,
    velocity_m_s: f64,
}

#[derive(Serialize, Default)]
struct SupplyMsg {
    t: f64,
    p_s_mpa: f64,
    q_pump_lpm: f64,
    q_relief_lpm: f64,
    target_mpa: f64,
    payload_kg: f64,
}

#[derive(Serialize, Default)]
struct EnergyMsg {
    t: f64,
    pump_j: f64,
    useful_work_j: f64,
    throttle_loss_j: f64,
    relief_loss_j: f64,
    leakage_loss_j: f64,
    stored_change_j: f64,
    balance_error: f64,
}

fn fields<T: Serialize>(sample: &T) -> Vec<String> {
    match serde_json::to_value(sample) {
        Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// Nanoseconds of simulated time (MCAP log time starts at 0 = run start).
fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// The model's kinematic tree, mass properties and geometry, for the URDF.
// log: the extraction lives in urdf::bodies_from_model (dynamics, materials, collisions).
pub fn urdf_bodies(model: &Model) -> Vec<BodyInfo> {
    super::urdf::bodies_from_model(model, &BTreeMap::new())
}

struct Channels {
    tf: ChannelId,
    control: [ChannelId; 3],
    hydraulics: [ChannelId; 3],
    supply: ChannelId,
    energy: ChannelId,
    snapshot: ChannelId,
    log: ChannelId,
}

/// Writes one run's MCAP as it goes.
pub struct Recorder {
    mcap: McapLog,
    path: PathBuf,
    ch: Channels,
    body_names: Vec<String>,
    body_parents: Vec<usize>,
    next_log_t: f64,
    next_tf_t: f64,
    log_period: f64,
    tf_period: f64,
    messages: u64,
}

impl Recorder {
    /// Create the file, write metadata, attachments and the robot
    /// description.
    pub fn create(
        path: &Path,
        twin: &Twin,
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
            crate::mujoco::library_version().to_string(),
        );
        let mut mcap = McapLog::create(path, &meta)?;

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
                        mcap.attach(&name, "application/xml", &bytes, 0)?;
                    }
                }
            }
        }

        let model = twin.data().model();
        // log: joint effort/velocity limits from the hydraulics.
        let limits = super::urdf::joint_limits_of_twin(twin, &loaded.scenario);
        let bodies = super::urdf::bodies_from_model(model, &limits);
        let urdf = urdf_from_bodies("excavator", &bodies)?;
        let rd = mcap.channel(
            "/robot_description",
            RobotDescription::NAME,
            RobotDescription::JSON_SCHEMA,
        )?;
        mcap.write(rd, 0, &RobotDescription { data: urdf })?;

        let tf = mcap.channel(
            "/tf",
            "foxglove.FrameTransforms",
            FrameTransforms::JSON_SCHEMA,
        )?;
        let control_fields = fields(&ControlMsg::default());
        let hyd_fields = fields(&HydraulicsMsg::default());
        let cf: Vec<&str> = control_fields.iter().map(|s| s.as_str()).collect();
        let hf: Vec<&str> = hyd_fields.iter().map(|s| s.as_str()).collect();
        let mut control = [0; 3];
        let mut hydraulics = [0; 3];
        for j in 0..3 {
            control[j] = mcap.channel(
                &format!("/control/{}", JOINTS[j]),
                "imstwin.Control",
                &number_object_schema("imstwin.Control", &cf),
            )?;
            hydraulics[j] = mcap.channel(
                &format!("/hydraulics/{}_cyl", JOINTS[j]),
                "imstwin.Hydraulics",
                &number_object_schema("imstwin.Hydraulics", &hf),
            )?;
        }
        let sf = fields(&SupplyMsg::default());
        let ef = fields(&EnergyMsg::default());
        let supply = mcap.channel(
            "/hydraulics/supply",
            "imstwin.Supply",
            &number_object_schema(
                "imstwin.Supply",
                &sf.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            ),
        )?;
        let energy = mcap.channel(
            "/energy",
            "imstwin.Energy",
            &number_object_schema(
                "imstwin.Energy",
                &ef.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            ),
        )?;
        let snapshot = mcap.channel(
            "/snapshot",
            "foxglove.CompressedImage",
            CompressedImage::JSON_SCHEMA,
        )?;
        let log = mcap.channel("/log", "foxglove.Log", Log::JSON_SCHEMA)?;

        let body_names = bodies.iter().map(|b| b.name.clone()).collect();
        let body_parents = bodies.iter().map(|b| b.parent.unwrap_or(0)).collect();
        let sim = &loaded.scenario.sim;
        let mut rec = Recorder {
            mcap,
            path: path.to_path_buf(),
            ch: Channels {
                tf,
                control,
                hydraulics,
                supply,
                energy,
                snapshot,
                log,
            },
            body_names,
            body_parents,
            next_log_t: 0.0,
            next_tf_t: 0.0,
            log_period: 1.0 / sim.log_hz,
            tf_period: 1.0 / sim.tf_hz,
            messages: 0,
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

    /// Log what is due at the twin's current time.
    pub fn record(&mut self, twin: &Twin) -> Result<(), LogError> {
        let t = twin.time();
        let eps = 1e-9;
        if t + eps >= self.next_tf_t {
            self.next_tf_t += self.tf_period;
            self.write_tf(twin)?;
        }
        if t + eps >= self.next_log_t {
            self.next_log_t += self.log_period;
            self.write_signals(twin)?;
        }
        Ok(())
    }

    fn write_tf(&mut self, twin: &Twin) -> Result<(), LogError> {
        let d = twin.data();
        let (xpos, xquat) = (d.xpos(), d.xquat());
        let timestamp = Timestamp::from_ns(ns(twin.time()));
        let transforms = (1..self.body_names.len())
            .map(|b| {
                let p = self.body_parents[b];
                let (pos, quat) = body_pose_in_parent(xpos[p], xquat[p], xpos[b], xquat[b]);
                FrameTransform {
                    timestamp,
                    parent_frame_id: self.body_names[p].clone(),
                    child_frame_id: self.body_names[b].clone(),
                    translation: Vector3 {
                        x: pos[0],
                        y: pos[1],
                        z: pos[2],
                    },
                    rotation: Quaternion::from_wxyz(quat),
                }
            })
            .collect();
        self.mcap
            .write(self.ch.tf, ns(twin.time()), &FrameTransforms { transforms })?;
        self.messages += 1;
        Ok(())
    }

    fn write_signals(&mut self, twin: &Twin) -> Result<(), LogError> {
        let t = twin.time();
        let time_ns = ns(t);
        for j in 0..3 {
            let s = twin.joint(j);
            let ids = twin.joint_ids(j);
            let map = twin.cylinder_map(j);
            let q = twin.data().qpos()[ids.qpos];
            let truth = twin.data().ten_length()[ids.tendon] - map.retracted_m;
            let tel = &s.telemetry;
            let msg = ControlMsg {
                t,
                // The reference at this instant (the controller's is held from
                // its last tick, up to a control period older).
                reference: map.piston(s.q_ref).0 * 1e3,
                measured: s.measurement.position_m * 1e3,
                truth: truth * 1e3,
                error: (truth - map.piston(s.q_ref).0) * 1e3,
                funnel_upper: tel.funnel_upper_m * 1e3,
                funnel_lower: tel.funnel_lower_m * 1e3,
                velocity_estimate: tel.velocity_estimate_m_s * 1e3,
                velocity_true: twin.data().ten_velocity()[ids.tendon] * 1e3,
                reference_velocity: s.reference.velocity_m_s * 1e3,
                pressure_estimate_mpa: tel.pressure_estimate_pa / 1e6,
                u_a: s.command.u_a,
                u_b: s.command.u_b,
                q_ref_deg: s.q_ref.to_degrees(),
                q_deg: q.to_degrees(),
                error_deg: (q - s.q_ref).to_degrees(),
                s1: tel.s1,
                mode: tel.mode as f64,
                return_setpoint_mpa: tel.return_setpoint_pa / 1e6,
                return_pressure_mpa: tel.return_pressure_pa / 1e6,
                funnel_violations: tel.funnel_violations as f64,
            };
            self.mcap.write(self.ch.control[j], time_ns, &msg)?;
            let a = twin.actuator_state(j);
            let msg = HydraulicsMsg {
                t,
                p_a_mpa: a.p_a_pa / 1e6,
                p_b_mpa: a.p_b_pa / 1e6,
                q_a_lpm: a.flow_a_m3_s * M3S_TO_LPM,
                q_b_lpm: a.flow_b_m3_s * M3S_TO_LPM,
                spool_a: a.spool_a,
                spool_b: a.spool_b,
                force_kn: a.mean_force_n / 1e3,
                friction_kn: a.friction_n / 1e3,
                position_m: a.position_m,
                velocity_m_s: twin.data().ten_velocity()[ids.tendon],
            };
            self.mcap.write(self.ch.hydraulics[j], time_ns, &msg)?;
        }
        let s = twin.supply_state();
        let msg = SupplyMsg {
            t,
            p_s_mpa: s.pressure_pa / 1e6,
            q_pump_lpm: s.pump_flow_m3_s * M3S_TO_LPM,
            q_relief_lpm: s.relief_flow_m3_s * M3S_TO_LPM,
            target_mpa: s.target_pa / 1e6,
            payload_kg: twin.payload_kg(),
        };
        self.mcap.write(self.ch.supply, time_ns, &msg)?;
        let e = twin.circuit().energy_ledger();
        let msg = EnergyMsg {
            t,
            pump_j: e.pump_j,
            useful_work_j: e.useful_work_j,
            throttle_loss_j: e.throttle_j,
            relief_loss_j: e.relief_j,
            leakage_loss_j: e.leakage_j,
            stored_change_j: e.stored_change_j,
            balance_error: e.balance_error,
        };
        self.mcap.write(self.ch.energy, time_ns, &msg)?;
        self.messages += 8;
        Ok(())
    }

    /// A snapshot picture (PNG bytes) at time `t`.
    pub fn snapshot(&mut self, t: f64, png: Vec<u8>) -> Result<(), LogError> {
        let msg = CompressedImage::png(Timestamp::from_ns(ns(t)), "overview", png);
        self.mcap.write(self.ch.snapshot, ns(t), &msg)?;
        self.messages += 1;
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
        self.mcap.write(self.ch.log, ns(t), &msg)?;
        self.messages += 1;
        Ok(())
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
        self.mcap
            .attach("metrics.json", "application/json", &json, ns(t))?;
        let path = self.path.clone();
        self.mcap.finish()?;
        Ok(path)
    }
}
