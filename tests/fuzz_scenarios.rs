//! Property tests of the scenario parser and validator: random and mutated
//! scenario files and overrides never panic, and every rejection is a clean
//! error that names the file.

use imstwin::scenario::{self, ScenarioError};
use proptest::prelude::*;

fn shipped() -> Vec<String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .collect();
    v.sort();
    v
}

/// Every error names the file (or the override) and says something.
fn clean(e: &ScenarioError) -> bool {
    let text = e.to_string();
    text.contains("fuzz.toml") && text.len() > "fuzz.toml: ".len() + 3
}

fn check(text: &str, overrides: &[String]) -> Result<(), TestCaseError> {
    match scenario::parse(text, "fuzz.toml", overrides) {
        Ok(s) => {
            // What validates must be self-consistent.
            prop_assert!(s.duration > 0.0 && s.sim.physics_dt <= s.sim.control_dt);
        }
        Err(e) => prop_assert!(clean(&e), "unclean error: {e}"),
    }
    Ok(())
}

/// Values a mutation may put in place of another.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("\"x\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        any::<f64>().prop_map(|f| format!("{f:?}")),
        any::<i64>().prop_map(|i| i.to_string()),
        "[a-z_]{1,12}".prop_map(|s| format!("\"{s}\"")),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// Arbitrary bytes as a scenario.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        check(&text, &[])?;
    }

    /// A shipped scenario with one value replaced.
    #[test]
    fn mutated_values_never_panic(pick in 0usize..4, line_pick in any::<usize>(), v in value()) {
        let files = shipped();
        let text = &files[pick % files.len()];
        let lines: Vec<&str> = text.lines().collect();
        let k = line_pick % lines.len();
        let mutated: String = lines
            .iter()
            .enumerate()
            .map(|(i, l)| {
                if i == k {
                    match l.split_once('=') {
                        Some((key, _)) => format!("{key}= {v}"),
                        None => l.to_string(),
                    }
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        check(&mutated, &[])?;
    }

    /// A shipped scenario with bytes cut out or lines dropped.
    #[test]
    fn truncated_and_shuffled_never_panic(pick in 0usize..4, cut in any::<usize>(), len in 0usize..40, drop in any::<usize>()) {
        let files = shipped();
        let text = &files[pick % files.len()];
        let bytes = text.as_bytes();
        let a = cut % bytes.len();
        let b = (a + len).min(bytes.len());
        let cut_text = String::from_utf8_lossy(&[&bytes[..a], &bytes[b..]].concat()).into_owned();
        check(&cut_text, &[])?;
        let lines: Vec<&str> = text.lines().collect();
        let d = drop % lines.len();
        let dropped = lines.iter().enumerate().filter(|(i, _)| *i != d).map(|(_, l)| *l).collect::<Vec<_>>().join("\n");
        check(&dropped, &[])?;
    }

    /// Random --set overrides on a valid scenario.
    #[test]
    fn random_overrides_never_panic(pick in 0usize..4, key in "[a-z_]{1,10}(\\.[a-z_]{1,10}){0,3}", v in value(), raw in "\\PC{0,30}") {
        let files = shipped();
        let text = &files[pick % files.len()];
        check(text, &[format!("{key}={v}")])?;
        check(text, &[raw])?;
    }

    /// Overrides of known keys with random numbers: validation decides,
    /// and never lets a non-finite or inconsistent step through.
    #[test]
    fn known_keys_with_random_numbers(pick in 0usize..4, which in 0usize..18, x in any::<f64>()) {
        let keys = [
            "duration", "sim.physics_dt", "sim.control_dt", "sim.hydraulic_substep", "sim.log_hz",
            "machine.boom.cylinder.bore_m", "machine.arm.valve.rated_flow_lpm", "machine.fluid.air_fraction",
            "supply.relief_cracking_pa", "sensors.position_noise_m", "controller.c1.boom.funnel_kappa",
            "payload.mass_kg", "controller.nominal.boom.bore_m", "controller.nominal.arm.valve_gain_factor",
            "controller.nominal.bulk_modulus_pa", "controller.nominal.supply_pressure_pa",
            "controller.nominal.swing.mass_factor", "machine.swing.valve.spool_damping",
        ];
        let files = shipped();
        let text = &files[pick % files.len()];
        check(text, &[format!("{}={x:?}", keys[which])])?;
    }

    /// Whatever parses serialises and parses back to the same scenario.
    #[test]
    fn what_parses_round_trips(pick in 0usize..4, which in 0usize..6, x in 0.5f64..1.5) {
        let keys = [
            "machine.arm.cylinder.bore_m", "machine.bucket.valve.rated_flow_lpm",
            "controller.nominal.bucket.friction_factor", "controller.pid.arm.kp_per_m",
            "machine.fluid.oil_bulk_modulus_pa", "controller.c1.boom.kappa",
        ];
        let files = shipped();
        let text = &files[pick % files.len()];
        if let Ok(s) = scenario::parse(text, "fuzz.toml", &[format!("{}={x:?}", keys[which])]) {
            let t = scenario::to_table(&s, "fuzz.toml").unwrap();
            let again = scenario::parse(&toml::to_string(&t).unwrap(), "fuzz.toml", &[]).unwrap();
            prop_assert!(scenario::to_table(&again, "fuzz.toml").unwrap() == t);
        }
    }
}

#[test]
fn every_shipped_scenario_parses() {
    for text in shipped() {
        scenario::parse(&text, "fuzz.toml", &[]).unwrap();
    }
}

/// Scenarios that between them hold every kind of key: the shipped ones
/// and two that set what none of them does (a joint trajectory, an
/// initial pose, a fixed pump set point, snapshots, sweep ranges, the
/// constant-pressure supply).
fn bases() -> Vec<String> {
    static BASES: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    BASES.get_or_init(bases_uncached).clone()
}

fn bases_uncached() -> Vec<String> {
    let mut v = shipped();
    v.push(
        r#"duration = 2.0
[supply]
kind = "pump"
setpoint_pa = 20e6
[initial]
pose_deg = [0.0, 0.0, 0.0]
[trajectory]
kind = "joint"
waypoints = [{ t = 0.0, boom_deg = 0.0, arm_deg = 0.0, bucket_deg = 0.0 }, { t = 1.0, boom_deg = 5.0, arm_deg = -3.0, bucket_deg = 10.0 }]
[snapshots]
times = [0.5]
[sweep]
payload_kg = [0.0, 100.0]
"#
        .to_string(),
    );
    v.push("duration = 1.0\n[supply]\nkind = \"constant_pressure\"\npressure_pa = 16e6\n".into());
    v
}

/// (base index, key path) of every number of every base, resolved.
fn numeric_keys() -> Vec<(usize, Vec<String>)> {
    static KEYS: std::sync::OnceLock<Vec<(usize, Vec<String>)>> = std::sync::OnceLock::new();
    KEYS.get_or_init(numeric_keys_of_bases).clone()
}

fn numeric_keys_of_bases() -> Vec<(usize, Vec<String>)> {
    let mut out = Vec::new();
    for (i, b) in bases().iter().enumerate() {
        let sc = scenario::parse(b, "fuzz.toml", &[]).unwrap();
        for f in imstwin::numbers::numbers(&sc) {
            out.push((i, f.path));
        }
    }
    out
}

/// Every table path of the defaults and the bases (the root excluded).
fn table_keys() -> Vec<String> {
    static KEYS: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    KEYS.get_or_init(table_keys_of_bases).clone()
}

fn table_keys_of_bases() -> Vec<String> {
    let mut out = Vec::new();
    for b in bases() {
        out.extend(table_keys_of(&b));
    }
    out.sort();
    out.dedup();
    out
}

/// The tables of one scenario text, resolved (every default table too).
fn table_keys_of(b: &str) -> Vec<String> {
    fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            if let toml::Value::Table(sub) = v {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push(p.clone());
                walk(sub, &p, out);
            }
        }
    }
    let mut out = Vec::new();
    let sc = scenario::parse(b, "fuzz.toml", &[]).unwrap();
    walk(&scenario::to_table(&sc, "fuzz.toml").unwrap(), "", &mut out);
    out
}

