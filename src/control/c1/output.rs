//! The paper's position-only C1 (`observer = "paper_output"`, variant
//! `c1-output`): Li & Qi's output feedback as printed, with nothing measured
//! in the motion loop but the piston position.
//!
//! The K-filters (x1 [m], x2 [m/s], x3 = the load chamber's pressure [MPa],
//! `h = a_c / m` [m/s^2 per MPa], `b = 1` for a pressure-rate input `u`
//! [MPa/s], gains `paper_observer_gains`):
//!
//! ```text
//! xi'     = A0 xi     + k y                          (paper: U)
//! lambda' = A0 lambda + e3 u                         (paper: upsilon)
//! omega'  = A0 omega  + [0, f2(x2_hat), f3(x2_hat)]  (paper: w, theta folded in)
//! x_hat   = xi + lambda + omega
//! f2 = (a_l p_l,d + F_known) / m - (B / m) x2        (low chamber at its set point)
//! f3 = -(beta a_c / V_c) x2
//! ```
//!
//! and the backstepping on the filter states, with DSC:
//!
//! ```text
//! step 1: x2_d   = y_d' + v_fb(s1)                   (s1, v_fb: C1's step 1, unchanged)
//!         alpha2 = x2_d - xi2 - omega2               (so that x_hat2 = x2_d when lambda2 = alpha2)
//! step 2: s2 = lambda2 - alpha2_bar
//!         alpha3 = (alpha2_bar' + k2 lambda1 - (c2 + 3/2) s2) / h
//! step 3: s3 = lambda3 - alpha3_bar
//!         u = k3 lambda1 - (c3 + |h|/2) s3 + alpha3_bar'
//! ```
//!
//! The filters and steps 2-3 run in `observer_substeps` explicit sub-steps
//! over the coming tick with the sampled position held, and the plant gets
//! the sub-steps' mean of `u` (the valve flow `Q = V_c u / beta`, no flow
//! feed-forward: the piston's own flow is the model's f3), with the
//! paper's constant bulk modulus `beta_e` (`PlantNominal::bulk_modulus_pa`,
//! no air model: position only, the pressure is not known). Departures (see
//! `docs/controllers.md`, "The paper's position-only C1"): `k2 lambda1` is
//! cancelled exactly where the paper dominates it with a smooth bound; the
//! orifice inversion (the paper's `b(x3)`) and the mode logic read the
//! transducers, which the paper does not say how it did; the return-pressure
//! loop keeps its transducer, as on the rig.

use nalgebra::Vector3;

use super::tick::{Inputs, Ports};
use super::{C1Controller, ErrorSource, MM, MPA};
use crate::control::ims_mode::Chamber;
use crate::control::valve_layer::{flow_to_spool, PortPressures};
use crate::control::{Command, Measurement, Reference, Telemetry};

impl C1Controller {
    /// The known part of the piston's acceleration in the paper's model with
    /// the low chamber at the pressure `p_low_pa` [Pa]: `f2 = f2_const +
    /// f2_lin x2`, returned as `(f2_const [m/s^2], f2_lin [1/s])`.
    pub(super) fn output_known_accel(&self, p_low_pa: f64) -> (f64, f64) {
        let n = &self.nominal;
        let low = self.modes.load.other();
        (
            (low.signed_area(n) * p_low_pa + n.load_force_n) / n.mass_eq_kg,
            -n.viscous_n_s_per_m / n.mass_eq_kg,
        )
    }

