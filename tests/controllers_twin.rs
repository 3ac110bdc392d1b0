//! The controllers on the full arm (MuJoCo + hydraulics), flat ground, the
//! rig's sensor noise: the K-filter converges on the simulated plant, C1
//! keeps every joint inside its funnel, beats C2 and PID, holds the return
//! pressure low, and nothing goes non-finite.

mod common;
use common::*;
use imstwin::app::{load_model, load_scenario};
/// The shipped machine's actuated joints, in its order (mjcf/scene.xml).
const JOINTS: [&str; 3] = ["boom", "arm", "bucket"];
use imstwin::sim::{Metrics, Twin};

/// Flat ground on the datasheet machine: these tests are of the
/// controllers on the machine they believe in. On an as-built machine
/// (`[machine] build`, the default) C1's arm leaves its funnel at the
/// fastest retraction of flat ground where the drawn valve passes more than
/// its rating (seed 1: +9 %, 3.9 mm against a 3.5 mm edge; docs/heldout.md).
fn metrics(controller: &str) -> Metrics {
    run_metrics(
        "flat-ground.toml",
        &["machine.build=datasheet"],
        Some(controller),
    )
}

/// The observer's own estimates follow the true plant: the velocity, and the
/// unknown load force `m_n d_hat`. (`pressure_estimate_pa` is the filtered
/// measurement under the default observer, so it cannot test the observer.)
#[test]
fn k_filter_estimates_converge_on_the_simulated_plant() {
    let loaded = load_scenario(&scenario("flat-ground.toml"), &[], Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    // The force input weight each joint's C1 resolved from its nominal model
    // ("auto": 1 for the boom and arm, 0 for the bucket).
    let mut weights = Vec::new();
    let mut twin = Twin::with_controllers(
        &model,
        &loaded.scenario,
        "c1",
        "flat-ground.toml",
        &mut |s| {
            let p = s.config.c1.joint(s.joint).map_err(|e| e.to_string())?;
            weights.push(p.with_nominal(s.nominal, s.dt_s).force_weight());
            imstwin::registry::build("c1", s)
        },
    )
    .unwrap();
    assert_eq!(weights, [1.0, 1.0, 0.0], "automatic force input weights");
    // Control ticks by the step index: the twin runs its controllers at the
    // steps k with k % (control_dt / physics_dt) == 0.
    let every = (loaded.scenario.sim.control_dt / loaded.scenario.sim.physics_dt).round() as u64;
    let mut sq_err = [0.0; 3];
    let mut sq_v = [0.0; 3];
    let mut n = 0.0;
    // Load force error and scale, averaged over 0.1 s windows (10 ticks): the
    // estimate's slow error, not the jitter the sensor noise drives.
    let mut win = [(0.0, 0.0); 3];
    let mut win_fr = [0.0; 3];
    let mut fr_sq = [0.0; 3];
    let mut f_err_sq = [0.0; 3];
    let mut f_scale_sq = [0.0; 3];
    let mut n_win = 0.0;
    let mut k: u64 = 0;
    while twin.time() < loaded.scenario.duration - 1e-9 {
        // The sample a step leaves is the state at its start (step k), with
        // the telemetry of the controllers that ran at that instant.
        let tick = k.is_multiple_of(every);
        twin.step().unwrap();
        k += 1;
        let sample = twin.sample();
        assert_eq!(sample.control_tick, tick, "step {k}: control tick flag");
        if !tick || sample.t_s <= 1.0 {
            continue;
        }
        n += 1.0;
        for j in 0..3 {
            let s = &sample.joints[j];
            let v = s.v_m_s;
            sq_err[j] += (s.telemetry.velocity_estimate_m_s - v).powi(2);
            sq_v[j] += v * v;
            // What the observer's d must hold: with the measured pressure force
            // as known input (w = 1) the rest of the load, which in slow motion
            // balances the true pressure force (m x'' and b v are ~1 % of it on
            // this path); with w = 0 (bucket) the whole acceleration, ~0.
            let f_press = s.pressure_force_n;
            let expect = -weights[j] * f_press;
            win[j].0 += s.telemetry.load_force_estimate_n - expect;
            win[j].1 += f_press;
            win_fr[j] += s.friction_n;
        }
        if (n as u64).is_multiple_of(10) {
            n_win += 1.0;
            for j in 0..3 {
                f_err_sq[j] += (win[j].0 / 10.0).powi(2);
                f_scale_sq[j] += (win[j].1 / 10.0).powi(2);
                fr_sq[j] += (win_fr[j] / 10.0).powi(2);
                win[j] = (0.0, 0.0);
                win_fr[j] = 0.0;
            }
        }
    }
    for j in 0..3 {
        let rms_err = (sq_err[j] / n).sqrt();
        let rms_v = (sq_v[j] / n).sqrt();
        let f_err = (f_err_sq[j] / n_win).sqrt();
        let f_scale = (f_scale_sq[j] / n_win).sqrt();
        let fr = (fr_sq[j] / n_win).sqrt();
        println!(
            "{}: velocity rms error {:.2} mm/s of rms {:.1} mm/s; load force rms error {:.3} kN of pressure force rms {:.2} kN (friction rms {:.3} kN)",
            JOINTS[j],
            rms_err * 1e3,
            rms_v * 1e3,
            f_err / 1e3,
            f_scale / 1e3,
            fr / 1e3
        );
        assert!(
            rms_err < 0.5 * rms_v.max(0.01),
            "{}: observer velocity error {rms_err} m/s",
            JOINTS[j]
        );
        // Bound: 5 % of the force for m x'' (min-jerk path), plus the
        // cylinder friction's size (its viscous part is in the nominal model,
        // the Coulomb part is load the observer must carry; the run's own
        // friction_n). An estimate of 0 misses by the whole pressure force.
        assert!(
            f_err < 0.05 * f_scale + fr,
            "{}: observer load force error {f_err} N of {f_scale} N",
            JOINTS[j]
        );
    }
}

#[test]
fn c1_stays_in_its_funnels_and_beats_pid_with_low_return_pressure() {
    let c1 = metrics("c1");
    let pid = metrics("pid");
    for j in JOINTS {
        println!(
            "{j}: MAE c1 {:.4} pid {:.4} deg; violations {}",
            c1.joints[j].mae_deg, pid.joints[j].mae_deg, c1.joints[j].funnel_violations
        );
    }
    for j in JOINTS {
        // Issue 12: violations while a valve or the pump saturates are
        // counted apart; outside saturation there must be none.
        let (all, sat) = (
            c1.joints[j].funnel_violations,
            c1.joints[j].saturated_violations,
        );
        println!(
            "{j}: violations {all} ({sat} while saturated, {:.2} s saturated)",
            c1.joints[j].saturated_time_s
        );
        assert_eq!(
            all - sat,
            0,
            "{j}: funnel violations under C1 outside saturation"
        );
        assert!(
            c1.joints[j].mae_deg < 0.9 * pid.joints[j].mae_deg,
            "{j}: C1 must beat PID"
        );
    }
    // The paper's absolute targets (Table 1, 0.03 / 0.05 deg), under the
    // rig's sensors. The rig computed its MAE from its own sensors, so the
    // targets hold for the measured signal (issue 12). The true error is
    // larger by the sensors' 10 ms latency: the loop tracks a sample 10 ms
    // stale, so the true piston lags by ~|v| 10 ms (the arm at ~86 mm/s rms:
    // ~0.7 mm, 0.07 deg, against 0.027 deg measured); with the old
    // latency-free sensors true and measured agreed and this test compared
    // the true MAE.
    for (j, target) in [("boom", 0.03), ("arm", 0.05)] {
        println!(
            "{j}: C1 measured MAE {:.4} deg (paper {target}), true {:.4} deg",
            c1.joints[j].measured_mae_deg, c1.joints[j].mae_deg
        );
        assert!(
            c1.joints[j].measured_mae_deg <= target,
            "{j}: measured MAE {} over the paper's {target}",
            c1.joints[j].measured_mae_deg
        );
    }
    // Return pressure. The lowest a return chamber can be held at is what
    // its fully open meter-out edge allows at the flow it passes (tank 0.05
    // MPa plus the edge's drop): that is `c1-no-rp`, C1 with the return valve
    // held fully open. C1 must hold the return chamber at its set point where
    // the set point lies above that floor, and at the floor where it does not
    // (the arm's 0.10 MPa set point lies below its 0.21 MPa floor on this
    // plant). 10 % is the margin the return-pressure loop keeps on its
    // valve (it never drives the edge to the stop: docs/controllers.md).
    let open = metrics("c1-no-rp");
    for (a, setpoint_mpa) in [("boom_cyl", 0.15_f64), ("arm_cyl", 0.10)] {
        let p1 = c1.actuators[a].avg_return_pressure_mpa;
        let pp = pid.actuators[a].avg_return_pressure_mpa;
        let floor = open.actuators[a].avg_return_pressure_mpa;
        println!(
            "{a}: return pressure c1 {p1:.3} MPa (set point {setpoint_mpa}, fully open {floor:.3}), pid {pp:.3} MPa"
        );
        assert!(
            p1 <= 1.10 * setpoint_mpa.max(floor),
            "{a}: C1 return pressure {p1} MPa above max(set point {setpoint_mpa}, open-valve floor {floor})"
        );
        assert!(
            pp >= 2.0 * p1,
            "{a}: without pressure control {pp} MPa vs {p1} MPa"
        );
    }
}

/// Where the barrier engages because the loop cannot have what it asks for
/// (scenarios/saturation.toml: joint swings near the stroke ends, the pump's
/// flow shared for ~7 s, valves at full opening), C1 must be no worse than
/// the gain-matched C2, which shares every linear gain and differs only by
/// the barrier, beyond what the barrier's design allows: its slope limit
/// keeps a 45 degree phase margin, and such a loop amplifies a disturbance
/// at most `1 / (2 sin 22.5 deg) = 1.31` times (tests/barrier.rs). So per
/// joint the mean of the paired ratio C1 / c2-matched over 3 seeds (each
/// another as-built machine) must stay under 1.31. A relaxed funnel that
/// divided C1's gain by f_eff / f_base (instead of keeping its linear gain,
/// `k_rel` in c1/tick.rs) made the arm 2.7x c2-matched's (5.91 vs 2.18 deg,
/// seed 1): that leaves the bound by far.
#[test]
fn c1_no_worse_than_matched_c2_on_a_saturating_path_near_the_stroke_ends() {
    let mut mae_c1: [Vec<f64>; 3] = Default::default();
    let mut mae_c2: [Vec<f64>; 3] = Default::default();
    let mut saturated_s = 0.0f64;
    let (mut honest, mut relaxed, mut relaxed_s) = (0u64, 0u64, 0.0f64);
    for seed in 1..=3 {
        let seed_set = format!("seed={seed}");
        let c1 = run_metrics("saturation.toml", &[&seed_set], Some("c1"));
        let c2 = run_metrics("saturation.toml", &[&seed_set], Some("c2-matched"));
        saturated_s += c1.energy.supply_saturated_s / 3.0;
        for j in JOINTS {
            let m = &c1.joints[j];
            println!(
                "seed {seed} {j}: violations {} against F(t) ({} saturated, {} true error), {} outside the relaxed funnel, relaxed {:.2} s, largest R {:.0} mm",
                m.funnel_violations,
                m.saturated_violations,
                m.true_funnel_violations,
                m.relaxed_funnel_violations,
                m.relaxed_time_s,
                m.max_funnel_relaxation_mm
            );
            assert!(m.relaxed_funnel_violations <= m.funnel_violations);
            assert!(m.saturated_violations <= m.funnel_violations);
            honest += m.funnel_violations;
            relaxed += m.relaxed_funnel_violations;
            relaxed_s += m.relaxed_time_s;
        }
        for (k, j) in JOINTS.iter().enumerate() {
            mae_c1[k].push(c1.joints[*j].mae_deg);
            mae_c2[k].push(c2.joints[*j].mae_deg);
            println!(
                "seed {seed} {j}: MAE c1 {:.3} c2-matched {:.3} deg, c1 saturated {:.2} s",
                c1.joints[*j].mae_deg, c2.joints[*j].mae_deg, c1.joints[*j].saturated_time_s
            );
        }
    }
    // The path saturates: the pump's flow is shared for seconds, not ticks.
    assert!(saturated_s > 2.0, "pump saturated only {saturated_s} s");
    // The saturated error leaves the prescribed F(t): the count is taken
    // against F(t) before the relaxation, so it sees those ticks, far more
    // of them than the relaxed funnel the barrier used (which the relaxation
    // keeps the error inside by construction).
    assert!(relaxed_s > 1.0, "the funnel was relaxed only {relaxed_s} s");
    assert!(
        honest > 10 * relaxed.max(1),
        "violations against F(t) {honest}, outside the relaxed funnel {relaxed}"
    );
    let bound = 1.0 / (2.0 * (std::f64::consts::PI / 8.0).sin());
    for (k, j) in JOINTS.iter().enumerate() {
        let ratio = mae_c1[k]
            .iter()
            .zip(&mae_c2[k])
            .map(|(a, b)| a / b)
            .sum::<f64>()
            / 3.0;
        assert!(
            ratio <= bound,
            "{j}: C1 / c2-matched MAE = {ratio:.3} over 3 paired seeds, above {bound:.2}"
        );
    }
}

/// The paper's C2 (C1 without the prescribed-performance transformation:
/// step 1 on the plain error, no funnel-dependent normaliser) is a working
/// closed loop on files written without any `[controller]` table: true MAE
/// under 0.5 deg on every joint (the bar; the paper's rig ran its C2
/// at 0.11 / 0.15 deg). `tests/data/c2-user/` holds three such files (joint
/// swings at a 20 ms period, a payload from t = 0 under twice the noise,
/// 40 s in hard soil), written from docs/scenarios.md and never tuned on.
/// The literal reading (C1's 1/r0(t) kept) leaves that bar on each of them:
/// its position gain decays with the funnel to c1 / r0(inf) ~ 0.005 1/s.
#[test]
fn paper_c2_is_a_working_loop_on_user_files_and_the_literal_reading_is_not() {
    for file in [
        "../tests/data/c2-user/joint-swing-20ms.toml",
        "../tests/data/c2-user/payload-noise-tip.toml",
        "../tests/data/c2-user/long-hard-soil.toml",
        "paper/flat-ground.toml",
    ] {
        let c2 = run_metrics(file, &[], Some("c2"));
        let lit = run_metrics(file, &[], Some("c2-literal"));
        let worst = |m: &Metrics| {
            JOINTS
                .iter()
                .map(|j| m.joints[*j].mae_deg)
                .fold(0.0, f64::max)
        };
        println!(
            "{file}: worst joint true MAE c2 {:.3} deg, c2-literal {:.3} deg",
            worst(&c2),
            worst(&lit)
        );
        for j in JOINTS {
            assert!(
                c2.joints[j].mae_deg < 0.5,
                "{file} {j}: c2 true MAE {:.3} deg",
                c2.joints[j].mae_deg
            );
        }
        if !file.starts_with("paper/") {
            assert!(worst(&lit) > 0.5, "{file}: c2-literal {:.3}", worst(&lit));
        }
    }
}

/// Table 2 as the paper defines it: the rod chamber's mean pressure over the
/// whole cycle (`avg_rod_pressure_mpa`), every physics step, moving or not,
/// driving or overrunning. Recomputed here from the twin's own per-step
/// samples (the state each step leaves, as the metrics count it); on the
/// paper's flat ground the arm's rod chamber carries the load whenever the
/// arm pulls in, so the whole-cycle figure is several times the
/// driving-phase return pressure (`avg_return_pressure_mpa`), and a metric
/// that swapped one for the other fails here.
#[test]
fn table_2_is_the_rod_chamber_over_the_whole_cycle() {
    let loaded = load_scenario(
        &scenario("paper/flat-ground.toml"),
        &["duration=6.0".to_string(), "snapshots.times=[]".to_string()],
        Some("c1"),
    )
    .unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "flat-ground").unwrap();
    let mut sum = [0.0f64; 3];
    let mut n = 0.0;
    while twin.time() < loaded.scenario.duration - 1e-9 {
        twin.step().unwrap();
        let s = twin.sample();
        for (j, js) in s.joints.iter().enumerate() {
            sum[j] += js.p_b_pa;
        }
        n += 1.0;
    }
    let m = twin.metrics("flat-ground", 1.0);
    for (j, name) in JOINTS.iter().enumerate() {
        let a = &m.actuators[&format!("{name}_cyl")];
        let mean = sum[j] / n / 1e6;
        println!(
            "{name}: rod chamber whole cycle {mean:.4} MPa (metric {:.4}), return chamber while driving {:.4} MPa",
            a.avg_rod_pressure_mpa, a.avg_return_pressure_mpa
        );
        assert!(
            (a.avg_rod_pressure_mpa - mean).abs() < 1e-9 * mean.abs().max(1e-3),
            "{name}: metric {} against the samples' mean {mean}",
            a.avg_rod_pressure_mpa
        );
    }
    let arm = &m.actuators["arm_cyl"];
    assert!(arm.avg_rod_pressure_mpa > 2.0 * arm.avg_return_pressure_mpa);
}
