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

const FINE: [&str; 2] = ["sim.physics_dt=0.00025", "sim.hydraulic_substep=0.00025"];
const CLOSED_LOOP: [&str; 3] = ["flat-ground.toml", "complex.toml", "dig-cycle.toml"];

/// Quartering the physics step (1 ms -> 0.25 ms) moves the PID's tracking
/// (MAE per joint) and pump energy by under 1 % on every shipped
/// closed-loop scenario.
///
/// The PID is the deterministic probe of the coupling: its error is a
/// smooth lag, insensitive to the sensor noise (seed-to-seed spread of its
/// step change 0.03-0.13 %), so what moves is the integration. With the
/// hydraulics run one step ahead of MuJoCo and the chambers displaced at
/// the held speed v_n (`sim.coupling = "held"`) the valve flows lead the
/// displacement by one step, a first-order error: flat-ground bucket MAE
/// 1.1 % between 1 ms and 0.25 ms (this test fails so). The predictor
/// (`predicted`) brings it to 0.39 %, the staggered coupling (default) to
/// 0.16 % (docs/hydraulics.md, "Coupling to MuJoCo").
#[test]
fn quartering_the_physics_step_moves_the_pid_and_pump_energy_by_under_one_percent() {
    for name in CLOSED_LOOP {
        let coarse = run_metrics(name, &[], Some("pid"));
        let fine = run_metrics(name, &FINE, Some("pid"));
        let mut pairs = vec![("pump_j", coarse.energy.pump_j, fine.energy.pump_j)];
        for j in ["boom", "arm", "bucket"] {
            pairs.push((j, coarse.joints[j].mae_deg, fine.joints[j].mae_deg));
        }
        for (what, a, b) in &pairs {
            println!(
                "{name} pid {what}: {a:.6} at 1 ms vs {b:.6} at 0.25 ms ({:.3} %)",
                100.0 * rel(*a, *b)
            );
        }
        for (what, a, b) in pairs {
            assert!(
                rel(a, b) < 0.01,
                "{name} pid {what}: {a} at 1 ms vs {b} at 0.25 ms"
            );
        }
    }
}

/// Pump energy (supply pressure x displaced volume under flow matching: set
/// by the path, not by the noise) moves by under 1 % for every
/// controller when the step is quartered; the noise-driven MAE of c1 and c2
/// is judged over seeds (docs/hydraulics.md, "Convergence": a 5 Pa change
/// of the tank pressure moves C1's single-seed boom MAE by 2.2 %, so one
/// seed cannot show 1 %).
#[test]
fn quartering_the_physics_step_moves_every_controllers_energy_by_under_one_percent() {
    for name in CLOSED_LOOP {
        for c in ["c1", "c2"] {
            let coarse = run_metrics(name, &[], Some(c));
            let fine = run_metrics(name, &FINE, Some(c));
            // Not the cylinder work: the literal c2 hunts in stick-slip
            // and its friction work moves 1.1 % on the complex path.
            let (a, b) = (coarse.energy.pump_j, fine.energy.pump_j);
            println!(
                "{name} {c} pump_j: {a:.1} vs {b:.1} ({:.3} %)",
                100.0 * rel(a, b)
            );
            assert!(
                rel(a, b) < 0.01,
                "{name} {c} pump_j: {a} at 1 ms vs {b} at 0.25 ms"
            );
        }
    }
}

