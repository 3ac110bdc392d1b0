//! The height map: a regular grid of square cells over the ground, each
//! with a bank (in-situ) soil surface and a layer of loose soil on top of
//! it (spilled, dumped or slumped soil: the bank density divided by the
//! swell factor, no cohesion). Heights are world z [m].
//!
//! Cell `(i, j)` covers `[x0 + i h, x0 + (i + 1) h) x [y0 + j h, y0 + (j + 1) h)`;
//! storage is row-major in y (`j * nx + i`). Every change goes through
//! [`Grid::take`], [`Grid::add_loose`] or the relaxation (`relax.rs`), which
//! move whole volumes: the soil's mass on the grid only changes by what
//! they report.

/// An axis-aligned block of cells `[i0, i1] x [j0, j1]` (inclusive), or none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellBox {
    pub i0: usize,
    pub i1: usize,
    pub j0: usize,
    pub j1: usize,
}

#[derive(Debug, Clone)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    /// Cell side [m].
    pub h: f64,
    /// The grid's corner (x, y) [m].
    pub x0: f64,
    pub y0: f64,
    /// Bank surface [m].
    pub bank: Vec<f64>,
    /// Loose layer thickness [m] (>= 0).
    pub loose: Vec<f64>,
    /// Bank density and loose density [kg/m^3].
    pub rho_bank: f64,
    pub rho_loose: f64,
    /// A level below every bank surface the run can make (the initial
    /// lowest minus 10 m; the front reaches about 2.2 m below its ground):
    /// the bank mass is `rho_bank A sum(bank - datum)`.
    pub datum: f64,
    /// Per column, an upper bound of its cells' surface heights (raised by
    /// every deposit and by relaxation; a cut leaves it): a bucket above a
    /// column's bound cannot touch that column.
    pub col_max: Vec<f64>,
    /// Counts every change (pictures redraw when it moves).
    pub revision: u64,
    /// Cells changed since the relaxation last looked (None: none).
    pub dirty: Option<CellBox>,
}

impl Grid {
    /// A grid over `[x0, x0 + nx h) x [y0, y0 + ny h)` with bank surface
    /// `surface(x, y)` at each cell centre and no loose soil.
    #[allow(clippy::too_many_arguments)] // the grid's extent, cell, densities and surface, all needed
    pub fn new(
        nx: usize,
        ny: usize,
        h: f64,
        x0: f64,
        y0: f64,
        rho_bank: f64,
        rho_loose: f64,
        surface: impl Fn(f64, f64) -> f64,
    ) -> Grid {
        let mut bank = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                bank.push(surface(
                    x0 + (i as f64 + 0.5) * h,
                    y0 + (j as f64 + 0.5) * h,
                ));
            }
        }
        let lo = bank.iter().cloned().fold(f64::INFINITY, f64::min);
        let col_max = (0..nx)
            .map(|i| {
                (0..ny)
                    .map(|j| bank[j * nx + i])
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        Grid {
            nx,
            ny,
            h,
            x0,
            y0,
            loose: vec![0.0; nx * ny],
            bank,
            rho_bank,
            rho_loose,
            datum: lo - 10.0,
            col_max,
            revision: 0,
            dirty: None,
        }
    }

    #[inline]
    pub fn idx(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }
    /// Cell area [m^2].
    #[inline]
    pub fn area(&self) -> f64 {
        self.h * self.h
    }
    /// Centre x of column i, centre y of row j [m].
    #[inline]
    pub fn xc(&self, i: usize) -> f64 {
        self.x0 + (i as f64 + 0.5) * self.h
    }
    #[inline]
    pub fn yc(&self, j: usize) -> f64 {
        self.y0 + (j as f64 + 0.5) * self.h
    }
    /// Column of x and row of y, clamped into the grid.
    #[inline]
    pub fn col(&self, x: f64) -> usize {
        let k = ((x - self.x0) / self.h).floor();
        if k.is_nan() || k < 0.0 {
            0
        } else {
            (k as usize).min(self.nx - 1)
        }
    }
    #[inline]
    pub fn row(&self, y: f64) -> usize {
        let k = ((y - self.y0) / self.h).floor();
        if k.is_nan() || k < 0.0 {
            0
        } else {
            (k as usize).min(self.ny - 1)
        }
    }
    /// x extent [m].
    pub fn x1(&self) -> f64 {
        self.x0 + self.nx as f64 * self.h
    }
    pub fn y1(&self) -> f64 {
        self.y0 + self.ny as f64 * self.h
    }

    /// Surface height (bank + loose) of cell k [m].
    #[inline]
    pub fn surface(&self, k: usize) -> f64 {
        self.bank[k] + self.loose[k]
    }
    /// Surface height of the cell under (x, y) (clamped into the grid).
    #[inline]
    pub fn surface_at(&self, x: f64, y: f64) -> f64 {
        self.surface(self.idx(self.col(x), self.row(y)))
    }

    /// Lower cell k's surface to `z` if it is above: the loose layer goes
    /// first. Returns the (bank, loose) volumes removed [m^3].
    #[inline]
    pub fn take(&mut self, k: usize, z: f64) -> (f64, f64) {
        let top = self.bank[k] + self.loose[k];
        if top <= z {
            return (0.0, 0.0);
        }
        let a = self.area();
        let cut_loose;
        let mut cut_bank = 0.0;
        if z >= self.bank[k] {
            // Only loose soil above z.
            let l = self.loose[k];
            let keep = z - self.bank[k];
            cut_loose = l - keep;
            self.loose[k] = keep;
        } else {
            cut_loose = self.loose[k];
            self.loose[k] = 0.0;
            cut_bank = self.bank[k] - z;
            self.bank[k] = z;
        }
        (cut_bank * a, cut_loose * a)
    }

    /// Put `volume_m3` of loose soil on cell k.
    #[inline]
    pub fn add_loose(&mut self, k: usize, volume_m3: f64) {
        self.loose[k] += volume_m3 / self.area();
        self.raised(k);
    }

    /// Cell k's surface may have risen: keep its column's bound.
    #[inline]
    pub fn raised(&mut self, k: usize) {
        let s = self.bank[k] + self.loose[k];
        let c = &mut self.col_max[k % self.nx];
        if s > *c {
            *c = s;
        }
    }

    /// The largest column bound over columns `i0..=i1`.
    #[inline]
    pub fn max_over(&self, i0: usize, i1: usize) -> f64 {
        self.col_max[i0..=i1]
            .iter()
            .cloned()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Mark the cells `[i0, i1] x [j0, j1]` as changed.
    #[inline]
    pub fn touch(&mut self, i0: usize, i1: usize, j0: usize, j1: usize) {
        self.revision = self.revision.wrapping_add(1);
        self.dirty = Some(match self.dirty {
            None => CellBox { i0, i1, j0, j1 },
            Some(b) => CellBox {
                i0: b.i0.min(i0),
                i1: b.i1.max(i1),
                j0: b.j0.min(j0),
                j1: b.j1.max(j1),
            },
        });
    }

    /// The soil's mass on the grid [kg], summed afresh (the run keeps a
    /// running total; this is its check).
    pub fn mass_kg(&self) -> f64 {
        let a = self.area();
        let bank: f64 = self.bank.iter().map(|z| z - self.datum).sum();
        let loose: f64 = self.loose.iter().sum();
        a * (self.rho_bank * bank + self.rho_loose * loose)
    }
}
