//! Tests of the control module: physics against physics on the project's
//! 1-DOF hydraulics rig (`imstwin::hydraulics::testrig`), plus the pure
//! maths (Lyapunov, PPC, IK, trajectories, schedules, sensors, config).

#[path = "rig/mod.rs"]
mod common;

use common::*;
use imstwin::control::kfilter::{
    a0_matrix, gains_from_poles, lyapunov_certificate, solve_lyapunov,
};
use imstwin::control::trajectory::{self, min_jerk, piston_reference, trapezoid, TipState};
use imstwin::control::*;
use nalgebra::{Matrix3, Vector2};

const DT: f64 = 0.01;

/// The test reference (piston coordinates): rest, extend 0.15 -> 0.35 m in 4 s
/// (up to 0.094 m/s, against the load), rest, retract back in 4 s (overrunning:
/// the load pulls), rest, extend to 0.30 m in 3 s, rest.
fn test_trajectory() -> JointTrajectory {
    let w = |t_s, q_rad| Waypoint { t_s, q_rad };
    JointTrajectory::new(
        vec![
            w(0.0, 0.15),
            w(1.0, 0.15),
            w(5.0, 0.35),
            w(6.0, 0.35),
            w(10.0, 0.15),
            w(11.0, 0.15),
            w(14.0, 0.30),
            w(16.0, 0.30),
        ],
        JointProfile::MinimumJerk,
    )
    .unwrap()
}

fn piston_ref(traj: &JointTrajectory) -> impl Fn(f64) -> Reference + '_ {
    move |t| {
        let s = traj.sample(t);
        Reference {
            position_m: s.q,
            velocity_m_s: s.qd,
            accel_m_s2: s.qdd,
        }
    }
}

struct RunSummary {
    log: Vec<Tick>,
    violations: u64,
}

fn run_on_rig(
    ctrl: &mut dyn JointController,
    cfg: &HydRigConfig,
    sensors: &SensorParams,
    t_end: f64,
) -> RunSummary {
    let traj = test_trajectory();
    let reference = piston_ref(&traj);
    let mut rig = HydRig::new(cfg);
    let log = run(ctrl, &mut rig, sensors, 0, &reference, t_end, DT);
    RunSummary {
        violations: ctrl.funnel_violations(),
        log,
    }
}

/// Mean true pressure of chamber B while extending against the load [Pa]: the
/// return side of a driving extension, the same chamber for every controller.
fn mean_return_pressure_extending(log: &[Tick]) -> f64 {
    let v: Vec<f64> = log
        .iter()
        .filter(|k| k.r.velocity_m_s > 0.02)
        .map(|k| k.pb)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

// ---------------------------------------------------------------- sensors

#[test]
fn sensors_are_reproducible_per_joint_and_independent_of_call_order() {
    let p = SensorParams::default();
    let truth = TrueSignals {
        position_m: 0.2,
        p_a_pa: 5e6,
        p_b_pa: 0.2e6,
        p_s_pa: 16e6,
    };
    // Joint 1 sampled alone...
    let mut alone = JointSensors::new(&p, 1).unwrap();
    let a: Vec<f64> = (0..100)
        .map(|k| alone.sample(k as f64 * DT, &truth).position_m)
        .collect();
    // ... and interleaved with many extra samples of joint 0.
    let mut bank = SensorBank::new(&p, 2).unwrap();
    let mut b = Vec::new();
    for k in 0..100 {
        for _ in 0..3 {
            bank.joints[0].sample(k as f64 * DT, &truth);
        }
        b.push(bank.joints[1].sample(k as f64 * DT, &truth).position_m);
    }
    assert_eq!(a, b, "joint 1's stream must not depend on joint 0's calls");
    // Same seed, same joint: identical; another seed: different.
    let mut again = JointSensors::new(&p, 1).unwrap();
    assert_eq!(a[0], again.sample(0.0, &truth).position_m);
    let mut other = JointSensors::new(
        &SensorParams {
            seed: 99,
            ..p.clone()
        },
        1,
    )
    .unwrap();
    assert_ne!(a[0], other.sample(0.0, &truth).position_m);
}

#[test]
fn sensor_noise_has_the_documented_spread() {
    let truth = TrueSignals {
        position_m: 0.2,
        p_a_pa: 5e6,
        p_b_pa: 0.2e6,
        p_s_pa: 16e6,
    };
    let n = 20_000;
    for shape in [NoiseShape::Gaussian3Sigma, NoiseShape::Uniform] {
        let p = SensorParams {
            noise_shape: shape,
            ..SensorParams::default()
        };
        let mut s = JointSensors::new(&p, 0).unwrap();
        let xs: Vec<f64> = (0..n)
            .map(|k| s.sample(k as f64, &truth).position_m - truth.position_m)
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64).sqrt();
        let band = p.position_noise_m;
        let expect = match shape {
            NoiseShape::Gaussian3Sigma => band / 3.0,
            NoiseShape::Uniform => band / 3f64.sqrt(),
        };
        assert!(mean.abs() < 0.05 * band, "{shape:?}: mean {mean}");
        assert!(
            (sd / expect - 1.0).abs() < 0.03,
            "{shape:?}: sd {sd} vs {expect}"
        );
        if shape == NoiseShape::Uniform {
            assert!(xs.iter().all(|x| x.abs() <= band));
        }
    }
}

#[test]
fn sensors_quantise_and_hold() {
    let p = SensorParams {
        position_noise_m: 0.0,
        pressure_noise_pa: 0.0,
        position_quantum_m: 1e-3,
        pressure_quantum_pa: 1e5,
        sample_period_s: 0.02,
        ..SensorParams::default()
    };
    let mut s = JointSensors::new(&p, 0).unwrap();
    let t0 = TrueSignals {
        position_m: 0.12345,
        p_a_pa: 5.04e6,
        p_b_pa: 0.26e6,
        p_s_pa: 16e6,
    };
    let m0 = s.sample(0.0, &t0);
    assert!(
        (m0.position_m - 0.123).abs() < 1e-12
            && (m0.p_a_pa - 5.0e6).abs() < 1e-6
            && (m0.p_b_pa - 0.3e6).abs() < 1e-6
    );
    // 10 ms later the truth moved but the 20 ms sample is held.
    let t1 = TrueSignals {
        position_m: 0.2,
        ..t0
    };
    let m1 = s.sample(0.01, &t1);
    assert_eq!(m1.position_m, m0.position_m);
    assert_eq!(m1.t, 0.01);
    let m2 = s.sample(0.02, &t1);
    assert!((m2.position_m - 0.2).abs() < 1e-12);
}

// ---------------------------------------------------------------- observer

#[test]
fn lyapunov_p_is_positive_definite_for_the_rig_gains() {
    let nom = HydRig::nominal(&HydRigConfig::default());
    let params = C1Params::default();
    // h = 1: the controller's observer (x3 = unknown acceleration); the others are
    // the input gains of a pressure state [mm/s^2 per MPa], for the general A0.
    for h in [
        1.0,
        nom.area_a_m2 * 1e9 / nom.mass_eq_kg,
        -nom.area_b_m2 * 1e9 / nom.mass_eq_kg,
    ] {
        let k = gains_from_poles(params.observer_poles, h);
        let a0 = a0_matrix(&k, h);
        let (p, lmin) = lyapunov_certificate(&a0).expect("Hurwitz");
        assert!(lmin > 0.0);
        // The residual of A'P + PA + I is at round-off level.
        let res = a0.transpose() * p + p * a0 + Matrix3::identity();
        assert!(
            res.norm() < 1e-8 * p.norm().max(1.0),
            "residual {}",
            res.norm()
        );
        // Eigenvalues of A0 are the placed poles: det(sI - A0) = 0 at s = pole.
        let s = params.observer_poles[0];
        let det = (Matrix3::identity() * s - a0).determinant();
        assert!(det.abs() < 1e-6 * s.abs().powi(3), "det {det}");
    }
    // The constructor runs the same check.
    assert!(C1Controller::c1(&params, &nom, DT).is_ok());
}

