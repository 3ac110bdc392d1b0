//! `imstwin export` on a fresh 3 s run: every channel becomes a Parquet and
//! a CSV table that pyarrow, pandas (and polars, when installed) read, with
//! one row per message, the MCAP's log times and the messages' values
//! (tests/check_export.py reads the MCAP with the independent `mcap`
//! package). Bad input exits 2 naming the file or the allowed formats.
//!
//! Needs `python3 -m pip install mcap pyarrow pandas` (as .ci/run does);
//! the test FAILS with that command when they are missing.

mod common;

use std::process::Command;

#[test]
fn export_tables_read_back_in_pandas_with_the_mcap_values() {
    let mcap = common::run_to_mcap("export", "flat-ground.toml", "2", "[1.0]");
    let dir = mcap.parent().unwrap().to_path_buf();
    let pq = dir.join("parquet");
    let csv = dir.join("csv");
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
    let probe = Command::new("python3")
        .args(["-c", "import mcap, pyarrow, pandas"])
        .output()
        .expect("python3 must be installed");
    assert!(
        probe.status.success(),
        "pyarrow/pandas/mcap missing: run `python3 -m pip install mcap pyarrow pandas`\n{}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let out = Command::new("python3")
        .arg(common::root().join("tests/check_export.py"))
        .args([&mcap, &pq, &csv])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("export OK"),
        "check_export.py:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Joint angles in degrees are a typed, unit-suffixed column.
    assert!(text.contains("/control/boom"), "{text}");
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
