//! `compare`'s outputs: the paper's Table 1 and Table 2 layout (plus
//! energy) in Markdown, and PNG plots.

use super::plot::{bar_chart, line_plot, stacked_line_plots, Panel, Series};
use super::trace::Trace;
use super::LogError;
use crate::scenario::JOINTS;
use crate::sim::Metrics;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// The paper's Table 1 (tracking) and Table 2 (return pressure) for each
/// controller, then the energy ledger.
pub fn table_markdown(all: &BTreeMap<String, Metrics>) -> String {
    let mut s = String::new();
    let scenario = all
        .values()
        .next()
        .map(|m| m.scenario.clone())
        .unwrap_or_default();
    let _ = writeln!(s, "# {scenario}: controller comparison\n");
    let _ = writeln!(s, "Tracking from the true joint angles (the twin knows them); measured = what the controller saw.\n");
    let _ = writeln!(s, "## Table 1: tracking\n");
    let _ = writeln!(
        s,
        "| joint | controller | MAE [deg] | STD [deg] | ITAE [deg s] | max [deg] | funnel violations | measured MAE [deg] |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for j in JOINTS {
        for (c, m) in all {
            let jm = &m.joints[j];
            let _ = writeln!(
                s,
                "| {j} | {c} | {:.4} | {:.4} | {:.3} | {:.4} | {} | {:.4} |",
                jm.mae_deg,
                jm.std_deg,
                jm.itae_deg_s,
                jm.max_abs_deg,
                jm.funnel_violations,
                jm.measured_mae_deg
            );
        }
    }
    let _ = writeln!(s, "\n## Table 2: average return pressure\n");
    let _ = writeln!(s, "| actuator | controller | avg return pressure [MPa] | peak pressure [MPa] | return-edge throttle loss [kJ] |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for j in JOINTS {
        let a = format!("{j}_cyl");
        for (c, m) in all {
            let am = &m.actuators[&a];
            let _ = writeln!(
                s,
                "| {a} | {c} | {:.3} | {:.2} | {:.2} |",
                am.avg_return_pressure_mpa,
                am.peak_pressure_mpa,
                am.return_throttle_loss_j / 1e3
            );
        }
    }
    let _ = writeln!(s, "\n## Energy [kJ]\n");
    let _ = writeln!(
        s,
        "| controller | pump | cylinder work | efficiency | mean supply pressure [MPa] | pump saturated [s] | throttle loss | relief loss | leakage | stored change | balance error |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (c, m) in all {
        let e = &m.energy;
        let _ = writeln!(
            s,
            "| {c} | {:.2} | {:.2} | {:.1} % | {:.2} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.2e} |",
            e.pump_j / 1e3,
            e.useful_work_j / 1e3,
            100.0 * e.efficiency,
            e.supply_mean_pressure_mpa,
            e.supply_saturated_s,
            e.throttle_loss_j / 1e3,
            e.relief_loss_j / 1e3,
            e.leakage_loss_j / 1e3,
            e.stored_change_j / 1e3,
            e.balance_error
        );
    }
    s
}

