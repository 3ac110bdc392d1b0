//! Physical bounds on the hydraulic state after each hydraulic step: a
//! value outside them stops the run as numerically failed, naming the
//! quantity.

use crate::hydraulics::{ActuatorState, SupplyState, P_ATM};

/// Highest gauge pressure the twin accepts as physical [Pa]: far above any
/// relief setting; beyond it the run stops as numerically failed.
pub const PRESSURE_LIMIT_PA: f64 = 100.0e6;

/// Check a cylinder's chamber pressures: finite, at most
/// [`PRESSURE_LIMIT_PA`], and not below vacuum (absolute >= -1 Pa). `name`
/// gives the cylinder's name, called only for the message (not per step).
pub fn check_actuator(name: impl FnOnce() -> String, st: &ActuatorState) -> Result<(), String> {
    for (p, chamber) in [(st.p_a_pa, "A"), (st.p_b_pa, "B")] {
        if !p.is_finite() || p > PRESSURE_LIMIT_PA || p + P_ATM < -1.0 {
            return Err(format!(
                "{} chamber {chamber} pressure {:.4} MPa is outside physical bounds [-0.101, {}] MPa",
                name(),
                p / 1e6,
                PRESSURE_LIMIT_PA / 1e6
            ));
        }
    }
    Ok(())
}

/// Check the supply pressure: finite and at most [`PRESSURE_LIMIT_PA`].
pub fn check_supply(s: &SupplyState) -> Result<(), String> {
    if !s.pressure_pa.is_finite() || s.pressure_pa > PRESSURE_LIMIT_PA {
        return Err(format!(
            "supply pressure {:.4} MPa is outside physical bounds",
            s.pressure_pa / 1e6
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_name_the_chamber() {
        let ok = ActuatorState {
            p_a_pa: 10e6,
            p_b_pa: 0.0,
            ..ActuatorState::default()
        };
        assert!(check_actuator(|| "boom_cyl".into(), &ok).is_ok());
        let bad = ActuatorState {
            p_b_pa: f64::NAN,
            ..ok
        };
        assert!(check_actuator(|| "boom_cyl".into(), &bad)
            .unwrap_err()
            .contains("boom_cyl chamber B"));
        let vacuum = ActuatorState {
            p_a_pa: -P_ATM - 10.0,
            ..ok
        };
        assert!(check_actuator(|| "arm_cyl".into(), &vacuum).is_err());
        let s = SupplyState {
            pressure_pa: 2.0 * PRESSURE_LIMIT_PA,
            ..SupplyState::default()
        };
        assert!(check_supply(&s).is_err());
    }
}
