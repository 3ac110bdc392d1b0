//! The soil the bucket digs: a terrain that remembers (a height map), the
//! cutting resistance from the fundamental earthmoving equation at the
//! depth below the current surface, the soil that enters the bucket and
//! spills from it, the pour out of it and the soil in the air, relaxation
//! to the angle of repose, and the mass ledger that ties them together.
//! Pure Rust: the twin hands it the bucket's pose each physics step and
//! applies the force it returns (`sim/twin.rs`); no MuJoCo in here.
//!
//! One step ([`Soil::step`]), in order:
//! 1. the resistance on the cutting edge from the terrain as it is
//!    ([`fee`]): depth below the surface just ahead of the edge, the
//!    bucket's rake, its width, the loose soil and the heap in front as
//!    surcharge;
//! 2. the cut: every cell of the bucket's band whose surface is above the
//!    bucket's outer profile is lowered to it ([`grid::Grid::take`]);
//! 3. the cut soil enters the bucket up to its heaped capacity
//!    ([`bucket`]); the rest is pushed ahead of the edge as a heap (its
//!    weight loads the failure wedge) and laid on the terrain ahead when the
//!    edge leaves the soil;
//! 4. soil above what the bucket holds at its attitude pours over the rim
//!    with a time constant (not while the mouth is in the soil: the soil
//!    in front holds the fill in) and flies ([`flight`]); landed soil lies
//!    loose on the terrain;
//! 5. relaxation of what changed ([`relax`]) at its period;
//! 6. the cycle's bookkeeping (dug, carried, spilled, dumped).
//!
//! Mass: `terrain + bucket + heap + in the air = initial` at every step
//! (the cut, the deposits and the pour move whole masses; relaxation moves
//! soil between cells).
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

pub mod bucket;
pub mod fee;
pub mod flight;
pub mod grid;
pub mod poly;
pub mod relax;

use bucket::{principal, BucketGeometry};
use fee::{resistance, WedgeSoil};
use flight::Flight;
use grid::Grid;
use poly::{Poly, MAX_VERTS};
use relax::{relax, RelaxParams};
use serde::{Deserialize, Serialize};

/// The soil's properties, resolved (angles in radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoilParams {
    /// Bank (in-situ) density [kg/m^3].
    pub density_kg_m3: f64,
    /// Swell factor: loose volume / bank volume [-] (>= 1).
    pub swell: f64,
    pub cohesion_pa: f64,
    pub adhesion_pa: f64,
    /// Internal friction, soil-steel friction [rad].
    pub friction_rad: f64,
    pub tool_friction_rad: f64,
    /// Angle of repose of loose soil; steepest bank wall that stands [rad].
    pub repose_rad: f64,
    pub wall_rad: f64,
    /// Surcharge on the soil surface from outside [Pa].
    pub surcharge_pa: f64,
    /// Speed over which the resistance builds up from standstill [m/s].
    pub velocity_scale_m_s: f64,
    /// Viscous resistance per metre of depth [N s/m^2].
    pub damping_n_s_m2: f64,
    /// Time constant of the pour over the rim [s].
    pub dump_time_constant_s: f64,
    /// Period of the relaxation [s].
    pub relax_period_s: f64,
}

impl SoilParams {
    pub fn loose_density_kg_m3(&self) -> f64 {
        self.density_kg_m3 / self.swell
    }
    fn bank_wedge(&self) -> WedgeSoil {
        WedgeSoil {
            density_kg_m3: self.density_kg_m3,
            cohesion_pa: self.cohesion_pa,
            adhesion_pa: self.adhesion_pa,
            phi_rad: self.friction_rad,
            delta_rad: self.tool_friction_rad,
        }
    }
    /// Loose soil: no cohesion or adhesion, its friction its repose angle.
    fn loose_wedge(&self) -> WedgeSoil {
        WedgeSoil {
            density_kg_m3: self.loose_density_kg_m3(),
            cohesion_pa: 0.0,
            adhesion_pa: 0.0,
            phi_rad: self.repose_rad,
            delta_rad: self.tool_friction_rad,
        }
    }
}