/// Tracking per joint, error against the funnel, chamber and return
/// pressures, and energy per controller, as PNGs in `dir`.
pub fn plots(
    dir: &Path,
    traces: &[(String, Trace)],
    all: &BTreeMap<String, Metrics>,
) -> Result<(), LogError> {
    let size = (1200, 900);
    for (j, joint) in JOINTS.iter().enumerate() {
        // Tracking: the reference once, then each controller.
        let mut series = Vec::new();
        if let Some((_, tr)) = traces.first() {
            series.push(Series {
                name: "reference",
                xs: &tr.t,
                ys: &tr.joints[j].q_ref_deg,
                dashed: true,
            });
        }
        for (c, tr) in traces {
            series.push(Series {
                name: c,
                xs: &tr.t,
                ys: &tr.joints[j].q_deg,
                dashed: false,
            });
        }
        line_plot(
            &dir.join(format!("tracking_{joint}.png")),
            &format!("{joint}: joint angle"),
            "time [s]",
            "angle [deg]",
            &series,
            (1200, 600),
        )?;
        // Error against the funnel, one panel per controller, then every
        // controller's error together (the paper's Figures 7-8). The funnel
        // starts wide (~100 mm) and closes to a bound of about a
        // millimetre: drawn clipped to FUNNEL_CLIP times its steady bound,
        // so the axis is the error's.
        let clipped: Vec<(Vec<f64>, Vec<f64>)> = traces
            .iter()
            .map(|(_, tr)| {
                let jt = &tr.joints[j];
                (
                    clip_funnel(&jt.funnel_upper_mm),
                    clip_funnel(&jt.funnel_lower_mm),
                )
            })
            .collect();
        let names: Vec<String> = traces
            .iter()
            .map(|(c, _)| format!("{c}: piston error (true - reference; funnel clipped at {FUNNEL_CLIP}x its steady bound)"))
            .collect();
        let mut panels: Vec<Panel> = traces
            .iter()
            .zip(&names)
            .zip(&clipped)
            .map(|(((_, tr), title), (upper, lower))| {
                let jt = &tr.joints[j];
                let mut series = vec![Series {
                    name: "error",
                    xs: &tr.t,
                    ys: &jt.error_mm,
                    dashed: false,
                }];
                // Controllers without a funnel (PID) report none (NaN);
                // open loop reports zeros.
                if jt
                    .funnel_upper_mm
                    .iter()
                    .any(|v| v.is_finite() && *v != 0.0)
                {
                    series.push(Series {
                        name: "funnel upper",
                        xs: &tr.t,
                        ys: upper,
                        dashed: true,
                    });
                    series.push(Series {
                        name: "funnel lower",
                        xs: &tr.t,
                        ys: lower,
                        dashed: true,
                    });
                }
                Panel {
                    title,
                    y_label: "error [mm]",
                    series,
                }
            })
            .collect();
        panels.push(Panel {
            title: "every controller's piston error",
            y_label: "error [mm]",
            series: traces
                .iter()
                .map(|(c, tr)| Series {
                    name: c,
                    xs: &tr.t,
                    ys: &tr.joints[j].error_mm,
                    dashed: false,
                })
                .collect(),
        });
        stacked_line_plots(
            &dir.join(format!("error_funnel_{joint}.png")),
            &format!("{joint}: tracking error and funnel"),
            &panels,
            size,
        )?;
        // Pressures: chambers per controller, and the return side together.
        let titles: Vec<String> = traces
            .iter()
            .map(|(c, _)| format!("{c}: chamber pressures"))
            .collect();
        let mut panels: Vec<Panel> = traces
            .iter()
            .zip(&titles)
            .map(|((_, tr), title)| Panel {
                title,
                y_label: "p [MPa]",
                series: vec![
                    Series {
                        name: "p_A (cap)",
                        xs: &tr.t,
                        ys: &tr.joints[j].p_a_mpa,
                        dashed: false,
                    },
                    Series {
                        name: "p_B (rod)",
                        xs: &tr.t,
                        ys: &tr.joints[j].p_b_mpa,
                        dashed: false,
                    },
                ],
            })
            .collect();
        panels.push(Panel {
            title: "return-side pressure while moving",
            y_label: "p [MPa]",
            series: traces
                .iter()
                .map(|(c, tr)| Series {
                    name: c,
                    xs: &tr.t,
                    ys: &tr.joints[j].p_return_mpa,
                    dashed: false,
                })
                .collect(),
        });
        stacked_line_plots(
            &dir.join(format!("pressures_{joint}.png")),
            &format!("{joint}_cyl: pressures"),
            &panels,
            size,
        )?;
    }
    // Energy per controller.
    let groups: Vec<&str> = all.keys().map(|s| s.as_str()).collect();
    let terms: Vec<(&str, Vec<f64>)> = vec![
        (
            "pump",
            all.values().map(|m| m.energy.pump_j / 1e3).collect(),
        ),
        (
            "cylinder work",
            all.values().map(|m| m.energy.useful_work_j / 1e3).collect(),
        ),
        (
            "throttle loss",
            all.values()
                .map(|m| m.energy.throttle_loss_j / 1e3)
                .collect(),
        ),
        (
            "relief loss",
            all.values().map(|m| m.energy.relief_loss_j / 1e3).collect(),
        ),
    ];
    bar_chart(
        &dir.join("energy.png"),
        "energy per controller",
        "energy [kJ]",
        &groups,
        &terms,
        (1000, 700),
    )
}

