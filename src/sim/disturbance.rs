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

/// Along-x extent of the excavated profile [m] in world x: from the slew
/// axis to past the front's reach (boom pivot + boom + arm + bucket, about
/// 6 m on the shipped machine). Display only.
pub const CUT_X_RANGE_M: [f64; 2] = [0.0, 8.0];
/// Bin width of the excavated profile [m]: 5 cm, a fourteenth of the 0.7 m
/// cutting edge (finer than anything a picture of the trench shows).
pub const CUT_DX_M: f64 = 0.05;

/// The cut the bucket makes, for the pictures and the 3-D view: the
/// excavated profile along world x, each bin's surface height the lower of
/// the ground and the lowest the bucket tip has been over it (the min over
/// time of the tip height along x), across a band of the cutting width
/// centred on the tip's y.
///
/// Display state only: [`soil_force`] has no memory (each pass meets virgin
/// soil of depth `ground_z_m - tip z`), so this profile never feeds back
/// into the physics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SoilCut {
    /// Undisturbed ground height [m].
    pub ground_z_m: f64,
    /// Width of the cut band (the cutting width) [m].
    pub width_m: f64,
    /// y of the band's centre line (the tip's y at the last update) [m].
    pub y_m: f64,
    /// Left edge of bin 0 [m] and bin width [m].
    pub x0_m: f64,
    pub dx_m: f64,
    /// Surface height of bin k, over `[x0 + k dx, x0 + (k+1) dx)` [m].
    pub surface_z_m: Vec<f64>,
    /// Tip (x, z) at the last update [m].
    last_tip_xz: Option<[f64; 2]>,
}

impl SoilCut {
    /// Undisturbed ground over [`CUT_X_RANGE_M`] in bins of [`CUT_DX_M`].
    pub fn new(s: &SoilConfig) -> SoilCut {
        let n = ((CUT_X_RANGE_M[1] - CUT_X_RANGE_M[0]) / CUT_DX_M).round() as usize;
        SoilCut {
            ground_z_m: s.ground_z_m,
            width_m: s.width_m,
            y_m: 0.0,
            x0_m: CUT_X_RANGE_M[0],
            dx_m: CUT_DX_M,
            surface_z_m: vec![s.ground_z_m; n],
            last_tip_xz: None,
        }
    }

    /// Bin of world x, if inside the profile.
    fn bin(&self, x: f64) -> Option<usize> {
        let k = ((x - self.x0_m) / self.dx_m).floor();
        (k >= 0.0 && (k as usize) < self.surface_z_m.len()).then_some(k as usize)
    }

    /// The tip is at `tip` [m] (world): lower every bin it passed over since
    /// the last update (straight line between the two tip positions, so
    /// no bin is skipped however far it moved) to the tip's height there.
    pub fn update(&mut self, tip: [f64; 3]) {
        if !tip.iter().all(|v| v.is_finite()) {
            return;
        }
        let now = [tip[0], tip[2]];
        let before = self.last_tip_xz.unwrap_or(now);
        self.last_tip_xz = Some(now);
        self.y_m = tip[1];
        let (lo, hi) = if before[0] <= now[0] {
            (before, now)
        } else {
            (now, before)
        };
        let (Some(k0), Some(k1)) = (
            self.bin(lo[0].max(self.x0_m)),
            self.bin(hi[0].min(self.x0_m + self.dx_m * (self.surface_z_m.len() as f64 - 1e-9))),
        ) else {
            return;
        };
        for k in k0..=k1 {
            // Height of the tip's path inside bin k: at the bin centre,
            // clamped to the segment (its end points for the end bins).
            let xc = (self.x0_m + (k as f64 + 0.5) * self.dx_m).clamp(lo[0], hi[0]);
            let z = if hi[0] - lo[0] > 1e-12 {
                lo[1] + (hi[1] - lo[1]) * (xc - lo[0]) / (hi[0] - lo[0])
            } else {
                lo[1].min(hi[1])
            };
            let s = &mut self.surface_z_m[k];
            *s = s.min(z);
        }
    }

    /// Surface height at world x [m] (the ground outside the profile).
    pub fn surface_at(&self, x: f64) -> f64 {
        self.bin(x).map_or(self.ground_z_m, |k| self.surface_z_m[k])
    }

    /// Deepest point of the cut below the ground [m] (0 uncut).
    pub fn max_depth_m(&self) -> f64 {
        self.surface_z_m
            .iter()
            .map(|z| self.ground_z_m - z)
            .fold(0.0, f64::max)
    }

    /// Soil removed [m^3]: the cut's cross-section integrated along x
    /// times the band width.
    pub fn volume_m3(&self) -> f64 {
        self.surface_z_m
            .iter()
            .map(|z| (self.ground_z_m - z).max(0.0) * self.dx_m)
            .sum::<f64>()
            * self.width_m
    }

