//! The fuzz driver: generated scenarios, overrides, special files and
//! mixed shards through `check`, short runs and the command line, with
//! three properties checked on every case:
//! - no panic (in process: caught; on the command line: no panic message,
//!   an exit code of 0, 1, 2 or 130 only);
//! - no non-finite number in metrics reported as success (every number of
//!   a run that ends without a failure is finite);
//! - no input modified (every input file keeps its bytes, every special
//!   file its kind and target; nothing appears but the command's outputs).
//!
//! `IMSTWIN_FUZZ_CASES=N` sets the number of cases (default 300, a few
//! seconds to a minute; the full run of 10,000 is in docs/data-safety.md),
//! `IMSTWIN_FUZZ_SEED` the seed. About 80 % of the cases run in process
//! (parse, check against the model, a run of at most 0.2 s), 20 % on the
//! command line (outputs aimed at inputs, folders, FIFOs, devices and
//! links; one case in 50 a sweep of three shards of mixed settings and
//! their merge).

mod common;

use common::{root, scenario, temp_dir};
use imstwin::app::{check_model, load_model, load_scenario, run_loaded, RunOptions};
use imstwin::mujoco::Model;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::Read;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

extern "C" {
    #[link_name = "mkfifo"]
    fn libc_mkfifo(path: *const std::ffi::c_char, mode: u32) -> i32;
    #[link_name = "mknod"]
    fn libc_mknod(path: *const std::ffi::c_char, mode: u32, dev: u64) -> i32;
}

fn cstr(p: &Path) -> std::ffi::CString {
    std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap()
}

#[derive(Default, Debug)]
struct Tally {
    cases: usize,
    in_process: usize,
    cli: usize,
    shard_mixes: usize,
    accepted: usize,
    rejected: usize,
    runs_ok: usize,
    runs_failed: usize,
    exit: BTreeMap<i32, usize>,
}

/// Every shipped scenario's text with its MJCF made absolute.
fn shipped() -> Vec<(String, String)> {
    let mut v = Vec::new();
    for dir in [root().join("scenarios"), root().join("scenarios/paper")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let text = std::fs::read_to_string(&p).unwrap();
                let abs = root().join("mjcf/scene.xml").display().to_string();
                let text: String = text
                    .lines()
                    .map(|l| {
                        if l.trim_start().starts_with("mjcf") {
                            format!("mjcf = \"{abs}\"")
                        } else {
                            l.to_string()
                        }
                    })
                    .collect::<Vec<_>>()
                    .join("\n");
                v.push((p.file_name().unwrap().to_string_lossy().into_owned(), text));
            }
        }
    }
    v.sort();
    v
}

/// A value a mutation puts somewhere: magnitudes of every size, special
/// floats, other types, tables and arrays.
fn value(rng: &mut ChaCha8Rng) -> String {
    let specials = [
        "1e300",
        "-1e300",
        "1e-300",
        "-1e-300",
        "5e-324",
        "1.7976931348623157e308",
        "nan",
        "inf",
        "-inf",
        "0",
        "0.0",
        "-1",
        "\"x\"",
        "true",
        "[]",
        "{}",
        "[0.095]",
        "[1, 2, 3]",
        "{ a = 1 }",
        "\"auto\"",
        "18446744073709551615",
        "-9223372036854775808",
    ];
    match rng.random_range(0..4) {
        0 => specials[rng.random_range(0..specials.len())].to_string(),
        1 => format!(
            "{}{}e{}",
            if rng.random_bool(0.2) { "-" } else { "" },
            rng.random_range(1..10),
            rng.random_range(-320..320)
        ),
        2 => format!("{}", rng.random_range(-1e6..1e6_f64)),
        _ => format!("{:e}", rng.random_range(1e-9..1e9_f64)),
    }
}

