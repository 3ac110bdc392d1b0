//! Outputs that never destroy what they should not, merges that refuse
//! what does not belong together, results that are never silently
//! non-finite, inputs read bounded: one test per case of the second
//! data-safety review (docs/data-safety.md has the table), each checking
//! that nothing outside the command's outputs changed.
//!
//! `IMSTWIN_TEST_BIN=/path/to/imstwin` runs the command-line cases against
//! another build (an older one shows each case failing).

mod common;

use common::{root, scenario, temp_dir};
use std::collections::BTreeMap;
use std::io::Read;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
    #[link_name = "mkfifo"]
    fn libc_mkfifo(path: *const std::ffi::c_char, mode: u32) -> i32;
    #[link_name = "mknod"]
    fn libc_mknod(path: *const std::ffi::c_char, mode: u32, dev: u64) -> i32;
}

fn bin() -> Command {
    match std::env::var_os("IMSTWIN_TEST_BIN") {
        Some(b) => Command::new(b),
        None => Command::new(env!("CARGO_BIN_EXE_imstwin")),
    }
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Run the CLI in `dir` with `args`; (exit code, stdout, stderr).
fn run(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let o = bin().current_dir(dir).args(args).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Run a shell line (`B` is the binary) in `dir`; (exit code, stdout, stderr).
fn shell(dir: &Path, line: &str) -> (i32, String, String) {
    let b = std::env::var("IMSTWIN_TEST_BIN")
        .unwrap_or_else(|_| env!("CARGO_BIN_EXE_imstwin").to_string());
    let o = Command::new("bash")
        .arg("-c")
        .arg(line)
        .env("B", b)
        .current_dir(dir)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid C string.
    assert_eq!(unsafe { libc_mkfifo(c.as_ptr(), 0o644) }, 0, "mkfifo {p:?}");
}

/// A character device like /dev/null (1, 3) at `p`, if the test may make
/// one (root); false otherwise.
fn mknod_null(p: &Path) -> bool {
    let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid C string; S_IFCHR | 0644, makedev(1, 3).
    unsafe { libc_mknod(c.as_ptr(), 0o020000 | 0o644, (1 << 8) | 3) == 0 }
}

/// The shipped MJCF and flat-ground scenario copied into `dir` (0.3 s, no
/// snapshots); returns the scenario's name in `dir`.
fn local(dir: &Path) -> &'static str {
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
                "duration = 0.3".to_string()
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
    std::fs::write(dir.join("flat.toml"), text).unwrap();
    "flat.toml"
}

/// Every file under `dir`: kind and bytes (FIFOs and devices by kind only).
fn files(dir: &Path) -> BTreeMap<PathBuf, (String, Vec<u8>)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            let ft = m.file_type();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            if ft.is_dir() {
                out.insert(rel, ("dir".into(), Vec::new()));
                stack.push(p);
            } else if ft.is_symlink() {
                let t = std::fs::read_link(&p).unwrap();
                out.insert(
                    rel,
                    ("link".into(), t.as_os_str().as_encoded_bytes().to_vec()),
                );
            } else if ft.is_file() {
                out.insert(rel, ("file".into(), std::fs::read(&p).unwrap()));
            } else if ft.is_fifo() {
                out.insert(rel, ("fifo".into(), Vec::new()));
            } else if ft.is_char_device() {
                out.insert(rel, ("chardev".into(), Vec::new()));
            } else {
                out.insert(rel, ("other".into(), Vec::new()));
            }
        }
    }
    out
}

/// Nothing under `dir` changed between `before` and now but the paths in
/// `outputs` (and what is under them).
fn unchanged_but(dir: &Path, before: &BTreeMap<PathBuf, (String, Vec<u8>)>, outputs: &[&str]) {
    let after = files(dir);
    let is_output = |p: &Path| outputs.iter().any(|o| p.starts_with(o));
    for (p, v) in before {
        if is_output(p) {
            continue;
        }
        match after.get(p) {
            Some(a) => assert!(a == v, "{} changed ({} -> {})", p.display(), v.0, a.0),
            None => panic!("{} was removed", p.display()),
        }
    }
    for p in after.keys() {
        assert!(
            before.contains_key(p) || is_output(p),
            "{} was created",
            p.display()
        );
    }
}

fn no_panic(err: &str) {
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{err}"
    );
}

/// A reader draining a FIFO on a thread; joined, it gives the bytes read.
fn drain(p: &Path) -> std::thread::JoinHandle<Vec<u8>> {
    let p = p.to_path_buf();
    std::thread::spawn(move || {
        let mut v = Vec::new();
        std::fs::File::open(&p)
            .unwrap()
            .read_to_end(&mut v)
            .unwrap();
        v
    })
}

