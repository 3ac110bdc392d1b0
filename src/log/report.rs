//! `compare`'s outputs: the paper's Table 1 and Table 2 layout (plus
//! energy) in Markdown, and PNG plots.

use super::plot::{bar_chart, line_plot, stacked_line_plots, Panel, Series};
use super::trace::Trace;
use super::LogError;
use crate::sim::Metrics;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// The return-pressure set points the C1-family controllers were given, per
/// joint [MPa]: inputs of the run (`controller.c1.<joint>.return_pressure.setpoint_pa`),
/// printed beside Table 2 so that a pressure held at its own set point is
/// not read as a result.
pub type Setpoints = BTreeMap<String, f64>;

/// The plots `plots` draws per joint, as file name prefixes
/// (`tracking_JOINT.png`, ...).
pub const JOINT_PLOTS: [&str; 3] = ["tracking", "error_funnel", "pressures"];

/// The paper's Table 1 (tracking) and Table 2 (return pressure) for each
/// controller, then the energy ledger.
pub fn table_markdown(all: &BTreeMap<String, Metrics>) -> String {
    table_markdown_with(all, None)
}

/// C1-family controller names (the ones that take `controller.c1` and its
/// return-pressure set points).
fn takes_c1_table(c: &str) -> bool {
    c.starts_with("c1") || c.starts_with("c2")
}

/// Where a set point comes from, for the tables.
pub const SETPOINT_NOTE: &str = "Set points are inputs: `controller.c1.<joint>.return_pressure.setpoint_pa` (default 0.15 MPa; the shipped files give the arm 0.10 MPa), both copied from the paper's Table 2 results, so C1 reaching them is C1 tracking its own set point, not a reproduced figure. The paper's Table 2 is the rod chamber over the whole cycle (`avg_rod_pressure_mpa`); the emptied chamber while the cylinder drives its load is `avg_return_pressure_mpa`.";

