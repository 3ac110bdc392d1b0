//! Double-acting cylinder: areas, chamber volumes, seal friction.
//!
//! Chamber A is the cap side, B the rod side; `x` is the piston position
//! in [0, stroke], `v > 0` extends (docs/architecture.md).
//!
//! `A_A = pi D^2/4`, `A_B = A_A - pi d^2/4`                       \[m^2\]
//! `V_A = V_A0 + A_A x`, `V_B = V_B0 + A_B (stroke - x)`           \[m^3\]
//! `F = A_A p_A - A_B p_B - F_friction(v)`                        \[N\]

use serde::{Deserialize, Serialize};

use super::error::{non_negative, positive, ParamError};

/// Seal friction (`[hydraulics.actuators.cylinder.friction]`):
///
/// `F_fr = b v + tanh(v / v_t) (F_c + (F_brk - F_c) exp(-(v/v_s)^2))`,
/// `F_c = F_pre + c_p (max(p_A,0) + max(p_B,0))`, `F_brk = r_brk F_c`  \[N\]
///
/// Simscape's cylinder-friction structure (Coulomb = preload + pressure
/// term, Stribeck peak = breakaway) with `sign(v)` replaced by a tanh so
/// the force is smooth and does not chatter. Near `v = 0` it acts as a
/// damper of `r_brk F_c / v_t` [N s/m]; an explicit mechanical step `h`
/// with reflected mass `m` needs `h r_brk F_c / (v_t m) < 2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionParams {
    /// Viscous coefficient `b` [N s/m]. Default 3000 (Simscape's excavator
    /// uses 5e3 for its much larger cylinders; assumed scaled down).
    pub viscous_n_s_per_m: f64,
    /// Coulomb preload `F_pre` from seal squeeze \[N\]. Default 300 (assumed).
    pub coulomb_n: f64,
    /// Pressure-proportional Coulomb coefficient `c_p` \[N/Pa\]. Default 4e-5:
    /// Simscape's excavator uses 1e-4 for 220-250 mm bores; seal contact
    /// force scales with the circumference, so a 100 mm bore gets ~0.4x.
    pub coulomb_per_pa: f64,
    /// Breakaway (Stribeck peak) over Coulomb `r_brk` \[-\], >= 1. Default 1.3
    /// (Simscape's excavator: 1.2; notes: 1.2-1.5).
    pub breakaway_ratio: f64,
    /// Stribeck velocity `v_s` \[m/s\]. Default 0.01 (Simscape's excavator).
    pub stribeck_velocity_m_s: f64,
    /// tanh regularisation velocity `v_t` \[m/s\]. Default 5e-3: at 1e-3 the smoothed Coulomb term is a damper of ~1e6 N s/m, which the explicit coupling to MuJoCo (1 ms) cannot carry on the bucket (reflected mass ~600 kg); see docs/hydraulics.md.
    pub smoothing_velocity_m_s: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            viscous_n_s_per_m: 3000.0,
            coulomb_n: 300.0,
            coulomb_per_pa: 4.0e-5,
            breakaway_ratio: 1.3,
            stribeck_velocity_m_s: 0.01,
            smoothing_velocity_m_s: 5.0e-3,
        }
    }
}

impl FrictionParams {
    /// Checks every value; keys are `friction.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(|e| e.prefixed("friction"))
    }

    fn check(&self) -> Result<(), ParamError> {
        non_negative("viscous_n_s_per_m", self.viscous_n_s_per_m)?;
        non_negative("coulomb_n", self.coulomb_n)?;
        non_negative("coulomb_per_pa", self.coulomb_per_pa)?;
        super::error::check(
            "breakaway_ratio",
            self.breakaway_ratio,
            self.breakaway_ratio >= 1.0 && self.breakaway_ratio.is_finite(),
            ">= 1, finite",
        )?;
        positive("stribeck_velocity_m_s", self.stribeck_velocity_m_s)?;
        positive("smoothing_velocity_m_s", self.smoothing_velocity_m_s)
    }

    /// The velocity-only factors of the friction law at `v`:
    /// (viscous force \[N\], Coulomb multiplier \[-\]) so that
    /// `F_fr = viscous + multiplier * F_c(p)`.
    #[inline]
    pub fn velocity_factors(&self, v: f64) -> (f64, f64) {
        let sign = (v / self.smoothing_velocity_m_s).tanh();
        let r = v / self.stribeck_velocity_m_s;
        let stribeck = 1.0 + (self.breakaway_ratio - 1.0) * (-r * r).exp();
        (self.viscous_n_s_per_m * v, sign * stribeck)
    }

    /// Coulomb level `F_c` at chamber pressures `p_a`, `p_b` \[Pa\] -> \[N\].
    #[inline]
    pub fn coulomb_level(&self, p_a: f64, p_b: f64) -> f64 {
        self.coulomb_n + self.coulomb_per_pa * (p_a.max(0.0) + p_b.max(0.0))
    }

    /// Friction force `F_fr(v, p_A, p_B)` \[N\], positive opposing extension.
    pub fn force(&self, v: f64, p_a: f64, p_b: f64) -> f64 {
        let (viscous, mult) = self.velocity_factors(v);
        viscous + mult * self.coulomb_level(p_a, p_b)
    }
}

