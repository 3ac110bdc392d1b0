//! Simulated time is the step count times the step, never a sum of steps:
//! a 3 s run at 1 ms ends at exactly 3.0 (MuJoCo's accumulated `time`
//! gives 2.9999999999997113), and every sample is stamped k dt.

mod common;

use imstwin::app::{load_model, load_scenario};
use imstwin::sim::Twin;

#[test]
fn times_are_steps_times_the_step() {
    let m = common::run_metrics(
        "flat-ground.toml",
        &["duration=3", "snapshots.times=[]"],
        Some("pid"),
    );
    assert_eq!(m.duration_s, 3.0, "duration_s {:?}", m.duration_s);
    let loaded = load_scenario(&common::scenario("flat-ground.toml"), &[], None).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "pid", "flat-ground.toml").unwrap();
    let dt = loaded.scenario.sim.physics_dt;
    for k in 0..2500u64 {
        twin.step().unwrap();
        assert_eq!(twin.sample().t_s, k as f64 * dt, "sample of step {k}");
        assert_eq!(twin.time(), (k + 1) as f64 * dt, "time after step {k}");
    }
}
