//! The plain-text summary of one run that `run` and `compare` print.

use crate::sim::Metrics;

/// A plain-text summary of one run.
pub fn summary_table(m: &Metrics) -> String {
    let mut s = format!(
        "{} / {}: {:.2} s simulated in {:.2} s wall ({:.0}x real time)\n",
        m.scenario, m.controller, m.duration_s, m.wall_s, m.realtime_factor
    );
    s += "joint    MAE[deg]  STD[deg]  ITAE[deg s]  max[deg]  funnel viol.  return p[MPa]  rod p[MPa]  peak p[MPa]\n";
    // The joints and their cylinders pair up in the machine's order.
    for ((j, jm), am) in m.joints.iter().zip(m.actuators.values()) {
        s += &format!(
            "{:<8} {:>8.4}  {:>8.4}  {:>11.3}  {:>8.4}  {:>12}  {:>13.3}  {:>10.3}  {:>11.2}\n",
            j,
            jm.mae_deg,
            jm.std_deg,
            jm.itae_deg_s,
            jm.max_abs_deg,
            jm.funnel_violations,
            am.avg_return_pressure_mpa,
            am.avg_rod_pressure_mpa,
            am.peak_pressure_mpa
        );
    }
    let e = &m.energy;
    s += &format!(
        "energy [kJ]: pump {:.2}  work {:.2}  throttle {:.2}  relief {:.2}  leakage {:.3}  stored {:.3}  balance error {:.2e}\n",
        e.pump_j / 1e3,
        e.useful_work_j / 1e3,
        e.throttle_loss_j / 1e3,
        e.relief_loss_j / 1e3,
        e.leakage_loss_j / 1e3,
        e.stored_change_j / 1e3,
        e.balance_error
    );
    s += &format!(
        "supply: mean pressure {:.2} MPa  pump flow saturated {:.2} s  efficiency (cylinder work / pump) {:.1} %\n",
        e.supply_mean_pressure_mpa,
        e.supply_saturated_s,
        100.0 * e.efficiency
    );
    s += &format!(
        "mechanical [kJ]: cylinders {:.2}  friction {:.2}  dKE {:.3}  dPE {:.2}  external {:.2}  balance error {:.2e}\n",
        m.mechanical.cylinder_work_j / 1e3,
        m.mechanical.friction_loss_j / 1e3,
        m.mechanical.kinetic_change_j / 1e3,
        m.mechanical.potential_change_j / 1e3,
        m.mechanical.external_work_j / 1e3,
        m.mechanical.balance_error
    );
    if m.interrupted {
        s += "INTERRUPTED: the figures cover the run up to the signal\n";
    }
    if let Some(f) = &m.failure {
        s += &format!("FAILED: {f}\n");
    }
    s
}
