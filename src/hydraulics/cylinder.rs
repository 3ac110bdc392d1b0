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

/// Seal friction (`[hydraulics.actuators.cylinder.friction]`), a LuGre
/// model with Simscape's pressure-dependent levels:
///
/// `F_c = F_pre + c_p (max(p_A,0) + max(p_B,0))`, `F_s = r_brk F_c`   \[N\]
///
/// `g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2)`                        \[N\]
///
/// `z' = v - sigma_0 |v| z / g(v)`,  `F_fr = sigma_0 z + sigma_1 z' + b v`
///
/// `z` \[m\] is the mean bristle (seal) deflection: below `F_s` the seal
/// deforms elastically (pre-sliding, `z = F/sigma_0`) and the piston
/// sticks; at `F_s` the bristles saturate and the piston breaks away; in
/// steady sliding `F_fr = sign(v) g(v) + b v` (the Stribeck curve). Why this
/// scheme (docs/hydraulics.md, "Friction"): it has true stiction with no
/// switching logic, the state update is exact for the velocity held over a
/// sub-step (unconditionally stable), the bristle spring (`sigma_0`, 2e7
/// N/m) is softer than the oil column, so the 1 ms symplectic coupling
/// carries it, and its damping `sigma_1` goes into MuJoCo's implicit dof
/// damping like the old smoothed slope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionParams {
    /// Viscous coefficient `b` [N s/m]. Default 3000 (Simscape's excavator
    /// uses 5e3 for its much larger cylinders; assumed scaled down).
    pub viscous_n_s_per_m: f64,
    /// Coulomb preload `F_pre` from seal squeeze \[N\]. Default 1500: a
    /// no-load dynamic drag of 0.19 MPa on a 100 mm piston (SAE J1335's
    /// "dynamic drag pressure", rig-datasheets F1; "a few tenths of a MPa",
    /// issue 11; the seal makers' figures are not public, so assumed).
    pub coulomb_n: f64,
    /// Pressure-proportional Coulomb coefficient `c_p` \[N/Pa\]. Default 4e-5:
    /// Simscape's excavator uses 1e-4 for 220-250 mm bores; seal contact
    /// force scales with the circumference, so a 100 mm bore gets ~0.4x.
    pub coulomb_per_pa: f64,
    /// Breakaway (static) over Coulomb `r_brk` \[-\], >= 1. Default 1.5: a
    /// no-load breakaway of 2.25 kN = 0.29 MPa on a 100 mm piston (SAE J1335
    /// "static breakaway pressure"; Simscape's excavator 1.2, notes 1.2-1.5).
    pub breakaway_ratio: f64,
    /// Stribeck velocity `v_s` \[m/s\]. Default 0.01 (Simscape's excavator).
    pub stribeck_velocity_m_s: f64,
    /// Bristle stiffness `sigma_0` [N/m]. Default 2e7: pre-sliding
    /// displacement `F_s / sigma_0` of 0.1 mm at the no-load breakaway
    /// (elastomer seals: 0.05-0.5 mm, assumed); the bucket's reflected mass
    /// (~600 kg) gives a bristle mode of 29 Hz, `w h` = 0.18 at 1 ms.
    pub bristle_stiffness_n_per_m: f64,
    /// Bristle damping `sigma_1` [N s/m]. Default 1e5: damping ratio
    /// 0.35 of the bristle mode on a 2 t reflected mass (assumed).
    pub bristle_damping_n_s_per_m: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            viscous_n_s_per_m: 3000.0,
            coulomb_n: 1500.0,
            coulomb_per_pa: 4.0e-5,
            breakaway_ratio: 1.5,
            stribeck_velocity_m_s: 0.01,
            bristle_stiffness_n_per_m: 2.0e7,
            bristle_damping_n_s_per_m: 1.0e5,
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
        positive("bristle_stiffness_n_per_m", self.bristle_stiffness_n_per_m)?;
        non_negative("bristle_damping_n_s_per_m", self.bristle_damping_n_s_per_m)
    }

    /// Coulomb level `F_c` at chamber pressures `p_a`, `p_b` \[Pa\] -> \[N\].
    #[inline]
    pub fn coulomb_level(&self, p_a: f64, p_b: f64) -> f64 {
        self.coulomb_n + self.coulomb_per_pa * (p_a.max(0.0) + p_b.max(0.0))
    }

    /// Breakaway (static) force `F_s = r_brk F_c` \[N\].
    #[inline]
    pub fn breakaway_force(&self, p_a: f64, p_b: f64) -> f64 {
        self.breakaway_ratio * self.coulomb_level(p_a, p_b)
    }

    /// Stribeck level `g(v)` \[N\] (> 0 unless every level is zero).
    #[inline]
    pub fn stribeck_level(&self, v: f64, p_a: f64, p_b: f64) -> f64 {
        self.coulomb_level(p_a, p_b) * self.stribeck_factor(v)
    }

    /// `g(v) / F_c = 1 + (r_brk - 1) exp(-(v/v_s)^2)` (depends on `v` only:
    /// the circuit evaluates it once per advance, where `v` is constant).
    #[inline]
    pub fn stribeck_factor(&self, v: f64) -> f64 {
        let r = v / self.stribeck_velocity_m_s;
        1.0 + (self.breakaway_ratio - 1.0) * (-r * r).exp()
    }

    /// Steady-sliding friction `sign(v) g(v) + b v` \[N\] (the LuGre model's
    /// steady state at constant `v`), positive opposing extension.
    pub fn force(&self, v: f64, p_a: f64, p_b: f64) -> f64 {
        let sign = if v > 0.0 {
            1.0
        } else if v < 0.0 {
            -1.0
        } else {
            0.0
        };
        self.viscous_n_s_per_m * v + sign * self.stribeck_level(v, p_a, p_b)
    }
}

