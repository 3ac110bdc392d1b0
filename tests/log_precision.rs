//! The recorder writes each number of the project's own channels with the
//! resolution docs/mcap.md documents for it (the signals' resolution, not
//! 17 digits), and no coarser:
//!
//! - the code's decimal places per field (`DECIMALS` of each message type)
//!   are the resolution column of docs/mcap.md, field for field;
//! - values of a real run (the twin's samples over 1 s of flat ground)
//!   round-trip through the JSON within half the documented resolution
//!   (plus a few ulps of the value: the JSON parser's last bit), so a
//!   rounding coarser than documented fails here;
//! - a fresh MCAP's numbers carry no more decimals than documented (the
//!   recorder really writes them rounded).

mod common;

use std::collections::BTreeMap;

use imstwin::app::{load_model, load_scenario};
use imstwin::log::messages::{ControlMsg, EnergyMsg, HydraulicsMsg, SupplyMsg};
use imstwin::log::precision::round_decimals;
use imstwin::sim::Twin;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// docs/mcap.md: section heading -> field -> resolution (`None` = full).
fn documented_resolutions() -> BTreeMap<String, BTreeMap<String, Option<f64>>> {
    let text = std::fs::read_to_string(common::root().join("docs/mcap.md")).unwrap();
    let mut out: BTreeMap<String, BTreeMap<String, Option<f64>>> = BTreeMap::new();
    let mut section = String::new();
    let mut has_resolution = false;
    for line in text.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            section = h.to_string();
            has_resolution = false;
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 6 {
            continue;
        }
        if cells[1] == "field" {
            has_resolution = cells[3] == "resolution";
            continue;
        }
        if !has_resolution || !cells[1].starts_with('`') {
            continue;
        }
        let field = cells[1].trim_matches('`').to_string();
        let res = match cells[3] {
            "full" => None,
            r => Some(
                r.parse::<f64>()
                    .unwrap_or_else(|e| panic!("docs/mcap.md {section}: {field}: {r:?}: {e}")),
            ),
        };
        out.entry(section.clone()).or_default().insert(field, res);
    }
    out
}

/// The documented resolution table of the section whose heading names `topic`.
fn section<'a>(
    docs: &'a BTreeMap<String, BTreeMap<String, Option<f64>>>,
    topic: &str,
) -> &'a BTreeMap<String, Option<f64>> {
    docs.iter()
        .find(|(h, _)| h.contains(&format!("`{topic}`")))
        .map(|(_, t)| t)
        .unwrap_or_else(|| {
            panic!("docs/mcap.md has no section for {topic} with a resolution column")
        })
}

/// The code's decimals agree with the documented resolution, field by field.
fn check_table(
    topic: &str,
    decimals: &[(&str, Option<u32>)],
    docs: &BTreeMap<String, Option<f64>>,
    problems: &mut Vec<String>,
) {
    for (field, d) in decimals {
        match (docs.get(*field), d) {
            (None, _) => problems.push(format!("{topic}.{field}: no resolution in docs/mcap.md")),
            (Some(None), None) => {}
            (Some(Some(r)), Some(d)) => {
                let step = 10f64.powi(-(*d as i32));
                if ((r - step) / step).abs() > 1e-9 {
                    problems.push(format!(
                        "{topic}.{field}: written with {d} decimals ({step}), documented {r}"
                    ));
                }
            }
            (Some(r), d) => problems.push(format!(
                "{topic}.{field}: written with {d:?} decimals, documented {r:?}"
            )),
        }
    }
}

