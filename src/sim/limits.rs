//! Finite and physically bounded: every number a run reports.
//!
//! `bounds.rs` holds the hydraulic state (chamber and supply pressures)
//! inside physical bounds after every hydraulic step. What a run reports
//! is more than that: flows, forces and the energy ledger go into the logs
//! at every sample, and the metrics sum them up. A plant that a range
//! check let through could still give a finite pressure and an infinite
//! leakage energy (NaN after `inf - inf`). So:
//! - [`check_sample`], every physics step: each sample's flows, forces and
//!   (at the log rate) energies are finite and within the bounds below;
//! - [`check_metrics`], at the end of a run: every number of the metrics
//!   ([`crate::numbers`], so a metric added later is covered) is finite,
//!   and bounded by the unit its name ends with.
//!
//! Either failing stops the run as numerically failed (exit 1), naming the
//! quantity and the time; the metrics carry `"failure"`.
//!
//! The bounds are fixed ceilings no machine reaches, like
//! [`bounds::PRESSURE_LIMIT_PA`](super::bounds::PRESSURE_LIMIT_PA), each
//! about ten times beyond the largest machines built (mining shovels:
//! ~0.5 m bores, ~0.1 m^3/s per pump, ~3 MW): a run beyond them has left
//! physics, whatever its inputs were.

use super::bounds::PRESSURE_LIMIT_PA;
use super::metrics::Metrics;
use super::sample::Sample;
use crate::numbers::shown;

/// Largest flow through any valve edge, the pump or a relief [m^3/s]:
/// 60,000 L/min, ten times the flow of the largest mining shovels.
pub const FLOW_LIMIT_M3_S: f64 = 1.0;

/// Largest force of a cylinder [N]: 100 MPa on a 1 m bore is 7.9e7 N.
pub const FORCE_LIMIT_N: f64 = 1.0e8;

/// Largest hydraulic power [W]: a gigawatt, 300 times a mining shovel's.
/// An energy account after time t is at most this times (t + 1 s), the
/// second covering the oil's compression energy at the start.
pub const POWER_LIMIT_W: f64 = 1.0e9;

/// Largest piston speed [m/s]: cylinders run below 1 m/s.
pub const SPEED_LIMIT_M_S: f64 = 100.0;

fn outside(what: &str, v: f64, unit: &str, bound: f64) -> Option<String> {
    if within(v, bound) {
        None
    } else {
        Some(format!(
            "{what} {} {unit} is outside physical bounds (finite, |x| <= {} {unit})",
            shown(v),
            shown(bound)
        ))
    }
}

#[inline(always)]
fn within(v: f64, bound: f64) -> bool {
    v.is_finite() && v.abs() <= bound
}

/// Whether every check of [`check_sample`] passes: the same conditions
/// without the messages, for the step loop (the messages are built only
/// when one fails).
fn sample_within(s: &Sample) -> bool {
    let joints = s.joints.iter().all(|js| {
        within(js.flow_a_m3_s, FLOW_LIMIT_M3_S)
            && within(js.flow_b_m3_s, FLOW_LIMIT_M3_S)
            && within(js.pressure_force_n, FORCE_LIMIT_N)
            && within(js.friction_n, FORCE_LIMIT_N)
            && within(js.force_n, FORCE_LIMIT_N)
            && within(js.v_m_s, SPEED_LIMIT_M_S)
            && js.effort_n_m.is_finite()
    });
    let sup = &s.supply;
    let supply = within(sup.pump_flow_m3_s, FLOW_LIMIT_M3_S)
        && within(sup.relief_flow_m3_s, FLOW_LIMIT_M3_S);
    let energy = s.energy.as_ref().is_none_or(|e| {
        let bound = POWER_LIMIT_W * (s.t_s.max(0.0) + 1.0);
        within(e.pump_j, bound)
            && within(e.useful_work_j, bound)
            && within(e.throttle_loss_j, bound)
            && within(e.relief_loss_j, bound)
            && within(e.leakage_loss_j, bound)
            && within(e.stored_change_j, bound)
            && e.balance_error.is_finite()
    });
    joints && supply && energy
}

