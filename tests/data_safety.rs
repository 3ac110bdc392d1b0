//! Issue 13, lost data and strict input: outputs never clobber inputs, one
//! writer per output, write failures keep what can be kept and say so,
//! sweeps stream and merge, stdout/stderr failures never panic, exit codes
//! and messages as `docs/errors.md` promises.

mod common;

use common::{imstwin, run_cli, scenario, temp_dir};
use imstwin::log::{McapLog, McapSink};
use std::collections::BTreeMap;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A copy of the shipped MJCF and flat-ground scenario in `dir` (so the
/// tests can name, overwrite or break them), with `duration` seconds and no
/// snapshots.
fn local_scenario(dir: &Path, duration: f64) -> (PathBuf, PathBuf) {
    let mjcf_dir = dir.join("mjcf");
    std::fs::create_dir_all(&mjcf_dir).unwrap();
    for f in ["scene.xml", "excavator.xml"] {
        std::fs::copy(common::root().join("mjcf").join(f), mjcf_dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(scenario("flat-ground.toml")).unwrap();
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("duration") {
                format!("duration = {duration}")
            } else if l.starts_with("mjcf") {
                "mjcf = \"mjcf/scene.xml\"".to_string()
            } else if l.starts_with("times") {
                "times = []".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let sc = dir.join("flat.toml");
    std::fs::write(&sc, text).unwrap();
    (sc, mjcf_dir.join("scene.xml"))
}

#[test]
fn outputs_that_are_inputs_or_each_other_are_refused() {
    let dir = temp_dir("clobber");
    let (sc, mjcf) = local_scenario(&dir, 0.2);
    let sc_before = std::fs::read(&sc).unwrap();
    let mjcf_before = std::fs::read(&mjcf).unwrap();
    let same = dir.join("same.out");
    // --out = --metrics (also through another spelling of the same path).
    let other_spelling = dir.join("mjcf/../same.out");
    let (code, _, err) = run_cli(&[
        "run",
        &s(&sc),
        "--out",
        &s(&same),
        "--metrics",
        &s(&other_spelling),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--out") && err.contains("--metrics"), "{err}");
    assert!(!same.exists());
    // --out = the scenario; --metrics = the MJCF.
    let (code, _, err) = run_cli(&["run", &s(&sc), "--out", &s(&sc)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("scenario") && err.contains(&s(&sc)), "{err}");
    let (code, _, err) = run_cli(&[
        "run",
        &s(&sc),
        "--metrics",
        &s(&dir.join("mjcf/./scene.xml")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("MJCF"), "{err}");
    // compare: the scenario is one of the files compare writes.
    let cdir = dir.join("cmp");
    std::fs::create_dir_all(&cdir).unwrap();
    let inside = cdir.join("metrics.json");
    std::fs::copy(&sc, &inside).unwrap();
    let (code, _, err) = run_cli(&[
        "compare",
        &s(&inside),
        "--controllers",
        "pid",
        "--out-dir",
        &s(&cdir),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("metrics.json"), "{err}");
    // sweep: --out is the scenario.
    let (code, _, err) = run_cli(&["sweep", &s(&sc), "--runs", "1", "--out", &s(&sc)]);
    assert_eq!(code, 2, "{err}");
    // snapshot: --out is the MJCF.
    let (code, _, err) = run_cli(&["snapshot", "--out", &s(&mjcf), &s(&sc)]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(
        std::fs::read(&sc).unwrap(),
        sc_before,
        "the scenario was touched"
    );
    assert_eq!(
        std::fs::read(&mjcf).unwrap(),
        mjcf_before,
        "the MJCF was touched"
    );
}

/// Wait until `cond` holds (at most `secs`).
fn wait_for(secs: f64, mut cond: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn a_second_run_on_the_same_out_is_refused_naming_the_holder() {
    let dir = temp_dir("lock");
    let (sc, _) = local_scenario(&dir, 60.0);
    let out = dir.join("run.mcap");
    let lock = dir.join(".run.mcap.lock");
    let mut first = imstwin()
        .args(["run", &s(&sc), "--quiet", "--out", &s(&out)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    assert!(wait_for(20.0, || std::fs::read_to_string(&lock)
        .is_ok_and(|t| t.contains("pid"))));
    let (code, _, err) = run_cli(&[
        "run",
        &s(&sc),
        "--quiet",
        "--out",
        &s(&out),
        "--set",
        "duration=0.1",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("another imstwin run") && err.contains(&format!("pid {}", first.id())),
        "{err}"
    );
    // The first run is untouched by the attempt: stop it and read its log.
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc_kill(first.id() as i32, 15) }, 0);
    let st = first.wait().unwrap();
    assert_eq!(st.code(), Some(130));
    let bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished MCAP");
    assert!(summary.stats.unwrap().message_count > 0);
    assert!(!lock.exists(), "the lock file is removed at the end");
    assert!(!dir.join("run.mcap.partial").exists());
    // A stale lock file (a killed holder) does not block.
    std::fs::write(&lock, "pid 1: gone").unwrap();
    let (code, _, err) = run_cli(&[
        "run",
        &s(&sc),
        "--quiet",
        "--out",
        &s(&out),
        "--set",
        "duration=0.1",
    ]);
    assert_eq!(code, 0, "{err}");
}

/// A sink that accepts `limit` bytes and then fails like a full disk.
struct FailAfter {
    data: Arc<Mutex<Cursor<Vec<u8>>>>,
    limit: u64,
}

impl Write for FailAfter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut c = self.data.lock().unwrap();
        let pos = c.position();
        if pos + buf.len() as u64 > self.limit {
            return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
        }
        c.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
impl Seek for FailAfter {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.data.lock().unwrap().seek(to)
    }
}
impl McapSink for FailAfter {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[derive(serde::Serialize)]
struct Sample {
    t: f64,
    x: f64,
    label: String,
}

/// The MCAP writer against a device that fills up after N bytes: the error
/// names the file and the cause, nothing panics (also on drop), and every
/// chunk written before the failure reads back in order.
#[test]
fn mcap_writer_failing_after_n_bytes_keeps_its_finished_chunks() {
    for limit in [300_u64, 5_000, 200_000, 1_500_000] {
        let data = Arc::new(Mutex::new(Cursor::new(Vec::new())));
        let sink = FailAfter {
            data: data.clone(),
            limit,
        };
        let name = PathBuf::from("/fault/run.mcap");
        let mut written = 0_u64;
        let error = match McapLog::with_sink(Box::new(sink), &name, &BTreeMap::new()) {
            Err(e) => e.to_string(),
            Ok(mut log) => {
                let ch = log.channel("/x", "x", r#"{"type":"object"}"#).unwrap();
                let mut err = None;
                for k in 0..200_000_u64 {
                    let m = Sample {
                        t: k as f64 * 1e-3,
                        x: (k as f64).sin(),
                        label: format!("sample {k} of a long run"),
                    };
                    if let Err(e) = log.write(ch, k * 1_000_000, &m) {
                        err = Some(e.to_string());
                        break;
                    }
                    written += 1;
                }
                match err {
                    Some(e) => e,
                    None => log
                        .finish()
                        .err()
                        .map(|e| e.to_string())
                        .unwrap_or_default(),
                }
            }
        };
        assert!(
            error.contains("/fault/run.mcap") && error.contains("No space left"),
            "limit {limit}: {error}"
        );
        // What reached the device reads linearly up to the failure.
        let bytes = data.lock().unwrap().get_ref().clone();
        assert!(bytes.len() as u64 <= limit);
        let mut recovered = 0_u64;
        if let Ok(stream) = mcap::MessageStream::new_with_options(
            &bytes,
            mcap::read::Options::IgnoreEndMagic.into(),
        ) {
            for m in stream {
                match m {
                    Ok(m) => {
                        assert_eq!(m.log_time, recovered * 1_000_000, "in order");
                        recovered += 1;
                    }
                    Err(_) => break,
                }
            }
        }
        assert!(recovered <= written);
        if limit >= 1_500_000 {
            // At least the first full chunk (1 MiB of JSON) is recoverable.
            assert!(
                recovered > 1000,
                "limit {limit}: recovered {recovered} of {written}"
            );
        }
        println!("limit {limit} B: {written} written, {recovered} recovered; {error}");
    }
}

/// `ulimit -f`: the MCAP cannot grow past the limit. The run goes on without
/// its log, the metrics are written and marked failed with the reason,
/// stderr says where the data went, exit 1; the partial MCAP reads up to
/// its last finished chunk.
#[test]
fn a_file_size_limit_during_a_run_keeps_metrics_marked_and_the_partial_log() {
    let dir = temp_dir("ulimit");
    let (sc, _) = local_scenario(&dir, 20.0);
    let out = dir.join("run.mcap");
    let metrics = dir.join("m.json");
    // 600 KiB: room for the header, attachments and the first chunks, not
    // for 20 s of logging (about 1.5 MB).
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f 600; exec {} run {} --quiet --out {} --metrics {}",
            env!("CARGO_BIN_EXE_imstwin"),
            s(&sc),
            s(&out),
            s(&metrics)
        ))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let partial = dir.join("run.mcap.partial");
    assert!(
        err.contains(&s(&partial)) && err.contains(&s(&metrics)),
        "{err}"
    );
    assert!(
        !out.exists(),
        "an unfinished MCAP is never renamed onto --out"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let failure = m["failure"].as_str().unwrap();
    assert!(
        failure.contains("writing the MCAP failed") && failure.contains("run.mcap.partial"),
        "{failure}"
    );
    // The run went on to its end without the log.
    assert!(
        (m["duration_s"].as_f64().unwrap() - 20.0).abs() < 1e-6,
        "{m}"
    );
    let bytes = std::fs::read(&partial).unwrap();
    assert!(bytes.len() <= 600 * 1024);
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    let recovered = stream.take_while(|m| m.is_ok()).count();
    assert!(recovered > 100, "recovered {recovered} messages");
}

fn strip(line: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
    v["metrics"]["wall_s"] = 0.into();
    v["metrics"]["realtime_factor"] = 0.into();
    v
}

fn read_summary(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    v["wall_s"] = 0.into();
    v
}

const SWEEP_SET: [&str; 6] = [
    "--set",
    "sweep.payload_kg=[0.0, 300.0]",
    "--set",
    "machine.tolerances.valve_flow_rel=0.2",
    "--set",
    "sweep.noise_scale=[0.5, 2.0]",
];

#[test]
fn sweep_merge_gives_the_unsharded_lines_and_summary_and_refuses_bad_shards() {
    let dir = temp_dir("merge");
    let (sc, _) = local_scenario(&dir, 0.5);
    let sweep = |extra: &[&str], out: &Path| {
        let mut args = vec![
            "sweep".to_string(),
            s(&sc),
            "--runs".into(),
            "7".into(),
            "--out".into(),
            s(out),
        ];
        args.extend(extra.iter().map(|x| x.to_string()));
        args.extend(SWEEP_SET.iter().map(|x| x.to_string()));
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = run_cli(&a);
        assert_eq!(code, 0, "{err}");
    };
    let full = dir.join("full.jsonl");
    sweep(&["--jobs", "2"], &full);
    let mut parts = Vec::new();
    for k in 1..=3 {
        let p = dir.join(format!("part-{k}.jsonl"));
        sweep(&["--jobs", "1", "--shard", &format!("{k}/3")], &p);
        parts.push(s(&p));
    }
    let merged = dir.join("merged.jsonl");
    let mut args = vec!["sweep", "merge"];
    // Any order of the parts.
    args.extend([parts[2].as_str(), parts[0].as_str(), parts[1].as_str()]);
    let m = s(&merged);
    args.extend(["--out", m.as_str()]);
    let (code, _, err) = run_cli(&args);
    assert_eq!(code, 0, "{err}");
    let lines = |p: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(strip)
            .collect()
    };
    let full_lines = lines(&full);
    assert_eq!(full_lines.len(), 7);
    for (i, l) in full_lines.iter().enumerate() {
        assert_eq!(l["run"], i, "the unsharded file is in run order");
    }
    assert_eq!(lines(&merged), full_lines);
    let sf = read_summary(&dir.join("full.summary.json"));
    let sm = read_summary(&dir.join("merged.summary.json"));
    assert_eq!(sm, sf);
    assert_eq!(sf["runs"], 7);
    // Overlapping: shard 2 twice (and 3 missing).
    let (code, _, err) = run_cli(&[
        "sweep",
        "merge",
        &parts[0],
        &parts[1],
        &parts[1],
        "--out",
        &s(&dir.join("x.jsonl")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("overlapping"), "{err}");
    // Missing shard 3.
    let (code, _, err) = run_cli(&[
        "sweep",
        "merge",
        &parts[0],
        &parts[1],
        "--out",
        &s(&dir.join("x.jsonl")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("missing shard") && err.contains("3/3"),
        "{err}"
    );
    // A truncated shard.
    let text = std::fs::read_to_string(&parts[0]).unwrap();
    let cut = dir.join("cut.jsonl");
    std::fs::write(&cut, text.lines().next().unwrap().to_string() + "\n").unwrap();
    std::fs::copy(
        dir.join("part-1.summary.json"),
        dir.join("cut.summary.json"),
    )
    .unwrap();
    let (code, _, err) = run_cli(&[
        "sweep",
        "merge",
        &s(&cut),
        &parts[1],
        &parts[2],
        "--out",
        &s(&dir.join("x.jsonl")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("expected 3"), "{err}");
    assert!(!dir.join("x.jsonl").exists());
}

#[test]
fn sweep_streams_each_finished_run_so_a_sigkill_keeps_them() {
    let dir = temp_dir("stream");
    let (sc, _) = local_scenario(&dir, 1.0);
    let out = dir.join("s.jsonl");
    let partial = dir.join("s.jsonl.partial");
    let mut child = imstwin()
        .args([
            "sweep",
            &s(&sc),
            "--runs",
            "500",
            "--jobs",
            "1",
            "--out",
            &s(&out),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    assert!(
        wait_for(60.0, || std::fs::read_to_string(&partial)
            .is_ok_and(|t| t.lines().count() >= 3)),
        "no line streamed"
    );
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc_kill(child.id() as i32, 9) }, 0);
    child.wait().unwrap();
    let text = std::fs::read_to_string(&partial).unwrap();
    let n = text.lines().count();
    assert!((3..500).contains(&n), "{n}");
    for l in text.lines() {
        let v: serde_json::Value = serde_json::from_str(l).expect("every streamed line is whole");
        assert_eq!(v["metrics"]["interrupted"], false);
        assert!((v["metrics"]["duration_s"].as_f64().unwrap() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn sweep_bounds_and_outputs_are_checked_before_any_work() {
    let dir = temp_dir("bounds");
    let (sc, _) = local_scenario(&dir, 30.0);
    let out = s(&dir.join("s.jsonl"));
    let t0 = Instant::now();
    let (code, _, err) = run_cli(&[
        "sweep",
        &s(&sc),
        "--runs",
        "4",
        "--jobs",
        "100000",
        "--out",
        &out,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--jobs 100000: allowed range is [1, "),
        "{err}"
    );
    let (code, _, err) = run_cli(&[
        "sweep",
        &s(&sc),
        "--runs",
        "18446744073709551615",
        "--out",
        &out,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("allowed range is [1, 10000000]"), "{err}");
    // An unwritable --out: found at once, not after 4 x 30 s of runs.
    let (code, _, err) = run_cli(&[
        "sweep",
        &s(&sc),
        "--runs",
        "4",
        "--out",
        "/proc/imstwin/s.jsonl",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("/proc/imstwin"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(20),
        "work was done first"
    );
}

#[test]
fn a_sweep_whose_every_run_fails_exits_1() {
    let dir = temp_dir("allfail");
    // The configuration of tests/runs.rs's unstable run: a 5 ms step with a
    // stiff oil and tiny dead volumes blows the explicit coupling up.
    let body = format!(
        r#"duration = 1.0
[machine]
mjcf = "{}"
[machine.fluid]
oil_bulk_modulus_pa = 1.0e10
hose_bulk_modulus_pa = inf
air_fraction = 0.0
[machine.bucket.cylinder]
dead_volume_a_m3 = 1.0e-6
dead_volume_b_m3 = 1.0e-6
[sim]
physics_dt = 0.005
control_dt = 0.01
hydraulic_substep = 0.005
[controller]
kind = "open-loop"
[controller.open_loop.bucket]
port_a = [{{ kind = "step", t_s = 0.1, u = 1.0 }}]
port_b = [{{ kind = "step", t_s = 0.1, u = -1.0 }}]
"#,
        common::scene_path()
    );
    let sc = common::write_scenario(&dir, "unstable.toml", &body);
    let out = dir.join("s.jsonl");
    let (code, _, err) = run_cli(&[
        "sweep",
        &s(&sc),
        "--runs",
        "2",
        "--jobs",
        "1",
        "--out",
        &s(&out),
    ]);
    let text = std::fs::read_to_string(&out).unwrap_or_default();
    let failed = text
        .lines()
        .filter(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["metrics"]["failure"].is_string()
        })
        .count();
    assert_eq!(failed, 2, "the test needs runs that fail: {err}\n{text}");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("every run of the sweep failed"), "{err}");
}

#[test]
fn a_closed_or_full_stdout_never_panics_and_the_files_are_written() {
    let dir = temp_dir("pipe");
    let (sc, _) = local_scenario(&dir, 0.3);
    let cdir = dir.join("cmp");
    // `| head -0`: the reader is gone before the first line.
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "{} compare {} --controllers pid,open-loop --quiet --out-dir {} | head -c 0; echo ${{PIPESTATUS[0]}} >&2",
            env!("CARGO_BIN_EXE_imstwin"),
            s(&sc),
            s(&cdir)
        ))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim().lines().last(), Some("0"), "{err}");
    for f in ["metrics.json", "table.md", "pid.mcap", "open-loop.mcap"] {
        assert!(cdir.join(f).exists(), "{f} missing: {err}");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cdir.join("metrics.json")).unwrap()).unwrap();
    assert!(m.get("open-loop").is_some(), "later controllers ran");
    // stdout on a full device: an output error (exit 1), metrics written.
    let metrics = dir.join("m.json");
    let o = imstwin()
        .args(["run", &s(&sc), "--quiet", "--metrics", &s(&metrics)])
        .stdout(std::fs::File::create("/dev/full").unwrap())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("<stdout>") && err.contains("No space left"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(metrics.exists());
    // stderr closed too: still no panic, the exit code tells.
    let o = imstwin()
        .args(["run", &s(&dir.join("missing.toml"))])
        .stderr(std::fs::File::create("/dev/full").unwrap())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_non_utf8_scenario_path_runs() {
    use std::os::unix::ffi::OsStrExt;
    let dir = temp_dir("utf8");
    let (sc, _) = local_scenario(&dir, 0.2);
    let weird = dir.join(std::ffi::OsStr::from_bytes(b"flat-\xff\xfe.toml"));
    std::fs::copy(&sc, &weird).unwrap();
    let o = imstwin()
        .arg("run")
        .arg(&weird)
        .args(["--quiet", "--out"])
        .arg(dir.join("r.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let o = imstwin()
        .arg("compare")
        .arg(&weird)
        .args(["--controllers", "pid", "--quiet", "--out-dir"])
        .arg(dir.join("cmp"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
}

/// The scenario in `dir` pointed at a copy of the MJCF edited by `edit`.
fn with_mjcf(dir: &Path, edit: impl Fn(String) -> String) -> (PathBuf, PathBuf) {
    let (sc, scene) = local_scenario(dir, 0.2);
    let ex = scene.with_file_name("excavator.xml");
    let text = std::fs::read_to_string(&ex).unwrap();
    std::fs::write(&ex, edit(text)).unwrap();
    (sc, ex)
}

#[test]
fn mjcf_problems_exit_2_naming_the_file() {
    // A missing name the twin needs: the payload body, a joint, a site.
    for (i, (from, to)) in [
        ("name=\"payload\"", "name=\"payload_x\""),
        ("joint name=\"arm\"", "joint name=\"arm_x\""),
        ("name=\"bucket_tip\"", "name=\"bucket_tipx\""),
    ]
    .into_iter()
    .enumerate()
    {
        let dir = temp_dir(&format!("mjcfname-{i}"));
        let (sc, _) = with_mjcf(&dir, |t| {
            assert!(t.contains(from), "the MJCF has {from}");
            t.replace(from, to)
        });
        for cmd in ["check", "run"] {
            let (code, _, err) = run_cli(&[cmd, &s(&sc)]);
            assert_eq!(code, 2, "{cmd} {from}: {err}");
            assert!(err.contains("scene.xml"), "{cmd} {from}: {err}");
            if from.starts_with("joint") {
                // The cylinder left without its joint, by both names.
                assert!(
                    err.contains("'arm_cyl'") && err.contains("joint named 'arm'"),
                    "{cmd} {from}: {err}"
                );
            }
        }
    }
    // An unlimited cylinder tendon.
    let dir = temp_dir("mjcf-unlimited");
    let (sc, _) = with_mjcf(&dir, |t| {
        assert!(t.contains("spatial name=\"arm_cyl\""));
        t.replace(
            "spatial name=\"arm_cyl\"",
            "spatial name=\"arm_cyl\" limited=\"false\"",
        )
    });
    let (code, _, err) = run_cli(&["check", &s(&sc)]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("arm_cyl") && err.contains("unlimited"),
        "{err}"
    );
    assert!(!err.contains("-45.00 .. -45.00"), "{err}");
    // A truncated MJCF: the file and MuJoCo's words.
    let dir = temp_dir("mjcf-trunc");
    let (sc, ex) = with_mjcf(&dir, |t| t[..t.len() / 2].to_string());
    let (code, _, err) = run_cli(&["run", &s(&sc)]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(&s(&ex)) || err.contains("excavator.xml"),
        "{err}"
    );
    assert!(
        err.contains("XML") && err.contains("Line number"),
        "what MuJoCo said: {err}"
    );
}

#[test]
fn snapshot_size_camera_and_duplicate_controllers_exit_2() {
    let dir = temp_dir("snapargs");
    let (sc, _) = local_scenario(&dir, 0.2);
    let png = s(&dir.join("x.png"));
    let (code, _, err) = run_cli(&["snapshot", &s(&sc), "--out", &png, "--width", "5000"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--width 5000") && err.contains("1280x960"),
        "{err}"
    );
    let (code, _, err) = run_cli(&["snapshot", &s(&sc), "--out", &png, "--camera", "nope"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--camera nope") && err.contains("overview"),
        "{err}"
    );
    assert!(!dir.join("x.png").exists());
    // A missing snapshot camera is an error in check and run.
    for cmd in ["check", "run"] {
        let (code, _, err) = run_cli(&[
            cmd,
            &s(&sc),
            "--set",
            "snapshots.camera=\"nope\"",
            "--set",
            "snapshots.times=[0.1]",
        ]);
        assert_eq!(code, 2, "{cmd}: {err}");
        assert!(
            err.contains("snapshots.camera") && err.contains("nope"),
            "{cmd}: {err}"
        );
    }
    let (code, _, err) = run_cli(&[
        "compare",
        &s(&sc),
        "--controllers",
        "pid,pid",
        "--out-dir",
        &s(&dir.join("c")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("pid is named twice"), "{err}");
    assert!(!dir.join("c").exists());
}

#[test]
fn the_printed_mcap_message_count_is_the_files() {
    let dir = temp_dir("count");
    let (sc, _) = local_scenario(&dir, 0.5);
    let out = dir.join("r.mcap");
    let (code, stdout, err) = run_cli(&[
        "run",
        &s(&sc),
        "--quiet",
        "--out",
        &s(&out),
        "--set",
        "snapshots.times=[0.2]",
    ]);
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&out).unwrap();
    // Counted one by one, independently of the statistics record.
    let counted = mcap::MessageStream::new(&bytes).unwrap().count();
    assert!(
        stdout.contains(&format!("({counted} messages)")),
        "file has {counted}: {stdout}"
    );
}

#[test]
fn defaults_do_not_point_into_the_build_tree() {
    let dir = temp_dir("defaults");
    // The binary copied away from the checkout, run from an empty folder.
    let bin = dir.join("bin/imstwin");
    std::fs::create_dir_all(bin.parent().unwrap()).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_imstwin"), &bin).unwrap();
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let run = |args: &[&str], home: Option<&Path>| {
        let mut c = std::process::Command::new(&bin);
        c.args(args).current_dir(&empty).env_remove("IMSTWIN_HOME");
        if let Some(h) = home {
            c.env("IMSTWIN_HOME", h);
        }
        c.output().unwrap()
    };
    for args in [
        &["snapshot", "--out", "x.png"][..],
        &["bench", "--reps", "1"][..],
    ] {
        let o = run(args, None);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("IMSTWIN_HOME") && !err.contains(env!("CARGO_MANIFEST_DIR")),
            "{err}"
        );
    }
    // With IMSTWIN_HOME the shipped scene is found.
    let o = run(
        &[
            "snapshot", "--out", "x.png", "--width", "64", "--height", "48",
        ],
        Some(&common::root()),
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(empty.join("x.png").exists());
}
