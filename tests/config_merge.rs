//! Overrides merge onto the defaults of what they override; per-joint
//! tables are keyed by joint name and checked against the model; nothing
//! in a file is silently ignored; the controllers' nominal model is frozen
//! from the unperturbed plant and a sweep leaves it alone.
//!
//! Parser tests (no MuJoCo), and one short C1 run that shows the twin
//! hands the controllers the nominal model, not the plant.

mod common;

use imstwin::scenario::{self, Scenario, ScenarioError};
use proptest::prelude::*;
use toml::{Table, Value};

const FILE: &str = "merge.toml";

fn ser(s: &Scenario) -> Table {
    scenario::to_table(s, FILE).unwrap()
}

fn parse(text: &str, sets: &[&str]) -> Result<Scenario, ScenarioError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    scenario::parse(text, FILE, &sets)
}

fn leaves(t: &Table, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, Value)>) {
    for (k, v) in t {
        path.push(k.clone());
        match v {
            Value::Table(sub) => leaves(sub, path, out),
            other => out.push((path.clone(), other.clone())),
        }
        path.pop();
    }
}

fn all_leaves(t: &Table) -> Vec<(Vec<String>, Value)> {
    let mut out = Vec::new();
    leaves(t, &mut Vec::new(), &mut out);
    out
}

fn get<'a>(t: &'a Table, path: &[&str]) -> Option<&'a Value> {
    let (first, rest) = path.split_first()?;
    let v = t.get(*first)?;
    if rest.is_empty() {
        Some(v)
    } else {
        get(v.as_table()?, rest)
    }
}