/// LuGre friction state of one cylinder.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrictionState {
    /// Bristle deflection `z` \[m\].
    pub z_m: f64,
    /// `z'` at the end of the last step \[m/s\].
    pub z_rate_m_s: f64,
    /// Friction force at the end of the last step \[N\].
    pub force_n: f64,
    /// `dF_fr/dv` at the end of the last step (z held) [N s/m], >= b.
    pub slope_n_s_per_m: f64,
}

impl FrictionState {
    /// Advances `z` over `h` \[s\] at constant velocity `v` \[m/s\] with the
    /// Stribeck level `g` \[N\] (exact: `z' = v - a z`, `a = sigma_0 |v|/g`),
    /// then evaluates the force and its velocity slope.
    #[inline]
    pub fn advance(&mut self, p: &FrictionParams, v: f64, h: f64, g: f64) {
        let s0 = p.bristle_stiffness_n_per_m;
        if g <= 0.0 {
            // No seal friction: no bristles.
            self.z_m = 0.0;
            self.z_rate_m_s = 0.0;
            self.force_n = p.viscous_n_s_per_m * v;
            self.slope_n_s_per_m = p.viscous_n_s_per_m;
            return;
        }
        let a = s0 * v.abs() / g;
        if a > 0.0 {
            let z_ss = v / a;
            self.z_m = z_ss + (self.z_m - z_ss) * (-a * h).exp();
        } else {
            self.z_m += v * h;
        }
        self.z_rate_m_s = v - a * self.z_m;
        self.force_n =
            s0 * self.z_m + p.bristle_damping_n_s_per_m * self.z_rate_m_s + p.viscous_n_s_per_m * v;
        let sgn = if v > 0.0 {
            1.0
        } else if v < 0.0 {
            -1.0
        } else {
            0.0
        };
        let dzdv = (1.0 - s0 * self.z_m * sgn / g).max(0.0);
        self.slope_n_s_per_m = p.bristle_damping_n_s_per_m * dzdv + p.viscous_n_s_per_m;
    }