#[test]
fn lyapunov_rejects_an_unstable_observer() {
    // The paper's printed gains with its printed h = 1e5 violate Routh (k1 k2 < h k3).
    let k = nalgebra::Vector3::new(101.0, 9501.0, 2.2e5);
    let a0 = a0_matrix(&k, 1.0e5);
    assert!(lyapunov_certificate(&a0).is_err());
    // With h = 1 they are stable.
    assert!(lyapunov_certificate(&a0_matrix(&k, 1.0)).is_ok());
    // A known 1-D case of the solver: A = -a I gives P = I/(2a).
    let p = solve_lyapunov(&(Matrix3::identity() * -2.0), &Matrix3::identity()).unwrap();
    assert!((p - Matrix3::identity() * 0.25).norm() < 1e-12);
}

/// Run C1 with the given nominal on the rig and return (rms velocity error [m/s],
/// rms error of the observer's unknown-force estimate against `f_expect` [N],
/// mean of that error [N], largest speed [m/s]) after `t_settle`.
fn observer_errors(
    nom: &PlantNominal,
    cfg: &HydRigConfig,
    sensors: &SensorParams,
    t_settle: f64,
    f_expect: &dyn Fn(&Tick) -> f64,
) -> (f64, f64, f64, f64) {
    let mut c = C1Controller::c1(&C1Params::default(), nom, DT).unwrap();
    let s = run_on_rig(&mut c, cfg, sensors, 16.0);
    let k: Vec<&Tick> = s.log.iter().filter(|k| k.t > t_settle).collect();
    let n = k.len() as f64;
    // Errors averaged over 0.1 s windows: the estimates' slow error, not the jitter
    // that measurement noise drives through the loop.
    let win = 10;
    let avg = |f: &dyn Fn(&Tick) -> f64| -> f64 {
        let e: Vec<f64> = k
            .windows(win)
            .map(|w| w.iter().map(|t| f(t)).sum::<f64>() / win as f64)
            .collect();
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    };
    let ev = avg(&|t: &Tick| t.tel.velocity_estimate_m_s - t.v);
    let ef = avg(&|t: &Tick| t.tel.load_force_estimate_n - f_expect(t));
    let mean_ef = k
        .iter()
        .map(|k| k.tel.load_force_estimate_n - f_expect(k))
        .sum::<f64>()
        / n;
    let vmax = k.iter().map(|k| k.v.abs()).fold(0.0, f64::max);
    (ev, ef, mean_ef, vmax)
}

#[test]
fn kfilter_estimates_converge_to_true_velocity_and_load() {
    // Nominal = truth for the mass and the load: the velocity estimate converges
    // to the true velocity and the unknown force to what is left, the cylinder's
    // Coulomb friction (300 N + 4e-5 N/Pa on the chamber pressures: ~0.6 kN here).
    let cfg = HydRigConfig::default();
    let mut nom = HydRig::nominal(&cfg);
    nom.mass_eq_kg = cfg.mass_kg;
    nom.load_force_n = cfg.external_force_n;
    let quiet = SensorParams {
        position_noise_m: 0.0,
        pressure_noise_pa: 0.0,
        ..SensorParams::default()
    };
    // The unknown force the observer must find: the plant's friction less the
    // viscous part the nominal model knows, -(F_fr - b v), the Coulomb level
    // 300 N + 4e-5 (p_A + p_B) ~ 0.6 kN. F_fr is the plant's LuGre force
    // itself (the bristle state), not the steady Stribeck curve
    // `FrictionParams::force`: at rest and through each reversal the seal
    // holds any force within +-F_s while the static curve says 0 (at v = 0)
    // or +-F_c, so the curve is no truth to converge to (against it the
    // estimate missed by 0.58 kN rms, as much as an estimate of 0).
    let b = cfg.circuit.actuators[0].cylinder.friction.viscous_n_s_per_m;
    let coulomb = move |t: &Tick| -(t.fr - b * t.v);
    let zero = |_: &Tick| 0.0;
    let (ev, ef, mean_ef, vmax) = observer_errors(&nom, &cfg, &quiet, 1.0, &coulomb);
    let (_, ef0, _, _) = observer_errors(&nom, &cfg, &quiet, 1.0, &zero);
    println!("observer, noise-free: rms (0.1 s mean) v error {ev:.2e} m/s (v up to {vmax:.3}), unknown force rms error {:.3} kN (mean {:.3} kN) against the friction, {:.3} kN against 0", ef * 1e-3, mean_ef * 1e-3, ef0 * 1e-3);
    assert!(ev < 0.02 * vmax, "velocity estimate rms error {ev}");
    // The estimate must follow the friction: its error well below the
    // friction's own size (the error against 0, ~0.5 kN rms).
    assert!(
        ef < 0.3 * ef0,
        "unknown force rms error {ef} vs friction {ef0}"
    );
    // With the rig's sensor noise the same bounds hold up to the noise.
    let (ev_n, ef_n, _, _) = observer_errors(&nom, &cfg, &SensorParams::default(), 1.0, &coulomb);
    println!(
        "observer, rig noise: rms (0.1 s mean) v error {ev_n:.2e} m/s, unknown force rms {:.3} kN",
        ef_n * 1e-3
    );
    assert!(
        ev_n < 0.05 * vmax,
        "noisy velocity estimate rms error {ev_n}"
    );
    assert!(
        ef_n < 0.5 * ef0,
        "noisy unknown force rms {ef_n} vs friction {ef0}"
    );
}

#[test]
fn kfilter_load_estimate_equals_the_unknown_load() {
    // Load unknown to the controller and the mass at 5/8 of the truth (the rig's
    // nominal): the observer's x3 is the unknown acceleration d, and m_n d_hat
    // converges to the external force (-49 kN, gravity of 5 t) less the Coulomb
    // friction, whatever the mass error (in steady motion m_n x'' = 0); the
    // velocity stays unbiased.
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    assert!(nom.load_force_n == 0.0 && nom.mass_eq_kg < cfg.mass_kg);
    let quiet = SensorParams {
        position_noise_m: 0.0,
        pressure_noise_pa: 0.0,
        ..SensorParams::default()
    };
    let expect = cfg.external_force_n;
    let (ev, _, mean_ef, vmax) = observer_errors(&nom, &cfg, &quiet, 1.0, &|_| expect);
    println!(
        "unknown force: mean estimate {:.3} kN, external force {:.3} kN",
        (expect + mean_ef) * 1e-3,
        expect * 1e-3
    );
    assert!(
        mean_ef.abs() < 0.03 * expect.abs(),
        "mean error {mean_ef} of {expect}"
    );
    assert!(ev < 0.03 * vmax);
}

// ---------------------------------------------------------------- PPC

fn paper_funnel() -> Funnel {
    Funnel {
        l0: 1.0,
        l_inf: 0.01,
        kappa: 0.5,
        delta_lo: 0.1,
        delta_hi: 0.095,
        edge_margin: 0.01,
    }
}

#[test]
fn slope_limit_caps_the_slope_at_kappa_r0_and_is_continuous() {
    let fu = paper_funnel();
    let f = 0.016;
    let r0 = (0.5 / f) * (1.0 / fu.delta_lo + 1.0 / fu.delta_hi);
    for kappa in [1.0, 1.3, 2.0, 5.0] {
        let (lo, hi) = fu.slope_knees(kappa);
        assert!(lo <= 0.0 && hi >= 0.0, "{kappa}: {lo} {hi}");
        // At the knees the transform's own slope is kappa r0 (the roots
        // of r = kappa r0), unless a knee is zero itself.
        for x in [lo, hi] {
            if x != 0.0 {
                let r = fu.transform_at(x * f, f, 0.0).r;
                assert!((r / (kappa * r0) - 1.0).abs() < 1e-9, "{kappa} {x}: {r}");
            }
        }
        // The slope never exceeds kappa r0 (checked by differences, so a
        // wrong branch or a jump shows), and S is G inside the knees.
        let n = 4000;
        let mut prev = fu.slope_limited(-2.0 * f, f, kappa).0;
        for i in 1..=n {
            let e = -2.0 * f + 4.0 * f * i as f64 / n as f64;
            let h = 4.0 * f / n as f64;
            let (s, k) = fu.slope_limited(e, f, kappa);
            assert!((s - prev) / h <= kappa * r0 * (1.0 + 1e-6), "{kappa} {e}");
            assert!(k <= kappa * r0 * (1.0 + 1e-9));
            let x = e / f;
            if x > lo && x < hi {
                assert!((s - fu.g(x)).abs() < 1e-12);
            }
            prev = s;
        }
    }
    // A large limit gives the transform itself well inside the funnel.
    let (s, _) = fu.slope_limited(0.05 * f, f, 1e6);
    assert!((s - fu.g(0.05)).abs() < 1e-12);
}