/// Check one sample (module doc); `cylinder(j)` names joint `j`'s cylinder
/// (called only for the message).
pub fn check_sample(s: &Sample, cylinder: impl Fn(usize) -> String) -> Result<(), String> {
    if sample_within(s) {
        return Ok(());
    }
    for (j, js) in s.joints.iter().enumerate() {
        let checks = [
            ("chamber A flow", js.flow_a_m3_s, "m^3/s", FLOW_LIMIT_M3_S),
            ("chamber B flow", js.flow_b_m3_s, "m^3/s", FLOW_LIMIT_M3_S),
            ("pressure force", js.pressure_force_n, "N", FORCE_LIMIT_N),
            ("friction force", js.friction_n, "N", FORCE_LIMIT_N),
            ("pin force", js.force_n, "N", FORCE_LIMIT_N),
            ("piston speed", js.v_m_s, "m/s", SPEED_LIMIT_M_S),
        ];
        for (what, v, unit, bound) in checks {
            if let Some(m) = outside(what, v, unit, bound) {
                return Err(format!("{} {m}", cylinder(j)));
            }
        }
        if !js.effort_n_m.is_finite() {
            return Err(format!(
                "{} joint torque {} N m is outside physical bounds (not finite)",
                cylinder(j),
                js.effort_n_m
            ));
        }
    }
    let sup = &s.supply;
    for (what, v) in [
        ("pump flow", sup.pump_flow_m3_s),
        ("relief flow", sup.relief_flow_m3_s),
    ] {
        if let Some(m) = outside(what, v, "m^3/s", FLOW_LIMIT_M3_S) {
            return Err(format!("supply {m}"));
        }
    }
    if let Some(e) = &s.energy {
        let bound = POWER_LIMIT_W * (s.t_s.max(0.0) + 1.0);
        for (what, v) in [
            ("pump energy", e.pump_j),
            ("useful work", e.useful_work_j),
            ("throttle loss", e.throttle_loss_j),
            ("relief loss", e.relief_loss_j),
            ("leakage loss", e.leakage_loss_j),
            ("stored energy change", e.stored_change_j),
        ] {
            if let Some(m) = outside(what, v, "J", bound) {
                return Err(format!("hydraulic energy ledger: {m}"));
            }
        }
        if !e.balance_error.is_finite() {
            return Err(format!(
                "hydraulic energy ledger: balance error {} is outside physical bounds (not finite)",
                e.balance_error
            ));
        }
    }
    Ok(())
}

/// The bound of a metric by the unit its name ends with, `None` for a
/// number that only has to be finite (a ratio, a count, the wall time).
fn metric_bound(name: &str, duration_s: f64) -> Option<(f64, &'static str)> {
    let energy = POWER_LIMIT_W * (duration_s.max(0.0) + 1.0);
    if name.ends_with("_mpa") {
        Some((PRESSURE_LIMIT_PA / 1e6 + 0.2, "MPa"))
    } else if name.ends_with("_j") || name.ends_with("_kj") {
        Some((
            if name.ends_with("_kj") {
                energy / 1e3
            } else {
                energy
            },
            "J",
        ))
    } else if name == "duration_s"
        || name.ends_with("saturated_time_s")
        || name == "supply_saturated_s"
    {
        Some((duration_s.max(0.0) + 1.0, "s"))
    } else {
        None
    }
}

/// Check every number of a run's metrics (module doc).
pub fn check_metrics(m: &Metrics) -> Result<(), String> {
    for f in crate::numbers::numbers(m) {
        let name = f.path.last().map(String::as_str).unwrap_or("");
        let key = f.key();
        if !f.value.is_finite() {
            return Err(format!("the reported {key} is {} (not finite)", f.value));
        }
        // The identity says what was asked for (an interrupted run's
        // duration is longer than the time it reached): finite only.
        let asked = f.path.first().is_some_and(|p| p == "identity");
        if let Some((bound, unit)) = metric_bound(name, m.duration_s).filter(|_| !asked) {
            if f.value.abs() > bound {
                return Err(format!(
                    "the reported {key} = {} is outside physical bounds (|x| <= {} {unit})",
                    shown(f.value),
                    shown(bound)
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::sample::{EnergySample, JointSample};

    #[test]
    fn a_sample_with_a_nan_energy_or_a_huge_flow_names_it() {
        let mut s = Sample {
            t_s: 0.5,
            joints: vec![JointSample::default(); 2],
            ..Sample::default()
        };
        assert!(check_sample(&s, |j| format!("cyl{j}")).is_ok());
        s.joints[1].flow_b_m3_s = 3.0;
        let e = check_sample(&s, |j| format!("cyl{j}")).unwrap_err();
        assert!(e.contains("cyl1 chamber B flow 3 m^3/s"), "{e}");
        s.joints[1].flow_b_m3_s = 0.0;
        s.energy = Some(EnergySample {
            throttle_loss_j: 2.4e149,
            ..EnergySample::default()
        });
        let e = check_sample(&s, |j| format!("cyl{j}")).unwrap_err();
        assert!(e.contains("throttle loss 2.4e149 J"), "{e}");
        s.energy = Some(EnergySample {
            pump_j: f64::NAN,
            ..EnergySample::default()
        });
        assert!(check_sample(&s, |j| format!("cyl{j}"))
            .unwrap_err()
            .contains("pump energy NaN"));
    }
}
