//! The tracking and pressure statistics of a run, accumulated from the
//! per-step [`Sample`]s (nothing else): the joint and actuator parts of the
//! metrics JSON.

use super::metrics::{ActuatorMetrics, ErrorStats, JointMetrics, Mean};
use super::sample::Sample;
use crate::control::Telemetry;
use crate::hydraulics::{ActuatorEnergy, P_ATM};

/// Running statistics of one joint and its cylinder.
#[derive(Debug, Clone)]
struct JointAcc {
    err_true_deg: ErrorStats,
    err_meas_deg: ErrorStats,
    err_mm: ErrorStats,
    ret_pressure_pa: Mean,
    outlet_pressure_pa: Mean,
    rod_pressure_pa: Mean,
    peak_pa: f64,
    min_abs_pa: f64,
    true_funnel_violations: u64,
}

impl Default for JointAcc {
    fn default() -> Self {
        JointAcc {
            err_true_deg: ErrorStats::default(),
            err_meas_deg: ErrorStats::default(),
            err_mm: ErrorStats::default(),
            ret_pressure_pa: Mean::default(),
            outlet_pressure_pa: Mean::default(),
            rod_pressure_pa: Mean::default(),
            peak_pa: f64::NEG_INFINITY,
            min_abs_pa: f64::INFINITY,
            true_funnel_violations: 0,
        }
    }
}

/// The statistics of every joint.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    joints: Vec<JointAcc>,
    control_dt: f64,
}

impl MetricsAccumulator {
    pub fn new(joints: usize, control_dt: f64) -> Self {
        MetricsAccumulator {
            joints: vec![JointAcc::default(); joints],
            control_dt,
        }
    }

    /// Add one physics step's sample, which stands for an interval `dt` [s].
    /// `control_tick` says whether the controllers ran at this instant (the
    /// measured error counts once per tick, over a control period).
    pub fn add(&mut self, s: &Sample, dt: f64, control_tick: bool) {
        let t = s.t_s;
        for (a, j) in self.joints.iter_mut().zip(&s.joints) {
            a.err_true_deg
                .add(t, (j.q_rad - j.q_ref_rad).to_degrees(), dt);
            a.err_mm.add(t, (j.x_m - j.x_ref.position_m) * 1e3, dt);
            if control_tick {
                a.err_meas_deg.add(
                    t,
                    (j.q_measured_rad - j.q_ref_rad).to_degrees(),
                    self.control_dt,
                );
                // The true error against the prescribed funnel the controller
                // reported at this tick (its edges are 0 without a funnel).
                let (lo, hi) = (j.telemetry.funnel_lower_m, j.telemetry.funnel_upper_m);
                let e = j.x_m - j.x_ref.position_m;
                if hi > lo && (e >= hi || e <= lo) {
                    a.true_funnel_violations += 1;
                }
            }
            a.rod_pressure_pa.add(j.p_b_pa);
            if let Some(p) = j.return_pressure_pa {
                a.ret_pressure_pa.add(p);
            }
            if let Some(p) = j.outlet_pressure_pa {
                a.outlet_pressure_pa.add(p);
            }
            a.peak_pa = a.peak_pa.max(j.p_a_pa.max(j.p_b_pa));
            a.min_abs_pa = a.min_abs_pa.min(j.p_a_pa.min(j.p_b_pa) + P_ATM);
        }
    }

    /// Joint `k`'s tracking metrics, with its controller's funnel count.
    pub fn joint(&self, k: usize, funnel_violations: u64, telemetry: &Telemetry) -> JointMetrics {
        let a = &self.joints[k];
        JointMetrics {
            mae_deg: a.err_true_deg.mae(),
            std_deg: a.err_true_deg.std(),
            itae_deg_s: a.err_true_deg.itae(),
            max_abs_deg: a.err_true_deg.max_abs(),
            funnel_violations,
            measured_mae_deg: a.err_meas_deg.mae(),
            measured_max_abs_deg: a.err_meas_deg.max_abs(),
            measured_std_deg: a.err_meas_deg.std(),
            measured_itae_deg_s: a.err_meas_deg.itae(),
            saturated_time_s: telemetry.saturated_time_s,
            saturated_violations: telemetry.saturated_violations,
            mae_mm: a.err_mm.mae(),
            std_abs_deg: a.err_true_deg.std_abs(),
            measured_std_abs_deg: a.err_meas_deg.std_abs(),
            relaxed_funnel_violations: telemetry.relaxed_funnel_violations,
            relaxed_time_s: telemetry.relaxed_time_s,
            max_funnel_relaxation_mm: telemetry.max_funnel_relaxation_m * 1e3,
            true_funnel_violations: a.true_funnel_violations,
            mean_error_deg: a.err_true_deg.mean(),
            measured_mean_error_deg: a.err_meas_deg.mean(),
        }
    }

    /// Cylinder `k`'s pressure metrics with its hydraulic energy terms.
    pub fn actuator(&self, k: usize, e: &ActuatorEnergy) -> ActuatorMetrics {
        let a = &self.joints[k];
        ActuatorMetrics {
            avg_return_pressure_mpa: a.ret_pressure_pa.get() / 1e6,
            avg_outlet_pressure_mpa: a.outlet_pressure_pa.get() / 1e6,
            avg_rod_pressure_mpa: a.rod_pressure_pa.get() / 1e6,
            peak_pressure_mpa: finite_or_zero(a.peak_pa) / 1e6,
            min_abs_pressure_mpa: finite_or_zero(a.min_abs_pa) / 1e6,
            throttle_loss_j: e.throttle_j(),
            return_throttle_loss_j: e.throttle_a_out_j + e.throttle_b_out_j,
            useful_work_j: e.hydraulic_work_j,
            friction_loss_j: e.friction_j,
            leakage_loss_j: e.leakage_j,
        }
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}