#[test]
fn ppc_transform_properties() {
    let f = paper_funnel();
    // F(0) = l0, F(inf) = l_inf, F' consistent.
    assert!((f.value(0.0) - 1.0).abs() < 1e-12 && (f.value(1e3) - 0.01).abs() < 1e-12);
    let h = 1e-6;
    assert!(((f.value(1.0 + h) - f.value(1.0 - h)) / (2.0 * h) - f.rate(1.0)).abs() < 1e-6);
    for t in [0.0, 2.0, 50.0] {
        // s1(0) = 0.
        assert!(f.transform(0.0, t).s1.abs() < 1e-12);
        // Monotone, finite and r = ds1/de inside the funnel.
        let (lo, hi) = (f.lower(t), f.upper(t));
        let mut prev = f64::NEG_INFINITY;
        for i in 1..200 {
            let e = lo + (hi - lo) * i as f64 / 200.0;
            let o = f.transform(e, t);
            assert!(o.s1.is_finite() && o.r.is_finite() && !o.violated);
            assert!(o.s1 > prev, "not monotone at e = {e}");
            prev = o.s1;
            // Outside the 1 % clamp margin of the edges, r = ds1/de.
            if (3..197).contains(&i) {
                let d = 1e-6 * (hi - lo);
                let fd = (f.transform(e + d, t).s1 - f.transform(e - d, t).s1) / (2.0 * d);
                assert!((fd / o.r - 1.0).abs() < 1e-4, "r {} vs fd {fd}", o.r);
            }
            // Inverse.
            assert!((f.g_inverse(o.s1) * f.value(t) - o.e_used).abs() < 1e-7 * (hi - lo));
        }
        // At and beyond the edges: clamped inside, finite, flagged.
        for e in [hi, hi * 1.5, lo, lo * 3.0, f64::NAN, f64::INFINITY] {
            let o = f.transform(e, t);
            assert!(o.violated, "e = {e}");
            assert!(o.s1.is_finite() && o.r.is_finite() && o.e_used < hi && o.e_used > lo);
        }
    }
    // Asymmetry: the upper edge is the tighter one.
    assert!(f.upper(0.0) < -f.lower(0.0));
}

#[test]
fn c1_counts_a_violation_and_stays_finite_when_the_error_jumps_outside() {
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let mut c = C1Controller::c1(&C1Params::default(), &nom, DT).unwrap();
    let r = Reference {
        position_m: 0.15,
        ..Reference::default()
    };
    let mut m = Measurement {
        t: 0.0,
        position_m: 0.15,
        p_a_pa: 6.3e6,
        p_b_pa: 0.15e6,
        p_s_pa: 16e6,
    };
    c.update(&m, &r);
    assert_eq!(c.funnel_violations(), 0);
    // A 5 cm sensor glitch: far outside the funnel.
    m.t = DT;
    m.position_m = 0.20;
    let cmd = c.update(&m, &r);
    assert!(c.funnel_violations() >= 1);
    assert!(cmd.u_a.is_finite() && cmd.u_b.is_finite() && c.telemetry().all_finite());
}

#[test]
fn initial_error_outside_a_fixed_funnel_is_refused_or_widened() {
    let nom = HydRig::nominal(&HydRigConfig::default());
    let m = Measurement {
        t: 0.0,
        position_m: 0.20,
        p_a_pa: 6.3e6,
        p_b_pa: 0.15e6,
        p_s_pa: 16e6,
    };
    let r = Reference {
        position_m: 0.15,
        ..Reference::default()
    };
    // Fixed l0 = 0.1 m: bound 9.5 mm < 50 mm error.
    let fixed = C1Params {
        l0_m: AutoOr::Value(0.1),
        ..C1Params::default()
    };
    let c = C1Controller::c1(&fixed, &nom, DT).unwrap();
    let err = c.check_initial(&m, &r).unwrap_err();
    assert!(matches!(
        err,
        ControlError::InitialErrorOutsideFunnel { .. }
    ));
    assert!(err.to_string().contains("l0_m"), "{err}");
    // "auto" (default) fits the funnel to the first error with margin 2.
    let mut c = C1Controller::c1(&C1Params::default(), &nom, DT).unwrap();
    assert!(c.check_initial(&m, &r).is_ok());
    c.update(&m, &r);
    let f = c.funnel();
    assert!(
        (f.upper(0.0) - 2.0 * 0.05).abs() < 1e-9,
        "F(0) edge {}",
        f.upper(0.0)
    );
    assert_eq!(c.funnel_violations(), 0);
}

// ---------------------------------------------------------------- closed loop

#[test]
fn c1_stays_in_the_funnel_beats_c2_and_holds_the_return_pressure() {
    // Heavy gravity load (A holds 6.3 MPa), rig noise, and a tight funnel
    // (bound ~0.76 mm).
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let params = C1Params {
        l_inf_m: 0.008,
        ..C1Params::default()
    };
    let mut mae1 = 0.0;
    let mut mae2 = 0.0;
    for seed in [1, 2, 3] {
        let sensors = SensorParams {
            seed,
            ..SensorParams::default()
        };
        let mut c1 = C1Controller::c1(&params, &nom, DT).unwrap();
        let s1 = run_on_rig(&mut c1, &cfg, &sensors, 16.0);
        // The gain-matched C2 (the barrier ablation): same linear gains.
        let mut c2 = C1Controller::new(&params, &nom, DT, Variant::C2Matched).unwrap();
        let s2 = run_on_rig(&mut c2, &cfg, &sensors, 16.0);
        assert_eq!(c2.name(), "c2-matched");
        // Zero violations, and the true error inside the funnel too.
        assert_eq!(s1.violations, 0, "seed {seed}");
        for k in &s1.log {
            let e = k.x - k.r.position_m;
            assert!(
                e < k.tel.funnel_upper_m && e > k.tel.funnel_lower_m,
                "seed {seed}: true error {e} outside [{}, {}] at t = {}",
                k.tel.funnel_lower_m,
                k.tel.funnel_upper_m,
                k.t
            );
        }
        let (a, b) = (mae(&s1.log, 0.5), mae(&s2.log, 0.5));
        println!(
            "seed {seed}: MAE C1 {:.3} mm, C2 {:.3} mm; max C1 {:.3} mm, C2 {:.3} mm",
            a * 1e3,
            b * 1e3,
            max_abs_err(&s1.log, 0.5) * 1e3,
            max_abs_err(&s2.log, 0.5) * 1e3
        );
        // Per seed within 3 % of the matched C2 (the barrier's extra gain acts
        // on the slow error only; what is left is the seed's noise).
        assert!(a < 1.03 * b, "seed {seed}: C1 MAE {a} vs matched C2 {b}");
        mae1 += a / 3.0;
        mae2 += b / 3.0;
        // The low chamber sits at its set point while moving (true pressure).
        let moving: Vec<&Tick> = s1
            .log
            .iter()
            .filter(|k| k.t > 0.5 && k.r.velocity_m_s.abs() > 0.01)
            .collect();
        let p_low = moving
            .iter()
            .map(|k| if k.tel.load_chamber == 0 { k.pb } else { k.pa })
            .sum::<f64>()
            / moving.len() as f64;
        println!(
            "seed {seed}: mean low-chamber pressure while moving {:.4} MPa (set point {:.2})",
            p_low * 1e-6,
            params.return_pressure.setpoint_pa * 1e-6
        );
        assert!(
            (p_low - params.return_pressure.setpoint_pa).abs() < 0.02e6,
            "low chamber {p_low}"
        );
        let p_low_max = moving
            .iter()
            .map(|k| if k.tel.load_chamber == 0 { k.pb } else { k.pa })
            .fold(0.0, f64::max);
        assert!(p_low_max < 1.0e6, "low chamber peak {p_low_max}");
    }
    // The barrier acts only where the error uses much of the funnel: with the
    // measured-pressure backstepping the error (~0.04 mm) sits deep inside even
    // this tight funnel: C1 and the matched C2 agree to 1 % on the mean.
    assert!(
        mae1 < 1.01 * mae2,
        "mean MAE C1 {mae1} vs matched C2 {mae2}"
    );
    assert!(mae1 < 0.1e-3, "C1 MAE {mae1}");
}

