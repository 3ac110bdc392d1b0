//! One run of a scenario, the one every command and the Python package
//! drive: the twin stepped to its end (or to a failure, a signal, an
//! outside agent's last step), each step's sample handed to the run's
//! [`Sink`]s (the MCAP recorder, the trace, the render worker, the progress
//! bar), then the metrics.
//!
//! A sink's failure is the sink's: it is reported in the outcome (the
//! MCAP's in the metrics' `failure` too) and the run finishes its other
//! sinks and its metrics. Only input that turns out bad before the first
//! step (a scenario the model cannot run, a snapshot size beyond the
//! model's buffer) is an `Err` of [`run_scenario`].

mod compare;
mod progress;
mod realtime;
mod recorder;
mod render;
mod sink;
mod trace;

pub use compare::{
    check_compare_outputs, compare, compare_outputs, lock_compare_outputs, CompareEntry,
    CompareOptions, CompareOutcome, OnRun,
};
pub use progress::ProgressSink;
pub use realtime::RealtimeSink;
pub use recorder::{machine_info_for_logs, mcap_message_count, RecorderSink, LIVE_SINK, MCAP_SINK};
pub use render::{cylinder_glyphs, RenderSink};
pub use sink::{Products, Sink, SinkFailure, SinkOutput};
pub use trace::TraceSink;

use crate::error::{Error, Result};
use crate::log::recorder::LogOptions;
use crate::log::{LogLevel, Trace};
use crate::mujoco::{MjError, Model};
use crate::output;
use crate::scenario::LoadedScenario;
use crate::sim::{ControllerFactory, Metrics, Twin};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Set by SIGINT/SIGTERM; runs check it every step.
pub type StopFlag = Arc<AtomicBool>;

/// The models of a run: `physics` steps (the lean model of the MJCF, or
/// the full one), `full` describes the machine in the logs and draws the
/// pictures. They must have the same physics
/// ([`Model::check_same_physics`]); then the metrics are those of a run on
/// `full`.
#[derive(Clone, Copy)]
pub struct Machine<'m> {
    pub physics: &'m Model,
    pub full: &'m Model,
}

impl<'m> Machine<'m> {
    /// One model that steps and draws.
    pub fn one(model: &'m Model) -> Machine<'m> {
        Machine {
            physics: model,
            full: model,
        }
    }

    fn same(&self) -> bool {
        std::ptr::eq(self.physics, self.full)
    }
}

/// Where each joint's controller comes from.
pub enum Controllers<'a, 'f> {
    /// The registry's, of the scenario's `controller.kind`.
    Registry,
    /// `make`'s (the Python package's controllers). When the stop flag is
    /// set and `failure` gives a message, the run ends as failed with it
    /// (metrics `failure`), not as interrupted.
    Factory {
        make: &'a mut ControllerFactory<'f>,
        failure: &'a (dyn Fn() -> Option<String> + Sync),
    },
}

/// What to do alongside one run.
pub struct RunOptions<'a> {
    /// The MCAP to write (as NAME.partial, renamed once finished).
    pub mcap: Option<&'a Path>,
    /// A progress bar on stderr (when it is a terminal).
    pub progress: bool,
    pub stop: Option<&'a StopFlag>,
    /// Recorded in the MCAP's metadata.
    pub command_line: String,
    /// Keep a decimated trace in memory for plots.
    pub trace: bool,
    /// Render the scenario's snapshots (needs an MCAP or a live view to
    /// carry them).
    pub snapshots: bool,
    /// The MCAP's encoding and the live view its messages also go to (with
    /// a live view and no `mcap`, the log goes to the live view only).
    pub log: LogOptions,
    /// Hold the step loop to the wall clock (one simulated second per
    /// second), for watching it live.
    pub realtime: bool,
}

/// How one run ended.
#[derive(Debug)]
pub struct RunOutcome {
    pub metrics: Metrics,
    pub trace: Option<Trace>,
    /// Why it stopped early (numerical failure, interrupt), if it did.
    pub stopped: Option<Error>,
    /// Messages in the finished MCAP, read back from the file's summary.
    pub mcap_messages: u64,
    /// Writing the MCAP failed (disk full, `ulimit -f`, ...): the run went on
    /// without it and its metrics are marked failed; the data written so far
    /// is in `mcap_partial`.
    pub write_error: Option<Error>,
    /// Where an MCAP that could not be finished was left.
    pub mcap_partial: Option<PathBuf>,
    /// The other sinks that failed (the run's data is complete without
    /// them: pictures, the trace, the progress bar).
    pub failures: Vec<SinkFailure>,
    /// What the run's outputs lack, in words (snapshots that failed, an
    /// MCAP whose message count could not be read back).
    pub warnings: Vec<String>,
}

