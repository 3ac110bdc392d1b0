//! imstwin: a digital twin of a hydraulic excavator front driven by an
//! independent metering system.
//!
//! A scenario file is parsed and validated, the machine's MJCF is loaded into
//! MuJoCo, and each step runs physics, hydraulics and the controllers in turn,
//! while a logger streams what happened to MCAP. See `docs/architecture.md`.
//!
//! - [`mujoco`]: the only module that talks to C (bindgen + safe wrapper, OSMesa).
//! - [`hydraulics`]: pure Rust IMS circuit with an energy ledger.
//! - [`control`]: pure Rust sensors and per-joint controllers (C1, C2, PID, open loop).
//! - [`scenario`]: the TOML experiment files.
//! - [`sim`]: the twin's step loop and metrics.
//! - [`log`]: MCAP, URDF, plots.

pub mod app;
pub mod control;
pub mod decimal;
pub mod description;
pub mod drawing;
pub mod error;
// export: MCAP -> Parquet/CSV tables (engineer LOG).
pub mod export;
pub mod hydraulics;
pub mod identity;
pub mod input;
pub mod log;
pub mod mujoco;
pub mod numbers;
pub mod output;
pub mod perf;
pub mod registry;
pub mod replay; // replay and calibration against logs (docs/calibration.md)
pub mod run;
pub mod scenario;
pub mod sim;
pub mod stats; // paired multi-seed statistics
pub mod sweep;

pub use error::{Error, Result};
