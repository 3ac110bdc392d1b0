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
//!
//! Files: `params.rs` (the gains and their checks), `mod.rs` (the state, its
//! construction and helpers), `tick.rs` (one control tick along its numbered
//! steps, and the `JointController` impl).

mod output;
mod params;
mod tick;

pub use params::{C1Params, ErrorSource, FlowVelocity, ObserverKind, Transform, Variant};

use nalgebra::Vector3;

use super::auto::AutoOr;
use super::dsc::DscFilter;
use super::error::check;
use super::fuzzy::Fuzzy;
use super::ims_mode::{is_overrunning, Chamber, ModeManager};

use super::kfilter::{a0_matrix, gains_from_poles, lyapunov_certificate, KFilter};
use super::ppc::Funnel;
use super::return_pressure::{ReturnPressureController, SetpointRamp};
use super::valve_layer::LowPass;
use super::{Command, ControlError, Measurement, PlantNominal, Reference, Telemetry};

const MM: f64 = 1e3; // mm per m
const MPA: f64 = 1e-6; // MPa per Pa
/// Input gain of the observer's x2 row: x3 is the unknown acceleration d itself.
const OBS_H: f64 = 1.0;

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
    /// First-surface transform in use (from the variant and `params.transform`).
    surface: Surface,
    /// The paper's position-only observer (x1 [m], x2 [m/s], x3 = p_c [MPa]), if chosen.
    paper_kf: Option<KFilter>,
    /// Pressure-rate input applied to the load chamber at the last tick, flow
    /// feed-forward included [MPa/s] (the paper observer's lambda input).
    v_applied_prev: f64,
    /// Saturation seen at the end of the last tick (valve at full opening or supply short).
    saturated_prev: bool,
    /// Funnel relaxation added to F(t) [m] (saturation handling).
    relax_m: f64,
    saturated_time_s: f64,
    saturated_violations: u64,
    /// Ticks with the error outside the funnel as relaxed (the one the barrier used).
    relaxed_violations: u64,
    /// Time with the funnel relaxed [s] and the largest relaxation [m].
    relaxed_time_s: f64,
    max_relax_m: f64,
    step1: Step1,
    /// Low-pass of the error for the barrier's nonlinear part [m].
    err_lpf: LowPass,
    /// Position-only C1: restart alpha3's DSC filter at the next sub-step
    /// (after a load-chamber swap).
    out_reset3: bool,
}

/// The first surface as built: C1's funnel, the plain error (the paper's
/// C2), the plain error under C1's normaliser `1/r0` (literal C2) or the
/// funnel's linearisation `r0 e` (matched C2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Surface {
    Ppc,
    Plain,
    Literal,
    Linear,
}

/// The run's counts that survive a numeric reset.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Counts {
    pub violations: u64,
    pub saturated_time_s: f64,
    pub saturated_violations: u64,
    pub relaxed_violations: u64,
    pub relaxed_time_s: f64,
    pub max_relax_m: f64,
}

