//! The as-built machine (`[machine] build`, `[machine.tolerances]`,
//! docs/as-built.md): the plant is drawn from the scenario's seed within the
//! tolerances, reproducibly and apart from the sensor noise; a tolerance of
//! 0 is the datasheet value exactly; the link masses change in the model
//! the twin steps while the controllers' nominal keeps the MJCF's; what was
//! drawn is in the metrics and the MCAP metadata; a sweep draws a machine
//! per run.

mod common;
use common::*;
use imstwin::app::{load_model, load_scenario};
use imstwin::mujoco::ObjKind;
use imstwin::scenario::{parse, Build, Tolerances};
use imstwin::sim::Twin;

fn every_tolerance_zero() -> Vec<String> {
    [
        "oil_bulk_modulus_rel",
        "hose_bulk_modulus_rel",
        "air_fraction_rel",
        "coulomb_rel",
        "viscous_rel",
        "valve_flow_rel",
        "valve_lap_abs",
        "spool_frequency_rel",
        "dead_volume_rel",
        "leakage_rel",
        "link_mass_rel",
    ]
    .iter()
    .map(|k| format!("machine.tolerances.{k}=0.0"))
    .collect()
}

/// The default build is as-built; its draws lie within the tolerances and
/// move every toleranced value; with every tolerance 0 the plant is the
/// datasheet machine bit for bit; one tolerance at 0 keeps its own
/// quantity at the datasheet value while the others still move.
#[test]
fn a_tolerance_of_zero_is_the_datasheet_value_exactly() {
    let base = parse("duration = 1.0\nseed = 4\n", "t.toml", &[]).unwrap();
    assert_eq!(base.machine.build, Build::AsBuilt);
    let t = Tolerances::default();
    let (fluid, joints) = base.machine.built(base.seed);
    let f0 = &base.machine.fluid;
    let within = |x: f64, x0: f64, r: f64| (x / x0 - 1.0).abs() <= r && x != x0;
    assert!(within(
        fluid.oil_bulk_modulus_pa,
        f0.oil_bulk_modulus_pa,
        t.oil_bulk_modulus_rel
    ));
    assert!(within(
        fluid.air_fraction,
        f0.air_fraction,
        t.air_fraction_rel
    ));
    for j in JOINTS {
        let a = &joints[j];
        let a0 = base.machine.actuator(j).unwrap();
        assert!(within(
            a.valve.rated_flow_lpm,
            a0.valve.rated_flow_lpm,
            t.valve_flow_rel
        ));
        assert!(
            (a.valve.overlap_fraction - a0.valve.overlap_fraction).abs() <= t.valve_lap_abs
                && a.valve.overlap_fraction != a0.valve.overlap_fraction
        );
        assert!(within(
            a.cylinder.friction.coulomb_n,
            a0.cylinder.friction.coulomb_n,
            t.coulomb_rel
        ));
        assert!(within(
            a.cylinder.dead_volume_b_m3,
            a0.cylinder.dead_volume_b_m3,
            t.dead_volume_rel
        ));
        // What is not toleranced stays.
        assert_eq!(a.cylinder.bore_m, a0.cylinder.bore_m);
        assert_eq!(a.valve.overlap_compensation, a0.valve.overlap_compensation);
    }
    // Every tolerance 0: the datasheet machine exactly.
    let zero = parse(
        "duration = 1.0\nseed = 4\n",
        "t.toml",
        &every_tolerance_zero(),
    )
    .unwrap();
    let (fz, jz) = zero.machine.built(zero.seed);
    assert_eq!(fz, zero.machine.fluid);
    assert_eq!(jz, zero.machine.joints);
    // One tolerance 0: its quantity exact, the others drawn as before.
    let one = parse(
        "duration = 1.0\nseed = 4\n",
        "t.toml",
        &["machine.tolerances.valve_flow_rel=0.0".to_string()],
    )
    .unwrap();
    let (f1, j1) = one.machine.built(one.seed);
    assert_eq!(f1, fluid);
    for j in JOINTS {
        let a0 = one.machine.actuator(j).unwrap();
        assert_eq!(j1[j].valve.rated_flow_lpm, a0.valve.rated_flow_lpm);
        assert_eq!(
            j1[j].valve.overlap_fraction,
            joints[j].valve.overlap_fraction
        );
        assert_eq!(j1[j].cylinder, joints[j].cylinder);
    }
    // build = "datasheet": the file's values whatever the tolerances.
    let ds = parse(
        "duration = 1.0\nseed = 4\n[machine]\nbuild = \"datasheet\"\n",
        "t.toml",
        &[],
    )
    .unwrap();
    let (fd, jd) = ds.machine.built(ds.seed);
    assert_eq!(fd, ds.machine.fluid);
    assert_eq!(jd, ds.machine.joints);
}