/// [`table_markdown`] with the set points given to the C1-family controllers.
pub fn table_markdown_with(
    all: &BTreeMap<String, Metrics>,
    setpoints: Option<&Setpoints>,
) -> String {
    let mut s = String::new();
    let scenario = all
        .values()
        .next()
        .map(|m| m.scenario.clone())
        .unwrap_or_default();
    let _ = writeln!(s, "# {scenario}: controller comparison\n");
    let _ = writeln!(s, "Tracking from the true joint angles (the twin knows them); measured = what the controller saw.\n");
    let _ = writeln!(s, "## Table 1: tracking\n");
    let _ = writeln!(s, "Funnel violations are control ticks with the controller's error outside the prescribed F(t), before any relaxation; the true error against the same edges beside them; then the relaxation C1 applied while saturated (time, largest R added to F, ticks outside the relaxed funnel).\n");
    let _ = writeln!(
        s,
        "| joint | controller | MAE [deg] | STD [deg] | ITAE [deg s] | max [deg] | funnel violations | true-error violations | relaxed [s] / largest [mm] / outside relaxed | measured MAE [deg] |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let (joints, actuators) = names(all.values());
    for j in &joints {
        for (c, m) in all {
            let Some(jm) = m.joints.get(j) else {
                continue;
            };
            let _ = writeln!(
                s,
                "| {j} | {c} | {:.4} | {:.4} | {:.3} | {:.4} | {} | {} | {:.2} / {:.1} / {} | {:.4} |",
                jm.mae_deg,
                jm.std_deg,
                jm.itae_deg_s,
                jm.max_abs_deg,
                jm.funnel_violations,
                jm.true_funnel_violations,
                jm.relaxed_time_s,
                jm.max_funnel_relaxation_mm,
                jm.relaxed_funnel_violations,
                jm.measured_mae_deg
            );
        }
    }
    let _ = writeln!(s, "\n## Table 2: average return pressure\n");
    let _ = writeln!(s, "{SETPOINT_NOTE}\n");
    let _ = writeln!(s, "| actuator | controller | set point [MPa] (input) | rod chamber, whole cycle [MPa] | return chamber while driving [MPa] | peak pressure [MPa] | return-edge throttle loss [kJ] |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    // The joints and their cylinders pair up in the machine's order.
    for (j, a) in joints.iter().zip(&actuators) {
        for (c, m) in all {
            let Some(am) = m.actuators.get(a) else {
                continue;
            };
            let _ = writeln!(
                s,
                "| {a} | {c} | {} | {:.3} | {:.3} | {:.2} | {:.2} |",
                setpoint_cell(setpoints, c, j),
                am.avg_rod_pressure_mpa,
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

/// The set point cell of controller `c` for `joint`: the input it was given
/// (C1 family, not `c1-no-rp`, which holds its return valve open), "-" otherwise.
fn setpoint_cell(setpoints: Option<&Setpoints>, c: &str, joint: &str) -> String {
    match setpoints.and_then(|sp| sp.get(joint)) {
        Some(v) if takes_c1_table(c) && c != "c1-no-rp" => format!("{v:.2}"),
        _ => "-".into(),
    }
}

/// The joints and the actuators of the machine the metrics are of, in
/// its order (the first metrics' order; names only some have come after).
fn names<'a>(metrics: impl Iterator<Item = &'a Metrics>) -> (Vec<String>, Vec<String>) {
    let (mut joints, mut actuators) = (Vec::new(), Vec::new());
    for m in metrics {
        for j in m.joints.keys() {
            if !joints.contains(j) {
                joints.push(j.clone());
            }
        }
        for a in m.actuators.keys() {
            if !actuators.contains(a) {
                actuators.push(a.clone());
            }
        }
    }
    (joints, actuators)
}

/// Tracking per joint, error against the funnel, chamber and return
/// pressures, and energy per controller, as PNGs in `dir`: per joint of
/// the traces (by name, in the first trace's order) `tracking_JOINT.png`,
/// `error_funnel_JOINT.png`, `pressures_JOINT.png` ([`JOINT_PLOTS`]), and
/// `energy.png`.
pub fn plots(
    dir: &Path,
    traces: &[(String, Trace)],
    all: &BTreeMap<String, Metrics>,
) -> Result<(), LogError> {
    let size = (1200, 900);
    let joints: Vec<String> = traces
        .first()
        .map(|(_, tr)| tr.names.clone())
        .unwrap_or_default();
    for joint in &joints {
        // Each controller's signals of this joint.
        let of: Vec<(&String, &Trace, &super::trace::JointTrace)> = traces
            .iter()
            .filter_map(|(c, tr)| tr.joint(joint).map(|jt| (c, tr, jt)))
            .collect();
        // Tracking: the reference once, then each controller.
        let mut series = Vec::new();
        if let Some((_, tr, jt)) = of.first() {
            series.push(Series {
                name: "reference",
                xs: &tr.t,
                ys: &jt.q_ref_deg,
                dashed: true,
            });
        }
        for (c, tr, jt) in &of {
            series.push(Series {
                name: c,
                xs: &tr.t,
                ys: &jt.q_deg,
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
        let clipped: Vec<(Vec<f64>, Vec<f64>)> = of
            .iter()
            .map(|(_, _, jt)| {
                (
                    clip_funnel(&jt.funnel_upper_mm),
                    clip_funnel(&jt.funnel_lower_mm),
                )
            })
            .collect();
        let titles: Vec<String> = of
            .iter()
            .map(|(c, _, _)| format!("{c}: piston error (true - reference; funnel clipped at {FUNNEL_CLIP}x its steady bound)"))
            .collect();
        let mut panels: Vec<Panel> = of
            .iter()
            .zip(&titles)
            .zip(&clipped)
            .map(|(((_, tr, jt), title), (upper, lower))| {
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
            series: of
                .iter()
                .map(|(c, tr, jt)| Series {
                    name: c,
                    xs: &tr.t,
                    ys: &jt.error_mm,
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
        let titles: Vec<String> = of
            .iter()
            .map(|(c, _, _)| format!("{c}: chamber pressures"))
            .collect();
        let mut panels: Vec<Panel> = of
            .iter()
            .zip(&titles)
            .map(|((_, tr, jt), title)| Panel {
                title,
                y_label: "p [MPa]",
                series: vec![
                    Series {
                        name: "p_A (cap)",
                        xs: &tr.t,
                        ys: &jt.p_a_mpa,
                        dashed: false,
                    },
                    Series {
                        name: "p_B (rod)",
                        xs: &tr.t,
                        ys: &jt.p_b_mpa,
                        dashed: false,
                    },
                ],
            })
            .collect();
        panels.push(Panel {
            title: "return-side pressure while moving",
            y_label: "p [MPa]",
            series: of
                .iter()
                .map(|(c, tr, jt)| Series {
                    name: c,
                    xs: &tr.t,
                    ys: &jt.p_return_mpa,
                    dashed: false,
                })
                .collect(),
        });
        stacked_line_plots(
            &dir.join(format!("pressures_{joint}.png")),
            &format!(
                "{}: pressures",
                traces
                    .first()
                    .and_then(|(_, tr)| tr.cylinder(joint))
                    .unwrap_or(joint)
            ),
            &panels,
            size,
        )?;
    }
    // Energy per controller (when there are metrics to draw).
    if all.is_empty() {
        return Ok(());
    }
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
pub fn seeds_markdown(
    per_seed: &BTreeMap<String, Vec<Metrics>>,
    setpoints: Option<&Setpoints>,
) -> String {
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
    let (joints, actuators) = names(per_seed.values().flatten());
    for j in &joints {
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
                        pj == j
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
    for j in &joints {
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
                    .filter(|(pj, _, _)| pj == j)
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
    let _ = writeln!(s, "{SETPOINT_NOTE}\n");
    let _ = writeln!(
        s,
        "| actuator | controller | set point (input) | rod chamber, whole cycle | return chamber while driving | paper (C1 / without pressure control) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    // The joints and their cylinders pair up in the machine's order.
    for (j, a) in joints.iter().zip(&actuators) {
        for (c, runs) in per_seed {
            let x: Vec<f64> = runs
                .iter()
                .map(|m| m.actuators[a].avg_return_pressure_mpa)
                .collect();
            let rod: Vec<f64> = runs
                .iter()
                .map(|m| m.actuators[a].avg_rod_pressure_mpa)
                .collect();
            let paper = PAPER_TABLE2
                .iter()
                .find(|(pj, pk, _, _)| pj == j && *pk == kind)
                .map(|(_, _, p1, p0)| match c.as_str() {
                    "c1" => format!("{p1}"),
                    "c1-no-rp" => format!("≈{p0}"),
                    _ => String::new(),
                })
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "| {a} | {c} | {} | {} | {} | {paper} |",
                setpoint_cell(setpoints, c, j),
                Interval::of(&rod).fmt(3),
                Interval::of(&x).fmt(3)
            );
        }
    }
    // The funnel: violations against the prescribed F(t), the relaxation apart.
    let _ = writeln!(
        s,
        "\n### Funnel: violations against the prescribed F(t) and the relaxation\n"
    );
    let _ = writeln!(s, "Violations: control ticks with the controller's error outside `[-delta_lo F(t), delta_hi F(t)]`, before any relaxation (per run, mean ± interval); true: the twin's error against the same edges; relaxed: what C1's barrier used while saturated, `F + R`.\n");
    let _ = writeln!(s, "| joint | controller | violations | of which saturated | true-error violations | outside the relaxed funnel | relaxed time [s] | largest relaxation R [mm] |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for j in &joints {
        for (c, runs) in per_seed {
            let col = |f: &dyn Fn(&crate::sim::JointMetrics) -> f64, d: usize| {
                let x: Vec<f64> = runs.iter().map(|m| f(&m.joints[j])).collect();
                Interval::of(&x).fmt(d)
            };
            let _ = writeln!(
                s,
                "| {j} | {c} | {} | {} | {} | {} | {} | {} |",
                col(&|m| m.funnel_violations as f64, 1),
                col(&|m| m.saturated_violations as f64, 1),
                col(&|m| m.true_funnel_violations as f64, 1),
                col(&|m| m.relaxed_funnel_violations as f64, 1),
                col(&|m| m.relaxed_time_s, 2),
                col(&|m| m.max_funnel_relaxation_mm, 1)
            );
        }
    }
    let _ = writeln!(s, "\n### Energy [kJ] and saturation\n");
    let _ = writeln!(s, "| controller | pump | efficiency [%] | mean supply pressure [MPa] | pump saturated [s] | throttle loss | return-edge loss ({}) | valve saturated time {} [s] | violations while saturated (total) |", joints.join("+"), joints.join("/"));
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
        let sat: Vec<String> = joints
            .iter()
            .map(|j| {
                let x: Vec<f64> = runs.iter().map(|m| m.joints[j].saturated_time_s).collect();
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
    let (joints, _) = names(per_seed.values().flatten());
    let mut out = serde_json::Map::new();
    for (c, runs) in per_seed {
        let mut jm = serde_json::Map::new();
        for j in &joints {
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
