//! One control tick of C1/C2 along its numbered steps (see
//! `docs/controllers.md`, "The controller per tick"), and the
//! `JointController` impl.

use nalgebra::Vector3;

use super::{
    C1Controller, C1Params, ErrorSource, FlowVelocity, ObserverKind, Step1, Surface, Variant, MM,
    MPA,
};
use crate::control::ims_mode::{is_overrunning, Chamber, SwitchForce};
use crate::control::kfilter::KInputs;
use crate::control::return_pressure::{ReturnInputs, SetpointRamp};
use crate::control::valve_layer::{flow_to_spool, PortPressures};
use crate::control::{
    sanitize_command, Command, JointController, Measurement, Reference, Telemetry,
};

/// The inputs of one tick (see [`C1Controller::read_inputs`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Inputs {
    /// Measured position [mm] and [m].
    pub y_mm: f64,
    pub x_p: f64,
    /// Time since the last tick [s].
    pub dt: f64,
    /// Reference position [m], velocity [m/s], acceleration [m/s^2].
    pub yd: f64,
    pub yd_dot: f64,
    pub yd_ddot: f64,
    /// The first tick (every state was just initialised).
    pub first: bool,
    /// Time since the first tick [s].
    pub t_rel: f64,
    /// Filtered chamber pressures and the supply for the inversion [Pa].
    pub pa: f64,
    pub pb: f64,
    pub ps: f64,
}

/// What steps 9 and 10 give.
#[derive(Clone, Copy, Debug)]
pub(super) struct Ports {
    pub cmd: Command,
    /// Mode blend weight (1 = settled).
    pub blend: f64,
    /// Low chamber's set point [Pa] and the flow asked of its port [m^3/s].
    pub setpoint_pa: f64,
    pub flow_m3_s: f64,
}

/// Step 1's first surface and velocity feedback of one tick.
#[derive(Clone, Copy, Debug)]
pub(super) struct FirstSurface {
    /// Saturation freeze (barrier gain and fuzzy weights held) this tick.
    pub frozen: bool,
    /// Prescribed F(t) [m].
    pub f_base: f64,
    /// The controller's error [m]; the one used (clamped inside the funnel),
    /// the first surface, the fuzzy input.
    pub error_m: f64,
    pub e_used_m: f64,
    pub s1: f64,
    pub z_fuzzy: f64,
    /// Fuzzy output, robust term, barrier gain and the surface it multiplies.
    pub wphi: f64,
    pub robust: f64,
    pub gain: f64,
    pub s1_fb: f64,
    /// The transform's slope r0 [1/m] and step 1's normaliser [1/mm].
    pub r0_per_m: f64,
    pub norm_mm: f64,
    /// Velocity feedback before and after its limits [mm/s].
    pub v_fb_raw: f64,
    pub v_fb: f64,
    pub velocity_clipped: bool,
}

impl C1Controller {
    /// Advance the paper's position-only observer over `dt` (x1 [m], x2 [m/s],
    /// x3 = p_c [MPa]): known input the applied pressure rate, the low chamber's
    /// force (its transducer serves the return-pressure loop) and the nominal load.
    fn step_paper_observer(&mut self, dt: f64, y_m: f64, pa: f64, pb: f64) {
        let n = &self.nominal;
        let load = self.modes.load;
        let low = load.other();
        let x_p = y_m;
        let v_c = load.volume(n, x_p);
        let beta_c = n.bulk_modulus_at(load.pick(pa, pb).max(1e5));
        let f2_const = (low.signed_area(n) * low.pick(pa, pb) + n.load_force_n) / n.mass_eq_kg;
        let inp = KInputs {
            y0: self.y_prev_mm / MM,
            y1: y_m,
            v: self.v_applied_prev,
            f2_const,
            f2_lin: -n.viscous_n_s_per_m / n.mass_eq_kg,
            f3_lin: -beta_c / v_c * load.signed_area(n) * MPA,
        };
        if let Some(kf) = self.paper_kf.as_mut() {
            kf.step(dt, &inp);
        }
    }

