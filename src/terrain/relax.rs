//! Relaxation to the angle of repose: a cellular automaton on the height
//! map (as in soil_dynamics_cpp and the sand-pile models it follows).
//!
//! Each neighbouring pair of cells (the four axis and four diagonal
//! neighbours, at `h` and `h sqrt 2`) is checked in place (Gauss-Seidel):
//! - loose soil on the higher cell slides down while the surface between
//!   the two is steeper than the repose angle: half the excess height goes
//!   over (the pair alone would then lie exactly at repose), at most the
//!   loose layer there is;
//! - a bank wall steeper than the wall angle (the steepest cut that stands
//!   in this soil) collapses: the excess bank soil becomes loose soil at
//!   its foot (the same mass, its volume times the swell factor), which
//!   then slides at the repose angle.
//!
//! Only the cells changed since the last pass (and their neighbours) are
//! visited, a few sweeps per call; what still moves is visited at the next
//! call. Every move is a pair transfer: the soil's mass is unchanged.

use super::grid::{CellBox, Grid};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxParams {
    /// tan of the loose soil's angle of repose.
    pub tan_repose: f64,
    /// tan of the steepest bank wall that stands (>= the repose angle).
    pub tan_wall: f64,
    /// Height excess below which nothing moves [m].
    pub tol_m: f64,
    /// Sweeps per call.
    pub max_sweeps: usize,
}

/// Relax the grid's changed cells; returns the sweeps that moved soil.
pub fn relax(g: &mut Grid, p: &RelaxParams) -> usize {
    let mut moved_sweeps = 0;
    for _ in 0..p.max_sweeps {
        let Some(b) = g.dirty.take() else {
            break;
        };
        let b = CellBox {
            i0: b.i0.saturating_sub(1),
            i1: (b.i1 + 1).min(g.nx - 1),
            j0: b.j0.saturating_sub(1),
            j1: (b.j1 + 1).min(g.ny - 1),
        };
        match sweep(g, b, p) {
            Some(changed) => {
                g.dirty = Some(changed);
                g.revision = g.revision.wrapping_add(1);
                moved_sweeps += 1;
            }
            None => break,
        }
    }
    moved_sweeps
}

/// One pass over the pairs with a cell in `b`; the box of the cells that
/// changed, if any.
fn sweep(g: &mut Grid, b: CellBox, p: &RelaxParams) -> Option<CellBox> {
    let h = g.h;
    let diag = h * std::f64::consts::SQRT_2;
    let swell = g.rho_bank / g.rho_loose;
    let (nx, ny) = (g.nx, g.ny);
    let mut changed: Option<CellBox> = None;
    let mut mark = |i: usize, j: usize| {
        changed = Some(match changed {
            None => CellBox {
                i0: i,
                i1: i,
                j0: j,
                j1: j,
            },
            Some(c) => CellBox {
                i0: c.i0.min(i),
                i1: c.i1.max(i),
                j0: c.j0.min(j),
                j1: c.j1.max(j),
            },
        })
    };
    for j in b.j0..=b.j1 {
        for i in b.i0..=b.i1 {
            let a = j * nx + i;
            // (di, dj, distance): right, up, up-right, up-left.
            if i + 1 < nx && pair(g, a, a + 1, h, p, swell) {
                mark(i, j);
                mark(i + 1, j);
            }
            if j + 1 < ny {
                if pair(g, a, a + nx, h, p, swell) {
                    mark(i, j);
                    mark(i, j + 1);
                }
                if i + 1 < nx && pair(g, a, a + nx + 1, diag, p, swell) {
                    mark(i, j);
                    mark(i + 1, j + 1);
                }
                if i > 0 && pair(g, a, a + nx - 1, diag, p, swell) {
                    mark(i, j);
                    mark(i - 1, j + 1);
                }
            }
        }
    }
    changed
}

/// Settle one pair of cells `dist` apart; true if soil moved.
#[inline]
fn pair(g: &mut Grid, a: usize, b: usize, dist: f64, p: &RelaxParams, swell: f64) -> bool {
    let (sa, sb) = (g.bank[a] + g.loose[a], g.bank[b] + g.loose[b]);
    let (hi, lo, diff) = if sa >= sb {
        (a, b, sa - sb)
    } else {
        (b, a, sb - sa)
    };
    let lim_loose = dist * p.tan_repose;
    let lim_wall = dist * p.tan_wall;
    if diff <= lim_loose + p.tol_m {
        return false;
    }
    let mut moved = false;
    if g.loose[hi] > 0.0 {
        let e = (0.5 * (diff - lim_loose)).min(g.loose[hi]);
        g.loose[hi] -= e;
        g.loose[lo] += e;
        g.raised(lo);
        moved = true;
    }
    let wall = g.bank[hi] - (g.bank[lo] + g.loose[lo]);
    if wall > lim_wall + p.tol_m {
        let e = (wall - lim_wall) / (1.0 + swell);
        g.bank[hi] -= e;
        g.loose[lo] += swell * e;
        g.raised(lo);
        moved = true;
    }
    moved
}