impl RunOutcome {
    /// Say on stderr what the outputs lack (the failed sinks other than
    /// the MCAP, whose failure the caller reports with the metrics file).
    pub fn print_warnings(&self) {
        for f in &self.failures {
            output::eprint(&format!(
                "warning: the {} failed (the run's other outputs are complete): {}\n",
                f.sink, f.error
            ));
        }
        for w in &self.warnings {
            output::eprint(&format!("warning: {w}\n"));
        }
    }
}

/// The twin of `loaded` on `machine.physics` with `controllers`; a name
/// the model lacks is the MJCF's fault (exit 2 naming it).
pub fn build_twin(
    machine: &Machine,
    loaded: &LoadedScenario,
    controllers: &mut Controllers,
) -> Result<Twin> {
    if !machine.same() {
        machine
            .full
            .check_same_physics(machine.physics)
            .map_err(|source| Error::Model {
                file: loaded.mjcf_path.display().to_string(),
                source,
            })?;
    }
    let sc = &loaded.scenario;
    let kind = sc.controller.kind.clone();
    let file = loaded.path.display().to_string();
    let twin = match controllers {
        Controllers::Registry => Twin::new(machine.physics, sc, &kind, &file),
        Controllers::Factory { make, .. } => {
            Twin::with_controllers(machine.physics, sc, &kind, &file, *make)
        }
    };
    twin.map_err(|e| model_error(&loaded.mjcf_path, e))
}

/// A name the twin looks up in the MJCF and does not find is the model
/// file's fault: exit 2 naming the file.
pub fn model_error(mjcf: &Path, e: Error) -> Error {
    match e {
        Error::Mujoco(source @ MjError::NotFound { .. }) => Error::Model {
            file: mjcf.display().to_string(),
            source,
        },
        other => other,
    }
}

/// The sinks `opts` asks for, in the order they are fed: the MCAP
/// recorder (or, with a live view and no MCAP, the live view's), the
/// render worker (the scenario's snapshots, when there is a log to carry
/// them), the trace, the progress bar, the realtime pacing. Input that
/// cannot work (a snapshot size beyond the model's buffer) is an `Err`
/// here, before anything is written.
pub fn sinks_for<'s>(
    machine: &Machine<'s>,
    loaded: &'s LoadedScenario,
    opts: &RunOptions,
) -> Result<Vec<Box<dyn Sink + 's>>> {
    let mut sinks: Vec<Box<dyn Sink + 's>> = Vec::new();
    let full = (!machine.same()).then_some(machine.full);
    let recorder = match (opts.mcap, &opts.log.live) {
        (Some(dest), _) => Some(
            RecorderSink::new(dest, loaded, full, &opts.command_line)
                .with_options(opts.log.clone()),
        ),
        (None, Some(_)) => Some(RecorderSink::live_only(
            loaded,
            full,
            &opts.command_line,
            opts.log.clone(),
        )),
        (None, None) => None,
    };
    if let Some(recorder) = recorder {
        sinks.push(Box::new(recorder));
        if opts.snapshots && !loaded.scenario.snapshots.times.is_empty() {
            sinks.push(Box::new(RenderSink::new(machine.full, loaded)?));
        }
    }
    if opts.trace {
        sinks.push(Box::new(TraceSink::default()));
    }
    if opts.progress {
        if let Some(bar) = ProgressSink::on_terminal(loaded.scenario.duration) {
            sinks.push(Box::new(bar));
        }
    }
    if opts.realtime {
        sinks.push(Box::new(RealtimeSink::default()));
    }
    Ok(sinks)
}