    /// Steps 3 and 4's first half: the first surface (PPC, its relaxation and
    /// the violation count, or a C2's plain surface), the fuzzy and robust
    /// terms and the velocity feedback `v_fb` of step 1 [mm/s], limited.
    pub(super) fn first_surface(
        &mut self,
        p: &C1Params,
        e_m: f64,
        t_rel: f64,
        dt: f64,
        yd_dot: f64,
    ) -> FirstSurface {
        let frozen = p.saturation_handling && self.saturated_prev;
        let f_base = self.funnel.value(t_rel);
        let delta_e = if e_m >= 0.0 { p.delta_hi } else { p.delta_lo };
        // The violation count: the error against the prescribed F(t) itself,
        // before any relaxation (a relaxed funnel is the controller's way of
        // living with an error it cannot shrink, not a wider promise).
        if self.surface == Surface::Ppc
            && (!e_m.is_finite() || e_m >= p.delta_hi * f_base || e_m <= -p.delta_lo * f_base)
        {
            self.violations += 1;
            if self.saturated_prev {
                self.saturated_violations += 1;
            }
        }
        let relax_rate = if frozen && self.surface == Surface::Ppc {
            let need = p.l0_auto_margin * e_m.abs() / delta_e - f_base;
            self.relax_m = self.relax_m.max(need).max(0.0);
            0.0
        } else {
            let decay = (-dt / p.saturation_relax_tau_s).exp();
            let before = self.relax_m;
            self.relax_m *= decay;
            if self.relax_m < 1e-9 {
                self.relax_m = 0.0;
            }
            (self.relax_m - before) / dt
        };
        let mut f_eff = f_base + self.relax_m;
        // The error at or beyond the edge of the funnel as the controller
        // uses it (relaxed): counted apart (`relaxed_violations`); outside
        // saturation (noise wider than a tight funnel) the funnel is then
        // relaxed the same way, so the barrier never acts on an error it
        // cannot shrink.
        let outside_used = e_m >= p.delta_hi * f_eff || e_m <= -p.delta_lo * f_eff;
        if p.saturation_handling && self.surface == Surface::Ppc && outside_used {
            let need = p.l0_auto_margin * e_m.abs() / delta_e - f_base;
            self.relax_m = self.relax_m.max(need);
            f_eff = f_base + self.relax_m;
        }
        let ppc = self
            .funnel
            .transform_at(e_m, f_eff, self.funnel.rate(t_rel) + relax_rate);
        if self.surface == Surface::Ppc && (outside_used || ppc.violated) {
            self.relaxed_violations += 1;
        }
        if self.relax_m > 0.0 {
            self.relaxed_time_s += dt;
            self.max_relax_m = self.max_relax_m.max(self.relax_m);
        }
        // r0 = r at e_y = 0 of the unrelaxed funnel: the linear gain of the
        // transform, and the normaliser of step 1, so that C1 and the matched
        // C2 have the same linear gains and C1 only adds gain towards the edges.
        let r0_per_m = self.funnel.transform(0.0, t_rel).r;
        let r0_mm = r0_per_m / MM;
        // The barrier's nonlinear part acts on the slow error (low-passed at
        // ppc_gain_filter_hz), the noise passes through the linear part r0 e only.
        let e_slow = self.err_lpf.step(ppc.e_used, dt);
        // A relaxed funnel keeps the unrelaxed linear gain r0: the transform
        // on the wider funnel f_eff is scaled by f_eff / f_base (its gain at
        // e = 0 is r0 f_base / f_eff), so relaxing widens the barrier without
        // weakening the loop (1 exactly when nothing is relaxed).
        let k_rel = f_eff / f_base;
        let mut slow_s1 = None;
        // The transform with its slope limited to `barrier_slope_limit` r0
        // (a straight line beyond the knees): the position loop's local gain
        // stays within c1 times the limit, which the loop's lags allow.
        let limit = p.slope_limit();
        let (s1, r_mm, fdot_f, e_used_m) = match self.surface {
            Surface::Ppc if p.barrier_on_slow_error => {
                let (g_slow, slope) = self.funnel.slope_limited(e_slow, f_eff, limit);
                let slow_s = k_rel * g_slow;
                slow_s1 = Some(slow_s);
                let s1 = r0_per_m * ppc.e_used + (slow_s - r0_per_m * e_slow);
                (s1, k_rel * slope / MM, ppc.f_dot_over_f, ppc.e_used)
            }
            Surface::Ppc => {
                let (g, slope) = self.funnel.slope_limited(ppc.e_used, f_eff, limit);
                (k_rel * g, k_rel * slope / MM, ppc.f_dot_over_f, ppc.e_used)
            }
            // The paper's C2 (s1 = y~ [m], no transform) and its literal
            // reading (the same s1 under C1's normaliser 1/r0).
            Surface::Plain | Surface::Literal => (e_m, r0_mm, 0.0, e_m),
            // Gain-matched C2: the transform's linear part only.
            Surface::Linear => (r0_per_m * e_m, r0_mm, 0.0, e_m),
        };
        let delta_side = if e_used_m >= 0.0 {
            p.delta_hi
        } else {
            p.delta_lo
        };
        // The fuzzy input maps the funnel's edge to +-scale; without a funnel
        // (the paper's C2) its steady width delta l_inf, a constant.
        let z_width = if self.surface == Surface::Plain {
            p.l_inf_m
        } else {
            f_base
        };
        let z_fuzzy = p.fuzzy_input_scale * e_used_m / (delta_side * z_width);
        let wphi = if p.fuzzy_enabled {
            self.fuzzy.output(z_fuzzy)
        } else {
            0.0
        };
        let xsq = p.robust_gain * p.robust_gain;
        let robust = s1 * xsq / (s1 * s1 * xsq + p.smooth_eps * p.smooth_eps).sqrt();

        // 4. Step 1: velocity virtual control alpha2 [mm/s] for x2.
        let vlim = p.velocity_limit_m_s * MM;
        // Barrier gain r/r0 >= ~1, capped and low-passed (the stiffening is meant
        // for the slow error, not for the noise on it); held while saturated.
        let gain = if frozen {
            self.gain_lpf.get()
        } else {
            self.gain_lpf.step((r_mm / r0_mm).min(p.ppc_gain_cap), dt)
        };
        // The reference part y_d' is known analytically with its derivative y_d'':
        // it bypasses the DSC filter, which smooths only the feedback part.
        // The feedback's first surface times the barrier gain; on the slow
        // error only when barrier_on_slow_error (the noise keeps gain 1).
        let s1_fb = match slow_s1 {
            Some(g_slow) => r0_per_m * e_used_m + gain * g_slow - r0_per_m * e_slow,
            None => s1 * gain,
        };
        // Step 1's normaliser [1/mm]: C1's r0 (so that C1 and the matched C2
        // share their linear gain c1); for the paper's C2 none (s1 in metres).
        let norm_mm = if self.surface == Surface::Plain {
            1.0 / MM
        } else {
            r0_mm
        };
        let v_fb_raw = e_used_m * MM * fdot_f - (p.c1 * s1_fb + wphi + robust) / norm_mm;
        let v_fb = v_fb_raw
            .clamp(
                -p.feedback_velocity_limit_m_s * MM,
                p.feedback_velocity_limit_m_s * MM,
            )
            .clamp(-vlim - yd_dot * MM, vlim - yd_dot * MM);
        let velocity_clipped = (v_fb - v_fb_raw).abs() > 1e-9 * (1.0 + v_fb_raw.abs());
        FirstSurface {
            frozen,
            error_m: e_m,
            f_base,
            e_used_m,
            s1,
            z_fuzzy,
            wphi,
            robust,
            gain,
            s1_fb,
            r0_per_m,
            norm_mm,
            v_fb_raw,
            v_fb,
            velocity_clipped,
        }
    }