/// The coupling's step error on the PID (the deterministic probe, above):
/// the staggered coupling (default) no worse than the predicted one it
/// replaces, and both well under the held coupling's, whose valve flows
/// run one step ahead of the displacement (first order: quartering the
/// step leaves 3/4 of its error, a second-order scheme 15/16 of a much
/// smaller one). Measured on flat ground, worst joint: staggered 0.16 %,
/// predicted 0.39 %, held 1.12 %.
#[test]
fn the_staggered_coupling_converges_the_pid_at_least_as_well_as_the_predicted() {
    let err = |coupling: &str| {
        let set = format!("sim.coupling=\"{coupling}\"");
        let coarse = run_metrics("flat-ground.toml", &[set.as_str()], Some("pid"));
        let mut fine_set = FINE.to_vec();
        fine_set.push(set.as_str());
        let fine = run_metrics("flat-ground.toml", &fine_set, Some("pid"));
        ["boom", "arm", "bucket"]
            .iter()
            .map(|j| rel(coarse.joints[*j].mae_deg, fine.joints[*j].mae_deg))
            .fold(0.0f64, f64::max)
    };
    let (held, predicted, staggered) = (err("held"), err("predicted"), err("staggered"));
    println!(
        "worst joint MAE step error: held {:.3} %, predicted {:.3} %, staggered {:.3} %",
        100.0 * held,
        100.0 * predicted,
        100.0 * staggered
    );
    assert!(
        staggered <= predicted,
        "staggered {staggered}, predicted {predicted}"
    );
    assert!(predicted < 0.5 * held, "held {held}, predicted {predicted}");
    assert!(staggered < 0.5 * held, "held {held}, staggered {staggered}");
}

/// Closed valves hold the arm: with every port closed each cylinder creeps
/// only as fast as leakage allows. Bound: every closed edge passes at most
/// `K_v leak sqrt(p_s)` (two edges per port, supply at most 16 MPa here or
/// the chamber's own pressure) and the piston seal `c p`, so the piston
/// moves at most `(2 K_v leak sqrt(p) + c p) T / A_B` in T (A_B the smaller
/// area).
#[test]
fn closed_valves_hold_the_arm() {
    const T_S: f64 = 5.0;
    let mut set = CLOSED_VALVES.to_vec();
    let duration = format!("duration={T_S}");
    set.push(&duration);
    let (mut twin, _) = twin_of("open-loop-step.toml", &set, "open-loop");
    twin.step().unwrap();
    let x0: Vec<f64> = twin.sample().joints.iter().map(|j| j.x_m).collect();
    let mut drift = vec![0.0f64; x0.len()];
    let mut p_max = 16.0e6f64;
    while twin.time() < T_S - 1e-9 {
        twin.step().unwrap();
        for (k, j) in twin.sample().joints.iter().enumerate() {
            drift[k] = drift[k].max((j.x_m - x0[k]).abs());
            p_max = p_max.max(j.p_a_pa.max(j.p_b_pa));
        }
    }
    // open-loop-step.toml keeps the default valves.
    let machine = imstwin::scenario::MachineConfig::default();
    for (k, joint) in twin.joints().iter().enumerate() {
        let valve = &machine.actuator(&joint.name).unwrap().valve;
        let cyl = twin.circuit().cylinder(k);
        let (_, area_b) = twin.circuit().areas_m2(k);
        let bound_m = (2.0 * valve.flow_gain() * valve.leak_fraction * p_max.sqrt()
            + cyl.leakage_m3_per_s_pa * p_max)
            * T_S
            / area_b;
        println!(
            "{}: max drift {:.4} mm in {T_S} s, leakage bound {:.4} mm",
            joint.name,
            drift[k] * 1e3,
            bound_m * 1e3
        );
        assert!(
            drift[k] <= bound_m,
            "{} drifted {} m in {T_S} s; leakage allows {bound_m} m",
            joint.name,
            drift[k]
        );
    }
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
        "machine.tolerances.valve_flow_rel=0.2",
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
        "realtime_factor_logged_loop_cpu",
        "realtime_factor_unlogged_run",
        "bare_mj_step_us_start",
        "bare_mj_step_us_end",
        "realtime_factor_logged_inline",
        "peak_rss_mb",
    ] {
        let x = v[k].as_f64().unwrap_or_else(|| panic!("{k} in {out}"));
        assert!(x.is_finite() && x > 0.0, "{k} = {x}");
    }
    // The host check is the spread of the three bare steps, and warns
    // when it is large.
    let b: Vec<f64> = [
        "bare_mj_step_us_start",
        "bare_mj_step_us",
        "bare_mj_step_us_end",
    ]
    .iter()
    .map(|k| v[k].as_f64().unwrap())
    .collect();
    let spread = b.iter().cloned().fold(f64::MIN, f64::max)
        / b.iter().cloned().fold(f64::MAX, f64::min)
        - 1.0;
    let drift = v["host_drift"].as_f64().unwrap();
    assert!(
        (drift - spread).abs() < 1e-12,
        "host_drift {drift}, spread {spread}"
    );
    assert_eq!(
        err.contains("the host was not quiet"),
        drift > imstwin::perf::HOST_DRIFT_WARN,
        "{err}"
    );
}

