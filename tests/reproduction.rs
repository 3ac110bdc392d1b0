//! The reproduction guard: the paper's Table 1 cells on
//! scenarios/paper/flat-ground.toml stay inside the bands of their
//! documented intervals.
//!
//! The bands come from one place, tests/data/paper-table1.json (written by
//! `python3 scripts/reproduce.py table1 --write`: per cell the mean, the
//! sample sd and the 95 % t half-width over seeds 1..10, and the scenario
//! overrides they were made with). docs/reproduction.md quotes the same
//! intervals; this test checks that too, so neither drifts from the other.
//! To re-band (a new default plant, a changed controller): rerun the script
//! with `--write`, paste its table into docs/reproduction.md.
//!
//! The test runs seeds 1..3, a subset of the documented seeds: the mean of 3
//! of n values differs from the mean of all n by a standard deviation of
//! `sd sqrt(1/3 - 1/n)` (sampling without replacement). The band is four of
//! those: a cell leaves it when the distribution of the runs moves, not by
//! the seeds' own spread. The runs are deterministic, so the test is too.

mod common;
use common::*;
use serde_json::Value;

const SEEDS: [u64; 3] = [1, 2, 3];
const WIDTH_SD: f64 = 4.0;

#[test]
fn table_1_cells_stay_in_their_documented_bands() {
    let data: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("tests/data/paper-table1.json")).unwrap(),
    )
    .unwrap();
    let scenario_rel = data["scenario"].as_str().unwrap();
    let name = scenario_rel.trim_start_matches("scenarios/");
    let sets: Vec<String> = data["set"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let documented: Vec<u64> = data["seeds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert!(SEEDS.iter().all(|s| documented.contains(s)));
    let cells = data["cells"].as_array().unwrap();
    let controllers: Vec<&str> = {
        let mut c: Vec<&str> = cells
            .iter()
            .map(|c| c["controller"].as_str().unwrap())
            .collect();
        c.dedup();
        c
    };
    // Seeds 1..3 of every controller the cells name.
    let mut runs = std::collections::BTreeMap::new();
    for c in &controllers {
        let ms: Vec<_> = SEEDS
            .iter()
            .map(|s| {
                let mut set: Vec<String> = sets.clone();
                set.push(format!("seed={s}"));
                let set: Vec<&str> = set.iter().map(|s| s.as_str()).collect();
                run_metrics(name, &set, Some(c))
            })
            .collect();
        runs.insert(c.to_string(), ms);
    }
    let doc = std::fs::read_to_string(root().join("docs/reproduction.md")).unwrap();
    let mut out = Vec::new();
    for cell in cells {
        let (j, c, metric) = (
            cell["joint"].as_str().unwrap(),
            cell["controller"].as_str().unwrap(),
            cell["metric"].as_str().unwrap(),
        );
        let (mean, sd, hw) = (
            cell["mean"].as_f64().unwrap(),
            cell["sd"].as_f64().unwrap(),
            cell["half_width"].as_f64().unwrap(),
        );
        let n = cell["n"].as_f64().unwrap();
        let d = cell["digits"].as_u64().unwrap() as usize;
        let xs: Vec<f64> = runs[c]
            .iter()
            .map(|m| {
                let v = serde_json::to_value(&m.joints[j]).unwrap();
                v[metric].as_f64().unwrap()
            })
            .collect();
        let got = xs.iter().sum::<f64>() / xs.len() as f64;
        let band = WIDTH_SD * sd * (1.0 / SEEDS.len() as f64 - 1.0 / n).max(0.0).sqrt();
        println!(
            "{j} {c} {metric}: seeds 1-3 {got:.5}, documented {mean:.5} ± {hw:.5} ({n} seeds), band ± {band:.5}"
        );
        if (got - mean).abs() > band {
            out.push(format!(
                "{j} {c} {metric}: {got:.5} outside {mean:.5} ± {band:.5}"
            ));
        }
        // The doc quotes the same interval.
        let quoted = format!("{mean:.d$} ± {hw:.d$}");
        assert!(
            doc.contains(&quoted),
            "docs/reproduction.md does not quote {j} {c} {metric} as \"{quoted}\" (tests/data/paper-table1.json)"
        );
    }
    assert!(
        out.is_empty(),
        "Table 1 cells out of band:\n{}",
        out.join("\n")
    );
}
