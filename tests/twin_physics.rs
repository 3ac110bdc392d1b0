//! The coupled twin against physics: both energy balances close on every
//! shipped scenario, results converge as the physics step shrinks, closed
//! valves hold the arm, and the sweep is reproducible and shardable.

mod common;
use common::*;
use imstwin::sim::Metrics;

fn run(name: &str, set: &[&str]) -> Metrics {
    run_metrics(name, set, None)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-12)
}

/// pump = work + losses + stored change (hydraulic side) and cylinder work
/// = friction + dKE + dPE + external work + pin damping + stops (MuJoCo
/// side), within 1 %, on every shipped scenario with its own controller.
#[test]
fn energy_ledgers_close_on_every_shipped_scenario() {
    let mut names: Vec<String> = std::fs::read_dir(root().join("scenarios"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 4, "{names:?}");
    for n in &names {
        let m = run(n, &[]);
        let e = &m.energy;
        println!(
            "{n}: pump {:.1} kJ, work {:.1} kJ, throttle {:.1} kJ, hydraulic balance {:.2e}, mechanical balance {:.2e}, coupling {:.2e}",
            e.pump_j / 1e3,
            e.useful_work_j / 1e3,
            e.throttle_loss_j / 1e3,
            e.balance_error,
            m.mechanical.balance_error,
            m.mechanical.coupling_error
        );
        assert!(e.pump_j > 1e3, "{n}: the pump did real work");
        assert!(
            e.balance_error.abs() < 0.01,
            "{n}: hydraulic balance {}",
            e.balance_error
        );
        assert!(
            m.mechanical.balance_error.abs() < 0.01,
            "{n}: mechanical balance {}",
            m.mechanical.balance_error
        );
        // Nothing non-finite anywhere (serde_json writes NaN and inf as null).
        assert!(m.failure.is_none(), "{n}: {:?}", m.failure);
        let mut v = serde_json::to_value(&m).unwrap();
        v.as_object_mut().unwrap().remove("failure");
        let text = v.to_string();
        assert!(!text.contains("null"), "{n}: non-finite metric in {text}");
    }
}

/// Quartering the physics step (1 ms -> 0.25 ms) changes pump energy,
/// cylinder work and tracking by under 1 %.
#[test]
fn quartering_the_physics_step_changes_results_by_under_one_percent() {
    let coarse = run("flat-ground.toml", &[]);
    let fine = run(
        "flat-ground.toml",
        &["sim.physics_dt=0.00025", "sim.hydraulic_substep=0.00025"],
    );
    let pairs = [
        ("pump_j", coarse.energy.pump_j, fine.energy.pump_j),
        (
            "useful_work_j",
            coarse.energy.useful_work_j,
            fine.energy.useful_work_j,
        ),
        (
            "boom mae",
            coarse.joints["boom"].mae_deg,
            fine.joints["boom"].mae_deg,
        ),
        (
            "arm mae",
            coarse.joints["arm"].mae_deg,
            fine.joints["arm"].mae_deg,
        ),
        (
            "bucket mae",
            coarse.joints["bucket"].mae_deg,
            fine.joints["bucket"].mae_deg,
        ),
    ];
    for (what, a, b) in pairs {
        println!("{what}: {a:.6} vs {b:.6} ({:.3} %)", 100.0 * rel(a, b));
    }
    for (what, a, b) in pairs {
        // Tracking errors of a few thousandths of a degree sit at the
        // sensor-noise floor (0.5 mm of piston ~ 0.08 deg of boom); there a
        // change below 0.5e-3 deg (~3 um of piston travel) counts as
        // converged even when it is more than 1 % of the figure.
        let floor = if what.ends_with("mae") { 0.5e-3 } else { 0.0 };
        assert!(
            rel(a, b) < 0.01 || (a - b).abs() < floor,
            "{what}: {a} at 1 ms vs {b} at 0.25 ms"
        );
    }
}

/// Closed valves hold the arm: with every port closed the cylinders creep
/// only at the rate the closed-edge and seal leakage allow.
#[test]
fn closed_valves_hold_the_arm() {
    let m = run(
        "open-loop-step.toml",
        &[
            "controller.open_loop.boom.port_a=[]",
            "controller.open_loop.boom.port_b=[]",
            "controller.open_loop.arm.port_a=[]",
            "controller.open_loop.arm.port_b=[]",
            "controller.open_loop.bucket.port_a=[]",
            "controller.open_loop.bucket.port_b=[]",
            "duration=5.0",
            "snapshots.times=[]",
        ],
    );
    for j in ["boom", "arm", "bucket"] {
        let jm = &m.joints[j];
        // The reference is the start pose held: the error is the drift.
        println!(
            "{j}: max drift {:.4} deg ({:.3} mm)",
            jm.max_abs_deg, jm.mae_mm
        );
        assert!(
            jm.max_abs_deg < 0.2,
            "{j} drifted {} deg in 5 s",
            jm.max_abs_deg
        );
    }
    // Leakage is small but real: energy went through it.
    assert!(m.energy.leakage_loss_j > 0.0);
}

#[test]
fn sweep_shards_add_up_and_a_run_replays_alone() {
    let dir = temp_dir("sweep");
    let s = scenario("flat-ground.toml").display().to_string();
    let common = [
        "--set",
        "duration=1.5",
        "--set",
        "snapshots.times=[]",
        "--set",
        "sweep.payload_kg=[0.0, 300.0]",
        "--set",
        "sweep.bulk_modulus_rel=0.2",
        "--set",
        "sweep.noise_scale=[0.5, 2.0]",
    ];
    let full = dir.join("full.jsonl");
    let mut args = vec!["sweep", s.as_str(), "--runs", "6", "--jobs", "2", "--out"];
    let full_s = full.display().to_string();
    args.push(&full_s);
    args.extend_from_slice(&common);
    let (code, _, err) = run_cli(&args);
    assert_eq!(code, 0, "{err}");
    let strip = |line: &str| {
        let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
        v["metrics"]["wall_s"] = 0.into();
        v["metrics"]["realtime_factor"] = 0.into();
        v
    };
    let full_lines: Vec<serde_json::Value> = std::fs::read_to_string(&full)
        .unwrap()
        .lines()
        .map(strip)
        .collect();
    assert_eq!(full_lines.len(), 6);
    // Runs differ from each other (the draws do something).
    assert_ne!(full_lines[0]["params"], full_lines[1]["params"]);
    // Shards 1/3..3/3 together are the full sweep.
    let mut sharded = Vec::new();
    for k in 1..=3 {
        let out = dir.join(format!("shard{k}.jsonl"));
        let out_s = out.display().to_string();
        let shard = format!("{k}/3");
        let mut args = vec![
            "sweep",
            s.as_str(),
            "--runs",
            "6",
            "--jobs",
            "1",
            "--shard",
            &shard,
            "--out",
            &out_s,
        ];
        args.extend_from_slice(&common);
        let (code, _, err) = run_cli(&args);
        assert_eq!(code, 0, "{err}");
        sharded.extend(std::fs::read_to_string(&out).unwrap().lines().map(strip));
    }
    sharded.sort_by_key(|v| v["run"].as_u64().unwrap());
    assert_eq!(sharded, full_lines);
    // Run 4 alone is line 4.
    let one = dir.join("one.jsonl");
    let one_s = one.display().to_string();
    let mut args = vec![
        "sweep",
        s.as_str(),
        "--runs",
        "6",
        "--run",
        "4",
        "--out",
        &one_s,
    ];
    args.extend_from_slice(&common);
    let (code, _, err) = run_cli(&args);
    assert_eq!(code, 0, "{err}");
    let line = strip(
        std::fs::read_to_string(&one)
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    );
    assert_eq!(line, full_lines[4]);
    // The summary exists and counts the runs.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("full.summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["runs"], 6);
}

#[test]
fn bench_reports_every_field() {
    let (code, out, err) = run_cli(&[
        "bench",
        "--json",
        "--reps",
        "1",
        "--scenario",
        &scenario("open-loop-step.toml").display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for k in [
        "realtime_factor",
        "step_us",
        "bare_mj_step_us",
        "overhead_ratio",
        "realtime_factor_logged",
        "peak_rss_mb",
    ] {
        let x = v[k].as_f64().unwrap_or_else(|| panic!("{k} in {out}"));
        assert!(x.is_finite() && x > 0.0, "{k} = {x}");
    }
}