/// The numeric leaves (with their values) and tables of a resolved
/// scenario, as override keys.
fn keys_of(text: &str) -> (Vec<(String, f64)>, Vec<String>) {
    let Ok(sc) = imstwin::scenario::parse(text, "f.toml", &[]) else {
        return (Vec::new(), Vec::new());
    };
    let nums = imstwin::numbers::numbers(&sc)
        .into_iter()
        .filter(|f| !f.path.iter().any(|p| p.starts_with('[')))
        .map(|f| (f.path.join("."), f.value))
        .collect();
    let mut tables = Vec::new();
    fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            if let toml::Value::Table(sub) = v {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push(p.clone());
                walk(sub, &p, out);
            }
        }
    }
    walk(
        &imstwin::scenario::to_table(&sc, "f.toml").unwrap(),
        "",
        &mut tables,
    );
    (nums, tables)
}

/// Per base scenario: its numeric keys with their values, its tables.
type BaseKeys = (Vec<(String, f64)>, Vec<String>);

/// A generated scenario text and overrides.
fn generate(
    rng: &mut ChaCha8Rng,
    bases: &[(String, String)],
    keys: &[BaseKeys],
) -> (String, Vec<String>) {
    let b = rng.random_range(0..bases.len());
    let (_, base) = &bases[b];
    let (nums, tables) = &keys[b];
    let mut text = base.clone();
    let mut sets = Vec::new();
    for _ in 0..rng.random_range(1..4) {
        match rng.random_range(0..8) {
            0 | 1 if !nums.is_empty() => {
                let (k, _) = &nums[rng.random_range(0..nums.len())];
                sets.push(format!("{k}={}", value(rng)));
            }
            // A plausible value: the key's own scaled by up to 100 either
            // way (most stay in range: odd machines that run).
            5 | 6 if !nums.is_empty() => {
                let (k, v) = &nums[rng.random_range(0..nums.len())];
                let x = v * 10f64.powf(rng.random_range(-2.0..2.0));
                let x = if v.fract() == 0.0 && v.abs() < 1e6 {
                    x.round()
                } else {
                    x
                };
                if v.fract() == 0.0 && v.abs() < 1e6 {
                    sets.push(format!("{k}={}", x as i64));
                } else {
                    sets.push(format!("{k}={x:e}"));
                }
            }
            2 if !tables.is_empty() => {
                let k = &tables[rng.random_range(0..tables.len())];
                sets.push(format!("{k}={}", value(rng)));
            }
            3 => {
                // A line of the file with another value.
                let lines: Vec<&str> = text.lines().collect();
                let k = rng.random_range(0..lines.len());
                let v = value(rng);
                text = lines
                    .iter()
                    .enumerate()
                    .map(|(i, l)| match (i == k, l.split_once('=')) {
                        (true, Some((key, _))) if !key.contains("mjcf") => format!("{key}= {v}"),
                        _ => l.to_string(),
                    })
                    .collect::<Vec<_>>()
                    .join("\n");
            }
            4 => {
                // A line dropped.
                let lines: Vec<&str> = text.lines().collect();
                let k = rng.random_range(0..lines.len());
                if !lines[k].contains("mjcf") {
                    text = lines
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| *i != k)
                        .map(|(_, l)| *l)
                        .collect::<Vec<_>>()
                        .join("\n");
                }
            }
            _ => {
                // A key that may not exist, or a path through a value.
                let words = [
                    "sim",
                    "machine",
                    "arm",
                    "cylinder",
                    "bore_m",
                    "x",
                    "valve",
                    "payload",
                    "nominal",
                    "controller",
                    "c1",
                    "boom",
                ];
                let n = rng.random_range(1..4);
                let k: Vec<&str> = (0..n)
                    .map(|_| words[rng.random_range(0..words.len())])
                    .collect();
                sets.push(format!("{}={}", k.join("."), value(rng)));
            }
        }
    }
    (text, sets)
}

fn opts() -> RunOptions<'static> {
    RunOptions {
        mcap: None,
        progress: false,
        stop: None,
        command_line: String::new(),
        trace: false,
        snapshots: false,
        log: Default::default(),
        realtime: false,
    }
}

