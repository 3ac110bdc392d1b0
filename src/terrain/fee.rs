//! The fundamental earthmoving equation (Reece 1964; McKyes, *Soil Cutting
//! and Tillage*, 1985, ch. 4): the passive resistance of a flat blade of
//! rake angle `rho` (from the horizontal, the blade leaning back over its
//! tip), width `w`, tip at depth `d` under a level surface loaded by a
//! surcharge `q`, in a Mohr-Coulomb soil (unit weight `gamma = rho_s g`,
//! cohesion `c`, internal friction `phi`, soil-tool friction `delta`,
//! adhesion `c_a`):
//!
//! `P = w (gamma d^2 N_gamma + c d N_c + q d N_q + c_a d N_ca)`,
//!
//! with, for a planar failure surface from the tip at `beta` to the
//! horizontal and `D = cos(rho + delta) + sin(rho + delta) cot(beta + phi)`,
//!
//! - `N_gamma = (cot rho + cot beta) / (2 D)`
//! - `N_c = (1 + cot beta cot(beta + phi)) / D`
//! - `N_q = (cot rho + cot beta) / D`
//! - `N_ca = (1 - cot rho cot(beta + phi)) / D`.
//!
//! `P` is the soil's reaction on the blade, at `delta` to the blade's
//! normal: a draft `P sin(rho + delta)` against the travel and a vertical
//! `P cos(rho + delta)` pressing the blade down (for `rho + delta < 90`
//! deg). The soil fails on the plane of least resistance: `beta` minimises
//! the whole `P`, not each factor on its own (Reece's approximation). With
//! `u = cot beta` and `t = tan phi`, `cot(beta + phi) = (u - t) / (u t + 1)`,
//! so `P / w` is a ratio of a quadratic to a linear polynomial in `u`, and
//! its minimum is the larger root of a quadratic: closed form, no search
//! (a few flops and one square root per call).

/// The soil of one failure wedge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WedgeSoil {
    /// Density of the soil in the wedge [kg/m^3].
    pub density_kg_m3: f64,
    /// Cohesion on the failure plane [Pa].
    pub cohesion_pa: f64,
    /// Adhesion on the blade [Pa].
    pub adhesion_pa: f64,
    /// Internal friction angle [rad].
    pub phi_rad: f64,
    /// Soil-tool friction angle [rad].
    pub delta_rad: f64,
}

/// Smallest and largest rake angle the equation is evaluated at [rad]: a
/// blade flatter than 10 deg makes a wedge longer than any bucket floor
/// (`cot rho` grows without bound); past 90 deg the blade leans over its
/// wedge, which a bucket moving with its back first meets as a wall (90
/// deg) rather than as an overhang (the wedge shrinks to nothing as `rho +
/// delta + phi` nears 180 deg).
pub const RAKE_MIN_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
pub const RAKE_MAX_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// The rake angles the equation is evaluated between for `soil` [rad].
pub fn rake_limits(soil: &WedgeSoil) -> (f64, f64) {
    let hi = RAKE_MAX_RAD.min(175.0f64.to_radians() - soil.delta_rad - soil.phi_rad);
    (RAKE_MIN_RAD, hi.max(RAKE_MIN_RAD))
}

/// The resistance of one wedge.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Resistance {
    /// The soil's force on the blade per the equation [N] (>= 0).
    pub p_n: f64,
    /// Its draft (against the travel) and vertical (downward on the blade)
    /// components [N].
    pub draft_n: f64,
    pub down_n: f64,
    /// The failure plane's angle to the horizontal [rad].
    pub beta_rad: f64,
    /// The factors at that angle.
    pub n_gamma: f64,
    pub n_c: f64,
    pub n_q: f64,
    pub n_ca: f64,
    /// `D` at that angle: a surcharge load `Q` [N] on the wedge adds `Q / D`
    /// to `P` (`q d N_q w` with `q = Q / (w d (cot rho + cot beta))`).
    pub d_factor: f64,
}

