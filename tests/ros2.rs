//! `imstwin run --encoding ros2`: a ROS 2 bag in MCAP (profile `ros2`,
//! every channel CDR with a ros2msg schema), read by two ROS 2 readers
//! (tests/check_ros2.py: `mcap-ros2-support` and `rosbags`), the standard
//! messages under their standard names.

mod common;

use std::process::Command;

#[test]
fn a_ros2_reader_decodes_the_ros2_file() {
    let dir = common::temp_dir("ros2");
    let mcap = dir.join("run.mcap");
    let (code, _, err) = common::run_cli(&[
        "run",
        common::scenario("flat-ground.toml").to_str().unwrap(),
        "--out",
        mcap.to_str().unwrap(),
        "--quiet",
        "--encoding",
        "ros2",
        "--set",
        "duration=1",
        "--set",
        "snapshots.times=[0.5]",
    ]);
    assert_eq!(code, 0, "{err}");
    let out = Command::new("python3")
        .arg(common::root().join("tests/check_ros2.py"))
        .arg(&mcap)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("ros2 OK"),
        "check_ros2.py:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
}
