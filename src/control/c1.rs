//! C1 (the paper's adaptive fuzzy prescribed-performance output-feedback
//! controller) and C2 (the same with `s1 = e_y`, no PPC): one type with a flag.
//!
//! Per tick: K-filter step (position, with the measured pressure force as a
//! known input; states x1, x2 and the unknown acceleration d) -> IMS mode
//! logic -> PPC transform -> three backstepping steps with DSC filters and
//! fuzzy compensation: a velocity alpha2, a load-chamber pressure alpha3 from
//! the force it needs, and a pressure-rate command `v` closing on the measured
//! load-chamber pressure -> valve layer (`Q = a alpha2 + V v / beta`, orifice
//! inversion) -> return-pressure controller for the low chamber -> blend.
//!
//! Internal units: x1 [mm], x2 [mm/s], d [mm/s^2], pressures [MPa], v [MPa/s];
//! e_y and the funnel in piston metres. See `docs/controllers.md` for every
//! symbol and every departure from the paper.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::auto::AutoOr;
use super::dsc::DscFilter;
use super::error::check;
use super::fuzzy::Fuzzy;
use super::ims_mode::{is_overrunning, Chamber, ImsModeParams, ModeManager, SwitchForce};
use super::kfilter::{a0_matrix, gains_from_poles, lyapunov_certificate, KFilter, KInputs};
use super::ppc::Funnel;
use super::return_pressure::{
    ReturnInputs, ReturnPressureController, ReturnPressureParams, SetpointRamp,
};
use super::valve_layer::{flow_to_spool, LowPass, PortPressures, ValveLayerParams};
use super::{
    sanitize_command, Command, ConfigError, ControlError, JointController, Measurement,
    PlantNominal, Reference, Telemetry,
};

const MM: f64 = 1e3; // mm per m
const MPA: f64 = 1e-6; // MPa per Pa
/// Input gain of the observer's x2 row: x3 is the unknown acceleration d itself.
const OBS_H: f64 = 1.0;

/// C1/C2 gains (key `controller.c1`; C2 uses the same table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct C1Params {
    /// Eigenvalues of the observer matrix A0 [1/s], real and < 0 (default -30 each;
    /// the boom -25 in the scenarios).
    pub observer_poles: [f64; 3],
    /// RK4 sub-steps of the observer per control period [-] (typical 10).
    pub observer_substeps: usize,
    /// Backstepping gains c1, c2, c3 [1/s] (default 5, 10, 20: the 10 ms loop with a
    /// 25 Hz spool carries a pressure loop of ~c2 + c3 = 30 rad/s).
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
    /// DSC filter time constants [s] (default 0.04 and 0.02; paper: tau2 = 0.05, its
    /// tau3 = 1500 is not a time constant).
    pub tau2_s: f64,
    pub tau3_s: f64,
    /// Funnel start F(0) [m] of piston travel, or "auto": `max(4 l_inf, l0_auto_margin |e0| / delta)`.
    pub l0_m: AutoOr<f64>,
    /// Margin of the automatic F(0): the initial error sits at 1/margin of the edge [-] (typical 2).
    pub l0_auto_margin: f64,
    /// Funnel end F(inf) [m] (the steady bound is delta * l_inf: 0.016 -> about +-1.5 mm;
    /// it must hold the observer's position noise, ~0.1 mm rms and 0.5 mm peaks on the twin).
    pub l_inf_m: f64,
    /// Funnel decay rate kappa [1/s] (paper 0.5).
    pub kappa: f64,
    /// Edge factors: -delta_lo F < e_y < delta_hi F (paper 0.1 and 0.095).
    pub delta_lo: f64,
    pub delta_hi: f64,
    /// Fraction of the half-width kept free when a measured error is clamped [-] (typical 0.01).
    pub edge_margin: f64,
    /// Fuzzy adaptation gain gamma [1/s^2 per unit of s1] (paper 1; default 50: with the
    /// 1/r0 of step 1 the fuzzy term is an integral of the error of gain ~0.3 gamma).
    pub fuzzy_gamma: f64,
    /// Fuzzy sigma-modification [-] as in W' = gamma (s1 phi - sigma W) (paper 1; default
    /// 0.02: leak gamma sigma = 1/s, below it the weights drift apart on noise).
    pub fuzzy_sigma: f64,
    /// Initial fuzzy weights [1/s] (the paper prints four values, 0.1 0.5 0.7 0.9, for five rules).
    pub fuzzy_init_weights: [f64; 5],
    /// Fuzzy input = scale * e_y / (delta F) [-], so the funnel edge maps to +-scale (typical 2).
    pub fuzzy_input_scale: f64,
    /// Bound on |W_i| [1/s].
    pub fuzzy_max_weight: f64,
    /// The adaptation is driven by the error only up to this size [m] (typical
    /// 1e-3): larger errors (a load dumped, a valve at full opening) scale the
    /// drive down to it, so the weights do not wind up in a transient that the
    /// other terms handle.
    pub fuzzy_adapt_error_m: f64,
    /// Robust term of step 1: -s1 X^2 / sqrt(s1^2 X^2 + eps^2); X [1/s] (typical 0.5).
    pub robust_gain: f64,
    /// Smooth-saturation width eps [1/s] (paper 0.1).
    pub smooth_eps: f64,
    /// Limit on the velocity virtual control [m/s].
    pub velocity_limit_m_s: f64,
    /// Limit on the feedback part of the velocity virtual control, alpha2 - y_d' [m/s]
    /// (typical 0.1): a large initial error is closed at this speed instead of at
    /// c1 * e (a 5 cm error asked 0.25 m/s and threw the piston against the load).
    pub feedback_velocity_limit_m_s: f64,
    /// C2 only: s1 = e_y / scale [m] (paper: 1, s1 = e_y in metres).
    pub c2_error_scale_m: f64,
    /// Cap on the barrier gain r/r0 in step 1 [-] (>= 1; default 2). Unbounded in the
    /// continuous-time proof; a sampled loop with noisy measurements needs a bound.
    pub ppc_gain_cap: f64,
    /// Cut-off of the low-pass on the barrier gain [Hz] (typical 5).
    pub ppc_gain_filter_hz: f64,
    /// Error fed to the PPC transform and counted for violations: "measured" (y - y_d)
    /// or "observer" (x1_hat - y_d, less noisy).
    pub ppc_error_source: ErrorSource,
    /// Velocity in the ports' flow terms `a x2`: "desired" (alpha2_bar) or "estimate" (x2_hat).
    pub flow_velocity: FlowVelocity,
    /// Weight w of the measured pressure force in the observer's known acceleration
    /// `x2' = w F_meas / m + f2 + d` [-] in [0, 1]: 1 = the measured force is known and
    /// d is the load (gravity, soil, friction) over m; 0 = a kinematic observer, d the
    /// whole acceleration. Step 2 asks `F_d = (1 - w) F_meas + m (x2_d' - f2 - d)`.
    /// Small reflected masses (bucket) and abrupt loads (soil) want 0: there a kN of
    /// force error is tens of m/s^2 of observer transient (typical 1 boom, 0 bucket).
    pub force_input_weight: f64,
    /// Lead of the ports' velocity flow term [s]: `a (alpha2_bar + lead alpha2_bar')`,
    /// for the spool's lag (`~2 zeta / w_n` = 9 ms at 25 Hz, 0.7) and the half
    /// sample of the hold (typical 0.014; 0 = off).
    pub flow_lead_s: f64,
    pub return_pressure: ReturnPressureParams,
    pub valve: ValveLayerParams,
    pub ims: ImsModeParams,
}

