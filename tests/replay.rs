//! `imstwin replay`, `calibrate` and `rig-log` (docs/calibration.md): a
//! replay of the twin's own MCAP reproduces it bit for bit; a short
//! synthetic rig log calibrates back to its hidden machine; bad logs are
//! refused with the row and the column named (exit 2).

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;

fn messages(path: &Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.into_owned()));
    }
    out
}

fn ok(args: &[&str]) -> String {
    let (code, out, err) = run_cli(args);
    assert_eq!(code, 0, "{args:?}\nstdout:\n{out}\nstderr:\n{err}");
    out
}

/// The twin's own MCAP, replayed through the shipped map (its logged
/// commands, full-precision angles, the holding start), gives the run's
/// physical channels message for message, byte for byte, and the same
/// commands; the fit is exactly zero on the angles. (Broken on purpose:
/// commands looked up one tick late fail it.)
#[test]
fn a_replay_of_the_twins_own_mcap_reproduces_it_bit_for_bit() {
    let d = temp_dir("replay-own");
    let run = d.join("run.mcap");
    let sets = ["--set", "duration=1.5", "--set", "snapshots.times=[]"];
    let mut args = vec![
        "run",
        "scenarios/flat-ground.toml",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ];
    args.extend(sets);
    let (code, _, err) = run_cli_in(&args);
    assert_eq!(code, 0, "{err}");
    let out = d.join("out");
    let map = root().join("scenarios/calibration/twin-mcap.map.toml");
    let mut args = vec![
        "replay",
        run.to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
    ];
    args.extend(sets);
    ok(&args);
    let (a, b) = (messages(&run), messages(&out.join("replay.mcap")));
    for topic in [
        "/hydraulics/boom_cyl",
        "/hydraulics/arm_cyl",
        "/hydraulics/bucket_cyl",
        "/hydraulics/supply",
        "/joint_states",
        "/tf",
        "/energy",
        "/cylinders",
    ] {
        assert!(!a[topic].is_empty(), "{topic} missing in the run");
        assert!(
            a[topic] == b[topic],
            "{topic} differs between the run and its replay"
        );
    }
    for j in ["boom", "arm", "bucket"] {
        let topic = format!("/control/{j}");
        assert_eq!(a[&topic].len(), b[&topic].len());
        for ((ta, ma), (tb, mb)) in a[&topic].iter().zip(&b[&topic]) {
            let (x, y): (serde_json::Value, serde_json::Value) = (
                serde_json::from_slice(ma).unwrap(),
                serde_json::from_slice(mb).unwrap(),
            );
            assert_eq!(ta, tb);
            assert_eq!(x["u_a"], y["u_a"], "{topic} at {ta} ns");
            assert_eq!(x["u_b"], y["u_b"], "{topic} at {ta} ns");
        }
    }
    // Both side by side for Foxglove.
    assert!(b.contains_key("/replay/boom/angle") && b.contains_key("/replay/supply/pressure"));
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    for s in fit["signals"].as_array().unwrap() {
        let (name, rmse) = (s["signal"].as_str().unwrap(), s["rmse"].as_f64().unwrap());
        if name.ends_with(".angle") {
            assert_eq!(rmse, 0.0, "{name}");
        } else {
            // The MCAP writes pressures to 1e-4 MPa: half of it at most.
            assert!(
                s["max_abs_error"].as_f64().unwrap() <= 0.5e-4 + 1e-12,
                "{name}: {s}"
            );
        }
    }
    for png in [
        "overlay_boom.png",
        "overlay_arm.png",
        "overlay_bucket.png",
        "overlay_supply.png",
    ] {
        assert!(out.join(png).metadata().unwrap().len() > 10_000, "{png}");
    }
}

