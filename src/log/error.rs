//! The one error type of the logging layer.

use std::path::PathBuf;

/// An error while writing a log, a URDF or a plot.
///
/// Each variant names the file (or robot) it concerns. The errors of the
/// crates underneath (mcap, serde_json, plotters, urdf-rs, png) are kept as
/// text so that none of their types is part of this API.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// Creating, writing or flushing a file failed.
    #[error("{path}: {action}: {source}")]
    Io {
        path: PathBuf,
        /// What was being done, e.g. "creating the MCAP file".
        action: &'static str,
        #[source]
        source: std::io::Error,
    },

    /// The MCAP writer refused a record.
    #[error("{path}: MCAP {action}: {message}")]
    Mcap {
        path: PathBuf,
        /// What was being written, e.g. "message on /tf".
        action: String,
        message: String,
    },

    /// A channel id that `McapLog::channel` did not hand out.
    #[error("{path}: channel id {channel} was never registered with McapLog::channel")]
    UnknownChannel { path: PathBuf, channel: u16 },

    /// A message could not be serialized to JSON.
    #[error("{path}: serializing a message for {topic} to JSON: {message}")]
    Serialize {
        path: PathBuf,
        topic: String,
        message: String,
    },

    /// The MCAP writer thread stopped without an error of its own (it
    /// panicked), or a write was asked after an earlier one had failed.
    #[error("{path}: MCAP writer thread: {message}")]
    WriterThread { path: PathBuf, message: String },

    /// `IMSTWIN_MCAP_WRITER` holds a value other than `thread` or `inline`.
    #[error("IMSTWIN_MCAP_WRITER={value}: allowed: thread (the default), inline")]
    WriterMode { value: String },

    /// The kinematic tree cannot be turned into a URDF.
    #[error("URDF for robot '{robot}': {detail}")]
    Urdf { robot: String, detail: String },

    /// A plot could not be drawn or encoded.
    #[error("{path}: plot '{title}': {message}")]
    Plot {
        path: PathBuf,
        title: String,
        message: String,
    },
}
