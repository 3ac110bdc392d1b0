//! The crate's error type. Every variant is either the user's input (exit
//! code 2) or a run that failed (exit code 1); see `docs/errors.md`.

use crate::mujoco::MjError;
use crate::scenario::ScenarioError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scenario file or a command-line override.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Bad command-line input that is not a scenario key.
    #[error("{0}")]
    Usage(String),
    /// The MJCF could not be loaded, or lacks a name the twin needs.
    #[error("{file}: {source}")]
    Model {
        file: String,
        #[source]
        source: MjError,
    },
    /// A scenario value that only turns out wrong against the model (an
    /// unreachable waypoint, a reference beyond the cylinder's stroke, an
    /// initial error outside the funnel).
    #[error("{file}: {message}")]
    Inconsistent { file: String, message: String },
    /// The simulation stopped: a non-finite state, a MuJoCo warning or a
    /// pressure outside physical bounds, with the time and the quantity.
    #[error("simulation failed at t = {time:.4} s: {message}")]
    Numerical { time: f64, message: String },
    /// MuJoCo failed at run time (not a model-loading problem).
    #[error(transparent)]
    Mujoco(#[from] MjError),
    /// Writing an output file.
    #[error("{path}: {message}")]
    Output { path: String, message: String },
    /// The run was stopped by SIGINT/SIGTERM (outputs were finished).
    #[error("interrupted by signal at t = {time:.3} s; outputs so far were written and marked interrupted")]
    Interrupted { time: f64 },
    /// A sweep stopped by SIGINT/SIGTERM: the finished runs were written.
    #[error("sweep interrupted by signal: {finished} of {total} runs finished and written to {out} (summary marked interrupted)")]
    SweepInterrupted {
        finished: usize,
        total: usize,
        out: String,
    },
    /// A command without a simulated time (bench, snapshot) stopped by
    /// SIGINT/SIGTERM; it wrote nothing.
    #[error("interrupted by signal: {0}")]
    Stopped(String),
    /// A sweep in which every run failed.
    #[error("{0}")]
    Sweep(String),
}

impl Error {
    /// 2 for the user's input, 1 for a failed run, 130 for an interrupt.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Scenario(ScenarioError::Interrupted { .. }) => 130,
            Error::Scenario(_)
            | Error::Usage(_)
            | Error::Model { .. }
            | Error::Inconsistent { .. } => 2,
            Error::Interrupted { .. } | Error::SweepInterrupted { .. } | Error::Stopped(_) => 130,
            _ => 1,
        }
    }

    pub fn output(path: &std::path::Path, e: impl std::fmt::Display) -> Error {
        Error::Output {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl From<crate::input::InputError> for Error {
    fn from(e: crate::input::InputError) -> Self {
        match e {
            crate::input::InputError::Bad { .. } => Error::Usage(e.to_string()),
            crate::input::InputError::Interrupted { file } => Error::Stopped(format!(
                "{file}: stopped while waiting to read it; nothing was written"
            )),
        }
    }
}
