//! The scripted payload (free-air runs: `[payload]`) and the slice of the
//! terrain the pictures draw. The soil itself is `crate::terrain`.

use crate::scenario::PayloadConfig;
use crate::terrain::grid::Grid;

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

/// The terrain along the bucket's band for the pictures and the 3-D view:
/// the surface of the grid's row under `y_m`, column by column along world
/// x, and the undisturbed level the soil bed is drawn from (the initial
/// surface's highest point on that row).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SoilCut {
    /// Undisturbed ground height [m].
    pub ground_z_m: f64,
    /// Width of the band (the cutting width) [m].
    pub width_m: f64,
    /// y of the band's centre line [m].
    pub y_m: f64,
    /// Left edge of bin 0 [m] and bin width [m].
    pub x0_m: f64,
    pub dx_m: f64,
    /// Surface height of bin k, over `[x0 + k dx, x0 + (k+1) dx)` [m].
    pub surface_z_m: Vec<f64>,
}

impl SoilCut {
    /// The row of `grid` under `y_m`, for a band `width_m` wide.
    pub fn from_grid(grid: &Grid, width_m: f64, y_m: f64) -> SoilCut {
        let j = grid.row(y_m);
        let surface_z_m: Vec<f64> = (0..grid.nx).map(|i| grid.surface(grid.idx(i, j))).collect();
        SoilCut {
            ground_z_m: surface_z_m
                .iter()
                .cloned()
                .fold(f64::NEG_INFINITY, f64::max),
            width_m,
            y_m,
            x0_m: grid.x0,
            dx_m: grid.h,
            surface_z_m,
        }
    }

    /// Follow the grid's row under `y_m` (same grid: no allocation).
    pub fn update_from(&mut self, grid: &Grid, y_m: f64) {
        let j = grid.row(y_m);
        self.y_m = y_m;
        self.surface_z_m.resize(grid.nx, 0.0);
        for (i, z) in self.surface_z_m.iter_mut().enumerate() {
            *z = grid.surface(grid.idx(i, j));
        }
    }

    /// Bin of world x, if inside the profile.
    fn bin(&self, x: f64) -> Option<usize> {
        let k = ((x - self.x0_m) / self.dx_m).floor();
        (k >= 0.0 && (k as usize) < self.surface_z_m.len()).then_some(k as usize)
    }

    /// Surface height at world x [m] (the ground outside the profile).
    pub fn surface_at(&self, x: f64) -> f64 {
        self.bin(x).map_or(self.ground_z_m, |k| self.surface_z_m[k])
    }

    /// Deepest point of the surface below the ground [m] (0 uncut).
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

    /// The slice is the grid's row: a cut in the grid shows in it, and
    /// its runs tile the row.
    #[test]
    fn soil_cut_follows_the_grid() {
        let mut g = Grid::new(40, 10, 0.05, 2.0, -0.25, 1700.0, 1360.0, |_, _| 0.0);
        let mut cut = SoilCut::from_grid(&g, 0.7, 0.0);
        assert_eq!(cut.max_depth_m(), 0.0);
        let j = g.row(0.0);
        for i in 10..20 {
            let k = g.idx(i, j);
            g.take(k, -0.2);
        }
        cut.update_from(&g, 0.0);
        assert!((cut.max_depth_m() - 0.2).abs() < 1e-12);
        assert!((cut.surface_at(2.0 + 0.05 * 15.0 + 0.01) + 0.2).abs() < 1e-12);
        let runs = cut.runs();
        assert_eq!(runs.len(), 3);
        assert_eq!(runs[0].0, 2.0);
        assert!((runs[2].1 - 4.0).abs() < 1e-9);
    }

    #[test]
    fn payload_box_holds_the_payload_volume() {
        let b = payload_box_m(380.0, 1600.0, [0.5, 0.6, 0.4]);
        assert!((b[0] * b[1] * b[2] - 380.0 / 1600.0).abs() < 1e-12);
        assert!((b[0] / b[1] - 0.5 / 0.6).abs() < 1e-12);
        assert_eq!(payload_box_m(0.0, 1600.0, [0.5, 0.6, 0.4]), [0.0; 3]);
    }
}
