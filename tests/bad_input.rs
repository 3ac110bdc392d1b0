//! Bad input: each gives exit code 2 and a message naming the file and the
//! key (and the allowed range where there is one), never a panic.

mod common;
use common::*;

fn base(extra: &str) -> String {
    format!(
        "duration = 1.0\nseed = 1\n[machine]\nmjcf = \"{}\"\n{extra}",
        scene_path()
    )
}

/// Run `imstwin run` on a scenario with `body`; expect exit 2 and every
/// piece of `needles` in stderr.
fn rejects(tag: &str, body: &str, set: &[&str], needles: &[&str]) {
    let dir = temp_dir(tag);
    let file = write_scenario(&dir, &format!("{tag}.toml"), body);
    let file_s = file.display().to_string();
    let mut args = vec!["run", file_s.as_str(), "--metrics"];
    let metrics = dir.join("m.json").display().to_string();
    args.push(&metrics);
    for s in set {
        args.push("--set");
        args.push(s);
    }
    let (code, _out, err) = run_cli(&args);
    assert_eq!(code, 2, "{tag}: exit code {code}, stderr:\n{err}");
    assert!(
        err.contains(&format!("{tag}.toml")),
        "{tag}: the message names the file:\n{err}"
    );
    for n in needles {
        assert!(err.contains(n), "{tag}: expected `{n}` in:\n{err}");
    }
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{tag}: no panic:\n{err}"
    );
    assert!(
        !dir.join("m.json").exists(),
        "{tag}: nothing written for bad input"
    );
}

#[test]
fn unknown_key_names_key_line_and_column() {
    rejects(
        "unknown",
        &base("[sim]\nphysics_dtt = 0.001\n"),
        &[],
        &["sim", "physics_dtt", "line 6"],
    );
}

#[test]
fn wrong_type_names_key() {
    rejects(
        "wrongtype",
        &base("[sim]\ncontrol_dt = \"fast\"\n"),
        &[],
        &["sim.control_dt"],
    );
}

#[test]
fn toml_syntax_error_gives_line_and_column() {
    rejects("syntax", "duration = = 1\n", &[], &["line 1", "column"]);
}

#[test]
fn negative_duration_names_the_range() {
    rejects(
        "negdur",
        &base("").replace("duration = 1.0", "duration = -3.0"),
        &[],
        &["duration", "-3", "(0, 3600]"],
    );
}

#[test]
fn bore_smaller_than_rod_is_refused() {
    rejects(
        "borerod",
        &base("[machine.boom.cylinder]\nbore_m = 0.05\nrod_m = 0.06\n"),
        &[],
        &["machine.boom.cylinder.rod_m", "0.06", "bore_m = 0.05"],
    );
}

#[test]
fn physics_step_larger_than_control_step_is_refused() {
    rejects(
        "steps",
        &base("[sim]\nphysics_dt = 0.005\ncontrol_dt = 0.002\n"),
        &[],
        &["sim.physics_dt", "sim.control_dt"],
    );
}

#[test]
fn control_step_not_a_multiple_of_physics_step_is_refused() {
    rejects(
        "multiple",
        &base("[sim]\nphysics_dt = 0.0007\ncontrol_dt = 0.01\n"),
        &[],
        &["sim.control_dt", "multiple"],
    );
}

#[test]
fn unknown_controller_lists_the_allowed_ones() {
    rejects(
        "ctrl",
        &base("[controller]\nkind = \"lqr\"\n"),
        &[],
        &[
            "controller.kind",
            "c1, c2, c2-literal, c2-matched, c1-no-rp, c1-no-fls, c1-output, pid, open-loop",
        ],
    );
}

#[test]
fn bad_override_is_refused() {
    rejects(
        "setnoeq",
        &base(""),
        &["sim.physics_dt"],
        &["--set sim.physics_dt", "key.path=value"],
    );
    rejects(
        "setrange",
        &base(""),
        &["sim.physics_dt=1.0"],
        &["sim.physics_dt", "[1e-5, 0.01]"],
    );
    rejects(
        "settable",
        &base(""),
        &["duration.x=1"],
        &["duration", "not a table"],
    );
}

#[test]
fn unreachable_waypoint_is_refused_with_the_point() {
    rejects(
        "reach",
        &base("[trajectory]\nkind = \"tip\"\nwaypoints = [{ t = 0.0, x_m = 12.0, z_m = 0.0, pitch_deg = 60.0 }, { t = 1.0, x_m = 3.9, z_m = 0.05, pitch_deg = 65.47 }]\n"),
        &[],
        &["tip path", "reachable"],
    );
}

#[test]
fn waypoint_beyond_the_stroke_is_refused() {
    rejects(
        "stroke",
        &base("[trajectory]\nkind = \"joint\"\nwaypoints = [{ t = 0.0, boom_deg = 0.0, arm_deg = 0.0, bucket_deg = 0.0 }, { t = 1.0, boom_deg = 80.0, arm_deg = 0.0, bucket_deg = 0.0 }]\n"),
        &[],
        &["boom", "stroke allows"],
    );
}

