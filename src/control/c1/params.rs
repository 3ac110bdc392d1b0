//! C1/C2 parameters (key `controller.c1`) and their checks.

use serde::{Deserialize, Serialize};

use super::super::auto::AutoOr;
use super::super::error::check;
use super::super::ims_mode::ImsModeParams;
use super::super::ppc::Funnel;
use super::super::return_pressure::ReturnPressureParams;
use super::super::valve_layer::ValveLayerParams;
use super::super::{ConfigError, PlantNominal};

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
    /// 25 Hz spool carries a pressure loop of ~c2 + c3 = 30 rad/s), for a loop
    /// whose delays add up to at most `reference_delay_s`.
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
    /// Delay budget the gains c1, c2, c3 are set for [s]: half a control
    /// period (the hold) + the I/O latency + the spool's lag `2 zeta / w_n`
    /// (default 0.024: the rig's 5 + 10 + 8.9 ms). Where the nominal loop's
    /// delays are longer (a slower controller, more latency, a slower
    /// spool), [`C1Params::with_nominal`] scales the three gains by
    /// `reference_delay_s / delays`, so that the pressure loop keeps its
    /// phase margin; shorter delays keep the gains.
    pub reference_delay_s: f64,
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
    /// Kept for old scenario files; no longer used (the matched C2 takes
    /// `s1 = r0 e_y`, the literal C2 `s1 = e_y` in metres) [m].
    pub c2_error_scale_m: f64,
    /// First-surface transform: "ppc" (the funnel's G, C1) or "identity"
    /// (the prescribed-performance transformation taken out: `s1 = e_y` in
    /// piston metres, step 1 on the plain error with no funnel-dependent
    /// normaliser, no `e F'/F` term: the paper's C2). Variant `c2` forces
    /// "identity".
    pub transform: Transform,
    /// Return-pressure controller of the low chamber (default true). false: the
    /// low chamber's valve is held fully open to tank (`u = -1`) whenever that
    /// chamber empties (driving modes), the paper's "without pressure control"
    /// column of Table 2; in overrunning modes (it fills) the anti-cavitation
    /// feed is kept. Variant `c1-no-rp`.
    pub return_pressure_control: bool,
    /// Fuzzy compensation W^T phi (default true). false: no fuzzy term and no
    /// adaptation. Variant `c1-no-fls`.
    pub fuzzy_enabled: bool,
    /// Observer: "measured" (the default: K-filter on x1, x2 and the unknown
    /// load d, the measured pressure force as known input, step 3 on the
    /// measured pressure), "paper" (K-filter with the load-chamber pressure
    /// as its third state, gains `paper_observer_gains`, step 3 on the
    /// estimate, the surfaces still on the estimates) or "paper_output" (the
    /// paper's position-only C1: the K-filters from the measured position
    /// alone, the backstepping surfaces on the filter states, the control
    /// driving the last filter state, sub-stepped `observer_substeps` times
    /// per tick; variant `c1-output` with the paper's gains).
    pub observer: ObserverKind,
    /// Gains k1, k2, k3 of the paper's observer, in x1 [m], x2 [m/s],
    /// x3 [MPa], h = A_in/m [m/s^2 per MPa] (paper: 101, 9501, 2.2e5).
    pub paper_observer_gains: [f64; 3],
    /// Saturation handling (default true): while the load chamber's valve is
    /// at `saturation_threshold` of full opening, or the asked-for pressure
    /// or pressure rate is clipped by the supply, the barrier gain and the
    /// fuzzy weights are frozen and the funnel is relaxed so the error stays
    /// at `1/l0_auto_margin` of its edge; afterwards the relaxation decays with
    /// `saturation_relax_tau_s`. Saturated time and violations are counted apart.
    pub saturation_handling: bool,
    /// The barrier's nonlinear part `G(e) - r0 e` on the low-passed error
    /// (`ppc_gain_filter_hz`), the linear part `r0 e` on the raw one (default
    /// true): noise near a tight funnel's edge then sees C2's linear gain only.
    pub barrier_on_slow_error: bool,
    /// |u| at or above which a valve counts as saturated [-] (typical 0.999).
    pub saturation_threshold: f64,
    /// Time constant of the funnel relaxation's decay after saturation [s] (typical 0.5).
    pub saturation_relax_tau_s: f64,
    /// Cap on the barrier gain r/r0 that multiplies step 1's surface [-]
    /// (> 0; default 1: no multiplication, the surface's own slope is
    /// bounded by `barrier_slope_limit`; below 1 it weakens the barrier's
    /// part). Above 1 the loop's gain near the edge grows as `cap r/r0`,
    /// past what the delays allow.
    pub ppc_gain_cap: f64,
    /// Limit on the slope of step 1's surface as a multiple of its slope at
    /// zero error [-] (>= 1): the transform G is continued as a straight line
    /// where its slope r reaches `limit r0`, so the position loop's local gain
    /// never exceeds `c1 limit`. "auto" (default): the largest gain that
    /// keeps a 45 degree phase margin behind the loop's lags at the rated
    /// payload, `limit = max(1, (pi/4) / (c1 T))` with `T` the lag sum of
    /// [`C1Params::loop_lag_s`] ([`C1Params::auto_barrier_slope_limit`]).
    pub barrier_slope_limit: AutoOr<f64>,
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
    /// "auto" (default): 1 where the transducers' noise, as acceleration
    /// `sigma_p sqrt(A_A^2 + A_B^2) / m`, is below what the kinematic observer
    /// makes of the position noise, `sigma_x |pole|^2` (the slowest observer
    /// pole), else 0 (from the nominal model and its sensors,
    /// [`C1Params::auto_force_input_weight`]): the boom and arm get 1, the
    /// bucket (small reflected mass) 0.
    pub force_input_weight: AutoOr<f64>,
    /// Lead of the ports' velocity flow term [s]: `a (alpha2_bar + lead alpha2_bar')`.
    /// "auto" (default): the spool's lag `2 zeta / w_n` of the nominal valve
    /// (8.9 ms at 25 Hz, 0.7) plus half a control period (the hold):
    /// 13.9 ms at 10 ms. 0 = off.
    pub flow_lead_s: AutoOr<f64>,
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
            reference_delay_s: 0.024,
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
            transform: Transform::Ppc,
            return_pressure_control: true,
            fuzzy_enabled: true,
            observer: ObserverKind::Measured,
            paper_observer_gains: [101.0, 9501.0, 2.2e5],
            saturation_handling: true,
            barrier_on_slow_error: true,
            saturation_threshold: 0.999,
            saturation_relax_tau_s: 0.5,
            ppc_gain_cap: 1.0,
            barrier_slope_limit: AutoOr::Auto,
            ppc_gain_filter_hz: 5.0,
            ppc_error_source: ErrorSource::Observer,
            flow_velocity: FlowVelocity::Desired,
            flow_lead_s: AutoOr::Auto,
            force_input_weight: AutoOr::Auto,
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
            "reference_delay_s",
            self.reference_delay_s,
            self.reference_delay_s > 0.0 && self.reference_delay_s < 1.0,
            "in (0, 1)",
        )?;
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
        for (i, k) in self.paper_observer_gains.iter().enumerate() {
            check(
                p,
                &format!("paper_observer_gains[{i}]"),
                *k,
                *k > 0.0 && k.is_finite(),
                "> 0",
            )?;
        }
        check(
            p,
            "saturation_threshold",
            self.saturation_threshold,
            self.saturation_threshold > 0.5 && self.saturation_threshold <= 1.0,
            "in (0.5, 1]",
        )?;
        check(
            p,
            "saturation_relax_tau_s",
            self.saturation_relax_tau_s,
            self.saturation_relax_tau_s > 0.0 && self.saturation_relax_tau_s < 100.0,
            "in (0, 100)",
        )?;
        if let AutoOr::Value(w) = self.force_input_weight {
            check(
                p,
                "force_input_weight",
                w,
                (0.0..=1.0).contains(&w),
                "\"auto\" or in [0, 1]",
            )?;
        }
        if let AutoOr::Value(l) = self.flow_lead_s {
            check(
                p,
                "flow_lead_s",
                l,
                (0.0..0.1).contains(&l),
                "\"auto\" or in [0, 0.1)",
            )?;
        }
        if let AutoOr::Value(l) = self.barrier_slope_limit {
            check(p, "barrier_slope_limit", l, l >= 1.0, "\"auto\" or >= 1")?;
        }
        check(
            p,
            "ppc_gain_cap",
            self.ppc_gain_cap,
            self.ppc_gain_cap > 0.0,
            "> 0",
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

    /// These gains for a controller on the plant `n` believes in, at the
    /// control period `dt_s`: the facts of the valve in the valve layer
    /// ([`ValveLayerParams::with_valve_of`]) and every "auto" that follows
    /// from the nominal model resolved (`flow_lead_s`, `force_input_weight`).
    /// `C1Controller::new` runs on this.
    pub fn with_nominal(&self, n: &PlantNominal, dt_s: f64) -> C1Params {
        let mut p = self.clone();
        p.valve = self.valve.with_valve_of(n);
        p.flow_lead_s = AutoOr::Value(self.flow_lead_s.resolve(|| n.spool_lag_s() + 0.5 * dt_s));
        p.force_input_weight = AutoOr::Value(
            self.force_input_weight
                .resolve(|| self.auto_force_input_weight(n)),
        );
        let k = self.delay_scale(n, dt_s);
        p.c1 *= k;
        p.c2 *= k;
        p.c3 *= k;
        p.barrier_slope_limit = AutoOr::Value(
            self.barrier_slope_limit
                .resolve(|| p.auto_barrier_slope_limit(n, dt_s)),
        );
        p
    }

    /// The oil column's natural frequency [rad/s] at mid stroke with the
    /// rated payload, `sqrt(beta (A_A^2/V_A + A_B^2/V_B) / m_rated)`, and its
    /// damping by the s2-s3 pair of steps 2 and 3, `(c2 + c3) / (2 sqrt(c2 c3
    /// + w_h^2))` (docs/controllers.md), at most 1.
    pub fn oil_column(&self, n: &PlantNominal) -> (f64, f64) {
        let v_a = n.dead_volume_a_m3 + 0.5 * n.area_a_m2 * n.stroke_m;
        let v_b = n.dead_volume_b_m3 + 0.5 * n.area_b_m2 * n.stroke_m;
        let stiffness =
            n.bulk_modulus_pa * (n.area_a_m2 * n.area_a_m2 / v_a + n.area_b_m2 * n.area_b_m2 / v_b);
        let w_h = (stiffness / n.mass_eq_rated_kg.max(n.mass_eq_kg)).sqrt();
        let zeta = ((self.c2 + self.c3) / (2.0 * (self.c2 * self.c3 + w_h * w_h).sqrt())).min(1.0);
        (w_h, zeta)
    }

    /// The lag sum of the position loop behind step 1 [s]: half a control
    /// period (the hold), the I/O latency, the spool's lag `2 zeta_s /
    /// w_s`, the two DSC filters `tau2 + tau3`, and the oil column at the
    /// rated payload `2 zeta_h / w_h` ([`C1Params::oil_column`]); each is
    /// the low-frequency phase of its element over frequency.
    pub fn loop_lag_s(&self, n: &PlantNominal, dt_s: f64) -> f64 {
        let (w_h, zeta_h) = self.oil_column(n);
        0.5 * dt_s
            + n.io_latency_s
            + n.spool_lag_s()
            + self.tau2_s
            + self.tau3_s
            + 2.0 * zeta_h / w_h
    }

    /// The automatic `barrier_slope_limit`: the position loop, an
    /// integrator of gain K behind the lag sum T, keeps a phase margin of
    /// 45 degrees while `K T <= pi/4`. The gain the barrier adds acts through
    /// its own low-pass (`ppc_gain_filter_hz`, when `barrier_on_slow_error`),
    /// whose lag `1/(2 pi f)` joins T. The surface's slope is limited so
    /// that `c1 limit` stays there, and never below the linear loop (1).
    /// Call on gains already scaled for the delays ([`C1Params::with_nominal`]).
    pub fn auto_barrier_slope_limit(&self, n: &PlantNominal, dt_s: f64) -> f64 {
        let filter_lag = if self.barrier_on_slow_error {
            1.0 / (2.0 * std::f64::consts::PI * self.ppc_gain_filter_hz)
        } else {
            0.0
        };
        let k_max = std::f64::consts::FRAC_PI_4 / (self.loop_lag_s(n, dt_s) + filter_lag);
        (k_max / self.c1).max(1.0)
    }

    /// The barrier slope limit [-] (resolved by [`C1Params::with_nominal`];
    /// unlimited before).
    pub fn slope_limit(&self) -> f64 {
        self.barrier_slope_limit.value().unwrap_or(f64::INFINITY)
    }

    /// The factor on c1, c2, c3 for the nominal loop's delays at the
    /// control period `dt_s`: `reference_delay_s / (dt_s / 2 + io latency +
    /// spool lag)`, at most 1.
    pub fn delay_scale(&self, n: &PlantNominal, dt_s: f64) -> f64 {
        let delays = 0.5 * dt_s + n.io_latency_s + n.spool_lag_s();
        if delays > self.reference_delay_s {
            self.reference_delay_s / delays
        } else {
            1.0
        }
    }

    /// The automatic `force_input_weight`: 1 when the measured pressure
    /// force, divided by the nominal mass, is a less noisy acceleration
    /// than the kinematic observer's (`sigma_x |pole|^2` at its slowest
    /// pole), else 0. Without sensor noise in the nominal model: 1.
    pub fn auto_force_input_weight(&self, n: &PlantNominal) -> f64 {
        let force_noise = n.pressure_noise_sigma_pa
            * (n.area_a_m2 * n.area_a_m2 + n.area_b_m2 * n.area_b_m2).sqrt()
            / n.mass_eq_kg;
        let pole = self
            .observer_poles
            .iter()
            .fold(f64::INFINITY, |a, p| a.min(p.abs()));
        let kinematic_noise = n.position_noise_sigma_m * pole * pole;
        if force_noise > kinematic_noise && force_noise > 0.0 {
            0.0
        } else {
            1.0
        }
    }

    /// The flow lead [s] (resolved by [`C1Params::with_nominal`]; 0 before).
    pub fn flow_lead(&self) -> f64 {
        self.flow_lead_s.value().unwrap_or(0.0)
    }

    /// The force input weight [-] (resolved by [`C1Params::with_nominal`]; 1 before).
    pub fn force_weight(&self) -> f64 {
        self.force_input_weight.value().unwrap_or(1.0)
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

/// Which controller the struct runs (the names `compare` accepts are
/// [`Variant::NAMES`]; `c1-no-rp` and `c1-no-fls` are C1 with a switch).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Variant {
    /// With the transform of `C1Params::transform` (PPC by default).
    C1,
    /// The paper's C2: C1's design with the prescribed-performance
    /// transformation taken out, `s1 = e_y` [m] and step 1 on the plain
    /// error, `v_fb = -(c1 e_y + W^T phi + rho(e_y))`: no funnel, no
    /// funnel-dependent normaliser, every gain of the C1 table.
    C2,
    /// The paper's C2 read literally against the twin's step 1: `s1 = e_y`
    /// [m] but C1's normaliser `1/r0(t)` kept, so its position gain is
    /// `c1 / r0(t)` (0.49 1/s at t = 0 on the paper's funnel, 0.005 1/s once
    /// F has decayed): the ablation of that normaliser.
    C2Literal,
    /// The gain-matched C2 (barrier ablation): `s1 = r0 e_y`, the PPC
    /// transform's linearisation at zero error, barrier gain 1.
    C2Matched,
}

impl Variant {
    /// Controller names built on `C1Controller`.
    pub const NAMES: [&'static str; 7] = [
        "c1",
        "c2",
        "c2-literal",
        "c2-matched",
        "c1-no-rp",
        "c1-no-fls",
        "c1-output",
    ];

    /// The variant and the parameters a controller name stands for, from the
    /// C1 table `base`; None for a name that is not one of [`Variant::NAMES`].
    pub fn from_name(name: &str, base: &C1Params) -> Option<(Variant, C1Params)> {
        let mut p = base.clone();
        let v = match name {
            "c1" => Variant::C1,
            "c2" => Variant::C2,
            "c2-literal" => Variant::C2Literal,
            "c2-matched" => Variant::C2Matched,
            "c1-no-rp" => {
                p.return_pressure_control = false;
                Variant::C1
            }
            "c1-no-fls" => {
                p.fuzzy_enabled = false;
                Variant::C1
            }
            // The paper's position-only C1 with its Section 5 gains: c1 = c2
            // = 1, c3 = 1000, tau2 = 0.05 s, its tau3 = 1500 read as a rate
            // (1/tau3 = 1500 1/s), the filters and the law sub-stepped at
            // 0.1 ms (10 ms tick) so that the c3 loop on the filter state is
            // resolved. Every other key from the C1 table.
            "c1-output" => {
                p.observer = ObserverKind::PaperOutput;
                p.c1 = 1.0;
                p.c2 = 1.0;
                p.c3 = 1000.0;
                p.tau2_s = 0.05;
                p.tau3_s = 1.0 / 1500.0;
                p.observer_substeps = p.observer_substeps.max(100);
                Variant::C1
            }
            _ => return None,
        };
        Some((v, p))
    }
}

/// First-surface transform of C1's code path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Transform {
    /// The funnel's G (prescribed performance).
    #[default]
    Ppc,
    /// `s1 = e_y` [m], `r = 1`, no barrier and no funnel-dependent
    /// normaliser (the paper's C2).
    Identity,
}

/// Which observer closes the motion loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObserverKind {
    /// x1, x2 and the unknown load d; measured load-chamber pressure.
    #[default]
    Measured,
    /// Position only; x3 = the load-chamber pressure (the paper's filter),
    /// the surfaces on the estimates.
    Paper,
    /// The paper's position-only C1 throughout: surfaces on the filter
    /// states, the control into the last filter state.
    PaperOutput,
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