/// The twin of a shipped scenario with overrides, built in-process.
fn twin_of(name: &str, set: &[&str], controller: &str) -> (imstwin::sim::Twin, f64) {
    use imstwin::app::{load_model, load_scenario};
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let loaded = load_scenario(&scenario(name), &set, Some(controller)).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let twin = imstwin::sim::Twin::new(
        &model,
        &loaded.scenario,
        controller,
        &loaded.path.display().to_string(),
    )
    .unwrap();
    (twin, loaded.scenario.duration)
}

const CLOSED_VALVES: [&str; 7] = [
    "controller.open_loop.boom.port_a=[]",
    "controller.open_loop.boom.port_b=[]",
    "controller.open_loop.arm.port_a=[]",
    "controller.open_loop.arm.port_b=[]",
    "controller.open_loop.bucket.port_a=[]",
    "controller.open_loop.bucket.port_b=[]",
    "snapshots.times=[]",
];

/// The extra holding force [N] of joint `j` for `mass_kg` at the payload
/// site, by statics (see the test below).
fn payload_force_n(twin: &imstwin::sim::Twin, j: usize, mass_kg: f64) -> f64 {
    let model = twin.data().model();
    let site = |n: &str| {
        let id = model.id(imstwin::mujoco::ObjKind::Site, n).unwrap();
        twin.data().site_xpos()[id]
    };
    let joint = &twin.joints()[j];
    let g = -model.gravity()[2];
    let dz_dq = -joint.axis_y * (site("payload")[0] - site(&format!("{}_pivot", joint.name))[0]);
    let q = twin.data().qpos()[joint.ids.qpos];
    mass_kg * g * dz_dq / joint.map.piston(q).1
}

/// A payload in the bucket from t = 0 raises each cylinder's holding force
/// by what statics says: the payload's weight m g times the rate its height
/// changes with the joint, `dz/dq = -axis_y (x_payload - x_pivot)` (a
/// rotation about the joint's axis, in the x-z plane), over the cylinder's
/// moment arm dL/dq: `dF = m g dz/dq / (dL/dq)`. Pressures from the twin's
/// first sample (t = 0), geometry from the site positions.
#[test]
fn a_payload_raises_the_holding_pressure_by_the_analytic_amount() {
    const PAYLOAD_KG: f64 = 760.0;
    let mut set = CLOSED_VALVES.to_vec();
    set.push("duration=0.01");
    let (mut empty, _) = twin_of("open-loop-step.toml", &set, "open-loop");
    let mass = format!("payload.mass_kg={PAYLOAD_KG}");
    set.push(&mass);
    let (mut loaded, _) = twin_of("open-loop-step.toml", &set, "open-loop");
    let expected: Vec<f64> = (0..loaded.joints().len())
        .map(|j| payload_force_n(&loaded, j, PAYLOAD_KG))
        .collect();
    empty.step().unwrap();
    loaded.step().unwrap();
    for (j, joint) in loaded.joints().iter().enumerate() {
        let expected_n = expected[j];
        let got_n =
            loaded.sample().joints[j].pressure_force_n - empty.sample().joints[j].pressure_force_n;
        let (area_a, _) = loaded.circuit().areas_m2(j);
        println!(
            "{}: holding force +{:.3} kN (analytic {:.3} kN), cap side +{:.3} MPa",
            joint.name,
            got_n / 1e3,
            expected_n / 1e3,
            (loaded.sample().joints[j].p_a_pa - empty.sample().joints[j].p_a_pa) / 1e6
        );
        assert!(
            (got_n - expected_n).abs() <= 1e-6 * expected_n.abs().max(1.0),
            "{}: the payload raised the holding force by {got_n} N, statics says {expected_n} N (pressure change {} MPa on A_A = {area_a} m^2)",
            joint.name,
            (got_n - expected_n) / area_a / 1e6
        );
    }
}

