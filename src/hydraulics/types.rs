//! Parameter and snapshot types of the hydraulic circuit.

use serde::{Deserialize, Serialize};

use super::cylinder::CylinderParams;
use super::error::{check, non_negative, positive, ParamError};
use super::fluid::FluidParams;
use super::supply::SupplyParams;
use super::valve::{EdgeLinearisation, ValveParams};

/// Which pin force [`Circuit::advance`](super::Circuit::advance) writes into its output slice.
///
/// The simulator applies that force over the next mechanical step
/// (semi-implicit Euler, docs/hydraulics.md "Coupling to MuJoCo"). For the
/// hydraulic spring `k = beta A^2/V` the coupling is symplectic only with
/// the end-of-step force (amplification 1); the mean of the sub-steps' end
/// forces lags it by `h (n_sub - 1)/(2 n_sub)` and feeds energy in: the
/// amplitude grows by about `exp(pi w h (n_sub - 1)/(2 n_sub))` per period
/// without damping (measured at 12.6 Hz, h = 1 ms, 2 sub-steps: x2.0 in 12
/// periods, where `End` gives x0.97). With one sub-step the two are the
/// same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForceOutput {
    /// `A_A p_A - A_B p_B - F_fr` at the end of the step (default).
    #[default]
    End,
    /// The time mean over the step's sub-steps (their end states).
    Mean,
}

/// One actuator: a cylinder and the valve type used on both of its ports
/// (`[\[hydraulics.actuators\]]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorParams {
    /// Name for logs (`"boom"`, `"arm"`, `"bucket"`). Default empty.
    pub name: String,
    pub cylinder: CylinderParams,
    pub valve: ValveParams,
}

/// The whole circuit (`\[hydraulics\]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CircuitParams {
    /// Tank (return line) pressure `p_T` [Pa gauge]. Default 0.05e6: the
    /// project's decision (docs/hydraulics.md, "Tank"): a low-restriction
    /// return line below the paper's 0.10-0.15 MPa return set points.
    pub tank_pressure_pa: f64,
    /// Longest pressure sub-step \[s\]. Default 5e-4 (two per 1 ms step).
    pub max_substep_s: f64,
    /// Edge-flow linearisation of the pressure update: `"chord"` (default,
    /// never overshoots) or `"tangent"` (exact Jacobian).
    pub edge_linearisation: EdgeLinearisation,
    /// Force written by `advance`: `"end"` (default, stable coupling) or
    /// `"mean"` (time mean over the step); see [`ForceOutput`].
    pub force_output: ForceOutput,
    pub fluid: FluidParams,
    pub supply: SupplyParams,
    /// The actuators, in the order the slices of [`Circuit::advance`](super::Circuit::advance) use.
    pub actuators: Vec<ActuatorParams>,
}

impl Default for CircuitParams {
    fn default() -> Self {
        Self {
            tank_pressure_pa: 0.05e6,
            max_substep_s: 5.0e-4,
            edge_linearisation: EdgeLinearisation::Chord,
            force_output: ForceOutput::End,
            fluid: FluidParams::default(),
            supply: SupplyParams::default(),
            actuators: Vec::new(),
        }
    }
}

impl CircuitParams {
    /// Checks every value. Keys are paths below `\[hydraulics\]`, e.g.
    /// `actuators[2].cylinder.bore_m`, `supply.volume_m3`, `max_substep_s`.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("tank_pressure_pa", self.tank_pressure_pa)?;
        positive("max_substep_s", self.max_substep_s)?;
        self.fluid.validate()?;
        self.supply.validate()?;
        let lowest_supply = match &self.supply {
            SupplyParams::ConstantPressure(c) => c.pressure_pa,
            SupplyParams::Pump(p) => p.standby_pa.min(p.setpoint_pa.unwrap_or(f64::INFINITY)),
        };
        check(
            "tank_pressure_pa",
            self.tank_pressure_pa,
            self.tank_pressure_pa < lowest_supply,
            "< the supply pressure (stand-by / set point)",
        )?;
        if self.actuators.is_empty() {
            return Err(ParamError::Missing {
                key: "actuators".into(),
                detail: "at least one actuator is required",
            });
        }
        for (i, a) in self.actuators.iter().enumerate() {
            let prefix = format!("actuators[{i}]");
            a.cylinder.validate().map_err(|e| e.prefixed(&prefix))?;
            a.valve.validate().map_err(|e| e.prefixed(&prefix))?;
        }
        Ok(())
    }
}

/// Snapshot of one actuator for logging (end of the last `advance`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ActuatorState {
    /// Piston position used for the volumes \[m\].
    pub position_m: f64,
    /// Chamber A (cap) pressure [Pa gauge].
    pub p_a_pa: f64,
    /// Chamber B (rod) pressure [Pa gauge].
    pub p_b_pa: f64,
    /// Spool positions \[-\], > 0 meter-in.
    pub spool_a: f64,
    pub spool_b: f64,
    /// Net valve flow into chamber A / B (meter-in minus meter-out) \[m^3/s\].
    pub flow_a_m3_s: f64,
    pub flow_b_m3_s: f64,
    /// Internal leakage A -> B \[m^3/s\].
    pub leak_m3_s: f64,
    /// Pin force at the end of the step `A_A p_A - A_B p_B - F_fr` \[N\].
    pub force_n: f64,
    /// Time-mean pin force over the last `advance` \[N\].
    pub mean_force_n: f64,
    /// Friction force at the end of the step \[N\].
    pub friction_n: f64,
    /// Friction slope `dF_fr/dv` at the end of the step [N s/m] (LuGre,
    /// bristle state held): what the simulator integrates implicitly.
    pub friction_slope_n_s_per_m: f64,
    /// Bristle deflection of the LuGre seal model \[m\].
    pub bristle_m: f64,
    /// Port relief flows A, B to tank \[m^3/s\].
    pub port_relief_m3_s: [f64; 2],
    /// Make-up flows from the tank line into A, B \[m^3/s\].
    pub makeup_m3_s: [f64; 2],
}

/// Snapshot of the supply for logging.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SupplyState {
    /// Supply pressure [Pa gauge].
    pub pressure_pa: f64,
    /// Pump flow (constant-pressure supply: net flow drawn) \[m^3/s\].
    pub pump_flow_m3_s: f64,
    /// Relief flow \[m^3/s\].
    pub relief_flow_m3_s: f64,
    /// Pump pressure set point \[Pa\] (constant supply: its pressure).
    pub target_pa: f64,
    /// Pump flow set point of the supervisory layer \[m^3/s\].
    pub flow_setpoint_m3_s: f64,
    /// Sum of the demanded meter-in flows (before sharing) \[m^3/s\].
    pub demand_m3_s: f64,
    /// Flow-sharing factor applied to every meter-in opening \[-\] (1: not
    /// saturated).
    pub share: f64,
    /// Swivel angle \[-\] in [0, 1] (constant supply: 0).
    pub swivel: f64,
}