/// `run_cli` from the checkout's root (the shipped scenarios' relative paths).
fn run_cli_in(args: &[&str]) -> (i32, String, String) {
    let o = imstwin().current_dir(root()).args(args).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A short rig log of the excitation path from a machine that differs from
/// the scenario in three parameters (hidden: given only to `rig-log`),
/// calibrated from the scenario's values: each comes back within 1 % (the
/// issue's targets are 3-5 %; with the model exact, only the sensors' noise
/// and the initial state's error remain), the cost falls by more than 100x,
/// and the calibrated twin replays the log at its sensors' noise. The same
/// log as Parquet replays to the same fit.
#[test]
fn a_synthetic_rig_log_calibrates_back_to_its_hidden_machine() {
    let d = temp_dir("calibrate-synth");
    let exc = root().join("scenarios/calibration/excitation.toml");
    let (csv, pq) = (d.join("exc.csv"), d.join("exc.parquet"));
    let map = d.join("exc.map.toml");
    let hidden = [
        ("machine.fluid.oil_bulk_modulus_pa", 1.38e9),
        ("machine.boom.valve.rated_flow_lpm", 79.0),
        ("payload.mass_kg", 610.0),
    ];
    let mut args = vec![
        "rig-log".to_string(),
        exc.display().to_string(),
        "--out".into(),
        csv.display().to_string(),
        "--map-out".into(),
        map.display().to_string(),
        "--initial-average".into(),
        "0.9".into(),
        "--set".into(),
        "seed=11".into(),
        "--set".into(),
        "duration=6".into(),
        // The hidden machine is exactly these values (no as-built draw).
        "--set".into(),
        "machine.build=datasheet".into(),
    ];
    for (k, v) in hidden {
        args.push("--set".into());
        args.push(format!("{k}={v:?}"));
    }
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&a);
    args[3] = pq.display().to_string();
    args[5] = d.join("pq.map.toml").display().to_string();
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&a);
    let fit = d.join("fit.toml");
    std::fs::write(
        &fit,
        "max_simulations = 80\n\
         [[parameter]]\nkey = \"machine.fluid.oil_bulk_modulus_pa\"\nmin = 0.8e9\nmax = 2.5e9\n\
         [[parameter]]\nkey = \"machine.boom.valve.rated_flow_lpm\"\nmin = 50.0\nmax = 100.0\n\
         [[parameter]]\nkey = \"payload.mass_kg\"\nmin = 0.0\nmax = 1500.0\n",
    )
    .unwrap();
    let (frag, report) = (d.join("calibrated.toml"), d.join("calibrate.json"));
    ok(&[
        "calibrate",
        csv.to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--fit",
        fit.to_str().unwrap(),
        "--out",
        frag.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--set",
        "duration=6",
    ]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for (e, (k, h)) in r["parameters"].as_array().unwrap().iter().zip(hidden) {
        assert_eq!(e["keys"][0], k);
        let v = e["value"].as_f64().unwrap();
        assert!(
            ((v - h) / h).abs() < 0.01,
            "{k}: recovered {v}, hidden {h}: {e}"
        );
        assert!(
            e["std"].as_f64().unwrap() > 0.0 && e["identifiable"] == true,
            "{e}"
        );
    }
    let (c0, c1) = (
        r["cost_start"].as_f64().unwrap(),
        r["cost"].as_f64().unwrap(),
    );
    assert!(c1 * 100.0 < c0, "cost {c0} -> {c1}");
    // The fragment is a TOML table of the calibrated keys.
    let frag_text = std::fs::read_to_string(&frag).unwrap();
    let t: toml::Table = toml::from_str(&frag_text).unwrap();
    let got = t["machine"]["fluid"]["oil_bulk_modulus_pa"]
        .as_float()
        .unwrap();
    assert_eq!(got, r["parameters"][0]["value"].as_f64().unwrap());
    // The calibrated twin fits the log at least as well as the hidden
    // machine itself does (the optimiser found the minimum, not a point
    // short of it): the weighted cost of the replays, sum n (RMSE/noise)^2.
    let replay = |sets: Vec<String>, log: &Path, map: &Path, out: &str| -> serde_json::Value {
        let mut args = vec![
            "replay".to_string(),
            log.display().to_string(),
            "--map".into(),
            map.display().to_string(),
        ];
        for s in sets.into_iter().chain(["duration=6".to_string()]) {
            args.push("--set".into());
            args.push(s);
        }
        args.push("--out-dir".into());
        args.push(d.join(out).display().to_string());
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&a);
        serde_json::from_str(&std::fs::read_to_string(d.join(out).join("fit.json")).unwrap())
            .unwrap()
    };
    let cost = |fit: &serde_json::Value| -> f64 {
        fit["signals"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["n"].as_f64().unwrap() * s["rmse_over_noise"].as_f64().unwrap().powi(2))
            .sum()
    };
    let calibrated: Vec<String> = r["set"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    let fit_csv = replay(calibrated.clone(), &csv, &map, "replay");
    let truth = replay(
        hidden.iter().map(|(k, v)| format!("{k}={v:?}")).collect(),
        &csv,
        &map,
        "replay-true",
    );
    assert!(
        cost(&fit_csv) <= cost(&truth) * 1.001,
        "calibrated {} against the hidden machine's {}",
        cost(&fit_csv),
        cost(&truth)
    );
    assert!(
        (cost(&fit_csv) - c1).abs() <= 1e-6 * c1,
        "the replay's cost {} is the calibration's {c1}",
        cost(&fit_csv)
    );
    // The Parquet log gives the same fit.
    let fit_pq = replay(calibrated, &pq, &d.join("pq.map.toml"), "replay-pq");
    assert_eq!(fit_csv["signals"], fit_pq["signals"]);
}

/// A valid 0.5 s log and its map, to break one way at a time.
fn small_log(d: &Path) -> (Vec<String>, String) {
    let csv = d.join("base.csv");
    let map = d.join("base.map.toml");
    ok(&[
        "rig-log",
        scenario("open-loop-step.toml").to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
        "--map-out",
        map.to_str().unwrap(),
        "--set",
        "duration=0.5",
        "--set",
        "snapshots.times=[]",
    ]);
    let lines = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    (lines, std::fs::read_to_string(&map).unwrap())
}

