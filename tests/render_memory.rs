//! OSMesa (and the LLVM that llvmpipe links) is loaded only when a picture
//! is made (issue 14): a process that only simulates maps neither, one that
//! renders maps both, and a missing OSMesa is a clear error, not a crash.
//!
//! The maps checks run in a child process (this test binary run again with
//! `RENDER_MAPS_CHILD` set, only the `child_process_entry` test): other tests
//! of this binary render on their threads, so the parent's own maps would
//! tell nothing. The child is this test binary, so a link of OSMesa into the
//! library (build.rs) shows in it as it would in `imstwin`.

mod common;

use imstwin::mujoco::render::{RenderSpec, RenderWorker, Renderer};
use imstwin::mujoco::{Data, Model};
use std::process::Command;

const CHILD_ENV: &str = "RENDER_MAPS_CHILD";
const GL_LIBS: [&str; 2] = ["libOSMesa", "libLLVM"];

/// The shared objects mapped into this process now (file names).
fn mapped_libraries() -> Vec<String> {
    let maps = std::fs::read_to_string("/proc/self/maps").expect("read /proc/self/maps");
    let mut libs: Vec<String> = maps
        .lines()
        .filter_map(|l| l.split_whitespace().nth(5))
        .filter(|p| p.contains(".so"))
        .map(|p| p.rsplit('/').next().unwrap_or(p).to_string())
        .collect();
    libs.sort();
    libs.dedup();
    libs
}

/// A field of /proc/self/status [kB].
fn status_kb(field: &str) -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("read /proc/self/status");
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no {field} in /proc/self/status"))
}

/// Not a test of its own: the child's work when `RENDER_MAPS_CHILD` is set
/// (the parent tests below start it); without it, returns at once.
#[test]
fn child_process_entry() {
    let Ok(what) = std::env::var(CHILD_ENV) else {
        return;
    };
    let model = Model::load(common::root().join("mjcf/scene.xml")).expect("load the scene");
    let mut data = Data::new(&model).expect("data");
    for _ in 0..200 {
        data.step().expect("step");
    }
    println!("BEFORE-RENDER {}", mapped_libraries().join(" "));
    if what == "worker" {
        let worker = RenderWorker::spawn(RenderSpec {
            mjcf: common::root().join("mjcf/scene.xml"),
            width: 640,
            height: 480,
            camera: Some("overview".into()),
            cylinders: Vec::new(),
        })
        .expect("spawn the render worker");
        data.forward().expect("forward");
        worker.submit(data.pose()).expect("submit");
        let (frames, _) = worker.finish().expect("finish");
        assert!(frames.len() == 1 && frames[0].png.is_ok(), "{frames:?}");
        println!("RSS-KB {} {}", status_kb("VmHWM"), status_kb("VmRSS"));
    }
    if what == "render" {
        let mut r = Renderer::new(&model, 64, 48).expect("render context");
        data.forward().expect("forward");
        let img = r.render(&mut data, Some("overview"), &[]).expect("render");
        assert!(img.pixel_spread() > 5.0, "blank picture");
        println!("AFTER-RENDER {}", mapped_libraries().join(" "));
    }
}

/// Run `child_process_entry` in a child doing `what`; its output lines.
fn child(what: &str) -> String {
    let o = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_process_entry",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, what)
        .env_remove("IMSTWIN_OSMESA_LIBRARY")
        .output()
        .expect("start the child");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "child {what} failed: {out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn line<'a>(out: &'a str, tag: &str) -> &'a str {
    out.lines()
        // The harness prints "test child_process_entry ... " before it.
        .find_map(|l| l.find(tag).map(|i| &l[i + tag.len()..]))
        .unwrap_or_else(|| panic!("no {tag} line in the child's output:\n{out}"))
}

