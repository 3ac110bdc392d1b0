//! A twin of a measured machine: replay a log of valve commands on the
//! twin, compare it with what was measured, and calibrate the plant's
//! parameters from it (`docs/calibration.md`).
//!
//! - `units`: the units a log's columns may be in;
//! - `map`: `MAP.toml`, which column is what;
//! - `log`: reading CSV, Parquet and MCAP logs and checking them;
//! - `drive`: the twin started at the log's initial state and driven by its
//!   commands (or closed loop on its reference);
//! - `fit`: per-signal NRMSE, R², worst error;
//! - `output`: tables, overlay plots, the combined MCAP;
//! - `command`: `imstwin replay`;
//! - `calibrate`: `imstwin calibrate`, the fit of plant parameters to a log;
//! - `riglog`: `imstwin rig-log`, what a rig's logger records of a run.

pub mod calibrate;
pub mod command;
pub mod drive;
pub mod fit;
pub mod log;
pub mod map;
pub mod output;
pub mod riglog;
pub mod units;

pub use calibrate::{calibrate, CalibrateArgs};
pub use command::{replay, ReplayArgs};
pub use riglog::{rig_log, RigLogArgs};