/// The resistance of a blade of rake `rake_rad` (clamped to
/// [`rake_limits`]), width `width_m`, tip `depth_m` below the surface,
/// surcharge `surcharge_pa`, gravity `g` [m/s^2]. Zero for no depth.
pub fn resistance(
    soil: &WedgeSoil,
    rake_rad: f64,
    depth_m: f64,
    width_m: f64,
    surcharge_pa: f64,
    g: f64,
) -> Resistance {
    if !(depth_m > 0.0 && width_m > 0.0) {
        return Resistance::default();
    }
    let (lo, hi) = rake_limits(soil);
    let rho = rake_rad.clamp(lo, hi);
    let d = depth_m;
    let r = 1.0 / rho.tan();
    let t = soil.phi_rad.tan();
    let (s, co) = (rho + soil.delta_rad).sin_cos();
    let a = 0.5 * soil.density_kg_m3 * g * d * d + surcharge_pa * d;
    let b = soil.cohesion_pa * d;
    let c = soil.adhesion_pa * d;
    let a2 = a * t + b;
    let a1 = a * (1.0 + r * t) + c * (t - r);
    let a0 = a * r + b + c * (1.0 + r * t);
    let b1 = co * t + s;
    let b0 = co - s * t;
    // Admissible u = cot(beta): beta < 90 deg (u > 0), D > 0 (u > -b0/b1),
    // a wedge of positive area (u > -cot rho).
    let u_lo = 0.0f64.max(-b0 / b1).max(-r);
    let u = if a2 > 0.0 {
        let disc = a2 * a2 * b0 * b0 - a2 * b1 * (a1 * b0 - a0 * b1);
        let root = (-a2 * b0 + disc.max(0.0).sqrt()) / (a2 * b1);
        root.max(u_lo + 1e-9)
    } else {
        u_lo + 1e-9
    };
    let per_w = (a2 * u * u + a1 * u + a0) / (b1 * u + b0);
    let p = (per_w * width_m).max(0.0);
    let v = (u - t) / (u * t + 1.0);
    let dd = co + s * v;
    Resistance {
        p_n: p,
        draft_n: p * s,
        down_n: p * co,
        beta_rad: (1.0 / u).atan(),
        n_gamma: (r + u) / (2.0 * dd),
        n_c: (1.0 + u * v) / dd,
        n_q: (r + u) / dd,
        n_ca: (1.0 - r * v) / dd,
        d_factor: dd,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loam() -> WedgeSoil {
        WedgeSoil {
            density_kg_m3: 1700.0,
            cohesion_pa: 8.0e3,
            adhesion_pa: 2.0e3,
            phi_rad: 30f64.to_radians(),
            delta_rad: 20f64.to_radians(),
        }
    }

    /// The wedge's force balance solved directly for P at a given failure
    /// angle (two equations, P and the failure plane's reaction R), from
    /// the wedge's geometry: weight, surcharge, cohesion on the plane,
    /// adhesion on the blade; no N factors.
    fn wedge_balance(s: &WedgeSoil, rho: f64, beta: f64, d: f64, w: f64, q: f64, g: f64) -> f64 {
        let (cr, cb) = (1.0 / rho.tan(), 1.0 / beta.tan());
        let weight = s.density_kg_m3 * g * w * 0.5 * d * d * (cr + cb);
        let surcharge = q * w * d * (cr + cb);
        let coh = s.cohesion_pa * w * d / beta.sin();
        let adh = s.adhesion_pa * w * d / rho.sin();
        // Unknowns P (blade on soil, direction (sin(rho+delta), cos(rho+delta)))
        // and R (plane on soil, direction (-sin(beta+phi), cos(beta+phi))).
        let (p1, p2) = ((rho + s.delta_rad).sin(), (rho + s.delta_rad).cos());
        let (r1, r2) = (-(beta + s.phi_rad).sin(), (beta + s.phi_rad).cos());
        // x: P p1 + R r1 + adh cos(rho) - coh cos(beta) = 0
        // z: P p2 + R r2 - adh sin(rho) - coh sin(beta) - weight - surcharge = 0
        let bx = -(adh * rho.cos() - coh * beta.cos());
        let bz = adh * rho.sin() + coh * beta.sin() + weight + surcharge;
        let det = p1 * r2 - p2 * r1;
        (bx * r2 - bz * r1) / det
    }

    /// The closed-form minimum equals the least P of the wedge balance over
    /// a dense sweep of failure angles, for several rakes, depths and soils.
    #[test]
    fn closed_form_minimum_is_the_least_resistance_of_the_wedge() {
        let g = 9.81;
        let sand = WedgeSoil {
            density_kg_m3: 1500.0,
            cohesion_pa: 0.0,
            adhesion_pa: 0.0,
            phi_rad: 32f64.to_radians(),
            delta_rad: 21f64.to_radians(),
        };
        let clay = WedgeSoil {
            density_kg_m3: 1850.0,
            cohesion_pa: 30.0e3,
            adhesion_pa: 10.0e3,
            phi_rad: 0.0,
            delta_rad: 10f64.to_radians(),
        };
        for soil in [loam(), sand, clay] {
            for rake_deg in [15.0, 30.0, 45.0, 60.0, 75.0, 90.0] {
                for (d, q) in [(0.05, 0.0), (0.2, 0.0), (0.4, 3.0e3)] {
                    let rho = f64::to_radians(rake_deg);
                    let got = resistance(&soil, rho, d, 0.7, q, g);
                    let mut best = f64::INFINITY;
                    let mut best_beta = 0.0;
                    for k in 1..20_000 {
                        let beta = k as f64 * (std::f64::consts::FRAC_PI_2 / 20_000.0);
                        let denom = (rho + soil.delta_rad).cos()
                            + (rho + soil.delta_rad).sin() / (beta + soil.phi_rad).tan();
                        if denom <= 0.0 || 1.0 / rho.tan() + 1.0 / beta.tan() <= 0.0 {
                            continue;
                        }
                        let p = wedge_balance(&soil, rho, beta, d, 0.7, q, g);
                        if p < best {
                            best = p;
                            best_beta = beta;
                        }
                    }
                    assert!(
                        (got.p_n - best).abs() <= 1e-6 * best,
                        "rake {rake_deg} d {d}: closed form {} N at beta {:.3} deg, sweep {best} N at {:.3} deg",
                        got.p_n,
                        got.beta_rad.to_degrees(),
                        best_beta.to_degrees()
                    );
                    // The factors rebuild P.
                    let rebuilt = 0.7
                        * (soil.density_kg_m3 * g * d * d * got.n_gamma
                            + soil.cohesion_pa * d * got.n_c
                            + q * d * got.n_q
                            + soil.adhesion_pa * d * got.n_ca);
                    assert!((rebuilt - got.p_n).abs() <= 1e-9 * got.p_n);
                }
            }
        }
    }

    /// Textbook limits: a smooth vertical wall in frictionless soil meets
    /// the hydrostatic `gamma d^2 / 2` plus Rankine's `2 c d` (failure at
    /// 45 deg); a frictionless cohesionless soil on a smooth vertical wall
    /// gives exactly the hydrostatic force.
    #[test]
    fn vertical_smooth_wall_gives_rankine() {
        let s = WedgeSoil {
            density_kg_m3: 2000.0,
            cohesion_pa: 10.0e3,
            adhesion_pa: 0.0,
            phi_rad: 0.0,
            delta_rad: 0.0,
        };
        let (d, g) = (0.5, 10.0);
        let r = resistance(&s, std::f64::consts::FRAC_PI_2, d, 1.0, 0.0, g);
        let expected = 0.5 * 2000.0 * g * d * d + 2.0 * 10.0e3 * d;
        assert!((r.p_n - expected).abs() < 1e-9 * expected, "{r:?}");
        assert!((r.beta_rad.to_degrees() - 45.0).abs() < 1e-6);
        assert!((r.draft_n - r.p_n).abs() < 1e-9 * r.p_n);
        // Rankine passive with friction: K_p = tan^2(45 + phi/2).
        let s = WedgeSoil {
            cohesion_pa: 0.0,
            phi_rad: 30f64.to_radians(),
            ..s
        };
        let r = resistance(&s, std::f64::consts::FRAC_PI_2, d, 1.0, 0.0, g);
        let kp = (45f64 + 15.0).to_radians().tan().powi(2);
        let expected = 0.5 * 2000.0 * g * d * d * kp;
        assert!(
            (r.p_n - expected).abs() < 1e-9 * expected,
            "{r:?} vs {expected}"
        );
    }

    #[test]
    fn no_depth_no_force() {
        assert_eq!(
            resistance(&loam(), 0.5, 0.0, 0.7, 0.0, 9.81),
            Resistance::default()
        );
        assert_eq!(
            resistance(&loam(), 0.5, -0.1, 0.7, 0.0, 9.81),
            Resistance::default()
        );
    }
}
