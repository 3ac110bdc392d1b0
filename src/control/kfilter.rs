//! K-filter (Kreisselmeier) observer: the paper's general form, in scaled
//! units. C1/C2 use it with `h = 1` on the states x1 [mm], x2 [mm/s] and
//! x3 = d [mm/s^2], the unknown acceleration (load over mass), with the
//! measured pressure force over the nominal mass as the known input `f2`
//! and no `v` input (the pressure is measured, see `docs/controllers.md`).
//! With `h = A_in/m` and x3 a chamber pressure it is the paper's
//! position-only observer (the tests use that form too).
//!
//! ```text
//! A0 = [-k1 1 0; -k2 0 h; -k3 0 0]
//! xi'     = A0 xi     + k y                         (paper: U)
//! lambda' = A0 lambda + e3 v                        (paper: upsilon)
//! omega'  = A0 omega  + [0, f2(x2_hat), f3(x2_hat)] (paper: w, theta folded in)
//! x_hat   = xi + lambda + omega
//! ```
//!
//! `f2 = f2_const + f2_lin x2_hat` (known accelerations), `f3 = f3_lin x2_hat`.
//! With the nominal theta's known, the paper's matrix filter `Omega theta` is
//! one vector filter.
//! Characteristic polynomial of A0: `s^3 + k1 s^2 + k2 s + h k3`.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Observer gains `[k1, k2, k3]` placing the eigenvalues of A0 at `poles` (real, < 0) for a given `h`.
pub fn gains_from_poles(poles: [f64; 3], h: f64) -> Vector3<f64> {
    let [p1, p2, p3] = poles;
    let k1 = -(p1 + p2 + p3);
    let k2 = p1 * p2 + p2 * p3 + p1 * p3;
    let hk3 = -p1 * p2 * p3;
    Vector3::new(k1, k2, hk3 / h)
}

/// The observer matrix A0.
pub fn a0_matrix(k: &Vector3<f64>, h: f64) -> Matrix3<f64> {
    Matrix3::new(-k[0], 1.0, 0.0, -k[1], 0.0, h, -k[2], 0.0, 0.0)
}

/// Solve `A' P + P A = -Q` for P (Kronecker form, 9x9 LU). `None` if singular.
pub fn solve_lyapunov(a: &Matrix3<f64>, q: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    // vec(A'P + PA) = (I (x) A' + A' (x) I) vec(P), column-major vec.
    let at = a.transpose();
    let mut m = SMatrix::<f64, 9, 9>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                // (I (x) A'): block (j,j) = A'  -> row 3j+i, col 3j+k : A'[i,k]
                m[(3 * j + i, 3 * j + k)] += at[(i, k)];
                // (A' (x) I): block (j,k) = A'[j,k] I -> row 3j+i, col 3k+i
                m[(3 * j + i, 3 * k + i)] += at[(j, k)];
            }
        }
    }
    let mut rhs = SVector::<f64, 9>::zeros();
    for j in 0..3 {
        for i in 0..3 {
            rhs[3 * j + i] = -q[(i, j)];
        }
    }
    let sol = m.lu().solve(&rhs)?;
    let mut p = Matrix3::zeros();
    for j in 0..3 {
        for i in 0..3 {
            p[(i, j)] = sol[3 * j + i];
        }
    }
    Some((p + p.transpose()) * 0.5)
}

/// Smallest eigenvalue of a symmetric 3x3 matrix.
pub fn min_eigenvalue(p: &Matrix3<f64>) -> f64 {
    p.symmetric_eigenvalues()
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

/// Lyapunov certificate of A: P from `A'P + PA = -I`, and its smallest eigenvalue
/// (> 0 iff A is Hurwitz). Error text if the solve fails or P is not positive definite.
pub fn lyapunov_certificate(a: &Matrix3<f64>) -> Result<(Matrix3<f64>, f64), String> {
    let p = solve_lyapunov(a, &Matrix3::identity()).ok_or_else(|| {
        "Lyapunov equation is singular (an eigenvalue pair of A sums to 0)".to_string()
    })?;
    let lmin = min_eigenvalue(&p);
    if !(lmin > 0.0) || !p.iter().all(|v| v.is_finite()) {
        return Err(format!(
            "P is not positive definite (smallest eigenvalue {lmin:e}); A = {a:?}"
        ));
    }
    Ok((p, lmin))
}

/// Inputs held over one observer step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KInputs {
    /// Measured position at the start and end of the step [mm] (first-order hold).
    pub y0: f64,
    pub y1: f64,
    /// Pressure-rate input actually applied [MPa/s] (zero-order hold).
    pub v: f64,
    /// f2 = f2_const + f2_lin x2_hat [mm/s^2].
    pub f2_const: f64,
    pub f2_lin: f64,
    /// f3 = f3_lin x2_hat [MPa/s].
    pub f3_lin: f64,
}