/// A 760 kg payload present at t = 0 is part of the initial equilibrium:
/// with every valve closed, the boom moves no more than leakage allows.
/// Had the holding pressures been computed without it, the oil columns
/// would have to compress under the extra force dF: the static sag of a
/// cylinder with trapped oil is `dx = dF / k`, `k = beta (A_A^2 / V_A +
/// A_B^2 / V_B)` (dV = A dx per chamber changes its pressure by beta dV / V),
/// and a load applied at once overshoots it. The leakage bound: every closed
/// edge passes at most `K_v leak sqrt(p_s)`, two edges per port, so the
/// piston creeps at most `2 K_v leak sqrt(p_s) T / A_B` in T (the smaller
/// area), plus the piston seal `c p_s T / A_B`.
#[test]
fn a_payload_at_the_start_is_in_the_initial_equilibrium() {
    const PAYLOAD_KG: f64 = 760.0;
    const T_S: f64 = 0.5;
    let mut set = CLOSED_VALVES.to_vec();
    let mass = format!("payload.mass_kg={PAYLOAD_KG}");
    let duration = format!("duration={T_S}");
    set.push(&mass);
    set.push(&duration);
    let (mut loaded, _) = twin_of("open-loop-step.toml", &set, "open-loop");
    let df_n = payload_force_n(&loaded, 0, PAYLOAD_KG);
    loaded.step().unwrap();
    let x0 = loaded.sample().joints[0].x_m;
    let j0 = loaded.sample().joints[0];
    let mut sag_m = 0.0f64;
    while loaded.time() < T_S - 1e-9 {
        loaded.step().unwrap();
        sag_m = sag_m.max((loaded.sample().joints[0].x_m - x0).abs());
    }
    let c = loaded.circuit();
    let cyl = c.cylinder(0);
    let (area_a, area_b) = c.areas_m2(0);
    let v_a = cyl.dead_volume_a_m3 + area_a * x0;
    let v_b = cyl.dead_volume_b_m3 + area_b * (loaded.cylinder_map(0).stroke_m - x0);
    let beta = c.fluid().bulk_modulus(j0.p_a_pa.max(j0.p_b_pa));
    let k = beta * (area_a * area_a / v_a + area_b * area_b / v_b);
    let compliance_sag_m = df_n / k;
    // open-loop-step.toml keeps the default valves.
    let machine = imstwin::scenario::MachineConfig::default();
    let valve = &machine.actuator("boom").unwrap().valve;
    let p_s = j0.p_a_pa.max(16.0e6);
    let creep_m = (2.0 * valve.flow_gain() * valve.leak_fraction * p_s.sqrt()
        + cyl.leakage_m3_per_s_pa * p_s)
        * T_S
        / area_b;
    println!(
        "boom: payload force {:.1} kN, sag {:.4} mm in {T_S} s; oil compliance alone {:.4} mm; leakage bound {:.4} mm",
        df_n / 1e3,
        sag_m * 1e3,
        compliance_sag_m * 1e3,
        creep_m * 1e3
    );
    assert!(
        creep_m < 0.5 * compliance_sag_m,
        "the test can tell the two apart"
    );
    assert!(
        sag_m <= creep_m,
        "the boom sagged {sag_m} m in {T_S} s, more than leakage allows ({creep_m} m; an unbalanced payload gives ~{compliance_sag_m} m)"
    );
}

