//! Every command on the second machine (`mjcf/knuckle-boom.xml`,
//! `scenarios/knuckle-boom.toml`): four actuated joints named lift,
//! knuckle, crowd, curl (the chain's order; neither the shipped machine's
//! names nor an alphabetical order). Tables, plots, channels, sweep
//! summaries and bench must carry each joint by its MJCF name and in the
//! machine's order, and each name must carry that joint's data: at t = 4 s
//! the reference passes through the scenario's waypoint, whose angles are
//! different for every joint.

mod common;

use common::{run_cli, temp_dir};
use imstwin::app::{load_model, load_physics_model, load_scenario};
use imstwin::log::Trace;
use imstwin::run::{run_scenario, Controllers, Machine, RunOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The machine's joints, in its order, and the reference at t = 4 s [deg]
/// (the scenario's third waypoint).
const JOINTS: [(&str, f64); 4] = [
    ("lift", 14.0),
    ("knuckle", 6.0),
    ("crowd", 8.0),
    ("curl", 20.0),
];

fn scenario() -> PathBuf {
    common::scenario("knuckle-boom.toml")
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The keys of the JSON object at `path` of `text`, in the order written.
fn keys_in_order(text: &str, key: &str) -> Vec<String> {
    // serde_json without preserve_order sorts maps: read the object's keys
    // from the text itself.
    let at = text
        .find(&format!("\"{key}\":"))
        .expect("the key is in the JSON")
        + key.len()
        + 3;
    let mut depth = 0;
    let mut out = Vec::new();
    let bytes: Vec<char> = text[at..].chars().collect();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    break;
                }
            }
            '"' if depth == 1 => {
                let end = i + 1 + bytes[i + 1..].iter().position(|c| *c == '"').unwrap();
                let name: String = bytes[i + 1..end].iter().collect();
                let mut j = end + 1;
                while bytes[j].is_whitespace() {
                    j += 1;
                }
                if bytes[j] == ':' {
                    out.push(name);
                }
                i = end;
            }
            _ => {}
        }
        i += 1;
    }
    out
}

fn names() -> Vec<String> {
    JOINTS.iter().map(|(j, _)| j.to_string()).collect()
}

fn cylinders() -> Vec<String> {
    JOINTS.iter().map(|(j, _)| format!("{j}_cyl")).collect()
}

/// Per topic the messages (log time [s], JSON).
fn mcap_messages(path: &Path) -> BTreeMap<String, Vec<(f64, serde_json::Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<String, Vec<(f64, serde_json::Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v = serde_json::from_slice(&m.data).unwrap_or(serde_json::Value::Null);
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time as f64 * 1e-9, v));
    }
    out
}