// 1
#[test]
fn devices_fifos_and_own_files_are_written_through_never_replaced() {
    let dir = temp_dir("cases-devices");
    let sc = local(&dir);
    let dev = dir.join("dev");
    let have_dev = mknod_null(&dev);
    let fifo = dir.join("lines.fifo");
    mkfifo(&fifo);
    let before = files(&dir);
    // A character device: written through, still a device.
    for out in ["/dev/null", "dev"] {
        if out == "dev" && !have_dev {
            continue;
        }
        let (code, _, err) = run(
            &dir,
            &["run", sc, "--quiet", "--out", out, "--metrics", out],
        );
        assert_eq!(code, 0, "{out}: {err}");
        let m = std::fs::symlink_metadata(dir.join(out)).unwrap();
        assert!(m.file_type().is_char_device(), "{out} was replaced");
    }
    assert!(std::fs::symlink_metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    // A FIFO given to sweep --out: its reader gets every line; still a FIFO.
    let reader = drain(&fifo);
    let (code, out, err) = run(&dir, &["sweep", sc, "--runs", "2", "--out", "lines.fifo"]);
    assert_eq!(code, 0, "{err}");
    let got = String::from_utf8(reader.join().unwrap()).unwrap();
    assert_eq!(got.lines().count(), 2, "{got}");
    for (i, l) in got.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["run"], i);
    }
    assert!(out.contains("the summary is printed only"), "{out}");
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    // /dev/stdout: the MCAP goes to the process's stdout, a pipe here.
    let o = bin()
        .current_dir(&dir)
        .args(["run", sc, "--quiet", "--out", "/dev/stdout"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        o.stdout.starts_with(b"\x89MCAP0\r\n"),
        "stdout holds the MCAP"
    );
    // --metrics /dev/stdout redirected into a file: appended where stdout is.
    let (code, _, err) = shell(
        &dir,
        &format!("\"$B\" run {sc} --quiet --metrics /dev/stdout > stdout.txt"),
    );
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(dir.join("stdout.txt")).unwrap();
    assert!(
        text.starts_with("{\n") && text.contains("\"identity\""),
        "{text}"
    );
    unchanged_but(&dir, &before, &["stdout.txt"]);
}

// 2
#[test]
fn every_file_a_run_reads_is_protected_from_every_command() {
    let dir = temp_dir("cases-inputs");
    let sc = local(&dir);
    std::fs::hard_link(dir.join(sc), dir.join("hard.toml")).unwrap();
    std::fs::copy(dir.join("mjcf/scene.xml"), dir.join("mjcf/other.xml")).unwrap();
    // compare writes metrics.json in its folder: a scenario by that name.
    std::fs::copy(dir.join(sc), dir.join("metrics.json")).unwrap();
    let before = files(&dir);
    let include = "mjcf/excavator.xml";
    let cases: Vec<Vec<&str>> = vec![
        vec!["run", sc, "--quiet", "--out", include],
        vec!["run", sc, "--quiet", "--metrics", include],
        vec!["run", sc, "--quiet", "--out", "hard.toml"],
        vec!["snapshot", sc, "--out", include],
        vec!["sweep", sc, "--runs", "1", "--out", include],
        // A file given through --set is an input too.
        vec![
            "run",
            sc,
            "--quiet",
            "--set",
            "machine.mjcf=\"mjcf/other.xml\"",
            "--out",
            "mjcf/other.xml",
        ],
        vec![
            "compare",
            "metrics.json",
            "--controllers",
            "pid",
            "--out-dir",
            ".",
        ],
    ];
    for args in &cases {
        let (code, _, err) = run(&dir, args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains("is the same file as")
                && err.contains("an output never overwrites an input"),
            "{args:?}: {err}"
        );
    }
    unchanged_but(&dir, &before, &[]);
    // The files an MJCF depends on: includes and assets under their dirs.
    let m = dir.join("m");
    std::fs::create_dir_all(m.join("meshes")).unwrap();
    std::fs::write(
        m.join("main.xml"),
        r#"<mujoco><compiler meshdir="meshes" texturedir="tex"/><include file="part.xml"/>
           <asset><mesh file="arm.stl"/><texture type="skybox" fileup="up.png" file="sky.png"/></asset></mujoco>"#,
    )
    .unwrap();
    std::fs::write(m.join("part.xml"), "<mujoco><worldbody/></mujoco>").unwrap();
    let listed: Vec<(String, PathBuf)> = imstwin::mujoco::lean::model_files(&m.join("main.xml"))
        .unwrap()
        .into_iter()
        .map(|(w, p)| (w.to_string(), p))
        .collect();
    let want = [
        ("MJCF", m.join("main.xml")),
        ("MJCF include", m.join("part.xml")),
        ("mesh", m.join("meshes/arm.stl")),
        ("texture", m.join("tex/sky.png")),
        ("texture", m.join("tex/up.png")),
    ];
    for (w, p) in want {
        assert!(
            listed.iter().any(|(lw, lp)| lw == w && *lp == p),
            "{w} {p:?} not in {listed:?}"
        );
    }
}