    /// The cut as the 3-D view and the pictures draw it.
    pub fn drawing(&self) -> crate::drawing::SoilDrawing {
        crate::drawing::SoilDrawing::new(self.ground_z_m, self.width_m, self.y_m, self.runs())
    }

    /// Runs of bins `(x_start, x_end, surface_z)` [m] with the same surface
    /// height, left to right: what the pictures draw, one box per run.
    pub fn runs(&self) -> Vec<(f64, f64, f64)> {
        let mut out: Vec<(f64, f64, f64)> = Vec::new();
        for (k, &z) in self.surface_z_m.iter().enumerate() {
            let x = self.x0_m + k as f64 * self.dx_m;
            match out.last_mut() {
                Some(run) if run.2 == z => run.1 = x + self.dx_m,
                _ => out.push((x, x + self.dx_m, z)),
            }
        }
        out
    }
}

/// Size [m] (x, y, z in the payload body's frame) of the box the 3-D view
/// and the pictures draw for `mass_kg` of soil of density `density_kg_m3`:
/// the proportions of [`PAYLOAD_BOX_M`](super::twin::PAYLOAD_BOX_M) scaled to
/// the soil's volume `m / rho`. Zeros for no payload.
pub fn payload_box_m(mass_kg: f64, density_kg_m3: f64, proportions: [f64; 3]) -> [f64; 3] {
    if !(mass_kg > 0.0 && density_kg_m3 > 0.0) {
        return [0.0; 3];
    }
    let volume = mass_kg / density_kg_m3;
    let unit = proportions[0] * proportions[1] * proportions[2];
    if unit.is_nan() || unit <= 0.0 {
        return [0.0; 3];
    }
    let k = (volume / unit).cbrt();
    proportions.map(|p| p * k)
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

    /// The profile is the lowest the tip has been over each bin: a pass
    /// at 0.2 m depth from x = 4.42 to 3.72 m in 1 mm steps lowers exactly
    /// the bins it crossed to -0.2 m (15 bins of 5 cm), a later
    /// shallower pass changes nothing, a jump across the bins fills the
    /// bins between (no gaps), and the volume is depth x length x width.
    #[test]
    fn soil_cut_is_the_minimum_of_the_tip_height_along_x() {
        let s = SoilConfig {
            enabled: true,
            ground_z_m: 0.0,
            width_m: 0.7,
            ..SoilConfig::default()
        };
        let mut cut = SoilCut::new(&s);
        assert_eq!(cut.max_depth_m(), 0.0);
        // Above the ground: nothing is cut.
        cut.update([4.52, 0.0, 0.3]);
        assert_eq!(cut.max_depth_m(), 0.0);
        // Down to -0.2 m at x = 4.42 m, then the drag to 3.72 m.
        for i in 0..=700 {
            cut.update([4.42 - 0.001 * i as f64, 0.0, -0.2]);
        }
        assert!((cut.surface_at(4.0) + 0.2).abs() < 1e-12);
        assert_eq!(cut.surface_at(4.6), 0.0);
        assert_eq!(cut.surface_at(3.5), 0.0);
        // Bins [3.70, 4.45): 15 bins of 5 cm at 0.2 m, 0.7 m wide (the
        // descent from 4.52 m lowered the bin [4.40, 4.45) on the way, the
        // drag then to -0.2 m; the bin [4.45, 4.50) stayed above ground).
        let expected = 15.0 * 0.05 * 0.2 * 0.7;
        assert!(
            (cut.volume_m3() - expected).abs() < 1e-9,
            "volume {} vs {expected}",
            cut.volume_m3()
        );
        // A shallower pass leaves the deeper cut.
        cut.update([4.0, 0.0, -0.1]);
        assert!((cut.surface_at(4.0) + 0.2).abs() < 1e-12);
        // A jump from x = 2.0 to 3.0 m at -0.05 m lowers every bin between.
        cut.update([2.0, 0.0, -0.05]);
        cut.update([3.0, 0.0, -0.05]);
        for k in 0..20 {
            let xk = 2.0 + 0.05 * k as f64 + 0.025;
            assert!(cut.surface_at(xk) <= -0.05 + 1e-12, "gap at x = {xk}");
        }
        // The runs tile the profile.
        let runs = cut.runs();
        assert_eq!(runs.first().unwrap().0, CUT_X_RANGE_M[0]);
        assert!((runs.last().unwrap().1 - CUT_X_RANGE_M[1]).abs() < 1e-9);
    }

    #[test]
    fn payload_box_holds_the_payload_volume() {
        let b = payload_box_m(380.0, 1600.0, [0.5, 0.6, 0.4]);
        assert!((b[0] * b[1] * b[2] - 380.0 / 1600.0).abs() < 1e-12);
        assert!((b[0] / b[1] - 0.5 / 0.6).abs() < 1e-12);
        assert_eq!(payload_box_m(0.0, 1600.0, [0.5, 0.6, 0.4]), [0.0; 3]);
    }
}
