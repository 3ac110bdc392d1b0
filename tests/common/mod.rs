//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shipped excavator's actuated joints (mjcf/excavator.xml), in its
/// order: tests of that machine name them; the library reads them from the MJCF.
pub const JOINTS: [&str; 3] = ["boom", "arm", "bucket"];

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join(name)
}

/// A fresh folder under the system temp dir for one test.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("imstwin-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn imstwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_imstwin"))
}

/// Run the CLI with `args`; returns (exit code, stdout, stderr).
pub fn run_cli(args: &[&str]) -> (i32, String, String) {
    let o: Output = imstwin().args(args).output().expect("imstwin runs");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Write a scenario file with `body` in `dir` and return its path. The MJCF
/// path is made absolute so the file can live anywhere.
pub fn write_scenario(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p
}

/// The shipped scene as an absolute path string for scenario files.
pub fn scene_path() -> String {
    root().join("mjcf/scene.xml").display().to_string()
}

/// Whether python3 with the `mcap` package is available.
pub fn python_mcap() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Run a shipped scenario in-process (no MCAP) and return its metrics;
/// `controller` overrides the scenario's. Panics if the run stops early.
pub fn run_metrics(name: &str, set: &[&str], controller: Option<&str>) -> imstwin::sim::Metrics {
    use imstwin::app::{load_model, load_scenario, run_loaded, RunOptions};
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let loaded = load_scenario(&scenario(name), &set, controller).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let out = run_loaded(
        &model,
        &loaded,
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
    assert!(out.stopped.is_none(), "{name}: {:?}", out.stopped);
    out.metrics
}

/// `imstwin run SCENARIO --out DIR/FILE --quiet` with `duration` [s] and
/// the snapshot `times` (TOML array text, e.g. "[]" or "[1.0]"); asserts a
/// clean exit and returns the MCAP's path.
pub fn run_to_mcap(tag: &str, name: &str, duration: &str, times: &str) -> PathBuf {
    let dir = temp_dir(tag);
    let mcap = dir.join(format!("{tag}.mcap"));
    let (code, _, err) = run_cli(&[
        "run",
        scenario(name).to_str().unwrap(),
        "--out",
        mcap.to_str().unwrap(),
        "--quiet",
        "--set",
        &format!("duration={duration}"),
        "--set",
        &format!("snapshots.times={times}"),
    ]);
    assert_eq!(code, 0, "{err}");
    mcap
}