    /// One tick of the position-only C1.
    pub(super) fn step_output(&mut self, m: &Measurement, r: &Reference) -> Command {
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

        // 2. Mode logic on the measured net force: the paper does not say how
        //    its load chamber is chosen.
        if !first {
            let f_meas = n.area_a_m2 * pa - n.area_b_m2 * pb;
            self.mode_logic(m.t, dt, yd_dot, f_meas);
        }
        let load = self.modes.load;
        let low = load.other();
        let x0 = match self.paper_kf.as_ref() {
            Some(kf) => kf.estimate(),
            None => return Command::default(),
        };

        // 3.-4. First surface and step 1 at the tick, as C1's: v_fb [mm/s].
        let e_meas_m = x_p - yd;
        let e_m = match p.ppc_error_source {
            ErrorSource::Measured => e_meas_m,
            ErrorSource::Observer => x0[0] - yd,
        };
        let fs = self.first_surface(&p, e_m, t_rel, dt, yd_dot);
        let x2_fb = fs.v_fb / MM;

        // The model's known inputs over the tick: the low chamber at its set
        // point, the paper's constant bulk modulus beta_e (the nominal's
        // effective modulus, `bulk_modulus_pa`) in theta3 phi3 and in b.
        let (p_low, _) = self.ramp.eval(m.t);
        let (f2c, f2l) = self.output_known_accel(p_low);
        let v_c = load.volume(&n, x_p);
        let kv_c = load.kv(&n);
        let beta_c = n.bulk_modulus_pa;
        let f3l = -beta_c / v_c * load.signed_area(&n) * MPA;
        // The largest pressure rate the valve can give [MPa/s].
        let vmax = beta_c / v_c * kv_c * ps.max(1e5).sqrt() * MPA;

        // 5.-6. Steps 2 and 3 on the filter states, sub-stepped with the filters.
        let nsub = p.observer_substeps.max(1);
        let hs = dt / nsub as f64;
        let mut dsc2 = self.dsc2;
        let mut dsc3 = self.dsc3;
        let reset3 = first || self.out_reset3;
        self.out_reset3 = false;
        let Some(kf) = self.paper_kf.as_mut() else {
            return Command::default();
        };
        let (a0, k, h) = (kf.a0(), kf.k, kf.h);
        let (gain2, gain3) = (p.c2 + 1.5, p.c3 + 0.5 * h.abs());
        let (mut u_sum, mut rate_short) = (0.0, false);
        let (mut s2, mut s3, mut a3bar) = (0.0, 0.0, 0.0);
        for i in 0..nsub {
            let tau = i as f64 * hs;
            let x2_d = yd_dot + yd_ddot * tau + x2_fb;
            let alpha2 = x2_d - kf.xi[1] - kf.omega[1];
            if first && i == 0 {
                dsc2.reset(alpha2);
            }
            let (a2b, a2b_dot) = dsc2.step(alpha2, hs);
            let ups = kf.lambda;
            s2 = ups[1] - a2b;
            let alpha3 = (a2b_dot + k[1] * ups[0] - gain2 * s2) / h;
            if reset3 && i == 0 {
                dsc3.reset(alpha3);
            }
            let (a3b, a3b_dot) = dsc3.step(alpha3, hs);
            a3bar = a3b;
            s3 = ups[2] - a3b;
            let u_raw = k[2] * ups[0] - gain3 * s3 + a3b_dot;
            let u = u_raw.clamp(-vmax, vmax);
            rate_short |= u != u_raw;
            // Explicit Euler on the three filters, y held, u held over hs.
            let x2h = kf.estimate()[1];
            let dxi = a0 * kf.xi + k * x_p;
            let dl = a0 * kf.lambda + Vector3::new(0.0, 0.0, u);
            let dw = a0 * kf.omega + Vector3::new(0.0, f2c + f2l * x2h, f3l * x2h);
            kf.xi += dxi * hs;
            kf.lambda += dl * hs;
            kf.omega += dw * hs;
            u_sum += u;
        }
        let x_hat = kf.estimate();
        let p_target = kf.xi[2] + kf.omega[2] + a3bar;
        self.dsc2 = dsc2;
        self.dsc3 = dsc3;
        let v = u_sum / nsub as f64;

        // 7. Fuzzy adaptation, as C1's.
        self.adapt_fuzzy(&p, &fs, dt);

        // 8. Valve of the load chamber: the flow that gives the pressure rate
        //    v, Q = V_c v / beta (the piston's own flow is the model's f3).
        let q_c = v_c * (v / MPA) / beta_c;
        let pr_c = PortPressures {
            chamber_pa: load.pick(pa, pb),
            supply_pa: ps,
            tank_pa: n.tank_pressure_pa,
        };
        let (u_c, q_c_ok) = flow_to_spool(q_c, kv_c, pr_c, &p.valve);
        let x2_d_end = yd_dot + yd_ddot * dt + x2_fb;
        self.modes.saturated = u_c <= -0.999 && (x_hat[1] - x2_d_end) * x2_d_end < 0.0;
        let saturated = u_c.abs() >= p.saturation_threshold || rate_short || fs.velocity_clipped;
        if saturated {
            self.saturated_time_s += dt;
        }
        self.saturated_prev = saturated;
        self.force_desired_n = load.signed_area(&n) * p_target / MPA + low.signed_area(&n) * p_low;

        // 9.-10. Low chamber and ports, its flow term on the velocity estimate.
        let Ports {
            cmd,
            blend: w,
            setpoint_pa: p_d,
            flow_m3_s: q_l,
        } = self.low_chamber_and_ports(&p, m.t, dt, first, x_p, (yd_dot, yd_ddot), x_hat[1], u_c);

        self.tel = Telemetry {
            velocity_estimate_m_s: x_hat[1],
            pressure_estimate_pa: x_hat[2] / MPA,
            pressure_target_pa: p_target / MPA,
            load_force_estimate_n: 0.0,
            funnel_upper_m: p.delta_hi * fs.f_base,
            funnel_lower_m: -p.delta_lo * fs.f_base,
            funnel_relaxation_m: self.relax_m,
            s1: fs.s1,
            mode: self.modes.mode(),
            return_setpoint_pa: p_d,
            return_pressure_pa: low.pick(pa, pb),
            position_estimate_m: x_hat[0],
            error_m: e_meas_m,
            s2: s2 * MM,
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
