//! Return (back) pressure controller of the low-pressure chamber, adaptive
//! robust with discontinuous projection (the paper's section 4.2).
//!
//! Chamber model with signed area `a` (`+A_A` for A, `-A_B` for B, so `V' = a x'`):
//!
//! ```text
//! p' = (beta_m(p) / V) ( rho (Q - a x') + theta_q )   rho = beta / beta_m(p), theta_q = rho q~
//! z  = p - p_d
//! Q  = a x' - theta_q_hat / rho_hat + V p_d' / (beta_m rho_hat)              (adaptive model part)
//!      - V / (beta_m rho_min) ( k_p z + h_r z / sqrt(z^2 + eps^2) )          (robust feedback)
//! phi = [ (p_d' - beta_m theta_q_hat / V) / rho_hat ,  beta_m / V ]
//! [rho_hat, theta_q_hat]' = Proj( Gamma phi z )
//! ```
//!
//! `beta_m(p)` is the controller's model of the effective bulk modulus at the
//! measured chamber pressure (`PlantNominal::bulk_modulus_at`, entrained air
//! included): at the 0.1-0.3 MPa this loop works at it is a tenth of the oil's
//! and it changes several-fold with the pressure, so the paper's constant
//! `theta_beta` becomes a correction ratio `rho` around 1. The robust gain is
//! then `k_p beta / (beta_m rho_min)`, bounded by `k_p / rho_min` whatever the
//! pressure (with a constant nominal it grew tenfold when the chamber rose to
//! 1.5 MPa, and the sampled loop went unstable). Internally pressures are in
//! MPa and theta_q in L/min; the interface is SI. The projection stops an
//! estimate at its bound when the update would push it outward (discontinuous
//! projection), and the estimate is clamped there.

use serde::{Deserialize, Serialize};

use super::error::check;
use super::ConfigError;

const LPM: f64 = 60_000.0; // (L/min) per (m^3/s)

/// Return-pressure controller settings (key `controller.c1.return_pressure`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReturnPressureParams {
    /// Set point of the return chamber while it is emptied (driving modes) [Pa], gauge
    /// (paper: 0.15e6 boom, 0.10e6 arm).
    pub setpoint_pa: f64,
    /// Set point of the fed chamber in overrunning modes (anti-cavitation) [Pa], gauge.
    pub anticavitation_setpoint_pa: f64,
    /// Proportional gain k_p [1/s] (keep k_p * dt_control * beta_max/beta_min well below 1; typical 5..20).
    pub kp: f64,
    /// Robust term bound h_r [Pa/s] (typical 0.5e6) and its smoothing width eps [Pa].
    pub robust_pa_s: f64,
    pub robust_eps_pa: f64,
    /// Adaptation gain of rho = beta/beta_nominal [1/(MPa^2)] (typical 1).
    pub gamma_bulk: f64,
    /// Adaptation gain of the flow error [(L/min) per (MPa/s per L/min) per MPa per s] (typical 30).
    pub gamma_flow: f64,
    /// Projection bounds and initial value of the bulk-modulus estimate as a ratio
    /// `rho = theta_beta / beta_m(p)` to the controller's pressure-dependent model [-]
    /// (typical 0.5, 2.0, 1.0).
    pub bulk_ratio_min: f64,
    pub bulk_ratio_max: f64,
    pub bulk_ratio_init: f64,
    /// Projection bound on |flow error| [m^3/s] (typical 5e-5 = 3 L/min).
    pub flow_error_max_m3_s: f64,
    /// The pressure error drives the adaptation only up to this size [Pa] (typical
    /// 0.1e6): a transient of several MPa (a load dumped, the chamber compressed)
    /// is a disturbance, not evidence of a flow error, and must not wind it up.
    pub adaptation_error_limit_pa: f64,
    /// Duration of the set-point ramp after a mode change [s] (typical 0.2).
    pub setpoint_ramp_s: f64,
    /// Lowest pressure the load chamber is allowed [Pa] (default 0 = off; experimental,
    /// e.g. 2e6): under a light load the low chamber's set point is raised until the
    /// load chamber reaches it (stiffer oil, no cavitation). See docs/controllers.md.
    pub min_load_pressure_pa: f64,
    /// Upper bound of the raised low set point [Pa] (typical 6e6).
    pub max_setpoint_pa: f64,
    /// Cut-off of the low-pass on the raised set point [Hz] (typical 2).
    pub setpoint_filter_hz: f64,
    /// Opening of the return edge the set point is planned for [-] (default 1.0 = off,
    /// any value from 1 up = off): when the reference velocity's return flow needs more drop
    /// than `setpoint_pa - p_t` at this opening, the set point rises to
    /// `p_t + dp(Q)` (low-passed at `flow_setpoint_filter_hz`), so the edge stays
    /// in its linear range instead of saturating at full opening.
    pub flow_opening: f64,
    /// Cut-off of the low-pass on the flow-required set point [Hz] (typical 10).
    pub flow_setpoint_filter_hz: f64,
}