/// The three filters.
#[derive(Clone, Debug, PartialEq)]
pub struct KFilter {
    pub k: Vector3<f64>,
    /// h = A_in / m_eq in [mm/s^2 per MPa] (signed: negative when chamber B drives).
    pub h: f64,
    pub xi: Vector3<f64>,
    pub lambda: Vector3<f64>,
    pub omega: Vector3<f64>,
    /// RK4 sub-steps per control period.
    pub substeps: usize,
}

impl KFilter {
    pub fn new(poles: [f64; 3], h: f64, substeps: usize) -> Self {
        Self {
            k: gains_from_poles(poles, h),
            h,
            xi: Vector3::zeros(),
            lambda: Vector3::zeros(),
            omega: Vector3::zeros(),
            substeps: substeps.max(1),
        }
    }

    pub fn a0(&self) -> Matrix3<f64> {
        a0_matrix(&self.k, self.h)
    }

    /// x_hat = xi + lambda + omega.
    pub fn estimate(&self) -> Vector3<f64> {
        self.xi + self.lambda + self.omega
    }

    /// Put the whole estimate into xi (lambda = omega = 0).
    pub fn reset_to(&mut self, x_hat: Vector3<f64>) {
        self.xi = x_hat;
        self.lambda = Vector3::zeros();
        self.omega = Vector3::zeros();
    }

    fn deriv(
        &self,
        a0: &Matrix3<f64>,
        s: &[Vector3<f64>; 3],
        y: f64,
        inp: &KInputs,
    ) -> [Vector3<f64>; 3] {
        let x2 = s[0][1] + s[1][1] + s[2][1];
        let dxi = a0 * s[0] + self.k * y;
        let dl = a0 * s[1] + Vector3::new(0.0, 0.0, inp.v);
        let dw = a0 * s[2] + Vector3::new(0.0, inp.f2_const + inp.f2_lin * x2, inp.f3_lin * x2);
        [dxi, dl, dw]
    }

    /// Advance the filters over `dt` [s] (classic RK4 in `substeps` sub-steps).
    pub fn step(&mut self, dt: f64, inp: &KInputs) {
        if !(dt > 0.0) {
            return;
        }
        let a0 = self.a0();
        let n = self.substeps;
        let hs = dt / n as f64;
        let mut s = [self.xi, self.lambda, self.omega];
        let yat = |tau: f64| inp.y0 + (inp.y1 - inp.y0) * (tau / dt);
        for i in 0..n {
            let t0 = i as f64 * hs;
            let add = |a: &[Vector3<f64>; 3], b: &[Vector3<f64>; 3], c: f64| {
                [a[0] + b[0] * c, a[1] + b[1] * c, a[2] + b[2] * c]
            };
            let k1 = self.deriv(&a0, &s, yat(t0), inp);
            let k2 = self.deriv(&a0, &add(&s, &k1, hs / 2.0), yat(t0 + hs / 2.0), inp);
            let k3 = self.deriv(&a0, &add(&s, &k2, hs / 2.0), yat(t0 + hs / 2.0), inp);
            let k4 = self.deriv(&a0, &add(&s, &k3, hs), yat(t0 + hs), inp);
            for j in 0..3 {
                s[j] += (k1[j] + k2[j] * 2.0 + k3[j] * 2.0 + k4[j]) * (hs / 6.0);
            }
        }
        self.xi = s[0];
        self.lambda = s[1];
        self.omega = s[2];
    }

    /// True if every state is finite.
    pub fn is_finite(&self) -> bool {
        self.xi
            .iter()
            .chain(self.lambda.iter())
            .chain(self.omega.iter())
            .all(|v| v.is_finite())
    }
}
