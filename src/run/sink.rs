//! Where a run's samples go besides its metrics: the [`Sink`] trait, and
//! what sinks hand each other at the end ([`Products`]).

use crate::error::Error;
use crate::log::{LogLevel, Trace};
use crate::mujoco::render::Frame;
use crate::sim::{Metrics, Sample, SceneSetup, Twin};
use std::path::PathBuf;

/// One output of a run, fed every physics step.
///
/// A sink that returns `Err` from any call is not called again but for
/// [`Sink::abandon`]: the run goes on and finishes its other sinks and its
/// metrics, and the failure is reported in the outcome (and in the
/// metrics' `failure` when [`Sink::failure_mark`] says so).
pub trait Sink: Send {
    /// What it is, in messages ("MCAP", "trace", "render worker", ...).
    fn name(&self) -> &'static str;

    /// Whether it draws the 3-D scene ([`Sink::start`] then gets it).
    fn needs_scene(&self) -> bool {
        false
    }

    /// Before the first step, with the twin as built and the scene if
    /// [`Sink::needs_scene`] (`None` when it could not be computed).
    fn start(&mut self, _twin: &Twin, _scene: Option<&SceneSetup>) -> Result<(), Error> {
        Ok(())
    }

    /// After each physics step: `twin.sample()` is the state at the step's
    /// start, `twin.time()` its end.
    fn step(&mut self, twin: &Twin) -> Result<(), Error>;

    /// The state at the end of the run (not after a numerical failure).
    fn last(&mut self, _sample: &Sample) -> Result<(), Error> {
        Ok(())
    }

    /// After the loop: what this sink made for the others (pictures, log
    /// lines), at simulated time `t_end` [s].
    fn collect(&mut self, _t_end: f64, _products: &mut Products) -> Result<(), Error> {
        Ok(())
    }

    /// Finish with the run's metrics and every sink's products; what it
    /// leaves for the caller.
    fn finish(&mut self, metrics: &Metrics, products: &Products) -> Result<SinkOutput, Error>;

    /// After this sink failed: let go of what it holds (finishing what can
    /// be finished); what it leaves for the caller.
    fn abandon(&mut self) -> SinkOutput {
        SinkOutput::None
    }

    /// The words a failure of this sink adds to the metrics' `failure`
    /// (`None`: it does not mark them; the run's data is complete without it).
    fn failure_mark(&self) -> Option<&'static str> {
        None
    }
}

/// A sink behind a pointer: a boxed one, or one the caller keeps and
/// lends to the run (to read it afterwards).
macro_rules! forward_sink {
    ($($ptr:ty),*) => {$(
        impl<S: Sink + ?Sized> Sink for $ptr {
            fn name(&self) -> &'static str {
                (**self).name()
            }
            fn needs_scene(&self) -> bool {
                (**self).needs_scene()
            }
            fn start(&mut self, twin: &Twin, scene: Option<&SceneSetup>) -> Result<(), Error> {
                (**self).start(twin, scene)
            }
            fn step(&mut self, twin: &Twin) -> Result<(), Error> {
                (**self).step(twin)
            }
            fn last(&mut self, sample: &Sample) -> Result<(), Error> {
                (**self).last(sample)
            }
            fn collect(&mut self, t_end: f64, products: &mut Products) -> Result<(), Error> {
                (**self).collect(t_end, products)
            }
            fn finish(&mut self, metrics: &Metrics, products: &Products) -> Result<SinkOutput, Error> {
                (**self).finish(metrics, products)
            }
            fn abandon(&mut self) -> SinkOutput {
                (**self).abandon()
            }
            fn failure_mark(&self) -> Option<&'static str> {
                (**self).failure_mark()
            }
        }
    )*};
}

forward_sink!(&mut S, Box<S>);

/// What sinks make at the end for the others to keep.
#[derive(Debug, Default)]
pub struct Products {
    /// The pictures of the run's snapshots, in time order.
    pub pictures: Vec<Frame>,
    /// Log lines `(t [s], level, text)` for the run's log.
    pub notes: Vec<(f64, LogLevel, String)>,
}

/// What a finished (or abandoned) sink leaves for the caller.
#[derive(Debug, Default)]
pub enum SinkOutput {
    #[default]
    None,
    /// The decimated trace.
    Trace(Trace),
    /// A finished MCAP file and its message count, read back from the
    /// file (the error when it could not be: a warning of the run).
    Mcap {
        path: PathBuf,
        messages: Result<u64, Error>,
    },
    /// An MCAP that could not be finished, left at `path` (if anything was
    /// written).
    McapPartial { path: Option<PathBuf> },
}

/// A sink that failed: which, and why.
#[derive(Debug)]
pub struct SinkFailure {
    pub sink: &'static str,
    pub error: Error,
    /// The words it added to the metrics' `failure`, if any.
    pub mark: Option<&'static str>,
}