#[test]
fn every_numeric_key_has_a_physical_range() {
    let mut missing: Vec<String> = numeric_keys()
        .into_iter()
        .filter(|(_, p)| scenario::physical::range_of(p).is_none())
        .map(|(_, p)| imstwin::numbers::dotted(&p))
        .collect();
    missing.sort();
    missing.dedup();
    assert!(
        missing.is_empty(),
        "numeric keys without a row in scenario::physical::RANGES: {missing:?}"
    );
}

/// `key = v` as an override: an array element sets its whole array.
fn override_for(base: &str, path: &[String], v: &str) -> String {
    let sc = scenario::parse(base, "fuzz.toml", &[]).unwrap();
    let t = scenario::to_table(&sc, "fuzz.toml").unwrap();
    match path.iter().position(|p| p.starts_with('[')) {
        None => format!("{}={v}", path.join(".")),
        Some(i) => {
            let key = path[..i].join(".");
            let mut arr = path[1..i]
                .iter()
                .fold(t[&path[0]].clone(), |node, k| node[k.as_str()].clone());
            // Walk into the element and set the leaf to a placeholder.
            let mut node = &mut arr;
            for seg in &path[i..path.len() - 1] {
                node = match seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
                    Some(n) => &mut node.as_array_mut().unwrap()[n.parse::<usize>().unwrap()],
                    None => node.as_table_mut().unwrap().get_mut(seg).unwrap(),
                };
            }
            let last = &path[path.len() - 1];
            let placeholder = toml::Value::String("@@V@@".into());
            match last.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
                Some(n) => node.as_array_mut().unwrap()[n.parse::<usize>().unwrap()] = placeholder,
                None => {
                    node.as_table_mut()
                        .unwrap()
                        .insert(last.clone(), placeholder);
                }
            }
            let inline = arr.to_string().replace("\"@@V@@\"", v);
            format!("{key}={inline}")
        }
    }
}