/// Cylinder parameters (`[hydraulics.actuators.cylinder]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CylinderParams {
    /// Bore D \[m\]. Default 0.10 (a 5-8 t class front; assumed).
    pub bore_m: f64,
    /// Rod diameter d \[m\], < bore. Default 0.06 (assumed).
    pub rod_m: f64,
    /// Stroke \[m\]. Default 0.8 (assumed).
    pub stroke_m: f64,
    /// Dead volume of chamber A incl. hose \[m^3\]. Default 3e-4 (Hopsan's
    /// default cylinder, 0.3 L).
    pub dead_volume_a_m3: f64,
    /// Dead volume of chamber B incl. hose \[m^3\]. Default 3e-4.
    pub dead_volume_b_m3: f64,
    /// Internal (piston seal) leakage A -> B, laminar: `Q = c (p_A - p_B)`
    /// \[m^3/s/Pa\]. Default 1e-14 (6 cm^3/min at 10 MPa: sound seals).
    pub leakage_m3_per_s_pa: f64,
    pub friction: FrictionParams,
}

impl Default for CylinderParams {
    fn default() -> Self {
        Self {
            bore_m: 0.10,
            rod_m: 0.06,
            stroke_m: 0.8,
            dead_volume_a_m3: 3.0e-4,
            dead_volume_b_m3: 3.0e-4,
            leakage_m3_per_s_pa: 1.0e-14,
            friction: FrictionParams::default(),
        }
    }
}

impl CylinderParams {
    /// Checks every value; keys are `cylinder.<field>`
    /// (`cylinder.friction.<field>` for the friction table).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(|e| e.prefixed("cylinder"))
    }

    fn check(&self) -> Result<(), ParamError> {
        positive("bore_m", self.bore_m)?;
        positive("rod_m", self.rod_m)?;
        if self.rod_m >= self.bore_m {
            return Err(ParamError::Inconsistent {
                key: "rod_m".into(),
                value: self.rod_m,
                detail: format!("must be < bore_m = {}", self.bore_m),
            });
        }
        positive("stroke_m", self.stroke_m)?;
        positive("dead_volume_a_m3", self.dead_volume_a_m3)?;
        positive("dead_volume_b_m3", self.dead_volume_b_m3)?;
        non_negative("leakage_m3_per_s_pa", self.leakage_m3_per_s_pa)?;
        self.friction.validate()
    }

    /// Cap-side area `A_A = pi D^2 / 4` \[m^2\].
    pub fn area_a_m2(&self) -> f64 {
        std::f64::consts::FRAC_PI_4 * self.bore_m * self.bore_m
    }

    /// Rod-side (annulus) area `A_B = A_A - pi d^2 / 4` \[m^2\].
    pub fn area_b_m2(&self) -> f64 {
        self.area_a_m2() - std::f64::consts::FRAC_PI_4 * self.rod_m * self.rod_m
    }

    /// Chamber volumes `(V_A, V_B)` \[m^3\] at piston position `x_m`, with `x`
    /// clamped to [0, stroke].
    #[inline]
    pub fn volumes_m3(&self, x_m: f64) -> (f64, f64) {
        let x = x_m.clamp(0.0, self.stroke_m);
        (
            self.dead_volume_a_m3 + self.area_a_m2() * x,
            self.dead_volume_b_m3 + self.area_b_m2() * (self.stroke_m - x),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn areas_and_volumes() {
        let c = CylinderParams::default();
        assert!((c.area_a_m2() - 7.853_981_6e-3).abs() < 1e-9);
        assert!((c.area_b_m2() - (7.853_981_6e-3 - 2.827_433_4e-3)).abs() < 1e-9);
        let (va, vb) = c.volumes_m3(-1.0);
        assert_eq!(va, c.dead_volume_a_m3);
        assert!((vb - c.dead_volume_b_m3 - c.area_b_m2() * c.stroke_m).abs() < 1e-15);
    }

    #[test]
    fn friction_is_odd_smooth_and_has_breakaway_peak() {
        let f = FrictionParams::default();
        assert_eq!(f.force(0.0, 1e6, 1e6), 0.0);
        assert!((f.force(0.05, 0.0, 0.0) + f.force(-0.05, 0.0, 0.0)).abs() < 1e-9);
        // The breakaway peak sits between the smoothing and the Stribeck
        // velocities.
        let peak = (1..=40)
            .map(|k| f.force(k as f64 * 0.5e-3, 0.0, 0.0))
            .fold(0.0, f64::max);
        let slid = f.force(0.05, 0.0, 0.0) - f.viscous_n_s_per_m * 0.05;
        assert!(peak > slid, "no Stribeck peak: {peak} vs {slid}");
        assert!((slid - f.coulomb_n).abs() < 0.01 * f.coulomb_n);
    }

    #[test]
    fn rod_must_be_thinner_than_bore() {
        let c = CylinderParams {
            rod_m: 0.2,
            ..CylinderParams::default()
        };
        let e = c.validate().unwrap_err();
        assert_eq!(e.key(), "cylinder.rod_m");
        assert!(e.to_string().contains("bore_m"));
    }
}
