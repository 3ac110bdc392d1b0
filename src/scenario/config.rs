//! The scenario file's layout. Every struct rejects unknown keys and has
//! defaults, so a short file works; units are in the key names or the doc
//! comments.

use super::as_built::{Build, Drawer, Tolerances};
use super::joints::{builtin_joints, JointParams, Joints, MACHINE_KEYS};
use super::nominal::NominalConfig;
use super::soil::SoilConfig;
use super::Check;
use super::ScenarioError;
use crate::control::{C1Params, ConfigError, OpenLoopParams, PidParams, SensorParams};
use crate::hydraulics::{
    CylinderParams, EdgeLinearisation, FluidParams, ForceOutput, ParamError, SupplyParams,
    ValveParams,
};
use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::BTreeMap;
use std::path::PathBuf;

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
    /// The sensors' streams are seeded from the top-level `seed`; the key
    /// `sensors.seed` is refused and not written out.
    #[serde(default, serialize_with = "sensors_without_seed")]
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
///
/// In the file the joints are tables beside the shared keys:
/// `[machine.boom.cylinder]`, `[machine.arm.valve]`; a joint may not be
/// named like a shared key ([`MACHINE_KEYS`]).
#[derive(Debug, Clone, PartialEq)]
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
    /// The plant as built to tolerance (`"as-built"`, default) or exactly
    /// the values of this table (`"datasheet"`); see `as_built.rs`.
    pub build: Build,
    /// `[machine.tolerances]`: the ranges the as-built machine is drawn from.
    pub tolerances: Tolerances,
    /// One actuator per joint, keyed by the joint's MJCF name.
    pub joints: BTreeMap<String, ActuatorConfig>,
}

impl Default for MachineConfig {
    fn default() -> Self {
        MachineConfig {
            mjcf: PathBuf::from("../mjcf/scene.xml"),
            tank_pressure_pa: 0.05e6,
            edge_linearisation: EdgeLinearisation::default(),
            force_output: ForceOutput::default(),
            fluid: FluidParams::default(),
            build: Build::default(),
            tolerances: Tolerances::default(),
            joints: builtin_joints()
                .filter_map(|j| ActuatorConfig::defaults_of(j).map(|a| (j.to_string(), a)))
                .collect(),
        }
    }
}

impl MachineConfig {
    /// The actuator of joint `name`: the file's table merged onto that
    /// joint's defaults. An error when the joint has neither.
    pub fn actuator(&self, name: &str) -> Result<ActuatorConfig, ScenarioError> {
        self.joints
            .get(name)
            .cloned()
            .ok_or_else(|| ScenarioError::Joint {
                key: format!("machine.{name}"),
                message: format!(
                    "joint `{name}` has no [machine.{name}] table and no built-in defaults \
                 (joints with defaults: {})",
                    builtin_joints().collect::<Vec<_>>().join(", ")
                ),
            })
    }
}

impl MachineConfig {
    /// The plant the run simulates, from the scenario's `seed`: the fluid
    /// and each joint's actuator as built (`build = "as-built"`, within
    /// `[machine.tolerances]`), or the values of this table (`"datasheet"`).
    /// The link masses are drawn where the MJCF is loaded (the builder),
    /// with the same drawer.
    pub fn built(&self, seed: u64) -> (FluidParams, BTreeMap<String, ActuatorConfig>) {
        match self.build {
            Build::Datasheet => (self.fluid.clone(), self.joints.clone()),
            Build::AsBuilt => {
                let d = self.drawer(seed);
                (
                    d.fluid(&self.fluid),
                    self.joints
                        .iter()
                        .map(|(n, a)| (n.clone(), d.actuator(n, a)))
                        .collect(),
                )
            }
        }
    }

    /// The drawer of this machine's tolerances for `seed` (tolerances 0
    /// under `build = "datasheet"`).
    pub fn drawer(&self, seed: u64) -> Drawer {
        let tol = match self.build {
            Build::AsBuilt => self.tolerances.clone(),
            Build::Datasheet => Tolerances::none(),
        };
        Drawer { seed, tol }
    }
}

