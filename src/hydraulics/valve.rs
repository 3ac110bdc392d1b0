//! Independent-metering port valve: one 3-way proportional valve per
//! chamber port (Rexroth 4WREE 10 class), its spool dynamics and the
//! smoothed orifice law of its two control edges.
//!
//! Sign convention (docs/architecture.md): command `u` in [-1, 1];
//! spool `s > 0` opens chamber <- supply (meter-in) with area fraction `s`,
//! `s < 0` opens chamber -> tank (meter-out) with `|s|`.

use serde::{Deserialize, Serialize};

use super::error::{check, fraction, positive, ParamError};

/// Port valve parameters (`[hydraulics.actuators.valve]`, used for both
/// ports of the actuator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValveParams {
    /// Rated flow `Q_N` at `rated_pressure_drop_pa` \[L/min\]. Default 75
    /// (4WREE 10, the largest of its 25/50/75 L/min ratings).
    pub rated_flow_lpm: f64,
    /// Total pressure drop at which `Q_N` is rated \[Pa\], two edges in
    /// series. Default 10 bar = 1e6 Pa (Rexroth's rating point).
    pub rated_pressure_drop_pa: f64,
    /// Laminar transition pressure `p_cr` of the smoothed orifice law \[Pa\].
    /// Default 1 bar: the law is within 1 % of the square-root law at the
    /// 5 bar rated edge drop (0.03 % at 30 bar) and linear, with slope
    /// `K_v/sqrt(p_cr)`, through zero (Chrono uses a 2 bar linear zone).
    pub transition_pressure_pa: f64,
    /// Opening fraction a closed edge keeps \[-\], `[0, 1)`. Default 3e-4:
    /// about 0.1 L/min per edge at 100 bar with the default valve, the order
    /// of a spool valve's internal leakage (assumed, no data sheet value).
    pub leak_fraction: f64,
    /// Spool natural frequency \[Hz\]. Default 25 (notes: 20-30 Hz).
    pub spool_frequency_hz: f64,
    /// Spool damping ratio \[-\]. Default 0.7.
    pub spool_damping: f64,
    /// Spool rate limit [full strokes per second]. Default 20 /s: 0 -> 100 %
    /// in no less than 50 ms, in line with a 4WREE 10 step response.
    pub spool_rate_per_s: f64,
    /// Spool overlap (positive lap) per control edge, as a fraction of the
    /// stroke \[-\], `[0, 0.5)`: the edge opens only for `|s| > overlap`.
    /// Default 0.10 (assumed: an E-type overlapped spool, V1 lists the
    /// overlapped spool types but no figure; FluidSIM's proportional valve
    /// allows -50 .. 50 %).
    pub overlap_fraction: f64,
    /// Overlap compensation of the valve electronics (OBE) \[-\], `[0,
    /// overlap]`: a command `|u| > 0` is mapped to the spool set point
    /// `sign(u) (c + (1 - c) |u|)` (a "jump" over the lap, ramped in over
    /// `|u| < compensation_ramp`). Default 0.08: the OBE is set for the nominal
    /// lap and a production spool's lap exceeds it (assumed 20 % under-
    /// compensation), so a residual dead band of `(d - c)/(1 - c)` = 2.2 %
    /// of the command remains for the controllers to handle.
    pub overlap_compensation: f64,
    /// Command range over which the compensation jump is ramped in \[-\],
    /// `(0, 0.1]`. Default 0.01 (assumed): continuous map, no chatter at 0.
    pub compensation_ramp: f64,
    /// Hysteresis: width of the command play (backlash) between the rising
    /// and the falling branch of flow vs command \[-\], `[0, 0.1)`. Default
    /// 0.002 (0.2 %: direct-operated proportional valves with electrical
    /// position feedback, FluidSIM 4/3 control valve "hysteresis < 0.2 %";
    /// the 4WREE 10 figure is not public, rig-datasheets.md section 1).
    pub hysteresis_fraction: f64,
}

