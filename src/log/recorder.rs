//! Streams a twin's run into an MCAP file that opens in Foxglove: the URDF,
//! /tf (moving bodies) and /tf_static (welded bodies, once at the start),
//! /joint_states (shaped like ROS sensor_msgs/JointState), per-joint control,
//! per-cylinder hydraulics, supply, energy, snapshots and a log, with the
//! scenario and MJCF attached. Everything comes from the twin's per-step
//! [`Sample`] (at its own instant) and, once, its [`MachineInfo`]; nothing
//! here reads MuJoCo. Every numeric field name carries its unit.

use super::encode::{self, Encoding, FlatField, FlatSchema, FlatValues, Kind, Msg};
use super::foxglove::{
    cylinder_scene, path_scene, precision, round_decimals, round_scene_with, work_scene,
    CompressedImage, CylinderDrawing, FrameTransform, FrameTransforms, Log, LogLevel, Quaternion,
    RobotDescription, SceneUpdate, SoilDrawing, Timestamp, Vector3,
};
use super::live::LiveHub;
use super::mcap_writer::{ChannelId, McapLog, McapSink};
use super::urdf::{body_pose_in_parent, urdf_from_bodies};
use super::writer_thread::{Serve, WriterThread};
use super::LogError;
use crate::scenario::LoadedScenario;
use crate::sim::disturbance::{payload_box_m, SoilCut};
use crate::sim::{EnergySample, JointSample, MachineInfo, Metrics, Sample, SceneSetup};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const M3S_TO_LPM: f64 = 60_000.0;

/// A flat message of numbers, each field written with the decimal places
/// the signal carries (`Some(d)`, see [`precision`]) or in full (`None`).
/// Generates the struct (plain `f64` fields, read back with serde), its
/// `DECIMALS` table, `values()` at full precision and a `Serialize` that
/// rounds as the table says.
macro_rules! number_message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[doc = $doc:literal])* $field:ident : $dec:expr $(=> $int:ident)?, )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Deserialize, Default, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $( $(#[doc = $doc])* #[serde(deserialize_with = "null_is_nan")] pub $field: f64, )*
        }

        impl $name {
            /// Decimal places each field is written with (`None`: full
            /// precision), in serialisation order.
            pub const DECIMALS: &'static [(&'static str, Option<u32>)] =
                &[ $( (stringify!($field), $dec), )* ];

            /// Fields that are whole numbers (counts, codes): integers on
            /// the wire.
            pub const INTEGERS: &'static [&'static str] =
                &[ $( $( { let _ = stringify!($int); stringify!($field) }, )? )* ];

            /// `(field, value)` at full precision, in serialisation order.
            pub fn values(&self) -> Vec<(&'static str, f64)> {
                vec![ $( (stringify!($field), self.$field), )* ]
            }

            /// The message type for the encoders, named `schema`
            /// (`imstwin.Control`).
            pub fn flat_schema(schema: &'static str) -> FlatSchema {
                FlatSchema {
                    name: schema,
                    fields: Self::DECIMALS
                        .iter()
                        .map(|&(name, decimals)| FlatField {
                            name,
                            decimals,
                            integer: Self::INTEGERS.contains(&name),
                        })
                        .collect(),
                }
            }
        }

        impl FlatValues for $name {
            fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
                serde_json::to_writer(out, self)
            }
            fn flat_values(&self) -> Vec<f64> {
                vec![ $( self.$field, )* ]
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                use serde::ser::SerializeStruct;
                let mut st = serializer.serialize_struct(stringify!($name), Self::DECIMALS.len())?;
                $( st.serialize_field(
                    stringify!($field),
                    &Written(self.$field, $dec, Self::INTEGERS.contains(&stringify!($field))),
                )?; )*
                st.end()
            }
        }
    };
}

/// A number as written: rounded to `Some(d)` decimals or in full, as an
/// integer when the field is one; NaN and infinities as `null`.
struct Written(f64, Option<u32>, bool);

impl Serialize for Written {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let x = match self.1 {
            Some(d) => round_decimals(self.0, d),
            None => self.0,
        };
        if !x.is_finite() {
            serializer.serialize_none()
        } else if self.2 {
            serializer.serialize_i64(x as i64)
        } else {
            serializer.serialize_f64(x)
        }
    }
}

/// A JSON number, or `null` (the writer's NaN: absent) as NaN.
fn null_is_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

const T: Option<u32> = Some(precision::TIME_S);
const MM: Option<u32> = Some(precision::POSITION_MM);
const MM_S: Option<u32> = Some(precision::VELOCITY_MM_S);
const MPA: Option<u32> = Some(precision::PRESSURE_MPA);
const N: Option<u32> = Some(precision::FORCE_N);
const FRAC: Option<u32> = Some(precision::FRACTION);
const DEG: Option<u32> = Some(precision::ANGLE_DEG);
const LPM: Option<u32> = Some(precision::FLOW_LPM);
const J: Option<u32> = Some(precision::ENERGY_J);
const KG: Option<u32> = Some(precision::MASS_KG);
const COUNT: Option<u32> = Some(precision::COUNT);

