//! Hydraulic fluid: pressure-dependent effective bulk modulus, cavitation
//! floor and the compression-energy density used by the energy ledger.
//!
//! All pressures are gauge \[Pa\] (relative to [`P_ATM`]); the absolute
//! pressure `P = p + P_ATM` appears only where the physics needs it (the
//! entrained air and the vapour floor).

use serde::{Deserialize, Serialize};

use super::error::{check, fraction, positive, ParamError};

/// Atmospheric pressure [Pa abs]; gauge zero.
pub const P_ATM: f64 = 101_325.0;

/// Absolute pressure floor [Pa abs]: mineral oil's vapour/air-release
/// pressure is of the order of a few kPa; below it the chamber is a void.
pub const P_VAPOUR: f64 = 2_000.0;

/// The cavitation floor as a gauge pressure \[Pa\]: `P_VAPOUR - P_ATM`
/// (about -99.3 kPa). No pressure in the circuit goes below it.
pub const P_FLOOR: f64 = P_VAPOUR - P_ATM;

/// Top of the tabulated compression-energy range [Pa abs]; never reached in
/// practice. Above it the ledger uses the liquid modulus in closed form
/// (the air's share of the compliance is < 2e-5 there).
const P_TABLE_TOP: f64 = 1.0e9;

/// Number of nodes of the compression-energy table (log-spaced in P).
const TABLE_NODES: usize = 512;

/// Fluid parameters (`[hydraulics.fluid]`).
///
/// Effective modulus, with `beta_liquid = 1/(1/oil + 1/hose)` and the air
/// volume ratio `x_g = a/(1-a) * (P_ATM/P)^(1/n)` (P absolute):
///
/// `beta_eff(P) = (1 + x_g) / (1/beta_liquid + x_g/(n P))`   \[Pa\]
///
/// This is `-V dP/dV` of a liquid of modulus `beta_liquid` carrying free air
/// that compresses polytropically (Simscape's entrained-air model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FluidParams {
    /// Bulk modulus of the oil itself \[Pa\]. Default 1.5e9 (mineral oil,
    /// Project Chrono's value; hydraulics notes give 700-1500 MPa).
    pub oil_bulk_modulus_pa: f64,
    /// Equivalent modulus of the containment (hoses, tubes, cylinder walls)
    /// in series with the oil \[Pa\]. Default 4.0e9: Chrono's 150 MPa hose
    /// modulus weighted by a hose share of about 4 % of the oil volume
    /// (150 MPa / 0.0375 = 4 GPa), steel walls (31.5 GPa) negligible. With
    /// the oil this gives 1.09e9 Pa at high pressure.
    pub hose_bulk_modulus_pa: f64,
    /// Free-air volume fraction at atmospheric pressure \[-\], `[0, 1)`.
    /// Default 0.005 (Simscape's default).
    pub air_fraction: f64,
    /// Polytropic exponent of the air \[-\], 1 (isothermal) to 1.4
    /// (adiabatic). Default 1.4.
    pub polytropic_index: f64,
}

impl Default for FluidParams {
    fn default() -> Self {
        Self {
            oil_bulk_modulus_pa: 1.5e9,
            hose_bulk_modulus_pa: 4.0e9,
            air_fraction: 0.005,
            polytropic_index: 1.4,
        }
    }
}

impl FluidParams {
    /// Checks every value; keys are `fluid.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(|e| e.prefixed("fluid"))
    }

    fn check(&self) -> Result<(), ParamError> {
        positive("oil_bulk_modulus_pa", self.oil_bulk_modulus_pa)?;
        // An infinitely stiff hose (`inf` in TOML) is allowed.
        check(
            "hose_bulk_modulus_pa",
            self.hose_bulk_modulus_pa,
            self.hose_bulk_modulus_pa > 0.0,
            "> 0 (inf allowed)",
        )?;
        fraction("air_fraction", self.air_fraction)?;
        check(
            "polytropic_index",
            self.polytropic_index,
            (1.0..=2.0).contains(&self.polytropic_index),
            "[1, 2]",
        )
    }

    /// Modulus of the liquid and its containment in series \[Pa\]:
    /// `1/(1/oil + 1/hose)`.
    pub fn liquid_bulk_modulus_pa(&self) -> f64 {
        1.0 / (1.0 / self.oil_bulk_modulus_pa + 1.0 / self.hose_bulk_modulus_pa)
    }
}