/// With 760 kg in the bucket from t = 0 on the flat-ground path, the
/// mechanical ledger closes to 1e-3 (the payload's energy is in the
/// initial state, not booked as brought in). Under the PID: this tests the
/// ledger's booking; C1 rings with this payload on the load-sensing pump
/// (arm MAE 0.69 deg, 0.78 kJ of kinetic energy left at the end: the pump's
/// flow is shared 3 s of 12, docs/reproduction.md "Open"),
/// which moves its ledger to 1.1e-3 by the step's own first-order work
/// booking, not by the payload's.
#[test]
fn a_payload_from_the_start_keeps_the_mechanical_ledger_closed() {
    let m = run_metrics(
        "flat-ground.toml",
        &["payload.mass_kg=760", "snapshots.times=[]"],
        Some("pid"),
    );
    println!(
        "mechanical balance {:.2e}, hydraulic {:.2e}, payload energy {:.1} J",
        m.mechanical.balance_error, m.energy.balance_error, m.mechanical.payload_energy_j
    );
    assert!(
        m.mechanical.balance_error.abs() <= 1e-3,
        "mechanical balance {}",
        m.mechanical.balance_error
    );
    assert_eq!(m.mechanical.payload_energy_j, 0.0);
}

/// The MJCF name contract: a small model written here, with one actuated
/// hinge and one passive hinge, then with a name missing and with a slide.
#[test]
fn actuated_joints_come_from_the_mjcf_name_contract() {
    use imstwin::mujoco::Model;
    let dir = temp_dir("contract");
    let mjcf = |joint_type: &str, barrel: bool| {
        format!(
            r#"<mujoco model="contract">
  <worldbody>
    {barrel_site}
    <body name="link1">
      <joint name="lift" type="{joint_type}" axis="0 1 0" range="-0.5 0.5" limited="true"/>
      <geom type="box" size="0.5 0.05 0.05" pos="0.5 0 0" mass="10"/>
      <site name="lift_cyl_rod" pos="0.6 0 0"/>
      <body name="link2" pos="1 0 0">
        <joint name="passive" type="hinge" axis="0 1 0"/>
        <geom type="box" size="0.2 0.05 0.05" pos="0.2 0 0" mass="1"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="lift_cyl" limited="true" range="0.3 1.2">
      <site site="{barrel_name}"/>
      <site site="lift_cyl_rod"/>
    </spatial>
  </tendon>
  <actuator><general name="lift_cyl" tendon="lift_cyl"/></actuator>
</mujoco>"#,
            barrel_site = if barrel {
                r#"<site name="lift_cyl_barrel" pos="0 0 -0.6"/>"#
            } else {
                r#"<site name="other_pin" pos="0 0 -0.6"/>"#
            },
            barrel_name = if barrel {
                "lift_cyl_barrel"
            } else {
                "other_pin"
            },
        )
    };
    let load = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let file = path.display().to_string();
        (Model::from_xml(&path).unwrap(), file)
    };
    let (model, file) = load("good.xml", mjcf("hinge", true));
    let joints = imstwin::sim::actuated_joints(&model, &file).unwrap();
    let names: Vec<&str> = joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["lift"], "the passive joint is not actuated");

    let (model, file) = load("missing.xml", mjcf("hinge", false));
    let e = imstwin::sim::discover_joints(&model, &file).unwrap_err();
    let text = e.to_string();
    println!("{text}");
    assert!(
        text.contains("missing.xml") && text.contains("lift_cyl_barrel"),
        "{text}"
    );
    assert_eq!(e.exit_code(), 2);

    let (model, file) = load("slide.xml", mjcf("slide", true));
    let e = imstwin::sim::discover_joints(&model, &file).unwrap_err();
    let text = e.to_string();
    println!("{text}");
    assert!(
        text.contains("slide.xml") && text.contains("'lift'") && text.contains("not a hinge"),
        "{text}"
    );
    assert_eq!(e.exit_code(), 2);
}