number_message! {
    /// /control/JOINT: tracking in piston coordinates and joint angle, and
    /// what the controller saw and answered (held from its last tick).
    pub struct ControlMsg {
        t_s: T,
        /// Reference, measured and true piston position, true - reference [mm].
        reference_mm: MM,
        measured_mm: MM,
        truth_mm: MM,
        error_mm: MM,
        funnel_upper_mm: MM,
        funnel_lower_mm: MM,
        velocity_estimate_mm_s: MM_S,
        velocity_true_mm_s: MM_S,
        reference_velocity_mm_s: MM_S,
        pressure_estimate_mpa: MPA,
        pressure_target_mpa: MPA,
        load_force_estimate_n: N,
        /// Valve commands [-1, 1] (dimensionless).
        u_a: None, // the plant's input: full, so that a log replays bit for bit
        u_b: None,
        q_ref_deg: DEG,
        q_deg: DEG,
        error_deg: DEG,
        /// First error surface (dimensionless for C1, m for C2).
        s1: Some(precision::SURFACE),
        /// IMS mode code (see `Telemetry::mode`).
        mode: COUNT => integer,
        return_setpoint_mpa: MPA,
        return_pressure_mpa: MPA,
        /// Count so far.
        funnel_violations: COUNT => integer,
    }
}

number_message! {
    /// /hydraulics/NAME_cyl: one cylinder and its two port valves.
    pub struct HydraulicsMsg {
        t_s: T,
        p_a_mpa: MPA,
        p_b_mpa: MPA,
        q_a_lpm: LPM,
        q_b_lpm: LPM,
        /// Spool positions [-1, 1] (dimensionless).
        spool_a: FRAC,
        spool_b: FRAC,
        /// Pin force, pressure force `A_A p_A - A_B p_B`, friction [N].
        force_n: N,
        pressure_force_n: N,
        friction_n: N,
        position_mm: MM,
        velocity_mm_s: MM_S,
    }
}

number_message! {
    /// /hydraulics/supply.
    pub struct SupplyMsg {
        t_s: T,
        p_s_mpa: MPA,
        q_pump_lpm: LPM,
        q_relief_lpm: LPM,
        target_mpa: MPA,
        payload_kg: KG,
    }
}

number_message! {
    /// /energy: the hydraulic ledger since the start [J].
    pub struct EnergyMsg {
        t_s: T,
        pump_j: J,
        useful_work_j: J,
        throttle_loss_j: J,
        relief_loss_j: J,
        leakage_loss_j: J,
        stored_change_j: J,
        /// Fraction of the pump energy (dimensionless), in full: a relative
        /// error near 0 needs its significant digits, not fixed decimals.
        balance_error: None,
    }
}

impl ControlMsg {
    /// The message of joint sample `j` at `t` [s].
    pub fn from_sample(t: f64, j: &JointSample) -> ControlMsg {
        let tel = &j.telemetry;
        ControlMsg {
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
        }
    }
}

impl HydraulicsMsg {
    /// The message of joint sample `j`'s cylinder at `t` [s].
    pub fn from_sample(t: f64, j: &JointSample) -> HydraulicsMsg {
        HydraulicsMsg {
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
        }
    }
}

impl SupplyMsg {
    /// The supply message of sample `s`.
    pub fn from_sample(s: &Sample) -> SupplyMsg {
        SupplyMsg {
            t_s: s.t_s,
            p_s_mpa: s.supply.pressure_pa / 1e6,
            q_pump_lpm: s.supply.pump_flow_m3_s * M3S_TO_LPM,
            q_relief_lpm: s.supply.relief_flow_m3_s * M3S_TO_LPM,
            target_mpa: s.supply.target_pa / 1e6,
            payload_kg: s.payload_kg,
        }
    }
}

impl EnergyMsg {
    /// The ledger `e` at `t` [s].
    pub fn from_sample(t: f64, e: &EnergySample) -> EnergyMsg {
        EnergyMsg {
            t_s: t,
            pump_j: e.pump_j,
            useful_work_j: e.useful_work_j,
            throttle_loss_j: e.throttle_loss_j,
            relief_loss_j: e.relief_loss_j,
            leakage_loss_j: e.leakage_loss_j,
            stored_change_j: e.stored_change_j,
            balance_error: e.balance_error,
        }
    }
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

/// How a [`Recorder`] writes: the encoding of every channel and, for a live
/// view, the server each message also goes to.
#[derive(Clone)]
pub struct LogOptions {
    pub encoding: Encoding,
    pub live: Option<Arc<LiveHub>>,
}

impl Default for LogOptions {
    /// JSON, no live view (what [`Recorder::create`] writes).
    fn default() -> Self {
        LogOptions {
            encoding: Encoding::Json,
            live: None,
        }
    }
}

/// Where a [`Recorder`]'s messages are built, serialized, compressed and
/// written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WriteMode {
    /// On a writer thread that owns the MCAP (the default): the caller's
    /// loop only decides what is due at each sample and, when something is,
    /// copies the sample's numbers into a recycled buffer and queues it.
    #[default]
    Thread,
    /// On the caller's thread, at each call (the file is the same: the
    /// same code writes the same records in the same order).
    Inline,
}