#[test]
fn check_run_and_its_mcap_carry_every_joint_by_name() {
    let dir = temp_dir("second-run");
    let (code, out, err) = run_cli(&["check", &s(&scenario())]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("ok"), "{out}");
    let mcap = dir.join("run.mcap");
    let metrics = dir.join("metrics.json");
    let (code, out, err) = run_cli(&[
        "run",
        &s(&scenario()),
        "--quiet",
        "--out",
        &s(&mcap),
        "--metrics",
        &s(&metrics),
        "--set",
        "duration=4.5",
    ]);
    assert_eq!(code, 0, "{err}");
    // The summary's rows: the joints in the machine's order.
    let rows: Vec<&str> = out
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|w| JOINTS.iter().any(|(j, _)| j == w))
        .collect();
    assert_eq!(rows, ["lift", "knuckle", "crowd", "curl"], "{out}");
    // The metrics: joints and cylinders by name, in the machine's order.
    let text = std::fs::read_to_string(&metrics).unwrap();
    assert_eq!(keys_in_order(&text, "joints"), names());
    assert_eq!(keys_in_order(&text, "actuators"), cylinders());
    // The MCAP: a channel per joint and cylinder, /joint_states and
    // /cylinders by name, and each joint's channel carrying its own data.
    let msgs = mcap_messages(&mcap);
    for (j, q4) in JOINTS {
        let control = &msgs[&format!("/control/{j}")];
        let (_, at4) = control
            .iter()
            .find(|(t, _)| (t - 4.0).abs() < 1e-6)
            .unwrap_or_else(|| panic!("/control/{j} at t = 4 s"));
        let q = at4["q_ref_deg"].as_f64().unwrap();
        assert!(
            (q - q4).abs() < 1e-3,
            "/control/{j} q_ref_deg = {q} at 4 s, want {q4}"
        );
        assert!(msgs.contains_key(&format!("/hydraulics/{j}_cyl")), "{j}");
    }
    assert!(!msgs
        .keys()
        .any(|t| t.contains("boom") || t.contains("bucket_cyl")));
    let js = &msgs["/joint_states"];
    let (_, last) = js.last().unwrap();
    let listed: Vec<&str> = last["name"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(
        listed,
        [
            "lift",
            "knuckle",
            "crowd",
            "curl",
            "curl_link",
            "curl_hlink"
        ]
    );
    let q4: Vec<f64> = js
        .iter()
        .find(|(t, _)| (t - 4.0).abs() < 1e-6)
        .map(|(_, v)| {
            v["position"].as_array().unwrap()[..4]
                .iter()
                .map(|x| x.as_f64().unwrap().to_degrees())
                .collect()
        })
        .unwrap();
    for ((j, want), got) in JOINTS.iter().zip(&q4) {
        // The true angle tracks the reference within a degree.
        assert!(
            (got - want).abs() < 1.0,
            "{j}: {got} deg at 4 s, reference {want}"
        );
    }
    let cyl = &msgs["/cylinders"].last().unwrap().1;
    let ids: Vec<&str> = cyl["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, cylinders());
    assert_eq!(msgs["/snapshot"].len(), 2, "both snapshots");
    // export: a table per channel, by the joints' names.
    let tables = dir.join("tables");
    let (code, out, err) = run_cli(&["export", &s(&mcap), "--format", "csv", "--out", &s(&tables)]);
    assert_eq!(code, 0, "{err}");
    for (j, _) in JOINTS {
        assert!(out.contains(&format!("control.{j}.csv")), "{j}: {out}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_writes_tables_and_plots_by_the_machines_joints() {
    let dir = temp_dir("second-compare");
    let out_dir = dir.join("cmp");
    let (code, out, err) = run_cli(&[
        "compare",
        &s(&scenario()),
        "--quiet",
        "--controllers",
        "c1,pid",
        "--out-dir",
        &s(&out_dir),
        "--set",
        "duration=1.0",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 0, "{err}\n{out}");
    for (j, _) in JOINTS {
        for kind in ["tracking", "error_funnel", "pressures"] {
            let f = out_dir.join(format!("{kind}_{j}.png"));
            assert!(f.is_file(), "{}", f.display());
        }
    }
    for old in ["boom", "arm", "bucket"] {
        assert!(!out_dir.join(format!("tracking_{old}.png")).exists());
    }
    let table = std::fs::read_to_string(out_dir.join("table.md")).unwrap();
    let rows: Vec<&str> = table
        .lines()
        .filter_map(|l| l.strip_prefix("| "))
        .filter_map(|l| l.split(" |").next())
        .filter(|w| JOINTS.iter().any(|(j, _)| j == w) || w.ends_with("_cyl"))
        .collect();
    let want: Vec<String> = names()
        .iter()
        .flat_map(|j| [j.clone(), j.clone()])
        .chain(cylinders().iter().flat_map(|c| [c.clone(), c.clone()]))
        .collect();
    assert_eq!(rows, want, "{table}");
    let text = std::fs::read_to_string(out_dir.join("metrics.json")).unwrap();
    assert_eq!(keys_in_order(&text, "joints"), names());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The trace of a run, by name: each joint's reference at t = 4 s.
#[test]
fn the_trace_carries_each_joint_by_name() {
    let loaded = load_scenario(&scenario(), &["duration=4.5".to_string()], None).unwrap();
    let full = load_model(&loaded.mjcf_path).unwrap();
    let lean = load_physics_model(&loaded.mjcf_path).unwrap();
    let o = run_scenario(
        &Machine {
            physics: &lean,
            full: &full,
        },
        &loaded,
        &RunOptions {
            mcap: None,
            progress: false,
            stop: None,
            command_line: String::new(),
            trace: true,
            snapshots: false,
            log: Default::default(),
            realtime: false,
        },
        Controllers::Registry,
    )
    .unwrap();
    let tr = o.trace.unwrap();
    assert_eq!(tr.names, names());
    let k = tr.t.iter().position(|t| (t - 4.0).abs() < 1e-6).unwrap();
    for (j, q4) in JOINTS {
        let q = tr.joint(j).unwrap().q_ref_deg[k];
        assert!((q - q4).abs() < 1e-9, "{j}: {q} at 4 s, want {q4}");
    }
}

/// `tracking_X.png` of a three-joint comparison is the picture of X's
/// signals alone: the plot of a trace holding only joint X.
#[test]
fn each_joints_plot_shows_that_joint() {
    let dir = temp_dir("second-plots");
    // Three joints with different signals, listed in an order that is
    // neither alphabetical nor the shipped machine's.
    let order = ["tool", "arm", "lift"];
    let trace = |names: &[&str]| {
        let mut tr = Trace::new(
            names.iter().map(|n| n.to_string()).collect(),
            names.iter().map(|n| format!("{n}_cyl")).collect(),
        );
        tr.t = (0..50).map(|k| k as f64 * 0.02).collect();
        for (jt, name) in tr.joints.iter_mut().zip(names) {
            let amp = 1.0 + order.iter().position(|o| o == name).unwrap() as f64;
            let f = |k: usize| amp * (k as f64 * 0.1 * amp).sin();
            jt.q_ref_deg = (0..50).map(f).collect();
            jt.q_deg = (0..50).map(|k| f(k) + 0.1 * amp).collect();
            jt.error_mm = (0..50).map(|k| 0.5 * f(k)).collect();
            jt.funnel_upper_mm = vec![amp; 50];
            jt.funnel_lower_mm = vec![-amp; 50];
            jt.p_a_mpa = (0..50).map(|k| 5.0 + f(k)).collect();
            jt.p_b_mpa = (0..50).map(|k| 2.0 - 0.3 * f(k)).collect();
            jt.p_return_mpa = vec![0.2 * amp; 50];
        }
        tr.p_s_mpa = vec![16.0; 50];
        tr
    };
    let all = BTreeMap::new();
    let whole = dir.join("whole");
    std::fs::create_dir_all(&whole).unwrap();
    imstwin::log::report::plots(&whole, &[("c1".into(), trace(&order))], &all).unwrap();
    for name in order {
        let alone = dir.join(name);
        std::fs::create_dir_all(&alone).unwrap();
        imstwin::log::report::plots(&alone, &[("c1".into(), trace(&[name]))], &all).unwrap();
        for kind in ["tracking", "error_funnel", "pressures"] {
            let f = format!("{kind}_{name}.png");
            assert_eq!(
                std::fs::read(whole.join(&f)).unwrap(),
                std::fs::read(alone.join(&f)).unwrap(),
                "{f} of the three-joint trace is not joint {name}'s picture"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A copy of the scenario lasting `duration` s, its MJCF path absolute.
fn short_scenario(dir: &Path, duration: f64) -> PathBuf {
    let text = std::fs::read_to_string(scenario()).unwrap();
    let mjcf = common::root().join("mjcf/knuckle-scene.xml");
    let text = text
        .replace(
            "mjcf = \"../mjcf/knuckle-scene.xml\"",
            &format!("mjcf = \"{}\"", mjcf.display()),
        )
        .replace("duration = 8.0", &format!("duration = {duration}"))
        .replace("times = [0.0, 4.0]", "times = [0.0]");
    common::write_scenario(dir, "knuckle-short.toml", &text)
}

#[test]
fn snapshot_bench_and_sweep_run_on_the_second_machine() {
    let dir = temp_dir("second-other");
    let png = dir.join("at2.png");
    let (code, _, err) = run_cli(&[
        "snapshot",
        &s(&scenario()),
        "--time",
        "2.0",
        "--width",
        "160",
        "--height",
        "120",
        "--out",
        &s(&png),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // bench: its replays and bare steps find the joints by name.
    let short = short_scenario(&dir, 0.5);
    let (code, out, err) = run_cli(&["bench", "--json", "--reps", "1", "--scenario", &s(&short)]);
    assert_eq!(code, 0, "{err}");
    let b: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(b["step_us"].as_f64().unwrap() > 0.0, "{out}");
    // sweep and merge: the summary by the joints' names, in their order.
    let lines = dir.join("sweep.jsonl");
    let (code, out, err) = run_cli(&[
        "sweep",
        &s(&short),
        "--runs",
        "2",
        "--jobs",
        "1",
        "--out",
        &s(&lines),
    ]);
    assert_eq!(code, 0, "{err}\n{out}");
    let summary = std::fs::read_to_string(dir.join("sweep.summary.json")).unwrap();
    let want: Vec<String> = names().iter().map(|j| format!("{j}_mae_deg")).collect();
    assert_eq!(keys_in_order(&summary, "joints"), want);
    let mut parts = Vec::new();
    for k in 1..=2 {
        let p = dir.join(format!("part{k}.jsonl"));
        let shard = format!("{k}/2");
        let (code, _, err) = run_cli(&[
            "sweep",
            &s(&short),
            "--runs",
            "2",
            "--jobs",
            "1",
            "--shard",
            &shard,
            "--out",
            &s(&p),
        ]);
        assert_eq!(code, 0, "{err}");
        parts.push(s(&p));
    }
    let merged = dir.join("merged.jsonl");
    let mut args = vec!["sweep", "merge"];
    args.extend(parts.iter().map(String::as_str));
    let m = s(&merged);
    args.extend(["--out", &m]);
    let (code, _, err) = run_cli(&args);
    assert_eq!(code, 0, "{err}");
    let merged_summary = std::fs::read_to_string(dir.join("merged.summary.json")).unwrap();
    assert_eq!(keys_in_order(&merged_summary, "joints"), want);
    let _ = std::fs::remove_dir_all(&dir);
}
