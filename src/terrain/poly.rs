//! Small polygons in a plane (x, z) with a fixed capacity (no allocation):
//! area and moments, clipping by a half-plane, the lower envelope at a
//! vertical line.

/// Most vertices a polygon here has (a bucket profile of up to 8 plates
/// clipped once).
pub const MAX_VERTS: usize = 12;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Poly {
    pub n: usize,
    pub p: [[f64; 2]; MAX_VERTS],
}

impl Default for Poly {
    fn default() -> Self {
        Poly {
            n: 0,
            p: [[0.0; 2]; MAX_VERTS],
        }
    }
}

/// Area and moments of a region about the origin: `a = int dA`,
/// `sx = int x dA`, `sz = int z dA`, `xx = int x^2 dA`, `zz = int z^2 dA`,
/// `xz = int x z dA`. They add for disjoint regions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    pub a: f64,
    pub sx: f64,
    pub sz: f64,
    pub xx: f64,
    pub zz: f64,
    pub xz: f64,
}

impl std::ops::Add for Moments {
    type Output = Moments;
    fn add(self, o: Moments) -> Moments {
        Moments {
            a: self.a + o.a,
            sx: self.sx + o.sx,
            sz: self.sz + o.sz,
            xx: self.xx + o.xx,
            zz: self.zz + o.zz,
            xz: self.xz + o.xz,
        }
    }
}

impl Moments {
    /// Centroid (x, z).
    pub fn centroid(&self) -> [f64; 2] {
        if self.a.abs() < 1e-300 {
            return [0.0; 2];
        }
        [self.sx / self.a, self.sz / self.a]
    }
    /// Second moments about the centroid per unit area: (xx, zz, xz).
    pub fn central_per_area(&self) -> [f64; 3] {
        if self.a.abs() < 1e-300 {
            return [0.0; 3];
        }
        let [cx, cz] = self.centroid();
        [
            self.xx / self.a - cx * cx,
            self.zz / self.a - cz * cz,
            self.xz / self.a - cx * cz,
        ]
    }
}

impl Poly {
    pub fn from_slice(pts: &[[f64; 2]]) -> Poly {
        let mut p = Poly::default();
        for &q in pts.iter().take(MAX_VERTS) {
            p.push(q);
        }
        p
    }
    #[inline]
    pub fn push(&mut self, q: [f64; 2]) {
        if self.n < MAX_VERTS {
            self.p[self.n] = q;
            self.n += 1;
        }
    }
    pub fn points(&self) -> &[[f64; 2]] {
        &self.p[..self.n]
    }

    /// Signed area (> 0 counterclockwise in (x, z)).
    pub fn signed_area(&self) -> f64 {
        let mut s = 0.0;
        for k in 0..self.n {
            let (a, b) = (self.p[k], self.p[(k + 1) % self.n]);
            s += a[0] * b[1] - b[0] * a[1];
        }
        0.5 * s
    }

    /// Area moments of the region (orientation-independent: a clockwise
    /// polygon gives the same positive area).
    pub fn moments(&self) -> Moments {
        let mut m = Moments::default();
        for k in 0..self.n {
            let (a, b) = (self.p[k], self.p[(k + 1) % self.n]);
            let c = a[0] * b[1] - b[0] * a[1];
            m.a += c;
            m.sx += (a[0] + b[0]) * c;
            m.sz += (a[1] + b[1]) * c;
            m.xx += (a[0] * a[0] + a[0] * b[0] + b[0] * b[0]) * c;
            m.zz += (a[1] * a[1] + a[1] * b[1] + b[1] * b[1]) * c;
            m.xz += (a[0] * b[1] + 2.0 * a[0] * a[1] + 2.0 * b[0] * b[1] + b[0] * a[1]) * c;
        }
        let s = if m.a < 0.0 { -1.0 } else { 1.0 };
        Moments {
            a: s * m.a / 2.0,
            sx: s * m.sx / 6.0,
            sz: s * m.sz / 6.0,
            xx: s * m.xx / 12.0,
            zz: s * m.zz / 12.0,
            xz: s * m.xz / 24.0,
        }
    }

    /// The part of the polygon where `n . p >= c` (Sutherland-Hodgman).
    pub fn clip(&self, n: [f64; 2], c: f64) -> Poly {
        let mut out = Poly::default();
        if self.n == 0 {
            return out;
        }
        let f = |q: [f64; 2]| n[0] * q[0] + n[1] * q[1] - c;
        for k in 0..self.n {
            let (a, b) = (self.p[k], self.p[(k + 1) % self.n]);
            let (fa, fb) = (f(a), f(b));
            if fa >= 0.0 {
                out.push(a);
            }
            if (fa >= 0.0) != (fb >= 0.0) {
                let s = fa / (fa - fb);
                out.push([a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]);
            }
        }
        out
    }
}

/// The lowest z at which the open chain `pts` (consecutive points joined)
/// crosses the vertical line at `x`, if it does.
#[inline]
pub fn chain_low_at(pts: &[[f64; 2]], x: f64) -> Option<f64> {
    let mut low: Option<f64> = None;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (lo, hi) = if a[0] <= b[0] { (a, b) } else { (b, a) };
        if x < lo[0] || x > hi[0] {
            continue;
        }
        let z = if hi[0] - lo[0] > 1e-12 {
            lo[1] + (hi[1] - lo[1]) * (x - lo[0]) / (hi[0] - lo[0])
        } else {
            lo[1].min(hi[1])
        };
        low = Some(low.map_or(z, |l: f64| l.min(z)));
    }
    low
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_of_a_unit_square_and_its_half() {
        let sq = Poly::from_slice(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        let m = sq.moments();
        assert!((m.a - 1.0).abs() < 1e-15);
        assert_eq!(m.centroid(), [0.5, 0.5]);
        let c = m.central_per_area();
        assert!((c[0] - 1.0 / 12.0).abs() < 1e-15 && (c[2]).abs() < 1e-15);
        // Clockwise gives the same moments.
        let cw = Poly::from_slice(&[[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]);
        assert_eq!(cw.moments(), m);
        // Clip by x >= 0.25.
        let h = sq.clip([1.0, 0.0], 0.25);
        assert!((h.moments().a - 0.75).abs() < 1e-15);
        // A right triangle's product moment about its centroid is
        // -b^2 h^2 / 72, per unit area -b h / 36 (legs b along +x, h along +z).
        let t = Poly::from_slice(&[[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]]);
        let c = t.moments().central_per_area();
        assert!((c[2] - (-2.0 * 3.0 / 36.0)).abs() < 1e-12, "{c:?}");
    }

    #[test]
    fn chain_low_point() {
        let pts = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.5]];
        assert_eq!(chain_low_at(&pts, 0.5), Some(0.5));
        assert_eq!(chain_low_at(&pts, 1.5), Some(0.75));
        assert_eq!(chain_low_at(&pts, 3.0), None);
    }
}
