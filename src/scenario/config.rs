//! The scenario file's layout. Every struct rejects unknown keys and has
//! defaults, so a short file works; units are in the key names or the doc
//! comments.

use super::Check;
use crate::control::{C1Params, ConfigError, OpenLoopParams, PidParams, SensorParams};
use crate::hydraulics::{
    CylinderParams, EdgeLinearisation, FluidParams, ForceOutput, ParamError, SupplyParams,
    ValveParams,
};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The three joints, in the order used everywhere (arrays of three).
pub const JOINTS: [&str; 3] = ["boom", "arm", "bucket"];

/// One experiment.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Simulated time [s].
    pub duration: f64,
    /// Seed of every random stream of the run (sensor noise, sweeps).
    #[serde(default)]
    pub seed: u64,
    /// One line saying what the experiment is.
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub machine: MachineConfig,
    #[serde(default)]
    pub supply: SupplyParams,
    #[serde(default)]
    pub sensors: SensorParams,
    #[serde(default)]
    pub sim: SimConfig,
    #[serde(default)]
    pub controller: ControllerConfig,
    #[serde(default)]
    pub trajectory: TrajectoryConfig,
    /// Where the machine starts (default: on the reference at t = 0).
    #[serde(default)]
    pub initial: InitialConfig,
    #[serde(default)]
    pub payload: PayloadConfig,
    #[serde(default)]
    pub soil: SoilConfig,
    #[serde(default)]
    pub snapshots: SnapshotConfig,
    /// Parameter distributions for `imstwin sweep`.
    #[serde(default)]
    pub sweep: SweepConfig,
}

/// The machine: its MJCF and the hydraulic hardware on each joint.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MachineConfig {
    /// MJCF scene, relative to the scenario file's folder.
    pub mjcf: PathBuf,
    /// Tank (return line) pressure [Pa gauge]: return filter and cooler.
    pub tank_pressure_pa: f64,
    /// How the orifice edges enter the implicit pressure update.
    pub edge_linearisation: EdgeLinearisation,
    /// Which pin force goes to MuJoCo: end of step (symplectic) or mean.
    pub force_output: ForceOutput,
    pub fluid: FluidParams,
    pub boom: ActuatorConfig,
    pub arm: ActuatorConfig,
    pub bucket: ActuatorConfig,
}

impl Default for MachineConfig {
    fn default() -> Self {
        MachineConfig {
            mjcf: PathBuf::from("../mjcf/scene.xml"),
            tank_pressure_pa: 0.02e6,
            edge_linearisation: EdgeLinearisation::default(),
            force_output: ForceOutput::default(),
            fluid: FluidParams::default(),
            boom: ActuatorConfig::boom(),
            arm: ActuatorConfig::arm(),
            bucket: ActuatorConfig::bucket(),
        }
    }
}

impl MachineConfig {
    pub fn actuator(&self, joint: usize) -> &ActuatorConfig {
        match joint {
            0 => &self.boom,
            1 => &self.arm,
            _ => &self.bucket,
        }
    }
}

/// One cylinder with its two IMS port valves. The stroke and retracted
/// length come from the MJCF tendon range (one source of truth).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// The stroke is taken from the MJCF tendon range; `stroke_m` here is
    /// ignored (one source of truth for the geometry).
    pub cylinder: CylinderParams,
    /// The valve type on both ports (one 3-way valve per chamber).
    pub valve: ValveParams,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        ActuatorConfig::boom()
    }
}

impl ActuatorConfig {
    /// Bore/rod of the machine's cylinders; basis in `mjcf/README.md`.
    fn sized(bore_m: f64, rod_m: f64, rated_flow_lpm: f64) -> Self {
        let cylinder = CylinderParams {
            bore_m,
            rod_m,
            ..CylinderParams::default()
        };
        let valve = ValveParams {
            rated_flow_lpm,
            ..ValveParams::default()
        };
        ActuatorConfig { cylinder, valve }
    }
    pub fn boom() -> Self {
        Self::sized(0.110, 0.060, 75.0)
    }
    pub fn arm() -> Self {
        Self::sized(0.095, 0.055, 75.0)
    }
    pub fn bucket() -> Self {
        Self::sized(0.085, 0.050, 50.0)
    }
}

