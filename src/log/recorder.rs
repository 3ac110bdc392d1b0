//! Streams a twin's run into an MCAP file that opens in Foxglove: the URDF,
//! /tf (moving bodies) and /tf_static (welded bodies, once at the start),
//! /joint_states (shaped like ROS sensor_msgs/JointState), per-joint control,
//! per-cylinder hydraulics, supply, energy, snapshots and a log, with the
//! scenario and MJCF attached. Everything comes from the twin's per-step
//! [`Sample`] (at its own instant) and, once, its [`MachineInfo`]; nothing
//! here reads MuJoCo. Every numeric field name carries its unit.

use super::encode::{self, Encoding};
use super::foxglove::LogLevel;
use super::live::LiveHub;
use super::mcap_writer::{McapLog, McapSink};
use super::messages::ns;
use super::meta::unix_ns;
use super::scene_schedule::SceneSchedule;
use super::writer::{copy_for_writer, profile, run_metadata, Command, Due, Writer};
use super::writer_thread::{Serve, WriterThread};
use super::LogError;
use crate::description::MachineInfo;
use crate::scenario::LoadedScenario;
use crate::sim::{Metrics, Sample, SceneSetup};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The name of a recorder's log that goes to a live view only (no file),
/// in its errors.
pub const LIVE_ONLY: &str = "(live view)";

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
        // A value that is not UTF-8 is a wrong value, not an unset one.
        match std::env::var_os("IMSTWIN_MCAP_WRITER").map(|v| v.into_string()) {
            None => Ok(WriteMode::Thread),
            Some(Ok(v)) if v.is_empty() || v == "thread" => Ok(WriteMode::Thread),
            Some(Ok(v)) if v == "inline" => Ok(WriteMode::Inline),
            Some(Ok(value)) => Err(LogError::WriterMode { value }),
            Some(Err(raw)) => Err(LogError::WriterMode {
                value: format!("{} (not UTF-8)", raw.to_string_lossy()),
            }),
        }
    }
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
    scene: Option<SceneSchedule>,
    /// The text of the first error returned: every later call fails.
    failed: Option<String>,
    encoding: Encoding,
}

enum Backend {
    Inline(Box<Writer>),
    Thread(WriterThread<Writer>),
    Finished,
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
        Self::create_with_options(
            Some(path),
            machine,
            loaded,
            controller,
            command_line,
            &LogOptions::default(),
        )
    }

    /// A recorder as `options` say: the MCAP at `path` (`None`: no file,
    /// for a live view only), in its encoding, every message also to its
    /// live view; written as [`WriteMode::from_env`] says.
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
                let name = PathBuf::from(LIVE_ONLY);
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
        Self::start(mcap, &name, machine, loaded, controller, mode, options)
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
        let json = LogOptions::default();
        Self::start(mcap, path, machine, loaded, controller, mode, &json)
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
        let json = LogOptions::default();
        Self::start(mcap, path, machine, loaded, controller, mode, &json)
    }

    fn start(
        mcap: McapLog,
        path: &Path,
        machine: &MachineInfo,
        loaded: &LoadedScenario,
        controller: &str,
        mode: WriteMode,
        options: &LogOptions,
    ) -> Result<Recorder, LogError> {
        let writer = Writer::open(mcap, machine, loaded, controller, options)?;
        let sim = &loaded.scenario.sim;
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
            failed: None,
            encoding: options.encoding,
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
    /// cut, payload; when they change, at most [`SCENE_HZ`](super::scene_schedule::SCENE_HZ)) and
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
        self.scene = Some(SceneSchedule::new(setup, encode::rounder(self.encoding)));
        Ok(())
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
        let scene = self.scene.as_mut().and_then(|sc| sc.due(s));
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
            Backend::Inline(w) => w.written(),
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
            create_time_ns: unix_ns(std::time::SystemTime::now()),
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
