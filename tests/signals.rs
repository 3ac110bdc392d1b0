//! Issue 13: `run`, `compare`, `sweep`, `snapshot` and `bench` under SIGINT
//! and SIGTERM at a random moment: exit 130, and every output either
//! finished and marked interrupted or not written at all (never half).

mod common;

use common::{imstwin, scenario, temp_dir};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

const SIGINT: i32 = 2;
const SIGTERM: i32 = 15;

/// A small xorshift on a seed printed by the test (rerun a failure with
/// IMSTWIN_SIGNAL_SEED=...).
struct Rng(u64);
impl Rng {
    fn new() -> Rng {
        let seed = std::env::var("IMSTWIN_SIGNAL_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .unwrap()
                    .as_nanos() as u64
                    | 1
            });
        println!("IMSTWIN_SIGNAL_SEED={seed}");
        Rng(seed)
    }
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Start `args`, signal it after `after_s`, return (code, stderr).
fn interrupt(args: &[String], sig: i32, after_s: f64) -> (Option<i32>, String) {
    let child = imstwin()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs_f64(after_s));
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc_kill(child.id() as i32, sig) }, 0);
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn no_partials(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            !name.ends_with(".partial") && !name.ends_with(".lock") && !name.ends_with(".sorting"),
            "{name} left in {}",
            dir.display()
        );
    }
}

fn last_log_line(mcap: &Path) -> String {
    let bytes = std::fs::read(mcap).unwrap();
    mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished MCAP (summary present)");
    let mut last = String::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/log" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            last = v["message"].as_str().unwrap_or_default().to_string();
        }
    }
    last
}

#[test]
fn every_command_under_sigint_and_sigterm_exits_130_with_finished_marked_outputs() {
    let mut rng = Rng::new();
    let flat = s(&scenario("flat-ground.toml"));
    let no_shots = ["--set".to_string(), "snapshots.times=[]".to_string()];
    for (sig, name) in [(SIGINT, "int"), (SIGTERM, "term")] {
        let dir = temp_dir(&format!("signals-{name}"));

        // run: the MCAP finished with its closing line, metrics marked.
        let mcap = dir.join("run.mcap");
        let metrics = dir.join("run.json");
        let mut args: Vec<String> = [
            "run",
            &flat,
            "--quiet",
            "--out",
            &s(&mcap),
            "--metrics",
            &s(&metrics),
        ]
        .map(String::from)
        .to_vec();
        args.extend(no_shots.clone());
        // 1200 s simulated: ~19 s wall at the lean model's ~64x real time
        // (flat ground, c1, this machine), so the signal at <= 1.5 s always
        // lands inside the work; the run stops there, so the test stays short.
        args.extend(["--set".into(), "duration=1200".into()]);
        let t = rng.uniform(0.3, 1.5);
        let (code, err) = interrupt(&args, sig, t);
        assert_eq!(code, Some(130), "run after {t:.2} s: {err}");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
        assert_eq!(m["interrupted"], true);
        assert!(last_log_line(&mcap).contains("INTERRUPTED"));

        // compare: metrics.json with the interrupted run, table written.
        let cdir = dir.join("cmp");
        let mut args: Vec<String> = [
            "compare",
            &flat,
            "--controllers",
            "pid,c1",
            "--quiet",
            "--out-dir",
            &s(&cdir),
        ]
        .map(String::from)
        .to_vec();
        args.extend(no_shots.clone());
        // 1200 s simulated: ~19 s wall at the lean model's ~64x real time
        // (flat ground, c1, this machine), so the signal at <= 1.5 s always
        // lands inside the work; the run stops there, so the test stays short.
        args.extend(["--set".into(), "duration=1200".into()]);
        let t = rng.uniform(0.3, 1.5);
        let (code, err) = interrupt(&args, sig, t);
        assert_eq!(code, Some(130), "compare after {t:.2} s: {err}");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cdir.join("metrics.json")).unwrap())
                .unwrap();
        assert_eq!(m["pid"]["interrupted"], true, "{m}");
        assert!(cdir.join("table.md").exists());
        assert!(last_log_line(&cdir.join("pid.mcap")).contains("INTERRUPTED"));
        no_partials(&cdir);

        // sweep: only finished runs, in run order, summary marked; the
        // message counts runs instead of a meaningless "t = 0.000 s".
        let out = dir.join("s.jsonl");
        let mut args: Vec<String> = [
            "sweep",
            &flat,
            // 1000 one-second runs on 2 jobs: > 8 s of work at 64x real
            // time, past the latest signal (2 s).
            "--runs",
            "1000",
            "--jobs",
            "2",
            "--out",
            &s(&out),
        ]
        .map(String::from)
        .to_vec();
        args.extend(no_shots.clone());
        args.extend(["--set".into(), "duration=1.0".into()]);
        let t = rng.uniform(0.3, 2.0);
        let (code, err) = interrupt(&args, sig, t);
        assert_eq!(code, Some(130), "sweep after {t:.2} s: {err}");
        assert!(!err.contains("t = 0.000"), "{err}");
        assert!(err.contains("runs finished and written to"), "{err}");
        let text = std::fs::read_to_string(&out).unwrap();
        let mut prev = None;
        for l in text.lines() {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            assert_eq!(v["metrics"]["interrupted"], false);
            let run = v["run"].as_u64().unwrap();
            assert!(prev.is_none_or(|p| p < run), "run order");
            prev = Some(run);
        }
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("s.summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["interrupted"], true);
        assert_eq!(summary["runs"], text.lines().count());

        // snapshot far into a long run: nothing written, no partial file.
        let png = dir.join("snap.png");
        let args: Vec<String> = [
            "snapshot",
            &flat,
            "--out",
            &s(&png),
            "--time",
            "590",
            "--set",
            "duration=600",
            "--set",
            "snapshots.times=[]",
        ]
        .map(String::from)
        .to_vec();
        let t = rng.uniform(0.3, 1.5);
        let (code, err) = interrupt(&args, sig, t);
        assert_eq!(code, Some(130), "snapshot after {t:.2} s: {err}");
        assert!(err.contains("snapshot stopped at t = "), "{err}");
        assert!(!png.exists());

        // bench: stops, prints nothing, leaves no temporary MCAP.
        let t = rng.uniform(0.3, 1.5);
        let (code, err) = interrupt(&["bench".into(), "--reps".into(), "30".into()], sig, t);
        assert_eq!(code, Some(130), "bench after {t:.2} s: {err}");
        assert!(err.contains("bench stopped"), "{err}");
        no_partials(&dir);
    }
}