impl WriteMode {
    /// The mode [`Recorder::create`] uses: `IMSTWIN_MCAP_WRITER` = `thread`
    /// (or unset) or `inline` (to measure one against the other).
    pub fn from_env() -> Result<WriteMode, LogError> {
        match std::env::var("IMSTWIN_MCAP_WRITER") {
            Err(_) => Ok(WriteMode::Thread),
            Ok(v) if v.is_empty() || v == "thread" => Ok(WriteMode::Thread),
            Ok(v) if v == "inline" => Ok(WriteMode::Inline),
            Ok(value) => Err(LogError::WriterMode { value }),
        }
    }
}

/// Commands in flight between a [`Recorder`] and its writer thread at
/// most (each a sample of a few kB, a log line or a snapshot). About 2.5 s
/// of simulated time at the default rates: room for a chunk's compression
/// (a few ms) without holding the step loop back; a disk slower than the
/// log does (back-pressure), and memory stays bounded.
pub const WRITER_QUEUE: usize = 256;

/// Commands handed to the writer thread together (one wake of the thread
/// per batch instead of per command; `writer_thread.rs`): 16 is 0.16 s of
/// simulated time at 100 Hz, well under a chunk.
pub const WRITER_BATCH: usize = 16;

/// Writes one run's MCAP as it goes: the caller's side decides what is due
/// (log, tf and scene rates); a [`Writer`] builds, serializes and writes the
/// messages, on its own thread ([`WriteMode::Thread`], the default) or
/// inline.
///
/// Errors: a write that fails on the writer thread is returned (the same
/// [`LogError`], naming the file and what was written) by the next call,
/// and every call after it fails; what was written before stays readable.
/// Dropping a recorder (e.g. while a panic unwinds the step loop) applies
/// what is queued, finishes the file as far as it can (errors unchecked)
/// and joins the thread.
pub struct Recorder {
    backend: Backend,
    path: PathBuf,
    next_log_t: f64,
    next_tf_t: f64,
    log_period: f64,
    tf_period: f64,
    /// The `/scene` decision (made on the caller's side: when the next one
    /// is due depends on whether the last one changed).
    scene: Option<LoopScene>,
    next_scene_t: f64,
    /// The text of the first error returned: every later call fails.
    failed: Option<String>,
    encoding: Encoding,
}

enum Backend {
    Inline(Box<Writer>),
    Thread(WriterThread<Writer>),
    Finished,
}

/// Rate cap of `/scene` [Hz]: written when the soil or the payload changed
/// by a drawn millimetre, at most this often (the cut and the payload ramp
/// change them every step; 10 Hz is smooth for a bucket at < 1 m/s).
pub const SCENE_HZ: f64 = 10.0;

/// What decides whether `/scene` is written.
struct LoopScene {
    setup: SceneSetup,
    /// The last `/scene` written, to write it again only when it changed.
    last_scene: Option<SceneUpdate>,
    /// Soil cut and payload of the last `/scene` built (written or found
    /// the same as `last_scene`): the same inputs draw the same scene, so
    /// it is not built again.
    last_inputs: Option<(Option<SoilCut>, f64)>,
}

/// The messages and the MCAP of a run: everything that builds, serializes
/// and writes, on whichever thread [`Recorder`] runs it.
struct Writer {
    mcap: McapLog,
    ch: Channels,
    joint_names: Vec<String>,
    body_names: Vec<String>,
    body_parents: Vec<usize>,
    /// Bodies with a joint of their own (the others are on /tf_static).
    moving_bodies: Vec<usize>,
    messages: u64,
    /// The 3-D scene channels, once the scene was set.
    scene: Option<WriterScene>,
    encoding: Encoding,
    live: Option<Arc<LiveHub>>,
    /// Reused for every message.
    buf: Vec<u8>,
    schemas: std::sync::Arc<FlatSchemas>,
}

/// The twin's flat message types.
struct FlatSchemas {
    control: FlatSchema,
    hydraulics: FlatSchema,
    supply: FlatSchema,
    energy: FlatSchema,
}

impl FlatSchemas {
    fn new() -> Self {
        FlatSchemas {
            control: ControlMsg::flat_schema("imstwin.Control"),
            hydraulics: HydraulicsMsg::flat_schema("imstwin.Hydraulics"),
            supply: SupplyMsg::flat_schema("imstwin.Supply"),
            energy: EnergyMsg::flat_schema("imstwin.Energy"),
        }
    }
}