/// The ground before the run, z [m] as a function of (x, y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Surface {
    /// Level at `z_m`.
    Flat { z_m: f64 },
    /// A plane rising along +x at `slope_deg`, `z_m` high at `x0_m`.
    Slope { z_m: f64, x0_m: f64, slope_deg: f64 },
    /// A profile along x through `points` `[x, z]` (x increasing), linear
    /// between them and level beyond the ends; the same at every y.
    Profile { points: Vec<[f64; 2]> },
    /// Level ground at `z_m` with a trench `depth_m` deep over
    /// `x_m = [from, to]` and `width_m` wide centred on y = 0, vertical
    /// walls (the wall angle takes over once the soil is disturbed).
    Trench {
        z_m: f64,
        x_m: [f64; 2],
        width_m: f64,
        depth_m: f64,
    },
}

impl Default for Surface {
    fn default() -> Self {
        Surface::Flat { z_m: 0.0 }
    }
}

impl Surface {
    pub fn z(&self, x: f64, y: f64) -> f64 {
        match self {
            Surface::Flat { z_m } => *z_m,
            Surface::Slope {
                z_m,
                x0_m,
                slope_deg,
            } => z_m + (x - x0_m) * slope_deg.to_radians().tan(),
            Surface::Profile { points } => profile_z(points, x),
            Surface::Trench {
                z_m,
                x_m,
                width_m,
                depth_m,
            } => {
                if x >= x_m[0] && x <= x_m[1] && y.abs() <= 0.5 * width_m {
                    z_m - depth_m
                } else {
                    *z_m
                }
            }
        }
    }
}

fn profile_z(points: &[[f64; 2]], x: f64) -> f64 {
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return 0.0;
    };
    if x <= first[0] {
        return first[1];
    }
    if x >= last[0] {
        return last[1];
    }
    for w in points.windows(2) {
        if x <= w[1][0] {
            let s = (x - w[0][0]) / (w[1][0] - w[0][0]).max(1e-12);
            return w[0][1] + s * (w[1][1] - w[0][1]);
        }
    }
    last[1]
}

/// The grid: extent [m] and cell size [m], and the ground before the run.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainSpec {
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    pub cell_m: f64,
    pub initial: Surface,
}

/// A region and the plane the surface should have there (grading).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Height of the plane at `x_m[0]` [m].
    pub z_m: f64,
    /// Its slope along +x [deg].
    #[serde(default)]
    pub slope_deg: f64,
    /// The region [m].
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
}

impl Target {
    pub fn z(&self, x: f64) -> f64 {
        self.z_m + (x - self.x_m[0]) * self.slope_deg.to_radians().tan()
    }
}

/// The surface against a [`Target`] [m].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Deviation {
    pub cells: usize,
    /// Root mean square and largest absolute deviation of the surface from
    /// the target over the cells whose centre is in the region [m].
    pub rms_m: f64,
    pub max_abs_m: f64,
    /// Mean surface minus target [m] (> 0: soil left above it).
    pub mean_m: f64,
}

/// The bucket's pose at one instant: the bucket body's origin [m] and
/// rotation (world from body, row-major, MuJoCo's `xmat`), the cutting
/// edge's velocity [m/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BucketPose {
    pub origin: [f64; 3],
    pub rot: [f64; 9],
    pub tip_velocity: [f64; 3],
}

impl BucketPose {
    /// World (x, y, z) of the bucket-frame point (bx, 0, bz).
    #[inline]
    pub fn world(&self, p: [f64; 2]) -> [f64; 3] {
        let r = &self.rot;
        [
            self.origin[0] + r[0] * p[0] + r[2] * p[1],
            self.origin[1] + r[3] * p[0] + r[5] * p[1],
            self.origin[2] + r[6] * p[0] + r[8] * p[1],
        ]
    }
}

/// The fill as the payload body carries it: mass [kg], centre of mass in
/// the bucket frame [m], principal moments [kg m^2] and the rotation (w,
/// x, y, z) from the principal frame to the bucket frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Payload {
    pub mass_kg: f64,
    pub com_m: [f64; 3],
    pub principal_kg_m2: [f64; 3],
    pub quat_wxyz: [f64; 4],
}