    /// Step 7: the fuzzy adaptation (after use; frozen while saturated), and
    /// step 1 term by term for [`C1Controller::step1`].
    pub(super) fn adapt_fuzzy(&mut self, p: &C1Params, fs: &FirstSurface, dt: f64) {
        let FirstSurface {
            frozen,
            error_m: e_m,
            e_used_m,
            s1,
            z_fuzzy,
            wphi,
            robust,
            gain,
            s1_fb,
            r0_per_m,
            norm_mm,
            v_fb_raw,
            ..
        } = *fs;
        let drive_scale = (p.fuzzy_adapt_error_m / e_used_m.abs().max(1e-12)).min(1.0);
        if p.fuzzy_enabled && !frozen {
            self.fuzzy.adapt(s1 * drive_scale, z_fuzzy, dt);
        }
        self.step1 = Step1 {
            error_m: e_m,
            s1,
            r0_per_m,
            normaliser_per_m: norm_mm * MM,
            barrier_gain: gain,
            feedback_m_s: p.c1 * s1_fb / norm_mm / MM,
            fuzzy_m_s: wphi / norm_mm / MM,
            fuzzy_drive: s1 * drive_scale,
            robust_m_s: robust / norm_mm / MM,
            velocity_feedback_m_s: v_fb_raw / MM,
            frozen,
        };
    }