/// The MCAP profile of a file in `encoding`: `ros2` for a ROS 2 bag.
fn profile(encoding: Encoding) -> &'static str {
    match encoding {
        Encoding::Ros2 => "ros2",
        _ => "",
    }
}

/// Registers `topic` carrying `kind` in `encoding`.
fn typed_channel(
    mcap: &mut McapLog,
    encoding: Encoding,
    live: Option<&LiveHub>,
    topic: &str,
    kind: &Kind,
) -> Result<ChannelId, LogError> {
    let s = encode::schema(encoding, kind);
    let id = mcap.channel_with(topic, &s.name, s.encoding, &s.data, s.message_encoding)?;
    if let Some(l) = live {
        l.advertise(id, topic, &s);
    }
    Ok(id)
}

/// Encodes `msg` in `encoding` (into `buf`) and writes it on `ch`.
#[allow(clippy::too_many_arguments)]
fn write_msg(
    mcap: &mut McapLog,
    encoding: Encoding,
    live: Option<&LiveHub>,
    buf: &mut Vec<u8>,
    ch: ChannelId,
    t_ns: u64,
    msg: Msg<'_>,
) -> Result<(), LogError> {
    encode::encode(encoding, msg, buf).map_err(|message| LogError::Serialize {
        path: PathBuf::new(),
        topic: mcap.topic(ch).to_string(),
        message,
    })?;
    mcap.write_bytes(ch, t_ns, buf)?;
    if let Some(l) = live {
        l.publish(ch, t_ns, buf);
    }
    Ok(())
}

/// `/cylinders`, `/scene` and what they draw.
struct WriterScene {
    cylinders: ChannelId,
    scene: ChannelId,
    setup: SceneSetup,
}

/// What is due at one sample.
struct Due {
    tf: bool,
    signals: bool,
    /// A changed `/scene`, built on the caller's side.
    scene: Option<Box<SceneUpdate>>,
}

/// One call of the recorder, for the writer.
enum Command {
    Record {
        sample: Box<Sample>,
        due: Due,
    },
    SetScene(Box<SceneSetup>),
    Log {
        t: f64,
        level: LogLevel,
        message: String,
    },
    Snapshot {
        t: f64,
        png: Vec<u8>,
    },
    Attach {
        name: String,
        media_type: &'static str,
        data: Vec<u8>,
        log_time_ns: u64,
        create_time_ns: u64,
    },
}

/// Copy what the writer reads of `s` into `dst`, reusing its buffers (no
/// allocation once they have grown). The soil cut is left out: `/scene` is
/// built on the caller's side.
fn copy_for_writer(dst: &mut Sample, s: &Sample) {
    // Destructured without `..`: a new field of `Sample` must be decided
    // on here.
    let Sample {
        t_s,
        joints,
        passive_q_rad,
        passive_qd_rad_s,
        supply,
        payload_kg,
        tip_m,
        soil_cut: _,
        bodies,
        control_tick,
        energy,
    } = s;
    dst.t_s = *t_s;
    dst.joints.clone_from(joints);
    dst.passive_q_rad.clone_from(passive_q_rad);
    dst.passive_qd_rad_s.clone_from(passive_qd_rad_s);
    dst.supply = *supply;
    dst.payload_kg = *payload_kg;
    dst.tip_m = *tip_m;
    dst.soil_cut = None;
    dst.bodies.clone_from(bodies);
    dst.control_tick = *control_tick;
    dst.energy = *energy;
}

/// The metadata record of a run's MCAP.
fn run_metadata(
    machine: &MachineInfo,
    loaded: &LoadedScenario,
    controller: &str,
    command_line: &str,
    encoding: Encoding,
) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::new();
    meta.insert("encoding".into(), encoding.name().to_string());
    meta.insert(
        "scenario_sha256".into(),
        super::sha256::hex(loaded.text.as_bytes()),
    );
    meta.insert("duration_s".into(), loaded.scenario.duration.to_string());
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
    meta
}

impl Recorder {
    /// Create the file, write metadata, attachments, the robot description
    /// and the static transforms; then hand the file to a writer thread
    /// (or not: `IMSTWIN_MCAP_WRITER=inline`, see [`WriteMode::from_env`]).
    pub fn create(
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        command_line: &str,
    ) -> Result<Recorder, LogError> {
        Self::create_encoded(
            path,
            machine,
            loaded,
            controller,
            command_line,
            Encoding::Json,
        )
    }

    /// As [`Recorder::create`] (which writes JSON), in `encoding`.
    pub fn create_encoded(
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        command_line: &str,
        encoding: Encoding,
    ) -> Result<Recorder, LogError> {
        let options = LogOptions {
            encoding,
            live: None,
        };
        Self::create_with_options(
            Some(path),
            machine,
            loaded,
            controller,
            command_line,
            &options,
        )
    }