/// What happened at the cutting edge this step (for the logs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EdgeState {
    /// Depth below the surface ahead [m] (0 out of the soil), of it in
    /// bank soil [m].
    pub depth_m: f64,
    pub bank_depth_m: f64,
    /// Rake the equation used [rad], failure angle of the top wedge [rad].
    pub rake_rad: f64,
    pub beta_rad: f64,
    /// The equation's resultant [N] and the force on the edge [N] (world).
    pub p_n: f64,
    pub force_n: [f64; 3],
    /// Soil cut this step [kg].
    pub cut_kg: f64,
}

/// One dig-carry-dump cycle: from the first cut with an empty bucket to
/// the next one (or the end of the run).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Cycle {
    pub start_s: f64,
    /// Soil taken out of the terrain [kg]: the largest net loss of the
    /// terrain's mass since the cycle began (soil cut again after it fell
    /// back counts once).
    pub dug_kg: f64,
    /// All soil the bucket cut, again-cut soil included [kg].
    pub cut_kg: f64,
    /// The terrain's mass when the cycle began [kg].
    pub terrain_start_kg: f64,
    /// The most soil the full bucket pushed ahead of it instead of taking
    /// (the heap in front) [kg].
    pub spill_kg: f64,
    /// Most soil in the bucket during the cycle [kg].
    pub payload_kg: f64,
    /// Soil poured out of the bucket [kg].
    pub dumped_kg: f64,
}

/// Mass ledger [kg]: at every step `terrain + bucket + heap + air = initial`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MassLedger {
    pub initial_kg: f64,
    pub terrain_kg: f64,
    pub bucket_kg: f64,
    pub heap_kg: f64,
    pub in_air_kg: f64,
    /// Soil the bucket cut out of the terrain over the run [kg].
    pub moved_kg: f64,
}

impl MassLedger {
    /// `(terrain + bucket + heap + air - initial) / moved`.
    pub fn balance_error(&self) -> f64 {
        (self.terrain_kg + self.bucket_kg + self.heap_kg + self.in_air_kg - self.initial_kg)
            / self.moved_kg.max(1e-12)
    }
}

/// The soil of one run.
#[derive(Debug, Clone)]
pub struct Soil {
    pub params: SoilParams,
    pub bucket: BucketGeometry,
    grid: Grid,
    relax: RelaxParams,
    gravity: f64,
    initial_kg: f64,
    /// Running total of the grid's mass [kg].
    terrain_kg: f64,
    bucket_kg: f64,
    heap_kg: f64,
    moved_kg: f64,
    flight: Flight,
    next_relax_s: f64,
    /// Horizontal direction of the cut (-1, +1) the heap was pushed in.
    heap_dir: f64,
    last_rim: Option<[f64; 3]>,
    last_tip: Option<[f64; 3]>,
    last_force: [f64; 3],
    /// Work the soil's force did on the bucket [J] (< 0: taken out).
    work_j: f64,
    edge: EdgeState,
    /// The cycles so far (the first `n_cycles`; the last takes in any
    /// beyond [`MAX_CYCLES`]).
    cycles: [Cycle; MAX_CYCLES],
    n_cycles: usize,
    /// The last attitude [rad] the holding was computed at and its result
    /// [kg]; the pour's share per step for a step [s].
    hold_cache: (f64, f64),
    pour_share: (f64, f64),
}

/// The rows a band covers: the first and last with the share of their
/// cells inside it (the rows between lie wholly inside).
#[derive(Debug, Clone, Copy)]
struct BandRows {
    j0: usize,
    j1: usize,
    first: f64,
    last: f64,
}

impl BandRows {
    #[inline]
    fn share(&self, j: usize) -> f64 {
        if j == self.j0 {
            self.first
        } else if j == self.j1 {
            self.last
        } else {
            1.0
        }
    }
}

/// The holding is computed again when the bucket has turned by this much
/// [rad] (0.05 deg: the hold changes by well under 0.1 % of the struck
/// capacity).
const HOLD_ANGLE_TOL_RAD: f64 = 1e-3;