/// Step sizes and logging rates.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// MuJoCo physics step [s]; the hydraulics sub-step inside it.
    pub physics_dt: f64,
    /// Controller period [s] (10 ms on the paper's rig), zero-order hold.
    pub control_dt: f64,
    /// Rate of the /control and /hydraulics channels [Hz].
    pub log_hz: f64,
    /// Rate of /tf [Hz] (Foxglove's 3-D panel; >= 30 Hz).
    pub tf_hz: f64,
    /// Largest hydraulic sub-step [s] inside one physics step.
    pub hydraulic_substep: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            physics_dt: 0.001,
            control_dt: 0.01,
            log_hz: 100.0,
            tf_hz: 50.0,
            hydraulic_substep: 5.0e-4,
        }
    }
}

/// Which controller runs, and the gains of each kind per joint.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `c1`, `c2`, `pid` or `open-loop` (the command line may override).
    pub kind: String,
    pub c1: PerJoint<C1Params>,
    pub pid: PerJoint<PidParams>,
    pub open_loop: PerJoint<OpenLoopParams>,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: "c1".into(),
            c1: PerJoint::default(),
            pid: PerJoint::default(),
            open_loop: PerJoint::default(),
        }
    }
}

/// The controller kinds `kind` may name.
pub use crate::control::registry::CONTROLLERS;

/// One value per joint.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerJoint<T> {
    pub boom: T,
    pub arm: T,
    pub bucket: T,
}

impl<T> PerJoint<T> {
    pub fn get(&self, joint: usize) -> &T {
        match joint {
            0 => &self.boom,
            1 => &self.arm,
            _ => &self.bucket,
        }
    }
}

/// The reference motion.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
pub enum TrajectoryConfig {
    /// Hold the initial pose.
    Hold,
    /// Joint-space waypoints, minimum-jerk between them.
    Joint { waypoints: Vec<JointWaypoint> },
    /// Bucket-tip path: straight lines between waypoints in the arm's plane,
    /// minimum-jerk along each line, through the arm's inverse kinematics.
    Tip { waypoints: Vec<TipWaypoint> },
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig::Hold
    }
}

/// A joint-space waypoint [s, deg].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointWaypoint {
    pub t: f64,
    pub boom_deg: f64,
    pub arm_deg: f64,
    pub bucket_deg: f64,
}

/// A bucket-tip waypoint: time [s], tip position in the arm's plane [m]
/// (x forward of the machine origin, z up, ground at z = 0) and the bucket's
/// absolute pitch [deg] (angle of the pivot-to-tip line below horizontal).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipWaypoint {
    pub t: f64,
    pub x_m: f64,
    pub z_m: f64,
    pub pitch_deg: f64,
}

/// The machine's initial state.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialConfig {
    /// Joint angles [deg] (boom, arm, bucket) at t = 0; absent: the
    /// reference's angles at t = 0, so the run starts with zero error.
    pub pose_deg: Option<[f64; 3]>,
}

/// A payload in the bucket: a point mass that appears with a ramp.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PayloadConfig {
    /// Mass at full load [kg] (0 = none). 1 t/m^3 loose soil x 0.25 m^3
    /// bucket ~ 400 kg; basis in docs/scenarios.md.
    pub mass_kg: f64,
    /// Time the load starts to come in [s].
    pub start_s: f64,
    /// Time over which it comes in [s] (0 = at once).
    pub ramp_s: f64,
    /// Time it is dumped [s] (negative = never).
    pub dump_s: f64,
    /// Centre of the load in the bucket's body frame [m].
    pub point: [f64; 3],
}

impl Default for PayloadConfig {
    fn default() -> Self {
        PayloadConfig {
            mass_kg: 0.0,
            start_s: 0.0,
            ramp_s: 0.0,
            dump_s: -1.0,
            point: [0.0, 0.0, -0.3],
        }
    }
}