/// One in-process case: parse, check against the model (every
/// controller, as `check` does), run at most 0.2 s.
fn in_process(
    dir: &Path,
    text: &str,
    sets: &[String],
    models: &mut BTreeMap<PathBuf, Option<Model>>,
    tally: &mut Tally,
) -> Result<(), String> {
    let file = dir.join("case.toml");
    std::fs::write(&file, text).unwrap();
    let loaded = match load_scenario(&file, sets, None) {
        Ok(l) => l,
        Err(e) => {
            let m = e.to_string();
            if !m.contains("case.toml") && !m.starts_with("--controller") {
                return Err(format!("an error that names no file: {m}"));
            }
            tally.rejected += 1;
            return Ok(());
        }
    };
    // Short: at most 0.2 s simulated (a new parse, so it is validated).
    let loaded = if loaded.scenario.duration > 0.2 {
        let mut s2 = sets.to_vec();
        s2.push("duration=0.2".into());
        s2.push("snapshots.times=[]".into());
        match load_scenario(&file, &s2, None) {
            Ok(l) => l,
            Err(_) => {
                tally.rejected += 1;
                return Ok(());
            }
        }
    } else {
        loaded
    };
    if imstwin::output::Inputs::of_run(&loaded).is_err() {
        tally.rejected += 1;
        return Ok(());
    }
    let model = models
        .entry(loaded.mjcf_path.clone())
        .or_insert_with(|| load_model(&loaded.mjcf_path).ok());
    let Some(model) = model.as_ref() else {
        tally.rejected += 1;
        return Ok(());
    };
    if check_model(model, &loaded).is_err() {
        tally.rejected += 1;
        return Ok(());
    }
    // As `check` does: every controller built, the scenario's own must build.
    if imstwin::app::check_controllers(model, &loaded).is_err() {
        tally.rejected += 1;
        return Ok(());
    }
    tally.accepted += 1;
    let out = match run_loaded(model, &loaded, &opts()) {
        Ok(o) => o,
        Err(_) => {
            tally.rejected += 1;
            return Ok(());
        }
    };
    let m = &out.metrics;
    match (&out.stopped, &m.failure) {
        (None, None) => {
            tally.runs_ok += 1;
            for f in imstwin::numbers::numbers(m) {
                if !f.value.is_finite() {
                    return Err(format!("success with {} = {}", f.key(), f.value));
                }
            }
        }
        (Some(_), Some(_)) => tally.runs_failed += 1,
        (s, f) => return Err(format!("stopped {s:?} but failure {f:?}")),
    }
    Ok(())
}

/// Kind and bytes (or link target) of every file under `dir`.
fn files(dir: &Path) -> BTreeMap<PathBuf, (String, Vec<u8>)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            let ft = m.file_type();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            let entry = if ft.is_dir() {
                stack.push(p.clone());
                ("dir".to_string(), Vec::new())
            } else if ft.is_symlink() {
                (
                    "link".into(),
                    std::fs::read_link(&p)
                        .unwrap()
                        .as_os_str()
                        .as_encoded_bytes()
                        .to_vec(),
                )
            } else if ft.is_file() {
                ("file".into(), std::fs::read(&p).unwrap())
            } else if ft.is_fifo() {
                ("fifo".into(), Vec::new())
            } else if ft.is_char_device() {
                ("chardev".into(), Vec::new())
            } else {
                ("other".into(), Vec::new())
            };
            out.insert(rel, entry);
        }
    }
    out
}

