//! The metrics JSON: the contract other tools read (see the scenarios
//! issue and `docs/metrics.md`), and the accumulators behind it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Running statistics of a tracking error signal e(t), sampled every
/// physics step of length `dt`.
#[derive(Debug, Clone, Default)]
pub struct ErrorStats {
    n: u64,
    sum: f64,
    sum_abs: f64,
    sum_sq: f64,
    itae: f64,
    max_abs: f64,
}

impl ErrorStats {
    /// Add sample `e` at time `t` [s] over an interval `dt` [s].
    pub fn add(&mut self, t: f64, e: f64, dt: f64) {
        self.n += 1;
        self.sum += e;
        self.sum_abs += e.abs();
        self.sum_sq += e * e;
        self.itae += t * e.abs() * dt;
        self.max_abs = self.max_abs.max(e.abs());
    }
    /// Mean absolute error.
    pub fn mae(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum_abs / self.n as f64
        }
    }
    /// Standard deviation of the error (population).
    pub fn std(&self) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let n = self.n as f64;
        let mean = self.sum / n;
        (self.sum_sq / n - mean * mean).max(0.0).sqrt()
    }
    /// Standard deviation of the absolute error |e| (population): the
    /// reading of the paper's "STD" that its own Table 1 allows (a STD about
    /// the mean below the MAE needs a mean error of at least
    /// sqrt(MAE^2 - STD^2), docs/reproduction.md "Which STD").
    pub fn std_abs(&self) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let n = self.n as f64;
        let mae = self.sum_abs / n;
        (self.sum_sq / n - mae * mae).max(0.0).sqrt()
    }
    /// Integral of time times absolute error [unit s].
    pub fn itae(&self) -> f64 {
        self.itae
    }
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }
    pub fn count(&self) -> u64 {
        self.n
    }
}

/// Running mean of a signal over the samples where it counts.
#[derive(Debug, Clone, Default)]
pub struct Mean {
    n: u64,
    sum: f64,
}

impl Mean {
    pub fn add(&mut self, v: f64) {
        self.n += 1;
        self.sum += v;
    }
    pub fn get(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum / self.n as f64
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SimMetrics {
    pub physics_dt: f64,
    pub control_dt: f64,
    pub hydraulic_substep: f64,
}

/// Tracking of one joint, from the true joint angle against the reference.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JointMetrics {
    pub mae_deg: f64,
    pub std_deg: f64,
    pub itae_deg_s: f64,
    pub max_abs_deg: f64,
    pub funnel_violations: u64,
    /// The same figures from the measured (noisy) piston position, as the
    /// controller saw them, converted to joint angle.
    pub measured_mae_deg: f64,
    pub measured_max_abs_deg: f64,
    #[serde(default)] // stats: measured STD and ITAE, saturated time and violations during it
    pub measured_std_deg: f64,
    #[serde(default)] // stats:
    pub measured_itae_deg_s: f64,
    #[serde(default)] // stats:
    pub saturated_time_s: f64,
    #[serde(default)] // stats:
    pub saturated_violations: u64,
    /// Tracking in piston coordinates [mm] (true position).
    pub mae_mm: f64,
    /// Standard deviation of |e| of the true and the measured error [deg]
    /// (the paper's STD as its Table 1 reads, docs/reproduction.md).
    #[serde(default)]
    pub std_abs_deg: f64,
    #[serde(default)]
    pub measured_std_abs_deg: f64,
}

/// One cylinder's pressures and energy.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ActuatorMetrics {
    /// Mean gauge pressure of the chamber being emptied while the cylinder
    /// drives its load (|v| > 2 mm/s and pressure force along v): the
    /// paper's "average return pressure" [MPa].
    pub avg_return_pressure_mpa: f64,
    /// Mean gauge pressure of the chamber being emptied whenever the piston
    /// moves, overrunning phases included (there it holds the load) [MPa].
    pub avg_outlet_pressure_mpa: f64,
    /// Highest gauge pressure of either chamber [MPa].
    pub peak_pressure_mpa: f64,
    /// Lowest absolute pressure of either chamber [MPa] (cavitation check).
    pub min_abs_pressure_mpa: f64,
    pub throttle_loss_j: f64,
    /// Throttle loss on the return (meter-out) edges [J].
    pub return_throttle_loss_j: f64,
    /// Hydraulic work on the piston, (A_A p_A - A_B p_B) v [J].
    pub useful_work_j: f64,
    pub friction_loss_j: f64,
    pub leakage_loss_j: f64,
}

/// The hydraulic energy ledger [J].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EnergyMetrics {
    pub pump_j: f64,
    pub useful_work_j: f64,
    pub throttle_loss_j: f64,
    pub relief_loss_j: f64,
    pub leakage_loss_j: f64,
    pub stored_change_j: f64,
    /// (pump - work - losses - stored change) / pump.
    pub balance_error: f64,
    /// Time-mean supply pressure over the run [MPa] (the pump's outlet, or
    /// the constant source's pressure): a load-following supply draws less.
    #[serde(default)]
    pub supply_mean_pressure_mpa: f64,
    /// Time the pump's flow was saturated and the demands were shared [s]
    /// (0 for the constant source, which has no flow limit).
    #[serde(default)]
    pub supply_saturated_s: f64,
    /// Hydraulic efficiency: work on the pistons / pump energy [-].
    #[serde(default)]
    pub efficiency: f64,
}