impl Serialize for MachineConfig {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("mjcf", &self.mjcf)?;
        m.serialize_entry("tank_pressure_pa", &self.tank_pressure_pa)?;
        m.serialize_entry("edge_linearisation", &self.edge_linearisation)?;
        m.serialize_entry("force_output", &self.force_output)?;
        m.serialize_entry("fluid", &self.fluid)?;
        m.serialize_entry("build", &self.build)?;
        m.serialize_entry("tolerances", &self.tolerances)?;
        for (k, v) in &self.joints {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for MachineConfig {
    /// Shared keys not given take `MachineConfig::default()`'s values (the
    /// parser has merged the file onto the defaults before this runs);
    /// only the joints given are kept.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = MachineConfig;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(
                    f,
                    "the [machine] table: {} and one table per joint",
                    MACHINE_KEYS.join(", ")
                )
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<MachineConfig, A::Error> {
                let mut m = MachineConfig {
                    joints: BTreeMap::new(),
                    ..MachineConfig::default()
                };
                while let Some(k) = map.next_key::<String>()? {
                    match k.as_str() {
                        "mjcf" => m.mjcf = map.next_value()?,
                        "tank_pressure_pa" => m.tank_pressure_pa = map.next_value()?,
                        "edge_linearisation" => m.edge_linearisation = map.next_value()?,
                        "force_output" => m.force_output = map.next_value()?,
                        "fluid" => m.fluid = map.next_value()?,
                        "build" => m.build = map.next_value()?,
                        "tolerances" => m.tolerances = map.next_value()?,
                        _ => {
                            let a: ActuatorConfig = map.next_value()?;
                            m.joints.insert(k, a);
                        }
                    }
                }
                Ok(m)
            }
        }
        d.deserialize_map(V)
    }
}

/// One cylinder with its two IMS port valves. The stroke and retracted
/// length come from the MJCF tendon range (one source of truth): the key
/// `cylinder.stroke_m` is refused in a scenario and not written out.
///
/// No `Default`: each joint has its own ([`ActuatorConfig::defaults_of`]);
/// the field defaults below only fill a table the parser has not merged
/// (its first, syntax-level pass).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorConfig {
    #[serde(default)]
    pub cylinder: CylinderParams,
    /// The valve type on both ports (one 3-way valve per chamber).
    #[serde(default)]
    pub valve: ValveParams,
}

impl Serialize for ActuatorConfig {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{Error, SerializeStruct};
        let mut cylinder = toml::Value::try_from(&self.cylinder).map_err(S::Error::custom)?;
        if let Some(t) = cylinder.as_table_mut() {
            t.remove("stroke_m");
        }
        let mut st = s.serialize_struct("ActuatorConfig", 2)?;
        st.serialize_field("cylinder", &cylinder)?;
        st.serialize_field("valve", &self.valve)?;
        st.end()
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

/// The defaults of one built-in actuator.
type BuiltinActuator = fn() -> ActuatorConfig;

/// The built-in hydraulic hardware of the shipped excavator front
/// (`mjcf/scene.xml`), by the name of the joint it drives: a joint of one of
/// these names takes it as its defaults; any other joint needs complete
/// tables in the scenario.
pub(super) const BUILTIN_ACTUATORS: [(&str, BuiltinActuator); 3] = [
    ("boom", ActuatorConfig::boom),
    ("arm", ActuatorConfig::arm),
    ("bucket", ActuatorConfig::bucket),
];

impl JointParams for ActuatorConfig {
    const KEY: &'static str = "machine";
    fn defaults_of(joint: &str) -> Option<Self> {
        BUILTIN_ACTUATORS
            .iter()
            .find(|(name, _)| *name == joint)
            .map(|(_, make)| make())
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
    /// How the hydraulics and MuJoCo share a physics step
    /// (docs/hydraulics.md, "Coupling to MuJoCo").
    pub coupling: Coupling,
}

/// How the hydraulics and MuJoCo's semi-implicit Euler step share a
/// physics step (docs/hydraulics.md, "Coupling to MuJoCo").
///
/// MuJoCo's Euler step moves the pin with the velocity at the step's END
/// (`x_n+1 = x_n + dt v_n+1`): velocities live on the half steps, positions
/// and forces on the whole steps, a leapfrog. `Staggered` keeps that
/// arrangement: the force over `[t_n, t_n+1]` is the pressure force at
/// `t_n`, and the hydraulics integrate the interval MuJoCo has just taken
/// with the displacement it integrated, so the chamber volumes are an exact
/// function of the piston position and the oil spring is stepped
/// symplectically (no numerical damping; frequency error `(w dt)^2 / 24`).
/// `Predicted` and `Held` advance the hydraulics over `[t_n, t_n+1]` before
/// MuJoCo's step and send the pressure force at `t_n+1`: a force one step
/// early. With the chambers displaced at `2 v_n - v_n-1` (`Predicted`) that
/// early force is the oil spring evaluated one step ahead, a damper of
/// `k dt` (damping ratio `w dt / 2` on every closed-valve mode: 0.018 at
/// 5.75 Hz, 0.094 at 30 Hz); with `v_n` (`Held`) the spring is in step but
/// the valve flows run one step ahead of the displacement, a first-order
/// error (PID bucket MAE 1.3 % between 1 ms and 0.25 ms).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coupling {
    /// Hydraulics over the step MuJoCo has taken, force at the step's
    /// start (default).
    #[default]
    Staggered,
    /// Hydraulics ahead, chambers displaced at `2 v_n - v_n-1`.
    Predicted,
    /// Hydraulics ahead, chambers displaced at `v_n`.
    Held,
}

impl Coupling {
    /// True if the hydraulics integrate the step MuJoCo has just taken
    /// (`Staggered`), false if they run ahead of it.
    pub fn trails(self) -> bool {
        self == Coupling::Staggered
    }