    /// Sets the bristle deflection that holds `force_n` at rest (clamped to
    /// the breakaway level `g`).
    pub fn hold(&mut self, p: &FrictionParams, force_n: f64, g: f64) {
        let f = force_n.clamp(-g, g);
        self.z_m = f / p.bristle_stiffness_n_per_m;
        self.z_rate_m_s = 0.0;
        self.force_n = f;
        self.slope_n_s_per_m = p.bristle_damping_n_s_per_m + p.viscous_n_s_per_m;
    }
}

/// Port relief (overload) and anti-cavitation make-up valves on each
/// chamber port (`[hydraulics.actuators.cylinder.port_valves]`).
///
/// Relief: `Q = K_r max(p - p_crack, 0)` to tank, `K_r = Q_N / override`.
/// Make-up (check from the tank line): `Q = orifice(K_m, p_T - p - p_open)`
/// for `p < p_T - p_open`, `K_m = Q_N,m / sqrt(dp_N,m)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PortValveParams {
    /// Port relief cracking pressure \[Pa\]. Default 32e6: above the 30 MPa
    /// pump relief by the ratio of line to main relief of the CAT 305E
    /// (27.25 vs 24.5-26 MPa, rig-datasheets R1, R2), below the 35 MPa pump
    /// maximum.
    pub relief_cracking_pa: f64,
    /// Pressure rise over cracking at the relief's rated flow \[Pa\]. Default
    /// 2e6 (assumed, direct-operated relief).
    pub relief_override_pa: f64,
    /// Relief rated flow \[L/min\]. Default 75 (the port valve's rating).
    pub relief_rated_flow_lpm: f64,
    /// Make-up check opening pressure \[Pa\]. Default 0.035e6 (a 5 psi check
    /// spring, rig-datasheets R8).
    pub makeup_opening_pa: f64,
    /// Make-up rated flow \[L/min\] at `makeup_rated_drop_pa`. Default 100.
    pub makeup_rated_flow_lpm: f64,
    /// Make-up rated pressure drop beyond opening \[Pa\]. Default 0.1e6
    /// (assumed: a free-flowing check sized for the cylinder's full flow).
    pub makeup_rated_drop_pa: f64,
}

impl Default for PortValveParams {
    fn default() -> Self {
        Self {
            relief_cracking_pa: 32.0e6,
            relief_override_pa: 2.0e6,
            relief_rated_flow_lpm: 75.0,
            makeup_opening_pa: 0.035e6,
            makeup_rated_flow_lpm: 100.0,
            makeup_rated_drop_pa: 0.1e6,
        }
    }
}

impl PortValveParams {
    fn check(&self) -> Result<(), ParamError> {
        positive("relief_cracking_pa", self.relief_cracking_pa)?;
        positive("relief_override_pa", self.relief_override_pa)?;
        non_negative("relief_rated_flow_lpm", self.relief_rated_flow_lpm)?;
        non_negative("makeup_opening_pa", self.makeup_opening_pa)?;
        non_negative("makeup_rated_flow_lpm", self.makeup_rated_flow_lpm)?;
        positive("makeup_rated_drop_pa", self.makeup_rated_drop_pa)
    }

    /// Relief gain `K_r` \[m^3/s/Pa\].
    pub fn relief_gain(&self) -> f64 {
        self.relief_rated_flow_lpm / 60_000.0 / self.relief_override_pa
    }

    /// Make-up orifice gain `K_m` \[m^3/s/Pa^0.5\].
    pub fn makeup_gain(&self) -> f64 {
        self.makeup_rated_flow_lpm / 60_000.0 / self.makeup_rated_drop_pa.sqrt()
    }
}