/// How far the funnel is drawn: this many times its steady bound (its
/// last value), enough to show it close in on the error.
pub const FUNNEL_CLIP: f64 = 4.0;

/// A funnel edge clipped to [`FUNNEL_CLIP`] times its last finite value
/// (its steady bound), NaN kept.
pub fn clip_funnel(edge: &[f64]) -> Vec<f64> {
    let Some(last) = edge.iter().rev().find(|v| v.is_finite()).copied() else {
        return edge.to_vec();
    };
    let bound = FUNNEL_CLIP * last.abs();
    edge.iter()
        .map(|v| {
            if v.is_finite() {
                v.clamp(-bound, bound)
            } else {
                *v
            }
        })
        .collect()
}

/// The paper's Table 1 (flat ground), per joint and controller: MAE [deg],
/// STD [deg], ITAE [deg s] (Li & Qi 2025, Table 1; the rig measured them
/// through its sensors).
pub const PAPER_TABLE1: [(&str, &str, [f64; 3]); 4] = [
    ("boom", "c1", [0.03, 0.02, 1.5]),
    ("boom", "c2", [0.11, 0.08, 8.2]),
    ("arm", "c1", [0.05, 0.03, 2.1]),
    ("arm", "c2", [0.15, 0.10, 12.5]),
];

/// The paper's Table 2: average return pressure [MPa] with the return
/// pressure controller (C1) and without it, per actuator and path
/// ("flat" / "complex").
pub const PAPER_TABLE2: [(&str, &str, f64, f64); 4] = [
    ("boom", "flat", 0.15, 0.6),
    ("arm", "flat", 0.10, 0.4),
    ("boom", "complex", 0.15, 0.7),
    ("arm", "complex", 0.10, 0.3),
];

/// The tracking metrics of one joint that the multi-seed tables report:
/// (name, unit, value) on the measured signal, then on the true one.
fn joint_metrics(m: &crate::sim::JointMetrics) -> [(&'static str, f64); 10] {
    [
        ("measured MAE [deg]", m.measured_mae_deg),
        ("measured STD [deg]", m.measured_std_deg),
        ("measured ITAE [deg s]", m.measured_itae_deg_s),
        ("measured max [deg]", m.measured_max_abs_deg),
        ("true MAE [deg]", m.mae_deg),
        ("true STD [deg]", m.std_deg),
        ("true ITAE [deg s]", m.itae_deg_s),
        ("true max [deg]", m.max_abs_deg),
        ("measured STD of |e| [deg]", m.measured_std_abs_deg),
        ("true STD of |e| [deg]", m.std_abs_deg),
    ]
}

/// Per controller and joint, each metric's samples over the seeds.
fn samples(runs: &[Metrics], joint: &str, k: usize) -> Vec<f64> {
    runs.iter()
        .map(|m| joint_metrics(&m.joints[joint])[k].1)
        .collect()
}

fn path_kind(scenario: &str) -> &'static str {
    if scenario.to_lowercase().contains("complex") {
        "complex"
    } else {
        "flat"
    }
}