    /// The speed the chambers are displaced with over a step that runs
    /// ahead of MuJoCo [m/s], from this step's piston speed `v` and the
    /// previous step's (`None` on the first step, which holds `v`). Not
    /// used by `Staggered`, which displaces them by what MuJoCo integrated.
    pub fn displacement_m_s(self, v: f64, v_prev: Option<f64>) -> f64 {
        match (self, v_prev) {
            (Coupling::Predicted, Some(prev)) => 2.0 * v - prev,
            _ => v,
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            physics_dt: 0.001,
            control_dt: 0.01,
            log_hz: 100.0,
            tf_hz: 50.0,
            hydraulic_substep: 5.0e-4,
            coupling: Coupling::default(),
        }
    }
}

/// Which controller runs, the gains of each kind per joint, and the
/// controllers' model of the plant.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `c1`, `c2`, `pid` or `open-loop` (the command line may override).
    pub kind: String,
    /// `[controller.c1.<joint>]` (C2 uses the same tables).
    pub c1: Joints<C1Params>,
    /// `[controller.pid.<joint>]`.
    pub pid: Joints<PidParams>,
    /// `[controller.open_loop.<joint>]`.
    pub open_loop: Joints<OpenLoopParams>,
    /// `[controller.nominal]`: what the controllers believe about the plant.
    pub nominal: NominalConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: "c1".into(),
            c1: Joints::defaults(),
            pid: Joints::defaults(),
            open_loop: Joints::defaults(),
            nominal: NominalConfig::default(),
        }
    }
}

/// The reference motion.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
pub enum TrajectoryConfig {
    /// Hold the initial pose.
    #[default]
    Hold,
    /// Joint-space waypoints, minimum-jerk between them.
    Joint { waypoints: Vec<JointWaypoint> },
    /// Bucket-tip path: straight lines between waypoints in the arm's plane,
    /// minimum-jerk along each line, through the arm's inverse kinematics.
    Tip { waypoints: Vec<TipWaypoint> },
}

/// A joint-space waypoint: time [s] and one angle [deg] per actuated joint,
/// written `<joint>_deg` (`{ t = 1.0, boom_deg = 5.0, arm_deg = -3.0,
/// bucket_deg = 10.0 }` for the shipped MJCF). The builder checks that the
/// names are exactly the model's actuated joints.
#[derive(Debug, Clone, PartialEq)]
pub struct JointWaypoint {
    pub t: f64,
    /// Angle [deg] by joint name (without the `_deg` suffix).
    pub deg: BTreeMap<String, f64>,
}