/// Both ledgers close from the metrics JSON alone: every term is in the
/// file, and the balances recomputed from the file (the definitions of
/// docs/metrics.md) agree with the file's `balance_error` and close to
/// 1e-3, on flat ground, at saturation (the pistons on their stops) and
/// on the dig cycle (soil, payload in and out).
#[test]
fn both_ledgers_close_from_the_metrics_json() {
    for name in ["flat-ground.toml", "saturation.toml", "dig-cycle.toml"] {
        let m = run(name, &["snapshots.times=[]"]);
        let v = serde_json::to_value(&m).unwrap();
        let e = &v["energy"];
        let f = |o: &serde_json::Value, k: &str| {
            o[k].as_f64()
                .unwrap_or_else(|| panic!("{name}: metrics JSON lacks {k}"))
        };
        let pump = f(e, "pump_j");
        let work = f(e, "useful_work_j");
        let rhs = work
            + f(e, "throttle_loss_j")
            + f(e, "relief_loss_j")
            + f(e, "makeup_loss_j")
            + f(e, "leakage_loss_j")
            + f(e, "stored_change_j")
            - f(e, "transport_j")
            + f(e, "cavitation_j");
        let hydraulic = (pump - rhs) / pump.abs().max(work.abs()).max(1.0);
        let me = &v["mechanical"];
        let cyl = f(me, "cylinder_work_j");
        let residual = cyl
            - f(me, "friction_loss_j")
            - f(me, "kinetic_change_j")
            - f(me, "potential_change_j")
            - f(me, "external_work_j")
            - f(me, "joint_damping_loss_j")
            - f(me, "end_stop_work_j")
            + f(me, "payload_energy_j");
        let scale = cyl
            .abs()
            .max(f(me, "potential_change_j").abs())
            .max(f(me, "friction_loss_j").abs())
            .max(1.0);
        let mechanical = residual / scale;
        let hyd_w = f(me, "hydraulic_work_j");
        let coupling = (hyd_w - cyl) / hyd_w.abs().max(cyl.abs()).max(1.0);
        println!(
            "{name}: hydraulic {hydraulic:.2e} (file {:.2e}), mechanical {mechanical:.2e} (file {:.2e}), coupling {coupling:.2e}, make-up {:.2} J, transport {:.2} J, cavitation {:.3} J, relief {:.1} J, stops {:.1} J",
            f(e, "balance_error"),
            f(me, "balance_error"),
            f(e, "makeup_loss_j"),
            f(e, "transport_j"),
            f(e, "cavitation_j"),
            f(e, "relief_loss_j"),
            f(me, "end_stop_work_j"),
        );
        assert!((hydraulic - f(e, "balance_error")).abs() < 1e-12, "{name}");
        assert!(
            (mechanical - f(me, "balance_error")).abs() < 1e-12,
            "{name}"
        );
        assert!((coupling - f(me, "coupling_error")).abs() < 1e-12, "{name}");
        assert!(
            hydraulic.abs() < 1e-3,
            "{name}: hydraulic balance {hydraulic}"
        );
        assert!(
            mechanical.abs() < 1e-3,
            "{name}: mechanical balance {mechanical}"
        );
        assert!(coupling.abs() < 1e-3, "{name}: coupling {coupling}");
        // The file's shares add up to their totals' parts.
        assert!(
            f(e, "supply_relief_loss_j") + f(e, "port_relief_loss_j") - f(e, "relief_loss_j")
                < 1e-9 * pump.abs().max(1.0)
        );
    }
}