fn replay_err(d: &Path, tag: &str, lines: &[String], map: &str, needles: &[&str]) {
    let csv = d.join(format!("{tag}.csv"));
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let m = d.join(format!("{tag}.map.toml"));
    // The map names the base log's scenario relative to the folder: same folder.
    std::fs::write(&m, map).unwrap();
    let (code, out, err) = run_cli(&[
        "replay",
        csv.to_str().unwrap(),
        "--map",
        m.to_str().unwrap(),
        "--set",
        "duration=0.5",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 2, "{tag}: exit {code}\n{out}\n{err}");
    for n in needles {
        assert!(err.contains(n), "{tag}: {n:?} not in: {err}");
    }
}

fn set_cell(lines: &mut [String], row: usize, col: &str, value: &str) {
    let header: Vec<String> = lines[0].split(',').map(str::to_string).collect();
    let c = header.iter().position(|h| h == col).unwrap();
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_string).collect();
    cells[c] = value.to_string();
    lines[row] = cells.join(",");
}

/// Every bad log the issue names is refused with exit 2, naming the file,
/// the row (and its line) and the column or the map key; a short run of
/// missing commands is bridged (held) and said.
#[test]
fn bad_logs_are_refused_with_the_row_and_the_column_named() {
    let d = temp_dir("replay-bad");
    let (lines, map) = small_log(&d);
    // Missing time column (the map names one the file lacks).
    let mut l = lines.clone();
    l[0] = l[0].replacen("t_s", "time", 1);
    replay_err(
        &d,
        "no-time",
        &l,
        &map,
        &["\"t_s\"", "the log does not have", "it has: time, boom_u_a"],
    );
    // Non-monotonic time.
    let mut l = lines.clone();
    set_cell(&mut l, 11, "t_s", "0.05");
    replay_err(
        &d,
        "backwards",
        &l,
        &map,
        &["row 11 (line 12", "time must increase"],
    );
    // A time that is not a number.
    let mut l = lines.clone();
    set_cell(&mut l, 5, "t_s", "abc");
    replay_err(
        &d,
        "text",
        &l,
        &map,
        &["row 5", "\"t_s\"", "\"abc\" is not a number"],
    );
    // A column the map names that the file lacks.
    let m = map.replace("\"arm_p_b_mpa\"", "\"arm_pb\"");
    replay_err(
        &d,
        "no-column",
        &lines,
        &m,
        &["\"arm_pb\"", "the log does not have"],
    );
    // A unit that does not parse.
    let m = map.replacen("unit = \"MPa\"", "unit = \"atm\"", 1);
    replay_err(
        &d,
        "unit",
        &lines,
        &m,
        &["joints.boom.p_a.unit", "\"atm\" does not parse", "bar"],
    );
    // A gap longer than the map allows.
    let mut l = lines.clone();
    l.drain(20..32);
    replay_err(
        &d,
        "gap",
        &l,
        &map,
        &["a gap of 0.1300 s", "row 19", "log.max_gap_s = 0.1"],
    );
    // A run of NaN longer than the gap, in a measured signal.
    let mut l = lines.clone();
    for r in 10..25 {
        set_cell(&mut l, r, "bucket_p_a_mpa", "NaN");
    }
    replay_err(
        &d,
        "nan-run",
        &l,
        &map,
        &["row 10", "\"bucket_p_a_mpa\"", "15 missing values"],
    );
    // The first command missing: nothing to hold.
    let mut l = lines.clone();
    set_cell(&mut l, 1, "boom_u_a", "");
    replay_err(
        &d,
        "first-nan",
        &l,
        &map,
        &["row 1", "\"boom_u_a\"", "the first value is missing"],
    );
    // A command beyond [-1, 1] (a percent column read as a fraction).
    let mut l = lines.clone();
    set_cell(&mut l, 30, "arm_u_b", "35");
    replay_err(
        &d,
        "percent",
        &l,
        &map,
        &["row 30", "\"arm_u_b\"", "outside [-1, 1]", "\"%\""],
    );
    // A short run of missing commands is held, and said.
    let mut l = lines.clone();
    for r in 10..13 {
        set_cell(&mut l, r, "boom_u_b", "nan");
    }
    let csv = d.join("short-nan.csv");
    std::fs::write(&csv, l.join("\n") + "\n").unwrap();
    let m = d.join("short-nan.map.toml");
    std::fs::write(&m, &map).unwrap();
    let out = ok(&[
        "replay",
        csv.to_str().unwrap(),
        "--map",
        m.to_str().unwrap(),
        "--set",
        "duration=0.5",
        "--set",
        "snapshots.times=[]",
    ]);
    assert!(
        out.contains("joints.boom.u_b (\"boom_u_b\"): 3 missing values held"),
        "{out}"
    );
}