#[test]
fn pid_baseline_tracks_but_with_a_high_return_pressure() {
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let sensors = SensorParams::default();
    let mut pid = PidController::new(&PidParams::default(), &nom, DT).unwrap();
    let sp = run_on_rig(&mut pid, &cfg, &sensors, 16.0);
    let mut c1 = C1Controller::c1(&C1Params::default(), &nom, DT).unwrap();
    let s1 = run_on_rig(&mut c1, &cfg, &sensors, 16.0);
    // It works: it follows a 0.2 m move with millimetre errors and ports tied.
    let (mae_pid, max_pid) = (mae(&sp.log, 0.5), max_abs_err(&sp.log, 0.5));
    assert!(sp.log.iter().all(|k| (k.cmd.u_a + k.cmd.u_b).abs() < 1e-12));
    assert!(
        mae_pid < 4e-3 && max_pid < 15e-3,
        "PID MAE {mae_pid}, max {max_pid}"
    );
    let end = sp.log.last().unwrap();
    assert!((end.x - end.r.position_m).abs() < 2e-3);
    // The tied meter-out edge throttles: B is far above C1's 0.15 MPa while extending.
    let (p_pid, p_c1) = (
        mean_return_pressure_extending(&sp.log),
        mean_return_pressure_extending(&s1.log),
    );
    println!(
        "PID MAE {:.3} mm max {:.3} mm; return (B, extending) PID {:.3} MPa vs C1 {:.3} MPa",
        mae_pid * 1e3,
        max_pid * 1e3,
        p_pid * 1e-6,
        p_c1 * 1e-6
    );
    assert!(
        p_pid > 5.0 * p_c1 && p_pid > 1.0e6,
        "PID {p_pid} vs C1 {p_c1}"
    );
    assert!(mae(&s1.log, 0.5) < mae_pid);
}