impl Serialize for JointWaypoint {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(1 + self.deg.len()))?;
        m.serialize_entry("t", &self.t)?;
        for (name, v) in &self.deg {
            m.serialize_entry(&format!("{name}_deg"), v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for JointWaypoint {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = JointWaypoint;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a waypoint `{ t = <s>, <joint>_deg = <deg>, ... }`")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<JointWaypoint, A::Error> {
                use serde::de::Error;
                let mut t = None;
                let mut deg = BTreeMap::new();
                while let Some(key) = map.next_key::<String>()? {
                    if key == "t" {
                        t = Some(map.next_value::<f64>()?);
                    } else if let Some(name) = key.strip_suffix("_deg").filter(|n| !n.is_empty()) {
                        if deg
                            .insert(name.to_string(), map.next_value::<f64>()?)
                            .is_some()
                        {
                            return Err(A::Error::custom(format!("duplicate field `{key}`")));
                        }
                    } else {
                        return Err(A::Error::custom(format!(
                            "unknown field `{key}`, expected `t` or `<joint>_deg` (boom_deg, arm_deg, bucket_deg, ...)"
                        )));
                    }
                }
                let t = t.ok_or_else(|| A::Error::missing_field("t"))?;
                if deg.is_empty() {
                    return Err(A::Error::custom(
                        "a joint waypoint needs `<joint>_deg` for every actuated joint (boom_deg, arm_deg, bucket_deg, ...)",
                    ));
                }
                Ok(JointWaypoint { t, deg })
            }
        }
        d.deserialize_map(V)
    }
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
    /// Joint angles [deg] at t = 0, one per actuated joint in the model's
    /// order (boom, arm, bucket for the shipped MJCF); absent: the
    /// reference's angles at t = 0, so the run starts with zero error.
    pub pose_deg: Option<Vec<f64>>,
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
    /// Centre of the load in the bucket's body frame [m] (origin on the
    /// bucket pivot, axes parallel to the world's at home); absent: where
    /// the MJCF's `payload` body is (the centre of the heaped load, 0.36, 0,
    /// -0.36 on the shipped machine). The mass and its box inertia act there.
    pub point: Option<[f64; 3]>,
}

impl Default for PayloadConfig {
    fn default() -> Self {
        PayloadConfig {
            mass_kg: 0.0,
            start_s: 0.0,
            ramp_s: 0.0,
            dump_s: -1.0,
            point: None,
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

/// Distributions of the Monte-Carlo sweep beyond the machine (each run's
/// machine is the as-built draw of its own seed, `[machine.tolerances]`):
/// the payload as an absolute range, the sensor noise as a scale.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    /// Payload mass range [kg], uniform.
    pub payload_kg: [f64; 2],
    /// Sensor noise scale range, uniform (1 = the scenario's noise).
    pub noise_scale: [f64; 2],
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            payload_kg: [0.0, 0.0],
            noise_scale: [1.0, 1.0],
        }
    }
}

impl Scenario {
    /// The smallest valid scenario: hold the home pose for a second with
    /// every default (what `snapshot` without a scenario stands on).
    pub fn minimal() -> Scenario {
        let mut s = Scenario {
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
        };
        s.freeze_nominal();
        s
    }

    /// Resolve `[controller.nominal]`: every shared key and every joint the
    /// file left out takes the plant's value as it is now (call it after
    /// the overrides, before any sweep perturbation; `parse` and `load` do).
    /// Idempotent: what is already there stays, so a perturbed plant does
    /// not move a frozen nominal.
    pub fn freeze_nominal(&mut self) {
        let m = &self.machine;
        self.controller.nominal.fill_from_plant(
            &m.fluid,
            m.tank_pressure_pa,
            &self.supply,
            &self.sensors,
            &m.joints,
        );
    }

