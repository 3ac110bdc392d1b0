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