/// A run of the as-built machine with every tolerance 0 is the run of the
/// datasheet machine, metric for metric (only the build's name differs).
#[test]
fn every_tolerance_zero_runs_the_datasheet_machine() {
    let mut zero: Vec<String> = every_tolerance_zero();
    zero.push("duration=1.0".into());
    zero.push("snapshots.times=[]".into());
    let zero: Vec<&str> = zero.iter().map(String::as_str).collect();
    let mut a = run_metrics("flat-ground.toml", &zero, Some("c1")).without_wall_clock();
    let mut b = run_metrics(
        "flat-ground.toml",
        &[
            "duration=1.0",
            "snapshots.times=[]",
            "machine.build=datasheet",
        ],
        Some("c1"),
    )
    .without_wall_clock();
    assert_eq!(b.machine.build, Build::Datasheet);
    b.machine.build = Build::AsBuilt;
    // The identities differ by the overrides given (what produced each run).
    let (ia, ib) = (a.identity.take(), b.identity.take());
    assert_ne!(ia, ib);
    assert_eq!(a, b);
    let c = run_metrics(
        "flat-ground.toml",
        &["duration=1.0", "snapshots.times=[]"],
        Some("c1"),
    );
    assert_ne!(c.joints, a.joints, "the default build draws a machine");
}

/// The draws cover their ranges (uniform: over 400 seeds the extremes come
/// within 2 % of the edges) and are reproducible.
#[test]
fn the_draws_fill_their_ranges_and_repeat() {
    let s = parse("duration = 1.0\n", "t.toml", &[]).unwrap();
    let r = Tolerances::default().valve_flow_rel;
    let q0 = s.machine.actuator("arm").unwrap().valve.rated_flow_lpm;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for seed in 0..400 {
        let q = s.machine.built(seed).1["arm"].valve.rated_flow_lpm / q0 - 1.0;
        lo = lo.min(q);
        hi = hi.max(q);
        assert!(q.abs() <= r);
    }
    assert!(lo < -0.98 * r && hi > 0.98 * r, "[{lo}, {hi}] of +-{r}");
    assert_eq!(s.machine.built(7), s.machine.built(7));
    assert_ne!(s.machine.built(7), s.machine.built(8));
}