    /// Check the scenario's joint tables against the joints of the loaded
    /// model (`model_joints`, the MJCF's actuated joints by name): a table
    /// for a joint the model does not have is an error naming `file` and
    /// the key (`machine.<name>`, `controller.c1.<name>`, ...), unless it
    /// is only a known joint's built-in defaults; a model joint without a
    /// table (and without defaults) is an error too.
    pub fn check_joints(&self, file: &str, model_joints: &[&str]) -> Result<(), ScenarioError> {
        let listed = model_joints.join(", ");
        let unknown = |key: String, name: &str| ScenarioError::Key {
            file: file.to_string(),
            key,
            message: format!("the machine's MJCF has no joint `{name}` (its joints: {listed})"),
        };
        fn extra<T: JointParams>(map: &BTreeMap<String, T>, model: &[&str]) -> Option<String> {
            map.iter()
                .find(|(name, v)| {
                    !model.contains(&name.as_str()) && T::defaults_of(name).as_ref() != Some(*v)
                })
                .map(|(name, _)| name.clone())
        }
        let ctl = &self.controller;
        if let Some(n) = extra(&self.machine.joints, model_joints) {
            return Err(unknown(format!("machine.{n}"), &n));
        }
        if let Some(n) = extra(&ctl.c1.0, model_joints) {
            return Err(unknown(format!("controller.c1.{n}"), &n));
        }
        if let Some(n) = extra(&ctl.pid.0, model_joints) {
            return Err(unknown(format!("controller.pid.{n}"), &n));
        }
        if let Some(n) = extra(&ctl.open_loop.0, model_joints) {
            return Err(unknown(format!("controller.open_loop.{n}"), &n));
        }
        for (n, j) in &ctl.nominal.joints {
            if model_joints.contains(&n.as_str()) {
                continue;
            }
            let from_default = ActuatorConfig::defaults_of(n)
                .map(|a| super::NominalJoint::from_plant(&a))
                .as_ref()
                == Some(j);
            if !from_default {
                return Err(unknown(format!("controller.nominal.{n}"), n));
            }
        }
        let missing = |key: String| ScenarioError::Key {
            file: file.to_string(),
            key: key.clone(),
            message: format!(
                "the MJCF's joint needs this table: it has no built-in defaults (joints with \
                 defaults: {}); give a complete [{key}] table",
                builtin_joints().collect::<Vec<_>>().join(", ")
            ),
        };
        for n in model_joints {
            if !self.machine.joints.contains_key(*n) {
                return Err(missing(format!("machine.{n}")));
            }
            if !ctl.c1.0.contains_key(*n) {
                return Err(missing(format!("controller.c1.{n}")));
            }
            if !ctl.pid.0.contains_key(*n) {
                return Err(missing(format!("controller.pid.{n}")));
            }
            if !ctl.open_loop.0.contains_key(*n) {
                return Err(missing(format!("controller.open_loop.{n}")));
            }
            if !ctl.nominal.joints.contains_key(*n) {
                return Err(missing(format!("controller.nominal.{n}")));
            }
        }
        Ok(())
    }

