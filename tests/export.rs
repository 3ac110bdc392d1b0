//! `imstwin export` on fresh short runs in every encoding: every channel
//! becomes Parquet and CSV tables that pyarrow, pandas and polars read, with
//! one row per message (or per element of an array of objects), the MCAP's
//! log times and the decoded messages' values bit for bit
//! (tests/check_export.py reads the MCAP with the independent `mcap`
//! package and its protobuf and ROS 2 decoders). An exported run replays
//! bit for bit from its Parquet. Bad input exits 2 naming the file or the
//! allowed formats.
//!
//! Needs tests/requirements.txt (mcap, mcap-protobuf-support,
//! mcap-ros2-support, pyarrow, pandas, polars).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// `imstwin run` of 2 s of flat ground with `controller` in `encoding`.
fn run(tag: &str, encoding: &str, controller: &str) -> PathBuf {
    let dir = common::temp_dir(tag);
    let mcap = dir.join(format!("{tag}.mcap"));
    let (code, _, err) = common::run_cli(&[
        "run",
        common::scenario("flat-ground.toml").to_str().unwrap(),
        "--out",
        mcap.to_str().unwrap(),
        "--quiet",
        "--controller",
        controller,
        "--encoding",
        encoding,
        "--set",
        "duration=2",
        "--set",
        "snapshots.times=[1.0]",
    ]);
    assert_eq!(code, 0, "{err}");
    mcap
}

