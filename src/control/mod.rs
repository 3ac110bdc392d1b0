//! Controllers of one joint each (C1/C2, PID, open loop), their sensors and
//! references. Pure Rust; SI at the boundary, scaled units inside C1.
//!
//! Data flow per control tick: true signals -> [`sensors`] -> [`Measurement`]
//! -> a [`JointController`] -> [`Command`] (one spool command per port), with
//! the [`Reference`] from [`trajectory`] in piston coordinates.

pub mod auto;
pub mod c1;
pub mod dsc;
pub mod error;
pub mod fuzzy;
pub mod ims_mode;
pub mod interface;
pub mod kfilter;
pub mod open_loop;
pub mod pid;
pub mod ppc;
pub mod return_pressure;
pub mod sensors;
pub mod trajectory;
pub mod valve_layer;

pub use auto::AutoOr;
pub use c1::{
    C1Controller, C1Params, ErrorSource, FlowVelocity, ObserverKind, Step1, Transform, Variant,
};
pub use error::{ConfigError, ControlError};
pub use ims_mode::{Chamber, ImsModeParams, ModeManager, SwitchForce};
pub use interface::{
    sanitize_command, Command, JointController, Measurement, PlantNominal, Reference, Telemetry,
    P_ATM,
};
pub use open_loop::{OpenLoopController, OpenLoopParams, Segment};
pub use pid::{PidController, PidParams};
pub use ppc::Funnel;
pub use return_pressure::{ReturnPressureController, ReturnPressureParams};
pub use sensors::{JointSensors, NoiseShape, SensorBank, SensorParams, TrueSignals};
pub use trajectory::{
    ElbowBranch, JointProfile, JointState, JointTrajectory, PlanarArm, TipPath, TipPose,
    TipSegment, VelocityProfile, Waypoint,
};
pub use valve_layer::ValveLayerParams;