/// The folder of one command-line case: the scenario and MJCF, and the
/// special files outputs are aimed at.
fn cli_dir(dir: &Path) {
    let mjcf = dir.join("mjcf");
    std::fs::create_dir_all(&mjcf).unwrap();
    for f in ["scene.xml", "excavator.xml"] {
        std::fs::copy(root().join("mjcf").join(f), mjcf.join(f)).unwrap();
    }
    let text: String = std::fs::read_to_string(scenario("flat-ground.toml"))
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("duration") {
                "duration = 0.05".to_string()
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
    std::fs::write(dir.join("s.toml"), text).unwrap();
    std::fs::create_dir_all(dir.join("folder")).unwrap();
    std::fs::write(dir.join("old.out"), "an earlier output").unwrap();
    std::fs::hard_link(dir.join("s.toml"), dir.join("hard.toml")).unwrap();
    std::os::unix::fs::symlink("s.toml", dir.join("link-in.out")).unwrap();
    std::os::unix::fs::symlink("mjcf/excavator.xml", dir.join("link-mjcf.out")).unwrap();
    std::os::unix::fs::symlink("/etc/hostname", dir.join("link-out.out")).unwrap();
    std::os::unix::fs::symlink("gone", dir.join("dangling.out")).unwrap();
    // SAFETY: valid C strings.
    unsafe {
        libc_mkfifo(cstr(&dir.join("pipe.out")).as_ptr(), 0o644);
        libc_mknod(
            cstr(&dir.join("dev.out")).as_ptr(),
            0o020000 | 0o644,
            (1 << 8) | 3,
        );
    }
}

/// Targets an output may be aimed at: (path, may it be written: true for
/// a new or regular file of its own, a FIFO or a device).
const TARGETS: [(&str, bool); 14] = [
    ("new.out", true),
    ("sub/new.out", true),
    ("old.out", true),
    ("pipe.out", true),
    ("dev.out", true),
    ("/dev/null", true),
    ("folder", false),
    ("s.toml", false),
    ("hard.toml", false),
    ("mjcf/excavator.xml", false),
    ("link-in.out", false),
    ("link-mjcf.out", false),
    ("link-out.out", false),
    ("dangling.out", false),
];

/// One command-line case: a command with its outputs aimed at random
/// targets; checks exit codes and that nothing but the outputs changed.
fn cli_case(rng: &mut ChaCha8Rng, dir: &Path, tally: &mut Tally) -> Result<(), String> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    cli_dir(dir);
    let before = files(dir);
    // Without the right to make a device (not root), none is aimed at.
    let have_dev = dir.join("dev.out").exists();
    let pick = |rng: &mut ChaCha8Rng| loop {
        let t = TARGETS[rng.random_range(0..TARGETS.len())];
        if have_dev || t.0 != "dev.out" {
            break t;
        }
    };
    let (t1, ok1) = pick(rng);
    let (t2, ok2) = pick(rng);
    let mut outputs = vec![t1];
    let args: Vec<String> = match rng.random_range(0..5) {
        0 => vec!["run", "s.toml", "--quiet", "--out", t1]
            .into_iter()
            .map(String::from)
            .collect(),
        1 => {
            outputs.push(t2);
            vec!["run", "s.toml", "--quiet", "--out", t1, "--metrics", t2]
                .into_iter()
                .map(String::from)
                .collect()
        }
        2 => vec!["sweep", "s.toml", "--runs", "2", "--out", t1]
            .into_iter()
            .map(String::from)
            .collect(),
        3 => vec!["check", t1].into_iter().map(String::from).collect(),
        _ => {
            outputs.push(t2);
            vec![
                "run",
                "s.toml",
                "--quiet",
                "--set",
                &format!("payload.mass_kg={}", value(rng)),
                "--metrics",
                t1,
                "--out",
                t2,
            ]
            .into_iter()
            .map(String::from)
            .collect()
        }
    };
    // A bad override is bad input whatever the outputs are.
    let sets: Vec<String> = args
        .iter()
        .zip(args.iter().skip(1))
        .filter(|(a, _)| *a == "--set")
        .map(|(_, v)| v.clone())
        .collect();
    let bad_input =
        !sets.is_empty() && imstwin::scenario::load(&dir.join("s.toml"), &sets).is_err();
    let is_check = args[0] == "check";
    if is_check {
        outputs.clear();
    }
    // A FIFO output gets a reader; a FIFO input a writer.
    let fifo = dir.join("pipe.out");
    let reader = (outputs.contains(&"pipe.out")).then(|| {
        let f = fifo.clone();
        std::thread::spawn(move || {
            let mut v = Vec::new();
            if let Ok(mut h) = std::fs::File::open(&f) {
                let _ = h.read_to_end(&mut v);
            }
            v.len()
        })
    });
    let writer = (is_check && t1 == "pipe.out").then(|| {
        let f = fifo.clone();
        std::thread::spawn(move || {
            use std::io::Write;
            if let Ok(mut h) = std::fs::OpenOptions::new().write(true).open(&f) {
                let _ = h.write_all(b"duration = 0.1\n");
            }
        })
    });
    let mut child = Command::new(env!("CARGO_BIN_EXE_imstwin"))
        .current_dir(dir)
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("{args:?}: still running after 60 s"));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    // A FIFO the command never opened: release the thread waiting on it.
    {
        use std::os::unix::fs::OpenOptionsExt;
        let _ = std::fs::OpenOptions::new()
            .write(reader.is_some())
            .read(writer.is_some())
            .custom_flags(libc::O_NONBLOCK)
            .open(&fifo);
    }
    if let Some(r) = reader {
        r.join().unwrap();
    }
    if let Some(w) = writer {
        w.join().unwrap();
    }
    let code = status.code().unwrap_or(-1);
    *tally.exit.entry(code).or_default() += 1;
    if err.contains("panicked") || !matches!(code, 0 | 1 | 2 | 130) {
        return Err(format!("{args:?}: exit {code}: {err}"));
    }
    let refused = outputs.iter().zip([ok1, ok2]).any(|(_, ok)| !ok)
        || (outputs.len() == 2 && t1 == t2 && !matches!(t1, "/dev/null" | "dev.out"));
    if !is_check && (refused || bad_input) && code != 2 {
        return Err(format!(
            "{args:?}: exit {code}, expected 2 (bad output or input): {err}"
        ));
    }
    if !is_check && !refused && !bad_input && !matches!(code, 0 | 1) {
        return Err(format!("{args:?}: exit {code}, expected 0 or 1: {err}"));
    }
    if !is_check && !refused && !bad_input && sets.is_empty() && code != 0 {
        return Err(format!("{args:?}: exit {code}, expected 0: {err}"));
    }
    let refused = refused || bad_input;
    // Nothing changed but the outputs (a regular output's file; a FIFO,
    // device or folder keeps its kind).
    let after = files(dir);
    let written: Vec<PathBuf> = if refused {
        Vec::new()
    } else {
        let mut w: Vec<PathBuf> = outputs
            .iter()
            .filter(|t| !t.starts_with('/') && !matches!(**t, "pipe.out" | "dev.out"))
            .map(PathBuf::from)
            .collect();
        if args[0] == "sweep" {
            w.extend(
                outputs
                    .iter()
                    .map(|t| PathBuf::from(t.replace(".out", ".summary.json"))),
            );
        }
        w.push(PathBuf::from("sub"));
        w
    };
    for (p, v) in &before {
        if written.iter().any(|w| p.starts_with(w)) {
            continue;
        }
        match after.get(p) {
            Some(a) if a == v => {}
            Some(a) => {
                return Err(format!(
                    "{args:?}: {} changed ({} -> {})",
                    p.display(),
                    v.0,
                    a.0
                ))
            }
            None => return Err(format!("{args:?}: {} was removed", p.display())),
        }
    }
    for p in after.keys() {
        if !before.contains_key(p) && !written.iter().any(|w| p.starts_with(w)) {
            return Err(format!("{args:?}: {} was left behind: {err}", p.display()));
        }
    }
    tally.cli += 1;
    Ok(())
}

