//! Two of the held-out scenarios (scenarios/heldout/, written from
//! docs/scenarios.md alone, never tuned on; docs/heldout.md), as a user
//! runs them: no `[controller]` tables, the as-built machine of each seed.
//! C1 must stay in its funnel wherever the pump's flow is not shared, and
//! track no worse than the PID on the mean over the joints and no joint
//! worse than 1.5x the PID. The whole evaluation (every held-out file, 5
//! seeds, intervals) is `scripts/heldout_eval.py`.

mod common;
use common::*;
use imstwin::app::{load_model, load_scenario};
use imstwin::hydraulics::SupplyParams;
use imstwin::sim::Twin;

/// The pump runs at full displacement (its flow shared) above this share
/// of its maximum flow.
const PUMP_SATURATED: f64 = 0.985;

/// C1 on `name` with `seed`: its true MAE per joint and its funnel
/// violations counted at control ticks where the pump is not at full flow.
fn c1_run(name: &str, seed: u64) -> ([f64; 3], [u64; 3]) {
    let path = root().join("scenarios/heldout").join(name);
    let set = vec![format!("seed={seed}"), "snapshots.times=[]".to_string()];
    let loaded = load_scenario(&path, &set, Some("c1")).unwrap();
    let q_max = match &loaded.scenario.supply {
        SupplyParams::Pump(p) => p.displacement_cm3_per_rev * 1e-6 * p.speed_rpm / 60.0,
        SupplyParams::ConstantPressure(_) => f64::INFINITY,
    };
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", name).unwrap();
    let mut prev = [0u64; 3];
    let mut violations = [0u64; 3];
    while twin.time() < loaded.scenario.duration - 1e-9 {
        twin.step().unwrap();
        let s = twin.sample();
        let shared = s.supply.pump_flow_m3_s >= PUMP_SATURATED * q_max;
        for j in 0..3 {
            let v = s.joints[j].telemetry.funnel_violations;
            if v > prev[j] && !shared {
                violations[j] += v - prev[j];
            }
            prev[j] = v;
        }
    }
    let m = twin.metrics(name, 0.0);
    (JOINTS.map(|j| m.joints[j].mae_deg), violations)
}

fn pid_mae(name: &str, seed: u64) -> [f64; 3] {
    let path = format!("heldout/{name}");
    let seed = format!("seed={seed}");
    let m = run_metrics(&path, &[&seed, "snapshots.times=[]"], Some("pid"));
    JOINTS.map(|j| m.joints[j].mae_deg)
}

fn check(name: &str, seeds: &[u64]) {
    let mut c1 = [0.0; 3];
    let mut pid = [0.0; 3];
    for &seed in seeds {
        let (mae, violations) = c1_run(name, seed);
        let p = pid_mae(name, seed);
        println!(
            "{name} seed {seed}: C1 {mae:.4?} deg, violations {violations:?}; PID {p:.4?} deg"
        );
        assert_eq!(
            violations, [0; 3],
            "{name} seed {seed}: C1 left its funnel where the pump was not saturated"
        );
        for j in 0..3 {
            c1[j] += mae[j] / seeds.len() as f64;
            pid[j] += p[j] / seeds.len() as f64;
        }
    }
    let mean = |x: &[f64; 3]| x.iter().sum::<f64>() / 3.0;
    assert!(
        mean(&c1) <= mean(&pid),
        "{name}: C1's mean true MAE {:.4} deg above the PID's {:.4}",
        mean(&c1),
        mean(&pid)
    );
    for j in 0..3 {
        assert!(
            c1[j] <= 1.5 * pid[j],
            "{name} {}: C1 {:.4} deg, more than 1.5x the PID's {:.4}",
            JOINTS[j],
            c1[j],
            pid[j]
        );
    }
}

#[test]
fn c1_holds_its_funnel_and_beats_the_pid_on_a_held_out_joint_path() {
    check("joint-path.toml", &[12, 13]);
}

#[test]
fn c1_holds_its_funnel_and_beats_the_pid_on_the_two_line_file() {
    check("minimal.toml", &[0, 1]);
}