/// The mechanical energy ledger [J]: cylinder work = friction + change of
/// kinetic and potential energy + external work + joint damping +
/// end-stop work.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MechanicalMetrics {
    /// Work of the cylinders' pressure forces on the pins as MuJoCo moved
    /// them, (A_A p_A - A_B p_B) times the step-mean pin velocity [J].
    pub cylinder_work_j: f64,
    pub friction_loss_j: f64,
    pub kinetic_change_j: f64,
    pub potential_change_j: f64,
    /// Work done by the arm on the environment (soil) [J].
    pub external_work_j: f64,
    /// Pin friction (MuJoCo joint damping) [J].
    pub joint_damping_loss_j: f64,
    /// Work absorbed by the cylinder end stops (tendon limits) and contacts.
    pub end_stop_work_j: f64,
    /// Energy brought in by payload mass entering the bucket [J].
    pub payload_energy_j: f64,
    /// The same work as the hydraulic ledger books it (pressures within the
    /// step, the step's starting pin velocity): `energy.useful_work_j` [J].
    pub hydraulic_work_j: f64,
    /// (hydraulic_work - cylinder_work) / max of both: the energy error of
    /// the explicit hydraulic-mechanical coupling; first order in the step.
    pub coupling_error: f64,
    /// Residual as a fraction of the cylinder work (absolute value scale).
    pub balance_error: f64,
}

/// One dig-carry-dump cycle (from the first cut with an empty bucket to
/// the next such cut, or the end of the run).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CycleMetrics {
    /// When the cycle began [s] and how long it took [s].
    pub start_s: f64,
    pub time_s: f64,
    /// Soil the bucket removed from the terrain, as bank volume [m^3]
    /// (mass / bank density) and mass [kg].
    pub dug_volume_m3: f64,
    pub dug_mass_kg: f64,
    /// Most soil in the bucket in the cycle [kg].
    pub payload_kg: f64,
    /// Payload (loose volume) over the rated heaped capacity [-].
    pub fill_factor: f64,
    /// The most soil the full bucket pushed ahead of it instead of taking
    /// (the heap in front of the edge) [kg].
    pub spill_kg: f64,
    /// Soil poured out of the bucket [kg].
    pub dumped_kg: f64,
    /// Pump energy over the cycle [J] and per tonne of payload [kJ/t].
    pub pump_energy_j: f64,
    pub energy_per_tonne_kj_t: f64,
}

/// Sums over the cycles.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorkTotals {
    pub cycles: usize,
    pub dug_volume_m3: f64,
    pub dug_mass_kg: f64,
    /// Sum of the cycles' payloads [kg].
    pub payload_kg: f64,
    pub mean_fill_factor: f64,
    pub spill_kg: f64,
    pub dumped_kg: f64,
    pub mean_cycle_time_s: f64,
    /// Pump energy over the whole run [J], per tonne of payload [kJ/t].
    pub pump_energy_j: f64,
    pub energy_per_tonne_kj_t: f64,
}

/// The soil's mass ledger at the end and its closure.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MassMetrics {
    #[serde(flatten)]
    pub ledger: crate::terrain::MassLedger,
    /// (terrain + bucket + heap + air - initial) / moved [-].
    pub balance_error: f64,
}

/// The work done on the soil (runs with `soil.enabled`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorkMetrics {
    pub soil_class: String,
    pub bank_density_kg_m3: f64,
    pub loose_density_kg_m3: f64,
    /// The bucket's struck and heaped capacity (ISO 7451 / SAE J296) from
    /// its geometry in the MJCF [m^3].
    pub struck_capacity_m3: f64,
    pub heaped_capacity_m3: f64,
    pub cycles: Vec<CycleMetrics>,
    pub total: WorkTotals,
    /// The surface against `soil.target` at the end (grading), if given.
    pub target: Option<crate::terrain::Deviation>,
    pub mass: MassMetrics,
    /// Work the soil's resistance took out of the bucket [J].
    pub soil_work_j: f64,
}

/// Everything one run reports.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Metrics {
    pub scenario: String,
    pub controller: String,
    pub seed: u64,
    pub duration_s: f64,
    pub sim: SimMetrics,
    pub joints: BTreeMap<String, JointMetrics>,
    pub actuators: BTreeMap<String, ActuatorMetrics>,
    pub energy: EnergyMetrics,
    pub mechanical: MechanicalMetrics,
    pub wall_s: f64,
    pub realtime_factor: f64,
    /// Set when the run was stopped by a signal before `duration`.
    pub interrupted: bool,
    /// Set when the run stopped on a numerical failure (what, where, when).
    pub failure: Option<String>,
    pub imstwin_version: String,
    /// The work done on the soil; absent without soil.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub work: Option<WorkMetrics>,
}

impl Metrics {
    /// The metrics with the wall-clock fields zeroed (for reproducibility
    /// comparisons).
    pub fn without_wall_clock(&self) -> Metrics {
        Metrics {
            wall_s: 0.0,
            realtime_factor: 0.0,
            ..self.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-computed figures for a short synthetic trace.
    #[test]
    fn error_stats_by_hand() {
        let mut s = ErrorStats::default();
        // e = [1, -1, 2, 0] at t = [0, 1, 2, 3], dt = 1
        for (t, e) in [(0.0, 1.0), (1.0, -1.0), (2.0, 2.0), (3.0, 0.0)] {
            s.add(t, e, 1.0);
        }
        assert_eq!(s.mae(), 1.0); // (1+1+2+0)/4
                                  // mean 0.5; mean of squares 6/4 = 1.5; var = 1.5 - 0.25 = 1.25
        assert!((s.std() - 1.25f64.sqrt()).abs() < 1e-15);
        assert_eq!(s.itae(), 0.0 * 1.0 + 1.0 * 1.0 + 2.0 * 2.0 + 3.0 * 0.0);
        assert_eq!(s.max_abs(), 2.0);
    }
}
