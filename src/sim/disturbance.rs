//! What the environment does to the arm: soil cutting resistance on the
//! bucket tip, and the payload's mass as it comes into the bucket.

use crate::scenario::{PayloadConfig, SoilConfig};

/// Soil resistance force [N] (world x, y, z) on the bucket tip at `tip`
/// [m] moving at `vel` [m/s]; zero above the ground.
///
/// The tangential part is the fundamental earthmoving equation (Reece 1964,
/// McKyes 1985) for cutting depth `d` and width `w`:
/// `F_t = w (rho g d^2 N_gamma + c d N_c + q d N_q)`, directed against the
/// tip velocity (`v / sqrt(|v|^2 + v_s^2)` makes the direction smooth
/// through standstill). The normal part `normal_ratio * F_t` pushes the
/// tip up out of the soil while it moves, and `damping * d * v` resists
/// motion in the soil at any speed.
pub fn soil_force(s: &SoilConfig, tip: [f64; 3], vel: [f64; 3], g: f64) -> [f64; 3] {
    if !s.enabled {
        return [0.0; 3];
    }
    let d = s.ground_z_m - tip[2];
    if d <= 0.0 {
        return [0.0; 3];
    }
    let ft = s.width_m
        * (s.density_kg_m3 * g * d * d * s.n_gamma
            + s.cohesion_pa * d * s.n_c
            + s.surcharge_pa * d * s.n_q);
    let speed2 = vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2];
    let scale = 1.0 / (speed2 + s.velocity_scale_m_s * s.velocity_scale_m_s).sqrt();
    let moving = speed2.sqrt() * scale;
    let mut f = [0.0; 3];
    for k in 0..3 {
        f[k] = -ft * vel[k] * scale - s.damping_n_s_m2 * d * vel[k];
    }
    f[2] += s.normal_ratio * ft * moving;
    f
}

/// Payload mass [kg] in the bucket at time `t` [s]: a linear ramp from
/// `start_s` over `ramp_s`, gone after `dump_s` (if set).
pub fn payload_mass(p: &PayloadConfig, t: f64) -> f64 {
    if p.mass_kg <= 0.0 || t < p.start_s {
        return 0.0;
    }
    if p.dump_s >= 0.0 && t >= p.dump_s {
        return 0.0;
    }
    if p.ramp_s <= 0.0 {
        p.mass_kg
    } else {
        p.mass_kg * ((t - p.start_s) / p.ramp_s).min(1.0)
    }
}

/// Principal moments of inertia [kg m^2] of the payload, taken as a solid
/// box of soil `size` [m] (the heaped load of a 0.25 m^3 bucket).
pub fn payload_inertia(mass: f64, size: [f64; 3]) -> [f64; 3] {
    let [a, b, c] = size;
    [
        mass * (b * b + c * c) / 12.0,
        mass * (a * a + c * c) / 12.0,
        mass * (a * a + b * b) / 12.0,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soil_force_matches_the_earthmoving_equation_at_speed() {
        let s = SoilConfig {
            enabled: true,
            damping_n_s_m2: 0.0,
            ..SoilConfig::default()
        };
        let d = 0.2;
        let v = 0.5; // >> velocity scale
        let f = soil_force(&s, [3.0, 0.0, -d], [-v, 0.0, 0.0], 9.81);
        let ft =
            s.width_m * (s.density_kg_m3 * 9.81 * d * d * s.n_gamma + s.cohesion_pa * d * s.n_c);
        let dir = v / (v * v + s.velocity_scale_m_s.powi(2)).sqrt();
        assert!((f[0] - ft * dir).abs() < 1e-9 * ft);
        assert!((f[2] - s.normal_ratio * ft * dir).abs() < 1e-9 * ft);
        // Above the ground: nothing. Standstill: no tangential force.
        assert_eq!(
            soil_force(&s, [3.0, 0.0, 0.1], [-v, 0.0, 0.0], 9.81),
            [0.0; 3]
        );
        let still = soil_force(&s, [3.0, 0.0, -d], [0.0; 3], 9.81);
        assert!(still.iter().all(|x| x.abs() < 1e-12));
    }

    #[test]
    fn payload_ramps_in_and_is_dumped() {
        let p = PayloadConfig {
            mass_kg: 400.0,
            start_s: 2.0,
            ramp_s: 2.0,
            dump_s: 8.0,
            ..PayloadConfig::default()
        };
        assert_eq!(payload_mass(&p, 1.0), 0.0);
        assert!((payload_mass(&p, 3.0) - 200.0).abs() < 1e-9);
        assert_eq!(payload_mass(&p, 5.0), 400.0);
        assert_eq!(payload_mass(&p, 8.0), 0.0);
    }
}
