//! The bucket as the soil sees it, computed from its plates in the MJCF:
//! the outer profile that cuts, the inner profile that holds soil, the
//! rated capacities (ISO 7451 / SAE J296), where the fill's centre of mass
//! and inertia lie for each fill, and how much the bucket can hold at a
//! given attitude.
//!
//! Frames: the bucket body's frame (x, z) in its plane of motion; the
//! width is along its y.
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use super::poly::{Moments, Poly};

/// One plate of the bucket shell (a collision box of the MJCF) in the
/// bucket's (x, z) plane: centre, unit axis along its long side, half
/// length and half thickness [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plate {
    pub center: [f64; 2],
    pub axis: [f64; 2],
    pub half_length: f64,
    pub half_thickness: f64,
}

/// What the MJCF says about the bucket: its plates, the cutting edge's
/// centre (site `bucket_tip`), the shell's half width (the plates' and the
/// cutting edge's) and the side plates' thickness.
#[derive(Debug, Clone, PartialEq)]
pub struct BucketSpec {
    pub plates: Vec<Plate>,
    pub tip: [f64; 2],
    pub half_width_m: f64,
    pub side_thickness_m: f64,
}

/// Entries of the fill table (from empty to heaped).
pub const FILL_N: usize = 33;

/// Where the fill lies at one fill volume: centre of mass (x, z) in the
/// bucket frame [m] and the inertia per kg about it [m^2]: `ixx`, `iyy`,
/// `izz` and the product `ixz` (tensor entry, `-int x z dm / m`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FillPoint {
    pub volume_m3: f64,
    pub com: [f64; 2],
    pub inertia_per_kg: [f64; 4],
}

#[derive(Debug, Clone)]
pub struct BucketGeometry {
    /// The outer profile, an open chain from the cutting edge over the
    /// floor, back and top to the lip (what the soil meets outside).
    pub outer: Poly,
    /// The inner profile in the same order (its closing edge, lip to
    /// cutting edge, is the strike plane).
    pub inner: Poly,
    /// Cutting width (outside) and inner width [m].
    pub cut_width_m: f64,
    pub inner_width_m: f64,
    /// Strike-plane length, cutting edge to lip (inside) [m].
    pub opening_m: f64,
    /// Struck and heaped capacity [m^3] (ISO 7451 / SAE J296).
    pub struck_m3: f64,
    pub heaped_m3: f64,
    /// Unit normal of the strike plane pointing into the bucket.
    pub opening_normal: [f64; 2],
    pub fill: [FillPoint; FILL_N],
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = sub(a, b);
    dot(d, d).sqrt()
}

/// Intersection of the lines `p + s u` and `q + t v`, if not parallel.
fn intersect(p: [f64; 2], u: [f64; 2], q: [f64; 2], v: [f64; 2]) -> Option<[f64; 2]> {
    let den = u[0] * v[1] - u[1] * v[0];
    if den.abs() < 1e-9 {
        return None;
    }
    let w = sub(q, p);
    let s = (w[0] * v[1] - w[1] * v[0]) / den;
    Some([p[0] + s * u[0], p[1] + s * u[1]])
}

/// SAE J296 / ISO 7451 heap over a strike plane `l` long and `w` wide at
/// a 1:1 repose: a hip roof, `l^2 w / 4 - l^3 / 12` for `w >= l` (and the
/// same with the sides swapped).
pub fn iso_heap_m3(l: f64, w: f64) -> f64 {
    let (a, b) = if w >= l { (l, w) } else { (w, l) };
    a * a * b / 4.0 - a * a * a / 12.0
}

