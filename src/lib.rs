//! imstwin: a digital twin of a hydraulic excavator front driven by an
//! independent metering system.
//!
//! A scenario file is parsed and validated, the machine's MJCF is loaded into
//! MuJoCo, and each step runs physics, hydraulics and the controllers in turn,
//! while a logger streams what happened to MCAP. See `docs/architecture.md`.

pub mod mujoco;
pub mod app;
pub mod error;
pub use error::{Error, Result};