fn shipped() -> Vec<(String, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut v: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| {
            (
                e.path().display().to_string(),
                std::fs::read_to_string(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// `--set key=<its own value>` for every leaf of `base`'s serialized form
/// (every table, every joint, the frozen nominal) leaves it unchanged.
fn every_leaf_is_a_no_op(text: &str, what: &str) {
    let base = parse(text, &[]).unwrap_or_else(|e| panic!("{what}: {e}"));
    let want = ser(&base);
    let all = all_leaves(&want);
    // The default tree has well over 200 leaves (3 joints x ~20 machine keys,
    // 3 x ~50 controller keys, 3 x 15 nominal keys, ...); a walk that found a
    // handful would test nothing.
    assert!(all.len() > 200, "{what}: only {} leaves", all.len());
    for (path, value) in all {
        let arg = format!("{}={}", path.join("."), value);
        let got = parse(text, &[&arg]).unwrap_or_else(|e| panic!("{what}: --set {arg}: {e}"));
        assert!(
            ser(&got) == want,
            "{what}: --set {arg} changed the scenario"
        );
    }
}

#[test]
fn every_default_leaf_set_to_its_default_changes_nothing() {
    every_leaf_is_a_no_op("duration = 1.0\n", "default scenario");
}

#[test]
fn every_shipped_leaf_set_to_its_value_changes_nothing() {
    for (path, text) in shipped() {
        every_leaf_is_a_no_op(&text, &path);
    }
}

#[test]
fn arm_spool_damping_at_its_default_keeps_the_arm() {
    let base = parse("duration = 1.0\n", &[]).unwrap();
    let set = parse("duration = 1.0\n", &["machine.arm.valve.spool_damping=0.7"]).unwrap();
    assert!(
        ser(&base) == ser(&set),
        "--set to the default changed the scenario"
    );
    let arm = set.machine.actuator("arm").unwrap();
    // The arm's own cylinder (mjcf/README.md), not the boom's 110/60.
    assert_eq!(arm.cylinder.bore_m, 0.095);
    assert_eq!(arm.cylinder.rod_m, 0.055);
    assert_eq!(arm, scenario::ActuatorConfig::arm());
    // A value that differs changes that key only.
    let other = parse("duration = 1.0\n", &["machine.arm.valve.spool_damping=0.5"]).unwrap();
    let a = other.machine.actuator("arm").unwrap();
    assert_eq!(a.valve.spool_damping, 0.5);
    let mut expect = scenario::ActuatorConfig::arm();
    expect.valve.spool_damping = 0.5;
    assert_eq!(a, expect);
    assert_eq!(
        other.machine.actuator("boom").unwrap(),
        scenario::ActuatorConfig::boom()
    );
}

#[test]
fn partial_cylinder_table_in_a_file_keeps_the_joints_other_values() {
    let s = parse(
        "duration = 1.0\n[machine.arm.cylinder]\nbore_m = 0.1\n[machine.bucket.cylinder.friction]\ncoulomb_n = 450.0\n",
        &[],
    )
    .unwrap();
    let arm = s.machine.actuator("arm").unwrap();
    let mut expect = scenario::ActuatorConfig::arm();
    expect.cylinder.bore_m = 0.1;
    assert_eq!(arm, expect);
    let bucket = s.machine.actuator("bucket").unwrap();
    let mut expect = scenario::ActuatorConfig::bucket();
    expect.cylinder.friction.coulomb_n = 450.0;
    assert_eq!(bucket, expect);
    // Controller tables too: one key of the boom's C1 gains.
    let s = parse("duration = 1.0\n[controller.c1.boom]\nc2 = 11.0\n", &[]).unwrap();
    let expect = imstwin::control::C1Params {
        c2: 11.0,
        ..Default::default()
    };
    assert_eq!(s.controller.c1.joint("boom").unwrap(), expect);
}

fn expect_err(r: Result<Scenario, ScenarioError>, needles: &[&str]) -> String {
    let e = match r {
        Ok(_) => panic!("accepted; expected an error with {needles:?}"),
        Err(e) => e.to_string(),
    };
    for n in needles {
        assert!(e.contains(n), "`{e}` lacks `{n}`");
    }
    e
}

/// A complete actuator table for a joint without defaults.
fn full_swing() -> String {
    let a = scenario::to_table(&scenario::ActuatorConfig::boom(), FILE).unwrap();
    let mut t = Table::new();
    let mut m = Table::new();
    m.insert("swing".into(), Value::Table(a));
    t.insert("machine".into(), Value::Table(m));
    toml::to_string(&t).unwrap()
}

#[test]
fn unknown_joint_names_file_and_key() {
    // Partial table of a joint without defaults: refused at parse, naming
    // the first missing key.
    expect_err(
        parse(
            "duration = 1.0\n[machine.swing.cylinder]\nbore_m = 0.1\n",
            &[],
        ),
        &[FILE, "machine.swing.", "no built-in defaults"],
    );
    // Complete: it parses, and the model check refuses it.
    let text = format!("duration = 1.0\n{}", full_swing());
    let s = parse(&text, &[]).unwrap();
    let e = s
        .check_joints(FILE, &["boom", "arm", "bucket"])
        .unwrap_err()
        .to_string();
    assert!(e.contains(FILE) && e.contains("`machine.swing`"), "{e}");
    // Controller tables: through --set too.
    let s = parse("duration = 1.0\n", &["controller.c1.bom.c1=5.0"]);
    // A controller table of an unknown joint without every key.
    expect_err(s, &[FILE, "controller.c1.bom."]);
    let c1 = scenario::to_table(&imstwin::control::C1Params::default(), FILE).unwrap();
    let mut t = Table::new();
    let mut c = Table::new();
    let mut k = Table::new();
    k.insert("bom".into(), Value::Table(c1));
    c.insert("c1".into(), Value::Table(k));
    t.insert("controller".into(), Value::Table(c));
    let text = format!("duration = 1.0\n{}", toml::to_string(&t).unwrap());
    let s = parse(&text, &[]).unwrap();
    let e = s
        .check_joints(FILE, &["boom", "arm", "bucket"])
        .unwrap_err()
        .to_string();
    assert!(e.contains(FILE) && e.contains("`controller.c1.bom`"), "{e}");
    // The nominal of an unknown joint.
    expect_err(
        parse(
            "duration = 1.0\n[controller.nominal.swing]\nbore_m = 0.1\n",
            &[],
        ),
        &[FILE, "controller.nominal.swing"],
    );
    // A scalar where a joint table belongs.
    expect_err(
        parse("duration = 1.0\n[machine]\ntank_presure_pa = 5.0\n", &[]),
        &[FILE, "machine.tank_presure_pa", "not a joint table"],
    );
    // A model joint without tables or defaults.
    let s = parse("duration = 1.0\n", &[]).unwrap();
    let e = s
        .check_joints(FILE, &["boom", "arm", "bucket", "swing"])
        .unwrap_err()
        .to_string();
    assert!(e.contains(FILE) && e.contains("machine.swing"), "{e}");
    assert!(s.machine.actuator("swing").is_err());
    assert!(s.controller.c1.joint("swing").is_err());
    // The shipped machine passes; a model without the bucket passes too
    // (the bucket's table is only its defaults) unless the file set it.
    s.check_joints(FILE, &["boom", "arm", "bucket"]).unwrap();
    s.check_joints(FILE, &["boom", "arm"]).unwrap();
    let s = parse(
        "duration = 1.0\n",
        &["machine.bucket.valve.spool_damping=0.6"],
    )
    .unwrap();
    let e = s
        .check_joints(FILE, &["boom", "arm"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("`machine.bucket`"), "{e}");
    // With the complete swing table and a model that has a swing: the
    // controller tables are still missing.
    let text = format!("duration = 1.0\n{}", full_swing());
    let s = parse(&text, &[]).unwrap();
    let e = s
        .check_joints(FILE, &["boom", "arm", "bucket", "swing"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("controller.c1.swing"), "{e}");
}

#[test]
fn ignored_keys_are_errors() {
    expect_err(
        parse(
            "duration = 1.0\n[trajectory]\nkind = \"hold\"\nwaypoints = [{ t = 0.0, boom_deg = 0.0, arm_deg = 0.0, bucket_deg = 0.0 }]\n",
            &[],
        ),
        &[FILE, "trajectory.waypoints", "hold"],
    );
    expect_err(
        parse(
            "duration = 1.0\n[trajectory]\nkind = \"hold\"\nspeed = 2.0\n",
            &[],
        ),
        &[FILE, "trajectory.speed"],
    );
    expect_err(
        parse("duration = 1.0\n", &["trajectory.waypoints=[]"]),
        &[FILE, "trajectory.waypoints"],
    );
    expect_err(
        parse(
            "duration = 1.0\n[machine.boom.cylinder]\nstroke_m = 0.9\n",
            &[],
        ),
        &[FILE, "machine.boom.cylinder.stroke_m", "MJCF"],
    );
    expect_err(
        parse("duration = 1.0\n[sensors]\nseed = 4\n", &[]),
        &[FILE, "sensors.seed"],
    );
    // Unknown keys in every other table are refused by the typed pass.
    for (table, key) in [
        ("machine.fluid", "oil"),
        ("machine.arm.valve", "gain"),
        ("machine.arm.cylinder.friction", "mu"),
        ("supply", "pressure"),
        ("sensors", "noise"),
        ("sim", "dt"),
        ("controller", "gain"),
        ("controller.c1.arm", "k"),
        ("controller.pid.arm", "k"),
        ("controller.open_loop.arm", "k"),
        ("controller.nominal.arm", "k"),
        ("initial", "pose"),
        ("payload", "mass"),
        ("soil", "depth"),
        ("snapshots", "fps"),
        ("sweep", "runs"),
    ] {
        expect_err(
            parse("duration = 1.0\n", &[&format!("{table}.{key}=1.0")]),
            &[FILE, key],
        );
    }
}

#[test]
fn duration_below_one_physics_step_is_refused_with_the_range() {
    expect_err(
        parse("duration = 0.0005\n", &[]),
        &[
            FILE,
            "duration",
            "sim.physics_dt = 0.001",
            "at least one physics step",
        ],
    );
    parse("duration = 0.001\n", &[]).unwrap();
}

#[test]
fn nominal_defaults_to_the_plant_and_is_explicit() {
    let s = parse("duration = 1.0\n", &[]).unwrap();
    let n = &s.controller.nominal;
    for j in ["boom", "arm", "bucket"] {
        let a = s.machine.actuator(j).unwrap();
        let nj = n.joint(j).unwrap();
        assert_eq!(nj, scenario::NominalJoint::from_plant(&a));
        assert_eq!(nj.bore_m, a.cylinder.bore_m);
        assert_eq!(nj.rated_flow_a_lpm, a.valve.rated_flow_lpm);
        assert_eq!(nj.kv_a(), a.valve.flow_gain());
        assert_eq!(nj.area_b_m2(), a.cylinder.area_b_m2());
        assert_eq!(nj.mass_factor, 1.0);
    }
    let sh = n.shared().unwrap();
    let fluid = imstwin::hydraulics::Fluid::new(&s.machine.fluid);
    assert_eq!(sh.bulk_modulus_pa, fluid.bulk_modulus(10.0e6));
    assert_eq!(sh.tank_pressure_pa, s.machine.tank_pressure_pa);
    // The serialized form carries it explicitly.
    let t = ser(&s);
    assert!(get(&t, &["controller", "nominal", "boom", "bore_m"]).is_some());
    assert!(get(&t, &["controller", "nominal", "bulk_modulus_pa"]).is_some());
    // It follows the overridden plant (the unperturbed scenario is the one
    // after the overrides)...
    let s2 = parse("duration = 1.0\n", &["machine.boom.cylinder.bore_m=0.12"]).unwrap();
    assert_eq!(s2.controller.nominal.joint("boom").unwrap().bore_m, 0.12);
    // ...and a partial nominal table merges onto those plant values.
    let s3 = parse(
        "duration = 1.0\n[controller.nominal.boom]\nvalve_gain_factor = 0.8\n[controller.nominal]\nsupply_pressure_pa = 15e6\n",
        &["machine.boom.cylinder.bore_m=0.12"],
    )
    .unwrap();
    let nb = s3.controller.nominal.joint("boom").unwrap();
    let mut expect = s2.controller.nominal.joint("boom").unwrap();
    expect.valve_gain_factor = 0.8;
    assert_eq!(nb, expect);
    assert!(
        (nb.kv_a() - 0.8 * expect.rated_flow_a_lpm / 60_000.0 / (0.5e6f64).sqrt()).abs() < 1e-15
    );
    assert_eq!(
        s3.controller.nominal.shared().unwrap().supply_pressure_pa,
        15e6
    );
    assert_eq!(
        s3.controller.nominal.shared().unwrap().bulk_modulus_pa,
        sh.bulk_modulus_pa
    );
    // freeze_nominal is idempotent and does not follow a later plant change.
    let mut s4 = s3.clone();
    s4.machine
        .joints
        .get_mut("boom")
        .unwrap()
        .valve
        .rated_flow_lpm = 10.0;
    s4.freeze_nominal();
    assert_eq!(ser(&s4)["controller"], ser(&s3)["controller"]);
    // Out-of-range nominal values name the key.
    expect_err(
        parse(
            "duration = 1.0\n",
            &["controller.nominal.arm.mass_factor=0.0"],
        ),
        &[FILE, "controller.nominal.arm.mass_factor", "[0.1, 10]"],
    );
}

#[test]
fn sweep_draw_perturbs_the_plant_not_the_nominal() {
    let text = "duration = 1.0\nseed = 5\n[machine.tolerances]\nvalve_flow_rel = 0.25\n";
    let base = parse(text, &[]).unwrap();
    // (The draws' seeds exceed TOML's i64, so compare the nominal alone.)
    let nominal = scenario::to_table(&base.controller.nominal, FILE).unwrap();
    let mut largest_cut = 0.0f64;
    for i in 0..40 {
        // Each sweep run is the as-built machine of its own seed.
        let (s, seed, _) = imstwin::sweep::draw(&base, i);
        assert_eq!(s.seed, seed);
        let (_, built) = s.machine.built(s.seed);
        for j in ["boom", "arm", "bucket"] {
            let base_plant = base.machine.actuator(j).unwrap();
            let scale = built[j].valve.rated_flow_lpm / base_plant.valve.rated_flow_lpm;
            assert!((scale - 1.0).abs() <= 0.25, "{j}: {scale}");
            largest_cut = largest_cut.max(1.0 - scale);
        }
        assert_eq!(
            scenario::to_table(&s.controller.nominal, FILE).unwrap(),
            nominal,
            "draw {i}"
        );
    }
    // A valve gain of -20 % or more was among the draws (uniform on
    // [0.75, 1.25] per valve: 120 draws miss [0.75, 0.8] with probability
    // 0.9^120 < 1e-5; the seed is fixed, so this is deterministic).
    assert!(largest_cut >= 0.2, "largest cut {largest_cut}");
    // The -20 % case spelled out: the plant's valve moves, the nominal not.
    let mut s = base.clone();
    for a in s.machine.joints.values_mut() {
        a.valve.rated_flow_lpm *= 0.8;
    }
    s.freeze_nominal();
    assert_eq!(
        s.machine.actuator("arm").unwrap().valve.rated_flow_lpm,
        0.8 * 75.0
    );
    assert_eq!(
        s.controller.nominal.joint("arm").unwrap().rated_flow_a_lpm,
        75.0
    );
}

/// C1 on 3 s of flat ground. A -20 % valve gain in the plant with the
/// nominal frozen (what a sweep draw does) must run differently from the
/// same plant with a nominal that followed it (what the twin did before
/// `[controller.nominal]`: it copied the plant): if the twin read the
/// plant's valves, both runs would be bit-identical. And a nominal
/// mismatch alone (`valve_gain_factor = 0.8`, plant unchanged) moves C1's
/// metrics.
#[test]
fn c1_sees_the_nominal_not_the_plant() {
    use imstwin::app::{load_model, load_scenario, run_loaded, RunOptions};
    let path = common::scenario("flat-ground.toml");
    let opts = RunOptions {
        mcap: None,
        progress: false,
        stop: None,
        command_line: String::new(),
        trace: false,
        snapshots: false,
        log: Default::default(),
        realtime: false,
    };
    let run = |l: &scenario::LoadedScenario| {
        let model = load_model(&l.mjcf_path).unwrap();
        let out = run_loaded(&model, l, &opts).unwrap();
        assert!(out.stopped.is_none(), "{:?}", out.stopped);
        out.metrics
    };
    let mae = |m: &imstwin::sim::Metrics| -> Vec<f64> {
        ["boom", "arm", "bucket"]
            .iter()
            .map(|j| m.joints[*j].mae_mm)
            .collect()
    };
    let base = load_scenario(
        &path,
        &["duration=3.0".into(), "snapshots.times=[]".into()],
        Some("c1"),
    )
    .unwrap();
    // (a) Plant -20 %, nominal frozen at the unperturbed values.
    let mut frozen = base.clone();
    for a in frozen.scenario.machine.joints.values_mut() {
        a.valve.rated_flow_lpm *= 0.8;
    }
    // (b) The same plant through --set: the nominal follows it.
    let mut sets = vec!["duration=3.0".to_string(), "snapshots.times=[]".to_string()];
    for j in ["boom", "arm", "bucket"] {
        let q = base
            .scenario
            .machine
            .actuator(j)
            .unwrap()
            .valve
            .rated_flow_lpm;
        sets.push(format!("machine.{j}.valve.rated_flow_lpm={:?}", q * 0.8));
    }
    let following = load_scenario(&path, &sets, Some("c1")).unwrap();
    assert_eq!(
        following.scenario.machine.actuator("arm").unwrap(),
        frozen.scenario.machine.actuator("arm").unwrap()
    );
    let (ma, mb) = (mae(&run(&frozen)), mae(&run(&following)));
    assert!(
        ma != mb,
        "frozen {ma:?} vs following {mb:?}: the twin reads the plant"
    );
    // (c) The mismatch factor alone.
    let m0 = mae(&run(&base));
    let mismatch = load_scenario(
        &path,
        &[
            "duration=3.0".into(),
            "snapshots.times=[]".into(),
            "controller.nominal.boom.valve_gain_factor=0.8".into(),
        ],
        Some("c1"),
    )
    .unwrap();
    let mc = mae(&run(&mismatch));
    assert!(m0[0] != mc[0], "boom {} vs {}", m0[0], mc[0]);
    println!("C1 mae_mm base {m0:?}, nominal boom valve x0.8 {mc:?}, plant x0.8 frozen {ma:?}, following {mb:?}");
}

// ---------------------------------------------------------------------
// Property: random valid scenarios (every table, partial and whole) parse,
// the given keys land where they were put and the others keep their
// joint's defaults, and serialising the parsed scenario and parsing it
// again gives the same scenario.

/// The keys whose values are words, with the words allowed.
fn words(key: &str) -> Option<&'static [&'static str]> {
    Some(match key {
        "edge_linearisation" => &["chord", "tangent"],
        "force_output" => &["end", "mean"],
        "noise_shape" => &["gaussian3_sigma", "uniform"],
        "ppc_error_source" => &["measured", "observer"],
        "flow_velocity" => &["desired", "estimate"],
        "l0_m" | "velocity_ff_s_per_m" => &["auto"],
        _ => return None,
    })
}

/// Keys left as they are (relations between keys, or their meaning).
fn fixed(path: &[String]) -> bool {
    let last = path.last().unwrap().as_str();
    matches!(
        last,
        "kind" | "mjcf" | "duration" | "times" | "description" | "seed" | "camera"
    ) || path[0] == "sweep"
        // Steps and rates are whole multiples of the physics step: a 5 %
        // change of one alone breaks that relation.
        || (path[0] == "sim" && last != "hydraulic_substep" && last != "coupling")
        || path[0] == "trajectory"
        // The terrain's extent is a whole number of its cells: a 5 %
        // change of the cell or of one end alone breaks that relation.
        || (path.len() >= 2 && path[0] == "soil" && path[1] == "terrain")
}

/// A change of a value that stays valid: numbers shrink by up to 5 %
/// (every range of the scenario is closed towards the default under
/// that, and relations such as rod < bore or physics_dt <= control_dt
/// keep), integers and arrays stay, words take an allowed word.
fn mutate(path: &[String], v: &Value, r: f64, pick: usize) -> Value {
    let last = path.last().unwrap();
    match v {
        Value::Float(f) => Value::Float(f * (1.0 - 0.05 * r)),
        Value::String(s) => match words(last) {
            Some(w) if s != "auto" || last == "l0_m" || last == "velocity_ff_s_per_m" => {
                Value::String(w[pick % w.len()].to_string())
            }
            _ => v.clone(),
        },
        Value::Boolean(b) if last == "load_compensated_ff" => Value::Boolean(*b ^ (pick % 2 == 1)),
        other => other.clone(),
    }
}

fn insert(t: &mut Table, path: &[String], v: Value) {
    let (first, rest) = path.split_first().unwrap();
    if rest.is_empty() {
        t.insert(first.clone(), v);
        return;
    }
    let e = t
        .entry(first.clone())
        .or_insert_with(|| Value::Table(Table::new()));
    insert(e.as_table_mut().unwrap(), rest, v);
}

#[derive(Debug, Clone)]
struct Choice {
    /// 0: leave out, 1: the default value, 2: a changed value.
    what: u8,
    r: f64,
    pick: usize,
}

fn choice() -> impl Strategy<Value = Choice> {
    (0u8..3, 0.0f64..1.0, 0usize..8).prop_map(|(what, r, pick)| Choice { what, r, pick })
}

fn trajectory(kind: usize) -> Table {
    let text = match kind {
        0 => "kind = \"hold\"\n",
        1 => "kind = \"joint\"\nwaypoints = [{ t = 0.0, boom_deg = 0.0, arm_deg = 0.0, bucket_deg = 0.0 }, { t = 1.0, boom_deg = 5.0, arm_deg = -3.0, bucket_deg = 10.0 }]\n",
        _ => "kind = \"tip\"\nwaypoints = [{ t = 0.0, x_m = 3.9, z_m = 0.05, pitch_deg = 65.47 }, { t = 0.8, x_m = 4.0, z_m = 0.1, pitch_deg = 70.0 }]\n",
    };
    toml::from_str(text).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_valid_scenarios_merge_and_round_trip(
        choices in proptest::collection::vec(choice(), 700),
        whole in proptest::collection::vec(any::<bool>(), 16),
        traj in 0usize..3,
        constant_supply in any::<bool>(),
        pose in any::<bool>(),
        factors in proptest::collection::vec(0.5f64..2.0, 12),
    ) {
        let default = parse("duration = 1.0\n", &[]).unwrap();
        let dtree = ser(&default);
        let mut user = Table::new();
        user.insert("duration".into(), Value::Float(1.0));
        let tables: Vec<String> = dtree.keys().cloned().collect();
        for (i, (path, v)) in all_leaves(&dtree).into_iter().enumerate() {
            if fixed(&path) {
                continue;
            }
            let c = &choices[i % choices.len()];
            // A table given whole gives every key of it.
            let ti = tables.iter().position(|t| *t == path[0]).unwrap_or(0);
            let what = if whole[ti % whole.len()] { c.what.max(1) } else { c.what };
            match what {
                0 => {}
                1 => insert(&mut user, &path, v.clone()),
                _ => insert(&mut user, &path, mutate(&path, &v, c.r, c.pick)),
            }
        }
        if constant_supply {
            let s: Table = toml::from_str("kind = \"constant_pressure\"\npressure_pa = 16e6\n").unwrap();
            user.insert("supply".into(), Value::Table(s));
        }
        user.insert("trajectory".into(), Value::Table(trajectory(traj)));
        if pose {
            insert(&mut user, &["initial".into(), "pose_deg".into()], Value::try_from([1.0, -2.0, 3.0]).unwrap());
        }
        for (k, j) in ["boom", "arm", "bucket"].iter().enumerate() {
            for (m, key) in ["mass_factor", "valve_gain_factor", "bulk_modulus_factor", "friction_factor"].iter().enumerate() {
                if (k + m) % 2 == 0 {
                    insert(&mut user, &["controller".into(), "nominal".into(), j.to_string(), key.to_string()], Value::Float(factors[k * 4 + m]));
                }
            }
        }
        let text = toml::to_string(&user).unwrap();
        let s1 = parse(&text, &[]).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        let t1 = ser(&s1);
        // Every key given is in the result with its value...
        for (path, v) in all_leaves(&user) {
            let p: Vec<&str> = path.iter().map(String::as_str).collect();
            let got = get(&t1, &p);
            prop_assert!(got == Some(&v), "{}: given {v}, got {got:?}", path.join("."));
        }
        // ...and every key not given keeps its default (its joint's own),
        // outside the tables whose kind changed and the nominal (which
        // follows the plant).
        for (path, v) in all_leaves(&dtree) {
            if matches!(path[0].as_str(), "supply" | "trajectory") || path.get(1).is_some_and(|p| p == "nominal") {
                continue;
            }
            let p: Vec<&str> = path.iter().map(String::as_str).collect();
            if get(&user, &p).is_none() {
                prop_assert!(get(&t1, &p) == Some(&v), "{}: default {v}, got {:?}", path.join("."), get(&t1, &p));
            }
        }
        // The nominal is the plant's where not given.
        for j in ["boom", "arm", "bucket"] {
            let plant = scenario::to_table(
                &scenario::NominalJoint::from_plant(&s1.machine.actuator(j).unwrap()),
                FILE,
            )
            .unwrap();
            for (k, v) in &plant {
                let p = ["controller", "nominal", j, k.as_str()];
                if get(&user, &p).is_none() {
                    prop_assert!(get(&t1, &p) == Some(v), "{}: plant {v}, got {:?}", p.join("."), get(&t1, &p));
                }
            }
        }
        // Round trip.
        let text2 = toml::to_string(&t1).unwrap();
        let s2 = parse(&text2, &[]).map_err(|e| TestCaseError::fail(format!("reparse: {e}\n{text2}")))?;
        prop_assert!(ser(&s2) == t1, "round trip differs");
    }
}