/// The steepest slope between neighbouring cells whose higher cell's top
/// is loose soil, and the steepest bank wall [tan], over the whole grid
/// (for checks).
pub fn steepest(g: &Grid) -> (f64, f64) {
    let (mut loose, mut wall) = (0.0f64, 0.0f64);
    let h = g.h;
    let diag = h * std::f64::consts::SQRT_2;
    for j in 0..g.ny {
        for i in 0..g.nx {
            let a = g.idx(i, j);
            let mut check = |b: usize, dist: f64| {
                let (sa, sb) = (g.surface(a), g.surface(b));
                let (hi, lo, diff) = if sa >= sb {
                    (a, b, sa - sb)
                } else {
                    (b, a, sb - sa)
                };
                if g.loose[hi] > 1e-9 {
                    loose = loose.max(diff / dist);
                }
                wall = wall.max((g.bank[hi] - g.surface(lo)) / dist);
            };
            if i + 1 < g.nx {
                check(a + 1, h);
            }
            if j + 1 < g.ny {
                check(a + g.nx, h);
                if i + 1 < g.nx {
                    check(a + g.nx + 1, diag);
                }
                if i > 0 {
                    check(a + g.nx - 1, diag);
                }
            }
        }
    }
    (loose, wall)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> RelaxParams {
        RelaxParams {
            tan_repose: 35f64.to_radians().tan(),
            tan_wall: 70f64.to_radians().tan(),
            tol_m: 1e-6,
            max_sweeps: 10_000,
        }
    }

    /// A tall column of loose soil on flat ground spreads into a cone no
    /// steeper than the repose angle, and the mass stays.
    #[test]
    fn a_loose_pile_settles_at_repose_with_its_mass() {
        let mut g = Grid::new(41, 41, 0.05, 0.0, 0.0, 1700.0, 1700.0 / 1.25, |_, _| 0.0);
        let m0 = g.mass_kg();
        let k = g.idx(20, 20);
        g.add_loose(k, 0.05);
        g.touch(20, 20, 20, 20);
        let m1 = g.mass_kg();
        assert!((m1 - m0 - 0.05 * g.rho_loose).abs() < 1e-9 * m1);
        relax(&mut g, &params());
        let (loose, _) = steepest(&g);
        assert!(
            loose <= params().tan_repose + 2e-6 / 0.05,
            "steepest loose slope {} deg",
            loose.atan().to_degrees()
        );
        assert!((g.mass_kg() - m1).abs() < 1e-9 * m1);
        // It spread: the peak is far lower than the 20 m column it was.
        assert!(g.surface(k) < 0.5, "{}", g.surface(k));
    }

    /// A vertical bank wall higher than the wall angle allows collapses to
    /// it; the collapsed soil lies loose at the foot; mass is kept.
    #[test]
    fn a_vertical_wall_collapses_to_the_wall_angle() {
        let mut g = Grid::new(30, 5, 0.05, 0.0, 0.0, 1700.0, 1700.0 / 1.25, |x, _| {
            if x < 0.75 {
                0.0
            } else {
                -0.6
            }
        });
        let m0 = g.mass_kg();
        g.touch(0, 29, 0, 4);
        relax(&mut g, &params());
        let (loose, wall) = steepest(&g);
        let p = params();
        assert!(
            wall <= p.tan_wall + 2e-6 / 0.05,
            "wall {} deg",
            wall.atan().to_degrees()
        );
        assert!(
            loose <= p.tan_repose + 2e-6 / 0.05,
            "loose {} deg",
            loose.atan().to_degrees()
        );
        assert!((g.mass_kg() - m0).abs() < 1e-9 * m0);
        assert!(g.loose.iter().sum::<f64>() > 0.0);
    }

    /// Nothing moves on ground already within both angles.
    #[test]
    fn gentle_ground_stays() {
        let mut g = Grid::new(20, 20, 0.05, 0.0, 0.0, 1700.0, 1360.0, |x, y| {
            0.1 * x + 0.05 * y
        });
        let before = g.bank.clone();
        g.touch(0, 19, 0, 19);
        assert_eq!(relax(&mut g, &params()), 0);
        assert_eq!(g.bank, before);
    }
}