    /// A recorder as `options` say: the MCAP at `path` (`None`: no file,
    /// for a live view only), in its encoding, every message also to its
    /// live view.
    pub fn create_with_options(
        path: Option<&Path>,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        command_line: &str,
        options: &LogOptions,
    ) -> Result<Recorder, LogError> {
        let mode = WriteMode::from_env()?;
        let meta = run_metadata(machine, loaded, controller, command_line, options.encoding);
        let (mcap, name) = match path {
            Some(p) => (
                McapLog::create_with_profile(p, &meta, profile(options.encoding))?,
                p.to_path_buf(),
            ),
            None => {
                let name = PathBuf::from("(live view)");
                (
                    McapLog::with_sink_profile(
                        Box::new(super::live::Discard::default()),
                        &name,
                        &meta,
                        profile(options.encoding),
                    )?,
                    name,
                )
            }
        };
        Self::start_with(mcap, &name, machine, loaded, controller, mode, options)
    }

    /// As [`Recorder::create`], writing as `mode` says.
    pub fn create_with(
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        command_line: &str,
        mode: WriteMode,
    ) -> Result<Recorder, LogError> {
        let meta = run_metadata(machine, loaded, controller, command_line, Encoding::Json);
        let mcap = McapLog::create(path, &meta)?;
        Self::start_with(
            mcap,
            path,
            machine,
            loaded,
            controller,
            mode,
            &LogOptions::default(),
        )
    }

    /// As [`Recorder::create_with`], into any sink; `path` only names it in
    /// errors (fault-injection tests).
    pub fn with_sink(
        sink: Box<dyn McapSink>,
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        command_line: &str,
        mode: WriteMode,
    ) -> Result<Recorder, LogError> {
        let meta = run_metadata(machine, loaded, controller, command_line, Encoding::Json);
        let mcap = McapLog::with_sink(sink, path, &meta)?;
        Self::start_with(
            mcap,
            path,
            machine,
            loaded,
            controller,
            mode,
            &LogOptions::default(),
        )
    }

    fn start_with(
        mut mcap: McapLog,
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        mode: WriteMode,
        options: &LogOptions,
    ) -> Result<Recorder, LogError> {
        let encoding = options.encoding;
        let live = options.live.clone();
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
        let mut buf = Vec::with_capacity(4096);
        let rd = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/robot_description",
            &Kind::RobotDescription,
        )?;
        write_msg(
            &mut mcap,
            encoding,
            live.as_deref(),
            &mut buf,
            rd,
            0,
            Msg::RobotDescription(&RobotDescription { data: urdf }),
        )?;
        messages += 1;

        // Welded bodies: their transform in the parent is the model's own
        // body_pos/body_quat, for the whole run.
        let tf_static = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/tf_static",
            &Kind::FrameTransforms,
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
        write_msg(
            &mut mcap,
            encoding,
            live.as_deref(),
            &mut buf,
            tf_static,
            0,
            Msg::FrameTransforms(&FrameTransforms {
                transforms: statics,
            }),
        )?;
        messages += 1;

