//! Controller defaults from the nominal model (docs/controllers.md, "Facts
//! and tuning"): the facts of the machine in the controllers' parameters
//! follow from `[controller.nominal]`, so a file without `[controller]`
//! tables gets the same controller as the shipped files, which keep only
//! tuning.

mod common;
use common::*;
use imstwin::app::{load_model, load_scenario, run_loaded, RunOptions};
use imstwin::control::{C1Params, PlantNominal};
use imstwin::scenario::{parse, LoadedScenario};
use imstwin::sim::Twin;
use imstwin::stats::paired_difference;

/// Each joint's C1 table resolved against its nominal model, as the twin
/// builds it, for the scenario text `text` (with `set` overrides).
fn resolved(text: &str, set: &[&str]) -> Vec<(C1Params, PlantNominal)> {
    let dir = temp_dir("facts-resolved");
    let text = format!(
        "{text}\n[machine]\nmjcf = \"{}\"\n",
        scene_path().replace('\\', "/")
    );
    let path = write_scenario(&dir, "s.toml", &text);
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let loaded = load_scenario(&path, &set, Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut out = Vec::new();
    Twin::with_controllers(&model, &loaded.scenario, "c1", "s.toml", &mut |s| {
        let p = s.config.c1.joint(s.joint).map_err(|e| e.to_string())?;
        out.push((p.with_nominal(s.nominal, s.dt_s), s.nominal.clone()));
        imstwin::registry::build("c1", s)
    })
    .unwrap();
    out
}

/// The valve layer's residual dead band is `(lap - jump)/(1 - jump)` of the
/// nominal valve (0.0217 for the 4WREE's 0.10 and 0.08), its orifice law's
/// transition and the ramp are the nominal valve's, and the flow lead is the
/// nominal spool's lag plus half a control period; a believed lap of 0.12
/// moves the band of that joint only; the C1 keys of these facts are refused.
#[test]
fn the_valve_facts_follow_the_nominal_valve() {
    let base = resolved("duration = 0.05", &[]);
    for (p, n) in &base {
        let b = (0.10 - 0.08) / (1.0 - 0.08);
        assert!(
            (p.valve.command_deadband - b).abs() < 1e-15,
            "{}",
            p.valve.command_deadband
        );
        assert!((b - 0.0217).abs() < 5e-5);
        assert_eq!(p.valve.transition_pressure_pa, 1.0e5);
        assert_eq!(p.valve.deadband_ramp, 0.01);
        let lag = 2.0 * 0.7 / (2.0 * std::f64::consts::PI * 25.0);
        assert!((p.flow_lead() - (lag + 0.005)).abs() < 1e-15);
        assert_eq!(n.valve_overlap_fraction, 0.10);
    }
    let lapped = resolved(
        "duration = 0.05",
        &["controller.nominal.arm.overlap_fraction=0.12"],
    );
    assert!((lapped[1].0.valve.command_deadband - 0.04 / 0.92).abs() < 1e-15);
    assert_eq!(lapped[0].0, base[0].0);
    assert_eq!(lapped[2].0, base[2].0);
    // A 20 ms controller: the lead grows by 5 ms, and the gains scale with
    // the loop's longer delays (half the period + latency + spool lag).
    let slow = resolved(
        "duration = 0.1\n[sim]\ncontrol_dt = 0.02\n[sensors]\nlatency_s = 0.02",
        &[],
    );
    let lag = 2.0 * 0.7 / (2.0 * std::f64::consts::PI * 25.0);
    let k = 0.024 / (0.01 + 0.02 + lag);
    assert!((slow[0].0.flow_lead() - (lag + 0.01)).abs() < 1e-15);
    assert!((slow[0].0.c2 - 10.0 * k).abs() < 1e-12, "{}", slow[0].0.c2);
    assert!((slow[0].0.c3 - 20.0 * k).abs() < 1e-12);
    // The rig's own delays (10 ms, 10 ms latency) keep the tuned gains.
    let rig = resolved("duration = 0.05\n[sensors]\nlatency_s = 0.01", &[]);
    assert_eq!((rig[0].0.c1, rig[0].0.c2, rig[0].0.c3), (5.0, 10.0, 20.0));
    // The facts are not C1 keys.
    for key in [
        "command_deadband",
        "transition_pressure_pa",
        "deadband_ramp",
    ] {
        let e = parse(
            "duration = 1.0\n",
            "f.toml",
            &[format!("controller.c1.boom.valve.{key}=0.02")],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains(&format!("controller.c1.boom.valve.{key}"))
                && e.contains("[controller.nominal.boom]"),
            "{e}"
        );
    }
}

/// The shipped file's text without its `[controller.c1.*]` and
/// `[controller.pid.*]` tables (the controller kind stays), the MJCF made
/// absolute.
fn without_controller_tables(name: &str) -> String {
    let text = std::fs::read_to_string(scenario(name)).unwrap();
    let mut t: toml::Table = toml::from_str(&text).unwrap();
    if let Some(c) = t.get_mut("controller").and_then(|c| c.as_table_mut()) {
        c.remove("c1");
        c.remove("pid");
    }
    t.get_mut("machine")
        .and_then(|m| m.as_table_mut())
        .unwrap()
        .insert("mjcf".into(), toml::Value::String(scene_path()));
    toml::to_string(&t).unwrap()
}

fn run_c1(loaded: &LoadedScenario, seed: u64) -> imstwin::sim::Metrics {
    let mut l = loaded.clone();
    l.scenario.seed = seed;
    let model = load_model(&l.mjcf_path).unwrap();
    let out = run_loaded(
        &model,
        &l,
        &RunOptions {
            mcap: None,
            progress: false,
            stop: None,
            command_line: String::new(),
            trace: false,
            snapshots: false,
            log: Default::default(),
            realtime: false,
        },
    )
    .unwrap();
    assert!(out.stopped.is_none());
    out.metrics
}

/// Each shipped closed-loop scenario gives the same tracking and pump
/// energy without its controller tables as with them (3 paired seeds):
/// every joint's true MAE and the pump energy differ by less than the
/// paired 95 % interval's half-width, or by less than 2 % of the value.
/// On the datasheet machine: the as-built draws add a per-machine spread
/// to the paired differences that hides a 17 % change of the bucket's MAE
/// with 3 seeds (interval +-30 %); on one machine the intervals resolve it.
/// What the files keep is tuning of no measurable effect on these
/// (observer poles, the paper's arm set point) or the dig cycle's looser
/// funnel, which moves its violation count, not its tracking.
#[test]
fn shipped_scenarios_without_controller_tables_track_the_same() {
    let files = [
        "flat-ground.toml",
        "complex.toml",
        "dig-cycle.toml",
        "saturation.toml",
    ];
    let dir = temp_dir("facts-bare");
    let results: Vec<(String, Vec<String>)> = std::thread::scope(|s| {
        let handles: Vec<_> = files
            .iter()
            .map(|name| {
                let dir = dir.clone();
                s.spawn(move || {
                    let datasheet = ["machine.build=datasheet".to_string()];
                    let shipped = load_scenario(&scenario(name), &datasheet, Some("c1")).unwrap();
                    let bare_path = write_scenario(&dir, name, &without_controller_tables(name));
                    let bare = load_scenario(&bare_path, &datasheet, Some("c1")).unwrap();
                    let seeds = [1u64, 2, 3];
                    let a: Vec<_> = seeds.iter().map(|&k| run_c1(&shipped, k)).collect();
                    let b: Vec<_> = seeds.iter().map(|&k| run_c1(&bare, k)).collect();
                    let mut bad = Vec::new();
                    let mut compare = |what: String, x: Vec<f64>, y: Vec<f64>| {
                        let d = paired_difference(&x, &y).unwrap();
                        let scale = x.iter().sum::<f64>() / x.len() as f64;
                        let line = format!(
                            "{name} {what}: with {:.5}, without {:.5}, difference {:.5} +- {:.5}",
                            scale,
                            y.iter().sum::<f64>() / y.len() as f64,
                            d.mean,
                            d.half_width
                        );
                        println!("{line}");
                        if d.mean.abs() > d.half_width.max(0.02 * scale.abs()) {
                            bad.push(line);
                        }
                    };
                    for j in JOINTS {
                        compare(
                            format!("{j} true MAE [deg]"),
                            a.iter().map(|m| m.joints[j].mae_deg).collect(),
                            b.iter().map(|m| m.joints[j].mae_deg).collect(),
                        );
                    }
                    compare(
                        "pump [J]".into(),
                        a.iter().map(|m| m.energy.pump_j).collect(),
                        b.iter().map(|m| m.energy.pump_j).collect(),
                    );
                    (name.to_string(), bad)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let bad: Vec<String> = results.into_iter().flat_map(|(_, b)| b).collect();
    assert!(bad.is_empty(), "{bad:#?}");
}