/// Three shards of a sweep with settings drawn per shard, and their
/// merge: it succeeds exactly when the shards are of one sweep.
fn shard_mix(rng: &mut ChaCha8Rng, dir: &Path, tally: &mut Tally) -> Result<(), String> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    cli_dir(dir);
    let variants: [&[&str]; 5] = [
        &[],
        &["--controller", "pid"],
        &["--set", "seed=2"],
        &["--set", "duration=0.04"],
        &["--set", "payload.mass_kg=10"],
    ];
    let mut picked = Vec::new();
    for k in 1..=3 {
        let v = if rng.random_bool(0.6) {
            0
        } else {
            rng.random_range(0..variants.len())
        };
        picked.push(v);
        let shard = format!("{k}/3");
        let out = format!("p{k}.jsonl");
        let mut args = vec![
            "sweep", "s.toml", "--runs", "5", "--shard", &shard, "--out", &out,
        ];
        args.extend_from_slice(variants[v]);
        let o = Command::new(env!("CARGO_BIN_EXE_imstwin"))
            .current_dir(dir)
            .args(&args)
            .output()
            .unwrap();
        if o.status.code() != Some(0) {
            return Err(format!("{args:?}: {}", String::from_utf8_lossy(&o.stderr)));
        }
    }
    let o = Command::new(env!("CARGO_BIN_EXE_imstwin"))
        .current_dir(dir)
        .args([
            "sweep", "merge", "p1.jsonl", "p2.jsonl", "p3.jsonl", "--out", "m.jsonl",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let same = picked.iter().all(|v| *v == picked[0]);
    match (same, o.status.code()) {
        (true, Some(0)) => {}
        (false, Some(2)) if err.contains("is not of the same sweep as") => {}
        (s, c) => {
            return Err(format!(
                "shards {picked:?} (same {s}): merge exit {c:?}: {err}"
            ))
        }
    }
    tally.shard_mixes += 1;
    Ok(())
}

#[test]
fn fuzz_generated_scenarios_overrides_special_files_and_shards() {
    let cases: usize = std::env::var("IMSTWIN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let seed: u64 = std::env::var("IMSTWIN_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(24);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dir = temp_dir("fuzz-driver");
    let bases = shipped();
    let keys: Vec<_> = bases.iter().map(|(_, t)| keys_of(t)).collect();
    // The inputs every in-process case reads: they must stay as they are.
    let mut watched: Vec<PathBuf> = vec![
        root().join("mjcf/scene.xml"),
        root().join("mjcf/excavator.xml"),
    ];
    for d in ["scenarios", "scenarios/paper"] {
        for e in std::fs::read_dir(root().join(d)).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                watched.push(p);
            }
        }
    }
    let hashes =
        |w: &[PathBuf]| -> Vec<Vec<u8>> { w.iter().map(|p| std::fs::read(p).unwrap()).collect() };
    let watched_before = hashes(&watched);
    let mut models = BTreeMap::new();
    let mut tally = Tally::default();
    let mut failures = Vec::new();
    let t0 = Instant::now();
    for i in 0..cases {
        let result = match i % 10 {
            9 if i % 50 == 49 => shard_mix(&mut rng, &dir.join("mix"), &mut tally),
            4 | 9 => cli_case(&mut rng, &dir.join("cli"), &mut tally),
            _ => {
                let (text, sets) = generate(&mut rng, &bases, &keys);
                tally.in_process += 1;
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    in_process(&dir, &text, &sets, &mut models, &mut tally)
                }));
                match r {
                    Ok(r) => r.map_err(|e| format!("{sets:?}: {e}\n{text}")),
                    Err(_) => Err(format!("panic on {sets:?}\n{text}")),
                }
            }
        };
        tally.cases += 1;
        if let Err(e) = result {
            failures.push(format!("case {i}: {e}"));
            if failures.len() >= 5 {
                break;
            }
        }
    }
    assert_eq!(
        hashes(&watched),
        watched_before,
        "an input of the in-process cases changed"
    );
    println!(
        "fuzz: seed {seed}, {} cases in {:.0} s: {tally:?}",
        tally.cases,
        t0.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    // A fuzz whose every case is refused tests the refusals only: the
    // plausible mutations (a key's own value scaled up to 100x, a line
    // dropped) must give runs. 5 % is a floor far under the ~20 % they give;
    // 0 accepted is what a refusal of every scenario (one controller that
    // cannot run anywhere, say) looks like.
    assert!(
        tally.accepted * 20 >= tally.in_process,
        "only {} of {} in-process cases were accepted and run",
        tally.accepted,
        tally.in_process
    );
}