        let tf = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/tf",
            &Kind::FrameTransforms,
        )?;
        let joint_states = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/joint_states",
            &Kind::JointState,
        )?;
        let schemas = std::sync::Arc::new(FlatSchemas::new());
        let mut control = Vec::new();
        let mut hydraulics = Vec::new();
        for (joint, cylinder) in machine.joint_names.iter().zip(&machine.cylinder_names) {
            control.push(typed_channel(
                &mut mcap,
                encoding,
                live.as_deref(),
                &format!("/control/{joint}"),
                &Kind::Flat(schemas.control.clone()),
            )?);
            hydraulics.push(typed_channel(
                &mut mcap,
                encoding,
                live.as_deref(),
                &format!("/hydraulics/{cylinder}"),
                &Kind::Flat(schemas.hydraulics.clone()),
            )?);
        }
        let supply = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/hydraulics/supply",
            &Kind::Flat(schemas.supply.clone()),
        )?;
        let energy = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/energy",
            &Kind::Flat(schemas.energy.clone()),
        )?;
        let snapshot = typed_channel(
            &mut mcap,
            encoding,
            live.as_deref(),
            "/snapshot",
            &Kind::CompressedImage,
        )?;
        let log = typed_channel(&mut mcap, encoding, live.as_deref(), "/log", &Kind::Log)?;

        let sim = &loaded.scenario.sim;
        let mut writer = Writer {
            mcap,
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
            messages,
            scene: None,
            encoding,
            live: live.clone(),
            buf,
            schemas,
        };
        writer.log(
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
        let backend = match mode {
            WriteMode::Inline => Backend::Inline(Box::new(writer)),
            WriteMode::Thread => Backend::Thread(WriterThread::spawn(
                writer,
                WRITER_QUEUE,
                WRITER_BATCH,
                "imstwin-mcap",
                path.to_path_buf(),
            )?),
        };
        Ok(Recorder {
            backend,
            path: path.to_path_buf(),
            next_log_t: 0.0,
            next_tf_t: 0.0,
            log_period: 1.0 / sim.log_hz,
            tf_period: 1.0 / sim.tf_hz,
            scene: None,
            next_scene_t: 0.0,
            failed: None,
            encoding,
        })
    }

    /// The error of a call after [`Recorder::finish`].
    fn already_finished(&self) -> LogError {
        LogError::WriterThread {
            path: self.path.clone(),
            message: "the log was already finished".into(),
        }
    }

    /// How this recorder writes.
    pub fn mode(&self) -> Option<WriteMode> {
        match self.backend {
            Backend::Inline(_) => Some(WriteMode::Inline),
            Backend::Thread(_) => Some(WriteMode::Thread),
            Backend::Finished => None,
        }
    }

    /// Fails if an earlier call failed or the writer thread has.
    fn check(&mut self) -> Result<(), LogError> {
        if let Some(first) = &self.failed {
            return Err(LogError::WriterThread {
                path: self.path.clone(),
                message: format!("not written: an earlier write failed ({first})"),
            });
        }
        if let Backend::Thread(th) = &self.backend {
            if th.failed() {
                let e = th.take_error().unwrap_or_else(|| LogError::WriterThread {
                    path: self.path.clone(),
                    message: "failed".into(),
                });
                self.failed = Some(e.to_string());
                return Err(e);
            }
        }
        Ok(())
    }

    /// Remember the first error.
    fn note(&mut self, r: Result<(), LogError>) -> Result<(), LogError> {
        if let Err(e) = &r {
            if self.failed.is_none() {
                self.failed = Some(e.to_string());
            }
        }
        r
    }

    /// Apply `cmd` inline or queue it for the writer thread.
    fn dispatch(&mut self, cmd: Command) -> Result<(), LogError> {
        self.check()?;
        let r = match &mut self.backend {
            Backend::Inline(w) => w.apply(cmd, &mut |_| {}),
            Backend::Thread(th) => th.send(cmd),
            Backend::Finished => Err(self.already_finished()),
        };
        self.note(r)
    }

    /// Start the 3-D view's channels: `/cylinders` (barrel and rod of each
    /// cylinder between its pins, with every `/tf`), `/scene` (soil bed,
    /// cut, payload; when they change, at most [`SCENE_HZ`]) and
    /// `/reference_path` (the reference tip path, once, at t = 0). Call
    /// before the first [`Recorder::record`].
    ///
    /// In [`Encoding::Ros2`] the 3-D scene is left out: ROS 2 has no
    /// standard message for it, and every channel of a ROS 2 bag is CDR.
    pub fn set_scene(&mut self, setup: SceneSetup) -> Result<(), LogError> {
        if self.encoding == Encoding::Ros2 {
            return Ok(());
        }
        self.dispatch(Command::SetScene(Box::new(setup.clone())))?;
        self.scene = Some(LoopScene {
            setup,
            last_scene: None,
            last_inputs: None,
        });
        Ok(())
    }

    /// `/scene` at the sample's time if it is due and changed since the
    /// last one written (then the next is due [`SCENE_HZ`] later).
    fn scene_due(&mut self, s: &Sample) -> Option<SceneUpdate> {
        let sc = self.scene.as_mut()?;
        if s.t_s + 1e-9 < self.next_scene_t {
            return None;
        }
        if let Some((cut, kg)) = &sc.last_inputs {
            if *kg == s.payload_kg && *cut == s.soil_cut {
                return None;
            }
        }
        let timestamp = Timestamp::from_ns(ns(s.t_s));
        let soil = sc
            .setup
            .soil_uncut
            .as_ref()
            .map(|uncut| soil_drawing(s.soil_cut.as_ref().unwrap_or(uncut)));
        let size = payload_box_m(
            s.payload_kg,
            sc.setup.soil_density_kg_m3,
            sc.setup.payload_box_m,
        );
        let mut msg = work_scene(timestamp, soil.as_ref(), size);
        round_scene_with(&mut msg, encode::rounder(self.encoding));
        match &mut sc.last_inputs {
            Some((cut, kg)) => {
                cut.clone_from(&s.soil_cut);
                *kg = s.payload_kg;
            }
            None => sc.last_inputs = Some((s.soil_cut.clone(), s.payload_kg)),
        }
        let same = sc
            .last_scene
            .as_ref()
            .is_some_and(|last| same_drawing(last, &msg));
        if same {
            return None;
        }
        sc.last_scene = Some(msg.clone());
        self.next_scene_t = s.t_s + 1.0 / SCENE_HZ;
        Some(msg)
    }

    /// Log what is due at the sample's time. On the writer thread's side
    /// only when something is due: a copy of the sample's numbers.
    pub fn record(&mut self, s: &Sample) -> Result<(), LogError> {
        let t = s.t_s;
        let eps = 1e-9;
        let tf = t + eps >= self.next_tf_t;
        if tf {
            self.next_tf_t += self.tf_period;
        }
        let signals = t + eps >= self.next_log_t;
        if signals {
            self.next_log_t += self.log_period;
        }
        let scene = self.scene_due(s);
        self.check()?;
        if !(tf || signals || s.energy.is_some() || scene.is_some()) {
            return Ok(());
        }
        let due = Due {
            tf,
            signals,
            scene: scene.map(Box::new),
        };
        let r = match &mut self.backend {
            Backend::Inline(w) => w.record(s, &due),
            Backend::Thread(th) => {
                let mut sample = th.spare().unwrap_or_default();
                copy_for_writer(&mut sample, s);
                th.send(Command::Record { sample, due })
            }
            Backend::Finished => Err(self.already_finished()),
        };
        self.note(r)
    }

    /// A snapshot picture (PNG bytes) at time `t`.
    pub fn snapshot(&mut self, t: f64, png: Vec<u8>) -> Result<(), LogError> {
        self.dispatch(Command::Snapshot { t, png })
    }

    /// A line on /log.
    pub fn log(&mut self, t: f64, level: LogLevel, message: &str) -> Result<(), LogError> {
        self.dispatch(Command::Log {
            t,
            level,
            message: message.to_string(),
        })
    }

    /// Messages written so far (on the writer thread: as far as it got).
    pub fn messages(&self) -> u64 {
        match &self.backend {
            Backend::Inline(w) => w.messages,
            Backend::Thread(th) => th.written(),
            Backend::Finished => 0,
        }
    }

    /// Write the summary (metrics attached, a closing /log line) and
    /// finish the file, checking every step (on the writer thread: after
    /// everything queued; the thread is joined).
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
        self.dispatch(Command::Attach {
            name: "metrics.json".into(),
            media_type: "application/json",
            data: json,
            log_time_ns: ns(t),
            create_time_ns: super::foxglove::unix_ns(std::time::SystemTime::now()),
        })?;
        let r = match std::mem::replace(&mut self.backend, Backend::Finished) {
            Backend::Inline(w) => w.finish(),
            Backend::Thread(th) => th.finish(),
            Backend::Finished => Err(self.already_finished()),
        };
        self.note(r)?;
        Ok(self.path.clone())
    }
}