impl BucketGeometry {
    /// The geometry of the bucket `spec` describes; an error in words if
    /// its plates do not form one chain from the cutting edge.
    pub fn new(spec: &BucketSpec) -> Result<BucketGeometry, String> {
        if spec.plates.len() < 2 || spec.plates.len() > 8 {
            return Err(format!(
                "the bucket needs 2 to 8 collision plates (boxes) forming its shell; found {}",
                spec.plates.len()
            ));
        }
        // The centre-line chain from the cutting edge: start at the plate
        // end nearest the tip, then the plate whose end meets the chain's.
        let ends: Vec<[[f64; 2]; 2]> = spec
            .plates
            .iter()
            .map(|p| {
                let d = [p.axis[0] * p.half_length, p.axis[1] * p.half_length];
                [sub(p.center, d), [p.center[0] + d[0], p.center[1] + d[1]]]
            })
            .collect();
        let thick = spec
            .plates
            .iter()
            .map(|p| p.half_thickness)
            .fold(0.0, f64::max);
        let tol = 0.01 + 2.0 * thick;
        let mut used = vec![false; ends.len()];
        let (mut first, mut flip, mut best) = (0, false, f64::INFINITY);
        for (k, e) in ends.iter().enumerate() {
            for (s, q) in e.iter().enumerate() {
                let dd = dist(*q, spec.tip);
                if dd < best {
                    (first, flip, best) = (k, s == 1, dd);
                }
            }
        }
        if best > tol {
            return Err(format!(
                "no bucket plate ends at the cutting edge (site bucket_tip at {:?}; nearest plate end {best:.3} m away)",
                spec.tip
            ));
        }
        let mut order: Vec<(usize, bool)> = vec![(first, flip)];
        used[first] = true;
        let far = |k: usize, flip: bool| if flip { ends[k][0] } else { ends[k][1] };
        let near = |k: usize, flip: bool| if flip { ends[k][1] } else { ends[k][0] };
        while order.len() < ends.len() {
            let (k, f) = *order.last().expect("non-empty");
            let at = far(k, f);
            let mut next = None;
            for (m, e) in ends.iter().enumerate() {
                if used[m] {
                    continue;
                }
                for (s, q) in e.iter().enumerate() {
                    let dd = dist(*q, at);
                    if dd < tol && next.is_none_or(|(_, _, b)| dd < b) {
                        next = Some((m, s == 1, dd));
                    }
                }
            }
            let Some((m, f, _)) = next else {
                return Err(format!(
                    "the bucket's plates do not form one chain: {} of {} joined from the cutting edge",
                    order.len(),
                    ends.len()
                ));
            };
            used[m] = true;
            order.push((m, f));
        }
        // Centre-line points: the ends, the joints (midpoints of meeting ends).
        let mut centre = vec![near(order[0].0, order[0].1)];
        for w in order.windows(2) {
            let (a, b) = (far(w[0].0, w[0].1), near(w[1].0, w[1].1));
            centre.push([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]);
        }
        let (lk, lf) = *order.last().expect("non-empty");
        centre.push(far(lk, lf));
        // Orientation: the interior is on the left of each plate for a
        // counterclockwise closed profile.
        let closed = Poly::from_slice(&centre);
        let ccw = closed.signed_area() > 0.0;
        let offset = |sign: f64| -> Vec<[f64; 2]> {
            // sign +1: inward by each plate's half thickness; -1: outward.
            let n = centre.len();
            let normal = |k: usize| {
                let d = sub(centre[k + 1], centre[k]);
                let l = dot(d, d).sqrt();
                let left = [-d[1] / l, d[0] / l];
                if ccw {
                    left
                } else {
                    [-left[0], -left[1]]
                }
            };
            let t = |k: usize| spec.plates[order[k].0].half_thickness * sign;
            let mut out = Vec::with_capacity(n);
            let n0 = normal(0);
            out.push([centre[0][0] + n0[0] * t(0), centre[0][1] + n0[1] * t(0)]);
            for k in 1..n - 1 {
                let (na, nb) = (normal(k - 1), normal(k));
                let pa = [
                    centre[k][0] + na[0] * t(k - 1),
                    centre[k][1] + na[1] * t(k - 1),
                ];
                let pb = [centre[k][0] + nb[0] * t(k), centre[k][1] + nb[1] * t(k)];
                let (ua, ub) = (sub(centre[k], centre[k - 1]), sub(centre[k + 1], centre[k]));
                out.push(intersect(pa, ua, pb, ub).unwrap_or(pa));
            }
            let nl = normal(n - 2);
            out.push([
                centre[n - 1][0] + nl[0] * t(n - 2),
                centre[n - 1][1] + nl[1] * t(n - 2),
            ]);
            out
        };
        let mut outer_pts = offset(-1.0);
        // The cutting edge itself (the site) starts the outer chain.
        outer_pts[0] = spec.tip;
        let inner_pts = offset(1.0);
        let outer = Poly::from_slice(&outer_pts);
        let inner = Poly::from_slice(&inner_pts);
        let cut_width_m = 2.0 * spec.half_width_m;
        let inner_width_m = cut_width_m - 2.0 * spec.side_thickness_m;
        if !(inner_width_m > 0.0) {
            return Err(format!(
                "bucket inner width {inner_width_m} m (outer {cut_width_m} m, side plates {} m)",
                spec.side_thickness_m
            ));
        }
        let tip_in = inner_pts[0];
        let lip_in = *inner_pts.last().expect("non-empty");
        let opening_m = dist(tip_in, lip_in);
        let area = inner.moments().a;
        let struck_m3 = area * inner_width_m;
        let heaped_m3 = struck_m3 + iso_heap_m3(opening_m, inner_width_m);
        let u = [
            (lip_in[0] - tip_in[0]) / opening_m,
            (lip_in[1] - tip_in[1]) / opening_m,
        ];
        let mut n = [-u[1], u[0]];
        let c = inner.moments().centroid();
        if dot(n, sub(c, tip_in)) < 0.0 {
            n = [-n[0], -n[1]];
        }
        let mut g = BucketGeometry {
            outer,
            inner,
            cut_width_m,
            inner_width_m,
            opening_m,
            struck_m3,
            heaped_m3,
            opening_normal: n,
            fill: [FillPoint::default(); FILL_N],
        };
        for k in 0..FILL_N {
            let v = heaped_m3 * k as f64 / (FILL_N - 1) as f64;
            g.fill[k] = g.fill_point(v);
        }
        Ok(g)
    }

