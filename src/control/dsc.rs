//! Dynamic surface control: the first-order filter `tau a_bar' + a_bar = a`
//! that replaces the analytic derivative of a virtual control.

/// First-order filter state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DscFilter {
    /// Time constant tau [s].
    pub tau: f64,
    /// Filtered value a_bar.
    pub value: f64,
}

impl DscFilter {
    pub fn new(tau: f64) -> Self {
        Self { tau, value: 0.0 }
    }

    /// Set a_bar = a (the paper's a_bar(0) = a(0)).
    pub fn reset(&mut self, a: f64) {
        self.value = a;
    }

    /// Advance over one sample `dt` with the input `a` held and return
    /// `(a_bar, a_bar')`. The update is the exact ZOH solution and the
    /// derivative the mean slope over the step, `(a - a_bar_old)(1 - e^{-dt/tau})/dt`,
    /// which stays bounded (-> a plain difference) as tau -> 0.
    pub fn step(&mut self, a: f64, dt: f64) -> (f64, f64) {
        if !a.is_finite() || dt <= 0.0 {
            return (self.value, 0.0);
        }
        let k = 1.0 - (-dt / self.tau.max(1e-9)).exp();
        let old = self.value;
        self.value = old + (a - old) * k;
        (self.value, (self.value - old) / dt)
    }
}
