//! Hydraulics of the independent-metering excavator front, in pure Rust.
//!
//! A [`Circuit`] holds a supply (the SYDFEE pump in closed loop under a
//! flow-matching supervisory layer, or an ideal pressure source with a main
//! relief), a tank and per actuator a cylinder (LuGre seal friction, port
//! relief and make-up valves) with one 3-way proportional valve per chamber
//! port (overlap, electronics compensation, hysteresis, 2nd-order spool). Each physics step the simulator
//! hands it the piston positions and velocities; [`Circuit::advance`]
//! integrates the stiff chamber pressures with a linearly implicit step and
//! returns the pin forces, while an [`EnergyLedger`] books every flow of
//! energy with the same discrete flows. Gauge pressures, SI units, chamber
//! A = cap side, `u > 0` meter-in (docs/architecture.md).

mod circuit;
mod cylinder;
mod energy;
mod error;
mod fluid;
mod supply;
pub mod testrig;
mod types;
mod valve;

pub use circuit::{
    ActuatorParams, ActuatorState, Circuit, CircuitParams, ForceOutput, SupplyState,
};
pub use cylinder::{CylinderParams, FrictionParams, FrictionState, PortValveParams};
pub use energy::{ActuatorEnergy, EnergyLedger};
pub use error::ParamError;
pub use fluid::{Fluid, FluidParams, FluidState, P_ATM, P_FLOOR, P_VAPOUR};
pub use supply::{ConstantPressureParams, PumpParams, SupplyParams, SwivelLoop};
pub use valve::{
    edge_openings, orifice_flow, orifice_flow_linearised, play, EdgeLinearisation, SpoolDynamics,
    SpoolState, ValveParams,
};