/// Run one scenario to its end (or to a failure or a signal) with the
/// outputs `opts` asks for. Bad input is `Err`; a run that starts always
/// finishes its outputs and returns its metrics, with `stopped` saying why
/// it ended early.
pub fn run_scenario(
    machine: &Machine,
    loaded: &LoadedScenario,
    opts: &RunOptions,
    mut controllers: Controllers,
) -> Result<RunOutcome> {
    let twin = build_twin(machine, loaded, &mut controllers)?;
    let sinks = sinks_for(machine, loaded, opts)?;
    let failure = match &controllers {
        Controllers::Registry => None,
        Controllers::Factory { failure, .. } => Some(*failure),
    };
    let mut run = Run::start(twin, sinks, &loaded.stem(), opts.stop, failure);
    run.set_identity(crate::identity::Identity::of(loaded));
    run.to_end();
    Ok(run.finish())
}

/// One sink and what became of it.
struct Slot<'s> {
    sink: Box<dyn Sink + 's>,
    failed: bool,
    output: SinkOutput,
}

/// A run under way: the twin and its sinks. [`Run::to_end`] steps it to
/// its end; an outside agent steps it with [`Run::step`],
/// [`Run::begin_tick`] and [`Run::apply_commands`]; [`Run::finish`]
/// finishes every sink and gives the outcome.
pub struct Run<'s> {
    twin: Twin,
    slots: Vec<Slot<'s>>,
    stem: String,
    stop: Option<&'s StopFlag>,
    controller_failure: Option<&'s (dyn Fn() -> Option<String> + Sync)>,
    steps: u64,
    stopped: Option<Error>,
    ended: bool,
    final_metrics: Option<Metrics>,
    failures: Vec<SinkFailure>,
    products: Products,
    wall_s: f64,
    /// What produced the run, written into its metrics ([`Run::set_identity`]).
    identity: Option<crate::identity::Identity>,
}