impl Default for C1Params {
    fn default() -> Self {
        Self {
            observer_poles: [-30.0, -30.0, -30.0],
            observer_substeps: 10,
            c1: 5.0,
            c2: 10.0,
            c3: 20.0,
            tau2_s: 0.04,
            tau3_s: 0.02,
            l0_m: AutoOr::Auto,
            l0_auto_margin: 2.0,
            l_inf_m: 0.016,
            kappa: 0.5,
            delta_lo: 0.1,
            delta_hi: 0.095,
            edge_margin: 0.01,
            fuzzy_gamma: 50.0,
            fuzzy_sigma: 0.02,
            fuzzy_init_weights: [0.0; 5],
            fuzzy_input_scale: 2.0,
            fuzzy_max_weight: 100.0,
            fuzzy_adapt_error_m: 1.0e-3,
            robust_gain: 0.5,
            smooth_eps: 0.1,
            velocity_limit_m_s: 0.5,
            feedback_velocity_limit_m_s: 0.1,
            c2_error_scale_m: 1.0,
            ppc_gain_cap: 2.0,
            ppc_gain_filter_hz: 5.0,
            ppc_error_source: ErrorSource::Observer,
            flow_velocity: FlowVelocity::Desired,
            flow_lead_s: 0.015,
            force_input_weight: 1.0,
            return_pressure: ReturnPressureParams::default(),
            valve: ValveLayerParams::default(),
            ims: ImsModeParams::default(),
        }
    }
}

