//! Energy ledger of the hydraulic circuit.
//!
//! Every term is integrated by [`Circuit::advance`](super::Circuit::advance)
//! with the same flows and pressures the implicit update used: per sub-step,
//! the edge flows are the linearised flows at the end of the sub-step
//! (`Q(p_n) + dQ/dp (p_n+1 - p_n)`, exactly what `(I - hJ) dp = h f`
//! integrates) and powers use the mid-sub-step pressures `(p_n + p_n+1)/2`
//! (every edge loss cancels against its two nodes; each node's booked
//! energy matches its stored change to second order in the step). The stored
//! energy is a state function evaluated at the start and end, so the
//! balance is a genuine check of the discretisation.
//!
//! Definitions (gauge pressures, tank at constant `p_T`, pump inlet at
//! atmosphere):
//! - pump energy `int p_s Q_pump dt` (constant-pressure supply:
//!   `int p_s sum Q_meter-in dt`, the net flow drawn);
//! - throttling per edge: meter-in `(p_s - p_c) Q_in`, meter-out
//!   `(p_c - p_T) Q_out`, closed-edge leakage included;
//! - return line `p_T sum Q_out`: the power the tank back-pressure
//!   (filter, cooler) takes; counted in the total throttle loss;
//! - relief `p_s Q_relief` (drop to tank and the return line together);
//! - port reliefs `(p_c - p_T) Q_pr` (the return line takes `p_T Q_pr`);
//! - anti-cavitation make-up `(p_T - p_c) Q_mu` (throttling from the tank
//!   line into a chamber below it; the return line gives back `p_T Q_mu`,
//!   so the return-line term is `p_T (Q_out + Q_pr - Q_mu)`, net);
//! - constant-pressure source: pump `p_s max(sum Q_in, 0)`, and a net
//!   back-flow into it leaves over its main relief, `p_s max(-sum Q_in, 0)`;
//! - pump internal leakage `p_s c_l p_s` (counted in the total leakage);
//! - internal leakage `(p_A - p_B) Q_leak`;
//! - hydraulic work on the piston `(A_A p_A - A_B p_B) v` = `p_A dV_A + p_B
//!   dV_B` (friction is part of it: the pins get work minus friction);
//! - stored energy `E = sum_nodes V g(p)`, `g(p) = int_0^p p'/beta(p') dp'`
//!   (J/m^3, [`Fluid::energy_density`](super::Fluid::energy_density));
//! - compression transport `int sum_chambers g(p) dV`: the chamber equation
//!   `p' = beta/V (Q - V')` conserves volume flow, not energy, so
//!   `d(V g)/dt = p (Q - V') + g V'`; the last term is the compression
//!   energy carried in and out with the displaced volume. No state function
//!   of (p, V) has `p (Q - V')` as its rate, so the term is booked
//!   explicitly (it is ~ p/(2 beta) of the work, 0.1-1 %);
//! - cavitation `V (g(p_unclamped) - g(P_FLOOR))`: energy removed when a
//!   pressure is clamped to the vapour floor.
//!
//! Balance: `pump = work + throttle + relief + leakage + stored_change -
//! transport + cavitation` (= rhs), and `balance_error = (pump - rhs) / max(|pump|, |work|, 1 J)`: the scale
//! is the larger energy source, since a load driving the pistons
//! (negative work, e.g. lowering) can put in more than the pump.

use serde::Serialize;

/// Energy terms of one actuator over the ledger's window \[J\].
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ActuatorEnergy {
    /// Meter-in edge supply -> A: `int (p_s - p_A) Q_in,A dt`.
    pub throttle_a_in_j: f64,
    /// Meter-out edge A -> tank: `int (p_A - p_T) Q_out,A dt`.
    pub throttle_a_out_j: f64,
    /// Meter-in edge supply -> B.
    pub throttle_b_in_j: f64,
    /// Meter-out edge B -> tank.
    pub throttle_b_out_j: f64,
    /// Return line `int p_T (Q_out + Q_pr - Q_mu) dt`, both ports (net).
    pub return_line_j: f64,
    /// Port relief loss `int (p_c - p_T) Q_pr dt`, both ports.
    pub port_relief_j: f64,
    /// Make-up (anti-cavitation) throttling `int (p_T - p_c) Q_mu dt`.
    pub makeup_j: f64,
    /// Volume relieved by the port reliefs \[m^3\] (A, B).
    pub port_relief_volume_m3: [f64; 2],
    /// Volume made up from the tank line \[m^3\] (A, B).
    pub makeup_volume_m3: [f64; 2],
    /// Internal leakage `int (p_A - p_B) Q_leak dt`.
    pub leakage_j: f64,
    /// Hydraulic work on the piston `int (A_A p_A - A_B p_B) v dt`.
    pub hydraulic_work_j: f64,
    /// Friction dissipation `int F_fr v dt` (part of the hydraulic work).
    pub friction_j: f64,
    /// Change of stored compression energy of chambers A and B.
    pub stored_change_j: f64,
    /// Compression transport `int (g(p_A) dV_A + g(p_B) dV_B)`.
    pub transport_j: f64,
    /// Energy removed by clamping at the vapour floor.
    pub cavitation_j: f64,
}