/// Fluid properties at one pressure, as the pressure update needs them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidState {
    /// Effective bulk modulus `beta_eff(p)` \[Pa\].
    pub beta_pa: f64,
    /// `d beta_eff / dp` \[-\]; zero at and below the vapour floor.
    pub dbeta_dp: f64,
    /// Compression-energy density `g(p) = integral_0^p p'/beta(p') dp'`
    /// \[J/m^3\] (gauge p', so g(0) = 0 and g >= 0 on both sides of zero).
    pub energy_density_j_m3: f64,
}

/// The fluid model ready for use: constants plus a table of the
/// compression-energy density (built once; lookups do not allocate).
#[derive(Debug, Clone)]
pub struct Fluid {
    inv_beta_liquid: f64,
    beta_liquid: f64,
    /// a/(1-a) \[-\]
    air_ratio: f64,
    n: f64,
    inv_n: f64,
    ln_p_atm: f64,
    // Compression-energy table over u = ln(P abs), cubic Hermite:
    // G(u) = integral from P_VAPOUR of p/beta dp, slope dG/du = p P / beta.
    u0: f64,
    du: f64,
    inv_du: f64,
    table_g: Vec<f64>,
    table_dg: Vec<f64>,
    /// G at atmospheric pressure, so that g(0 gauge) = 0.
    g_atm: f64,
    /// g and slope at the cavitation floor, for linear extension below it.
    g_floor: f64,
    dg_floor: f64,
    /// g at the table top (gauge p_top), closed form above it.
    g_top: f64,
    p_top: f64,
}

impl Fluid {
    /// Builds the fluid model; `params` must be valid.
    pub fn new(params: &FluidParams) -> Self {
        let a = params.air_fraction;
        let n = params.polytropic_index;
        let beta_liquid = params.liquid_bulk_modulus_pa();
        let u0 = P_VAPOUR.ln();
        let u1 = P_TABLE_TOP.ln();
        let du = (u1 - u0) / (TABLE_NODES - 1) as f64;
        let mut fluid = Self {
            inv_beta_liquid: 1.0 / beta_liquid,
            beta_liquid,
            air_ratio: a / (1.0 - a),
            n,
            inv_n: 1.0 / n,
            ln_p_atm: P_ATM.ln(),
            u0,
            du,
            inv_du: 1.0 / du,
            table_g: vec![0.0; TABLE_NODES],
            table_dg: vec![0.0; TABLE_NODES],
            g_atm: 0.0,
            g_floor: 0.0,
            dg_floor: 0.0,
            g_top: 0.0,
            p_top: P_TABLE_TOP - P_ATM,
        };
        fluid.build_table();
        fluid
    }

    /// Integrand of the table in u = ln P: dG/du = (P - P_ATM) P / beta(P).
    fn table_slope(&self, u: f64) -> f64 {
        let p_abs = u.exp();
        let (beta, _) = self.beta_abs(p_abs, u);
        (p_abs - P_ATM) * p_abs / beta
    }