impl C1Params {
    pub const PREFIX: &'static str = "controller.c1";

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_at(Self::PREFIX)
    }

    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        for (i, pole) in self.observer_poles.iter().enumerate() {
            check(
                p,
                &format!("observer_poles[{i}]"),
                *pole,
                *pole < 0.0 && *pole > -1.0e4,
                "in (-1e4, 0)",
            )?;
        }
        let n = self.observer_substeps as f64;
        check(
            p,
            "observer_substeps",
            n,
            self.observer_substeps >= 1 && self.observer_substeps <= 1000,
            "in [1, 1000]",
        )?;
        check(p, "c1", self.c1, self.c1 > 0.0, "> 0")?;
        check(p, "c2", self.c2, self.c2 > 0.0, "> 0")?;
        check(p, "c3", self.c3, self.c3 > 0.0, "> 0")?;
        check(
            p,
            "tau2_s",
            self.tau2_s,
            self.tau2_s > 0.0 && self.tau2_s < 10.0,
            "in (0, 10)",
        )?;
        check(
            p,
            "tau3_s",
            self.tau3_s,
            self.tau3_s > 0.0 && self.tau3_s < 10.0,
            "in (0, 10)",
        )?;
        if let AutoOr::Value(l0) = self.l0_m {
            check(p, "l0_m", l0, l0 >= self.l_inf_m, "\"auto\" or >= l_inf_m")?;
        }
        check(
            p,
            "l0_auto_margin",
            self.l0_auto_margin,
            self.l0_auto_margin > 1.0,
            "> 1",
        )?;
        check(p, "l_inf_m", self.l_inf_m, self.l_inf_m > 0.0, "> 0")?;
        check(p, "kappa", self.kappa, self.kappa > 0.0, "> 0")?;
        check(p, "delta_lo", self.delta_lo, self.delta_lo > 0.0, "> 0")?;
        check(p, "delta_hi", self.delta_hi, self.delta_hi > 0.0, "> 0")?;
        check(
            p,
            "edge_margin",
            self.edge_margin,
            self.edge_margin > 0.0 && self.edge_margin < 0.5,
            "in (0, 0.5)",
        )?;
        check(
            p,
            "fuzzy_gamma",
            self.fuzzy_gamma,
            self.fuzzy_gamma >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "fuzzy_sigma",
            self.fuzzy_sigma,
            self.fuzzy_sigma >= 0.0,
            ">= 0",
        )?;
        for (i, w) in self.fuzzy_init_weights.iter().enumerate() {
            check(
                p,
                &format!("fuzzy_init_weights[{i}]"),
                *w,
                w.abs() <= self.fuzzy_max_weight,
                "within +-fuzzy_max_weight",
            )?;
        }
        check(
            p,
            "fuzzy_input_scale",
            self.fuzzy_input_scale,
            self.fuzzy_input_scale > 0.0,
            "> 0",
        )?;
        check(
            p,
            "fuzzy_max_weight",
            self.fuzzy_max_weight,
            self.fuzzy_max_weight > 0.0,
            "> 0",
        )?;
        check(
            p,
            "fuzzy_adapt_error_m",
            self.fuzzy_adapt_error_m,
            self.fuzzy_adapt_error_m > 0.0,
            "> 0",
        )?;
        check(
            p,
            "robust_gain",
            self.robust_gain,
            self.robust_gain >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "smooth_eps",
            self.smooth_eps,
            self.smooth_eps > 0.0,
            "> 0",
        )?;
        check(
            p,
            "velocity_limit_m_s",
            self.velocity_limit_m_s,
            self.velocity_limit_m_s > 0.0,
            "> 0",
        )?;
        check(
            p,
            "feedback_velocity_limit_m_s",
            self.feedback_velocity_limit_m_s,
            self.feedback_velocity_limit_m_s > 0.0,
            "> 0",
        )?;
        check(
            p,
            "c2_error_scale_m",
            self.c2_error_scale_m,
            self.c2_error_scale_m > 0.0,
            "> 0",
        )?;
        check(
            p,
            "force_input_weight",
            self.force_input_weight,
            (0.0..=1.0).contains(&self.force_input_weight),
            "in [0, 1]",
        )?;
        check(
            p,
            "flow_lead_s",
            self.flow_lead_s,
            (0.0..0.1).contains(&self.flow_lead_s),
            "in [0, 0.1)",
        )?;
        check(
            p,
            "ppc_gain_cap",
            self.ppc_gain_cap,
            self.ppc_gain_cap >= 1.0,
            ">= 1",
        )?;
        check(
            p,
            "ppc_gain_filter_hz",
            self.ppc_gain_filter_hz,
            self.ppc_gain_filter_hz > 0.0,
            "> 0",
        )?;
        self.return_pressure
            .validate_at(&format!("{p}.return_pressure"))?;
        self.valve.validate_at(&format!("{p}.valve"))?;
        self.ims.validate_at(&format!("{p}.ims"))?;
        Ok(())
    }

    /// The funnel for an initial error `e0` [m] (resolves `l0_m = "auto"`).
    pub fn funnel(&self, e0: f64) -> Funnel {
        let delta = if e0 >= 0.0 {
            self.delta_hi
        } else {
            self.delta_lo
        };
        let l0 = self
            .l0_m
            .resolve(|| (4.0 * self.l_inf_m).max(self.l0_auto_margin * e0.abs() / delta));
        Funnel {
            l0,
            l_inf: self.l_inf_m,
            kappa: self.kappa,
            delta_lo: self.delta_lo,
            delta_hi: self.delta_hi,
            edge_margin: self.edge_margin,
        }
    }
}

/// Source of the tracking error used by the first surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ErrorSource {
    #[default]
    Measured,
    Observer,
}

/// Which controller the struct runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Variant {
    /// With the PPC transform.
    C1,
    /// `s1 = e_y / c2_error_scale_m`, `r = 1 / c2_error_scale_m`, every other gain the same.
    C2,
}

/// Which velocity the flow terms of the two ports use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FlowVelocity {
    /// The filtered virtual control alpha2_bar (desired velocity): the valves
    /// act as a velocity source and the oil column's stiffness pulls the
    /// piston onto it; observer noise reaches the flow only through c2.
    #[default]
    Desired,
    /// The observer's x2_hat (exact backstepping cancellation of `-beta a x2 / V`).
    Estimate,
}

