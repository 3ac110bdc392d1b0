//! The step loop and what it measures. Scenario -> machine (the actuated
//! joints from the MJCF name contract, `machine`) -> builder -> the step
//! loop (`twin`: physics, hydraulics, control) -> one [`Sample`] per step
//! -> metrics (`accumulator`, `ledger`) and logs (`crate::log`).
//!
//! - `machine`: joint discovery, the bodies for the URDF;
//! - `kinematics`: cylinder length maps from MuJoCo;
//! - `reference`: the run's reference on `control::trajectory`;
//! - `builder`: `Twin::new`, the initial equilibrium, `nominal_for_joint`;
//! - `twin`: `Twin::step`;
//! - `friction`: the friction linearisation into MuJoCo's damping;
//! - `ledger`: the mechanical energy ledger;
//! - `accumulator`: tracking and pressure statistics from samples;
//! - `bounds`: physical bounds of the hydraulic state;
//! - `limits`: every reported number finite and physically bounded;
//! - `sample`: the per-step record;
//! - `disturbance`: the scripted payload, the terrain's slice for pictures;
//! - `soil`: the twin's side of `crate::terrain` (bucket geometry, pose,
//!   payload body, work metrics); `metrics`: the metrics JSON;
//! - `restart`: initial conditions set from outside (a replay's logged pressures).

mod accumulator;
pub mod bounds; // python: the observation bounds of the Gymnasium env
mod builder;
pub mod disturbance;
mod friction;
pub mod kinematics;
mod ledger;
pub mod limits;
pub mod machine;
pub mod metrics;
pub mod reference;
mod restart;
pub mod sample;
pub mod soil;
mod twin;

pub use crate::description::MachineInfo;
pub use builder::{build_reference, nominal_for_joint, rated_payload_kg, ControllerFactory}; // python: ControllerFactory
pub use kinematics::{CylinderMap, JointIds};
pub use machine::{actuated_joints, discover_joints, ActuatedJoint};
pub use metrics::*;
pub use reference::Reference;
pub use sample::{
    BodyPose, CylinderDims, EnergySample, JointSample, Sample, SceneSetup, SupplySample,
};
pub use twin::Twin;