    fn build_table(&mut self) {
        // 4-point Gauss-Legendre on each interval: exact far beyond the
        // Hermite interpolation's own accuracy (~1e-9 relative).
        const X: [f64; 4] = [
            -0.861_136_311_594_052_6,
            -0.339_981_043_584_856_3,
            0.339_981_043_584_856_3,
            0.861_136_311_594_052_6,
        ];
        const W: [f64; 4] = [
            0.347_854_845_137_453_8,
            0.652_145_154_862_546_1,
            0.652_145_154_862_546_1,
            0.347_854_845_137_453_8,
        ];
        let mut g = 0.0;
        for k in 0..TABLE_NODES {
            let u = self.u0 + k as f64 * self.du;
            self.table_g[k] = g;
            self.table_dg[k] = self.table_slope(u);
            if k + 1 < TABLE_NODES {
                let mid = u + 0.5 * self.du;
                let half = 0.5 * self.du;
                let mut inc = 0.0;
                for (x, w) in X.iter().zip(W.iter()) {
                    inc += w * self.table_slope(mid + half * x);
                }
                g += inc * half;
            }
        }
        self.g_atm = 0.0;
        let g_atm = self.table_lookup(self.ln_p_atm);
        self.g_atm = g_atm;
        self.g_floor = self.table_lookup(self.u0);
        self.dg_floor = P_FLOOR / self.beta_abs(P_VAPOUR, self.u0).0;
        self.g_top = self.table_lookup(P_TABLE_TOP.ln());
    }

    /// Cubic Hermite interpolation of G(u) - G(u_atm).
    #[inline]
    fn table_lookup(&self, u: f64) -> f64 {
        let s = ((u - self.u0) * self.inv_du).max(0.0);
        let k = (s as usize).min(TABLE_NODES - 2);
        let t = s - k as f64;
        let t2 = t * t;
        let t3 = t2 * t;
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        h00 * self.table_g[k]
            + h10 * self.du * self.table_dg[k]
            + h01 * self.table_g[k + 1]
            + h11 * self.du * self.table_dg[k + 1]
            - self.g_atm
    }

    /// beta_eff and d beta/dP at absolute pressure `p_abs` (>= P_VAPOUR),
    /// with `u = ln(p_abs)` already computed.
    #[inline]
    fn beta_abs(&self, p_abs: f64, u: f64) -> (f64, f64) {
        if self.air_ratio == 0.0 {
            return (self.beta_liquid, 0.0);
        }
        // x_g = a/(1-a) (P_ATM/P)^(1/n)
        let x = self.air_ratio * ((self.ln_p_atm - u) * self.inv_n).exp();
        let inv_np = self.inv_n / p_abs;
        let num = 1.0 + x;
        let den = self.inv_beta_liquid + x * inv_np;
        let beta = num / den;
        // dx/dP = -x/(nP); d(num)/dP = dx/dP;
        // d(den)/dP = -x (1 + n) / (n^2 P^2)
        let dnum = -x * inv_np;
        let dden = -x * (1.0 + self.n) * inv_np * inv_np;
        let dbeta = (dnum * den - num * dden) / (den * den);
        (beta, dbeta)
    }

    /// Effective bulk modulus at gauge pressure `p_pa` \[Pa\]. Pressures
    /// below the vapour floor are evaluated at the floor.
    pub fn bulk_modulus(&self, p_pa: f64) -> f64 {
        self.state(p_pa).beta_pa
    }

    /// Bulk modulus, its slope and the compression-energy density at gauge
    /// pressure `p_pa`. One `ln` and one `exp` per call (none without air).
    #[inline]
    pub fn state(&self, p_pa: f64) -> FluidState {
        let p_abs = p_pa + P_ATM;
        if p_abs <= P_VAPOUR {
            let (beta, _) = self.beta_abs(P_VAPOUR, self.u0);
            return FluidState {
                beta_pa: beta,
                dbeta_dp: 0.0,
                energy_density_j_m3: self.g_floor + self.dg_floor * (p_pa - P_FLOOR),
            };
        }
        if self.air_ratio == 0.0 {
            // Constant modulus: g = p^2 / (2 beta) in closed form.
            return FluidState {
                beta_pa: self.beta_liquid,
                dbeta_dp: 0.0,
                energy_density_j_m3: 0.5 * p_pa * p_pa * self.inv_beta_liquid,
            };
        }
        let u = p_abs.ln();
        let (beta, dbeta) = self.beta_abs(p_abs, u);
        let g = if p_pa > self.p_top {
            self.g_top + 0.5 * (p_pa * p_pa - self.p_top * self.p_top) * self.inv_beta_liquid
        } else {
            self.table_lookup(u)
        };
        FluidState {
            beta_pa: beta,
            dbeta_dp: dbeta,
            energy_density_j_m3: g,
        }
    }