/// The C1/C2 controller of one joint.
#[derive(Clone, Debug)]
pub struct C1Controller {
    pub params: C1Params,
    pub nominal: PlantNominal,
    pub variant: Variant,
    dt: f64,
    kf: KFilter,
    dsc2: DscFilter,
    dsc3: DscFilter,
    fuzzy: Fuzzy,
    funnel: Funnel,
    modes: ModeManager,
    rp: ReturnPressureController,
    ramp: SetpointRamp,
    lp_a: LowPass,
    lp_b: LowPass,
    lp_s: LowPass,
    gain_lpf: LowPass,
    raise_lpf: LowPass,
    flow_raise_lpf: LowPass,
    t0: Option<f64>,
    t_prev: f64,
    y_prev_mm: f64,
    /// Known acceleration (measured cylinder force / m) at the previous tick [mm/s^2].
    acc_prev: f64,
    /// Net force asked for at the previous tick [N] (mode logic).
    force_desired_n: f64,
    last_cmd: Command,
    blend_from: Command,
    violations: u64,
    numeric_resets: u64,
    tel: Telemetry,
}

impl C1Controller {
    /// Build C1 or C2; checks the parameters and that the observer matrix A0 is
    /// Hurwitz (Lyapunov `A0'P + P A0 = -I` has `P > 0`).
    pub fn new(
        params: &C1Params,
        nominal: &PlantNominal,
        dt_control: f64,
        variant: Variant,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        super::interface::check_plant_and_period(nominal, dt_control)?;
        // RK4 stability of the observer sub-steps.
        let pmax = params
            .observer_poles
            .iter()
            .fold(0.0_f64, |a, p| a.max(p.abs()));
        let hs = dt_control / params.observer_substeps as f64;
        check(
            C1Params::PREFIX,
            "observer_substeps",
            params.observer_substeps as f64,
            pmax * hs < 1.5,
            &format!(
                ">= {:.0} for these poles and dt (|pole| * dt / substeps < 1.5)",
                (pmax * dt_control / 1.5).ceil()
            ),
        )?;
        let k = gains_from_poles(params.observer_poles, OBS_H);
        lyapunov_certificate(&a0_matrix(&k, OBS_H))
            .map_err(|detail| ControlError::ObserverUnstable { detail })?;
        // The low set points must be reachable through a meter-out edge.
        let rp = &params.return_pressure;
        let p_min = nominal.tank_pressure_pa + 0.02e6;
        check(
            &format!("{}.return_pressure", C1Params::PREFIX),
            "setpoint_pa",
            rp.setpoint_pa,
            rp.setpoint_pa >= p_min,
            &format!(">= plant.tank_pressure_pa + 0.02e6 = {p_min}"),
        )?;
        check(
            &format!("{}.return_pressure", C1Params::PREFIX),
            "anticavitation_setpoint_pa",
            rp.anticavitation_setpoint_pa,
            rp.anticavitation_setpoint_pa >= p_min,
            &format!(">= plant.tank_pressure_pa + 0.02e6 = {p_min}"),
        )?;
        let kf = KFilter::new(params.observer_poles, OBS_H, params.observer_substeps);
        let vp = &params.valve;
        Ok(Self {
            params: params.clone(),
            nominal: nominal.clone(),
            variant,
            dt: dt_control,
            kf,
            dsc2: DscFilter::new(params.tau2_s),
            dsc3: DscFilter::new(params.tau3_s),
            fuzzy: Fuzzy::new(
                params.fuzzy_init_weights,
                params.fuzzy_gamma,
                params.fuzzy_sigma,
                params.fuzzy_max_weight,
            ),
            funnel: params.funnel(0.0),
            modes: ModeManager::new(&params.ims),
            rp: ReturnPressureController::new(&params.return_pressure, nominal.bulk_modulus_pa),
            ramp: SetpointRamp::constant(params.return_pressure.setpoint_pa),
            lp_a: LowPass::new(vp.pressure_filter_hz),
            lp_b: LowPass::new(vp.pressure_filter_hz),
            lp_s: LowPass::new(vp.pressure_filter_hz),
            gain_lpf: LowPass::new(params.ppc_gain_filter_hz),
            raise_lpf: LowPass::new(params.return_pressure.setpoint_filter_hz),
            flow_raise_lpf: LowPass::new(params.return_pressure.flow_setpoint_filter_hz),
            t0: None,
            t_prev: 0.0,
            y_prev_mm: 0.0,
            acc_prev: 0.0,
            force_desired_n: 0.0,
            last_cmd: Command::default(),
            blend_from: Command::default(),
            violations: 0,
            numeric_resets: 0,
            tel: Telemetry::default(),
        })
    }

    pub fn c1(
        params: &C1Params,
        nominal: &PlantNominal,
        dt_control: f64,
    ) -> Result<Self, ControlError> {
        Self::new(params, nominal, dt_control, Variant::C1)
    }

    pub fn c2(
        params: &C1Params,
        nominal: &PlantNominal,
        dt_control: f64,
    ) -> Result<Self, ControlError> {
        Self::new(params, nominal, dt_control, Variant::C2)
    }