/// One message through JSON: every field back within half its documented
/// resolution; returns how many fields changed at all (rounding happened).
fn round_trip<T: Serialize + DeserializeOwned>(
    topic: &str,
    msg: &T,
    values: &[(&'static str, f64)],
    back_values: impl Fn(&T) -> Vec<(&'static str, f64)>,
    docs: &BTreeMap<String, Option<f64>>,
    problems: &mut Vec<String>,
) -> usize {
    let text = serde_json::to_string(msg).unwrap();
    let back: T = serde_json::from_str(&text).unwrap();
    let mut changed = 0;
    for ((field, full), (_, got)) in values.iter().zip(back_values(&back)) {
        if !full.is_finite() {
            continue;
        }
        let ulps = 4.0 * f64::EPSILON * full.abs();
        let bound = match docs.get(*field).copied().flatten() {
            Some(r) => 0.5 * r + ulps,
            None => ulps,
        };
        if (got - full).abs() > bound {
            problems.push(format!(
                "{topic}.{field}: {full} was written as {got} (off by {:e}, allowed {bound:e})",
                (got - full).abs()
            ));
        }
        if got != *full {
            changed += 1;
        }
    }
    changed
}

#[test]
fn logged_values_round_trip_within_the_documented_resolution() {
    let docs = documented_resolutions();
    let mut problems = Vec::new();
    let control = section(&docs, "/control/<joint>");
    let hydraulics = section(&docs, "/hydraulics/<joint>_cyl");
    let supply = section(&docs, "/hydraulics/supply");
    let energy = section(&docs, "/energy");
    check_table("/control", ControlMsg::DECIMALS, control, &mut problems);
    check_table(
        "/hydraulics",
        HydraulicsMsg::DECIMALS,
        hydraulics,
        &mut problems,
    );
    check_table(
        "/hydraulics/supply",
        SupplyMsg::DECIMALS,
        supply,
        &mut problems,
    );
    check_table("/energy", EnergyMsg::DECIMALS, energy, &mut problems);

    // A real run's values: 1 s of flat ground, every 10th step.
    let loaded = load_scenario(&common::scenario("flat-ground.toml"), &[], None).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "flat-ground.toml").unwrap();
    let (mut messages, mut changed) = (0, 0);
    for k in 0..1000 {
        twin.step().unwrap();
        if k % 10 != 0 {
            continue;
        }
        let s = twin.sample();
        for j in &s.joints {
            let m = ControlMsg::from_sample(s.t_s, j);
            changed += round_trip(
                "/control",
                &m,
                &m.values(),
                ControlMsg::values,
                control,
                &mut problems,
            );
            let m = HydraulicsMsg::from_sample(s.t_s, j);
            changed += round_trip(
                "/hydraulics",
                &m,
                &m.values(),
                HydraulicsMsg::values,
                hydraulics,
                &mut problems,
            );
            messages += 2;
        }
        let m = SupplyMsg::from_sample(s);
        changed += round_trip(
            "/hydraulics/supply",
            &m,
            &m.values(),
            SupplyMsg::values,
            supply,
            &mut problems,
        );
        if let Some(e) = &s.energy {
            let m = EnergyMsg::from_sample(s.t_s, e);
            changed += round_trip(
                "/energy",
                &m,
                &m.values(),
                EnergyMsg::values,
                energy,
                &mut problems,
            );
        }
        messages += 1;
    }
    problems.truncate(20);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(messages > 500, "{messages} messages compared");
    // The values are rounded, not written in full (most fields of most
    // messages carry float noise beyond their resolution).
    assert!(
        changed > 5 * messages,
        "only {changed} fields of {messages} messages were rounded"
    );
}

#[test]
fn a_fresh_mcap_carries_no_digits_beyond_the_documented_resolution() {
    let docs = documented_resolutions();
    let mcap = common::run_to_mcap("precision", "flat-ground.toml", "1", "[]");
    let bytes = std::fs::read(&mcap).unwrap();
    let mut checked = 0;
    let mut problems = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.as_str();
        let pattern = if topic == "/hydraulics/supply" || topic == "/energy" {
            topic.to_string()
        } else if topic.starts_with("/control/") {
            "/control/<joint>".to_string()
        } else if topic.starts_with("/hydraulics/") {
            "/hydraulics/<joint>_cyl".to_string()
        } else {
            continue;
        };
        let table = section(&docs, &pattern);
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        for (field, x) in v.as_object().unwrap() {
            let Some(x) = x.as_f64() else { continue };
            let Some(Some(r)) = table.get(field) else {
                continue;
            };
            let d = (-r.log10()).round() as u32;
            if round_decimals(x, d) != x {
                problems.push(format!("{topic}.{field} = {x}: more than {d} decimals"));
            }
            checked += 1;
        }
    }
    problems.truncate(20);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(checked > 10_000, "{checked} numbers checked");
}
