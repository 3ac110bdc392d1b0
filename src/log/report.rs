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
        "| controller | pump | cylinder work | throttle loss | relief loss | leakage | stored change | balance error |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for (c, m) in all {
        let e = &m.energy;
        let _ = writeln!(
            s,
            "| {c} | {:.2} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.2e} |",
            e.pump_j / 1e3,
            e.useful_work_j / 1e3,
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
        // Error against the funnel, one panel per controller.
        let names: Vec<String> = traces
            .iter()
            .map(|(c, _)| format!("{c}: piston error"))
            .collect();
        let panels: Vec<Panel> = traces
            .iter()
            .zip(&names)
            .map(|((_, tr), title)| {
                let jt = &tr.joints[j];
                let mut series = vec![Series {
                    name: "error",
                    xs: &tr.t,
                    ys: &jt.error_mm,
                    dashed: false,
                }];
                // Controllers without a funnel (PID, open loop) report zeros.
                if jt.funnel_upper_mm.iter().any(|v| *v != 0.0) {
                    series.push(Series {
                        name: "funnel upper",
                        xs: &tr.t,
                        ys: &jt.funnel_upper_mm,
                        dashed: true,
                    });
                    series.push(Series {
                        name: "funnel lower",
                        xs: &tr.t,
                        ys: &jt.funnel_lower_mm,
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