impl Writer {
    /// Write `msg` on `ch` at `t_ns` and count it.
    fn put(&mut self, ch: ChannelId, t_ns: u64, msg: Msg<'_>) -> Result<(), LogError> {
        write_msg(
            &mut self.mcap,
            self.encoding,
            self.live.as_deref(),
            &mut self.buf,
            ch,
            t_ns,
            msg,
        )?;
        self.messages += 1;
        Ok(())
    }

    /// Round a drawing as this file's encoding writes it.
    fn round_scene(&self, msg: &mut SceneUpdate) {
        round_scene_with(msg, encode::rounder(self.encoding));
    }

    fn set_scene(&mut self, setup: SceneSetup) -> Result<(), LogError> {
        let cylinders = typed_channel(
            &mut self.mcap,
            self.encoding,
            self.live.as_deref(),
            "/cylinders",
            &Kind::SceneUpdate,
        )?;
        let scene = typed_channel(
            &mut self.mcap,
            self.encoding,
            self.live.as_deref(),
            "/scene",
            &Kind::SceneUpdate,
        )?;
        let path = typed_channel(
            &mut self.mcap,
            self.encoding,
            self.live.as_deref(),
            "/reference_path",
            &Kind::SceneUpdate,
        )?;
        let mut msg = path_scene(Timestamp::from_ns(0), &setup.reference_tip_path_m);
        self.round_scene(&mut msg);
        self.put(path, 0, Msg::SceneUpdate(&msg))?;
        self.scene = Some(WriterScene {
            cylinders,
            scene,
            setup,
        });
        Ok(())
    }

