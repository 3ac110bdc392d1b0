//! Prescribed performance: the funnel `F(t)` and the error transform `G`.
//!
//! `F(t) = (l0 - l_inf) exp(-kappa t) + l_inf`; the error `e_y` (piston metres,
//! `e_y = y - y_d`) must stay in `(-delta_lo F, delta_hi F)`. With the
//! normalised error `eps = e_y / F`,
//!
//! ```text
//! s1 = G(eps) = 0.5 [ ln(delta_lo + eps) - ln(delta_hi - eps) - ln(delta_lo / delta_hi) ]
//! r  = dG/de_y = (1 / (2F)) [ 1/(delta_lo + eps) + 1/(delta_hi - eps) ]
//! s1' = r (e_y' - e_y F'/F)
//! ```
//!
//! A measured error at or beyond an edge is clamped to `edge_margin` of the
//! half-width inside it (so no log of a non-positive number is ever taken and
//! `s1`, `r` stay finite) and counted as a violation.

/// Funnel parameters (all lengths in piston metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Funnel {
    /// F(0) [m].
    pub l0: f64,
    /// F(inf) [m].
    pub l_inf: f64,
    /// Decay rate [1/s].
    pub kappa: f64,
    /// Lower edge factor: e_y > -delta_lo F.
    pub delta_lo: f64,
    /// Upper edge factor: e_y < delta_hi F.
    pub delta_hi: f64,
    /// Fraction of the half-width kept free when clamping (e.g. 0.01).
    pub edge_margin: f64,
}

/// Result of one transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PpcOut {
    /// Transformed error s1 [-].
    pub s1: f64,
    /// ds1/de_y [1/m].
    pub r: f64,
    /// F(t) [m].
    pub f: f64,
    /// F'(t)/F(t) [1/s].
    pub f_dot_over_f: f64,
    /// The error actually used (clamped inside the funnel) [m].
    pub e_used: f64,
    /// True if the measured error was at or beyond an edge.
    pub violated: bool,
}

impl Funnel {
    /// F(t) [m], t from the controller's start.
    pub fn value(&self, t: f64) -> f64 {
        let t = t.max(0.0);
        (self.l0 - self.l_inf) * (-self.kappa * t).exp() + self.l_inf
    }

    /// F'(t) [m/s].
    pub fn rate(&self, t: f64) -> f64 {
        let t = t.max(0.0);
        -self.kappa * (self.l0 - self.l_inf) * (-self.kappa * t).exp()
    }

    /// Upper edge `delta_hi F(t)` [m].
    pub fn upper(&self, t: f64) -> f64 {
        self.delta_hi * self.value(t)
    }

    /// Lower edge `-delta_lo F(t)` [m].
    pub fn lower(&self, t: f64) -> f64 {
        -self.delta_lo * self.value(t)
    }

    /// `G(eps)` for a normalised error already strictly inside `(-delta_lo, delta_hi)`.
    pub fn g(&self, eps: f64) -> f64 {
        0.5 * ((self.delta_lo + eps).ln()
            - (self.delta_hi - eps).ln()
            - (self.delta_lo / self.delta_hi).ln())
    }

    /// Inverse of [`Funnel::g`]: the normalised error with `G(eps) = s1`.
    pub fn g_inverse(&self, s1: f64) -> f64 {
        // G = 0.5 ln( (dl + e) dh / ((dh - e) dl) )  =>  (dl + e)/(dh - e) = (dl/dh) exp(2 s1)
        let k = (self.delta_lo / self.delta_hi) * (2.0 * s1).exp();
        if !k.is_finite() {
            return if s1 > 0.0 {
                self.delta_hi
            } else {
                -self.delta_lo
            };
        }
        (k * self.delta_hi - self.delta_lo) / (1.0 + k)
    }

    /// The normalised errors `(eps_lo, eps_hi)` at which the transform's
    /// slope `r` reaches `kappa` times its value at zero error, `r0 =
    /// (1/delta_lo + 1/delta_hi) / (2F)` (`kappa >= 1`). From `r(eps) =
    /// kappa r0`: `eps = c +- sqrt(((delta_lo + delta_hi)/2)^2 - (delta_lo +
    /// delta_hi) / R)` with `c = (delta_hi - delta_lo)/2`, `R = kappa
    /// (1/delta_lo + 1/delta_hi)`; at `kappa = 1` the roots are 0 and `2c`
    /// (r is symmetric about `c`), towards the edges as `kappa` grows.
    pub fn slope_knees(&self, kappa: f64) -> (f64, f64) {
        let (dl, dh) = (self.delta_lo, self.delta_hi);
        let big_r = kappa.max(1.0) * (1.0 / dl + 1.0 / dh);
        let c = 0.5 * (dh - dl);
        let half = 0.5 * (dl + dh);
        let w = (half * half - (dl + dh) / big_r).max(0.0).sqrt();
        let (a, b) = (c - w, c + w);
        // The knee on each side of zero (at kappa = 1 one root is 0 itself).
        let lo = a.min(0.0).max(-dl * (1.0 - self.edge_margin));
        let hi = b.max(0.0).min(dh * (1.0 - self.edge_margin));
        (lo, hi)
    }

    /// The transform with its slope limited to `kappa r0`: `G(e/F)` between
    /// the knees of [`Funnel::slope_knees`], continued beyond them as a
    /// straight line of slope `kappa r0` (defined for any error, inside the
    /// funnel or not). Returns the value [-] and its slope [1/m].
    pub fn slope_limited(&self, e_y: f64, f: f64, kappa: f64) -> (f64, f64) {
        let f = f.max(1e-12);
        let (lo, hi) = self.slope_knees(kappa);
        let eps = if e_y.is_finite() { e_y / f } else { 0.0 };
        let r_at = |x: f64| (0.5 / f) * (1.0 / (self.delta_lo + x) + 1.0 / (self.delta_hi - x));
        if eps > hi {
            let k = r_at(hi);
            (self.g(hi) + k * (eps - hi) * f, k)
        } else if eps < lo {
            let k = r_at(lo);
            (self.g(lo) + k * (eps - lo) * f, k)
        } else {
            (self.g(eps), r_at(eps))
        }
    }

    /// Transform the error `e_y` [m] at time `t` [s].
    pub fn transform(&self, e_y: f64, t: f64) -> PpcOut {
        self.transform_at(e_y, self.value(t), self.rate(t))
    }

    /// Transform the error `e_y` [m] against a given funnel value `f` [m] and
    /// rate `f_dot` [m/s] (a relaxed funnel, `F(t) + relaxation`).
    pub fn transform_at(&self, e_y: f64, f: f64, f_dot: f64) -> PpcOut {
        let f = f.max(1e-12);
        let f_dot_over_f = f_dot / f;
        let lo = -self.delta_lo * (1.0 - self.edge_margin);
        let hi = self.delta_hi * (1.0 - self.edge_margin);
        let eps_raw = if e_y.is_finite() { e_y / f } else { 0.0 };
        let violated = !e_y.is_finite() || eps_raw <= -self.delta_lo || eps_raw >= self.delta_hi;
        let eps = eps_raw.clamp(lo, hi);
        let s1 = self.g(eps);
        let r = (0.5 / f) * (1.0 / (self.delta_lo + eps) + 1.0 / (self.delta_hi - eps));
        PpcOut {
            s1,
            r,
            f,
            f_dot_over_f,
            e_used: eps * f,
            violated,
        }
    }
}
