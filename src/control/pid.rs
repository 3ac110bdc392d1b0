//! PID baseline: PID on piston position with velocity feed-forward, driving
//! both ports from ONE spool command as a conventional 4/3 valve would
//! (`u_a = u`, `u_b = -u`: meter-in and meter-out tied, no return-pressure
//! control). Back-calculation anti-windup; the derivative acts on
//! `v_ref - d/dt(filtered position)`, so a reference step gives no kick.
//!
//! Feed-forward: the spool opening that gives the reference velocity in the
//! steady state of the tied valve. Extending, `A_A v = kv u sqrt(p_s - p_A)` and
//! `A_B v = kv u sqrt(p_B - p_t)` with `F = A_A p_A - A_B p_B` give
//! `u = (v / kv) sqrt((A_A^3 + A_B^3) / (A_A p_s - A_B p_t - F))`; retracting,
//! `u = (v / kv) sqrt((A_A^3 + A_B^3) / (F - A_A p_t + A_B p_s))`. With
//! `load_compensated_ff` (default) `F` is the low-passed measured net force,
//! as a pressure-compensated directional valve makes the flow independent of
//! the load; otherwise a fixed edge drop `ff_dp_pa` with the area of the fed
//! chamber (`A_A` extending, `A_B` retracting).

use serde::{Deserialize, Serialize};

use super::auto::AutoOr;
use super::error::check;
use super::valve_layer::LowPass;
use super::{
    sanitize_command, Command, ConfigError, ControlError, JointController, Measurement,
    PlantNominal, Reference, Telemetry,
};

/// PID gains (key `controller.pid`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidParams {
    /// Proportional gain [1/m] (spool fraction per metre of error; typical 20).
    pub kp_per_m: f64,
    /// Integral gain [1/(m s)] (typical 20).
    pub ki_per_m_s: f64,
    /// Derivative gain [s/m] (typical 0.2).
    pub kd_s_per_m: f64,
    /// Cut-off of the position filter feeding the derivative [Hz] (typical 10).
    pub derivative_filter_hz: f64,
    /// Velocity feed-forward [1/(m/s)], or "auto": `A_A / (kv_a sqrt(ff_dp_pa))`.
    pub velocity_ff_s_per_m: AutoOr<f64>,
    /// Edge pressure drop assumed by the automatic feed-forward [Pa] (typical 0.4 (p_s - p_t)).
    pub ff_dp_pa: f64,
    /// Back-calculation time constant of the anti-windup [s] (typical 0.1).
    pub antiwindup_tracking_s: f64,
    /// Bound on the integral's share of the command [-] (typical 0.3).
    pub integral_limit: f64,
    /// Feed-forward from the tied valve's steady state at the measured load (true,
    /// default), or a fixed edge drop `ff_dp_pa` (false). Ignored when
    /// `velocity_ff_s_per_m` is a number.
    pub load_compensated_ff: bool,
    /// Cut-off of the low-pass on the measured net force of the feed-forward [Hz] (typical 5).
    pub ff_force_filter_hz: f64,
}

impl Default for PidParams {
    fn default() -> Self {
        Self {
            kp_per_m: 8.0,
            ki_per_m_s: 20.0,
            kd_s_per_m: 0.0,
            derivative_filter_hz: 10.0,
            velocity_ff_s_per_m: AutoOr::Auto,
            ff_dp_pa: 6.0e6,
            antiwindup_tracking_s: 0.1,
            integral_limit: 0.3,
            load_compensated_ff: true,
            ff_force_filter_hz: 5.0,
        }
    }
}

impl PidParams {
    pub const PREFIX: &'static str = "controller.pid";
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_at(Self::PREFIX)
    }
    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        check(p, "kp_per_m", self.kp_per_m, self.kp_per_m >= 0.0, ">= 0")?;
        check(
            p,
            "ki_per_m_s",
            self.ki_per_m_s,
            self.ki_per_m_s >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "kd_s_per_m",
            self.kd_s_per_m,
            self.kd_s_per_m >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "derivative_filter_hz",
            self.derivative_filter_hz,
            self.derivative_filter_hz > 0.0,
            "> 0",
        )?;
        if let AutoOr::Value(v) = self.velocity_ff_s_per_m {
            check(p, "velocity_ff_s_per_m", v, v >= 0.0, "\"auto\" or >= 0")?;
        }
        check(p, "ff_dp_pa", self.ff_dp_pa, self.ff_dp_pa > 0.0, "> 0")?;
        check(
            p,
            "antiwindup_tracking_s",
            self.antiwindup_tracking_s,
            self.antiwindup_tracking_s > 0.0,
            "> 0",
        )?;
        check(
            p,
            "integral_limit",
            self.integral_limit,
            self.integral_limit >= 0.0 && self.integral_limit <= 1.0,
            "in [0, 1]",
        )?;
        check(
            p,
            "ff_force_filter_hz",
            self.ff_force_filter_hz,
            self.ff_force_filter_hz > 0.0,
            "> 0",
        )?;
        Ok(())
    }
}

/// The PID baseline of one joint.
#[derive(Clone, Debug)]
pub struct PidController {
    pub params: PidParams,
    nominal: PlantNominal,
    dt: f64,
    ff: f64,
    integral: f64,
    y_filter: LowPass,
    y_f_prev: Option<f64>,
    t_prev: Option<f64>,
    vel: f64,
    force_lpf: LowPass,
    tel: Telemetry,
}