#[test]
fn a_process_that_only_simulates_maps_no_osmesa_and_no_llvm() {
    let out = child("simulate");
    let before = line(&out, "BEFORE-RENDER ");
    // The check reads real maps: MuJoCo is there.
    assert!(before.contains("libmujoco"), "no libmujoco in {before}");
    for lib in GL_LIBS {
        assert!(
            !before.contains(lib),
            "{lib} is mapped in a process that never rendered: {before}"
        );
    }
    assert!(!out.contains("AFTER-RENDER"));
}

#[test]
fn a_process_that_renders_maps_osmesa_and_llvm_from_its_first_picture_on() {
    let out = child("render");
    let before = line(&out, "BEFORE-RENDER ");
    let after = line(&out, "AFTER-RENDER ");
    for lib in GL_LIBS {
        assert!(
            !before.contains(lib),
            "{lib} mapped before the render: {before}"
        );
        assert!(
            after.contains(lib),
            "{lib} not mapped after a render: {after}"
        );
    }
}

#[test]
fn the_imstwin_binary_needs_no_osmesa_to_start() {
    // The dynamic loader lists what the binary needs (what ldd does),
    // without running it.
    let o = common::imstwin()
        .env("LD_TRACE_LOADED_OBJECTS", "1")
        .output()
        .expect("run the loader on imstwin");
    let needed = String::from_utf8_lossy(&o.stdout);
    assert!(needed.contains("libmujoco"), "{needed}");
    for lib in GL_LIBS {
        assert!(!needed.contains(lib), "imstwin links {lib}:\n{needed}");
    }
}

#[test]
fn a_missing_osmesa_is_an_error_naming_it_and_its_package_and_writes_nothing() {
    let dir = common::temp_dir("no-osmesa");
    let out = dir.join("home.png");
    let o = common::imstwin()
        .args(["snapshot", "--out"])
        .arg(&out)
        .env("IMSTWIN_OSMESA_LIBRARY", "libOSMesa-absent.so.8")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("libOSMesa-absent.so.8") && err.contains("libosmesa6"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "a PNG was written without OSMesa");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "left files");
}

#[test]
fn a_run_with_snapshots_and_no_osmesa_still_writes_its_log_and_metrics() {
    let dir = common::temp_dir("no-osmesa-run");
    let (mcap, json) = (dir.join("a.mcap"), dir.join("a.json"));
    let o = common::imstwin()
        .arg("run")
        .arg(common::scenario("flat-ground.toml"))
        .args([
            "--set",
            "duration=1",
            "--set",
            "snapshots.times=[0.5]",
            "--out",
        ])
        .arg(&mcap)
        .arg("--metrics")
        .arg(&json)
        .env("IMSTWIN_OSMESA_LIBRARY", "libOSMesa-absent.so.8")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // The lost picture is said on stderr, with the reason.
    assert!(
        err.contains("warning: 1 of 1 snapshots failed") && err.contains("libOSMesa-absent.so.8"),
        "{err}"
    );
    // Both finished: the metrics parse, the MCAP ends with its magic.
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).unwrap()).expect("metrics JSON");
    assert!(metrics.is_object());
    let bytes = std::fs::read(&mcap).unwrap();
    assert!(
        bytes.ends_with(b"\x89MCAP0\r\n"),
        "the MCAP was not finished"
    );
}

#[test]
fn the_render_worker_gives_its_memory_back_when_its_queue_is_done() {
    // One 640x480 picture on the worker, then the peak and the resident
    // set once `finish` returned: llvmpipe's context, buffers and JIT
    // scratch are freed and trimmed, so most of what the render added is
    // gone (LLVM's and OSMesa's code pages stay mapped, ~65 MB). Here
    // (Mesa 22.3): 129 MB peak, 82 MB after with the trim, 109 MB without.
    let out = child("worker");
    let kb: Vec<u64> = line(&out, "RSS-KB ")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let (peak, now) = (kb[0], kb[1]);
    assert!(
        peak >= now + 33_000,
        "peak {peak} kB, {now} kB after the worker finished: the render's memory was kept"
    );
}