#[test]
fn funnel_that_excludes_the_initial_error_is_refused() {
    // Start the reference 5 deg away from the machine's pose: with a fixed
    // funnel of 1 mm the initial error is outside it.
    rejects(
        "funnel",
        &base("[controller.c1.boom]\nfunnel_l0_m = 0.001\nfunnel_l_inf_m = 0.0005\n[initial]\npose_deg = [5.0, 0.0, 0.0]\n"),
        &[],
        &["funnel"],
    );
}

#[test]
fn missing_scenario_file() {
    let (code, _, err) = run_cli(&["run", "/nonexistent/none.toml"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("/nonexistent/none.toml") && err.contains("cannot read"),
        "{err}"
    );
}

#[test]
fn mjcf_that_mujoco_rejects_gives_mujocos_message() {
    let dir = temp_dir("badmjcf");
    let xml = dir.join("broken.xml");
    std::fs::write(
        &xml,
        "<mujoco><worldbody><geom type=\"box\" size=\"1 1\"/></worldbody></mujoco>",
    )
    .unwrap();
    let body = format!("duration = 1.0\n[machine]\nmjcf = \"{}\"\n", xml.display());
    let file = write_scenario(&dir, "badmjcf.toml", &body);
    let (code, _, err) = run_cli(&["run", &file.display().to_string()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("broken.xml") && err.to_lowercase().contains("size"),
        "{err}"
    );
}

#[test]
fn bad_cli_values_are_refused() {
    let s = scenario("flat-ground.toml").display().to_string();
    let (code, _, err) = run_cli(&["run", &s, "--controller", "mpc"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("--controller mpc")
            && err.contains(
                "c1, c2, c2-literal, c2-matched, c1-no-rp, c1-no-fls, c1-output, pid, open-loop"
            ),
        "{err}"
    );
    let (code, _, err) = run_cli(&[
        "snapshot",
        &s,
        "--out",
        "/tmp/imstwin-x.png",
        "--time",
        "99",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("--time 99") && err.contains("[0, 12]"),
        "{err}"
    );
    let (code, _, err) = run_cli(&[
        "sweep",
        &s,
        "--runs",
        "4",
        "--shard",
        "5/4",
        "--out",
        "/tmp/x.jsonl",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--shard 5/4"), "{err}");
    let (code, _, err) = run_cli(&[
        "sweep",
        &s,
        "--runs",
        "4",
        "--jobs",
        "0",
        "--out",
        "/tmp/x.jsonl",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("--jobs 0") && err.contains("allowed range"),
        "{err}"
    );
    let (code, _, err) = run_cli(&["bench", "--reps", "0"]);
    assert_eq!(code, 2);
    assert!(err.contains("--reps 0"), "{err}");
}

// Joint waypoints and the initial pose are keyed by the model's actuated
// joints (`<joint>_deg`, `pose_deg` in the model's order), not by three
// fixed names: a name the model lacks, a joint left out, a pose of the
// wrong length and a field that is neither are refused with the key.

#[test]
fn waypoint_naming_a_joint_the_model_lacks_is_refused() {
    rejects(
        "stick",
        &base("[trajectory]\nkind = \"joint\"\nwaypoints = [{ t = 0.0, boom_deg = 0.0, arm_deg = 0.0, bucket_deg = 0.0, stick_deg = 1.0 }, { t = 1.0, boom_deg = 1.0, arm_deg = 0.0, bucket_deg = 0.0, stick_deg = 1.0 }]\n"),
        &[],
        &["trajectory.waypoints[0].stick_deg", "no actuated joint 'stick'", "boom_deg, arm_deg, bucket_deg"],
    );
}

#[test]
fn waypoint_without_a_joint_is_refused() {
    rejects(
        "missing",
        &base("[trajectory]\nkind = \"joint\"\nwaypoints = [{ t = 0.0, boom_deg = 0.0, arm_deg = 0.0 }, { t = 1.0, boom_deg = 1.0, arm_deg = 0.0 }]\n"),
        &[],
        &["trajectory.waypoints[0]", "missing bucket_deg"],
    );
}

#[test]
fn waypoint_field_that_is_no_joint_angle_is_refused() {
    rejects(
        "field",
        &base("[trajectory]\nkind = \"joint\"\nwaypoints = [{ t = 0.0, boom_rad = 0.0, arm_deg = 0.0, bucket_deg = 0.0 }]\n"),
        &[],
        &["boom_rad", "expected `t` or `<joint>_deg`"],
    );
}

#[test]
fn initial_pose_of_the_wrong_length_is_refused() {
    rejects(
        "pose",
        &base("[initial]\npose_deg = [1.0, 2.0]\n"),
        &[],
        &[
            "initial.pose_deg has 2 values",
            "exactly 3",
            "boom, arm, bucket",
        ],
    );
}