impl PidController {
    pub fn new(
        params: &PidParams,
        nominal: &PlantNominal,
        dt_control: f64,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        super::interface::check_plant_and_period(nominal, dt_control)?;
        let ff = params
            .velocity_ff_s_per_m
            .resolve(|| nominal.area_a_m2 / (nominal.kv_a * params.ff_dp_pa.sqrt()));
        Ok(Self {
            params: params.clone(),
            nominal: nominal.clone(),
            dt: dt_control,
            ff,
            integral: 0.0,
            y_filter: LowPass::new(params.derivative_filter_hz),
            y_f_prev: None,
            t_prev: None,
            vel: 0.0,
            force_lpf: LowPass::new(params.ff_force_filter_hz),
            tel: Telemetry::default(),
        })
    }

    /// Velocity feed-forward at zero load and the nominal supply (fixed-gain
    /// reading: `A_A / (kv_a sqrt(ff_dp_pa))`, or the configured number) [1/(m/s)].
    pub fn feed_forward(&self) -> f64 {
        self.ff
    }

    /// Spool opening per unit velocity for a reference velocity of sign `vd`,
    /// net force `f` [N] and supply `ps` [Pa] (see the module doc) [1/(m/s)].
    pub fn ff_gain(&self, vd: f64, f: f64, ps: f64) -> f64 {
        let n = &self.nominal;
        let p = &self.params;
        if let AutoOr::Value(v) = p.velocity_ff_s_per_m {
            return v;
        }
        let (aa, ab) = (n.area_a_m2, n.area_b_m2);
        if !p.load_compensated_ff {
            let area = if vd >= 0.0 { aa } else { ab };
            return area / (n.kv_a * p.ff_dp_pa.sqrt());
        }
        let pt = n.tank_pressure_pa;
        let drive = if vd >= 0.0 {
            aa * ps - ab * pt - f
        } else {
            f - aa * pt + ab * ps
        };
        // Floor: a load the supply cannot move is fed as if at 5 % of its force.
        let drive = drive.max(0.05 * aa * (ps - pt).max(1.0e5));
        ((aa.powi(3) + ab.powi(3)) / drive).sqrt() / n.kv_a
    }
}

impl JointController for PidController {
    fn update(&mut self, m: &Measurement, r: &Reference) -> Command {
        let p = &self.params;
        let dt = match self.t_prev {
            Some(tp) if (m.t - tp).is_finite() && m.t > tp => m.t - tp,
            _ => self.dt,
        };
        self.t_prev = Some(m.t);
        let y = if m.position_m.is_finite() {
            m.position_m
        } else {
            self.y_filter.get()
        };
        let (yd, vd) = (
            if r.position_m.is_finite() {
                r.position_m
            } else {
                y
            },
            if r.velocity_m_s.is_finite() {
                r.velocity_m_s
            } else {
                0.0
            },
        );
        // Derivative of the filtered measurement.
        let yf = self.y_filter.step(y, dt);
        if let Some(prev) = self.y_f_prev {
            self.vel = (yf - prev) / dt;
        }
        self.y_f_prev = Some(yf);
        let e = yd - y;
        let n = &self.nominal;
        let f_meas = self
            .force_lpf
            .step(n.area_a_m2 * m.p_a_pa - n.area_b_m2 * m.p_b_pa, dt);
        let ps = if m.p_s_pa.is_finite() && m.p_s_pa > n.tank_pressure_pa + 0.5e6 {
            m.p_s_pa
        } else {
            n.supply_pressure_pa
        };
        let ff = self.ff_gain(vd, f_meas, ps);
        let u_unsat = p.kp_per_m * e + self.integral + p.kd_s_per_m * (vd - self.vel) + ff * vd;
        let u = u_unsat.clamp(-1.0, 1.0);
        // Back-calculation anti-windup, then the integral bound.
        self.integral += dt * (p.ki_per_m_s * e + (u - u_unsat) / p.antiwindup_tracking_s);
        self.integral = self.integral.clamp(-p.integral_limit, p.integral_limit);
        if !self.integral.is_finite() {
            self.integral = 0.0;
        }
        let cmd = sanitize_command(Command { u_a: u, u_b: -u });
        // The meter-out side is B when extending (u > 0), A when retracting.
        let p_ret = if u >= 0.0 { m.p_b_pa } else { m.p_a_pa };
        let p_drive = if u >= 0.0 { m.p_a_pa } else { m.p_b_pa };
        let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.tel = Telemetry {
            velocity_estimate_m_s: fin(self.vel),
            pressure_estimate_pa: fin(p_drive),
            // No funnel: absent (NaN, logged as null), not a zero-width one.
            funnel_upper_m: f64::NAN,
            funnel_lower_m: f64::NAN,
            s1: fin(-e),
            mode: if u >= 0.0 { 1 } else { -1 },
            return_setpoint_pa: 0.0,
            return_pressure_pa: fin(p_ret),
            position_estimate_m: fin(yf),
            error_m: fin(-e),
            load_chamber: if u >= 0.0 { 0 } else { 1 },
            blend: 1.0,
            ..Telemetry::default()
        };
        let _ = &self.nominal;
        cmd
    }

    fn telemetry(&self) -> Telemetry {
        self.tel
    }

    fn funnel_violations(&self) -> u64 {
        0
    }

    fn name(&self) -> &'static str {
        "pid"
    }
}