    /// The tick's inputs, non-finite samples replaced by the last good ones;
    /// the pressure filters stepped; every state initialised at the first tick.
    pub(super) fn read_inputs(&mut self, m: &Measurement, r: &Reference) -> Inputs {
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
        Inputs {
            y_mm,
            x_p,
            dt,
            yd,
            yd_dot,
            yd_ddot,
            first,
            t_rel,
            pa,
            pb,
            ps,
        }
    }

    /// Step 2: the IMS mode logic on the switching force `f_switch` [N];
    /// a load-chamber swap or a direction change restarts what depends on it.
    pub(super) fn mode_logic(&mut self, t: f64, dt: f64, yd_dot: f64, f_switch: f64) {
        let (level, n) = (self.crossover_level(), self.nominal.clone());
        let ev = self
            .modes
            .update_with_force(t, dt, yd_dot, f_switch, level, &n);
        if ev.load_switched {
            self.on_load_switch(t);
        } else if ev.direction_switched {
            let (now, _) = self.ramp.eval(t);
            let target = self.low_target();
            if (target - self.ramp.to).abs() > 1.0 {
                self.ramp = SetpointRamp {
                    from: now,
                    to: target,
                    t_start: t,
                    duration: self.params.return_pressure.setpoint_ramp_s,
                };
            }
        }
    }