/// `compare --seeds N`: per metric the mean with its 95 % t-interval over the
/// seeds, the paper's values beside them, and the paired differences of every
/// controller against the first one given (`c1` if present).
pub fn seeds_markdown(per_seed: &BTreeMap<String, Vec<Metrics>>) -> String {
    use crate::stats::{paired_difference, paired_improvement_pct, Interval};
    let mut s = String::new();
    let Some(first) = per_seed.values().next().and_then(|v| v.first()) else {
        return s;
    };
    let n = per_seed.values().map(|v| v.len()).min().unwrap_or(0);
    let seeds: Vec<u64> = per_seed
        .values()
        .next()
        .unwrap()
        .iter()
        .map(|m| m.seed)
        .collect();
    let _ = writeln!(
        s,
        "\n## Multi-seed statistics: {n} seeds ({:?}), mean ± 95 % t-interval\n",
        seeds
    );
    let _ = writeln!(s, "Measured = from the sensor's piston position, as the rig computed its table; true = the twin's joint angle. Paper values (Li & Qi 2025, Table 1, flat ground) beside `c1` and `c2` (the paper's C2 read literally).\n");
    let _ = writeln!(s, "### Table 1 with intervals\n");
    let _ = writeln!(s, "STD of |e| is the paper's STD as its own table reads (docs/reproduction.md, \"Which STD\"): compare the paper's STD with it.\n");
    let _ = writeln!(s, "| joint | controller | signal | MAE [deg] | STD of e [deg] | STD of \\|e\\| [deg] | ITAE [deg s] | max [deg] | paper MAE / STD / ITAE |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for j in JOINTS {
        for (c, runs) in per_seed {
            for (sig, idx) in [("measured", [0, 1, 8, 2, 3]), ("true", [4, 5, 9, 6, 7])] {
                let iv: Vec<String> = idx
                    .iter()
                    .enumerate()
                    .map(|(col, k)| {
                        Interval::of(&samples(runs, j, *k)).fmt(if col == 3 { 3 } else { 4 })
                    })
                    .collect();
                let paper = PAPER_TABLE1
                    .iter()
                    .find(|(pj, pc, _)| {
                        *pj == j
                            && *pc == c
                            && sig == "measured"
                            && path_kind(&first.scenario) == "flat"
                    })
                    .map(|(_, _, v)| format!("{} / {} / {}", v[0], v[1], v[2]))
                    .unwrap_or_default();
                let _ = writeln!(
                    s,
                    "| {j} | {c} | {sig} | {} | {} | {} | {} | {} | {paper} |",
                    iv[0], iv[1], iv[2], iv[3], iv[4]
                );
            }
        }
    }
    // Paired differences against the reference controller.
    let base = if per_seed.contains_key("c1") {
        "c1".to_string()
    } else {
        per_seed.keys().next().cloned().unwrap_or_default()
    };
    let _ = writeln!(
        s,
        "\n### Paired differences against `{base}` (same seeds)\n"
    );
    let _ = writeln!(s, "Difference = {base} - other (negative: {base} better); improvement = 100 (1 - {base}/other) per seed. The paper's C1-over-C2 improvement beside `c2`: boom MAE 73 %, STD 75 %, ITAE 82 %; arm MAE 67 %, STD 70 %, ITAE 83 %.\n");
    let _ = writeln!(
        s,
        "| joint | other | metric | difference | improvement [%] | paper [%] |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let b = &per_seed[&base];
    for j in JOINTS {
        for (c, runs) in per_seed {
            if *c == base {
                continue;
            }
            // (metric index, name, the paper's Table 1 column it compares with)
            for (k, name, col) in [
                (0, "measured MAE", Some(0)),
                (8, "measured STD of |e|", Some(1)),
                (1, "measured STD of e", None),
                (2, "measured ITAE", Some(2)),
                (4, "true MAE", None),
                (6, "true ITAE", None),
            ] {
                let (x, y) = (samples(b, j, k), samples(runs, j, k));
                let d = paired_difference(&x, &y)
                    .map(|i| i.fmt(4))
                    .unwrap_or_else(|| "n/a".into());
                let r = paired_improvement_pct(&x, &y)
                    .map(|i| i.fmt(1))
                    .unwrap_or_else(|| "n/a".into());
                let paper = PAPER_TABLE1
                    .iter()
                    .filter(|(pj, _, _)| *pj == j)
                    .map(|(_, _, v)| *v)
                    .collect::<Vec<_>>();
                let paper = match col {
                    Some(col)
                        if c == "c2"
                            && base == "c1"
                            && paper.len() == 2
                            && path_kind(&first.scenario) == "flat" =>
                    {
                        format!("{:.0}", 100.0 * (1.0 - paper[0][col] / paper[1][col]))
                    }
                    _ => String::new(),
                };
                let _ = writeln!(s, "| {j} | {c} | {name} | {d} | {r} | {paper} |");
            }
        }
    }
    // Table 2 and energy.
    let kind = path_kind(&first.scenario);
    let _ = writeln!(
        s,
        "\n### Table 2 with intervals: average return pressure [MPa] ({kind} path)\n"
    );
    let _ = writeln!(
        s,
        "| actuator | controller | avg return pressure | paper (C1 / without pressure control) |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for j in JOINTS {
        let a = format!("{j}_cyl");
        for (c, runs) in per_seed {
            let x: Vec<f64> = runs
                .iter()
                .map(|m| m.actuators[&a].avg_return_pressure_mpa)
                .collect();
            let paper = PAPER_TABLE2
                .iter()
                .find(|(pj, pk, _, _)| *pj == j && *pk == kind)
                .map(|(_, _, p1, p0)| match c.as_str() {
                    "c1" => format!("{p1}"),
                    "c1-no-rp" => format!("≈{p0}"),
                    _ => String::new(),
                })
                .unwrap_or_default();
            let _ = writeln!(s, "| {a} | {c} | {} | {paper} |", Interval::of(&x).fmt(3));
        }
    }
    let _ = writeln!(s, "\n### Energy [kJ] and saturation\n");
    let _ = writeln!(s, "| controller | pump | efficiency [%] | mean supply pressure [MPa] | pump saturated [s] | throttle loss | return-edge loss (boom+arm+bucket) | valve saturated time boom/arm/bucket [s] | violations while saturated (total) |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (c, runs) in per_seed {
        let pump: Vec<f64> = runs.iter().map(|m| m.energy.pump_j / 1e3).collect();
        let eff: Vec<f64> = runs.iter().map(|m| 100.0 * m.energy.efficiency).collect();
        let p_s: Vec<f64> = runs
            .iter()
            .map(|m| m.energy.supply_mean_pressure_mpa)
            .collect();
        let p_sat: Vec<f64> = runs.iter().map(|m| m.energy.supply_saturated_s).collect();
        let thr: Vec<f64> = runs
            .iter()
            .map(|m| m.energy.throttle_loss_j / 1e3)
            .collect();
        let ret: Vec<f64> = runs
            .iter()
            .map(|m| {
                m.actuators
                    .values()
                    .map(|a| a.return_throttle_loss_j)
                    .sum::<f64>()
                    / 1e3
            })
            .collect();
        let sat: Vec<String> = JOINTS
            .iter()
            .map(|j| {
                let x: Vec<f64> = runs.iter().map(|m| m.joints[*j].saturated_time_s).collect();
                format!("{:.2}", Interval::of(&x).mean)
            })
            .collect();
        let sv: u64 = runs
            .iter()
            .flat_map(|m| m.joints.values().map(|j| j.saturated_violations))
            .sum();
        let _ = writeln!(
            s,
            "| {c} | {} | {} | {} | {} | {} | {} | {} | {sv} |",
            Interval::of(&pump).fmt(2),
            Interval::of(&eff).fmt(1),
            Interval::of(&p_s).fmt(2),
            Interval::of(&p_sat).fmt(2),
            Interval::of(&thr).fmt(2),
            Interval::of(&ret).fmt(2),
            sat.join(" / ")
        );
    }
    s
}

/// The multi-seed statistics as JSON (`seeds.json`): per controller, joint
/// and metric the interval; per other controller the paired difference
/// against `c1` (or the first controller).
pub fn seeds_json(per_seed: &BTreeMap<String, Vec<Metrics>>) -> serde_json::Value {
    use crate::stats::{paired_difference, Interval};
    let base = if per_seed.contains_key("c1") {
        "c1".to_string()
    } else {
        per_seed.keys().next().cloned().unwrap_or_default()
    };
    let mut out = serde_json::Map::new();
    for (c, runs) in per_seed {
        let mut jm = serde_json::Map::new();
        for j in JOINTS {
            let mut mm = serde_json::Map::new();
            for (k, (name, _)) in joint_metrics(&runs[0].joints[j]).iter().enumerate() {
                let x = samples(runs, j, k);
                let mut e = serde_json::Map::new();
                e.insert(
                    "interval".into(),
                    serde_json::to_value(Interval::of(&x)).unwrap_or_default(),
                );
                if *c != base {
                    let d = paired_difference(&samples(&per_seed[&base], j, k), &x);
                    e.insert(
                        format!("paired_{base}_minus_this"),
                        serde_json::to_value(d).unwrap_or_default(),
                    );
                }
                e.insert(
                    "samples".into(),
                    serde_json::to_value(&x).unwrap_or_default(),
                );
                mm.insert((*name).to_string(), serde_json::Value::Object(e));
            }
            jm.insert(j.to_string(), serde_json::Value::Object(mm));
        }
        out.insert(c.clone(), serde_json::Value::Object(jm));
    }
    serde_json::Value::Object(out)
}