/// Relaxation sweeps per call (what still moves waits for the next call).
const RELAX_SWEEPS: usize = 2;
/// Height excess below which relaxation moves nothing [m].
const RELAX_TOL_M: f64 = 1e-5;
/// A bucket holding less than this share of its rated heaped load counts
/// as empty (a new cycle starts at its next cut).
pub const EMPTY_SHARE: f64 = 0.02;

/// Free fall soil needs under the rim to pour out [m]: closer to the
/// ground, a pour heaps up to the rim at once (a loose cone of the stream's
/// 0.7 m width at 35 deg is about 0.25 m high; a tenth of a metre keeps the
/// rim from pouring onto the soil it is about to cut again).
pub const POUR_CLEARANCE_M: f64 = 0.1;

/// Cycles a run counts apart (a fixed table: the step allocates nothing);
/// any after these are counted into the last.
pub const MAX_CYCLES: usize = 256;

impl Soil {
    pub fn new(
        params: SoilParams,
        spec: &TerrainSpec,
        bucket: BucketGeometry,
        gravity: f64,
    ) -> Result<Soil, String> {
        let h = spec.cell_m;
        let nx = ((spec.x_m[1] - spec.x_m[0]) / h).round() as usize;
        let ny = ((spec.y_m[1] - spec.y_m[0]) / h).round() as usize;
        if nx < 3 || ny < 3 {
            return Err(format!(
                "the terrain grid needs at least 3 x 3 cells; {nx} x {ny}"
            ));
        }
        let grid = Grid::new(
            nx,
            ny,
            h,
            spec.x_m[0],
            spec.y_m[0],
            params.density_kg_m3,
            params.loose_density_kg_m3(),
            |x, y| spec.initial.z(x, y),
        );
        let initial_kg = grid.mass_kg();
        Ok(Soil {
            relax: RelaxParams {
                tan_repose: params.repose_rad.tan(),
                tan_wall: params.wall_rad.tan(),
                tol_m: RELAX_TOL_M,
                max_sweeps: RELAX_SWEEPS,
            },
            params,
            bucket,
            grid,
            gravity,
            initial_kg,
            terrain_kg: initial_kg,
            bucket_kg: 0.0,
            heap_kg: 0.0,
            moved_kg: 0.0,
            flight: Flight::default(),
            next_relax_s: 0.0,
            heap_dir: 0.0,
            last_rim: None,
            last_tip: None,
            last_force: [0.0; 3],
            work_j: 0.0,
            edge: EdgeState::default(),
            cycles: [Cycle::default(); MAX_CYCLES],
            n_cycles: 0,
            hold_cache: (f64::NAN, 0.0),
            pour_share: (f64::NAN, 0.0),
        })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// Soil in the bucket [kg].
    pub fn bucket_kg(&self) -> f64 {
        self.bucket_kg
    }
    pub fn heap_kg(&self) -> f64 {
        self.heap_kg
    }
    pub fn flight(&self) -> &Flight {
        &self.flight
    }
    pub fn edge(&self) -> &EdgeState {
        &self.edge
    }
    pub fn cycles(&self) -> &[Cycle] {
        &self.cycles[..self.n_cycles]
    }
    /// Work the soil took out of the bucket so far [J] (>= 0 for
    /// resistance): minus the work its force did on the cutting edge.
    pub fn work_taken_j(&self) -> f64 {
        -self.work_j
    }
    /// Rated heaped load [kg] (heaped capacity of loose soil).
    pub fn rated_kg(&self) -> f64 {
        self.bucket.heaped_m3 * self.params.loose_density_kg_m3()
    }

    /// The mass ledger, the terrain's mass summed afresh.
    pub fn ledger(&self) -> MassLedger {
        MassLedger {
            initial_kg: self.initial_kg,
            terrain_kg: self.grid.mass_kg(),
            bucket_kg: self.bucket_kg,
            heap_kg: self.heap_kg,
            in_air_kg: self.flight.mass_kg(),
            moved_kg: self.moved_kg,
        }
    }

    /// The fill as a rigid body in the bucket.
    pub fn payload(&self) -> Payload {
        let m = self.bucket_kg;
        if !(m > 0.0) {
            return Payload::default();
        }
        let f = self.bucket.fill_at(m / self.params.loose_density_kg_m3());
        let (principal_kg_m2, quat_wxyz) = principal(m, f.inertia_per_kg);
        Payload {
            mass_kg: m,
            com_m: [f.com[0], 0.0, f.com[1]],
            principal_kg_m2,
            quat_wxyz,
        }
    }

    /// The surface against `target`.
    pub fn deviation(&self, target: &Target) -> Deviation {
        let g = &self.grid;
        let (mut n, mut sum, mut sum2, mut worst) = (0usize, 0.0, 0.0, 0.0f64);
        for j in 0..g.ny {
            let y = g.yc(j);
            if y < target.y_m[0] || y > target.y_m[1] {
                continue;
            }
            for i in 0..g.nx {
                let x = g.xc(i);
                if x < target.x_m[0] || x > target.x_m[1] {
                    continue;
                }
                let e = g.surface(g.idx(i, j)) - target.z(x);
                n += 1;
                sum += e;
                sum2 += e * e;
                worst = worst.max(e.abs());
            }
        }
        if n == 0 {
            return Deviation::default();
        }
        Deviation {
            cells: n,
            rms_m: (sum2 / n as f64).sqrt(),
            max_abs_m: worst,
            mean_m: sum / n as f64,
        }
    }

    /// The grid rows of the band of `width` centred on `y`.
    fn band_rows(&self, y: f64, width: f64) -> BandRows {
        let g = &self.grid;
        let (lo, hi) = (y - 0.5 * width, y + 0.5 * width);
        let (j0, j1) = (g.row(lo), g.row(hi - 1e-12));
        let share = |j: usize| {
            let (a, b) = (g.y0 + j as f64 * g.h, g.y0 + (j + 1) as f64 * g.h);
            ((hi.min(b) - lo.max(a)) / g.h).clamp(0.0, 1.0)
        };
        BandRows {
            j0,
            j1,
            first: share(j0),
            last: share(j1),
        }
    }

    /// Rows of the band of `width` centred on `y` on a grid with rows from
    /// `y0` of `h`, `ny` of them, with the share of each row's cell inside
    /// the band: calls `f(j, share)`.
    #[inline]
    fn band(y0: f64, h: f64, ny: usize, y: f64, width: f64, mut f: impl FnMut(usize, f64)) {
        let (lo, hi) = (y - 0.5 * width, y + 0.5 * width);
        if hi <= y0 || lo >= y0 + ny as f64 * h {
            return;
        }
        let row = |v: f64| (((v - y0) / h).floor().max(0.0) as usize).min(ny - 1);
        for j in row(lo)..=row(hi - 1e-12) {
            let (a, b) = (y0 + j as f64 * h, y0 + (j + 1) as f64 * h);
            let share = (hi.min(b) - lo.max(a)) / h;
            if share > 1e-9 {
                f(j, share.min(1.0));
            }
        }
    }

    /// Lay `mass_kg` of loose soil on the column under `x` across the band
    /// of `width` at `y` (each cell by its share of the band; the nearest
    /// row if the band is off the grid).
    fn deposit(&mut self, x: f64, y: f64, width: f64, mass_kg: f64) {
        if !(mass_kg > 0.0) {
            return;
        }
        let gr = &mut self.grid;
        let (i, y0, h, ny, nx) = (gr.col(x), gr.y0, gr.h, gr.ny, gr.nx);
        let mut total_share = 0.0;
        Self::band(y0, h, ny, y, width, |_, s| total_share += s);
        let volume = mass_kg / gr.rho_loose;
        if total_share <= 0.0 {
            let j = gr.row(y);
            let k = gr.idx(i, j);
            gr.add_loose(k, volume);
            gr.touch(i, i, j, j);
        } else {
            let (mut j0, mut j1) = (usize::MAX, 0);
            Self::band(y0, h, ny, y, width, |j, s| {
                gr.add_loose(j * nx + i, volume * s / total_share);
                j0 = j0.min(j);
                j1 = j1.max(j);
            });
            gr.touch(i, i, j0, j1);
        }
        self.terrain_kg += mass_kg;
    }

    /// One physics step at time `t` over `dt` with the bucket at `pose`:
    /// the force [N] (world) on the cutting edge, applied over the step.
    pub fn step(&mut self, t: f64, dt: f64, pose: &BucketPose) -> [f64; 3] {
        let p = self.params;
        let g = self.gravity;
        // The profiles in the world (x, z), and the band's centre y.
        let mut outer = [[0.0; 2]; MAX_VERTS];
        let no = self.bucket.outer.n;
        let (mut zmin, mut xmin, mut xmax) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for (k, q) in self.bucket.outer.points().iter().enumerate() {
            let w = pose.world(*q);
            outer[k] = [w[0], w[2]];
            zmin = zmin.min(w[2]);
            xmin = xmin.min(w[0]);
            xmax = xmax.max(w[0]);
        }
        let tip = pose.world(self.bucket.outer.p[0]);
        let mut inner = Poly::default();
        for q in self.bucket.inner.points() {
            let w = pose.world(*q);
            inner.push([w[0], w[2]]);
        }
        let y_c = tip[1];
        let width = self.bucket.cut_width_m;

        // The work of last step's force over the edge's displacement.
        if let Some(prev) = self.last_tip {
            let f = self.last_force;
            self.work_j +=
                f[0] * (tip[0] - prev[0]) + f[1] * (tip[1] - prev[1]) + f[2] * (tip[2] - prev[2]);
        }
        self.last_tip = Some(tip);

        // 1. The resistance.
        let v = pose.tip_velocity;
        let lip_x = inner.p[inner.n - 1][0];
        let opening_dir = if (lip_x - inner.p[0][0]).abs() > 1e-9 {
            (lip_x - inner.p[0][0]).signum()
        } else {
            -1.0
        };
        let dir = if v[0].abs() > p.velocity_scale_m_s {
            v[0].signum()
        } else {
            opening_dir
        };
        let on_grid = tip[0] >= self.grid.x0
            && tip[0] < self.grid.x1()
            && y_c >= self.grid.y0
            && y_c < self.grid.y1();
        let (force, depth) = if on_grid {
            self.resistance(&inner, tip, v, dir, width)
        } else {
            self.edge = EdgeState::default();
            ([0.0; 3], 0.0)
        };
        self.last_force = force;

        // 2. The cut.
        let mut cut_kg = 0.0;
        let (i0, i1) = (self.grid.col(xmin), self.grid.col(xmax));
        if zmin < self.grid.max_over(i0, i1) {
            let rows = self.band_rows(y_c, width);
            let nx = self.grid.nx;
            let (mut vb, mut vl) = (0.0, 0.0);
            let (mut ti0, mut ti1) = (usize::MAX, 0);
            for i in i0..=i1 {
                let xc = self.grid.xc(i);
                let bound = self.grid.col_max[i];
                if xc < xmin || xc > xmax || bound <= zmin {
                    continue;
                }
                let Some(z_env) = poly::chain_low_at(&outer[..no], xc) else {
                    continue;
                };
                if z_env >= bound {
                    continue;
                }
                let g = &mut self.grid;
                let mut touched = false;
                for j in rows.j0..=rows.j1 {
                    let k = j * nx + i;
                    let top = g.bank[k] + g.loose[k];
                    if top <= z_env {
                        continue;
                    }
                    let share = rows.share(j);
                    let to = if share >= 1.0 {
                        z_env
                    } else {
                        z_env + (1.0 - share) * (top - z_env)
                    };
                    let (b, l) = g.take(k, to);
                    vb += b;
                    vl += l;
                    touched = true;
                }
                if touched {
                    ti0 = ti0.min(i);
                    ti1 = ti1.max(i);
                }
            }
            if ti0 != usize::MAX {
                self.grid.touch(ti0, ti1, rows.j0, rows.j1);
                cut_kg = vb * self.grid.rho_bank + vl * self.grid.rho_loose;
            }
        }
        self.edge.cut_kg = cut_kg;

        // 3. Into the bucket up to its heaped capacity; the rest ahead.
        let was_empty = self.bucket_kg < EMPTY_SHARE * self.rated_kg();
        if cut_kg > 0.0 {
            self.terrain_kg -= cut_kg;
            self.moved_kg += cut_kg;
            let room = (self.rated_kg() - self.bucket_kg).max(0.0);
            let into = cut_kg.min(room);
            self.bucket_kg += into;
            let spill = cut_kg - into;
            if spill > 0.0 {
                self.heap_kg += spill;
            }
            self.count_cut(t, cut_kg, was_empty);
        }
        // The heap stays in front of the edge while it is in the soil (it
        // goes where the edge goes) and is laid down in front of the bucket
        // (beyond its profile, where the bucket does not cut it again at
        // once) when the edge leaves.
        if self.heap_kg > 0.0 {
            self.heap_dir = dir;
            if depth <= 0.0 {
                let front = if dir < 0.0 { xmin } else { xmax };
                let m = self.heap_kg;
                self.heap_kg = 0.0;
                self.deposit(front + dir * 0.5 * self.grid.h, y_c, width, m);
            }
        }
        let (heap_kg, terrain_kg) = (self.heap_kg, self.terrain_kg);
        if let Some(c) = self.current_cycle() {
            c.spill_kg = c.spill_kg.max(heap_kg);
            c.dug_kg = c.dug_kg.max(c.terrain_start_kg - terrain_kg);
        }

        // 4. The pour over the rim.
        let rim = {
            let (a, b) = (
                self.bucket.inner.p[0],
                self.bucket.inner.p[self.bucket.inner.n - 1],
            );
            let (wa, wb) = (pose.world(a), pose.world(b));
            if wa[2] <= wb[2] {
                wa
            } else {
                wb
            }
        };
        let rim_vel = match self.last_rim {
            Some(r) if dt > 0.0 => [
                (rim[0] - r[0]) / dt,
                (rim[1] - r[1]) / dt,
                (rim[2] - r[2]) / dt,
            ],
            _ => [0.0; 3],
        };
        self.last_rim = Some(rim);
        // While the mouth is in the soil or just above it (the rim's lower
        // end less than `POUR_CLEARANCE_M` above the surface there or just
        // ahead), the soil in front holds the fill in: what would pour out
        // would heap up to the rim at once.
        let ground = self
            .grid
            .surface_at(rim[0], rim[1])
            .max(self.grid.surface_at(rim[0] + dir * self.grid.h, rim[1]));
        let mouth_buried = rim[2] < ground + POUR_CLEARANCE_M;
        if self.bucket_kg > 0.0 && !mouth_buried {
            // What the bucket holds depends on its attitude only (its
            // rotation in the plane): kept while that turns less than
            // `HOLD_ANGLE_TOL_RAD`.
            let angle = pose.rot[6].atan2(pose.rot[0]);
            if !((angle - self.hold_cache.0).abs() < HOLD_ANGLE_TOL_RAD) {
                self.hold_cache = (
                    angle,
                    self.bucket.hold_m3(&inner, p.repose_rad) * self.grid.rho_loose,
                );
            }
            let hold_kg = self.hold_cache.1;
            if self.bucket_kg > hold_kg {
                if dt != self.pour_share.0 {
                    self.pour_share = (dt, 1.0 - (-dt / p.dump_time_constant_s).exp());
                }
                let out = (self.bucket_kg - hold_kg) * self.pour_share.1;
                self.bucket_kg -= out;
                self.flight.pour(t, out, rim, rim_vel);
                if let Some(c) = self.current_cycle() {
                    c.dumped_kg += out;
                }
            }
        }
        let grid = &self.grid;
        self.flight
            .launch(t, g, false, |x, y| grid.surface_at(x, y));
        while let Some(parcel) = self.flight.landed(t) {
            self.deposit(
                parcel.x,
                parcel.y,
                self.bucket.inner_width_m,
                parcel.mass_kg,
            );
        }
        let bucket_kg = self.bucket_kg;
        if let Some(c) = self.current_cycle() {
            c.payload_kg = c.payload_kg.max(bucket_kg);
        }

        // 5. Relaxation.
        if t + 1e-12 >= self.next_relax_s {
            relax(&mut self.grid, &self.relax);
            self.next_relax_s = t + p.relax_period_s;
        }
        force
    }

    fn current_cycle(&mut self) -> Option<&mut Cycle> {
        self.n_cycles.checked_sub(1).map(|k| &mut self.cycles[k])
    }

    fn count_cut(&mut self, t: f64, cut_kg: f64, was_empty: bool) {
        let empty_kg = EMPTY_SHARE * self.rated_kg();
        let new = match self.cycles().last() {
            None => true,
            Some(c) => was_empty && c.payload_kg >= empty_kg,
        };
        if new && self.n_cycles < MAX_CYCLES {
            self.cycles[self.n_cycles] = Cycle {
                start_s: t,
                // Before this step's cut.
                terrain_start_kg: self.terrain_kg + cut_kg,
                ..Cycle::default()
            };
            self.n_cycles += 1;
        }
        if let Some(c) = self.current_cycle() {
            c.cut_kg += cut_kg;
        }
    }

    /// The resistance on the edge at `tip` moving at `v` with the cut
    /// going in `dir` (-1 or +1 along x), and the depth [m].
    fn resistance(
        &mut self,
        inner: &Poly,
        tip: [f64; 3],
        v: [f64; 3],
        dir: f64,
        width: f64,
    ) -> ([f64; 3], f64) {
        let p = self.params;
        let g = self.gravity;
        let gr = &self.grid;
        // The uncut soil just ahead of the edge.
        let k = gr.idx(gr.col(tip[0] + dir * gr.h), gr.row(tip[1]));
        let surface = gr.surface(k);
        let depth = surface - tip[2];
        if depth <= 0.0 {
            self.edge = EdgeState::default();
            return ([0.0; 3], 0.0);
        }
        let bank_depth = (gr.bank[k] - tip[2]).clamp(0.0, depth);
        let loose_depth = depth - bank_depth;
        // Rake: the chord from the edge to where the inside of the bucket
        // rises `depth` above it (the equivalent flat blade of a curved
        // one), from the horizontal on the side away from the cut.
        let target = tip[2] + depth;
        let mut reach = inner.p[0];
        let mut found = false;
        for w in inner.points().windows(2) {
            if w[1][1] >= target {
                let s = ((target - w[0][1]) / (w[1][1] - w[0][1]).max(1e-12)).clamp(0.0, 1.0);
                reach = [w[0][0] + s * (w[1][0] - w[0][0]), target];
                found = true;
                break;
            }
            if w[1][1] > reach[1] {
                reach = w[1];
            }
        }
        if !found && reach[1] <= inner.p[0][1] {
            reach = [inner.p[0][0] - dir * 1.0, inner.p[0][1] + 1.0];
        }
        let chord = [reach[0] - inner.p[0][0], reach[1] - inner.p[0][1]];
        let rake = chord[1].atan2(-dir * chord[0]);
        // The bank wedge under the loose layer (its weight a surcharge), the
        // loose layer's own wedge above it, the heap on the top one.
        let q_ext = p.surcharge_pa;
        let bank = resistance(
            &p.bank_wedge(),
            rake,
            bank_depth,
            width,
            q_ext + self.grid.rho_loose * g * loose_depth,
            g,
        );
        let loose = resistance(&p.loose_wedge(), rake, loose_depth, width, q_ext, g);
        let top = if loose_depth > 0.0 { loose } else { bank };
        let heap_n = if top.d_factor > 0.0 {
            self.heap_kg * g / top.d_factor
        } else {
            0.0
        };
        let p_n = bank.p_n + loose.p_n + heap_n;
        let (lo, hi) = fee::rake_limits(&p.bank_wedge());
        let rho = rake.clamp(lo, hi);
        let (s, c) = (rho + p.tool_friction_rad).sin_cos();
        let (draft, down) = (p_n * s, p_n * c);
        let speed2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        let scale = 1.0 / (speed2 + p.velocity_scale_m_s * p.velocity_scale_m_s).sqrt();
        let mut f = [0.0; 3];
        for k in 0..3 {
            f[k] = -draft * v[k] * scale - p.damping_n_s_m2 * depth * v[k];
        }
        f[2] -= down * v[0].abs() * scale;
        self.edge = EdgeState {
            depth_m: depth,
            bank_depth_m: bank_depth,
            rake_rad: rho,
            beta_rad: top.beta_rad,
            p_n,
            force_n: f,
            cut_kg: 0.0,
        };
        (f, depth)
    }
}