// 3
#[test]
fn export_never_writes_over_its_input_and_a_file_as_its_folder_is_bad_input() {
    let dir = temp_dir("cases-export");
    let sc = local(&dir);
    let (code, _, err) = run(&dir, &["run", sc, "--quiet", "--out", "a.mcap"]);
    assert_eq!(code, 0, "{err}");
    // The MCAP named like the table its /log channel becomes, in --out.
    std::fs::create_dir_all(dir.join("exin")).unwrap();
    std::fs::copy(dir.join("a.mcap"), dir.join("exin/log.csv")).unwrap();
    let before = files(&dir);
    let (code, _, err) = run(
        &dir,
        &["export", "exin/log.csv", "--format", "csv", "--out", "exin"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("exin/log.csv is the same file as the MCAP"),
        "{err}"
    );
    let (code, _, err) = run(&dir, &["export", "a.mcap", "--out", "a.mcap"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--out a.mcap: is a regular file, not a folder"),
        "{err}"
    );
    unchanged_but(&dir, &before, &[]);
    // And a good export writes every table whole.
    let (code, out, err) = run(&dir, &["export", "a.mcap", "--format", "csv", "--out", "t"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.lines().count() > 5 && dir.join("t/log.csv").exists(),
        "{out}"
    );
    assert!(!files(&dir).keys().any(|p| s(p).ends_with(".partial")));
}

fn sweep_shard(dir: &Path, sc: &str, k: usize, extra: &[&str]) -> String {
    let out = format!("p{k}.jsonl");
    let shard = format!("{k}/3");
    let mut args = vec!["sweep", sc, "--runs", "4", "--shard", &shard, "--out", &out];
    args.extend_from_slice(extra);
    let (code, _, err) = run(dir, &args);
    assert_eq!(code, 0, "{args:?}: {err}");
    out
}

// 4
#[test]
fn sweep_merge_refuses_shards_of_another_sweep_naming_the_field() {
    let dir = temp_dir("cases-merge");
    let sc = local(&dir);
    let p1 = sweep_shard(&dir, sc, 1, &[]);
    let p2 = sweep_shard(&dir, sc, 2, &[]);
    let good3 = sweep_shard(&dir, sc, 3, &[]);
    let merge = |third: &str| {
        run(
            &dir,
            &["sweep", "merge", &p1, &p2, third, "--out", "m.jsonl"],
        )
    };
    for (extra, field) in [
        (
            vec!["--controller", "pid"],
            "controller is pid here, c1 there",
        ),
        (vec!["--set", "seed=7"], "seed is 7 here, 1 there"),
        (
            vec!["--set", "duration=0.2"],
            "duration_s is 0.2 here, 0.3 there",
        ),
        (vec!["--set", "payload.mass_kg=100"], "overrides is"),
    ] {
        std::fs::rename(dir.join(&good3), dir.join("keep.jsonl")).unwrap();
        std::fs::rename(dir.join("p3.summary.json"), dir.join("keep.summary.json")).unwrap();
        let bad = sweep_shard(&dir, sc, 3, &extra);
        let (code, _, err) = merge(&bad);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert!(
            err.contains("is not of the same sweep as") && err.contains(field),
            "{extra:?}: {err}"
        );
        assert!(!dir.join("m.jsonl").exists());
        std::fs::rename(dir.join("keep.jsonl"), dir.join(&good3)).unwrap();
        std::fs::rename(dir.join("keep.summary.json"), dir.join("p3.summary.json")).unwrap();
    }
    // The scenario file's values changed between shards (same name, same
    // overrides); a comment alone changes nothing.
    let other = dir.join("o");
    std::fs::create_dir_all(&other).unwrap();
    local(&other);
    let text = std::fs::read_to_string(other.join(sc)).unwrap();
    for (edit, ok) in [
        ("seed = 1\n# a comment", true),
        ("seed = 1\n[payload]\nmass_kg = 50", false),
    ] {
        std::fs::write(other.join(sc), text.replacen("seed = 1", edit, 1)).unwrap();
        let (code, _, err) = run(
            &other,
            &[
                "sweep", sc, "--runs", "4", "--shard", "3/3", "--out", "x.jsonl",
            ],
        );
        assert_eq!(code, 0, "{err}");
        std::fs::copy(other.join("x.jsonl"), dir.join("e3.jsonl")).unwrap();
        std::fs::copy(other.join("x.summary.json"), dir.join("e3.summary.json")).unwrap();
        let (code, _, err) = merge("e3.jsonl");
        if ok {
            assert_eq!(code, 0, "{edit}: {err}");
        } else {
            assert_eq!(code, 2, "{edit}: {err}");
            assert!(
                err.contains("scenario_sha256 (the scenario file's values changed)"),
                "{err}"
            );
        }
    }
    std::fs::write(other.join(sc), text).unwrap();
    std::fs::remove_file(dir.join("m.jsonl")).unwrap();
    std::fs::remove_file(dir.join("m.summary.json")).unwrap();
    // A line swapped in from another sweep under the right summary.
    let (code, _, err) = run(
        &other,
        &[
            "sweep",
            sc,
            "--runs",
            "4",
            "--shard",
            "3/3",
            "--controller",
            "pid",
            "--out",
            "x.jsonl",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let keep = std::fs::read_to_string(dir.join(&good3)).unwrap();
    std::fs::write(
        dir.join(&good3),
        std::fs::read_to_string(other.join("x.jsonl")).unwrap(),
    )
    .unwrap();
    let (code, _, err) = merge(&good3);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("line 1 (run 2) is not a line of this sweep: controller is pid"),
        "{err}"
    );
    std::fs::write(dir.join(&good3), keep).unwrap();
    // The right shards merge, with the sweep's identity.
    let (code, out, err) = merge(&good3);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("merged 3 shards"), "{out}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m.summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["identity"]["controller"], "c1");
    assert_eq!(summary["runs"], 4);
}

// 5
#[test]
fn shard_counts_are_bounded_by_the_runs_and_an_empty_summary_says_so() {
    let dir = temp_dir("cases-shards");
    let sc = local(&dir);
    let before = files(&dir);
    let (code, _, err) = run(
        &dir,
        &[
            "sweep",
            sc,
            "--runs",
            "2",
            "--shard",
            "1/18446744073709551615",
            "--out",
            "s.jsonl",
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("at most one shard per run"), "{err}");
    let (code, _, err) = run(
        &dir,
        &[
            "sweep", sc, "--runs", "2", "--shard", "1/3", "--out", "s.jsonl",
        ],
    );
    assert_eq!(code, 2, "{err}");
    unchanged_but(&dir, &before, &[]);
    // A summary claiming 2^64-1 shards, and one claiming 10^6: refused,
    // or a bounded message, at once.
    let p = sweep_shard(&dir, sc, 1, &[]);
    let sp = dir.join("p1.summary.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sp).unwrap()).unwrap();
    v["shard"] = "1/18446744073709551615".into();
    std::fs::write(&sp, v.to_string()).unwrap();
    let (code, _, err) = run(&dir, &["sweep", "merge", &p, "--out", "m.jsonl"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("at most one shard per run"), "{err}");
    v["shard"] = "1/1000000".into();
    v["runs_total"] = 1_000_000.into();
    std::fs::write(&sp, v.to_string()).unwrap();
    let (code, _, err) = run(&dir, &["sweep", "merge", &p, "--out", "m.jsonl"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("missing shard(s) 2/1000000") && err.contains("and 999989 more"),
        "{err}"
    );
    assert!(err.len() < 1000, "{} bytes", err.len());
    // An interrupted sweep with no finished run: its summary is empty.
    let long = [
        "sweep",
        sc,
        "--runs",
        "4",
        "--jobs",
        "1",
        "--out",
        "e.jsonl",
        "--set",
        "duration=600",
    ];
    let child = bin()
        .current_dir(&dir)
        .args(long)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !dir.join("e.jsonl.partial").exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(100));
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc_kill(child.id() as i32, 2) }, 0);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("the summary is empty: no run finished"),
        "{out}"
    );
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("e.summary.json")).unwrap())
            .unwrap();
    assert_eq!(e["runs"], 0);
    assert_eq!(e["empty"], true);
    assert!(
        e["pump_kj"].is_null() && e["funnel_violation_rate"].is_null(),
        "{e}"
    );
    assert!(e["joints"]["boom_mae_deg"].is_null(), "{e}");
    // An interrupted run's figures are checked too, and are fine: its
    // identity's duration (asked for) is longer than the time it reached.
    let (code, err) = signal_after(
        &dir,
        &[
            "run",
            sc,
            "--quiet",
            "--set",
            "duration=600",
            "--metrics",
            "i.json",
        ],
        2,
        Duration::from_millis(1500),
    );
    assert_eq!(code, Some(130), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("i.json")).unwrap()).unwrap();
    assert_eq!(m["interrupted"], true, "{m}");
    assert!(m["failure"].is_null(), "{}", m["failure"]);
    assert_eq!(m["identity"]["duration_s"], 600.0);
}

// 6
#[test]
fn a_table_is_a_table_never_an_array_read_by_position() {
    let text = std::fs::read_to_string(scenario("flat-ground.toml")).unwrap();
    for set in [
        "machine.arm.cylinder=[0.095]",
        "sim=[0.002]",
        "payload=[100]",
        "machine.arm.cylinder.friction=[1.5]",
        "controller.nominal.arm=[0.095]",
        "controller.c1.boom.ims=[0.05]",
        "trajectory.waypoints=[[1.0, 0.5, 0.2, 10.0]]",
    ] {
        let e = imstwin::scenario::parse(&text, "f.toml", &[set.to_string()]).unwrap_err();
        let key = set.split('=').next().unwrap();
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("key `{key}"))
                && (msg.contains("is a table") || msg.contains("not a joint table")),
            "{set}: {msg}"
        );
    }
    // In the file too.
    let file = text.replace("[sim]\n", "[machine.arm]\ncylinder = [0.095]\n[sim]\n");
    let e = imstwin::scenario::parse(&file, "f.toml", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("key `machine.arm.cylinder`: is a table"), "{e}");
    // A table as a table still merges.
    let ok = imstwin::scenario::parse(
        &text,
        "f.toml",
        &["machine.arm.cylinder={ bore_m = 0.095 }".into()],
    )
    .unwrap();
    assert_eq!(ok.machine.joints["arm"].cylinder.rod_m, 0.055);
}