impl Default for ReturnPressureParams {
    fn default() -> Self {
        Self {
            setpoint_pa: 0.15e6,
            anticavitation_setpoint_pa: 0.15e6,
            kp: 10.0,
            robust_pa_s: 0.2e6,
            robust_eps_pa: 0.05e6,
            gamma_bulk: 1.0,
            gamma_flow: 30.0,
            bulk_ratio_min: 0.5,
            bulk_ratio_max: 2.0,
            bulk_ratio_init: 1.0,
            flow_error_max_m3_s: 5.0e-5,
            adaptation_error_limit_pa: 0.1e6,
            setpoint_ramp_s: 0.2,
            min_load_pressure_pa: 0.0,
            max_setpoint_pa: 6.0e6,
            setpoint_filter_hz: 2.0,
            flow_opening: 1.0,
            flow_setpoint_filter_hz: 10.0,
        }
    }
}

impl ReturnPressureParams {
    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        check(
            p,
            "setpoint_pa",
            self.setpoint_pa,
            self.setpoint_pa > -0.05e6 && self.setpoint_pa < 10.0e6,
            "in (-0.05e6, 10e6)",
        )?;
        check(
            p,
            "anticavitation_setpoint_pa",
            self.anticavitation_setpoint_pa,
            self.anticavitation_setpoint_pa > -0.05e6 && self.anticavitation_setpoint_pa < 10.0e6,
            "in (-0.05e6, 10e6)",
        )?;
        check(p, "kp", self.kp, self.kp > 0.0, "> 0")?;
        check(
            p,
            "robust_pa_s",
            self.robust_pa_s,
            self.robust_pa_s >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "robust_eps_pa",
            self.robust_eps_pa,
            self.robust_eps_pa > 0.0,
            "> 0",
        )?;
        check(
            p,
            "gamma_bulk",
            self.gamma_bulk,
            self.gamma_bulk >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "gamma_flow",
            self.gamma_flow,
            self.gamma_flow >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "bulk_ratio_min",
            self.bulk_ratio_min,
            self.bulk_ratio_min > 0.01,
            "> 0.01",
        )?;
        check(
            p,
            "bulk_ratio_max",
            self.bulk_ratio_max,
            self.bulk_ratio_max > self.bulk_ratio_min,
            "> bulk_ratio_min",
        )?;
        check(
            p,
            "bulk_ratio_init",
            self.bulk_ratio_init,
            self.bulk_ratio_init >= self.bulk_ratio_min
                && self.bulk_ratio_init <= self.bulk_ratio_max,
            "in [bulk_ratio_min, bulk_ratio_max]",
        )?;
        check(
            p,
            "flow_error_max_m3_s",
            self.flow_error_max_m3_s,
            self.flow_error_max_m3_s > 0.0,
            "> 0",
        )?;
        check(
            p,
            "adaptation_error_limit_pa",
            self.adaptation_error_limit_pa,
            self.adaptation_error_limit_pa > 0.0,
            "> 0",
        )?;
        check(
            p,
            "setpoint_ramp_s",
            self.setpoint_ramp_s,
            self.setpoint_ramp_s >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "min_load_pressure_pa",
            self.min_load_pressure_pa,
            self.min_load_pressure_pa >= 0.0 && self.min_load_pressure_pa < 20e6,
            "in [0, 20e6)",
        )?;
        check(
            p,
            "max_setpoint_pa",
            self.max_setpoint_pa,
            self.max_setpoint_pa >= self.setpoint_pa.max(self.anticavitation_setpoint_pa),
            ">= setpoint_pa and anticavitation_setpoint_pa",
        )?;
        check(
            p,
            "flow_opening",
            self.flow_opening,
            self.flow_opening > 0.05,
            "> 0.05",
        )?;
        check(
            p,
            "flow_setpoint_filter_hz",
            self.flow_setpoint_filter_hz,
            self.flow_setpoint_filter_hz > 0.0,
            "> 0",
        )?;
        check(
            p,
            "setpoint_filter_hz",
            self.setpoint_filter_hz,
            self.setpoint_filter_hz > 0.0,
            "> 0",
        )?;
        Ok(())
    }
}

/// Inputs of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReturnInputs {
    /// Measured (filtered) chamber pressure [Pa].
    pub pressure_pa: f64,
    /// Set point and its rate [Pa], [Pa/s].
    pub setpoint_pa: f64,
    pub setpoint_rate_pa_s: f64,
    /// Signed area of the chamber [m^2]: +A_A for A, -A_B for B.
    pub area_signed_m2: f64,
    /// Estimated piston velocity [m/s].
    pub velocity_m_s: f64,
    /// Chamber volume [m^3].
    pub volume_m3: f64,
    /// Model bulk modulus at the chamber's pressure [Pa] (`PlantNominal::bulk_modulus_at`).
    pub bulk_modulus_pa: f64,
}

/// Controller state: the two projected estimates.
#[derive(Clone, Debug, PartialEq)]
pub struct ReturnPressureController {
    pub params: ReturnPressureParams,
    /// Model bulk modulus at the last update [MPa].
    beta_n_mpa: f64,
    /// rho_hat = beta_hat / beta_n [-].
    pub rho_hat: f64,
    /// theta_q_hat [L/min] (= rho q~).
    pub theta_q_lpm: f64,
    /// Last error z [Pa].
    pub last_error_pa: f64,
}