    /// What is due at `s`, in the order: /tf (and /cylinders), the signals,
    /// /energy, /scene.
    fn record(&mut self, s: &Sample, due: &Due) -> Result<(), LogError> {
        if due.tf {
            self.write_tf(s)?;
        }
        if due.signals {
            self.write_signals(s)?;
        }
        if let Some(e) = &s.energy {
            let m = EnergyMsg::from_sample(s.t_s, e);
            let schemas = self.schemas.clone();
            self.put(self.ch.energy, ns(s.t_s), Msg::Flat(&schemas.energy, &m))?;
        }
        if let (Some(msg), Some(sc)) = (&due.scene, &self.scene) {
            let ch = sc.scene;
            self.put(ch, ns(s.t_s), Msg::SceneUpdate(msg))?;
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
        self.put(
            self.ch.tf,
            ns(s.t_s),
            Msg::FrameTransforms(&FrameTransforms { transforms }),
        )?;
        if let Some(sc) = &self.scene {
            let drawings: Vec<CylinderDrawing> = sc
                .setup
                .cylinders
                .iter()
                .zip(&s.joints)
                .map(|(c, j)| CylinderDrawing {
                    name: c.name.clone(),
                    barrel_pin_m: j.barrel_pin_m,
                    rod_pin_m: j.rod_pin_m,
                    retracted_m: c.retracted_m,
                    stroke_m: c.stroke_m,
                    bore_m: c.bore_m,
                    rod_m: c.rod_m,
                    p_a_pa: j.p_a_pa,
                    p_b_pa: j.p_b_pa,
                })
                .collect();
            let mut msg = cylinder_scene(timestamp, &drawings, sc.setup.p_max_pa);
            let ch = sc.cylinders;
            self.round_scene(&mut msg);
            self.put(ch, ns(s.t_s), Msg::SceneUpdate(&msg))?;
        }
        Ok(())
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
        self.put(self.ch.joint_states, time_ns, Msg::JointState(&js))?;
        let schemas = self.schemas.clone();
        self.write_flat(s, &schemas, time_ns)
    }

    /// The flat signal messages of `s`.
    fn write_flat(
        &mut self,
        s: &Sample,
        schemas: &FlatSchemas,
        time_ns: u64,
    ) -> Result<(), LogError> {
        let t = s.t_s;
        for (k, j) in s.joints.iter().enumerate() {
            let m = ControlMsg::from_sample(t, j);
            self.put(self.ch.control[k], time_ns, Msg::Flat(&schemas.control, &m))?;
            let m = HydraulicsMsg::from_sample(t, j);
            self.put(
                self.ch.hydraulics[k],
                time_ns,
                Msg::Flat(&schemas.hydraulics, &m),
            )?;
        }
        let m = SupplyMsg::from_sample(s);
        self.put(self.ch.supply, time_ns, Msg::Flat(&schemas.supply, &m))
    }

    /// A snapshot picture and its /log line.
    fn snapshot(&mut self, t: f64, png: Vec<u8>) -> Result<(), LogError> {
        let msg = CompressedImage::png(Timestamp::from_ns(ns(t)), "overview", png);
        self.put(self.ch.snapshot, ns(t), Msg::CompressedImage(&msg))?;
        self.log(t, LogLevel::Info, &format!("snapshot at t = {t:.3} s"))
    }

    fn log(&mut self, t: f64, level: LogLevel, message: &str) -> Result<(), LogError> {
        let msg = Log {
            timestamp: Timestamp::from_ns(ns(t)),
            level,
            message: message.to_string(),
            name: "imstwin".into(),
            file: String::new(),
            line: 0,
        };
        self.put(self.ch.log, ns(t), Msg::Log(&msg))
    }
}

impl Serve for Writer {
    type Command = Command;
    type Spare = Box<Sample>;

    fn apply(&mut self, cmd: Command, spare: &mut dyn FnMut(Box<Sample>)) -> Result<(), LogError> {
        match cmd {
            Command::Record { sample, due } => {
                let r = self.record(&sample, &due);
                spare(sample);
                r
            }
            Command::SetScene(setup) => self.set_scene(*setup),
            Command::Log { t, level, message } => self.log(t, level, &message),
            Command::Snapshot { t, png } => self.snapshot(t, png),
            Command::Attach {
                name,
                media_type,
                data,
                log_time_ns,
                create_time_ns,
            } => self
                .mcap
                .attach(&name, media_type, &data, log_time_ns, create_time_ns),
        }
    }

    fn finish(self) -> Result<(), LogError> {
        self.mcap.finish()
    }

    fn written(&self) -> u64 {
        self.messages
    }
}

/// The soil as the 3-D view draws it.
pub fn soil_drawing(cut: &crate::sim::disturbance::SoilCut) -> SoilDrawing {
    SoilDrawing {
        ground_z_m: cut.ground_z_m,
        band_width_m: cut.width_m,
        band_y_m: cut.y_m,
        runs: merge_runs(
            cut.runs()
                .into_iter()
                .map(|(a, b, z)| (a, b, round_decimals(z, precision::DRAWING_M))),
        ),
    }
}

/// Runs `(x_start, x_end, z)` with neighbours of the same z joined.
fn merge_runs(runs: impl Iterator<Item = (f64, f64, f64)>) -> Vec<(f64, f64, f64)> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for (a, b, z) in runs {
        match out.last_mut() {
            Some(last) if last.2 == z => last.1 = b,
            _ => out.push((a, b, z)),
        }
    }
    out
}

/// Two scenes draw the same (timestamps aside).
fn same_drawing(a: &SceneUpdate, b: &SceneUpdate) -> bool {
    let strip = |u: &SceneUpdate| {
        let mut u = u.clone();
        for e in &mut u.entities {
            e.timestamp = Timestamp::default();
        }
        for d in &mut u.deletions {
            d.timestamp = Timestamp::default();
        }
        u
    };
    strip(a) == strip(b)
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
