//! `imstwin run --live --realtime`: the run served over Foxglove's
//! WebSocket protocol while it runs, watched by a real WebSocket client
//! (tests/check_live.py, Python's `websockets`) that subscribes and decodes
//! the protobuf messages with the advertised schemas, paced to the wall
//! clock. A port already taken is bad input (exit 2).

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Instant;

#[test]
fn a_live_run_is_watched_over_websocket() {
    let started = Instant::now();
    let mut child = common::imstwin()
        .args([
            "run",
            common::scenario("flat-ground.toml").to_str().unwrap(),
            "--quiet",
            "--live",
            "127.0.0.1:0",
            "--realtime",
            "--encoding",
            "protobuf",
            "--set",
            "duration=6",
            "--set",
            "snapshots.times=[]",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    let url = loop {
        line.clear();
        assert!(
            stderr.read_line(&mut line).unwrap() > 0,
            "no live address on stderr"
        );
        if let Some(rest) = line.split("live view: ").nth(1) {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    let out = Command::new("python3")
        .arg(common::root().join("tests/check_live.py"))
        .args([url.as_str(), "2.5"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let status = child.wait().unwrap();
    assert!(
        out.status.success() && text.contains("live OK"),
        "check_live.py:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(status.success(), "the run: {status}");
    // --realtime: 6 simulated seconds take at least 6 s.
    assert!(
        started.elapsed().as_secs_f64() >= 6.0,
        "{:?}",
        started.elapsed()
    );
    println!("{text}");
}

#[test]
fn a_taken_port_is_bad_input() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let (code, _, err) = common::run_cli(&[
        "run",
        common::scenario("flat-ground.toml").to_str().unwrap(),
        "--quiet",
        "--live",
        &addr,
        "--set",
        "duration=0.1",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&addr), "names the address: {err}");
}
