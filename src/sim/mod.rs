//! The step loop and what it measures: the twin itself, the machine's
//! kinematics from the model, the reference motion, the environment's
//! forces, and the metrics of a run.

pub mod disturbance;
pub mod kinematics;
pub mod metrics;
pub mod reference;
mod twin;

pub use kinematics::{CylinderMap, JointIds};
pub use metrics::*;
pub use reference::{PlanarArm, Reference};
pub use twin::{JointSnapshot, Twin};