    /// The region a fill of `volume_m3` takes, as area moments: the soil
    /// packs the bucket from its deepest part (away from the strike plane)
    /// toward the opening, in layers parallel to it; beyond the struck
    /// capacity it heaps over the opening as a triangle of the extra area.
    pub fn fill_region(&self, volume_m3: f64) -> Moments {
        let area = (volume_m3 / self.inner_width_m).max(0.0);
        let full = self.inner.moments();
        let n = self.opening_normal;
        let tip_in = self.inner.p[0];
        let base = dot(n, tip_in);
        if area >= full.a {
            let extra = area - full.a;
            if extra <= 0.0 {
                return full;
            }
            let lip_in = self.inner.p[self.inner.n - 1];
            let y = 2.0 * extra / self.opening_m;
            let mid = [0.5 * (tip_in[0] + lip_in[0]), 0.5 * (tip_in[1] + lip_in[1])];
            let apex = [mid[0] - n[0] * y, mid[1] - n[1] * y];
            return full + Poly::from_slice(&[tip_in, lip_in, apex]).moments();
        }
        // Depth s from the strike plane: the region {n.p >= base + s}.
        let s_max = self
            .inner
            .points()
            .iter()
            .map(|p| dot(n, *p) - base)
            .fold(0.0, f64::max);
        let (mut lo, mut hi) = (0.0, s_max);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.inner.clip(n, base + mid).moments().a > area {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        self.inner.clip(n, base + 0.5 * (lo + hi)).moments()
    }

    fn fill_point(&self, volume_m3: f64) -> FillPoint {
        let m = self.fill_region(volume_m3);
        let w = self.inner_width_m;
        let (com, c) = if m.a > 1e-12 {
            (m.centroid(), m.central_per_area())
        } else {
            // Empty: the deepest point of the bucket, no extent.
            let n = self.opening_normal;
            let deepest = self
                .inner
                .points()
                .iter()
                .cloned()
                .fold(
                    self.inner.p[0],
                    |a, p| if dot(n, p) > dot(n, a) { p } else { a },
                );
            (deepest, [0.0; 3])
        };
        FillPoint {
            volume_m3,
            com,
            inertia_per_kg: [w * w / 12.0 + c[1], c[0] + c[1], w * w / 12.0 + c[0], -c[2]],
        }
    }

    /// The fill table interpolated at `volume_m3` (clamped to it).
    pub fn fill_at(&self, volume_m3: f64) -> FillPoint {
        let f = (volume_m3 / self.heaped_m3).clamp(0.0, 1.0) * (FILL_N - 1) as f64;
        let k = (f.floor() as usize).min(FILL_N - 2);
        let s = f - k as f64;
        let (a, b) = (&self.fill[k], &self.fill[k + 1]);
        let l = |x: f64, y: f64| x + s * (y - x);
        FillPoint {
            volume_m3,
            com: [l(a.com[0], b.com[0]), l(a.com[1], b.com[1])],
            inertia_per_kg: [
                l(a.inertia_per_kg[0], b.inertia_per_kg[0]),
                l(a.inertia_per_kg[1], b.inertia_per_kg[1]),
                l(a.inertia_per_kg[2], b.inertia_per_kg[2]),
                l(a.inertia_per_kg[3], b.inertia_per_kg[3]),
            ],
        }
    }

    /// The soil volume [m^3] the bucket can hold with its inner profile at
    /// `inner_w` (world x, z, the profile's order) when loose soil stands
    /// at up to `repose_rad`: soil pours over the strike plane's lower end,
    /// so what stays is the inside below a free surface through that end,
    /// rising toward the other end at the repose angle, or, while the
    /// opening faces down, no steeper than the opening itself (soil over
    /// the open mouth has nothing under it); plus, while the opening faces
    /// up and tilts less than the repose angle, the heap a triangle of
    /// repose slopes makes over it.
    pub fn hold_m3(&self, inner_w: &Poly, repose_rad: f64) -> f64 {
        let n = inner_w.n;
        let (tip, lip) = (inner_w.p[0], inner_w.p[n - 1]);
        let (low, high) = if tip[1] <= lip[1] {
            (tip, lip)
        } else {
            (lip, tip)
        };
        let c = inner_w.moments().centroid();
        let dx = high[0] - low[0];
        let toward = if dx.abs() > 1e-9 {
            dx.signum()
        } else {
            (c[0] - low[0]).signum()
        };
        let psi = (high[1] - low[1]).atan2(dx.abs());
        // The opening faces up if its outward normal (away from the
        // inside) points up.
        let u = sub(lip, tip);
        let mut out_n = [-u[1], u[0]];
        if dot(out_n, sub(c, tip)) > 0.0 {
            out_n = [-out_n[0], -out_n[1]];
        }
        let faces_up = out_n[1] > 0.0;
        let slope = if faces_up {
            repose_rad.tan()
        } else {
            repose_rad.min(psi).tan()
        };
        // Below z = low_z + slope toward (x - low_x):
        // (toward slope) x - z >= (toward slope) low_x - low_z.
        let nrm = [toward * slope, -1.0];
        let cut = toward * slope * low[0] - low[1];
        let inside = inner_w.clip(nrm, cut).moments().a;
        let mut heap = 0.0;
        if faces_up && psi < repose_rad {
            let l = self.opening_m;
            heap = l * l * (repose_rad - psi).sin() * (repose_rad + psi).sin()
                / (2.0 * (2.0 * repose_rad).sin());
        }
        (inside + heap) * self.inner_width_m
    }
}

/// Principal moments [kg m^2] and the rotation (w, x, y, z) from the
/// principal frame to the bucket frame of a fill of `mass_kg` with
/// `inertia_per_kg` (`ixx, iyy, izz, ixz` as in [`FillPoint`]): the x-z
/// block is turned about y.
pub fn principal(mass_kg: f64, inertia_per_kg: [f64; 4]) -> ([f64; 3], [f64; 4]) {
    let [a, iyy, c, b] = inertia_per_kg.map(|v| v * mass_kg);
    // The x-z block [[a, b], [b, c]]: its eigenvector (cos t, sin t) in (x, z).
    let t = 0.5 * (2.0 * b).atan2(a - c);
    let (st, ct) = t.sin_cos();
    let lx = a * ct * ct + 2.0 * b * st * ct + c * st * st;
    let lz = a * st * st - 2.0 * b * st * ct + c * ct * ct;
    // A rotation by `alpha` about +y takes x to (cos alpha, 0, -sin alpha);
    // the principal x axis is (cos t, 0, sin t): alpha = -t.
    let half = -0.5 * t;
    ([lx, iyy, lz], [half.cos(), 0.0, half.sin(), 0.0])
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The shipped bucket's plates (mjcf/excavator.xml, collision boxes):
    /// top (lip to top/back), back upper, back lower, bottom (knee to tip).
    pub fn shipped_spec() -> BucketSpec {
        let plate = |a: [f64; 2], b: [f64; 2]| {
            let d = sub(b, a);
            let l = dot(d, d).sqrt();
            Plate {
                center: [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
                axis: [d[0] / l, d[1] / l],
                half_length: 0.5 * l,
                half_thickness: 0.007,
            }
        };
        let (lip, top, back, knee, tip) = (
            [-0.150, -0.201],
            [0.415, 0.102],
            [0.602, -0.187],
            [0.564, -0.512],
            [0.340, -0.745],
        );
        BucketSpec {
            // Out of order and with mixed directions on purpose.
            plates: vec![
                plate(top, back),
                plate(tip, knee),
                plate(lip, top),
                plate(knee, back),
            ],
            tip,
            half_width_m: 0.35,
            side_thickness_m: 0.012,
        }
    }

    #[test]
    fn the_shipped_bucket_rates_from_its_plates() {
        let g = BucketGeometry::new(&shipped_spec()).unwrap();
        assert_eq!(g.outer.n, 5);
        assert_eq!(g.outer.p[0], [0.340, -0.745]);
        assert!((g.cut_width_m - 0.70).abs() < 1e-12);
        assert!((g.inner_width_m - 0.676).abs() < 1e-12);
        // The centre-line profile has 0.350 m^2 (mjcf/README.md); inside the
        // 14 mm plates it is smaller by about perimeter x 7 mm.
        let centre = Poly::from_slice(&[
            [0.340, -0.745],
            [0.564, -0.512],
            [0.602, -0.187],
            [0.415, 0.102],
            [-0.150, -0.201],
        ]);
        let a_centre = centre.moments().a;
        assert!((a_centre - 0.350).abs() < 0.002, "{a_centre}");
        let a_in = g.inner.moments().a;
        let plates_len = 0.3232 + 0.3272 + 0.3442 + 0.6411;
        assert!(
            (a_centre - a_in - 0.007 * plates_len).abs() < 0.003,
            "inner {a_in} vs centre {a_centre}"
        );
        assert!((g.struck_m3 - a_in * 0.676).abs() < 1e-12);
        assert!((g.heaped_m3 - g.struck_m3 - iso_heap_m3(g.opening_m, 0.676)).abs() < 1e-12);
        assert!(g.heaped_m3 > 0.27 && g.heaped_m3 < 0.31, "{}", g.heaped_m3);
    }

    #[test]
    fn iso_heap_is_a_hip_roof() {
        // Square: a pyramid of height l/2.
        assert!((iso_heap_m3(1.0, 1.0) - 1.0 / 6.0).abs() < 1e-15);
        // Long: a prism of cross-section l^2/4 less the two end pyramids' lack.
        let (l, w) = (0.5, 10.0);
        assert!((iso_heap_m3(l, w) - (l * l / 4.0 * w - l * l * l / 12.0)).abs() < 1e-15);
        assert_eq!(iso_heap_m3(0.7, 0.5), iso_heap_m3(0.5, 0.7));
    }

    /// The fill table: volume in = the region's area x width; the centre of
    /// mass moves from the deepest part toward the opening and past it.
    #[test]
    fn fill_regions_hold_their_volume_and_move_out() {
        let g = BucketGeometry::new(&shipped_spec()).unwrap();
        let mut last = f64::NEG_INFINITY;
        let n = g.opening_normal;
        for k in 1..FILL_N {
            let v = g.fill[k].volume_m3;
            let m = g.fill_region(v);
            assert!((m.a * g.inner_width_m - v).abs() < 1e-9, "{v}");
            // Distance of the centre of mass from the strike plane shrinks.
            let depth = -(n[0] * g.fill[k].com[0] + n[1] * g.fill[k].com[1]);
            assert!(depth > last - 1e-12, "{k}");
            last = depth;
            for i in [0, 1, 2] {
                assert!(g.fill[k].inertia_per_kg[i] > 0.0);
            }
        }
        // Full heap: the centre of mass is outside the struck region's.
        let full = g.inner.moments().centroid();
        let heaped = g.fill[FILL_N - 1].com;
        assert!(n[0] * (heaped[0] - full[0]) + n[1] * (heaped[1] - full[1]) < 0.0);
    }

    /// The principal moments and rotation rebuild the tensor.
    #[test]
    fn principal_axes_rebuild_the_tensor() {
        let i = [0.02, 0.05, 0.03, 0.008];
        let ([lx, ly, lz], q) = principal(10.0, i);
        let (w, y) = (q[0], q[2]);
        // Rotation about y by alpha: cos alpha = w^2 - y^2, sin alpha = 2 w y.
        let (ca, sa) = (w * w - y * y, 2.0 * w * y);
        // R = [[ca, 0, sa], [0, 1, 0], [-sa, 0, ca]]; I = R diag R^T.
        let ixx = ca * ca * lx + sa * sa * lz;
        let izz = sa * sa * lx + ca * ca * lz;
        let ixz = -ca * sa * lx + sa * ca * lz;
        assert!((ixx - 0.2).abs() < 1e-12 && (izz - 0.3).abs() < 1e-12);
        assert!((ixz - 0.08).abs() < 1e-12, "{ixz}");
        assert!((ly - 0.5).abs() < 1e-15);
    }

    /// Upright at its digging attitude the bucket holds its heap; turned
    /// over it holds nothing; in between, less.
    #[test]
    fn holding_falls_as_the_bucket_turns_over() {
        let g = BucketGeometry::new(&shipped_spec()).unwrap();
        let repose = 35f64.to_radians();
        let world = |angle: f64| {
            let (s, c) = angle.sin_cos();
            let mut p = g.inner;
            for q in p.p.iter_mut().take(p.n) {
                *q = [c * q[0] - s * q[1], s * q[0] + c * q[1]];
            }
            p
        };
        // Strike plane horizontal, opening up: rotate the lip-to-tip line
        // to horizontal with the interior below.
        let (tip, lip) = (g.inner.p[0], g.inner.p[g.inner.n - 1]);
        let a0 = -(lip[1] - tip[1]).atan2(lip[0] - tip[0]);
        let at_a0 = world(a0);
        let faces_down = at_a0.moments().centroid()[1] > at_a0.p[0][1];
        let up_angle = if faces_down {
            a0 + std::f64::consts::PI
        } else {
            a0
        };
        let full = g.hold_m3(&world(up_angle), repose);
        let expected =
            g.struck_m3 + g.opening_m * g.opening_m * repose.tan() / 4.0 * g.inner_width_m;
        assert!((full - expected).abs() < 1e-9, "{full} vs {expected}");
        // Upside down: nothing.
        let down = g.hold_m3(&world(up_angle + std::f64::consts::PI), repose);
        assert!(down < 1e-9, "{down}");
        // Monotone in between, turning either way in 5 deg steps.
        for dir in [1.0, -1.0] {
            let mut last = full + 1e-12;
            for k in 1..=36 {
                let v = g.hold_m3(
                    &world(up_angle + dir * k as f64 * 5f64.to_radians()),
                    repose,
                );
                assert!(v <= last + 1e-9, "{dir} {k}: {v} > {last}");
                last = v;
            }
        }
    }
}
