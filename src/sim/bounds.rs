//! Physical bounds on the hydraulic state after each hydraulic step: a
//! value outside them stops the run as numerically failed, naming the
//! quantity.

use crate::hydraulics::{ActuatorState, CylinderParams, SupplyState, P_ATM};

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

/// Largest overrun of an end stop the twin accepts as physical [m]: the
/// MJCF's stops yield well under a millimetre at the port reliefs'
/// pressure (mjcf/README.md, "End stops"); 10 mm past one is a failed run.
pub const OVERRUN_LIMIT_M: f64 = 0.01;

/// Check a cylinder's piston: at most [`OVERRUN_LIMIT_M`] and at most half
/// its chamber's dead length (dead volume over area, where the volume would
/// reach its floor) outside the stroke.
pub fn check_piston(
    name: impl FnOnce() -> String,
    x_m: f64,
    c: &CylinderParams,
) -> Result<(), String> {
    let dead_a = c.dead_volume_a_m3 / c.area_a_m2();
    let dead_b = c.dead_volume_b_m3 / c.area_b_m2();
    let limit = OVERRUN_LIMIT_M.min(0.5 * if x_m < 0.0 { dead_a } else { dead_b });
    let over = c.overrun_m(x_m);
    if !x_m.is_finite() || over > limit {
        return Err(format!(
            "{} piston at {:.4} m is {:.2} mm outside its stroke [0, {:.4}] m (at most {:.2} mm is physical)",
            name(),
            x_m,
            over * 1e3,
            c.stroke_m,
            limit * 1e3
        ));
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
        let c = CylinderParams::default();
        assert!(check_piston(|| "bucket_cyl".into(), -0.5e-3, &c).is_ok());
        assert!(check_piston(|| "bucket_cyl".into(), c.stroke_m + 0.5e-3, &c).is_ok());
        let e = check_piston(|| "bucket_cyl".into(), c.stroke_m + 0.02, &c).unwrap_err();
        assert!(
            e.contains("bucket_cyl piston") && e.contains("20.00 mm"),
            "{e}"
        );
        assert!(check_piston(|| "bucket_cyl".into(), f64::NAN, &c).is_err());
    }
}