    /// Compression-energy density g(p) \[J/m^3\], see [`FluidState`].
    /// Below the floor it continues linearly with the floor's slope
    /// `P_FLOOR/beta(P_FLOOR)` (used only to book energy lost to clamping).
    pub fn energy_density(&self, p_pa: f64) -> f64 {
        if self.air_ratio == 0.0 && p_pa > P_FLOOR {
            return 0.5 * p_pa * p_pa * self.inv_beta_liquid;
        }
        self.state(p_pa).energy_density_j_m3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_falls_at_low_pressure_and_is_monotone() {
        let fluid = Fluid::new(&FluidParams::default());
        let series = FluidParams::default().liquid_bulk_modulus_pa();
        let hi = fluid.bulk_modulus(20e6);
        assert!((hi / series - 1.0).abs() < 0.01, "beta(20 MPa) = {hi}");
        let lo = fluid.bulk_modulus(0.1e6);
        assert!(lo < 0.2 * series, "beta(0.1 MPa) = {lo}");
        println!(
            "beta: series {series:.4e}, 20 MPa {hi:.4e}, 0.1 MPa {lo:.4e}, floor {:.4e} Pa",
            fluid.bulk_modulus(P_FLOOR)
        );
        let mut prev = 0.0;
        let mut p = P_FLOOR + 1.0;
        while p < 40e6 {
            let b = fluid.bulk_modulus(p);
            assert!(b.is_finite() && b > prev, "not monotone at {p}");
            prev = b;
            p += (0.05 * p.abs()).max(1e3);
        }
    }

    #[test]
    fn dbeta_matches_finite_difference() {
        let fluid = Fluid::new(&FluidParams::default());
        for p in [-9e4_f64, -5e4, 0.0, 1e5, 1e6, 1e7] {
            let h = 1.0 + p.abs() * 1e-6;
            let fd = (fluid.bulk_modulus(p + h) - fluid.bulk_modulus(p - h)) / (2.0 * h);
            let an = fluid.state(p).dbeta_dp;
            assert!(
                (an - fd).abs() <= 1e-5 * fd.abs() + 1e-6,
                "{p}: {an} vs {fd}"
            );
        }
    }

    #[test]
    fn energy_density_is_the_integral_of_p_over_beta() {
        let fluid = Fluid::new(&FluidParams::default());
        assert!(fluid.energy_density(0.0).abs() < 1e-9);
        for p in [-9.9e4_f64, -5e4, -1e3, 1e3, 2e5, 3e6, 3e7, 9.9e7, 2e8, 2e9] {
            let h = 1.0 + p.abs() * 1e-5;
            let fd = (fluid.energy_density(p + h) - fluid.energy_density(p - h)) / (2.0 * h);
            let exact = p / fluid.bulk_modulus(p);
            assert!(
                (fd - exact).abs() <= 1e-5 * exact.abs() + 1e-9,
                "{p}: g' {fd} vs p/beta {exact}"
            );
            assert!(fluid.energy_density(p) > 0.0);
        }
        // Constant modulus: closed form p^2/(2 beta).
        let stiff = Fluid::new(&FluidParams {
            air_fraction: 0.0,
            ..FluidParams::default()
        });
        let b = stiff.bulk_modulus(1e7);
        assert!((stiff.energy_density(1e7) - 1e14 / (2.0 * b)).abs() < 1e-6);
    }

    #[test]
    fn floor_gives_finite_values() {
        let fluid = Fluid::new(&FluidParams::default());
        let s = fluid.state(-1e9);
        assert!(s.beta_pa.is_finite() && s.beta_pa > 0.0);
        assert!(s.energy_density_j_m3.is_finite());
    }

    #[test]
    fn validation_names_the_key() {
        let bad = FluidParams {
            air_fraction: 1.0,
            ..FluidParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().key(), "fluid.air_fraction");
    }
}