    /// Check every value against its allowed range and relations between
    /// keys.
    pub fn validate(&self, c: &mut Check) {
        c.positive("duration", self.duration, 3600.0);
        let s = &self.sim;
        if self.duration.is_finite() && s.physics_dt.is_finite() && self.duration > 0.0 {
            c.require(
                self.duration >= s.physics_dt,
                "duration",
                self.duration,
                format!(
                    "allowed range is [sim.physics_dt = {}, 3600] s: at least one physics step",
                    s.physics_dt
                ),
            );
        }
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
        if s.physics_dt.is_finite() && s.control_dt.is_finite() && s.physics_dt > 0.0 {
            // The controller runs every k physics steps (as the builder
            // checks too, with the same tolerance).
            let ratio = s.control_dt / s.physics_dt;
            c.require(
                (ratio - ratio.round()).abs() <= 1e-6,
                "sim.control_dt",
                s.control_dt,
                format!(
                    "must be a whole multiple of sim.physics_dt = {}",
                    s.physics_dt
                ),
            );
        }
        c.range("sim.log_hz", s.log_hz, 1.0, 10_000.0);
        c.range("sim.tf_hz", s.tf_hz, 1.0, 1000.0);
        // The logs sample every whole number of physics steps: a rate that
        // does not divide the physics rate would be logged at another rate
        // (channel by channel), so it is refused with the nearest rates.
        for (key, hz) in [("sim.log_hz", s.log_hz), ("sim.tf_hz", s.tf_hz)] {
            if let Some(allowed) = rate_not_dividing(hz, s.physics_dt) {
                c.fail(key, hz, allowed);
            }
        }
        c.range("sim.hydraulic_substep", s.hydraulic_substep, 1e-6, 0.01);
        c.range(
            "machine.tank_pressure_pa",
            self.machine.tank_pressure_pa,
            0.0,
            2.0e6,
        );
        self.machine.tolerances.validate(c);
        for (name, a) in &self.machine.joints {
            // The cylinder's and valve's own checks prefix their table names.
            hyd(c, &format!("machine.{name}"), a.cylinder.validate());
            hyd(c, &format!("machine.{name}"), a.valve.validate());
        }
        for (name, p) in &self.controller.c1.0 {
            ctl(c, p.validate_at(&format!("controller.c1.{name}")));
        }
        for (name, p) in &self.controller.pid.0 {
            ctl(c, p.validate_at(&format!("controller.pid.{name}")));
        }
        for (name, p) in &self.controller.open_loop.0 {
            ctl(c, p.validate_at(&format!("controller.open_loop.{name}")));
        }
        self.controller.nominal.validate(c);
        // Their own checks name `fluid.<key>` and `supply.<key>`.
        hyd(c, "machine", self.machine.fluid.validate());
        hyd(c, "", self.supply.validate());
        ctl(c, self.sensors.validate_at("sensors"));
        self.validate_trajectory(c);
        if let Some(p) = &self.initial.pose_deg {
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
        for (i, v) in p.point.iter().flatten().enumerate() {
            c.range(&format!("payload.point[{i}]"), *v, -2.0, 2.0);
        }
        self.soil.validate(c);
        if self.soil.enabled {
            c.require(
                p.mass_kg <= 0.0,
                "payload.mass_kg",
                p.mass_kg,
                "must be 0 with soil.enabled: the payload then comes from the dig (the scripted \
                 [payload] is for runs without soil)",
            );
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
        c.range("sweep.noise_scale[0]", w.noise_scale[0], 0.0, 100.0);
        c.range(
            "sweep.noise_scale[1]",
            w.noise_scale[1],
            w.noise_scale[0].max(0.0),
            100.0,
        );
        // Every number against what a physical machine can have.
        super::physical::check(self, c);
    }

    fn validate_trajectory(&self, c: &mut Check) {
        let times: Vec<f64> = match &self.trajectory {
            TrajectoryConfig::Hold => return,
            TrajectoryConfig::Joint { waypoints } => {
                for (i, w) in waypoints.iter().enumerate() {
                    for (name, v) in &w.deg {
                        c.range(
                            &format!("trajectory.waypoints[{i}].{name}_deg"),
                            *v,
                            -180.0,
                            180.0,
                        );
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

fn sensors_without_seed<S: Serializer>(p: &SensorParams, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::Error;
    let mut v = toml::Value::try_from(p).map_err(S::Error::custom)?;
    if let Some(t) = v.as_table_mut() {
        t.remove("seed");
    }
    v.serialize(s)
}

/// Fold a hydraulic parameter error into the check, under `prefix` (none
/// when empty).
fn hyd(c: &mut Check, prefix: &str, r: Result<(), ParamError>) {
    let at = |key: &str| {
        if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        }
    };
    match r {
        Ok(()) => {}
        Err(ParamError::OutOfRange {
            key,
            value,
            allowed,
        }) => c.fail(&at(&key), value, format!("allowed range is {allowed}")),
        Err(ParamError::Inconsistent { key, value, detail }) => c.fail(&at(&key), value, detail),
        Err(ParamError::Missing { key, detail }) => c.fail(&at(&key), "(missing)", detail),
    }
}

/// Why a log rate `hz` cannot be kept at physics step `dt`, or `None` when
/// it divides the physics rate (or when either is out of its own range,
/// which its own check reports).
fn rate_not_dividing(hz: f64, dt: f64) -> Option<String> {
    if !(hz.is_finite() && hz > 0.0 && dt.is_finite() && dt > 0.0) {
        return None;
    }
    let physics_hz = 1.0 / dt;
    let steps = physics_hz / hz;
    let whole = steps.round();
    if whole >= 1.0 && (steps - whole).abs() <= 1e-6 * steps {
        return None;
    }
    let show = |k: f64| crate::numbers::shown((physics_hz / k * 1e6).round() / 1e6);
    let nearest = if steps < 1.0 {
        format!("at most the physics rate {} Hz", show(1.0))
    } else {
        format!(
            "the nearest are {} and {} Hz",
            show(steps.ceil()),
            show(steps.floor())
        )
    };
    Some(format!(
        "must divide the physics rate {} Hz (sim.physics_dt = {dt}): samples are taken every \
         whole number of physics steps; {nearest}",
        show(1.0)
    ))
}

/// Fold a controller or sensor parameter error into the check.
fn ctl(c: &mut Check, r: Result<(), ConfigError>) {
    if let Err(e) = r {
        c.fail(&e.key, e.got, format!("must be {}", e.allowed));
    }
}
