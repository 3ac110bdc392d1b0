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

fn metrics(controller: &str) -> Metrics {
    run_metrics("flat-ground.toml", &[], Some(controller))
}

/// The observer's own estimates follow the true plant: the velocity, and the
/// unknown load force `m_n d_hat`. (`pressure_estimate_pa` is the filtered
/// measurement under the default observer, so it cannot test the observer.)
#[test]
fn k_filter_estimates_converge_on_the_simulated_plant() {
    let loaded = load_scenario(&scenario("flat-ground.toml"), &[], Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "flat-ground.toml").unwrap();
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
            let w = loaded
                .scenario
                .controller
                .c1
                .joint(JOINTS[j])
                .unwrap()
                .force_input_weight;
            let expect = -w * f_press;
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
/// the barrier. Before the relaxed funnel kept its linear gain
/// (`k_rel = f_eff / f_base` in c1/tick.rs), relaxing the funnel by the
/// saturated error divided C1's gain by f_eff / f_base and its arm MAE was
/// 2.7x c2-matched's (5.91 vs 2.18 deg, seed 1). Tolerance 2 % on the
/// 3-seed mean of each joint's MAE ratio: the paired spread of that ratio
/// is 0.1-6 % (4 seeds), the barrier's `e F'/F` term alone moves it by ~1 %.
#[test]
fn c1_no_worse_than_matched_c2_on_a_saturating_path_near_the_stroke_ends() {
    let mut ratio = [0.0f64; 3];
    let mut saturated_s = 0.0f64;
    for seed in 1..=3 {
        let seed_set = format!("seed={seed}");
        let c1 = run_metrics("saturation.toml", &[&seed_set], Some("c1"));
        let c2 = run_metrics("saturation.toml", &[&seed_set], Some("c2-matched"));
        saturated_s += c1.energy.supply_saturated_s / 3.0;
        for (k, j) in JOINTS.iter().enumerate() {
            ratio[k] += c1.joints[*j].mae_deg / c2.joints[*j].mae_deg / 3.0;
            println!(
                "seed {seed} {j}: MAE c1 {:.3} c2-matched {:.3} deg, c1 saturated {:.2} s",
                c1.joints[*j].mae_deg, c2.joints[*j].mae_deg, c1.joints[*j].saturated_time_s
            );
        }
    }
    // The path saturates: the pump's flow is shared for seconds, not ticks.
    assert!(saturated_s > 2.0, "pump saturated only {saturated_s} s");
    for (k, j) in JOINTS.iter().enumerate() {
        assert!(
            ratio[k] <= 1.02,
            "{j}: C1 / c2-matched MAE = {:.3} over 3 seeds",
            ratio[k]
        );
    }
}