#[test]
fn ims_switches_load_chamber_without_bumps_when_the_load_reverses() {
    // The load force ramps from -20 kN (pulls in: A holds) to +20 kN (pushes out:
    // B holds) and back while the piston moves, from a 5 cm initial error.
    // Noise-free sensors. Through zero net load both chambers would sit at the
    // 0.15 MPa low level, soft with air, and the load chamber is pulled towards
    // vacuum (1.9 mm bump); the light-load support (`min_load_pressure_pa` = 1 MPa,
    // docs/controllers.md) raises the low set point there so that neither
    // chamber falls below ~0.1 MPa.
    let cfg = HydRigConfig {
        external_force_n: -20e3,
        ..HydRigConfig::default()
    };
    let nom = HydRig::nominal(&cfg);
    let mut params = C1Params::default();
    params.return_pressure.min_load_pressure_pa = 1.0e6;
    let mut c = C1Controller::c1(&params, &nom, DT).unwrap();
    let mut rig = HydRig::new(&cfg);
    let quiet = SensorParams {
        position_noise_m: 0.0,
        pressure_noise_pa: 0.0,
        ..SensorParams::default()
    };
    let mut sens = JointSensors::new(&quiet, 0).unwrap();
    let w = |t_s, q_rad| Waypoint { t_s, q_rad };
    let traj = JointTrajectory::new(
        vec![
            w(0.0, 0.2),
            w(1.0, 0.2),
            w(4.0, 0.35),
            w(7.0, 0.2),
            w(10.0, 0.35),
            w(13.0, 0.2),
            w(14.0, 0.2),
        ],
        JointProfile::CubicSpline,
    )
    .unwrap();
    let mut modes = std::collections::BTreeSet::new();
    let (mut switch_times, mut last_load, mut max_e, mut min_p) =
        (Vec::new(), 0u8, 0.0_f64, f64::INFINITY);
    let mut errors = Vec::new();
    for k in 0..1400 {
        let t = k as f64 * DT;
        // Load: -20 kN until 2 s, ramp to +20 kN by 5 s, hold, back to -20 kN from 8 s to 11 s.
        let f = if t < 2.0 {
            -20e3
        } else if t < 5.0 {
            -20e3 + 40e3 * (t - 2.0) / 3.0
        } else if t < 8.0 {
            20e3
        } else if t < 11.0 {
            20e3 - 40e3 * (t - 8.0) / 3.0
        } else {
            -20e3
        };
        rig.rig.external_force_n = f;
        let s = traj.sample(t);
        let r = Reference {
            position_m: s.q,
            velocity_m_s: s.qd,
            accel_m_s2: s.qdd,
        };
        let m = sens.sample(t, &rig.truth());
        let cmd = c.update(&m, &r);
        let tel = c.telemetry();
        assert!(tel.all_finite());
        if k > 0 && tel.load_chamber != last_load {
            switch_times.push(t);
        }
        last_load = tel.load_chamber;
        if r.velocity_m_s.abs() > 0.01 {
            modes.insert(tel.mode);
        }
        let e = (rig.x() - r.position_m).abs();
        errors.push((t, e));
        if t > 0.5 {
            max_e = max_e.max(e);
        }
        let tr = rig.truth();
        min_p = min_p.min(tr.p_a_pa.min(tr.p_b_pa));
        rig.step(cmd, DT);
    }
    // The error from just before each swap to 0.15 s after it (blend 0.05 s): the bump.
    let bump = switch_times
        .iter()
        .map(|ts| {
            errors
                .iter()
                .filter(|(t, _)| *t >= *ts - 0.05 && *t <= ts + 0.15)
                .map(|(_, e)| *e)
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    println!("load-chamber swaps at {switch_times:?}, modes {modes:?}, max |e| after a swap {:.3} mm, overall {:.3} mm, min chamber pressure {:.3} MPa", bump * 1e3, max_e * 1e3, min_p * 1e-6);
    assert!(
        switch_times.len() >= 2 && switch_times.len() <= 4,
        "swaps {switch_times:?}"
    );
    for code in [1, -1, 2] {
        assert!(modes.contains(&code), "mode {code} never active: {modes:?}");
    }
    assert!(bump < 1.0e-3, "bump {bump}");
    assert!(max_e < 10e-3, "max error {max_e}");
    assert!(min_p > 0.05e6, "min pressure {min_p}");
    assert_eq!(c.telemetry().numeric_resets, 0);
}

#[test]
fn long_noisy_run_stays_finite_and_on_track() {
    // 120 s of repeated moves, uniform noise (sigma 0.29 mm, the worse reading of the
    // +-0.5 mm band), quantisation and a few garbage samples (NaN position, infinite
    // pressure): every output finite, no numeric reset, tracking kept, and no slow
    // drift of the fuzzy weights (sigma-modification). Constant supply.
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let sensors = SensorParams {
        noise_shape: NoiseShape::Uniform,
        position_quantum_m: 1e-5,
        pressure_quantum_pa: 1e3,
        ..SensorParams::default()
    };
    let params = C1Params::default();
    // A 20 s cycle that ends where it starts, at rest.
    let w = |t_s, q_rad| Waypoint { t_s, q_rad };
    let traj = JointTrajectory::new(
        vec![
            w(0.0, 0.15),
            w(1.0, 0.15),
            w(5.0, 0.35),
            w(6.0, 0.35),
            w(10.0, 0.15),
            w(11.0, 0.15),
            w(14.0, 0.30),
            w(15.0, 0.30),
            w(19.0, 0.15),
            w(20.0, 0.15),
        ],
        JointProfile::MinimumJerk,
    )
    .unwrap();
    for variant in [
        Variant::C1,
        Variant::C2Matched,
        Variant::C2,
        Variant::C2Literal,
    ] {
        let mut c = C1Controller::new(&params, &nom, DT, variant).unwrap();
        let mut pid = PidController::new(&PidParams::default(), &nom, DT).unwrap();
        let mut rig = HydRig::new(&cfg);
        let mut sens = JointSensors::new(&sensors, 7).unwrap();
        let mut last_cycle = Vec::new();
        for k in 0..12_000 {
            let t = k as f64 * DT;
            let s = traj.sample(t % 20.0);
            let r = Reference {
                position_m: s.q,
                velocity_m_s: s.qd,
                accel_m_s2: s.qdd,
            };
            let mut m = sens.sample(t, &rig.truth());
            if k % 2500 == 1234 {
                m.position_m = f64::NAN;
                m.p_b_pa = f64::INFINITY;
            }
            let cmd = c.update(&m, &r);
            let cp = pid.update(&m, &r);
            assert!(
                cmd.u_a.is_finite()
                    && cmd.u_b.is_finite()
                    && cmd.u_a.abs() <= 1.0
                    && cmd.u_b.abs() <= 1.0
            );
            assert!(cp.u_a.is_finite() && cp.u_b.is_finite());
            // The PID has no funnel: its edges are absent (NaN), the rest finite.
            let mut tp = pid.telemetry();
            assert!(tp.funnel_upper_m.is_nan() && tp.funnel_lower_m.is_nan());
            (tp.funnel_upper_m, tp.funnel_lower_m) = (0.0, 0.0);
            assert!(c.telemetry().all_finite() && tp.all_finite(), "t = {t}");
            if t >= 100.0 {
                last_cycle.push((rig.x() - r.position_m).abs());
            }
            rig.step(cmd, DT);
            assert!(rig.x().is_finite());
        }
        let mae_last = last_cycle.iter().sum::<f64>() / last_cycle.len() as f64;
        println!(
            "{variant:?}, uniform noise: MAE over the last 20 s {:.3} mm",
            mae_last * 1e3
        );
        // The literal C2's loop is r0 (~640 1/m here) times weaker in step 1:
        // it tracks, but only to about a millimetre (measured 0.95 mm).
        let bound = if variant == Variant::C2Literal {
            2.0e-3
        } else {
            0.2e-3
        };
        assert!(mae_last < bound, "{variant:?}: MAE {mae_last}");
        assert_eq!(c.telemetry().numeric_resets, 0);
    }
}

// ---------------------------------------------------------------- kinematics, trajectories

fn test_arm() -> PlanarArm {
    // Sites at q = 0 of a small front: boom up and out, arm down, bucket curled.
    PlanarArm::from_sites([0.0, 1.0], [1.8, 2.6], [2.9, 1.2], [3.2, 0.55]).unwrap()
}

#[test]
fn ik_round_trip_and_zero_pose() {
    let arm = test_arm();
    // q = 0 gives the bucket_tip site.
    let p0 = arm.forward([0.0; 3]);
    assert!((p0.x_m - 3.2).abs() < 1e-12 && (p0.z_m - 0.55).abs() < 1e-12);
    let q0 = arm.inverse(&p0).unwrap();
    assert!(q0.iter().all(|q| q.abs() < 1e-9), "{q0:?}");
    // Round trips over a grid of joint angles on the model's elbow branch.
    for &a in &[-0.4, 0.0, 0.3] {
        for &b in &[-0.5, 0.0, 0.6] {
            for &c in &[-0.8, 0.2, 1.0] {
                let q = [a, b, c];
                let pose = arm.forward(q);
                let qi = arm.inverse(&pose).unwrap();
                let back = arm.forward(qi);
                assert!((back.x_m - pose.x_m).abs() < 1e-9 && (back.z_m - pose.z_m).abs() < 1e-9);
                assert!((trajectory::wrap_angle(back.phi_rad - pose.phi_rad)).abs() < 1e-9);
                for j in 0..3 {
                    assert!(
                        trajectory::wrap_angle(qi[j] - q[j]).abs() < 1e-9,
                        "q {q:?} -> {qi:?}"
                    );
                }
            }
        }
    }
    // The other branch reaches the same pose with another elbow.
    let mut other = arm.clone();
    other.elbow = match arm.elbow {
        ElbowBranch::Positive => ElbowBranch::Negative,
        ElbowBranch::Negative => ElbowBranch::Positive,
    };
    let pose = arm.forward([0.1, 0.2, 0.3]);
    let qo = other.inverse(&pose).unwrap();
    let back = arm.forward(qo);
    assert!((back.x_m - pose.x_m).abs() < 1e-9 && (back.z_m - pose.z_m).abs() < 1e-9);
    assert!((qo[1] - 0.2).abs() > 0.1);
}

#[test]
fn ik_reports_unreachable_points_and_joint_limits() {
    let arm = test_arm();
    let far = TipPose {
        x_m: 20.0,
        z_m: 0.0,
        phi_rad: 0.0,
    };
    match arm.inverse(&far) {
        Err(ControlError::Unreachable { x_m, z_m, .. }) => assert!(x_m == 20.0 && z_m == 0.0),
        other => panic!("expected Unreachable, got {other:?}"),
    }
    let msg = arm.inverse(&far).unwrap_err().to_string();
    assert!(msg.contains("x = 20 m"), "{msg}");
    let mut limited = arm.clone();
    limited.joint_limits = Some([[-0.1, 0.1]; 3]);
    let pose = arm.forward([0.5, 0.0, 0.0]);
    assert!(matches!(
        limited.inverse(&pose),
        Err(ControlError::JointLimit { joint: 0, .. })
    ));
}

#[test]
fn joint_trajectory_derivatives_match_finite_differences() {
    let w = |t_s, q_rad| Waypoint { t_s, q_rad };
    let pts = vec![
        w(0.0, 0.0),
        w(1.0, 0.5),
        w(2.5, -0.2),
        w(3.0, 0.1),
        w(5.0, 0.1),
    ];
    for profile in [JointProfile::MinimumJerk, JointProfile::CubicSpline] {
        let tr = JointTrajectory::new(pts.clone(), profile).unwrap();
        // Passes the waypoints, zero end velocity.
        for p in &pts {
            assert!((tr.sample(p.t_s).q - p.q_rad).abs() < 1e-12, "{profile:?}");
        }
        assert!(tr.sample(0.0).qd.abs() < 1e-9 && tr.sample(5.0).qd.abs() < 1e-9);
        let h = 1e-5;
        for i in 1..500 {
            let t = i as f64 * 0.01 + 0.003;
            let (a, b, c) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
            assert!(
                ((c.q - a.q) / (2.0 * h) - b.qd).abs() < 1e-6,
                "{profile:?} qd at {t}"
            );
            assert!(
                ((c.qd - a.qd) / (2.0 * h) - b.qdd).abs() < 1e-4,
                "{profile:?} qdd at {t}"
            );
        }
    }
    assert!(
        JointTrajectory::new(vec![w(1.0, 0.0), w(1.0, 1.0)], JointProfile::MinimumJerk).is_err()
    );
    // Profiles: end points and unit area.
    for s in [min_jerk, |s| trapezoid(s, 0.25)] {
        assert!(s(0.0).0.abs() < 1e-12 && (s(1.0).0 - 1.0).abs() < 1e-12);
    }
}

#[test]
fn tip_path_joint_and_piston_references_match_finite_differences() {
    let arm = test_arm();
    let start = arm.forward([0.1, 0.2, 0.1]);
    let path = TipPath {
        t0_s: 0.5,
        start,
        segments: vec![
            TipSegment {
                to: TipPose {
                    x_m: start.x_m + 0.6,
                    z_m: start.z_m,
                    phi_rad: start.phi_rad - 0.3,
                },
                duration_s: 3.0,
                profile: VelocityProfile::MinimumJerk,
            },
            TipSegment {
                to: TipPose {
                    x_m: start.x_m + 0.6,
                    z_m: start.z_m - 0.4,
                    phi_rad: start.phi_rad,
                },
                duration_s: 2.0,
                profile: VelocityProfile::Trapezoid {
                    accel_fraction: 0.3,
                },
            },
        ],
    };
    path.validate().unwrap();
    // The tip moves on straight lines.
    let mid = path.sample(0.5 + 1.5).pose;
    assert!((mid.z_m - start.z_m).abs() < 1e-12);
    // A made-up cylinder map with curvature: x_p = 0.5 + 0.3 sin(q + j/4).
    let map = |j: usize, q: f64| {
        let a = q + j as f64 * 0.25;
        (0.5 + 0.3 * a.sin(), 0.3 * a.cos(), -0.3 * a.sin())
    };
    let h = 1e-5;
    for i in 0..60 {
        let t = 0.55 + i as f64 * 0.08;
        let js = path.joint_states(t, &arm).unwrap();
        let (jm, jp) = (
            path.joint_states(t - h, &arm).unwrap(),
            path.joint_states(t + h, &arm).unwrap(),
        );
        let (rm, r0, rp) = (
            path.piston_references(t - h, &arm, &map).unwrap(),
            path.piston_references(t, &arm, &map).unwrap(),
            path.piston_references(t + h, &arm, &map).unwrap(),
        );
        for j in 0..3 {
            let fd_qd = (jp[j].q - jm[j].q) / (2.0 * h);
            let fd_qdd = (jp[j].qd - jm[j].qd) / (2.0 * h);
            assert!(
                (fd_qd - js[j].qd).abs() < 1e-5,
                "joint {j} qd at t {t}: {fd_qd} vs {}",
                js[j].qd
            );
            // The trapezoid's acceleration jumps at its phase changes: skip those samples.
            if (fd_qdd - js[j].qdd).abs() > 1e-3 {
                let tau = (t - 3.5) / 2.0;
                assert!(
                    (tau - 0.3).abs() < 0.01 || (tau - 0.7).abs() < 0.01 || tau.abs() < 0.01,
                    "joint {j} qdd at t {t}: {fd_qdd} vs {}",
                    js[j].qdd
                );
            }
            let fd_v = (rp[j].position_m - rm[j].position_m) / (2.0 * h);
            assert!(
                (fd_v - r0[j].velocity_m_s).abs() < 1e-5,
                "piston {j} velocity"
            );
            let fd_a = (rp[j].velocity_m_s - rm[j].velocity_m_s) / (2.0 * h);
            if (fd_a - r0[j].accel_m_s2).abs() > 1e-3 {
                let tau = (t - 3.5) / 2.0;
                assert!(
                    (tau - 0.3).abs() < 0.01 || (tau - 0.7).abs() < 0.01 || tau.abs() < 0.01,
                    "piston {j} accel at {t}"
                );
            }
        }
    }
    // The chain rule on its own.
    let r = piston_reference(
        &JointState {
            q: 0.0,
            qd: 2.0,
            qdd: 3.0,
        },
        (0.4, 0.1, -0.05),
    );
    assert!(
        (r.velocity_m_s - 0.2).abs() < 1e-15 && (r.accel_m_s2 - (-0.05 * 4.0 + 0.3)).abs() < 1e-15
    );
    // A tip state far away is reported with its point.
    let bad = TipState {
        pose: TipPose {
            x_m: 50.0,
            z_m: 1.0,
            phi_rad: 0.0,
        },
        vel: Vector2::zeros(),
        acc: Vector2::zeros(),
        phid: 0.0,
        phidd: 0.0,
    };
    assert!(matches!(
        arm.joint_states(&bad),
        Err(ControlError::Unreachable { .. })
    ));
}

// ---------------------------------------------------------------- open loop, config

#[test]
fn open_loop_schedule_values() {
    let toml_text = r#"
        port_a = [ { kind = "step", t_s = 1.0, u = 0.3 }, { kind = "ramp", t0_s = 2.0, t1_s = 4.0, u0 = 0.3, u1 = -0.5 } ]
        port_b = [ { kind = "step", t_s = 0.5, u = -1.0 } ]
    "#;
    let p: OpenLoopParams = toml::from_str(toml_text).unwrap();
    let mut c = OpenLoopController::new(&p).unwrap();
    let at = |c: &mut OpenLoopController, t: f64| {
        c.update(
            &Measurement {
                t,
                position_m: f64::NAN,
                ..Measurement::default()
            },
            &Reference::default(),
        )
    };
    assert_eq!(at(&mut c, 0.0), Command { u_a: 0.0, u_b: 0.0 });
    assert_eq!(
        at(&mut c, 0.7),
        Command {
            u_a: 0.0,
            u_b: -1.0
        }
    );
    assert_eq!(at(&mut c, 1.5).u_a, 0.3);
    assert!((at(&mut c, 3.0).u_a - (-0.1)).abs() < 1e-12);
    assert_eq!(at(&mut c, 10.0).u_a, -0.5);
    let bad = OpenLoopParams {
        port_a: vec![Segment::Ramp {
            t0_s: 2.0,
            t1_s: 1.0,
            u0: 0.0,
            u1: 0.0,
        }],
        port_b: vec![],
    };
    let e = OpenLoopController::new(&bad).unwrap_err().to_string();
    assert_eq!(
        e,
        "controller.open_loop.port_a[0].t1_s must be > t0_s, got 1"
    );
}

#[test]
fn config_validation_names_the_key() {
    let p = C1Params {
        kappa: -1.0,
        ..C1Params::default()
    };
    assert_eq!(
        p.validate().unwrap_err().to_string(),
        "controller.c1.kappa must be > 0, got -1"
    );
    let mut p = C1Params::default();
    p.return_pressure.bulk_ratio_init = 5.0;
    assert!(p
        .validate()
        .unwrap_err()
        .key
        .ends_with("return_pressure.bulk_ratio_init"));
    let p = C1Params {
        observer_poles: [-50.0, 10.0, -50.0],
        ..C1Params::default()
    };
    assert_eq!(
        p.validate().unwrap_err().key,
        "controller.c1.observer_poles[1]"
    );
    assert_eq!(
        PidParams {
            kp_per_m: -2.0,
            ..PidParams::default()
        }
        .validate()
        .unwrap_err()
        .to_string(),
        "controller.pid.kp_per_m must be >= 0, got -2"
    );
    assert_eq!(
        SensorParams {
            position_noise_m: -1.0,
            ..SensorParams::default()
        }
        .validate()
        .unwrap_err()
        .key,
        "sensors.position_noise_m"
    );
    // A set point below the tank pressure is refused at construction.
    let mut nom = HydRig::nominal(&HydRigConfig::default());
    nom.tank_pressure_pa = 0.2e6;
    let e = C1Controller::c1(&C1Params::default(), &nom, DT)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("controller.c1.return_pressure.setpoint_pa"),
        "{e}"
    );
}

#[test]
fn config_parses_from_toml_with_auto_and_rejects_unknown_keys() {
    let text = r#"
        c1 = 12.0
        l0_m = "auto"
        observer_poles = [-40.0, -50.0, -60.0]
        fuzzy_init_weights = [0.1, 0.5, 0.7, 0.9, 0.9]
        ppc_error_source = "measured"
        [return_pressure]
        setpoint_pa = 0.10e6
        [ims]
        blend_s = 0.1
    "#;
    let p: C1Params = toml::from_str(text).unwrap();
    assert_eq!(p.c1, 12.0);
    assert_eq!(p.l0_m, AutoOr::Auto);
    assert_eq!(p.return_pressure.setpoint_pa, 0.10e6);
    assert_eq!(p.ppc_error_source, ErrorSource::Measured);
    assert_eq!(p.c2, C1Params::default().c2);
    p.validate().unwrap();
    let fixed: C1Params = toml::from_str("l0_m = 0.5").unwrap();
    assert_eq!(fixed.l0_m, AutoOr::Value(0.5));
    assert!(toml::from_str::<C1Params>("kapa = 1.0").is_err());
    assert!(toml::from_str::<C1Params>("l0_m = \"big\"").is_err());
    assert!(toml::from_str::<PidParams>("velocity_ff_s_per_m = \"auto\"\nkp_per_m = 3.0").is_ok());
    assert!(toml::from_str::<SensorParams>("noise_shape = \"uniform\"").is_ok());
    // Round trip of the defaults.
    let back: C1Params = toml::from_str(&toml::to_string(&C1Params::default()).unwrap()).unwrap();
    assert_eq!(back, C1Params::default());
}

#[test]
fn c2_uses_the_plain_error_as_first_surface() {
    let nom = HydRig::nominal(&HydRigConfig::default());
    let mut c = C1Controller::c2(&C1Params::default(), &nom, DT).unwrap();
    let r = Reference {
        position_m: 0.15,
        ..Reference::default()
    };
    c.update(
        &Measurement {
            t: 0.0,
            position_m: 0.153,
            p_a_pa: 6.3e6,
            p_b_pa: 0.15e6,
            p_s_pa: 16e6,
        },
        &r,
    );
    let t = c.telemetry();
    assert!((t.s1 - 0.003).abs() < 1e-12, "s1 {}", t.s1);
    assert_eq!(c.funnel_violations(), 0);
    let mut c1 = C1Controller::c1(
        &C1Params {
            ppc_error_source: ErrorSource::Measured,
            ..C1Params::default()
        },
        &nom,
        DT,
    )
    .unwrap();
    c1.update(
        &Measurement {
            t: 0.0,
            position_m: 0.153,
            p_a_pa: 6.3e6,
            p_b_pa: 0.15e6,
            p_s_pa: 16e6,
        },
        &r,
    );
    let f = c1.funnel();
    assert!((c1.telemetry().s1 - f.transform(0.003, 0.0).s1).abs() < 1e-12);
}

// ---------------------------------------------------------------- variants (issue 12)

fn meas(t: f64, y: f64) -> Measurement {
    Measurement {
        t,
        position_m: y,
        p_a_pa: 6.3e6,
        p_b_pa: 0.15e6,
        p_s_pa: 16e6,
    }
}

#[test]
fn c2_equals_c1_with_the_identity_transform() {
    // C2 is C1's code path with the funnel transform replaced by the identity:
    // switching C1's transform to "identity" must give C2 bit for bit, on the
    // rig with noise, over a whole run (commands and telemetry).
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let ident = C1Params {
        transform: Transform::Identity,
        ..C1Params::default()
    };
    let mut a = C1Controller::c1(&ident, &nom, DT).unwrap();
    let mut b = C1Controller::c2(&C1Params::default(), &nom, DT).unwrap();
    let sa = run_on_rig(&mut a, &cfg, &SensorParams::default(), 6.0);
    let sb = run_on_rig(&mut b, &cfg, &SensorParams::default(), 6.0);
    for (x, y) in sa.log.iter().zip(&sb.log) {
        assert_eq!(x.cmd, y.cmd, "t = {}", x.t);
        assert_eq!(x.tel.s1, y.tel.s1, "t = {}", x.t);
    }
    // And the default C1 (PPC) is a different controller on the same run.
    let mut c = C1Controller::c1(&C1Params::default(), &nom, DT).unwrap();
    let sc = run_on_rig(&mut c, &cfg, &SensorParams::default(), 6.0);
    assert!(sc.log.iter().zip(&sa.log).any(|(x, y)| x.cmd != y.cmd));
}

#[test]
fn literal_and_matched_c2_differ_by_r0_in_step_1_and_the_fuzzy_drive() {
    // Same state, same error (3 mm): s1 = e (literal) against s1 = r0 e
    // (matched), so step 1's feedback c1 s1 / r0 and the fuzzy drive differ by
    // exactly r0 = (1/delta_lo + 1/delta_hi) / (2 F) [1/m].
    let nom = HydRig::nominal(&HydRigConfig::default());
    let p = C1Params {
        ppc_error_source: ErrorSource::Measured,
        ..C1Params::default()
    };
    let r = Reference {
        position_m: 0.15,
        ..Reference::default()
    };
    let mut lit = C1Controller::new(&p, &nom, DT, Variant::C2Literal).unwrap();
    let mut mat = C1Controller::new(&p, &nom, DT, Variant::C2Matched).unwrap();
    for k in 0..5 {
        let m = meas(k as f64 * DT, 0.153);
        lit.update(&m, &r);
        mat.update(&m, &r);
        let (a, b) = (lit.step1(), mat.step1());
        let f = mat.funnel().value(m.t);
        let r0 = (1.0 / p.delta_lo + 1.0 / p.delta_hi) / (2.0 * f);
        assert!((a.r0_per_m - r0).abs() < 1e-9 * r0);
        assert_eq!(a.r0_per_m, b.r0_per_m);
        assert!((a.s1 - 0.003).abs() < 1e-15, "literal s1 {}", a.s1);
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs();
        assert!(rel(b.s1, r0 * a.s1) < 1e-12, "s1 {} vs {}", b.s1, a.s1);
        assert!(rel(b.feedback_m_s, r0 * a.feedback_m_s) < 1e-12);
        assert!(rel(b.fuzzy_drive, r0 * a.fuzzy_drive) < 1e-12);
        // Matched: near zero error the feedback is C1's linear c1 e.
        assert!(rel(b.feedback_m_s, p.c1 * 0.003) < 1e-12);
    }
    assert_eq!(lit.name(), "c2-literal");
    assert_eq!(mat.name(), "c2-matched");
}

#[test]
fn paper_c2_closes_step_1_on_the_plain_error_with_the_constant_gain_c1() {
    // The paper's C2 is C1 with the prescribed-performance transformation
    // taken out: s1 = e [m] and step 1 on it with no funnel-dependent
    // normaliser, so its position gain is c1 + X^2/eps (the robust term's
    // slope, its smooth sign being 0.2 m wide on metres) at every time. The
    // literal reading keeps C1's 1/r0(t): its gain falls with the funnel,
    // from c1 / r0(0) to c1 / r0(inf) (0.49 and 0.005 1/s on the paper's
    // funnel, F from 1 m to 0.01 m).
    let nom = HydRig::nominal(&HydRigConfig::default());
    let p = C1Params {
        ppc_error_source: ErrorSource::Measured,
        l0_m: AutoOr::Value(1.0),
        l_inf_m: 0.01,
        fuzzy_enabled: false,
        ..C1Params::default()
    };
    let r = Reference {
        position_m: 0.15,
        ..Reference::default()
    };
    let e = 0.5e-3;
    let gain = p.c1 + p.robust_gain * p.robust_gain / p.smooth_eps;
    for t_probe in [0.0f64, 12.0] {
        let mut paper = C1Controller::new(&p, &nom, DT, Variant::C2).unwrap();
        let mut lit = C1Controller::new(&p, &nom, DT, Variant::C2Literal).unwrap();
        // Start at rest on the reference, then the probe error at t_probe.
        for m in [meas(0.0, 0.15), meas(t_probe.max(DT), 0.15 + e)] {
            paper.update(&m, &r);
            lit.update(&m, &r);
        }
        let (a, b) = (paper.step1(), lit.step1());
        assert_eq!(a.normaliser_per_m, 1.0);
        assert_eq!(a.barrier_gain, 1.0);
        let rho = |s1: f64| {
            s1 * p.robust_gain.powi(2)
                / (s1 * s1 * p.robust_gain.powi(2) + p.smooth_eps.powi(2)).sqrt()
        };
        assert!((a.feedback_m_s - p.c1 * e).abs() < 1e-15, "{a:?}");
        assert!((a.robust_m_s - rho(e)).abs() < 1e-15, "{a:?}");
        // (the smooth sign is linear to 3e-6 at 0.5 mm of a 0.2 m width)
        assert!(((a.feedback_m_s + a.robust_m_s) / e - gain).abs() < 1e-5 * gain);
        assert!((a.velocity_feedback_m_s + p.c1 * e + rho(e)).abs() < 1e-12);
        // The literal C2: the same s1 under 1/r0(t).
        let f =
            (p.l0_m.resolve(|| 0.0) - p.l_inf_m) * (-p.kappa * t_probe.max(DT)).exp() + p.l_inf_m;
        let r0 = (1.0 / p.delta_lo + 1.0 / p.delta_hi) / (2.0 * f);
        assert!((b.normaliser_per_m - r0).abs() < 1e-9 * r0);
        assert!((b.feedback_m_s - p.c1 * e / r0).abs() < 1e-12);
    }
    assert_eq!(
        C1Controller::named("c2", &p, &nom, DT).unwrap().name(),
        "c2"
    );
    assert_eq!(
        C1Controller::named("c2-literal", &p, &nom, DT)
            .unwrap()
            .name(),
        "c2-literal"
    );
}

#[test]
fn c1_no_rp_holds_its_return_valve_fully_open() {
    // Without the return-pressure controller the low chamber's valve is fully
    // open to tank while that chamber empties (driving modes +-1), and the
    // return side then sits near tank pressure, below C1's 0.15 MPa set point.
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let mut c = C1Controller::named("c1-no-rp", &C1Params::default(), &nom, DT).unwrap();
    let s = run_on_rig(&mut c, &cfg, &SensorParams::default(), 16.0);
    let mut driving = 0;
    for k in &s.log {
        if k.tel.mode.abs() == 1 && k.tel.blend >= 1.0 {
            driving += 1;
            let u_low = if k.tel.load_chamber == 0 {
                k.cmd.u_b
            } else {
                k.cmd.u_a
            };
            assert_eq!(u_low, -1.0, "t = {}: low-chamber command {u_low}", k.t);
        }
    }
    assert!(driving > 500, "only {driving} driving ticks");
    let mut c1 = C1Controller::c1(&C1Params::default(), &nom, DT).unwrap();
    let s1 = run_on_rig(&mut c1, &cfg, &SensorParams::default(), 16.0);
    let (p_no, p_rp) = (
        mean_return_pressure_extending(&s.log),
        mean_return_pressure_extending(&s1.log),
    );
    println!(
        "return pressure extending: c1-no-rp {:.3} MPa, c1 {:.3} MPa",
        p_no * 1e-6,
        p_rp * 1e-6
    );
    assert!(p_no < p_rp - 0.05e6);
    assert!(C1Controller::named("c3", &C1Params::default(), &nom, DT).is_err());
}

/// A fast path near both stroke ends of the rig's 0.8 m cylinder: 0.03 ->
/// 0.77 -> 0.03 m in 1.5 s each (min-jerk peak 0.93 m/s), far beyond what a
/// 75 L/min valve passes into the 100 mm bore (0.16 m/s): the valves saturate.
fn fast_stroke_trajectory() -> JointTrajectory {
    let w = |t_s, q_rad| Waypoint { t_s, q_rad };
    JointTrajectory::new(
        vec![
            w(0.0, 0.03),
            w(0.5, 0.03),
            w(2.0, 0.77),
            w(3.0, 0.77),
            w(4.5, 0.03),
            w(6.0, 0.03),
        ],
        JointProfile::MinimumJerk,
    )
    .unwrap()
}

fn run_fast(c: &mut dyn JointController, cfg: &HydRigConfig) -> Vec<Tick> {
    let traj = fast_stroke_trajectory();
    let reference = piston_ref(&traj);
    let cfg = HydRigConfig {
        x0_m: 0.03,
        ..cfg.clone()
    };
    let mut rig = HydRig::new(&cfg);
    run(
        c,
        &mut rig,
        &SensorParams::default(),
        0,
        &reference,
        6.0,
        DT,
    )
}

#[test]
fn saturation_keeps_c1_finite_inside_a_relaxed_funnel_and_no_worse_than_matched_c2() {
    let cfg = HydRigConfig::default();
    let nom = HydRig::nominal(&cfg);
    let p = C1Params::default();
    let mut c1 = C1Controller::c1(&p, &nom, DT).unwrap();
    let log = run_fast(&mut c1, &cfg);
    let tel = c1.telemetry();
    let umax = log
        .iter()
        .map(|k| k.cmd.u_a.abs().max(k.cmd.u_b.abs()))
        .fold(0.0, f64::max);
    let vmax = log.iter().map(|k| k.v.abs()).fold(0.0, f64::max);
    let emax = max_abs_err(&log, 0.0);
    println!(
        "fast path: max |u| {umax:.3}, max |v| {vmax:.3} m/s, max |e| {:.1} mm",
        emax * 1e3
    );
    println!(
        "fast path: saturated {:.2} s, violations {} ({} while saturated), numeric resets {}",
        tel.saturated_time_s, tel.funnel_violations, tel.saturated_violations, tel.numeric_resets
    );
    assert!(
        tel.saturated_time_s > 0.5,
        "the path must saturate the valve"
    );
    assert_eq!(tel.numeric_resets, 0);
    // The observer's error (what the funnel constrains) inside the funnel as
    // relaxed, `delta (F + R)`, at every tick: the barrier never acts on an
    // error beyond its edge. The violations are counted against the
    // prescribed F(t) itself (the telemetry's edges, before any relaxation):
    // recount them here from the error and those edges, tick by tick.
    let f = c1.funnel();
    let p_ = &p;
    let (mut outside_prescribed, mut relaxed_ticks, mut max_r) = (0u64, 0u64, 0.0f64);
    for k in &log {
        assert!(k.tel.all_finite(), "t = {}", k.t);
        let e = k.tel.position_estimate_m - k.r.position_m;
        let r = k.tel.funnel_relaxation_m;
        assert!(
            (k.tel.funnel_upper_m - f.upper(k.t)).abs() < 1e-12,
            "t = {}: reported edge {} is not the prescribed {}",
            k.t,
            k.tel.funnel_upper_m,
            f.upper(k.t)
        );
        let (lo, hi) = (
            k.tel.funnel_lower_m - p_.delta_lo * r,
            k.tel.funnel_upper_m + p_.delta_hi * r,
        );
        assert!(
            e > lo && e < hi,
            "t = {}: error {e} outside the relaxed [{lo}, {hi}]",
            k.t
        );
        if e >= k.tel.funnel_upper_m || e <= k.tel.funnel_lower_m {
            outside_prescribed += 1;
        }
        if r > 0.0 {
            relaxed_ticks += 1;
        }
        max_r = max_r.max(r);
    }
    println!(
        "fast path: {outside_prescribed} ticks outside F(t), relaxed {:.2} s, largest relaxation {:.1} mm",
        tel.relaxed_time_s,
        tel.max_funnel_relaxation_m * 1e3
    );
    assert!(relaxed_ticks > 0, "the funnel was never relaxed");
    // The saturated error leaves the prescribed funnel: counted, every tick.
    assert!(outside_prescribed > 10);
    assert_eq!(tel.funnel_violations, outside_prescribed);
    assert!(tel.saturated_violations > 0 && tel.saturated_violations <= tel.funnel_violations);
    // Nothing outside the relaxed funnel, and the relaxation reported apart.
    assert_eq!(tel.relaxed_funnel_violations, 0);
    assert!((tel.relaxed_time_s - relaxed_ticks as f64 * DT).abs() < 1e-9);
    assert_eq!(tel.max_funnel_relaxation_m, max_r);
    // Without the handling the saturated error runs out of the fixed funnel.
    let mut raw = C1Controller::c1(
        &C1Params {
            saturation_handling: false,
            ..p.clone()
        },
        &nom,
        DT,
    )
    .unwrap();
    run_fast(&mut raw, &cfg);
    println!(
        "without the handling: violations {}",
        raw.funnel_violations()
    );
    assert!(raw.funnel_violations() > 10);
    // On this path C1 is no worse than the gain-matched C2 (MAE and max, 1 %).
    let mut m2 = C1Controller::new(&p, &nom, DT, Variant::C2Matched).unwrap();
    let log2 = run_fast(&mut m2, &cfg);
    let (a, b) = (mae(&log, 0.0), mae(&log2, 0.0));
    let (ma, mb) = (max_abs_err(&log, 0.0), max_abs_err(&log2, 0.0));
    println!(
        "fast path MAE c1 {:.2} mm, c2-matched {:.2} mm; max {:.1} / {:.1} mm",
        a * 1e3,
        b * 1e3,
        ma * 1e3,
        mb * 1e3
    );
    assert!(a <= 1.01 * b, "C1 MAE {a} vs c2-matched {b}");
    assert!(ma <= 1.01 * mb, "C1 max {ma} vs c2-matched {mb}");
}

/// The valve layer's dead-band compensation against the plant's own valve
/// (spool lap d = 0.10, OBE jump c = 0.08, `hydraulics::ValveParams`): with
/// the believed band b = (d - c)/(1 - c) the opening the plant makes of the
/// compensated command is the asked-for opening |u| (analytic:
/// `((c + (1-c)(b + (1-b)u)) - d)/(1 - d) = u`), for every |u| beyond both
/// ramps; without it the small commands open nothing.
#[test]
fn deadband_compensation_makes_the_lapped_valve_linear_again() {
    let valve = imstwin::hydraulics::ValveParams::default();
    let (d, c) = (valve.overlap_fraction, valve.overlap_compensation);
    let layer = ValveLayerParams {
        command_deadband: (d - c) / (1.0 - c),
        ..ValveLayerParams::default()
    };
    let opening = |u: f64| valve.opening(valve.spool_setpoint(u));
    for k in 2..=100 {
        let u = 0.01 * k as f64;
        for s in [1.0, -1.0] {
            let got = opening(layer.compensate_deadband(s * u));
            assert!((got - u).abs() < 1e-12, "u = {}: opening {got}", s * u);
        }
    }
    // Uncompensated, a 2 % command opens no edge.
    assert_eq!(opening(0.02), 0.0);
    // Identity at b = 0, odd and monotone through null.
    assert_eq!(ValveLayerParams::default().compensate_deadband(0.3), 0.3);
    let mut prev = -1.0;
    for k in -1000..=1000 {
        let y = layer.compensate_deadband(k as f64 * 1e-3);
        assert!(y >= prev, "not monotone at {k}");
        prev = y;
    }
    assert_eq!(layer.compensate_deadband(0.0), 0.0);
    assert_eq!(layer.compensate_deadband(1.0), 1.0);
}