/// Soil cutting resistance on the bucket tip when it is below the ground:
/// the fundamental earthmoving equation (Reece 1964; McKyes, *Soil Cutting
/// and Tillage*, 1985): `F = w (gamma g d^2 N_g + c d N_c + q d N_q)`,
/// acting against the tip's velocity, with a normal (lifting) part.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SoilConfig {
    pub enabled: bool,
    /// Ground height [m].
    pub ground_z_m: f64,
    /// Cutting width (bucket width) [m].
    pub width_m: f64,
    /// Soil density [kg/m^3].
    pub density_kg_m3: f64,
    /// Cohesion [Pa].
    pub cohesion_pa: f64,
    /// Surcharge pressure [Pa].
    pub surcharge_pa: f64,
    /// Dimensionless factors N_gamma, N_c, N_q (McKyes, loose-medium soil,
    /// 45 deg rake: ~ 1.5, 2.5, 2.0).
    pub n_gamma: f64,
    pub n_c: f64,
    pub n_q: f64,
    /// Normal-to-tangential force ratio (penetration resistance pushing the
    /// tip up) [-].
    pub normal_ratio: f64,
    /// Velocity scale for the force's onset [m/s] (smooth direction).
    pub velocity_scale_m_s: f64,
    /// Viscous penetration resistance [N s/m] per m depth, for stability
    /// of a bucket held still in the soil.
    pub damping_n_s_m2: f64,
}

impl Default for SoilConfig {
    fn default() -> Self {
        SoilConfig {
            enabled: false,
            ground_z_m: 0.0,
            width_m: 0.8,
            density_kg_m3: 1700.0,
            cohesion_pa: 8.0e3,
            surcharge_pa: 0.0,
            n_gamma: 1.5,
            n_c: 2.5,
            n_q: 2.0,
            normal_ratio: 0.4,
            velocity_scale_m_s: 0.02,
            damping_n_s_m2: 2.0e4,
        }
    }
}

/// Snapshot pictures carried in the MCAP (topic /snapshot).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SnapshotConfig {
    /// Times [s] within the run.
    pub times: Vec<f64>,
    pub width: u32,
    pub height: u32,
    /// Fixed camera name in the MJCF.
    pub camera: String,
}

impl Default for SnapshotConfig {
    fn default() -> Self {
        SnapshotConfig {
            times: Vec::new(),
            width: 640,
            height: 480,
            camera: "overview".into(),
        }
    }
}

/// Distributions of the Monte-Carlo sweep: each a relative spread around
/// the scenario's value (uniform in `[1 - s, 1 + s]`), or an absolute range
/// for the payload.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    /// Payload mass range [kg], uniform.
    pub payload_kg: [f64; 2],
    /// Relative spread of the oil bulk modulus.
    pub bulk_modulus_rel: f64,
    /// Relative spread of cylinder friction (viscous and Coulomb).
    pub friction_rel: f64,
    /// Relative spread of the valves' rated flow (valve gain).
    pub valve_gain_rel: f64,
    /// Sensor noise scale range, uniform (1 = the scenario's noise).
    pub noise_scale: [f64; 2],
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            payload_kg: [0.0, 0.0],
            bulk_modulus_rel: 0.0,
            friction_rel: 0.0,
            valve_gain_rel: 0.0,
            noise_scale: [1.0, 1.0],
        }
    }
}

impl Scenario {
    /// The smallest valid scenario: hold the home pose for a second with
    /// every default (what `snapshot` without a scenario stands on).
    pub fn minimal() -> Scenario {
        Scenario {
            duration: 1.0,
            seed: 0,
            description: String::new(),
            machine: MachineConfig::default(),
            supply: SupplyParams::default(),
            sensors: SensorParams::default(),
            sim: SimConfig::default(),
            controller: ControllerConfig::default(),
            trajectory: TrajectoryConfig::Hold,
            initial: InitialConfig::default(),
            payload: PayloadConfig::default(),
            soil: SoilConfig::default(),
            snapshots: SnapshotConfig::default(),
            sweep: SweepConfig::default(),
        }
    }