impl Default for ValveParams {
    fn default() -> Self {
        Self {
            rated_flow_lpm: 75.0,
            rated_pressure_drop_pa: 1.0e6,
            transition_pressure_pa: 1.0e5,
            leak_fraction: 3.0e-4,
            spool_frequency_hz: 25.0,
            spool_damping: 0.7,
            spool_rate_per_s: 20.0,
            overlap_fraction: 0.10,
            overlap_compensation: 0.08,
            compensation_ramp: 0.01,
            hysteresis_fraction: 0.002,
        }
    }
}

impl ValveParams {
    /// Checks every value; keys are `valve.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(|e| e.prefixed("valve"))
    }

    fn check(&self) -> Result<(), ParamError> {
        positive("rated_flow_lpm", self.rated_flow_lpm)?;
        positive("rated_pressure_drop_pa", self.rated_pressure_drop_pa)?;
        positive("transition_pressure_pa", self.transition_pressure_pa)?;
        fraction("leak_fraction", self.leak_fraction)?;
        positive("spool_frequency_hz", self.spool_frequency_hz)?;
        positive("spool_damping", self.spool_damping)?;
        check(
            "spool_rate_per_s",
            self.spool_rate_per_s,
            self.spool_rate_per_s > 0.0,
            "> 0 (inf = no rate limit)",
        )?;
        check(
            "overlap_fraction",
            self.overlap_fraction,
            (0.0..0.5).contains(&self.overlap_fraction),
            "in [0, 0.5)",
        )?;
        check(
            "overlap_compensation",
            self.overlap_compensation,
            self.overlap_compensation >= 0.0 && self.overlap_compensation <= self.overlap_fraction,
            "in [0, overlap_fraction]",
        )?;
        check(
            "compensation_ramp",
            self.compensation_ramp,
            self.compensation_ramp > 0.0 && self.compensation_ramp <= 0.1,
            "in (0, 0.1]",
        )?;
        check(
            "hysteresis_fraction",
            self.hysteresis_fraction,
            (0.0..0.1).contains(&self.hysteresis_fraction),
            "in [0, 0.1)",
        )
    }

    /// Frequency \[Hz\] at which the spool's small-signal response lags
    /// 90 deg: the second-order natural frequency (`spool_frequency_hz`).
    pub fn minus90_deg_hz(&self) -> f64 {
        self.spool_frequency_hz
    }

    /// Frequency \[Hz\] at which the spool's small-signal amplitude ratio is
    /// -3 dB (1/sqrt 2): `f_n sqrt(1 - 2 z^2 + sqrt((1 - 2 z^2)^2 + 1))`.
    pub fn minus3_db_hz(&self) -> f64 {
        let a = 1.0 - 2.0 * self.spool_damping * self.spool_damping;
        self.spool_frequency_hz * (a + (a * a + 1.0).sqrt()).sqrt()
    }

    /// The OBE's spool set point for a (hysteresis-free) command `u`
    /// (overlap compensation, see `overlap_compensation`) \[-\].
    #[inline]
    pub fn spool_setpoint(&self, u: f64) -> f64 {
        let c = self.overlap_compensation;
        let mag = u.abs().min(1.0);
        let jump = c * (mag / self.compensation_ramp).min(1.0);
        if u == 0.0 {
            0.0
        } else {
            u.signum() * (jump + (1.0 - c) * mag).min(1.0)
        }
    }

    /// Flow-producing opening fraction of a spool at `s` \[-\] in [0, 1]
    /// (overlap removed; the closed-edge leak is added by [`edge_openings`]).
    #[inline]
    pub fn opening(&self, s: f64) -> f64 {
        ((s.abs() - self.overlap_fraction) / (1.0 - self.overlap_fraction)).clamp(0.0, 1.0)
    }

    /// Static opening the command `u` asks for (hysteresis ignored), > 0 only
    /// if the command opens the meter-in edge beyond the lap \[-\].
    #[inline]
    pub fn commanded_meter_in_opening(&self, u: f64) -> f64 {
        if u > 0.0 {
            self.opening(self.spool_setpoint(u))
        } else {
            0.0
        }
    }

    /// Flow gain of one fully open edge `K_v = Q_N / sqrt(dp_N / 2)`
    /// \[m^3/s/Pa^0.5\] (Q_N converted from L/min).
    pub fn flow_gain(&self) -> f64 {
        self.rated_flow_lpm / 60_000.0 / (0.5 * self.rated_pressure_drop_pa).sqrt()
    }
}