fn export(mcap: &Path) -> (PathBuf, PathBuf) {
    let dir = mcap.parent().unwrap().to_path_buf();
    let (pq, csv) = (dir.join("parquet"), dir.join("csv"));
    for (format, out) in [("parquet", &pq), ("csv", &csv)] {
        let (code, stdout, err) = common::run_cli(&[
            "export",
            mcap.to_str().unwrap(),
            "--format",
            format,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "export --format {format} failed: {err}");
        assert!(
            stdout.contains("control.boom."),
            "lists its tables: {stdout}"
        );
    }
    (pq, csv)
}

fn check(mcap: &Path, pq: &Path, csv: &Path, extra: &[&str]) -> String {
    let out = Command::new("python3")
        .arg(common::root().join("tests/check_export.py"))
        .args([mcap, pq, csv])
        .args(extra)
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success() && text.contains("export OK"),
        "check_export.py {}:\n{text}\n{}",
        mcap.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

#[test]
fn every_encoding_exports_the_decoded_values_bit_for_bit() {
    for (encoding, controller) in [("protobuf", "c1"), ("json", "pid"), ("ros2", "c1")] {
        let mcap = run(&format!("export-{encoding}"), encoding, controller);
        let (pq, csv) = export(&mcap);
        let extra: &[&str] = if controller == "pid" {
            &["--no-funnel"]
        } else {
            &[]
        };
        let text = check(&mcap, &pq, &csv, extra);
        assert!(text.contains("/control/boom"), "{text}");
        println!("{encoding}:\n{text}");
    }
}

/// The valve commands of `control.<joint>.parquet`, per control tick.
fn commands(pq: &Path, joint: &str) -> Vec<(i64, f64, f64)> {
    use arrow_array::{Array, Float64Array, Int64Array};
    let file = std::fs::File::open(pq.join(format!("control.{joint}.parquet"))).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut out = Vec::new();
    for batch in reader {
        let b = batch.unwrap();
        let col = |n: &str| {
            b.column_by_name(n)
                .unwrap_or_else(|| panic!("column {n}"))
                .clone()
        };
        let t = col("log_time_ns");
        let t = t.as_any().downcast_ref::<Int64Array>().unwrap();
        let (ua, ub) = (col("u_a"), col("u_b"));
        let ua = ua.as_any().downcast_ref::<Float64Array>().unwrap();
        let ub = ub.as_any().downcast_ref::<Float64Array>().unwrap();
        for i in 0..b.num_rows() {
            assert!(!ua.is_null(i));
            out.push((t.value(i), ua.value(i), ub.value(i)));
        }
    }
    out
}

#[test]
fn an_exported_run_replays_bit_for_bit_from_its_parquet() {
    use imstwin::app::{load_model, load_scenario};
    use imstwin::control::{Command, Telemetry};
    use imstwin::sim::Twin;
    let mcap = run("export-replay", "protobuf", "c1");
    let dir = mcap.parent().unwrap();
    let pq = dir.join("parquet");
    export(&mcap);
    // The run's metrics, from the MCAP's attachment.
    let bytes = std::fs::read(&mcap).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let metrics = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(&bytes, i).unwrap())
        .find(|a| a.name == "metrics.json")
        .unwrap();
    let want: serde_json::Value = serde_json::from_slice(&metrics.data).unwrap();
    // The commands at every tick (100 Hz log = the control rate).
    let set = vec![
        "duration=2".to_string(),
        "snapshots.times=[1.0]".to_string(),
    ];
    let loaded = load_scenario(&common::scenario("flat-ground.toml"), &set, Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "flat-ground.toml").unwrap();
    let names: Vec<String> = twin.machine_info().joint_names.clone();
    let cmds: Vec<Vec<(i64, f64, f64)>> = names.iter().map(|j| commands(&pq, j)).collect();
    let dt_ns = (loaded.scenario.sim.control_dt * 1e9).round() as i64;
    let steps = (loaded.scenario.duration / loaded.scenario.sim.physics_dt).round() as u64;
    let mut tick = 0usize;
    while twin.step_index() < steps {
        if twin.tick_next() {
            twin.begin_tick().unwrap();
            let c: Vec<Command> = cmds
                .iter()
                .map(|cj| {
                    let (t, u_a, u_b) = cj[tick];
                    assert_eq!(t, tick as i64 * dt_ns, "one row per tick");
                    Command { u_a, u_b }
                })
                .collect();
            twin.apply_commands(&c, &vec![Telemetry::default(); c.len()])
                .unwrap();
            tick += 1;
        } else {
            twin.step().unwrap();
        }
    }
    let got = serde_json::to_value(twin.metrics("flat-ground", 0.0)).unwrap();
    // C1's own telemetry (funnel counts, saturation) is not replayed.
    let strip = |mut v: serde_json::Value| {
        for k in [
            "wall_s",
            "realtime_factor",
            "controller",
            "failure",
            "interrupted",
        ] {
            v.as_object_mut().unwrap().remove(k);
        }
        for jm in v["joints"].as_object_mut().unwrap().values_mut() {
            for k in [
                "funnel_violations",
                "saturated_time_s",
                "saturated_violations",
            ] {
                jm.as_object_mut().unwrap().remove(k);
            }
        }
        v
    };
    let (got, want) = (strip(got), strip(want));
    assert!(want["joints"]["boom"]["mae_deg"].as_f64().unwrap() > 0.0);
    assert_eq!(
        got["joints"], want["joints"],
        "tracking replayed bit for bit"
    );
    assert_eq!(got["energy"], want["energy"], "energy replayed bit for bit");
    assert_eq!(got["actuators"], want["actuators"]);
}

#[test]
fn export_refuses_bad_input_with_exit_code_2() {
    let dir = common::temp_dir("export-bad");
    let missing = dir.join("missing.mcap");
    let (code, _, err) = common::run_cli(&[
        "export",
        missing.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing.mcap"), "names the file: {err}");
    let not_mcap = dir.join("not.mcap");
    std::fs::write(&not_mcap, b"hello").unwrap();
    let (code, _, err) = common::run_cli(&[
        "export",
        not_mcap.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("not.mcap") && err.contains("not an MCAP"),
        "{err}"
    );
    let (code, _, err) = common::run_cli(&[
        "export",
        not_mcap.to_str().unwrap(),
        "--format",
        "xls",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("parquet, csv"),
        "names the allowed formats: {err}"
    );
}