impl ActuatorEnergy {
    /// Sum of the four edge losses plus the return line \[J\].
    pub fn throttle_j(&self) -> f64 {
        self.throttle_a_in_j
            + self.throttle_a_out_j
            + self.throttle_b_in_j
            + self.throttle_b_out_j
            + self.return_line_j
    }
}

/// The circuit's energy ledger since the last reset \[J\].
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EnergyLedger {
    /// Length of the window \[s\].
    pub duration_s: f64,
    /// Pump (or source) energy.
    pub pump_j: f64,
    /// All relief losses: the supply's (pump relief or the constant source's
    /// main relief) plus the port reliefs.
    pub relief_j: f64,
    /// The supply's share of `relief_j`.
    pub supply_relief_j: f64,
    /// The port reliefs' share of `relief_j`.
    pub port_relief_j: f64,
    /// Make-up throttling, all ports.
    pub makeup_j: f64,
    /// Time the pump's flow was saturated (flow sharing active) \[s\].
    pub saturated_s: f64,
    /// Time-mean supply pressure over the window \[Pa\].
    pub mean_supply_pressure_pa: f64,
    /// All edge throttling plus return line, all actuators.
    pub throttle_j: f64,
    /// The return-line share of `throttle_j`.
    pub return_line_j: f64,
    /// Internal leakage, all actuators plus the pump's.
    pub leakage_j: f64,
    /// The pump's share of `leakage_j`.
    pub pump_leakage_j: f64,
    /// Hydraulic work on all pistons.
    pub useful_work_j: f64,
    /// Friction dissipation (inside `useful_work_j`).
    pub friction_j: f64,
    /// Change of stored compression energy (chambers + supply volume).
    pub stored_change_j: f64,
    /// Compression transport with the displaced volume.
    pub transport_j: f64,
    /// Energy removed by the cavitation clamp.
    pub cavitation_j: f64,
    /// `(pump - (work + throttle + relief + makeup + leakage + stored -
    /// transport + cavitation)) / max(|pump|, |work|, 1 J)`.
    pub balance_error: f64,
    /// Per-actuator terms, in configuration order.
    pub actuators: Vec<ActuatorEnergy>,
}

impl EnergyLedger {
    /// Builds the totals and the balance from the per-actuator terms and
    /// the supply-side terms.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn assemble(
        duration_s: f64,
        pump_j: f64,
        supply_relief_j: f64,
        pump_leakage_j: f64,
        supply_stored_change_j: f64,
        saturated_s: f64,
        pressure_integral_pa_s: f64,
        actuators: Vec<ActuatorEnergy>,
    ) -> Self {
        let sum = |f: fn(&ActuatorEnergy) -> f64| actuators.iter().map(f).sum::<f64>();
        let throttle_j = sum(ActuatorEnergy::throttle_j);
        let return_line_j = sum(|a| a.return_line_j);
        let leakage_j = sum(|a| a.leakage_j) + pump_leakage_j;
        let useful_work_j = sum(|a| a.hydraulic_work_j);
        let friction_j = sum(|a| a.friction_j);
        let stored_change_j = sum(|a| a.stored_change_j) + supply_stored_change_j;
        let transport_j = sum(|a| a.transport_j);
        let cavitation_j = sum(|a| a.cavitation_j);
        let port_relief_j = sum(|a| a.port_relief_j);
        let makeup_j = sum(|a| a.makeup_j);
        let relief_j = supply_relief_j + port_relief_j;
        let rhs = useful_work_j + throttle_j + relief_j + makeup_j + leakage_j + stored_change_j
            - transport_j
            + cavitation_j;
        Self {
            duration_s,
            pump_j,
            relief_j,
            supply_relief_j,
            port_relief_j,
            makeup_j,
            saturated_s,
            mean_supply_pressure_pa: if duration_s > 0.0 {
                pressure_integral_pa_s / duration_s
            } else {
                0.0
            },
            throttle_j,
            return_line_j,
            leakage_j,
            pump_leakage_j,
            useful_work_j,
            friction_j,
            stored_change_j,
            transport_j,
            cavitation_j,
            balance_error: (pump_j - rhs) / pump_j.abs().max(useful_work_j.abs()).max(1.0),
            actuators,
        }
    }

    /// Hydraulic efficiency: work on the pistons over pump energy \[-\]
    /// (0 when the pump gave nothing).
    pub fn efficiency(&self) -> f64 {
        if self.pump_j > 0.0 {
            self.useful_work_j / self.pump_j
        } else {
            0.0
        }
    }
}