    /// Refuse a start whose initial error lies outside a fixed (non-"auto") funnel.
    /// With `l0_m = "auto"` this never fails. `update` itself never refuses:
    /// it widens F(0) to fit and counts one violation.
    pub fn check_initial(&self, m: &Measurement, r: &Reference) -> Result<(), ControlError> {
        if self.variant == Variant::C2 {
            return Ok(());
        }
        let e0 = m.position_m - r.position_m;
        if let AutoOr::Value(_) = self.params.l0_m {
            let f = self.params.funnel(e0);
            if e0 <= f.lower(0.0) || e0 >= f.upper(0.0) {
                return Err(ControlError::InitialErrorOutsideFunnel {
                    error_m: e0,
                    lower_m: f.lower(0.0),
                    upper_m: f.upper(0.0),
                    t_s: m.t,
                });
            }
        }
        Ok(())
    }

    /// The funnel in use (after the first update).
    pub fn funnel(&self) -> Funnel {
        self.funnel
    }

    /// The observer (for tests and logs): x1 [mm], x2 [mm/s], x3 = d [mm/s^2].
    pub fn observer(&self) -> &KFilter {
        &self.kf
    }

    /// The observer's unknown force on the piston [N] (positive pushes the pins
    /// apart): `m_eq d_hat`, i.e. gravity, soil, Coulomb friction and mass error.
    pub fn load_force_estimate_n(&self) -> f64 {
        self.kf.estimate()[2] / MM * self.nominal.mass_eq_kg
    }

    /// Current low set point, by mode.
    fn low_target(&self) -> f64 {
        let rp = &self.params.return_pressure;
        if is_overrunning(self.modes.load, self.modes.direction) {
            rp.anticavitation_setpoint_pa
        } else {
            rp.setpoint_pa
        }
    }

    /// Pressure level the two chambers meet at when the load crosses over [Pa]:
    /// the low set point, or the minimum load-chamber pressure if higher.
    fn crossover_level(&self) -> f64 {
        self.low_target()
            .max(self.params.return_pressure.min_load_pressure_pa)
    }

    /// Low set point that keeps the load chamber at `min_load_pressure_pa` under the
    /// measured net force: `p_l >= (|a_c| p_min - F_c) / |a_l|`, `F_c` the force the load
    /// chamber carries (`+F` for A, `-F` for B).
    fn raised_low_setpoint(&self) -> f64 {
        let rp = &self.params.return_pressure;
        if rp.min_load_pressure_pa <= 0.0 {
            return 0.0;
        }
        let n = &self.nominal;
        let f = self.modes.net_force_n();
        let (ac, al, fc) = match self.modes.load {
            Chamber::A => (n.area_a_m2, n.area_b_m2, f),
            Chamber::B => (n.area_b_m2, n.area_a_m2, -f),
        };
        ((ac * rp.min_load_pressure_pa - fc) / al).clamp(0.0, rp.max_setpoint_pa)
    }

    /// Known acceleration of the piston [mm/s^2]: the measured (filtered)
    /// pressure force plus the nominal known load, over the nominal mass.
    fn known_accel(&self) -> f64 {
        let n = &self.nominal;
        let (pa, pb, _) = self.filtered();
        self.params.force_input_weight * MM * (n.area_a_m2 * pa - n.area_b_m2 * pb) / n.mass_eq_kg
            + MM * n.load_force_n / n.mass_eq_kg
    }

    fn filtered(&self) -> (f64, f64, f64) {
        (self.lp_a.get(), self.lp_b.get(), self.lp_s.get())
    }

    /// Supply pressure for the inversion: filtered measurement if plausible, else nominal.
    fn supply(&self) -> f64 {
        let ps = self.lp_s.get();
        if ps.is_finite() && ps > self.nominal.tank_pressure_pa + 0.5e6 {
            ps
        } else {
            self.nominal.supply_pressure_pa
        }
    }

    /// Load-chamber pressure [MPa] that gives the net force `f_n` [N] with the
    /// low chamber at its measured pressure.
    fn chamber_pressure_for(&self, f_n: f64) -> f64 {
        let n = &self.nominal;
        let load = self.modes.load;
        let (pa, pb, _) = self.filtered();
        let p_l = load.other().pick(pa, pb);
        (f_n - load.other().signed_area(n) * p_l) / load.signed_area(n) * MPA
    }

    /// Initialise every state from the first measurement.
    fn initialise(&mut self, m: &Measurement, r: &Reference, y_mm: f64) {
        self.t0 = Some(m.t);
        self.t_prev = m.t;
        self.y_prev_mm = y_mm;
        let e0 = m.position_m - r.position_m;
        self.funnel = self.params.funnel(e0);
        if self.variant == Variant::C1
            && (e0 <= self.funnel.lower(0.0) || e0 >= self.funnel.upper(0.0))
        {
            // Fixed l0 too small: widen F(0) to fit (see check_initial) and count it.
            let delta = if e0 >= 0.0 {
                self.params.delta_hi
            } else {
                self.params.delta_lo
            };
            self.funnel.l0 = self.params.l0_auto_margin * e0.abs() / delta;
            self.violations += 1;
        }
        let (pa, pb, _) = self.filtered();
        let level = self
            .params
            .return_pressure
            .setpoint_pa
            .max(self.params.return_pressure.min_load_pressure_pa);
        let _ = self
            .modes
            .update(m.t, self.dt, r.velocity_m_s, pa, pb, level, &self.nominal);
        let p_low = self.modes.load.other().pick(pa, pb);
        self.ramp = SetpointRamp {
            from: p_low,
            to: self.low_target(),
            t_start: m.t,
            duration: self.params.return_pressure.setpoint_ramp_s,
        };
        // Observer at rest and in static equilibrium: the unknown acceleration
        // cancels the known one.
        let acc = self.known_accel();
        self.acc_prev = acc;
        self.kf.reset_to(Vector3::new(y_mm, 0.0, -acc));
        self.force_desired_n = self.nominal.area_a_m2 * pa - self.nominal.area_b_m2 * pb;
        self.rp.reset();
    }