    /// Check every value against its allowed range and relations between
    /// keys.
    pub fn validate(&self, c: &mut Check) {
        c.positive("duration", self.duration, 3600.0);
        let s = &self.sim;
        c.range("sim.physics_dt", s.physics_dt, 1e-5, 0.01);
        c.range("sim.control_dt", s.control_dt, 1e-4, 0.1);
        if s.physics_dt.is_finite() && s.control_dt.is_finite() {
            c.require(
                s.physics_dt <= s.control_dt,
                "sim.physics_dt",
                s.physics_dt,
                format!("must not exceed sim.control_dt = {}", s.control_dt),
            );
        }
        c.range("sim.log_hz", s.log_hz, 1.0, 10_000.0);
        c.range("sim.tf_hz", s.tf_hz, 1.0, 1000.0);
        c.range("sim.hydraulic_substep", s.hydraulic_substep, 1e-6, 0.01);
        c.range(
            "machine.tank_pressure_pa",
            self.machine.tank_pressure_pa,
            0.0,
            2.0e6,
        );
        c.require(
            CONTROLLERS.contains(&self.controller.kind.as_str()),
            "controller.kind",
            format!("\"{}\"", self.controller.kind),
            format!("allowed: {}", CONTROLLERS.join(", ")),
        );
        for (j, name) in JOINTS.iter().enumerate() {
            let a = self.machine.actuator(j);
            // The cylinder's and valve's own checks prefix their table names.
            hyd(c, &format!("machine.{name}"), a.cylinder.validate());
            hyd(c, &format!("machine.{name}"), a.valve.validate());
            ctl(
                c,
                self.controller
                    .c1
                    .get(j)
                    .validate_at(&format!("controller.c1.{name}")),
            );
            ctl(
                c,
                self.controller
                    .pid
                    .get(j)
                    .validate_at(&format!("controller.pid.{name}")),
            );
            ctl(
                c,
                self.controller
                    .open_loop
                    .get(j)
                    .validate_at(&format!("controller.open_loop.{name}")),
            );
        }
        hyd(c, "machine.fluid", self.machine.fluid.validate());
        hyd(c, "supply", self.supply.validate());
        ctl(c, self.sensors.validate_at("sensors"));
        self.validate_trajectory(c);
        if let Some(p) = self.initial.pose_deg {
            for (k, v) in p.iter().enumerate() {
                c.range(&format!("initial.pose_deg[{k}]"), *v, -180.0, 180.0);
            }
        }
        let p = &self.payload;
        c.non_negative("payload.mass_kg", p.mass_kg, 5000.0);
        c.non_negative("payload.start_s", p.start_s, 3600.0);
        c.non_negative("payload.ramp_s", p.ramp_s, 3600.0);
        if p.dump_s >= 0.0 {
            c.require(
                p.dump_s >= p.start_s,
                "payload.dump_s",
                p.dump_s,
                format!(
                    "must be >= payload.start_s = {} (or negative for never)",
                    p.start_s
                ),
            );
        }
        for (i, v) in p.point.iter().enumerate() {
            c.range(&format!("payload.point[{i}]"), *v, -2.0, 2.0);
        }
        let s = &self.soil;
        if s.enabled {
            c.range("soil.ground_z_m", s.ground_z_m, -5.0, 5.0);
            c.positive("soil.width_m", s.width_m, 5.0);
            c.positive("soil.density_kg_m3", s.density_kg_m3, 3000.0);
            c.non_negative("soil.cohesion_pa", s.cohesion_pa, 1e6);
            c.non_negative("soil.surcharge_pa", s.surcharge_pa, 1e6);
            c.non_negative("soil.n_gamma", s.n_gamma, 100.0);
            c.non_negative("soil.n_c", s.n_c, 100.0);
            c.non_negative("soil.n_q", s.n_q, 100.0);
            c.non_negative("soil.normal_ratio", s.normal_ratio, 5.0);
            c.positive("soil.velocity_scale_m_s", s.velocity_scale_m_s, 1.0);
            c.non_negative("soil.damping_n_s_m2", s.damping_n_s_m2, 1e7);
        }
        let sn = &self.snapshots;
        c.range("snapshots.width", sn.width as f64, 16.0, 1280.0);
        c.range("snapshots.height", sn.height as f64, 16.0, 960.0);
        for (i, t) in sn.times.iter().enumerate() {
            c.range(
                &format!("snapshots.times[{i}]"),
                *t,
                0.0,
                self.duration.max(0.0),
            );
        }
        let w = &self.sweep;
        c.range("sweep.payload_kg[0]", w.payload_kg[0], 0.0, 5000.0);
        c.range(
            "sweep.payload_kg[1]",
            w.payload_kg[1],
            w.payload_kg[0].max(0.0),
            5000.0,
        );
        c.range("sweep.bulk_modulus_rel", w.bulk_modulus_rel, 0.0, 0.9);
        c.range("sweep.friction_rel", w.friction_rel, 0.0, 0.9);
        c.range("sweep.valve_gain_rel", w.valve_gain_rel, 0.0, 0.9);
        c.range("sweep.noise_scale[0]", w.noise_scale[0], 0.0, 100.0);
        c.range(
            "sweep.noise_scale[1]",
            w.noise_scale[1],
            w.noise_scale[0].max(0.0),
            100.0,
        );
    }