// 7
#[test]
fn compare_seeds_are_bounded() {
    let dir = temp_dir("cases-seeds");
    let sc = local(&dir);
    let before = files(&dir);
    for n in ["18446744073709551615", "1001", "0"] {
        let (code, _, err) = run(
            &dir,
            &[
                "compare",
                sc,
                "--controllers",
                "pid",
                "--seeds",
                n,
                "--out-dir",
                "c",
            ],
        );
        assert_eq!(code, 2, "{n}: {err}");
        assert!(err.contains("allowed range is [1, 1000]"), "{err}");
    }
    unchanged_but(&dir, &before, &[]);
}

// 8
#[test]
fn inputs_no_machine_has_are_refused_and_a_run_that_leaves_physics_fails() {
    let dir = temp_dir("cases-finite");
    let sc = local(&dir);
    for (set, key) in [
        (
            "machine.arm.cylinder.leakage_m3_per_s_pa=1e300",
            "machine.arm.cylinder.leakage_m3_per_s_pa` = 1e300",
        ),
        ("supply.volume_m3=1e-300", "supply.volume_m3` = 1e-300"),
        (
            "machine.arm.valve.rated_pressure_drop_pa=1e-300",
            "machine.arm.valve.rated_pressure_drop_pa` = 1e-300",
        ),
    ] {
        let (code, _, err) = run(
            &dir,
            &["run", sc, "--quiet", "--set", set, "--metrics", "m.json"],
        );
        assert_eq!(code, 2, "{set}: {err}");
        assert!(
            err.contains(key) && err.contains("physical range"),
            "{set}: {err}"
        );
        assert!(!dir.join("m.json").exists());
    }
    // The same plant built past the checks: the run stops, naming the
    // quantity and the time, and its metrics say so.
    use imstwin::app::{load_model, load_scenario, run_loaded, RunOptions};
    let opts = RunOptions {
        mcap: None,
        progress: false,
        stop: None,
        command_line: String::new(),
        trace: false,
        snapshots: false,
        log: Default::default(),
        realtime: false,
    };
    let good = load_scenario(&dir.join(sc), &[], Some("pid")).unwrap();
    let model = load_model(&good.mjcf_path).unwrap();
    let ok = run_loaded(&model, &good, &opts).unwrap();
    assert!(ok.stopped.is_none(), "{:?}", ok.stopped);
    type Edit = fn(&mut imstwin::scenario::Scenario);
    let edits: [(&str, Edit); 3] = [
        ("leakage 1e300", |sc| {
            sc.machine
                .joints
                .get_mut("arm")
                .unwrap()
                .cylinder
                .leakage_m3_per_s_pa = 1e300
        }),
        ("supply volume 1e-300", |sc| {
            if let imstwin::hydraulics::SupplyParams::Pump(p) = &mut sc.supply {
                p.volume_m3 = 1e-300
            }
        }),
        ("rated drop 1e-300", |sc| {
            sc.machine
                .joints
                .get_mut("arm")
                .unwrap()
                .valve
                .rated_pressure_drop_pa = 1e-300
        }),
    ];
    for (what, edit) in edits {
        let mut bad = good.clone();
        edit(&mut bad.scenario);
        let out = run_loaded(&model, &bad, &opts).unwrap();
        let e = out.stopped.expect("the run fails").to_string();
        assert!(
            e.starts_with("simulation failed at t = ") && e.contains("outside physical bounds"),
            "{what}: {e}"
        );
        assert_eq!(out.metrics.failure.as_deref(), Some(e.as_str()));
        println!("{what}: {e}");
    }
    // The end-of-run check on every number of the metrics.
    let mut m = ok.metrics.clone();
    assert!(imstwin::sim::limits::check_metrics(&m).is_ok());
    m.energy.throttle_loss_j = 2.4e149;
    let e = imstwin::sim::limits::check_metrics(&m).unwrap_err();
    assert!(e.contains("energy.throttle_loss_j = 2.4e149"), "{e}");
    m.energy.throttle_loss_j = 0.0;
    m.mechanical.balance_error = f64::NAN;
    let e = imstwin::sim::limits::check_metrics(&m).unwrap_err();
    assert!(e.contains("mechanical.balance_error is NaN"), "{e}");
}