/// `payload.point` is where the payload's mass acts. Two 760 kg payloads,
/// one at the MJCF's centre of the heaped load, one moved forward and up
/// in the bucket frame, held still with closed valves: each cylinder's
/// holding force differs by the change of the lever arm of `m g` about its
/// joint, `dF = m g (-axis_y) (x_2 - x_1) / (dL/dq)`, with `x` the world x of
/// each point from the bucket body's pose (not from the payload body).
/// Giving the MJCF's own point changes nothing.
#[test]
fn the_payload_acts_at_its_point() {
    const PAYLOAD_KG: f64 = 760.0;
    const P1: [f64; 3] = [0.36, 0.0, -0.36];
    const P2: [f64; 3] = [0.12, 0.0, -0.18];
    let twin_at = |point: Option<[f64; 3]>| {
        let mut set = CLOSED_VALVES.to_vec();
        set.push("duration=0.01");
        let mass = format!("payload.mass_kg={PAYLOAD_KG}");
        set.push(&mass);
        let p = point.map(|p| format!("payload.point=[{}, {}, {}]", p[0], p[1], p[2]));
        if let Some(p) = &p {
            set.push(p);
        }
        let (mut t, _) = twin_of("open-loop-step.toml", &set, "open-loop");
        t.step().unwrap();
        t
    };
    let (absent, at1, at2) = (twin_at(None), twin_at(Some(P1)), twin_at(Some(P2)));
    let world_x = |twin: &imstwin::sim::Twin, p: [f64; 3]| {
        let model = twin.data().model();
        let b = model.id(imstwin::mujoco::ObjKind::Body, "bucket").unwrap();
        let (x, q) = (twin.data().xpos()[b], twin.data().xquat()[b]);
        // Rotation about y only (planar front): x' = cos a x + sin a z.
        let (w, y) = (q[0], q[2]);
        let (c, s) = (w * w - y * y, 2.0 * w * y);
        x[0] + c * p[0] + s * p[2]
    };
    let site_x = |twin: &imstwin::sim::Twin| {
        let id = twin
            .data()
            .model()
            .id(imstwin::mujoco::ObjKind::Site, "payload")
            .unwrap();
        twin.data().site_xpos()[id][0]
    };
    for twin in [&at1, &at2] {
        let p = if std::ptr::eq(twin, &at1) { P1 } else { P2 };
        assert!(
            (site_x(twin) - world_x(twin, p)).abs() < 1e-9,
            "the payload body is at its point"
        );
    }
    let g = -at1.data().model().gravity()[2];
    for (j, joint) in at1.joints().iter().enumerate() {
        let q = at1.data().qpos()[joint.ids.qpos];
        let dl = at1.cylinder_map(j).piston(q).1;
        let expected_n =
            PAYLOAD_KG * g * (-joint.axis_y) * (world_x(&at2, P2) - world_x(&at1, P1)) / dl;
        let got_n =
            at2.sample().joints[j].pressure_force_n - at1.sample().joints[j].pressure_force_n;
        println!(
            "{}: holding force {:.3} kN at P1, {:.3} kN at P2: change {:+.4} kN, lever arm says {:+.4} kN",
            joint.name,
            at1.sample().joints[j].pressure_force_n / 1e3,
            at2.sample().joints[j].pressure_force_n / 1e3,
            got_n / 1e3,
            expected_n / 1e3
        );
        assert!(
            expected_n.abs() > 100.0,
            "{}: the test moves the lever arm",
            joint.name
        );
        assert!(
            (got_n - expected_n).abs() <= 1e-6 * expected_n.abs(),
            "{}: the point moved the holding force by {got_n} N, the lever arm says {expected_n} N",
            joint.name
        );
        assert_eq!(
            absent.sample().joints[j].pressure_force_n,
            at1.sample().joints[j].pressure_force_n,
            "{}: the MJCF's own point is the default",
            joint.name
        );
    }
}