/// The twin's model has the drawn link masses (so the holding pressures
/// follow them); the controllers' nominal mass is the MJCF's in both
/// builds; the metrics carry the draw; sensor noise does not move it.
#[test]
fn link_masses_change_in_the_stepped_model_not_in_the_nominal() {
    let build = |set: &[&str]| {
        let mut set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        set.push("duration=0.05".into());
        set.push("snapshots.times=[]".into());
        let loaded = load_scenario(&scenario("flat-ground.toml"), &set, Some("c1")).unwrap();
        let model = load_model(&loaded.mjcf_path).unwrap();
        let mut masses = Vec::new();
        let twin = Twin::with_controllers(
            &model,
            &loaded.scenario,
            "c1",
            "flat-ground.toml",
            &mut |s| {
                masses.push(s.nominal.mass_eq_kg);
                imstwin::registry::build("c1", s)
            },
        )
        .unwrap();
        let boom = model.id(ObjKind::Body, "boom").unwrap();
        let stepped = twin.data().model().body_mass()[boom];
        let st = twin.circuit().actuator_state(0);
        (model.body_mass()[boom], stepped, masses, st.p_a_pa, twin)
    };
    let (mjcf_ds, stepped_ds, nominal_ds, pa_ds, _) = build(&["machine.build=datasheet"]);
    let (mjcf, stepped, nominal, pa, twin) = build(&["machine.tolerances.link_mass_rel=0.2"]);
    assert_eq!(stepped_ds, mjcf_ds);
    assert_eq!(mjcf, mjcf_ds);
    assert!(
        stepped != mjcf && (stepped / mjcf - 1.0).abs() <= 0.2,
        "boom {stepped} kg, MJCF {mjcf} kg"
    );
    // The nominal reflected masses are the MJCF machine's in both builds.
    assert_eq!(nominal, nominal_ds);
    // The boom's holding pressure moved with the machine's masses.
    assert!(pa != pa_ds, "holding pressure {pa} vs {pa_ds}");
    let m = twin.metrics("flat-ground", 0.0);
    assert_eq!(m.machine.build, Build::AsBuilt);
    assert_eq!(m.machine.bodies["boom"].mass_kg, stepped);
    assert_eq!(m.machine.bodies["boom"].datasheet_mass_kg, mjcf);
    // The noise streams are not the machine's.
    let (_, stepped_noisy, _, _, twin_noisy) = build(&[
        "machine.tolerances.link_mass_rel=0.2",
        "sensors.position_noise_m=2e-3",
    ]);
    assert_eq!(stepped_noisy, stepped);
    assert_eq!(twin_noisy.metrics("x", 0.0).machine, m.machine);
}

/// The MCAP's metadata record says what was built (`machine_build`, the
/// same JSON as the metrics' `machine`).
#[test]
fn the_mcap_metadata_records_the_draw() {
    let dir = temp_dir("as-built-mcap");
    let mcap = dir.join("run.mcap");
    let metrics = dir.join("m.json");
    let (code, _, err) = run_cli(&[
        "run",
        scenario("flat-ground.toml").to_str().unwrap(),
        "--out",
        mcap.to_str().unwrap(),
        "--metrics",
        metrics.to_str().unwrap(),
        "--quiet",
        "--set",
        "duration=0.1",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&mcap).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    let drawn: serde_json::Value = serde_json::from_str(&meta.metadata["machine_build"]).unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_eq!(drawn, m["machine"]);
    assert_eq!(drawn["build"], "as-built");
    assert!(
        drawn["joints"]["bucket"]["rated_flow_lpm"]
            .as_f64()
            .unwrap()
            != 50.0
    );
}

/// `imstwin sweep`: each run is another as-built machine (its own seed);
/// the old plant spreads of `[sweep]` are refused, naming the tolerances.
#[test]
fn a_sweep_draws_a_machine_per_run() {
    let dir = temp_dir("as-built-sweep");
    let out = dir.join("s.jsonl");
    let (code, _, err) = run_cli(&[
        "sweep",
        scenario("flat-ground.toml").to_str().unwrap(),
        "--runs",
        "2",
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "duration=0.2",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    let m0 = &lines[0]["metrics"]["machine"];
    let m1 = &lines[1]["metrics"]["machine"];
    assert_eq!(m0["seed"], lines[0]["seed"]);
    assert_ne!(m0["joints"], m1["joints"]);
    let (code, _, err) = run_cli(&[
        "check",
        scenario("flat-ground.toml").to_str().unwrap(),
        "--set",
        "sweep.friction_rel=0.2",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("sweep.friction_rel") && err.contains("machine.tolerances"),
        "{err}"
    );
}