    /// Steps 9 and 10: the low chamber's return / anti-cavitation pressure
    /// controller (its flow term on the velocity `x2_flow` [m/s]), then the
    /// load chamber's spool `u_c` and the low chamber's mapped onto the
    /// ports, through the believed dead band, blended after a swap.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn low_chamber_and_ports(
        &mut self,
        p: &C1Params,
        t: f64,
        dt: f64,
        first: bool,
        x_p: f64,
        (yd_dot, yd_ddot): (f64, f64),
        x2_flow: f64,
        u_c: f64,
    ) -> Ports {
        let n = self.nominal.clone();
        let load = self.modes.load;
        let low = load.other();
        let (pa, pb, _) = self.filtered();
        let ps = self.supply();
        // 9. Low chamber: return / anti-cavitation pressure.
        let (p_ramp, p_ramp_dot) = self.ramp.eval(t);
        let raise_prev = self.raise_lpf.get();
        let raise = self.raise_lpf.step(self.raised_low_setpoint(), dt);
        // Drop the return edge needs for the reference's flow at the planned opening.
        let q_ref = low.signed_area(&n) * (yd_dot + p.flow_lead() * yd_ddot);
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
        let pr_l = PortPressures {
            chamber_pa: low.pick(pa, pb),
            supply_pa: ps,
            tank_pa: n.tank_pressure_pa,
        };
        let low_empties = !is_overrunning(load, self.modes.direction);
        let (q_l, u_l) = if !p.return_pressure_control && low_empties {
            // c1-no-rp: return valve fully open to tank, no pressure control.
            (0.0, -1.0)
        } else {
            let q_l = self.rp.update(dt, &ri);
            (q_l, flow_to_spool(q_l, low.kv(&n), pr_l, &p.valve).0)
        };

        // 10. Map roles to ports and blend after a swap. Each command goes out
        //     through the believed residual dead band of the valve (valve layer).
        let (u_c, u_l) = (
            p.valve.compensate_deadband(u_c),
            p.valve.compensate_deadband(u_l),
        );
        let mut cmd = match load {
            Chamber::A => Command { u_a: u_c, u_b: u_l },
            Chamber::B => Command { u_a: u_l, u_b: u_c },
        };
        let w = self.modes.blend(t);
        if w < 1.0 {
            cmd = Command {
                u_a: (1.0 - w) * self.blend_from.u_a + w * cmd.u_a,
                u_b: (1.0 - w) * self.blend_from.u_b + w * cmd.u_b,
            };
        }

        Ports {
            cmd,
            blend: w,
            setpoint_pa: p_d,
            flow_m3_s: q_l,
        }
    }

    fn step(&mut self, m: &Measurement, r: &Reference) -> Command {
        if self.params.observer == ObserverKind::PaperOutput {
            return self.step_output(m, r);
        }
        let n = self.nominal.clone();
        let p = self.params.clone();
        let Inputs {
            y_mm,
            x_p,
            dt,
            yd,
            yd_dot,
            yd_ddot,
            first,
            t_rel,
            pa,
            pb,
            ps,
        } = self.read_inputs(m, r);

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
            self.step_paper_observer(dt, y_mm / MM, pa, pb);
        }
        self.acc_prev = acc;

        // 2. Mode logic.
        if !first {
            let f_switch = match p.ims.switch_force {
                SwitchForce::Desired => self.force_desired_n,
                SwitchForce::Measured => n.area_a_m2 * pa - n.area_b_m2 * pb,
            };
            self.mode_logic(m.t, dt, yd_dot, f_switch);
        }
        let load = self.modes.load;
        let low = load.other();
        // Paper observer: x1 [m], x2 [m/s], x3 = p_c [MPa], in the loop's units.
        let paper_x = self.paper_kf.as_ref().map(|k| k.estimate());
        let x_hat = match paper_x {
            Some(x) => Vector3::new(x[0] * MM, x[1] * MM, 0.0),
            None => self.kf.estimate(),
        };

        // 3. First surface: PPC (C1), the identity (literal C2) or the funnel's
        //    linearisation r0 e (matched C2). While saturated (last tick) the
        //    funnel is relaxed so that the error sits at 1/l0_auto_margin of
        //    its edge; afterwards the relaxation decays (saturation_relax_tau_s).
        let e_meas_m = x_p - yd;
        let e_m = match p.ppc_error_source {
            ErrorSource::Measured => e_meas_m,
            ErrorSource::Observer => x_hat[0] / MM - yd,
        };
        let fs = self.first_surface(&p, e_m, t_rel, dt, yd_dot);
        let (s1, f_base, v_fb, velocity_clipped) = (fs.s1, fs.f_base, fs.v_fb, fs.velocity_clipped);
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
        // Paper observer: no load state (d = 0 in its model), the pressure force is x3's.
        let w_force = if paper_x.is_some() {
            0.0
        } else {
            1.0 - p.force_weight()
        };
        let f_d = w_force * f_meas + n.mass_eq_kg * (acc_d - f2_lin * x_hat[1] - x_hat[2]) / MM
            - n.load_force_n;
        // The ceiling is what the supply can make (its nominal pressure: a
        // load-sensing pump rises to what is asked, up to it), not what it
        // shows now: at a pump's stand-by pressure the measured supply is
        // below a held load's pressure, and clamping to it asked the load
        // chamber to let its load down.
        let p_hi = ps.max(n.supply_pressure_pa) * MPA;
        let p_lo = (n.tank_pressure_pa - 0.05e6) * MPA;
        self.force_desired_n = f_d;
        let alpha3_raw = self.chamber_pressure_for(f_d);
        let supply_short = alpha3_raw > p_hi;
        let alpha3 = alpha3_raw.clamp(p_lo, p_hi);
        if first {
            self.dsc3.reset(alpha3);
        }
        let (a3bar, a3bar_dot) = self.dsc3.step(alpha3, dt);
        // Measured load-chamber pressure, or the paper observer's estimate.
        let p_c = match paper_x {
            Some(x) => x[2],
            None => load.pick(pa, pb) * MPA,
        };
        let s3 = p_c - a3bar;

        // 6. Step 3: pressure-rate command v [MPa/s] of the load chamber.
        let v_c = load.volume(&n, x_p);
        let kv_c = load.kv(&n);
        // Modulus at the higher of the measured and the asked-for pressure (see step 9).
        let beta_c = n.bulk_modulus_at(load.pick(pa, pb).max(a3bar / MPA));
        let vmax = beta_c / v_c * kv_c * ps.max(1e5).sqrt() * MPA;
        let v_raw = a3bar_dot - p.c3 * s3;
        let v = v_raw.clamp(-vmax, vmax);
        let rate_short = v_raw.abs() > vmax;

        // 7. Fuzzy adaptation (after use), frozen while saturated.
        self.adapt_fuzzy(&p, &fs, dt);

        // 8. Valve layer of the load chamber: p_c' = beta/V (Q - a_c x2).
        let x2_flow = match p.flow_velocity {
            FlowVelocity::Desired => a2bar + p.flow_lead() * a2bar_dot,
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
        // Saturation for the barrier (next tick): the valve at full opening
        // either way, or the supply cannot give the pressure or its rate.
        //    The velocity virtual control at its limit counts too: the loop then
        //    cannot close the error faster whatever the barrier asks.
        let saturated =
            u_c.abs() >= p.saturation_threshold || supply_short || rate_short || velocity_clipped;
        if saturated {
            self.saturated_time_s += dt;
        }
        self.saturated_prev = saturated;
        // Pressure rate the load chamber receives in the observer's model: v plus
        // the flow feed-forward beyond the piston's own flow (paper observer input).
        self.v_applied_prev = v + beta_c / v_c * load.signed_area(&n) * x2_flow * MPA;

        // 9.-10. Low chamber and ports.
        let Ports {
            cmd,
            blend: w,
            setpoint_pa: p_d,
            flow_m3_s: q_l,
        } = self.low_chamber_and_ports(&p, m.t, dt, first, x_p, (yd_dot, yd_ddot), x2_flow, u_c);
        self.tel = Telemetry {
            velocity_estimate_m_s: x_hat[1] / MM,
            pressure_estimate_pa: p_c / MPA,
            pressure_target_pa: a3bar / MPA,
            load_force_estimate_n: x_hat[2] / MM * n.mass_eq_kg,
            funnel_upper_m: p.delta_hi * f_base,
            funnel_lower_m: -p.delta_lo * f_base,
            funnel_relaxation_m: self.relax_m,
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
            fuzzy_output: fs.wphi,
            load_chamber: if load == Chamber::A { 0 } else { 1 },
            blend: w,
            numeric_resets: self.numeric_resets,
            funnel_violations: self.violations,
            saturated_time_s: self.saturated_time_s,
            saturated_violations: self.saturated_violations,
            relaxed_funnel_violations: self.relaxed_violations,
            relaxed_time_s: self.relaxed_time_s,
            max_funnel_relaxation_m: self.max_relax_m,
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
            let counts = self.counts();
            let resets = self.numeric_resets;
            if let Ok(fresh) = C1Controller::new(&self.params, &self.nominal, self.dt, self.variant)
            {
                *self = fresh;
            }
            self.restore_counts(counts);
            self.numeric_resets = resets;
            cmd = Command::default();
            self.tel = Telemetry {
                numeric_resets: resets,
                funnel_violations: counts.violations,
                saturated_time_s: counts.saturated_time_s,
                saturated_violations: counts.saturated_violations,
                relaxed_funnel_violations: counts.relaxed_violations,
                relaxed_time_s: counts.relaxed_time_s,
                max_funnel_relaxation_m: counts.max_relax_m,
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
            Variant::C2Literal => "c2-literal",
            Variant::C2Matched => "c2-matched",
        }
    }
}