/// Smallest chamber volume as a fraction of its dead volume (see
/// [`CylinderParams::volumes_m3`]).
pub const MIN_VOLUME_FRACTION: f64 = 0.1;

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
    /// Port relief and make-up valves on both chamber ports.
    pub port_valves: PortValveParams,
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
            port_valves: PortValveParams::default(),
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
        self.port_valves
            .check()
            .map_err(|e| e.prefixed("port_valves"))?;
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

    /// Chamber volumes `(V_A, V_B)` \[m^3\] at piston position `x_m`. Past
    /// an end stop the volume follows the piston (the stop, the tube and the
    /// rod yield elastically, and the oil in the chamber with them), so the
    /// work `p dV` is what the pin does; each volume is floored at
    /// [`MIN_VOLUME_FRACTION`] of its dead volume so that a run far outside
    /// the stroke (a failed one: the twin stops it, `sim/bounds.rs`) never
    /// sees a vanishing chamber.
    #[inline]
    pub fn volumes_m3(&self, x_m: f64) -> (f64, f64) {
        (
            (self.dead_volume_a_m3 + self.area_a_m2() * x_m)
                .max(MIN_VOLUME_FRACTION * self.dead_volume_a_m3),
            (self.dead_volume_b_m3 + self.area_b_m2() * (self.stroke_m - x_m))
                .max(MIN_VOLUME_FRACTION * self.dead_volume_b_m3),
        )
    }

    /// How far the piston at `x_m` is outside its stroke [m] (0 inside).
    #[inline]
    pub fn overrun_m(&self, x_m: f64) -> f64 {
        (-x_m).max(x_m - self.stroke_m).max(0.0)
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
        let (va, vb) = c.volumes_m3(0.0);
        assert_eq!(va, c.dead_volume_a_m3);
        assert!((vb - c.dead_volume_b_m3 - c.area_b_m2() * c.stroke_m).abs() < 1e-15);
        // Past a stop the volume follows the piston: 1 mm beyond retracted.
        let (va, _) = c.volumes_m3(-1e-3);
        assert!((va - (c.dead_volume_a_m3 - c.area_a_m2() * 1e-3)).abs() < 1e-15);
        assert_eq!(c.overrun_m(-1e-3), 1e-3);
        assert!((c.overrun_m(c.stroke_m + 2e-3) - 2e-3).abs() < 1e-15);
        assert_eq!(c.overrun_m(0.5 * c.stroke_m), 0.0);
        // Far outside, a floor instead of a vanishing chamber.
        let (va, _) = c.volumes_m3(-1.0);
        assert_eq!(va, MIN_VOLUME_FRACTION * c.dead_volume_a_m3);
    }

    #[test]
    fn steady_friction_is_odd_with_a_stribeck_peak() {
        let f = FrictionParams::default();
        assert_eq!(f.force(0.0, 1e6, 1e6), 0.0);
        assert!((f.force(0.05, 0.0, 0.0) + f.force(-0.05, 0.0, 0.0)).abs() < 1e-9);
        let just = f.force(1e-6, 0.0, 0.0);
        assert!((just - f.breakaway_force(0.0, 0.0)).abs() < 1.0);
        let slid = f.force(0.05, 0.0, 0.0) - f.viscous_n_s_per_m * 0.05;
        assert!((slid - f.coulomb_n).abs() < 0.01 * f.coulomb_n);
    }

    /// In steady sliding the LuGre state reaches `F = sign(v) g(v) + b v`.
    #[test]
    fn lugre_converges_to_the_stribeck_curve() {
        let f = FrictionParams::default();
        for v in [-0.1, -0.003, 0.002, 0.05] {
            let mut s = FrictionState::default();
            let g = f.stribeck_level(v, 5e6, 1e6);
            for _ in 0..2000 {
                s.advance(&f, v, 5e-4, g);
            }
            let expect = f.force(v, 5e6, 1e6);
            assert!((s.force_n - expect).abs() < 1e-6 * expect.abs(), "{v}");
        }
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