/// Smoothed turbulent orifice law (Simscape form) and its slope:
///
/// `Q = k dp / (dp^2 + p_cr^2)^(1/4)`   \[m^3/s\], `k = K_v * a`
///
/// `dQ/d(dp) = k (dp^2/2 + p_cr^2) / (dp^2 + p_cr^2)^(5/4)`   \[m^3/s/Pa\]
///
/// Odd in `dp`, C-infinity, `-> k sign(dp) sqrt(|dp|)` for `|dp| >> p_cr`
/// and `k dp / sqrt(p_cr)` near zero. Two square roots, one division.
#[inline]
pub fn orifice_flow(k: f64, dp: f64, p_cr: f64) -> (f64, f64) {
    let r = dp * dp + p_cr * p_cr;
    let root4 = r.sqrt().sqrt();
    let inv = 1.0 / (root4 * r);
    let q = k * dp * r * inv;
    let dq = k * (0.5 * dp * dp + p_cr * p_cr) * inv;
    (q, dq)
}

/// How the pressure update linearises an edge's flow about `dp_n`:
/// `Q(dp) ~ Q(dp_n) + slope (dp - dp_n)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeLinearisation {
    /// Secant through the origin, `slope = Q/dp = k / (dp^2 + p_cr^2)^(1/4)`
    /// (>= the tangent; equal at dp = 0). The update is then a weighted
    /// mean of the neighbouring pressures with positive weights (an
    /// M-matrix), so a chamber never overshoots past its supply or tank in
    /// one step however large the step; steady states are exact.
    #[default]
    Chord,
    /// Tangent `dQ/d(dp)` (the exact Jacobian, Rosenbrock-Euler). Can
    /// overshoot by several MPa on a large step from far off equilibrium.
    Tangent,
}

/// Orifice flow and the slope the update uses (see [`EdgeLinearisation`]).
#[inline]
pub fn orifice_flow_linearised(
    k: f64,
    dp: f64,
    p_cr: f64,
    linearisation: EdgeLinearisation,
) -> (f64, f64) {
    match linearisation {
        EdgeLinearisation::Tangent => orifice_flow(k, dp, p_cr),
        EdgeLinearisation::Chord => {
            let r = dp * dp + p_cr * p_cr;
            let chord = k / r.sqrt().sqrt();
            (chord * dp, chord)
        }
    }
}

/// Opening fractions (meter-in, meter-out) of a signed flow-producing
/// opening `a` (`a > 0` meter-in, overlap already removed, see
/// [`ValveParams::opening`]): the open edge gets `leak + (1 - leak) |a|`, the
/// other keeps `leak`.
#[inline]
pub fn edge_openings(a: f64, leak_fraction: f64) -> (f64, f64) {
    let open = 1.0 - leak_fraction;
    (
        leak_fraction + open * a.max(0.0),
        leak_fraction + open * (-a).max(0.0),
    )
}

/// Play (backlash) operator of width `w`: the output follows the input only
/// once it has moved `w/2` past it, so a rising and a falling sweep differ
/// by `w` in the input (the hysteresis loop width) \[-\].
#[inline]
pub fn play(held: f64, u: f64, w: f64) -> f64 {
    let half = 0.5 * w;
    held.clamp(u - half, u + half)
}

/// Spool state: position `s` \[-\] in [-1, 1] and velocity \[1/s\].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SpoolState {
    pub position: f64,
    pub velocity_per_s: f64,
}

/// Second-order spool lag with rate and travel limits:
///
/// `s'' = w^2 (u - s) - 2 zeta w s'`,  `|s'| <= r`,  `|s| <= 1`
///
/// The linear part is stepped exactly (zero-order hold on `u`), so the
/// spool's response does not depend on the sub-step; the limits are applied
/// after each step. The transition matrix is cached for the last step size.
#[derive(Debug, Clone)]
pub struct SpoolDynamics {
    omega: f64,
    zeta: f64,
    rate: f64,
    step_s: f64,
    phi: [f64; 4],
}