/// Values of every magnitude, as TOML.
fn magnitude() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("1e300".to_string()),
        Just("-1e300".to_string()),
        Just("1e-300".to_string()),
        Just("-1e-300".to_string()),
        Just("1.7976931348623157e308".to_string()),
        Just("5e-324".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("0.0".to_string()),
        Just("-0.0".to_string()),
        (-300i32..300, any::<bool>())
            .prop_map(|(e, neg)| format!("{}1e{e}", if neg { "-" } else { "" })),
        (1u32..1000, -12i32..12).prop_map(|(m, e)| format!("{m}e{e}")),
    ]
}

proptest! {
    // Fewer cases than above: each parses twice; the fuzz driver
    // (tests/fuzz_driver.rs) takes these generators to 10,000 cases.
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]

    /// Any numeric key at any magnitude: a value outside its physical
    /// range is refused, naming that key; whatever is accepted is inside
    /// every range.
    #[test]
    fn huge_and_tiny_magnitudes_for_every_numeric_key(pick in any::<usize>(), v in magnitude()) {
        let keys = numeric_keys();
        let (b, path) = &keys[pick % keys.len()];
        let bases = bases();
        let set = override_for(&bases[*b], path, &v);
        let key = imstwin::numbers::dotted(path);
        let value: f64 = v.parse().unwrap_or(f64::NAN);
        let row = scenario::physical::range_of(path).unwrap();
        let inside = (value == f64::INFINITY && row.hi == f64::INFINITY)
            || (value.is_finite() && value >= row.lo && value <= row.hi);
        match scenario::parse(&bases[*b], "fuzz.toml", std::slice::from_ref(&set)) {
            Ok(sc) => {
                prop_assert!(inside, "{set}: {v} outside [{}, {}] accepted", row.lo, row.hi);
                let mut c = scenario::Check::new("fuzz.toml");
                scenario::physical::check(&sc, &mut c);
                prop_assert!(c.is_ok(), "{set}: {:?}", c.finish());
            }
            Err(e) => {
                prop_assert!(clean(&e), "unclean error: {e}");
                if !inside {
                    // The array's key for an element.
                    let named = key.split('[').next().unwrap();
                    prop_assert!(e.to_string().contains(named), "{set}: the error names another key: {e}");
                }
            }
        }
    }

    /// A table given as an array, a number or a string (override or file)
    /// is refused naming the table; it is never read by position.
    #[test]
    fn tables_written_as_other_values_are_refused(pick in any::<usize>(), n in 1usize..4, kind in 0usize..3) {
        // The tables of the base the value goes into: a table of another
        // machine's joint (the knuckle boom's) is refused there first for
        // the keys it lacks, a joint without built-in defaults.
        let keys = table_keys_of(&bases()[0]);
        let key = &keys[pick % keys.len()];
        let value = match kind {
            0 => format!("[{}]", vec!["0.095"; n].join(", ")),
            1 => "0.095".to_string(),
            _ => "\"x\"".to_string(),
        };
        let base = &bases()[0];
        let e = scenario::parse(base, "fuzz.toml", &[format!("{key}={value}")]);
        prop_assert!(e.is_err(), "{key}={value} accepted");
        let msg = e.unwrap_err().to_string();
        prop_assert!(msg.contains(key.as_str()), "{key}={value}: {msg}");
        // The same in the file: `key = value` under its parent table.
        let (parent, leaf) = key.rsplit_once('.').unwrap_or(("", key));
        let text = if parent.is_empty() {
            format!("{leaf} = {value}\n{base}")
        } else {
            format!("{base}\n[{parent}]\n{leaf} = {value}\n")
        };
        if let Err(e) = scenario::parse(&text, "fuzz.toml", &[]) {
            prop_assert!(clean(&e), "{e}");
        } else {
            prop_assert!(false, "file {key} = {value} accepted");
        }
    }

    /// Special files as the scenario: never a panic or a hang, always an
    /// error naming the file (or a parse of what a FIFO's writer sent).
    #[test]
    fn special_files_as_the_scenario(kind in 0usize..8, bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let dir = std::env::temp_dir().join(format!("imstwin-fuzz-special-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("s.toml");
        let mut writer = None;
        match kind {
            0 => std::fs::create_dir_all(&p).unwrap(),
            1 => std::os::unix::fs::symlink("/dev/zero", &p).unwrap(),
            2 => std::os::unix::fs::symlink("/dev/null", &p).unwrap(),
            3 => std::os::unix::fs::symlink(dir.join("nothing"), &p).unwrap(),
            4 => std::fs::write(&p, &bytes).unwrap(),
            5 => std::fs::write(&p, vec![b'#'; (16 << 20) + 1]).unwrap(),
            6 => {
                let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
                extern "C" { fn mkfifo(path: *const std::ffi::c_char, mode: u32) -> i32; }
                // SAFETY: a valid C string.
                prop_assert_eq!(unsafe { mkfifo(c.as_ptr(), 0o644) }, 0);
                let (p2, b2) = (p.clone(), bytes.clone());
                writer = Some(std::thread::spawn(move || {
                    use std::io::Write;
                    let mut f = std::fs::OpenOptions::new().write(true).open(&p2).unwrap();
                    let _ = f.write_all(&b2);
                }));
            }
            _ => std::os::unix::fs::symlink(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/flat-ground.toml"), &p).unwrap(),
        }
        let r = scenario::load(&p, &[]);
        if let Some(w) = writer { w.join().unwrap(); }
        match (kind, r) {
            (7, r) => prop_assert!(r.is_ok(), "{r:?}"),
            (_, Ok(_)) => prop_assert!(kind == 4 || kind == 6, "kind {kind} accepted"),
            (_, Err(e)) => prop_assert!(e.to_string().contains("s.toml"), "{e}"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Identities of shards: a mismatch is found exactly when a field
    /// differs, and the first differing field (in a fixed order) is named.
    #[test]
    fn mixed_shard_identities_name_the_field(changes in proptest::collection::vec(0usize..7, 0..4)) {
        use imstwin::identity::Identity;
        let a = Identity {
            scenario: "flat".into(),
            scenario_sha256: "aa".into(),
            model_sha256: "mm".into(),
            controller: "c1".into(),
            seed: 1,
            duration_s: 12.0,
            overrides: vec![],
            imstwin_version: "0.1.0".into(),
            run: None,
        };
        let mut b = a.clone();
        for c in &changes {
            match c {
                0 => b.imstwin_version = "9.9.9".into(),
                1 => b.scenario = "other".into(),
                2 => b.controller = "pid".into(),
                3 => b.seed = 2,
                4 => b.duration_s = 6.0,
                5 => { b.overrides = vec!["seed=2".into()]; b.scenario_sha256 = "bb".into(); }
                _ => b.model_sha256 = "nn".into(),
            }
        }
        let order = ["imstwin_version", "scenario ", "controller", "seed", "duration_s", "overrides", "model_sha256"];
        let first = (0..7).find(|i| changes.contains(i));
        match (b.mismatch(&a), first) {
            (None, None) => {}
            (Some(m), Some(i)) => prop_assert!(m.starts_with(order[i].trim()), "{changes:?}: {m}"),
            (m, f) => prop_assert!(false, "{changes:?}: {m:?} / {f:?}"),
        }
        // A run index never makes a mismatch.
        let mut c = a.clone();
        c.run = Some(3);
        prop_assert!(c.mismatch(&a).is_none());
    }
}