    /// Load chamber swapped: the observer (position, velocity, load) does not
    /// depend on the roles; restart the pressure target's DSC filter on the new
    /// chamber, the low chamber's estimates and its set-point ramp.
    fn on_load_switch(&mut self, t: f64) {
        let (pa, pb, _) = self.filtered();
        let p_new = self.modes.load.pick(pa, pb) * MPA;
        self.dsc3.reset(p_new);
        self.rp.reset();
        let p_low_now = self.modes.load.other().pick(pa, pb);
        self.raise_lpf.value = Some(p_low_now);
        self.ramp = SetpointRamp {
            from: p_low_now,
            to: self.low_target(),
            t_start: t,
            duration: self.params.return_pressure.setpoint_ramp_s,
        };
        self.blend_from = self.last_cmd;
    }

    fn states_finite(&self) -> bool {
        self.kf.is_finite()
            && self.dsc2.value.is_finite()
            && self.dsc3.value.is_finite()
            && self.fuzzy.weights.iter().all(|w| w.is_finite())
            && self.rp.rho_hat.is_finite()
            && self.rp.theta_q_lpm.is_finite()
    }

    fn step(&mut self, m: &Measurement, r: &Reference) -> Command {
        let n = self.nominal.clone();
        let p = self.params.clone();
        // Inputs, with non-finite samples replaced by the last good ones.
        let y_mm = if m.position_m.is_finite() {
            m.position_m * MM
        } else {
            self.y_prev_mm
        };
        let x_p = y_mm / MM;
        let dt = if self.t0.is_some() && (m.t - self.t_prev).is_finite() && m.t - self.t_prev > 0.0
        {
            m.t - self.t_prev
        } else {
            self.dt
        };
        self.lp_a.step(m.p_a_pa, dt);
        self.lp_b.step(m.p_b_pa, dt);
        self.lp_s.step(m.p_s_pa, dt);
        let fin0 = |v: f64| if v.is_finite() { v } else { 0.0 };
        let yd = if r.position_m.is_finite() {
            r.position_m
        } else {
            x_p
        };
        let (yd_dot, yd_ddot) = (fin0(r.velocity_m_s), fin0(r.accel_m_s2));
        let r = Reference {
            position_m: yd,
            velocity_m_s: yd_dot,
            accel_m_s2: yd_ddot,
        };
        let first = self.t0.is_none();
        if first {
            self.initialise(m, &r, y_mm);
        }
        let t_rel = m.t - self.t0.unwrap_or(m.t);
        let (pa, pb, _) = self.filtered();
        let ps = self.supply();

        // 1. Observer over the last period: position with a first-order hold,
        //    the measured force's acceleration at the mean of the two ticks.
        let acc = self.known_accel();
        if !first {
            let inp = KInputs {
                y0: self.y_prev_mm,
                y1: y_mm,
                v: 0.0,
                f2_const: 0.5 * (self.acc_prev + acc),
                f2_lin: -n.viscous_n_s_per_m / n.mass_eq_kg,
                f3_lin: 0.0,
            };
            self.kf.step(dt, &inp);
        }
        self.acc_prev = acc;

        // 2. Mode logic.
        if !first {
            let f_switch = match p.ims.switch_force {
                SwitchForce::Desired => self.force_desired_n,
                SwitchForce::Measured => n.area_a_m2 * pa - n.area_b_m2 * pb,
            };
            let ev =
                self.modes
                    .update_with_force(m.t, dt, yd_dot, f_switch, self.crossover_level(), &n);
            if ev.load_switched {
                self.on_load_switch(m.t);
            } else if ev.direction_switched {
                let (now, _) = self.ramp.eval(m.t);
                let target = self.low_target();
                if (target - self.ramp.to).abs() > 1.0 {
                    self.ramp = SetpointRamp {
                        from: now,
                        to: target,
                        t_start: m.t,
                        duration: p.return_pressure.setpoint_ramp_s,
                    };
                }
            }
        }
        let load = self.modes.load;
        let low = load.other();
        let x_hat = self.kf.estimate();

        // 3. First surface: PPC (C1) or the plain error (C2).
        let e_meas_m = x_p - yd;
        let e_m = match p.ppc_error_source {
            ErrorSource::Measured => e_meas_m,
            ErrorSource::Observer => x_hat[0] / MM - yd,
        };
        let ppc = self.funnel.transform(e_m, t_rel);
        if ppc.violated && self.variant == Variant::C1 {
            self.violations += 1;
        }
        // r0 = r at e_y = 0: the linear gain of the transform, so that C1 and C2
        // have the same linear gains and C1 only adds gain towards the edges.
        let (s1, r_mm, r0_mm, fdot_f, e_used_m) = match self.variant {
            Variant::C1 => (
                ppc.s1,
                ppc.r / MM,
                self.funnel.transform(0.0, t_rel).r / MM,
                ppc.f_dot_over_f,
                ppc.e_used,
            ),
            Variant::C2 => (
                e_m / p.c2_error_scale_m,
                1.0 / (p.c2_error_scale_m * MM),
                1.0 / (p.c2_error_scale_m * MM),
                0.0,
                e_m,
            ),
        };
        let delta_side = if e_used_m >= 0.0 {
            p.delta_hi
        } else {
            p.delta_lo
        };
        let z_fuzzy = p.fuzzy_input_scale * e_used_m / (delta_side * ppc.f);
        let wphi = self.fuzzy.output(z_fuzzy);
        let xsq = p.robust_gain * p.robust_gain;
        let robust = s1 * xsq / (s1 * s1 * xsq + p.smooth_eps * p.smooth_eps).sqrt();

        // 4. Step 1: velocity virtual control alpha2 [mm/s] for x2.
        let vlim = p.velocity_limit_m_s * MM;
        // Barrier gain r/r0 >= ~1, capped and low-passed (the stiffening is meant
        // for the slow error, not for the noise on it).
        let gain = self.gain_lpf.step((r_mm / r0_mm).min(p.ppc_gain_cap), dt);
        // The reference part y_d' is known analytically with its derivative y_d'':
        // it bypasses the DSC filter, which smooths only the feedback part.
        let v_fb = (e_used_m * MM * fdot_f - (p.c1 * s1 * gain + wphi + robust) / r0_mm)
            .clamp(
                -p.feedback_velocity_limit_m_s * MM,
                p.feedback_velocity_limit_m_s * MM,
            )
            .clamp(-vlim - yd_dot * MM, vlim - yd_dot * MM);
        if first {
            self.dsc2.reset(v_fb);
        }
        let (a2fb_bar, a2fb_bar_dot) = self.dsc2.step(v_fb, dt);
        let a2bar = yd_dot * MM + a2fb_bar;
        let a2bar_dot = yd_ddot * MM + a2fb_bar_dot;
        let s2 = x_hat[1] - a2bar;

        // 5. Step 2: force, then load-chamber pressure alpha3 [MPa] for x3 = p_c.
        //    x2' = F/m + f2_lin x2 + d  =>  F_d = m (alpha2_bar' - c2 s2 - f2_lin x2 - d).
        let f2_lin = -n.viscous_n_s_per_m / n.mass_eq_kg;
        let acc_d = a2bar_dot - p.c2 * s2;
        let f_meas = n.area_a_m2 * pa - n.area_b_m2 * pb;
        let f_d = (1.0 - p.force_input_weight) * f_meas
            + n.mass_eq_kg * (acc_d - f2_lin * x_hat[1] - x_hat[2]) / MM
            - n.load_force_n;
        let p_hi = ps * MPA;
        let p_lo = (n.tank_pressure_pa - 0.05e6) * MPA;
        self.force_desired_n = f_d;
        let alpha3 = self.chamber_pressure_for(f_d).clamp(p_lo, p_hi);
        if first {
            self.dsc3.reset(alpha3);
        }
        let (a3bar, a3bar_dot) = self.dsc3.step(alpha3, dt);
        let p_c = load.pick(pa, pb) * MPA;
        let s3 = p_c - a3bar;

        // 6. Step 3: pressure-rate command v [MPa/s] of the load chamber.
        let v_c = load.volume(&n, x_p);
        let kv_c = load.kv(&n);
        // Modulus at the higher of the measured and the asked-for pressure (see step 9).
        let beta_c = n.bulk_modulus_at(load.pick(pa, pb).max(a3bar / MPA));
        let vmax = beta_c / v_c * kv_c * ps.max(1e5).sqrt() * MPA;
        let v = (a3bar_dot - p.c3 * s3).clamp(-vmax, vmax);

        // 7. Fuzzy adaptation (after use).
        let drive_scale = (p.fuzzy_adapt_error_m / e_used_m.abs().max(1e-12)).min(1.0);
        self.fuzzy.adapt(s1 * drive_scale, z_fuzzy, dt);

        // 8. Valve layer of the load chamber: p_c' = beta/V (Q - a_c x2).
        let x2_flow = match p.flow_velocity {
            FlowVelocity::Desired => a2bar + p.flow_lead_s * a2bar_dot,
            FlowVelocity::Estimate => x_hat[1],
        } / MM;
        let q_c = load.signed_area(&n) * x2_flow + v_c * (v / MPA) / beta_c;
        let pr_c = PortPressures {
            chamber_pa: load.pick(pa, pb),
            supply_pa: ps,
            tank_pa: n.tank_pressure_pa,
        };
        let (u_c, q_c_ok) = flow_to_spool(q_c, kv_c, pr_c, &p.valve);
        // Meter-out edge at full opening while the piston lags alpha2 in the
        // direction of motion: the load chamber cannot slow down less (mode logic).
        self.modes.saturated = u_c <= -0.999 && s2 * x2_flow < 0.0;

        // 9. Low chamber: return / anti-cavitation pressure.
        let (p_ramp, p_ramp_dot) = self.ramp.eval(m.t);
        let raise_prev = self.raise_lpf.get();
        let raise = self.raise_lpf.step(self.raised_low_setpoint(), dt);
        // Drop the return edge needs for the reference's flow at the planned opening.
        let q_ref = low.signed_area(&n) * (yd_dot + p.flow_lead_s * yd_ddot);
        let p_flow_target = if q_ref < 0.0 && p.return_pressure.flow_opening < 1.0 {
            n.tank_pressure_pa
                + p.valve
                    .edge_drop_for(q_ref, low.kv(&n), p.return_pressure.flow_opening)
        } else {
            0.0
        };
        let flow_prev = self.flow_raise_lpf.get();
        let p_flow = self.flow_raise_lpf.step(p_flow_target, dt);
        let rate = |now: f64, prev: f64| if first { 0.0 } else { (now - prev) / dt };
        let (p_d, p_d_dot) = if raise >= p_ramp.max(p_flow) {
            (raise, rate(raise, raise_prev))
        } else if p_flow > p_ramp {
            (p_flow, rate(p_flow, flow_prev))
        } else {
            (p_ramp, p_ramp_dot)
        };
        let v_l = low.volume(&n, x_p);
        let ri = ReturnInputs {
            pressure_pa: low.pick(pa, pb),
            setpoint_pa: p_d,
            setpoint_rate_pa_s: p_d_dot,
            area_signed_m2: low.signed_area(&n),
            velocity_m_s: x2_flow,
            volume_m3: v_l,
            // The modulus at the higher of the measured pressure and the set point:
            // near vacuum the measured one is tiny and noisy and would make the
            // loop gain explode as soon as the air is compressed again.
            bulk_modulus_pa: n.bulk_modulus_at(low.pick(pa, pb).max(p_d)),
        };
        let q_l = self.rp.update(dt, &ri);
        let pr_l = PortPressures {
            chamber_pa: low.pick(pa, pb),
            supply_pa: ps,
            tank_pa: n.tank_pressure_pa,
        };
        let (u_l, _) = flow_to_spool(q_l, low.kv(&n), pr_l, &p.valve);

        // 10. Map roles to ports and blend after a swap.
        let mut cmd = match load {
            Chamber::A => Command { u_a: u_c, u_b: u_l },
            Chamber::B => Command { u_a: u_l, u_b: u_c },
        };
        let w = self.modes.blend(m.t);
        if w < 1.0 {
            cmd = Command {
                u_a: (1.0 - w) * self.blend_from.u_a + w * cmd.u_a,
                u_b: (1.0 - w) * self.blend_from.u_b + w * cmd.u_b,
            };
        }

        self.tel = Telemetry {
            velocity_estimate_m_s: x_hat[1] / MM,
            pressure_estimate_pa: load.pick(pa, pb),
            pressure_target_pa: a3bar / MPA,
            load_force_estimate_n: x_hat[2] / MM * n.mass_eq_kg,
            funnel_upper_m: self.funnel.upper(t_rel),
            funnel_lower_m: self.funnel.lower(t_rel),
            s1,
            mode: self.modes.mode(),
            return_setpoint_pa: p_d,
            return_pressure_pa: low.pick(pa, pb),
            position_estimate_m: x_hat[0] / MM,
            error_m: e_meas_m,
            s2,
            s3,
            pressure_rate_cmd_pa_s: v / MPA,
            flow_drive_m3_s: q_c_ok,
            flow_return_m3_s: q_l,
            bulk_modulus_estimate_pa: self.rp.bulk_estimate_pa(),
            flow_error_estimate_m3_s: self.rp.flow_error_estimate_m3_s(),
            fuzzy_output: wphi,
            load_chamber: if load == Chamber::A { 0 } else { 1 },
            blend: w,
            numeric_resets: self.numeric_resets,
            funnel_violations: self.violations,
        };
        self.t_prev = m.t;
        self.y_prev_mm = y_mm;
        cmd
    }
}

impl JointController for C1Controller {
    fn update(&mut self, m: &Measurement, r: &Reference) -> Command {
        let mut cmd = self.step(m, r);
        if !self.states_finite()
            || !self.tel.all_finite()
            || !cmd.u_a.is_finite()
            || !cmd.u_b.is_finite()
        {
            // Never let a non-finite value out: restart from this measurement, valves closed.
            self.numeric_resets += 1;
            let violations = self.violations;
            let resets = self.numeric_resets;
            if let Ok(fresh) = C1Controller::new(&self.params, &self.nominal, self.dt, self.variant)
            {
                *self = fresh;
            }
            self.violations = violations;
            self.numeric_resets = resets;
            cmd = Command::default();
            self.tel = Telemetry {
                numeric_resets: resets,
                funnel_violations: violations,
                ..Telemetry::default()
            };
        }
        let cmd = sanitize_command(cmd);
        self.last_cmd = cmd;
        cmd
    }

    fn telemetry(&self) -> Telemetry {
        self.tel
    }

    fn funnel_violations(&self) -> u64 {
        self.violations
    }

    fn name(&self) -> &'static str {
        match self.variant {
            Variant::C1 => "c1",
            Variant::C2 => "c2",
        }
    }
}