impl<'s> Run<'s> {
    /// Start the sinks on `twin` (the 3-D scene computed once if one needs
    /// it). `stem` names the scenario in the metrics; `stop` ends
    /// [`Run::to_end`] at the next step (as failed when
    /// `controller_failure` gives a message, else as interrupted).
    pub fn start(
        twin: Twin,
        sinks: Vec<Box<dyn Sink + 's>>,
        stem: &str,
        stop: Option<&'s StopFlag>,
        controller_failure: Option<&'s (dyn Fn() -> Option<String> + Sync)>,
    ) -> Run<'s> {
        let sc = twin.scenario();
        let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
        let mut run = Run {
            twin,
            slots: sinks
                .into_iter()
                .map(|sink| Slot {
                    sink,
                    failed: false,
                    output: SinkOutput::None,
                })
                .collect(),
            stem: stem.to_string(),
            stop,
            controller_failure,
            steps,
            stopped: None,
            ended: false,
            final_metrics: None,
            failures: Vec::new(),
            products: Products::default(),
            wall_s: 0.0,
            identity: None,
        };
        let scene = if run.slots.iter().any(|s| s.sink.needs_scene()) {
            match run.twin.scene_setup() {
                Ok(s) => Some(s),
                Err(e) => {
                    let text = format!("the 3-D scene could not be computed: {e}");
                    run.products.notes.push((0.0, LogLevel::Warning, text));
                    None
                }
            }
        } else {
            None
        };
        let twin = &run.twin;
        Self::feed(
            &mut run.slots,
            &mut run.failures,
            &mut run.products,
            twin.time(),
            |s| s.start(twin, scene.as_ref()),
        );
        run
    }

    /// Call `f` on every sink that has not failed; a failure is noted and
    /// the sink let go.
    fn feed(
        slots: &mut [Slot<'s>],
        failures: &mut Vec<SinkFailure>,
        products: &mut Products,
        t: f64,
        mut f: impl FnMut(&mut dyn Sink) -> Result<(), Error>,
    ) {
        for slot in slots.iter_mut().filter(|s| !s.failed) {
            if let Err(error) = f(slot.sink.as_mut()) {
                Self::fail(slot, failures, products, t, error);
            }
        }
    }

    fn fail(
        slot: &mut Slot<'s>,
        failures: &mut Vec<SinkFailure>,
        products: &mut Products,
        t: f64,
        error: Error,
    ) {
        slot.failed = true;
        slot.output = slot.sink.abandon();
        let sink = slot.sink.name();
        products
            .notes
            .push((t, LogLevel::Warning, format!("the {sink} failed: {error}")));
        failures.push(SinkFailure {
            sink,
            error,
            mark: slot.sink.failure_mark(),
        });
    }

    /// The twin (its state after the last step).
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// The run's number of physics steps, `round(duration / physics_dt)`.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Wall time the run has taken so far [s] (its metrics' `wall_s`).
    pub fn wall_s(&self) -> f64 {
        self.wall_s
    }

    /// Count `s` of wall time spent on the run outside its own calls
    /// (building the twin).
    pub fn add_wall_s(&mut self, s: f64) {
        self.wall_s += s;
    }

    /// Feed the sinks the step just taken.
    fn after_step(&mut self) {
        let twin = &self.twin;
        Self::feed(
            &mut self.slots,
            &mut self.failures,
            &mut self.products,
            twin.time(),
            |s| s.step(twin),
        );
    }

    /// One physics step with the twin's controllers, then the sinks. `Err`
    /// is the twin's failure (the run should end there).
    pub fn step(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let r = self.twin.step();
        if r.is_ok() {
            self.after_step();
        }
        self.wall_s += t0.elapsed().as_secs_f64();
        r
    }

    /// Begin the next step and stop at its control tick, after the
    /// sensors ([`Twin::begin_tick`]); nothing reaches the sinks until
    /// [`Run::apply_commands`] finishes the step.
    pub fn begin_tick(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let r = self.twin.begin_tick();
        self.wall_s += t0.elapsed().as_secs_f64();
        r
    }

    /// Finish the step [`Run::begin_tick`] began with an outside agent's
    /// commands (and telemetry), then the sinks.
    pub fn apply_commands(
        &mut self,
        commands: &[crate::control::Command],
        telemetry: &[crate::control::Telemetry],
    ) -> Result<()> {
        let t0 = Instant::now();
        let r = self.twin.apply_commands(commands, telemetry);
        if r.is_ok() {
            self.after_step();
        }
        self.wall_s += t0.elapsed().as_secs_f64();
        r
    }

    /// Step while the twin's time is more than half a step short of `t`
    /// [s], checking the stop flag at every step: `Err` is the twin's
    /// failure or [`Error::Interrupted`].
    pub fn advance_to(&mut self, t: f64) -> Result<()> {
        while self.twin.time() + 0.5 * self.twin.physics_dt() < t {
            if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return Err(Error::Interrupted {
                    time: self.twin.time(),
                });
            }
            self.step()?;
        }
        Ok(())
    }

    /// Step to the end of the scenario, a numerical failure or the stop
    /// flag, then give the sinks the state at the last instant (not after
    /// a failure).
    pub fn to_end(&mut self) {
        let t0 = Instant::now();
        while self.twin.step_index() < self.steps {
            if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                let time = self.twin.time();
                self.stopped = Some(match self.controller_failure.and_then(|f| f()) {
                    Some(message) => Error::Numerical { time, message },
                    None => Error::Interrupted { time },
                });
                break;
            }
            if let Err(e) = self.twin.step() {
                self.stopped = Some(e);
                break;
            }
            self.after_step();
        }
        self.wall_s += t0.elapsed().as_secs_f64();
        self.end(None);
    }

    /// The run ends here: `stopped` says why if early (an outside agent's
    /// episode cut short, a failure it met). The sinks get the state at the
    /// last instant unless the run failed. [`Run::to_end`] calls it; later
    /// calls change nothing.
    pub fn end(&mut self, stopped: Option<Error>) {
        if self.ended {
            return;
        }
        self.ended = true;
        if self.stopped.is_none() {
            self.stopped = stopped;
        }
        if !matches!(self.stopped, None | Some(Error::Interrupted { .. })) {
            return;
        }
        let t0 = Instant::now();
        if let Ok(last) = self.twin.final_sample() {
            let t = last.t_s;
            Self::feed(
                &mut self.slots,
                &mut self.failures,
                &mut self.products,
                t,
                |s| s.last(last),
            );
        }
        self.wall_s += t0.elapsed().as_secs_f64();
    }

    /// Whether the run has ended ([`Run::end`]).
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Why the run stopped early, if it did.
    pub fn stopped(&self) -> Option<&Error> {
        self.stopped.as_ref()
    }

    /// The identity of what produced the run (scenario, model, controller,
    /// seed, overrides, version), carried in its metrics.
    pub fn set_identity(&mut self, identity: crate::identity::Identity) {
        self.identity = Some(identity);
    }

    /// The metrics so far: the twin's, marked with why the run stopped and
    /// with the sinks' failures that mark them.
    pub fn metrics(&self) -> Metrics {
        if let Some(m) = &self.final_metrics {
            return m.clone();
        }
        let mut m = self.twin.metrics(&self.stem, self.wall_s);
        m.identity.clone_from(&self.identity);
        match &self.stopped {
            Some(Error::Interrupted { .. }) => m.interrupted = true,
            Some(e) => m.failure = Some(e.to_string()),
            None => {}
        }
        for f in &self.failures {
            mark(&mut m, f);
        }
        m
    }

    /// Finish every sink (the producers of pictures and log lines first,
    /// then each with the metrics and the products) and give the outcome.
    pub fn finish(mut self) -> RunOutcome {
        self.finish_outputs()
    }

    /// As [`Run::finish`], keeping the twin (an outside agent may still
    /// read its last state); the run takes no sinks after it, and its
    /// [`Run::metrics`] are the outcome's.
    pub fn finish_outputs(&mut self) -> RunOutcome {
        self.end(None);
        let t = self.twin.time();
        for slot in self.slots.iter_mut().filter(|s| !s.failed) {
            if let Err(e) = slot.sink.collect(t, &mut self.products) {
                Self::fail(slot, &mut self.failures, &mut self.products, t, e);
            }
        }
        // Every number the run reports is finite and physically bounded, or
        // the run failed (a failed run's figures are marked already).
        if !matches!(
            self.stopped,
            Some(Error::Numerical { .. } | Error::Mujoco(_))
        ) {
            let m = self.metrics();
            if let Err(message) = crate::sim::limits::check_metrics(&m) {
                let e = Error::Numerical {
                    time: self.twin.time(),
                    message,
                };
                match &self.stopped {
                    None => self.stopped = Some(e),
                    Some(_) => self.failures.push(SinkFailure {
                        sink: "metrics",
                        mark: Some("a reported number is not finite or out of its physical bounds"),
                        error: e,
                    }),
                }
            }
        }
        let mut metrics = self.metrics();
        for slot in self.slots.iter_mut().filter(|s| !s.failed) {
            match slot.sink.finish(&metrics, &self.products) {
                Ok(out) => slot.output = out,
                Err(e) => {
                    Self::fail(slot, &mut self.failures, &mut self.products, t, e);
                    if let Some(f) = self.failures.last() {
                        mark(&mut metrics, f);
                    }
                }
            }
        }
        let mut warnings = Vec::new();
        let failed: Vec<String> = self
            .products
            .pictures
            .iter()
            .filter_map(|f| f.png.as_ref().err().map(|e| e.to_string()))
            .collect();
        if let Some(first) = failed.first() {
            warnings.push(format!(
                "{} of {} snapshots failed (the run's other outputs are complete): {first}",
                failed.len(),
                self.products.pictures.len()
            ));
        }
        let mut trace = None;
        let mut mcap_messages = 0;
        let mut mcap_partial = None;
        for slot in std::mem::take(&mut self.slots) {
            match slot.output {
                SinkOutput::None => {}
                SinkOutput::Trace(t) => trace = Some(t),
                SinkOutput::Mcap { path, messages } => match messages {
                    Ok(n) => mcap_messages = n,
                    Err(e) => warnings.push(format!(
                        "the message count of {} could not be read back: {e}",
                        path.display()
                    )),
                },
                SinkOutput::McapPartial { path } => mcap_partial = path,
            }
        }
        let mut failures = std::mem::take(&mut self.failures);
        let write_error = failures
            .iter()
            .position(|f| f.sink == MCAP_SINK)
            .map(|i| failures.remove(i).error);
        self.final_metrics = Some(metrics.clone());
        RunOutcome {
            metrics,
            trace,
            stopped: self.stopped.take(),
            mcap_messages,
            write_error,
            mcap_partial,
            failures,
            warnings,
        }
    }
}

/// Add a failure that marks the metrics to their `failure`.
fn mark(m: &mut Metrics, f: &SinkFailure) {
    let Some(words) = f.mark else {
        return;
    };
    let text = format!("{words}: {}", f.error);
    m.failure = Some(match m.failure.take() {
        Some(prev) => format!("{prev}; {text}"),
        None => text,
    });
}