    fn validate_trajectory(&self, c: &mut Check) {
        let times: Vec<f64> = match &self.trajectory {
            TrajectoryConfig::Hold => return,
            TrajectoryConfig::Joint { waypoints } => {
                for (i, w) in waypoints.iter().enumerate() {
                    for (k, v) in [
                        ("boom_deg", w.boom_deg),
                        ("arm_deg", w.arm_deg),
                        ("bucket_deg", w.bucket_deg),
                    ] {
                        c.range(&format!("trajectory.waypoints[{i}].{k}"), v, -180.0, 180.0);
                    }
                }
                waypoints.iter().map(|w| w.t).collect()
            }
            TrajectoryConfig::Tip { waypoints } => {
                for (i, w) in waypoints.iter().enumerate() {
                    c.range(
                        &format!("trajectory.waypoints[{i}].x_m"),
                        w.x_m,
                        -20.0,
                        20.0,
                    );
                    c.range(
                        &format!("trajectory.waypoints[{i}].z_m"),
                        w.z_m,
                        -20.0,
                        20.0,
                    );
                    c.range(
                        &format!("trajectory.waypoints[{i}].pitch_deg"),
                        w.pitch_deg,
                        -360.0,
                        360.0,
                    );
                }
                waypoints.iter().map(|w| w.t).collect()
            }
        };
        if times.is_empty() {
            c.fail("trajectory.waypoints", "[]", "needs at least one waypoint");
            return;
        }
        for (i, t) in times.iter().enumerate() {
            c.range(&format!("trajectory.waypoints[{i}].t"), *t, 0.0, 3600.0);
            if i > 0 && *t <= times[i - 1] {
                c.fail(
                    &format!("trajectory.waypoints[{i}].t"),
                    t,
                    format!(
                        "waypoint times must increase (previous is {})",
                        times[i - 1]
                    ),
                );
            }
        }
    }
}

/// Fold a hydraulic parameter error into the check, under `prefix`.
fn hyd(c: &mut Check, prefix: &str, r: Result<(), ParamError>) {
    match r {
        Ok(()) => {}
        Err(ParamError::OutOfRange {
            key,
            value,
            allowed,
        }) => c.fail(
            &format!("{prefix}.{key}"),
            value,
            format!("allowed range is {allowed}"),
        ),
        Err(ParamError::Inconsistent { key, value, detail }) => {
            c.fail(&format!("{prefix}.{key}"), value, detail)
        }
        Err(ParamError::Missing { key, detail }) => {
            c.fail(&format!("{prefix}.{key}"), "(missing)", detail)
        }
    }
}

/// Fold a controller or sensor parameter error into the check.
fn ctl(c: &mut Check, r: Result<(), ConfigError>) {
    if let Err(e) = r {
        c.fail(&e.key, e.got, format!("must be {}", e.allowed));
    }
}