impl SpoolDynamics {
    /// From valid valve parameters.
    pub fn new(params: &ValveParams) -> Self {
        let mut dynamics = Self {
            omega: 2.0 * std::f64::consts::PI * params.spool_frequency_hz,
            zeta: params.spool_damping,
            rate: params.spool_rate_per_s,
            step_s: f64::NAN,
            phi: [1.0, 0.0, 0.0, 1.0],
        };
        dynamics.prepare(1e-3);
        dynamics
    }

    /// Caches the transition matrix exp(A h) of `(s - u, s')` for step `h`.
    pub fn prepare(&mut self, h: f64) {
        if h == self.step_s {
            return;
        }
        self.step_s = h;
        let (w, z) = (self.omega, self.zeta);
        let sigma = z * w;
        let decay = (-sigma * h).exp();
        // c = "cos", sd = "sin / w_d", both generalised to zeta >= 1.
        let (c, sd) = if (z - 1.0).abs() < 1e-9 {
            (1.0, h)
        } else if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            ((wd * h).cos(), (wd * h).sin() / wd)
        } else {
            let wd = w * (z * z - 1.0).sqrt();
            ((wd * h).cosh(), (wd * h).sinh() / wd)
        };
        self.phi = [
            decay * (c + sigma * sd),
            decay * sd,
            -decay * w * w * sd,
            decay * (c - sigma * sd),
        ];
    }

    /// Advances `spool` by the prepared step toward command `u`.
    #[inline]
    pub fn step(&self, spool: &mut SpoolState, u: f64) {
        let h = self.step_s;
        let e = spool.position - u;
        let e1 = self.phi[0] * e + self.phi[1] * spool.velocity_per_s;
        let w1 = self.phi[2] * e + self.phi[3] * spool.velocity_per_s;
        let max_move = self.rate * h;
        let mut s1 = spool.position + (u + e1 - spool.position).clamp(-max_move, max_move);
        let mut v1 = w1.clamp(-self.rate, self.rate);
        if s1 > 1.0 {
            s1 = 1.0;
            v1 = v1.min(0.0);
        } else if s1 < -1.0 {
            s1 = -1.0;
            v1 = v1.max(0.0);
        }
        spool.position = s1;
        spool.velocity_per_s = v1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orifice_is_odd_smooth_and_tends_to_sqrt_law() {
        let (k, pcr) = (1.0e-6, 1.0e5);
        for dp in [1.0, 1e3, 1e5, 3e6] {
            let (q, _) = orifice_flow(k, dp, pcr);
            let (qn, _) = orifice_flow(k, -dp, pcr);
            assert_eq!(q, -qn);
        }
        // Continuous derivative through zero and analytic slope everywhere.
        let mut prev = orifice_flow(k, -3e5, pcr).1;
        let mut dp = -3e5;
        while dp < 3e5 {
            let (_, d) = orifice_flow(k, dp, pcr);
            let h = 10.0;
            let fd = (orifice_flow(k, dp + h, pcr).0 - orifice_flow(k, dp - h, pcr).0) / (2.0 * h);
            assert!((d - fd).abs() < 1e-6 * d, "slope at {dp}");
            assert!((d - prev).abs() < 0.01 * d, "jump at {dp}");
            prev = d;
            dp += 1e3;
        }
        // The chord variant: same flow, slope Q/dp >= tangent.
        for dp in [-2e6, -1e4, 0.0, 3e3, 5e5] {
            let (q, d) = orifice_flow(k, dp, pcr);
            let (qc, g) = orifice_flow_linearised(k, dp, pcr, EdgeLinearisation::Chord);
            assert!((q - qc).abs() <= 1e-15 * q.abs().max(1e-30));
            assert!(g >= d * (1.0 - 1e-12));
        }
        let slope0 = orifice_flow(k, 0.0, pcr).1;
        assert!((slope0 - k / pcr.sqrt()).abs() < 1e-12 * slope0);
        // Large dp: square-root law within 0.1 %.
        let dp = 3e6;
        let q = orifice_flow(k, dp, pcr).0;
        assert!((q / (k * dp.sqrt()) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn flow_gain_from_rating() {
        let v = ValveParams::default();
        // 75 L/min through one fully open edge at 5 bar (sqrt law).
        let q = v.flow_gain() * (5.0e5_f64).sqrt();
        assert!((q * 60_000.0 - 75.0).abs() < 1e-9);
    }

    #[test]
    fn spool_respects_travel_and_rate_limits() {
        let params = ValveParams::default();
        let mut dynamics = SpoolDynamics::new(&params);
        let h = 2.5e-4;
        dynamics.prepare(h);
        let mut spool = SpoolState::default();
        let mut t = 0.0;
        let mut max_rate: f64 = 0.0;
        let mut reached = None;
        while t < 0.3 {
            let before = spool.position;
            dynamics.step(&mut spool, 1.0);
            t += h;
            max_rate = max_rate.max((spool.position - before) / h);
            assert!(spool.position <= 1.0 && spool.position >= -1.0);
            if reached.is_none() && spool.position > 0.99 {
                reached = Some(t);
            }
        }
        assert!(
            max_rate <= params.spool_rate_per_s * (1.0 + 1e-9),
            "{max_rate}"
        );
        let reached = reached.expect("spool never opened");
        assert!((0.05..0.12).contains(&reached), "reached 99 % at {reached}");
        // Command beyond travel: still clamped.
        dynamics.step(&mut spool, 5.0);
        assert!(spool.position <= 1.0);
    }

    #[test]
    fn spool_linear_response_is_step_size_independent() {
        let params = ValveParams {
            spool_rate_per_s: f64::INFINITY,
            ..ValveParams::default()
        };
        let run = |h: f64| {
            let mut d = SpoolDynamics::new(&params);
            d.prepare(h);
            let mut s = SpoolState::default();
            for _ in 0..(0.02 / h).round() as usize {
                d.step(&mut s, 0.5);
            }
            s.position
        };
        let a = run(1e-3);
        let b = run(1e-4);
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        // 2nd-order step response of 25 Hz / 0.7 at 20 ms, times 0.5.
        let (w, z, t): (f64, f64, f64) = (2.0 * std::f64::consts::PI * 25.0, 0.7, 0.02);
        let wd = w * (1.0 - z * z).sqrt();
        let exact =
            0.5 * (1.0 - (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin()));
        assert!((a - exact).abs() < 1e-9, "{a} vs {exact}");
    }

    /// Small-signal frequency response (+-5 % command, no rate limit): -90
    /// deg at `minus90_deg_hz` (amplitude 1/(2 zeta) there) and -3 dB at
    /// `minus3_db_hz`, measured by correlating the spool with sin/cos over
    /// whole periods after the transient.
    #[test]
    fn spool_frequency_response_matches_the_minus90_and_minus3db_figures() {
        let params = ValveParams {
            spool_rate_per_s: f64::INFINITY,
            ..ValveParams::default()
        };
        let respond = |f: f64| {
            let mut d = SpoolDynamics::new(&params);
            let h = 1e-5;
            d.prepare(h);
            let mut s = SpoolState::default();
            let w = 2.0 * std::f64::consts::PI * f;
            let n_per = (1.0 / (f * h)).round() as usize;
            let (mut si, mut co) = (0.0, 0.0);
            for k in 0..(20 * n_per) {
                let t = k as f64 * h;
                d.step(&mut s, 0.05 * (w * t).sin());
                if k >= 10 * n_per {
                    let te = t + h;
                    si += s.position * (w * te).sin();
                    co += s.position * (w * te).cos();
                }
            }
            let n = (10 * n_per) as f64;
            let (a, b) = (2.0 * si / n, 2.0 * co / n);
            ((a * a + b * b).sqrt() / 0.05, b.atan2(a).to_degrees())
        };
        let (amp90, ph90) = respond(params.minus90_deg_hz());
        assert!((ph90 + 90.0).abs() < 1.0, "phase {ph90} at f_-90");
        assert!((amp90 - 1.0 / (2.0 * params.spool_damping)).abs() < 0.01);
        let (amp3, _) = respond(params.minus3_db_hz());
        assert!(
            (amp3 - 0.5f64.sqrt()).abs() < 0.01,
            "amplitude {amp3} at f_-3dB"
        );
    }
}