/// Discontinuous projection of one update `tau` on `theta` in [lo, hi].
fn proj(theta: f64, tau: f64, lo: f64, hi: f64) -> f64 {
    if (theta >= hi && tau > 0.0) || (theta <= lo && tau < 0.0) {
        0.0
    } else {
        tau
    }
}

impl ReturnPressureController {
    pub fn new(params: &ReturnPressureParams, nominal_bulk_pa: f64) -> Self {
        Self {
            params: params.clone(),
            beta_n_mpa: nominal_bulk_pa * 1e-6,
            rho_hat: params.bulk_ratio_init,
            theta_q_lpm: 0.0,
            last_error_pa: 0.0,
        }
    }

    /// Forget the estimates (a new chamber takes the low-pressure role).
    pub fn reset(&mut self) {
        self.rho_hat = self.params.bulk_ratio_init;
        self.theta_q_lpm = 0.0;
    }

    fn rho_bounds(&self) -> (f64, f64) {
        (self.params.bulk_ratio_min, self.params.bulk_ratio_max)
    }

    /// Bulk-modulus estimate [Pa].
    pub fn bulk_estimate_pa(&self) -> f64 {
        self.rho_hat * self.beta_n_mpa * 1e6
    }

    /// Lumped flow-error estimate q~ [m^3/s].
    pub fn flow_error_estimate_m3_s(&self) -> f64 {
        self.theta_q_lpm / self.rho_hat / LPM
    }

    /// One control step over `dt` [s]; returns the flow to send into the chamber [m^3/s].
    pub fn update(&mut self, dt: f64, i: &ReturnInputs) -> f64 {
        let v = i.volume_m3.max(1e-6);
        if i.bulk_modulus_pa.is_finite() && i.bulk_modulus_pa > 1.0e5 {
            self.beta_n_mpa = i.bulk_modulus_pa * 1e-6;
        }
        let bn = self.beta_n_mpa;
        let (rho_lo, rho_hi) = self.rho_bounds();
        let z = (i.pressure_pa - i.setpoint_pa) * 1e-6; // [MPa]
        let pd_dot = i.setpoint_rate_pa_s * 1e-6; // [MPa/s]
        let rho = self.rho_hat.clamp(rho_lo, rho_hi);
        if !z.is_finite() || !i.velocity_m_s.is_finite() {
            return i.area_signed_m2 * 0.0;
        }
        // Adaptive model compensation.
        let q_a = i.area_signed_m2 * i.velocity_m_s - self.theta_q_lpm / rho / LPM
            + v * pd_dot / (bn * rho);
        // Robust feedback with the lower bound of rho.
        let eps = self.params.robust_eps_pa * 1e-6;
        let hr = self.params.robust_pa_s * 1e-6;
        let q_s = -v / (bn * rho_lo) * (self.params.kp * z + hr * z / (z * z + eps * eps).sqrt());
        // Adaptation with discontinuous projection.
        let phi2 = bn / (LPM * v);
        let phi1 = (pd_dot - phi2 * self.theta_q_lpm) / rho;
        let z_a = z.clamp(
            -self.params.adaptation_error_limit_pa * 1e-6,
            self.params.adaptation_error_limit_pa * 1e-6,
        );
        let tau1 = self.params.gamma_bulk * phi1 * z_a;
        let tau2 = self.params.gamma_flow * phi2 * z_a;
        let qmax = self.params.flow_error_max_m3_s * LPM * rho_hi;
        self.rho_hat = (rho + dt * proj(rho, tau1, rho_lo, rho_hi)).clamp(rho_lo, rho_hi);
        self.theta_q_lpm =
            (self.theta_q_lpm + dt * proj(self.theta_q_lpm, tau2, -qmax, qmax)).clamp(-qmax, qmax);
        self.last_error_pa = z * 1e6;
        let q = q_a + q_s;
        if q.is_finite() {
            q
        } else {
            0.0
        }
    }
}

/// A smooth (cosine) ramp between two set points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetpointRamp {
    pub from: f64,
    pub to: f64,
    pub t_start: f64,
    pub duration: f64,
}

impl SetpointRamp {
    pub fn constant(v: f64) -> Self {
        Self {
            from: v,
            to: v,
            t_start: 0.0,
            duration: 0.0,
        }
    }
    /// Value and rate at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64) {
        if self.duration <= 0.0 || t >= self.t_start + self.duration {
            return (self.to, 0.0);
        }
        if t <= self.t_start {
            return (self.from, 0.0);
        }
        let s = (t - self.t_start) / self.duration;
        let pi = std::f64::consts::PI;
        let w = 0.5 * (1.0 - (pi * s).cos());
        let wd = 0.5 * pi * (pi * s).sin() / self.duration;
        (
            self.from + (self.to - self.from) * w,
            (self.to - self.from) * wd,
        )
    }
}
