//! The writing side of a run's MCAP: builds the messages from the samples
//! the [`Recorder`](super::Recorder) hands over, serializes and writes
//! them, on whichever thread the recorder runs it (the same code either
//! way, so the file is the same).

use super::encode::{self, Encoding, FlatSchema, Kind, Msg};
use super::foxglove::{
    CompressedImage, FrameTransform, FrameTransforms, Log, LogLevel, Quaternion, RobotDescription,
    SceneUpdate, Timestamp, Vector3,
};
use super::live::LiveHub;
use super::mcap_writer::{ChannelId, McapLog};
use super::messages::{ns, ControlMsg, EnergyMsg, Header, HydraulicsMsg, JointStateMsg, SupplyMsg};
use super::meta::{git_revision, mujoco_version_text, unix_ns, utc_rfc3339};
use super::recorder::LogOptions;
use super::scene::{cylinder_scene, path_scene, round_scene_with, CylinderDrawing};
use super::urdf::{body_pose_in_parent, urdf_from_bodies};
use super::writer_thread::Serve;
use super::LogError;
use crate::description::MachineInfo;
use crate::scenario::LoadedScenario;
use crate::sim::{Sample, SceneSetup};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
pub(super) fn profile(encoding: Encoding) -> &'static str {
    match encoding {
        Encoding::Ros2 => "ros2",
        _ => "",
    }
}

/// Where a writer's messages go and how: the file, its encoding, the live
/// view, a reused buffer.
struct Out {
    mcap: McapLog,
    encoding: Encoding,
    live: Option<Arc<LiveHub>>,
    buf: Vec<u8>,
}

impl Out {
    /// Registers `topic` carrying `kind` (and advertises it live).
    fn channel(&mut self, topic: &str, kind: &Kind) -> Result<ChannelId, LogError> {
        let s = encode::schema(self.encoding, kind);
        let id = self
            .mcap
            .channel_with(topic, &s.name, s.encoding, &s.data, s.message_encoding)?;
        if let Some(l) = &self.live {
            l.advertise(id, topic, &s);
        }
        Ok(id)
    }

    /// Encodes `msg` and writes it on `ch` (and publishes it live).
    fn write(&mut self, ch: ChannelId, t_ns: u64, msg: Msg<'_>) -> Result<(), LogError> {
        encode::encode(self.encoding, msg, &mut self.buf).map_err(|message| {
            LogError::Serialize {
                path: PathBuf::new(),
                topic: self.mcap.topic(ch).to_string(),
                message,
            }
        })?;
        self.mcap.write_bytes(ch, t_ns, &self.buf)?;
        if let Some(l) = &self.live {
            l.publish(ch, t_ns, &self.buf);
        }
        Ok(())
    }
}

/// The messages and the MCAP of a run: everything that builds, serializes
/// and writes, on whichever thread [`Recorder`] runs it.
pub(super) struct Writer {
    out: Out,
    schemas: FlatSchemas,
    ch: Channels,
    joint_names: Vec<String>,
    body_names: Vec<String>,
    body_parents: Vec<usize>,
    /// Bodies with a joint of their own (the others are on /tf_static).
    moving_bodies: Vec<usize>,
    messages: u64,
    /// The 3-D scene channels, once the scene was set.
    scene: Option<WriterScene>,
}

/// `/cylinders`, `/scene` and what they draw.
struct WriterScene {
    cylinders: ChannelId,
    scene: ChannelId,
    setup: SceneSetup,
}

/// What is due at one sample.
pub(super) struct Due {
    pub(super) tf: bool,
    pub(super) signals: bool,
    /// A changed `/scene`, built on the caller's side.
    pub(super) scene: Option<Box<SceneUpdate>>,
}

/// One call of the recorder, for the writer.
pub(super) enum Command {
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
pub(super) fn copy_for_writer(dst: &mut Sample, s: &Sample) {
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
        soil,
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
    dst.soil = *soil;
    dst.bodies.clone_from(bodies);
    dst.control_tick = *control_tick;
    dst.energy = *energy;
}

/// The metadata record of a run's MCAP.
pub(super) fn run_metadata(
    machine: &MachineInfo,
    loaded: &LoadedScenario,
    controller: &str,
    command_line: &str,
    encoding: Encoding,
) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::new();
    meta.insert("encoding".into(), encoding.name().to_string());
    // The run's identity's hashes (as in its metrics' `identity`).
    meta.insert(
        "scenario_sha256".into(),
        crate::identity::scenario_sha256(&loaded.scenario),
    );
    meta.insert(
        "model_sha256".into(),
        crate::identity::model_sha256(&loaded.mjcf_path),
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
        mujoco_version_text(machine.mujoco_version),
    );
    meta.insert("git_revision".into(), git_revision());
    // The machine as built (what was drawn), as in the metrics' `machine`.
    meta.insert("machine_build".into(), machine.build.to_string());
    meta.insert(
        "wall_clock_start_utc".into(),
        utc_rfc3339(std::time::SystemTime::now()),
    );
    meta
}

