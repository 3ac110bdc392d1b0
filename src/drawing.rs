//! How the work site is drawn, in the 3-D view and in the pictures alike:
//! the soil bed (its extent, the cut band and the floor of the cut, as
//! boxes) and the colours of the soil, the payload and the reference path.
//! Plain numbers: the logs and the renderer each turn them into their own
//! primitives.

use crate::decimal::round_decimals;

/// An RGBA colour, components in [0, 1].
pub type Rgba = [f64; 4];

/// Decimal places of drawn positions [m]: 1 mm.
pub const DECIMALS_M: u32 = 3;

/// The soil bed as drawn (display only): its depth below the ground [m],
/// its extent along world x [m] and to each side of y = 0 [m] -- larger
/// than the views' field, so it stands in for the floor the pictures hide
/// to show the cut below it.
pub const SOIL_BED_DEPTH_M: f64 = 0.6;
pub const SOIL_BED_X_M: [f64; 2] = [-8.0, 16.0];
pub const SOIL_BED_HALF_WIDTH_M: f64 = 10.0;
/// Thickness of the dark layer drawn on the floor of the cut [m].
pub const CUT_LAYER_M: f64 = 0.03;

/// What a box of the soil bed is: a flank beside the cut band, the band's
/// soil (lighter, so that the cut shows as a notch in its cross-section
/// against the flank behind it), or the floor of the cut (darker).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoilPart {
    Flank,
    Band,
    CutFloor,
}

impl SoilPart {
    pub fn color(self) -> Rgba {
        match self {
            SoilPart::Flank => SOIL_COLOR,
            SoilPart::Band => BAND_COLOR,
            SoilPart::CutFloor => CUT_COLOR,
        }
    }
}

/// The band of soil the bucket works in (its cross-section in the pictures).
pub const BAND_COLOR: Rgba = [0.72, 0.58, 0.40, 1.0];

/// Undisturbed soil.
pub const SOIL_COLOR: Rgba = [0.55, 0.42, 0.27, 1.0];
/// The floor of the cut (darker: freshly cut).
pub const CUT_COLOR: Rgba = [0.36, 0.25, 0.15, 1.0];

/// The payload (loose soil in the bucket).
pub const PAYLOAD_COLOR: Rgba = [0.62, 0.47, 0.30, 1.0];
/// The reference tip path.
pub const PATH_COLOR: Rgba = [0.1, 0.8, 0.2, 1.0];

/// What the 3-D view and the pictures draw of the soil: the ground height,
/// the cut band (width and centre y) and the profile as runs
/// `(x_start, x_end, surface_z)` [m] along world x (from
/// `SoilCut::runs`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SoilDrawing {
    pub ground_z_m: f64,
    pub band_width_m: f64,
    pub band_y_m: f64,
    pub runs: Vec<(f64, f64, f64)>,
}

impl SoilDrawing {
    /// The drawing of a soil profile given as runs `(x_start, x_end,
    /// surface_z)` [m]: each height rounded to [`DECIMALS_M`], neighbours
    /// of the same rounded height joined.
    pub fn new(
        ground_z_m: f64,
        band_width_m: f64,
        band_y_m: f64,
        runs: impl IntoIterator<Item = (f64, f64, f64)>,
    ) -> SoilDrawing {
        let mut merged: Vec<(f64, f64, f64)> = Vec::new();
        for (a, b, z) in runs {
            let z = round_decimals(z, DECIMALS_M);
            match merged.last_mut() {
                Some(last) if last.2 == z => last.1 = b,
                _ => merged.push((a, b, z)),
            }
        }
        SoilDrawing {
            ground_z_m,
            band_width_m,
            band_y_m,
            runs: merged,
        }
    }

    /// The soil bed as boxes `(centre, size, cut?)` in world [m], all
    /// from [`SOIL_BED_DEPTH_M`] below the ground: two flanks at the ground
    /// height beside the cut band over [`SOIL_BED_X_M`], the band beyond
    /// the profile at the ground height, and per run of the band a box up
    /// to the run's surface height, its top [`CUT_LAYER_M`] a
    /// [`SoilPart::CutFloor`] where the run is below the ground.
    pub fn boxes(&self) -> Vec<([f64; 3], [f64; 3], SoilPart)> {
        let (Some(first), Some(last)) = (self.runs.first(), self.runs.last()) else {
            return Vec::new();
        };
        let [xa, xb] = SOIL_BED_X_M;
        let bottom = self.ground_z_m - SOIL_BED_DEPTH_M;
        let top = self.ground_z_m;
        let half = 0.5 * self.band_width_m;
        let mut out = Vec::new();
        for (ya, yb) in [
            (-SOIL_BED_HALF_WIDTH_M, self.band_y_m - half),
            (self.band_y_m + half, SOIL_BED_HALF_WIDTH_M),
        ] {
            if yb > ya {
                out.push((
                    [0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (top + bottom)],
                    [xb - xa, yb - ya, top - bottom],
                    SoilPart::Flank,
                ));
            }
        }
        let y = self.band_y_m;
        let w = self.band_width_m;
        let slab = |x0: f64, x1: f64, z0: f64, z1: f64, part: SoilPart| {
            (
                [0.5 * (x0 + x1), y, 0.5 * (z0 + z1)],
                [x1 - x0, w, z1 - z0],
                part,
            )
        };
        for (x0, x1) in [(xa, first.0), (last.1, xb)] {
            if x1 > x0 {
                out.push(slab(x0, x1, bottom, top, SoilPart::Band));
            }
        }
        for &(x0, x1, z) in &self.runs {
            let z_top = z.min(top);
            if z_top >= top {
                out.push(slab(x0, x1, bottom, top, SoilPart::Band));
            } else if z_top > bottom {
                let floor = (z_top - CUT_LAYER_M).max(bottom);
                if floor > bottom {
                    out.push(slab(x0, x1, bottom, floor, SoilPart::Band));
                }
                out.push(slab(x0, x1, floor, z_top, SoilPart::CutFloor));
            }
        }
        out
    }
}
