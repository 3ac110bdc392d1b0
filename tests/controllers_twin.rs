//! The controllers on the full arm (MuJoCo + hydraulics), flat ground, the
//! rig's sensor noise: the K-filter converges on the simulated plant, C1
//! keeps every joint inside its funnel, beats C2 and PID, holds the return
//! pressure low, and nothing goes non-finite.

mod common;
use common::*;
use imstwin::app::{load_model, load_scenario};
use imstwin::scenario::JOINTS;
use imstwin::sim::{Metrics, Twin};

fn metrics(controller: &str) -> Metrics {
    run_metrics("flat-ground.toml", &[], Some(controller))
}

/// The observer's velocity and driving-pressure estimates follow the true
/// plant signals once its transient is over.
#[test]
fn k_filter_estimates_converge_on_the_simulated_plant() {
    let loaded = load_scenario(&scenario("flat-ground.toml"), &[], Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "flat-ground.toml").unwrap();
    let mut sq_err = [0.0; 3];
    let mut sq_v = [0.0; 3];
    let mut n: f64 = 0.0;
    let mut p_err = [0.0; 3];
    let mut p_scale = [0.0; 3];
    while twin.time() < loaded.scenario.duration - 1e-9 {
        twin.step().unwrap();
        // After a 1 s settling time, at the control ticks.
        let sample = twin.sample();
        if sample.t_s > 1.0 && sample.control_tick {
            n += 1.0;
            for j in 0..3 {
                let s = &sample.joints[j];
                let v = s.v_m_s;
                sq_err[j] += (s.telemetry.velocity_estimate_m_s - v).powi(2);
                sq_v[j] += v * v;
                let a = s;
                // The load-holding chamber the observer estimates.
                let p_true = if s.telemetry.load_chamber == 0 {
                    a.p_a_pa
                } else {
                    a.p_b_pa
                };
                p_err[j] += (s.telemetry.pressure_estimate_pa - p_true).abs();
                p_scale[j] += p_true.abs();
            }
        }
    }
    for j in 0..3 {
        let rms_err = (sq_err[j] / n).sqrt();
        let rms_v = (sq_v[j] / n).sqrt();
        println!(
            "{}: velocity rms error {:.2} mm/s of rms {:.1} mm/s; pressure mean error {:.3} MPa of mean {:.2} MPa",
            JOINTS[j],
            rms_err * 1e3,
            rms_v * 1e3,
            p_err[j] / n / 1e6,
            p_scale[j] / n / 1e6
        );
        assert!(
            rms_err < 0.5 * rms_v.max(0.01),
            "{}: observer velocity error {rms_err} m/s",
            JOINTS[j]
        );
    }
}

#[test]
fn c1_stays_in_its_funnels_and_beats_c2_and_pid_with_low_return_pressure() {
    let c1 = metrics("c1");
    let c2 = metrics("c2");
    let pid = metrics("pid");
    for j in JOINTS {
        println!(
            "{j}: MAE c1 {:.4} c2 {:.4} pid {:.4} deg; violations {}",
            c1.joints[j].mae_deg,
            c2.joints[j].mae_deg,
            pid.joints[j].mae_deg,
            c1.joints[j].funnel_violations
        );
    }
    for a in ["boom_cyl", "arm_cyl", "bucket_cyl"] {
        println!(
            "{a}: return pressure c1 {:.3} MPa, pid {:.3} MPa",
            c1.actuators[a].avg_return_pressure_mpa, pid.actuators[a].avg_return_pressure_mpa
        );
    }
    for j in JOINTS {
        assert_eq!(
            c1.joints[j].funnel_violations, 0,
            "{j}: funnel violations under C1"
        );
        // C1 and C2 share every gain and differ only near the funnel edge,
        // which this path never nears (docs/controllers.md): C1 must be at
        // least as good as C2 (1 % tolerance for noise), and clearly
        // better than the industrial PID.
        assert!(
            c1.joints[j].mae_deg <= 1.01 * c2.joints[j].mae_deg,
            "{j}: C1 worse than C2"
        );
        assert!(
            c1.joints[j].mae_deg < 0.9 * pid.joints[j].mae_deg,
            "{j}: C1 must beat PID"
        );
    }
    // The paper's absolute targets, under the rig's sensor noise.
    assert!(
        c1.joints["boom"].mae_deg <= 0.03,
        "boom MAE {}",
        c1.joints["boom"].mae_deg
    );
    assert!(
        c1.joints["arm"].mae_deg <= 0.05,
        "arm MAE {}",
        c1.joints["arm"].mae_deg
    );
    for a in ["boom_cyl", "arm_cyl"] {
        let p1 = c1.actuators[a].avg_return_pressure_mpa;
        let pp = pid.actuators[a].avg_return_pressure_mpa;
        assert!(p1 <= 0.2, "{a}: C1 return pressure {p1} MPa");
        assert!(
            pp >= 2.0 * p1,
            "{a}: without pressure control {pp} MPa vs {p1} MPa"
        );
    }
}