impl Writer {
    /// Start the file: the scenario and the MJCF files attached, the robot
    /// description, the static transforms, every channel, the first /log
    /// line.
    pub(super) fn open(
        mut mcap: McapLog,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        options: &LogOptions,
    ) -> Result<Writer, LogError> {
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
        for f in mjcf_files(&loaded.mjcf_path) {
            if let Ok(bytes) = std::fs::read(&f) {
                let name = format!(
                    "mjcf/{}",
                    f.file_name().unwrap_or_default().to_string_lossy()
                );
                mcap.attach(&name, "application/xml", &bytes, 0, modified_ns(&f))?;
            }
        }

        let bodies = &machine.bodies;
        let urdf = urdf_from_bodies("excavator", bodies)?;
        let mut out = Out {
            mcap,
            encoding: options.encoding,
            live: options.live.clone(),
            buf: Vec::with_capacity(4096),
        };
        let rd = out.channel("/robot_description", &Kind::RobotDescription)?;
        out.write(
            rd,
            0,
            Msg::RobotDescription(&RobotDescription { data: urdf }),
        )?;
        messages += 1;

        // Welded bodies: their transform in the parent is the model's own
        // body_pos/body_quat, for the whole run.
        let tf_static = out.channel("/tf_static", &Kind::FrameTransforms)?;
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
        out.write(
            tf_static,
            0,
            Msg::FrameTransforms(&FrameTransforms {
                transforms: statics,
            }),
        )?;
        messages += 1;

        let tf = out.channel("/tf", &Kind::FrameTransforms)?;
        let joint_states = out.channel("/joint_states", &Kind::JointState)?;
        let schemas = FlatSchemas::new();
        let mut control = Vec::new();
        let mut hydraulics = Vec::new();
        for (joint, cylinder) in machine.joint_names.iter().zip(&machine.cylinder_names) {
            control.push(out.channel(
                &format!("/control/{joint}"),
                &Kind::Flat(schemas.control.clone()),
            )?);
            hydraulics.push(out.channel(
                &format!("/hydraulics/{cylinder}"),
                &Kind::Flat(schemas.hydraulics.clone()),
            )?);
        }
        let supply = out.channel("/hydraulics/supply", &Kind::Flat(schemas.supply.clone()))?;
        let energy = out.channel("/energy", &Kind::Flat(schemas.energy.clone()))?;
        let snapshot = out.channel("/snapshot", &Kind::CompressedImage)?;
        let log = out.channel("/log", &Kind::Log)?;

        let sim = &loaded.scenario.sim;
        let mut writer = Writer {
            out,
            schemas,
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
        Ok(writer)
    }
}

impl Writer {
    /// Write `msg` on `ch` at `t_ns` and count it.
    fn put(&mut self, ch: ChannelId, t_ns: u64, msg: Msg<'_>) -> Result<(), LogError> {
        self.out.write(ch, t_ns, msg)?;
        self.messages += 1;
        Ok(())
    }

    /// Round a drawing as this file's encoding writes it.
    fn round_scene(&self, msg: &mut SceneUpdate) {
        round_scene_with(msg, encode::rounder(self.out.encoding));
    }

    fn set_scene(&mut self, setup: SceneSetup) -> Result<(), LogError> {
        let cylinders = self.out.channel("/cylinders", &Kind::SceneUpdate)?;
        let scene = self.out.channel("/scene", &Kind::SceneUpdate)?;
        let path = self.out.channel("/reference_path", &Kind::SceneUpdate)?;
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
    pub(super) fn record(&mut self, s: &Sample, due: &Due) -> Result<(), LogError> {
        if due.tf {
            self.write_tf(s)?;
        }
        if due.signals {
            self.write_signals(s)?;
        }
        if let Some(e) = &s.energy {
            let m = EnergyMsg::from_sample(s.t_s, e);
            let ch = self.ch.energy;
            self.out
                .write(ch, ns(s.t_s), Msg::Flat(&self.schemas.energy, &m))?;
            self.messages += 1;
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
        let (out, sc, ch) = (&mut self.out, &self.schemas, &self.ch);
        for (k, j) in s.joints.iter().enumerate() {
            let m = ControlMsg::from_sample(t, j);
            out.write(ch.control[k], time_ns, Msg::Flat(&sc.control, &m))?;
            self.messages += 1;
            let m = HydraulicsMsg::from_sample(t, j);
            out.write(ch.hydraulics[k], time_ns, Msg::Flat(&sc.hydraulics, &m))?;
            self.messages += 1;
        }
        let m = SupplyMsg::from_sample(s);
        out.write(ch.supply, time_ns, Msg::Flat(&sc.supply, &m))?;
        self.messages += 1;
        Ok(())
    }

    /// A snapshot picture and its /log line.
    fn snapshot(&mut self, t: f64, png: Vec<u8>) -> Result<(), LogError> {
        let msg = CompressedImage::png(Timestamp::from_ns(ns(t)), "overview", png);
        self.put(self.ch.snapshot, ns(t), Msg::CompressedImage(&msg))?;
        self.log(t, LogLevel::Info, &format!("snapshot at t = {t:.3} s"))
    }

    pub(super) fn log(&mut self, t: f64, level: LogLevel, message: &str) -> Result<(), LogError> {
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
                .out
                .mcap
                .attach(&name, media_type, &data, log_time_ns, create_time_ns),
        }
    }

    fn finish(self) -> Result<(), LogError> {
        self.out.mcap.finish()
    }

    fn written(&self) -> u64 {
        self.messages
    }
}

/// The MJCF file and every file it includes (`<include file="...">`,
/// relative to the including file's folder), in file name order.
fn mjcf_files(mjcf: &Path) -> Vec<PathBuf> {
    let mut files = vec![mjcf.to_path_buf()];
    let mut k = 0;
    while k < files.len() {
        let text = std::fs::read_to_string(&files[k]).unwrap_or_default();
        let dir = files[k].parent().map(Path::to_path_buf).unwrap_or_default();
        for part in text.split("<include").skip(1) {
            let tag = part.split('>').next().unwrap_or("");
            if let Some(name) = tag
                .split("file=\"")
                .nth(1)
                .and_then(|r| r.split('"').next())
            {
                let f = dir.join(name);
                if !files.contains(&f) {
                    files.push(f);
                }
            }
        }
        k += 1;
    }
    files.sort_by_key(|f| f.file_name().map(|n| n.to_os_string()));
    files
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
        .map(unix_ns)
        .unwrap_or(0)
}