// 9
#[test]
fn a_file_size_limit_without_a_trap_keeps_metrics_marked_and_exits_1() {
    let dir = temp_dir("cases-xfsz");
    let sc = local(&dir);
    // No `trap '' XFSZ`: the binary ignores the signal itself.
    let (code, _, err) = shell(
        &dir,
        &format!("ulimit -f 200; exec \"$B\" run {sc} --quiet --set duration=8 --out r.mcap --metrics m.json"),
    );
    assert_eq!(code, 1, "{err}");
    no_panic(&err);
    assert!(err.contains("File too large"), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m.json")).unwrap()).unwrap();
    assert!(
        m["failure"]
            .as_str()
            .unwrap()
            .contains("writing the MCAP failed"),
        "{m}"
    );
    assert!(!dir.join("r.mcap").exists());
}

// 10
#[test]
fn an_output_that_is_a_folder_is_found_before_any_work() {
    let dir = temp_dir("cases-dirout");
    let sc = local(&dir);
    for d in ["d.png", "d.mcap", "d.json", "d.jsonl", "c/metrics.json"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    std::fs::write(dir.join("notdir"), "x").unwrap();
    let before = files(&dir);
    let long = "duration=3600";
    let t0 = Instant::now();
    for args in [
        vec![
            "snapshot", sc, "--out", "d.png", "--time", "3000", "--set", long,
        ],
        vec!["run", sc, "--quiet", "--out", "d.mcap", "--set", long],
        vec!["run", sc, "--quiet", "--metrics", "d.json", "--set", long],
        vec![
            "sweep", sc, "--runs", "2", "--out", "d.jsonl", "--set", long,
        ],
        vec![
            "compare",
            sc,
            "--controllers",
            "pid",
            "--out-dir",
            "c",
            "--set",
            long,
        ],
        vec![
            "compare",
            sc,
            "--controllers",
            "pid",
            "--out-dir",
            "notdir",
            "--set",
            long,
        ],
    ] {
        let (code, _, err) = run(&dir, &args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains("is a folder") || err.contains("not a folder"),
            "{args:?}: {err}"
        );
    }
    // An hour of simulated time each: a minute or more if any work was done.
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
    unchanged_but(&dir, &before, &[]);
}

// 11
#[test]
fn inputs_are_read_bounded_and_devices_are_refused() {
    let dir = temp_dir("cases-bounded");
    let sc = local(&dir);
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.toml")).unwrap();
    let big = std::fs::read_to_string(dir.join(sc)).unwrap() + &"#".repeat(17 << 20);
    std::fs::write(dir.join("big.toml"), big).unwrap();
    let before = files(&dir);
    for (args, needle) in [
        (
            vec!["check", "zero.toml"],
            "zero.toml: cannot read: is a character device",
        ),
        (
            vec!["run", "zero.toml", "--quiet"],
            "zero.toml: cannot read: is a character device",
        ),
        (
            vec!["export", "/dev/zero", "--out", "t"],
            "/dev/zero: is a character device",
        ),
        (vec!["check", "big.toml"], "big.toml: cannot read: is 17"),
        (vec!["check", "mjcf"], "mjcf: cannot read: is a folder"),
    ] {
        let (code, _, err) = run(&dir, &args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    unchanged_but(&dir, &before, &[]);
    // A FIFO with a writer (bash's `<(...)`) is read.
    let (code, out, err) = shell(&dir, &format!("\"$B\" check <(cat {sc})"));
    assert_eq!(code, 2, "relative MJCF from /dev/fd: {out}{err}");
    let abs = std::fs::read_to_string(dir.join(sc))
        .unwrap()
        .replace("mjcf/scene.xml", &s(&dir.join("mjcf/scene.xml")));
    std::fs::write(dir.join("abs.toml"), abs).unwrap();
    let (code, out, err) = shell(&dir, "\"$B\" check <(cat abs.toml)");
    assert_eq!(code, 0, "{out}{err}");
    // An MJCF include that is a FIFO is refused before MuJoCo opens it.
    let m = dir.join("fifo-mjcf");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::copy(dir.join("mjcf/scene.xml"), m.join("scene.xml")).unwrap();
    mkfifo(&m.join("excavator.xml"));
    let (code, _, err) = run(
        &dir,
        &["check", sc, "--set", "machine.mjcf=\"fifo-mjcf/scene.xml\""],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("excavator.xml") && err.contains("a FIFO, not a file"),
        "{err}"
    );
}

/// Start `args` in `dir`, send `sig` after `after`, and return the exit
/// code and stderr (the child is killed if it has not ended 5 s later).
fn signal_after(dir: &Path, args: &[&str], sig: i32, after: Duration) -> (Option<i32>, String) {
    let mut child = bin()
        .current_dir(dir)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    // SAFETY: kill(2) on our own child.
    unsafe { libc_kill(child.id() as i32, sig) };
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            let mut err = String::new();
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            return (st.code(), err);
        }
        if t0.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            let _ = child.wait();
            return (None, "still running 5 s after the signal".into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

// 12
#[test]
fn a_fifo_that_never_opens_honours_sigint_and_sigterm() {
    let dir = temp_dir("cases-fifo-signal");
    let sc = local(&dir);
    mkfifo(&dir.join("sc.fifo"));
    mkfifo(&dir.join("out.fifo"));
    let before = files(&dir);
    for sig in [2, 15] {
        let (code, err) =
            signal_after(&dir, &["check", "sc.fifo"], sig, Duration::from_millis(500));
        assert_eq!(code, Some(130), "signal {sig}: {err}");
        assert!(
            err.contains("sc.fifo: interrupted by signal while waiting to read it"),
            "{err}"
        );
        // An output FIFO nobody reads: the wait for its reader ends too.
        let (code, err) = signal_after(
            &dir,
            &["run", sc, "--quiet", "--out", "out.fifo"],
            sig,
            Duration::from_millis(800),
        );
        assert_eq!(code, Some(130), "signal {sig}: {err}");
        assert!(err.contains("waiting for the FIFO's reader"), "{err}");
    }
    unchanged_but(&dir, &before, &[]);
}

// 13, 16
#[test]
fn errors_name_the_key_the_user_set_with_huge_numbers_in_exponent_form() {
    let text = std::fs::read_to_string(scenario("flat-ground.toml")).unwrap();
    let err = |set: &str| {
        imstwin::scenario::parse(&text, "f.toml", &[set.to_string()])
            .unwrap_err()
            .to_string()
    };
    for (set, want) in [
        ("payload.dump_s=nan", "key `payload.dump_s` = NaN"),
        (
            "machine.arm.cylinder.bore_m=1e300",
            "key `machine.arm.cylinder.bore_m` = 1e300",
        ),
        (
            "machine.fluid.air_fraction=1",
            "key `machine.fluid.air_fraction` = 1",
        ),
        ("supply.speed_rpm=0", "key `supply.speed_rpm` = 0"),
        (
            "machine.fluid.polytropic_index=3",
            "key `machine.fluid.polytropic_index` = 3",
        ),
        ("sim.physics_dt=1e-300", "key `sim.physics_dt` = 1e-300"),
    ] {
        let e = err(set);
        assert!(e.contains(want), "{set}: {e}");
        assert!(
            !e.contains("00000000000000000"),
            "{set}: a number written out: {e}"
        );
    }
}

// 14
#[test]
fn log_rates_must_divide_the_physics_rate() {
    let text = std::fs::read_to_string(scenario("flat-ground.toml")).unwrap();
    let parse = |sets: &[&str]| {
        imstwin::scenario::parse(
            &text,
            "f.toml",
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
    };
    let e = parse(&["sim.log_hz=700"]).unwrap_err().to_string();
    assert!(
        e.contains("key `sim.log_hz` = 700: must divide the physics rate 1000 Hz")
            && e.contains("500 and 1000 Hz"),
        "{e}"
    );
    let e = parse(&["sim.log_hz=10000"]).unwrap_err().to_string();
    assert!(e.contains("at most the physics rate 1000 Hz"), "{e}");
    let e = parse(&["sim.tf_hz=30"]).unwrap_err().to_string();
    assert!(e.contains("key `sim.tf_hz` = 30"), "{e}");
    assert!(parse(&["sim.log_hz=500", "sim.tf_hz=40"]).is_ok());
    assert!(parse(&["sim.physics_dt=0.0005", "sim.log_hz=2000"]).is_ok());
    // Every channel at the rate asked for: /energy as the others.
    let dir = temp_dir("cases-rates");
    let sc = local(&dir);
    let (code, _, err) = run(
        &dir,
        &[
            "run",
            sc,
            "--quiet",
            "--set",
            "sim.log_hz=250",
            "--out",
            "r.mcap",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(dir.join("r.mcap")).unwrap();
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *count.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
    }
    // 0.3 s at 250 Hz, the first sample and the last instant.
    assert_eq!(count["/energy"], count["/control/boom"], "{count:?}");
    assert!((75..=77).contains(&count["/energy"]), "{count:?}");
}

// 15
#[test]
fn a_scenario_in_a_folder_whose_name_is_not_utf8_loads_its_mjcf() {
    use std::os::unix::ffi::OsStrExt;
    let dir = temp_dir("cases-utf8");
    let weird = dir.join(std::ffi::OsStr::from_bytes(b"dir-\xff\xfe"));
    std::fs::create_dir_all(&weird).unwrap();
    let sc = local(&weird);
    let o = bin()
        .current_dir(&dir)
        .arg("run")
        .arg(weird.join(sc))
        .args(["--quiet", "--out"])
        .arg(weird.join("r.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(weird.join("r.mcap").exists());
}

// 17
#[test]
fn a_writer_mode_that_is_not_utf8_is_refused() {
    use std::os::unix::ffi::OsStrExt;
    let dir = temp_dir("cases-env");
    let sc = local(&dir);
    let before = files(&dir);
    let o = bin()
        .current_dir(&dir)
        .env(
            "IMSTWIN_MCAP_WRITER",
            std::ffi::OsStr::from_bytes(b"thr\xffead"),
        )
        .args(["run", sc, "--quiet", "--out", "r.mcap"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("IMSTWIN_MCAP_WRITER") && err.contains("not UTF-8"),
        "{err}"
    );
    unchanged_but(&dir, &before, &[]);
}

// 18
#[test]
fn every_command_survives_a_closed_or_full_stdout() {
    let dir = temp_dir("cases-stdout");
    let sc = local(&dir);
    let (code, _, err) = run(&dir, &["run", sc, "--quiet", "--out", "a.mcap"]);
    assert_eq!(code, 0, "{err}");
    for (cmd, files_written) in [
        ("export a.mcap --out t1".to_string(), "t1/log.parquet"),
        (format!("check {sc}"), ""),
        (
            format!("sweep {sc} --runs 2 --out s.jsonl"),
            "s.summary.json",
        ),
        ("sweep merge s.jsonl --out m.jsonl".to_string(), "m.jsonl"),
    ] {
        let (code, _, err) = shell(
            &dir,
            &format!("\"$B\" {cmd} | head -c 1 > /dev/null; exit ${{PIPESTATUS[0]}}"),
        );
        no_panic(&err);
        assert_eq!(code, 0, "{cmd} | head: {err}");
        if !files_written.is_empty() {
            assert!(dir.join(files_written).exists(), "{cmd}");
        }
        let (code, _, err) = shell(
            &dir,
            &format!(
                "\"$B\" {} > /dev/full",
                cmd.replace("t1", "t2")
                    .replace("m.jsonl", "m2.jsonl")
                    .replace("--out s.jsonl", "--out s2.jsonl")
            ),
        );
        no_panic(&err);
        assert_eq!(code, 1, "{cmd} > /dev/full: {err}");
        assert!(err.contains("<stdout>: No space left on device"), "{err}");
    }
}

// 19
#[test]
fn a_full_disk_leaves_no_empty_partial_or_lock_file() {
    let dir = temp_dir("cases-full");
    let sc = local(&dir);
    let before = files(&dir);
    // 0 blocks: the lock file cannot be written; 1 block (1 KiB): the lock
    // can, the metrics (~6 kB) cannot. stderr goes to a pipe (not limited).
    for blocks in [0, 1] {
        let (code, _, err) = shell(
            &dir,
            &format!("ulimit -f {blocks}; exec \"$B\" run {sc} --quiet --metrics m.json 2>&1 >/dev/null | cat >&2"),
        );
        let _ = code;
        assert!(err.contains("File too large"), "{blocks}: {err}");
        no_panic(&err);
        unchanged_but(&dir, &before, &[]);
    }
    let (code, _, err) = shell(
        &dir,
        &format!("ulimit -f 1; \"$B\" run {sc} --quiet --metrics m.json >/dev/null"),
    );
    assert_eq!(code, 1, "{err}");
}
