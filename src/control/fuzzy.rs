//! Fuzzy logic compensation: five normalised Gaussian rules on a normalised
//! input, `W^T phi(z)`, with sigma-modified adaptation
//! `W' = gamma (s1 phi - sigma W)`.

/// Rule centres on the normalised input.
pub const CENTRES: [f64; 5] = [-2.0, -1.0, 0.0, 1.0, 2.0];
/// Rule width (standard deviation of each Gaussian membership).
pub const WIDTH: f64 = 1.0;

/// Fuzzy compensator state and gains.
#[derive(Clone, Debug, PartialEq)]
pub struct Fuzzy {
    /// Weights W_hat [1/s].
    pub weights: [f64; 5],
    /// Adaptation gain gamma [1/s^2 per unit s1].
    pub gamma: f64,
    /// Leakage sigma [1/s]... as printed: W' = gamma (s1 phi - sigma W).
    pub sigma: f64,
    /// Bound on each |W_i| [1/s] (a safety net; sigma-modification keeps W bounded anyway).
    pub max_weight: f64,
}

/// Normalised fuzzy basis `phi_i = mu_i / sum(mu)`, `mu_i = exp(-(z - c_i)^2 / (2 w^2))`.
/// The input is clamped to [-4, 4] so the sum never underflows.
pub fn basis(z: f64) -> [f64; 5] {
    let z = if z.is_finite() {
        z.clamp(-4.0, 4.0)
    } else {
        0.0
    };
    let mut mu = [0.0; 5];
    let mut sum = 0.0;
    for (m, c) in mu.iter_mut().zip(CENTRES) {
        *m = (-(z - c) * (z - c) / (2.0 * WIDTH * WIDTH)).exp();
        sum += *m;
    }
    // sum >= exp(-2^2/2) > 0 for |z| <= 4.
    for m in mu.iter_mut() {
        *m /= sum;
    }
    mu
}

impl Fuzzy {
    pub fn new(init: [f64; 5], gamma: f64, sigma: f64, max_weight: f64) -> Self {
        Self {
            weights: init,
            gamma,
            sigma,
            max_weight,
        }
    }

    /// `W^T phi(z)`.
    pub fn output(&self, z: f64) -> f64 {
        basis(z).iter().zip(self.weights).map(|(p, w)| p * w).sum()
    }

    /// Advance the weights over `dt` with `s1` and `phi(z)` held: the exact
    /// solution of the linear leaky law (stable for any dt).
    pub fn adapt(&mut self, s1: f64, z: f64, dt: f64) {
        if !s1.is_finite() || dt <= 0.0 {
            return;
        }
        let phi = basis(z);
        let a = self.gamma * self.sigma;
        for (w, p) in self.weights.iter_mut().zip(phi) {
            let drive = self.gamma * s1 * p;
            *w = if a > 1e-12 {
                let decay = (-a * dt).exp();
                *w * decay + drive / a * (1.0 - decay)
            } else {
                *w + drive * dt
            };
            *w = w.clamp(-self.max_weight, self.max_weight);
        }
    }
}