/// Step 1 of the last tick, term by term (for tests and the docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Step1 {
    /// Tracking error used [m].
    pub error_m: f64,
    /// First surface s1 [-] (C1, matched C2) or [m] (literal C2).
    pub s1: f64,
    /// The transform's slope at zero error r0 = r(e = 0, t) of C1's funnel [1/m].
    pub r0_per_m: f64,
    /// Step 1's normaliser: the feedback is `(c1 s1 g + W^T phi + rho) /
    /// normaliser` [1/m]: r0 for C1 and the literal and matched C2, 1 for
    /// the paper's C2 (s1 in metres, no funnel).
    pub normaliser_per_m: f64,
    /// Barrier gain g = r/r0 as used (1 without the funnel) [-].
    pub barrier_gain: f64,
    /// Feedback term `c1 s1 g / normaliser` [m/s].
    pub feedback_m_s: f64,
    /// Fuzzy output `W^T phi / normaliser` [m/s].
    pub fuzzy_m_s: f64,
    /// Drive of the fuzzy adaptation (`s1` times the drive clip) [unit of s1].
    pub fuzzy_drive: f64,
    /// Robust term over the normaliser [m/s].
    pub robust_m_s: f64,
    /// Velocity feedback v_fb before the limits [m/s].
    pub velocity_feedback_m_s: f64,
    /// Saturation freeze active in this tick.
    pub frozen: bool,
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
        // The facts of the machine in the gains come from the nominal model.
        let params = &params.with_nominal(nominal, dt_control);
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
        let surface = match (variant, params.transform) {
            (Variant::C2, _) | (Variant::C1, Transform::Identity) => Surface::Plain,
            (Variant::C2Literal, _) => Surface::Literal,
            (Variant::C2Matched, _) => Surface::Linear,
            (Variant::C1, Transform::Ppc) => Surface::Ppc,
        };
        // The paper's observer: A0 must be Hurwitz for both load chambers
        // (s^3 + k1 s^2 + k2 s + h k3, Routh: k1 k2 > h k3), and the RK4 sub-steps stable.
        let paper_kf = if params.observer != ObserverKind::Measured {
            let mut first = None;
            for load in [Chamber::A, Chamber::B] {
                let (k, h) = Self::paper_gains(params, nominal, load);
                lyapunov_certificate(&a0_matrix(&k, h)).map_err(|detail| {
                    ControlError::ObserverUnstable {
                        detail: format!(
                            "observer = \"{}\", load chamber {load:?}: h = {h:.4} m/s^2/MPa, \
                             k = {k:?} (Routh: k1 k2 = {:.4e} must exceed h k3 = {:.4e}): {detail}",
                            if params.observer == ObserverKind::Paper {
                                "paper"
                            } else {
                                "paper_output"
                            },
                            k[0] * k[1],
                            h * k[2]
                        ),
                    }
                })?;
                if first.is_none() {
                    first = Some(KFilter {
                        k,
                        h,
                        xi: Vector3::zeros(),
                        lambda: Vector3::zeros(),
                        omega: Vector3::zeros(),
                        substeps: params.observer_substeps.max(1),
                    });
                }
            }
            let kf = first.expect("two chambers checked");
            let kmax = params.paper_observer_gains[0];
            check(
                C1Params::PREFIX,
                "observer_substeps",
                params.observer_substeps as f64,
                kmax * dt_control / (params.observer_substeps as f64) < 1.5,
                &format!(
                    ">= {:.0} for the paper observer's k1 and dt",
                    (kmax * dt_control / 1.5).ceil()
                ),
            )?;
            if params.observer == ObserverKind::PaperOutput {
                // The filters and the law run in explicit sub-steps inside the
                // tick: each must be resolved, the filter's fastest gain k1
                // and the last surface's decay rate c3 + |h|/2.
                let h_max = [Chamber::A, Chamber::B]
                    .iter()
                    .map(|l| Self::paper_gains(params, nominal, *l).1.abs())
                    .fold(0.0, f64::max);
                let rate = kmax.max(params.c3 + 0.5 * h_max);
                check(
                    C1Params::PREFIX,
                    "observer_substeps",
                    params.observer_substeps as f64,
                    rate * dt_control / (params.observer_substeps as f64) <= 0.5,
                    &format!(
                        ">= {:.0} for observer = \"paper_output\" (max(k1, c3 + |h|/2) * dt / substeps <= 0.5)",
                        (rate * dt_control / 0.5).ceil()
                    ),
                )?;
            }
            Some(kf)
        } else {
            None
        };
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
            surface,
            paper_kf,
            v_applied_prev: 0.0,
            saturated_prev: false,
            relax_m: 0.0,
            saturated_time_s: 0.0,
            saturated_violations: 0,
            relaxed_violations: 0,
            relaxed_time_s: 0.0,
            max_relax_m: 0.0,
            step1: Step1::default(),
            err_lpf: LowPass::new(params.ppc_gain_filter_hz),
            out_reset3: false,
        })
    }

    /// Build the controller a name of [`Variant::NAMES`] stands for from the
    /// C1 table (`c1-no-rp` and `c1-no-fls` switch a part of C1 off).
    pub fn named(
        name: &str,
        params: &C1Params,
        nominal: &PlantNominal,
        dt_control: f64,
    ) -> Result<Self, ControlError> {
        let (v, p) = Variant::from_name(name, params).ok_or_else(|| {
            ControlError::Config(super::ConfigError {
                key: "controller.kind".into(),
                got: format!("\"{name}\""),
                allowed: format!("one of {}", Variant::NAMES.join(", ")),
            })
        })?;
        Self::new(&p, nominal, dt_control, v)
    }

    /// Step 1 of the last tick, term by term.
    pub fn step1(&self) -> Step1 {
        self.step1
    }

    /// The paper observer's gains for the load chamber `load` and its input
    /// gain h = a_c / m [m/s^2 per MPa] (k3 takes the sign of h so that h k3 > 0).
    fn paper_gains(
        params: &C1Params,
        nominal: &PlantNominal,
        load: Chamber,
    ) -> (Vector3<f64>, f64) {
        let h = load.signed_area(nominal) / nominal.mass_eq_kg / MPA;
        let [k1, k2, k3] = params.paper_observer_gains;
        (Vector3::new(k1, k2, k3 * h.signum()), h)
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
        if self.surface != Surface::Ppc {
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
        self.params.force_weight() * MM * (n.area_a_m2 * pa - n.area_b_m2 * pb) / n.mass_eq_kg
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
        if self.surface == Surface::Ppc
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
        self.init_paper_observer(m.position_m, pa);
    }

    /// Start the paper observer at rest on the measured position, the load
    /// chamber at its measured pressure `p_c` [Pa] (the first sample only);
    /// the position-only C1 at the pressure its own model rests at, the
    /// known forces balanced (`h x3 + f2 = 0`, the low chamber at its set
    /// point): no transducer.
    fn init_paper_observer(&mut self, y_m: f64, p_a: f64) {
        let load = self.modes.load;
        let (k, h) = Self::paper_gains(&self.params, &self.nominal, load);
        let p_c = if load == Chamber::A {
            p_a
        } else {
            self.lp_b.get()
        };
        let x3 = if self.params.observer == ObserverKind::PaperOutput {
            -self.output_known_accel(self.low_target()).0 / h
        } else {
            p_c * MPA
        };
        if let Some(kf) = self.paper_kf.as_mut() {
            kf.k = k;
            kf.h = h;
            kf.reset_to(Vector3::new(y_m, 0.0, x3));
        }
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
        // Paper observer: x3 now means the other chamber; restart it on that
        // chamber's transducer (the return-pressure loop's), position and velocity kept.
        let (k, h) = Self::paper_gains(&self.params, &self.nominal, self.modes.load);
        // Position-only C1: the new load chamber was the low one, held at its
        // set point; the filter states the surfaces use (lambda) and omega
        // are kept, xi takes the rest, so x_hat stays continuous.
        let output = self.params.observer == ObserverKind::PaperOutput;
        let p_was_low = self.tel.return_setpoint_pa * MPA;
        if let Some(kf) = self.paper_kf.as_mut() {
            let x = kf.estimate();
            kf.k = k;
            kf.h = h;
            if output {
                kf.xi = Vector3::new(x[0], x[1], p_was_low) - kf.lambda - kf.omega;
            } else {
                kf.reset_to(Vector3::new(x[0], x[1], p_new));
            }
        }
        self.out_reset3 = output;
    }

    pub(crate) fn counts(&self) -> Counts {
        Counts {
            violations: self.violations,
            saturated_time_s: self.saturated_time_s,
            saturated_violations: self.saturated_violations,
            relaxed_violations: self.relaxed_violations,
            relaxed_time_s: self.relaxed_time_s,
            max_relax_m: self.max_relax_m,
        }
    }

    pub(crate) fn restore_counts(&mut self, c: Counts) {
        self.violations = c.violations;
        self.saturated_time_s = c.saturated_time_s;
        self.saturated_violations = c.saturated_violations;
        self.relaxed_violations = c.relaxed_violations;
        self.relaxed_time_s = c.relaxed_time_s;
        self.max_relax_m = c.max_relax_m;
    }

    fn states_finite(&self) -> bool {
        self.kf.is_finite()
            && self.dsc2.value.is_finite()
            && self.dsc3.value.is_finite()
            && self.fuzzy.weights.iter().all(|w| w.is_finite())
            && self.rp.rho_hat.is_finite()
            && self.rp.theta_q_lpm.is_finite()
            && !matches!(&self.paper_kf, Some(k) if !k.is_finite())
            && self.relax_m.is_finite()
    }
}
