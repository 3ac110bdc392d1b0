//! Whole runs through the CLI: the MCAP a user opens (written, read back
//! with the mcap crate and the independent Python reader, compared with the
//! metrics), reproducibility, interrupts and numerical failure.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;

struct Read {
    /// topic -> messages (log time ns, JSON)
    topics: BTreeMap<String, Vec<(u64, serde_json::Value)>>,
    schemas: BTreeMap<String, String>,
    raw: Vec<(String, u64, Vec<u8>)>,
    attachments: Vec<String>,
    metadata: BTreeMap<String, String>,
}

fn read_mcap(path: &Path) -> Read {
    let bytes = std::fs::read(path).unwrap();
    let mut topics: BTreeMap<String, Vec<(u64, serde_json::Value)>> = BTreeMap::new();
    let mut schemas = BTreeMap::new();
    let mut raw = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        if let Some(s) = &m.channel.schema {
            schemas.insert(topic.clone(), s.name.clone());
        }
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON message");
        topics
            .entry(topic.clone())
            .or_default()
            .push((m.log_time, v));
        raw.push((topic, m.log_time, m.data.to_vec()));
    }
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section");
    let attachments = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(&bytes, i).unwrap().name)
        .collect();
    let mut metadata = BTreeMap::new();
    for i in &summary.metadata_indexes {
        let md = mcap::read::metadata(&bytes, i).unwrap();
        metadata.extend(md.metadata);
    }
    Read {
        topics,
        schemas,
        raw,
        attachments,
        metadata,
    }
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("field {k} in {v}"))
}

const TOPICS: [&str; 17] = [
    "/robot_description",
    "/tf",
    "/tf_static",
    "/joint_states",
    "/control/boom",
    "/control/arm",
    "/control/bucket",
    "/hydraulics/boom_cyl",
    "/hydraulics/arm_cyl",
    "/hydraulics/bucket_cyl",
    "/hydraulics/supply",
    "/energy",
    "/snapshot",
    "/log",
    "/cylinders",
    "/scene",
    "/reference_path",
];

/// /joint_states, /tf, /control and /cylinders at one log time describe one
/// state: the joint angles of /joint_states, put into MuJoCo, give the /tf
/// transforms to rounding (1e-9), the /control piston positions to their
/// documented 1 um resolution (docs/mcap.md: half of it, 0.5 um), and the
/// /cylinders barrel and rod on the pin line, the rod ending at the rod pin
/// and the barrel starting an eye from the barrel pin, to 1.5 mm (the 3-D
/// view's 1 mm rounding: 0.87 mm on a position, 0.25 mm on a half length,
/// 0.1 mm from the 1e-4 quaternion over half a metre). A record one physics
/// step behind its timestamp is off by v dt (~1e-5 m, ~1e-5 rad at the
/// flat-ground speeds).
fn every_value_belongs_to_its_timestamp(r: &Read) {
    use imstwin::mujoco::{Data, Model, ObjKind};
    let model = Model::from_xml(root().join("mjcf/scene.xml")).unwrap();
    let mut data = Data::new(&model).unwrap();
    let states: BTreeMap<u64, &serde_json::Value> = r.topics["/joint_states"]
        .iter()
        .map(|(t, v)| (*t, v))
        .collect();
    let tf: BTreeMap<u64, &serde_json::Value> =
        r.topics["/tf"].iter().map(|(t, v)| (*t, v)).collect();
    let mut compared = 0;
    let mut moving = 0.0f64;
    for (t, js) in &states {
        let names = js["name"].as_array().unwrap();
        // four-bar: /joint_states holds the passive linkage hinges too (the
        // loop is a soft equality, so closing it from the actuated angles
        // alone would be off by its compliance, ~3 um on the bucket).
        for (k, n) in names.iter().enumerate() {
            let j = model.id(ObjKind::Joint, n.as_str().unwrap()).unwrap();
            let adr = model.jnt_qposadr()[j] as usize;
            data.qpos_mut()[adr] = js["position"][k].as_f64().unwrap();
            moving = moving.max(js["velocity"][k].as_f64().unwrap().abs());
        }
        assert_eq!(
            names.len(),
            model.njnt(),
            "/joint_states names every joint of the machine: {names:?}"
        );
        data.kinematics().unwrap();
        // The actuated ones have a cylinder and a /control topic.
        for n in names.iter().filter(|n| {
            model
                .id(ObjKind::Tendon, &format!("{}_cyl", n.as_str().unwrap()))
                .is_ok()
        }) {
            let n = n.as_str().unwrap();
            let tendon = model.id(ObjKind::Tendon, &format!("{n}_cyl")).unwrap();
            let x_mm = (data.ten_length()[tendon] - model.tendon_range()[tendon][0]) * 1e3;
            let c = r.topics[&format!("/control/{n}")]
                .iter()
                .find(|(tc, _)| tc == t)
                .map(|(_, v)| v)
                .unwrap_or_else(|| panic!("/control/{n} at {t} ns"));
            assert!(
                (num(c, "truth_mm") - x_mm).abs() <= 0.5e-3 + 1e-9,
                "/control/{n} truth at {t} ns: {} mm, the joint state gives {x_mm} mm",
                num(c, "truth_mm")
            );
        }
        if let Some(msg) = tf.get(t) {
            for tr in msg["transforms"].as_array().unwrap() {
                let b = model
                    .id(ObjKind::Body, tr["child_frame_id"].as_str().unwrap())
                    .unwrap();
                let p = model.body_parent()[b] as usize;
                // Child position in the parent frame, from MuJoCo.
                let (xp, qp) = (data.xpos()[p], data.xquat()[p]);
                let d = [
                    data.xpos()[b][0] - xp[0],
                    data.xpos()[b][1] - xp[1],
                    data.xpos()[b][2] - xp[2],
                ];
                let local = rotate_inverse(qp, d);
                let tr_pos = [
                    tr["translation"]["x"].as_f64().unwrap(),
                    tr["translation"]["y"].as_f64().unwrap(),
                    tr["translation"]["z"].as_f64().unwrap(),
                ];
                for k in 0..3 {
                    assert!(
                        (local[k] - tr_pos[k]).abs() < 1e-9,
                        "/tf {} at {t} ns: {tr_pos:?} vs {local:?}",
                        tr["child_frame_id"]
                    );
                }
                compared += 1;
            }
        }
    }
    // /cylinders: the drawn barrel and rod between the pins MuJoCo puts
    // where /joint_states says.
    let mut cylinders = 0;
    for (t, msg) in &r.topics["/cylinders"] {
        let Some(js) = states.get(t) else { continue };
        let names = js["name"].as_array().unwrap();
        for (k, n) in names.iter().enumerate() {
            let j = model.id(ObjKind::Joint, n.as_str().unwrap()).unwrap();
            let adr = model.jnt_qposadr()[j] as usize;
            data.qpos_mut()[adr] = js["position"][k].as_f64().unwrap();
        }
        data.kinematics().unwrap();
        for e in msg["entities"].as_array().unwrap() {
            let id = e["id"].as_str().unwrap();
            let barrel_pin =
                data.site_xpos()[model.id(ObjKind::Site, &format!("{id}_barrel")).unwrap()];
            let rod_pin = data.site_xpos()[model.id(ObjKind::Site, &format!("{id}_rod")).unwrap()];
            let tendon = model.id(ObjKind::Tendon, id).unwrap();
            let eye = imstwin::log::scene::CYLINDER_EYE_FRACTION * model.tendon_range()[tendon][0];
            let parts = e["cylinders"].as_array().unwrap();
            assert_eq!(parts.len(), 2, "{id}: barrel and rod");
            let geometry = |c: &serde_json::Value| {
                let p = &c["pose"]["position"];
                let q = &c["pose"]["orientation"];
                let (x, y, z, w) = (num(q, "x"), num(q, "y"), num(q, "z"), num(q, "w"));
                let axis = [
                    2.0 * (x * z + w * y),
                    2.0 * (y * z - w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ];
                (
                    [num(p, "x"), num(p, "y"), num(p, "z")],
                    axis,
                    num(&c["size"], "z"),
                )
            };
            let (bc, ba, bl) = geometry(&parts[0]);
            let (rc, ra, rl) = geometry(&parts[1]);
            for i in 0..3 {
                let barrel_start = bc[i] - 0.5 * bl * ba[i];
                let rod_end = rc[i] + 0.5 * rl * ra[i];
                let want_start = barrel_pin[i] + eye * ba[i];
                assert!(
                    (barrel_start - want_start).abs() < 1.5e-3,
                    "/cylinders {id} at {t} ns: barrel starts at {barrel_start} (axis {i}), the pin gives {want_start}"
                );
                assert!(
                    (rod_end - rod_pin[i]).abs() < 1.5e-3,
                    "/cylinders {id} at {t} ns: rod ends at {rod_end} (axis {i}), the rod pin is at {}",
                    rod_pin[i]
                );
            }
            cylinders += 1;
        }
    }
    assert!(compared > 100, "{compared} transforms compared");
    assert!(cylinders > 100, "{cylinders} cylinders compared");
    assert!(
        moving > 0.05,
        "the run moves ({moving} rad/s), so a lag would show"
    );
}

/// v rotated by the inverse of unit quaternion q (w, x, y, z).
fn rotate_inverse(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let (x, y, z) = (-x, -y, -z);
    // v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let uv = cross(u, v);
    let uuv = cross(u, uv);
    [
        v[0] + 2.0 * (w * uv[0] + uuv[0]),
        v[1] + 2.0 * (w * uv[1] + uuv[1]),
        v[2] + 2.0 * (w * uv[2] + uuv[2]),
    ]
}

#[test]
fn flat_ground_mcap_round_trip_matches_the_metrics() {
    let dir = temp_dir("roundtrip");
    let mcap = dir.join("r.mcap");
    let metrics = dir.join("m.json");
    let s = scenario("flat-ground.toml").display().to_string();
    let (code, out, err) = run_cli(&[
        "run",
        &s,
        "--out",
        &mcap.display().to_string(),
        "--metrics",
        &metrics.display().to_string(),
        "--set",
        "duration=3.0",
        "--set",
        "snapshots.times=[1.0]",
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("MAE[deg]"), "summary table on stdout:\n{out}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let r = read_mcap(&mcap);

    // Every channel, with the schemas Foxglove knows.
    for t in TOPICS {
        assert!(
            r.topics.get(t).is_some_and(|v| !v.is_empty()),
            "topic {t} missing"
        );
    }
    assert_eq!(r.schemas["/tf"], "foxglove.FrameTransforms");
    assert_eq!(r.schemas["/snapshot"], "foxglove.CompressedImage");
    assert_eq!(r.schemas["/log"], "foxglove.Log");

    // /tf at >= 30 Hz, one transform per body, frames named as the bodies.
    let tf = &r.topics["/tf"];
    assert!(
        tf.len() as f64 >= 30.0 * 3.0,
        "{} /tf messages in 3 s",
        tf.len()
    );
    let frames: Vec<&str> = tf[0].1["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["child_frame_id"].as_str().unwrap())
        .collect();
    for b in ["boom", "arm", "bucket"] {
        assert!(frames.contains(&b), "/tf lacks {b}: {frames:?}");
    }
    // Welded bodies are on /tf_static, once, at t = 0.
    let statics = &r.topics["/tf_static"];
    assert_eq!(statics.len(), 1);
    assert_eq!(statics[0].0, 0);
    let static_frames: Vec<&str> = statics[0].1["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["child_frame_id"].as_str().unwrap())
        .collect();
    for b in ["base", "payload"] {
        assert!(
            static_frames.contains(&b),
            "/tf_static lacks {b}: {static_frames:?}"
        );
        assert!(!frames.contains(&b), "/tf repeats the static {b}");
    }
    every_value_belongs_to_its_timestamp(&r);
    // The URDF has the same links and the hinge joints.
    let urdf = r.topics["/robot_description"][0].1["data"]
        .as_str()
        .unwrap()
        .to_string();
    let robot = urdf_rs::read_from_string(&urdf).unwrap();
    for b in ["world", "base", "boom", "arm", "bucket"] {
        assert!(
            robot.links.iter().any(|l| l.name == b),
            "URDF lacks link {b}"
        );
    }
    assert!(robot.joints.iter().any(|j| j.name == "boom"));

    // The snapshot is a real PNG.
    let snap = &r.topics["/snapshot"][0].1;
    assert_eq!(snap["format"], "png");
    use base64::Engine;
    let png = base64::engine::general_purpose::STANDARD
        .decode(snap["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    // The last /energy message is the metrics' ledger (same numbers).
    let last = &r.topics["/energy"].last().unwrap().1;
    let pump = m["energy"]["pump_j"].as_f64().unwrap();
    assert!(
        (num(last, "pump_j") - pump).abs() <= 1e-6 * pump.abs().max(1.0),
        "{last} vs {pump}"
    );
    // The control channel's true position agrees with the hydraulic channel's.
    let c = &r.topics["/control/boom"].last().unwrap().1;
    let h = &r.topics["/hydraulics/boom_cyl"].last().unwrap().1;
    assert!((num(c, "truth_mm") - num(h, "position_mm")).abs() < 1e-9);
    // Log time is simulated time.
    let (t_ns, msg) = r.topics["/control/arm"].last().unwrap();
    assert!((*t_ns as f64 * 1e-9 - num(msg, "t_s")).abs() < 1e-6);

    // Attachments: the scenario and the MJCF; metadata: version, seed, command line.
    assert!(
        r.attachments.iter().any(|a| a == "flat-ground.toml"),
        "{:?}",
        r.attachments
    );
    assert!(
        r.attachments.iter().any(|a| a == "mjcf/excavator.xml"),
        "{:?}",
        r.attachments
    );
    assert!(r.attachments.iter().any(|a| a == "metrics.json"));
    assert_eq!(r.metadata["seed"], "1");
    assert!(r.metadata["command_line"].contains("flat-ground.toml"));
    assert!(r.metadata.contains_key("imstwin_version"));

    // Metrics contract.
    for k in [
        "scenario",
        "controller",
        "seed",
        "duration_s",
        "sim",
        "joints",
        "actuators",
        "energy",
        "wall_s",
        "realtime_factor",
    ] {
        assert!(m.get(k).is_some(), "metrics lack {k}");
    }
    for j in ["boom", "arm", "bucket"] {
        for k in [
            "mae_deg",
            "std_deg",
            "itae_deg_s",
            "max_abs_deg",
            "funnel_violations",
        ] {
            assert!(m["joints"][j].get(k).is_some(), "joints.{j}.{k}");
        }
    }
    for a in ["boom_cyl", "arm_cyl", "bucket_cyl"] {
        for k in [
            "avg_return_pressure_mpa",
            "peak_pressure_mpa",
            "throttle_loss_j",
            "useful_work_j",
        ] {
            assert!(m["actuators"][a].get(k).is_some(), "actuators.{a}.{k}");
        }
    }
    assert_eq!(m["sim"]["physics_dt"], 0.001);
    assert_eq!(m["sim"]["control_dt"], 0.01);

    // The independent reader agrees.
    if python_mcap() {
        let o = std::process::Command::new("python3")
            .arg(root().join("tests/check_mcap.py"))
            .arg(&mcap)
            .args(TOPICS)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    } else {
        println!("note: python3 -m mcap missing; skipped the Python reader");
    }
}

#[test]
fn the_same_seed_gives_identical_metrics_and_messages() {
    let dir = temp_dir("repro");
    let s = scenario("flat-ground.toml").display().to_string();
    let mut runs = Vec::new();
    for k in 0..2 {
        let mcap = dir.join(format!("r{k}.mcap"));
        let metrics = dir.join(format!("m{k}.json"));
        let (code, _, err) = run_cli(&[
            "run",
            &s,
            "--controller",
            "c1",
            "--out",
            &mcap.display().to_string(),
            "--metrics",
            &metrics.display().to_string(),
            "--set",
            "duration=2.0",
            "--set",
            "snapshots.times=[]",
        ]);
        assert_eq!(code, 0, "{err}");
        let mut m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
        m["wall_s"] = 0.into();
        m["realtime_factor"] = 0.into();
        runs.push((m, read_mcap(&mcap).raw));
    }
    assert_eq!(
        runs[0].0, runs[1].0,
        "metrics differ between identical runs"
    );
    assert_eq!(runs[0].1.len(), runs[1].1.len());
    assert!(
        runs[0].1 == runs[1].1,
        "MCAP messages differ between identical runs"
    );
    // And a different seed changes the noise, so the check above means something.
    let metrics = dir.join("m_seed.json");
    let (code, _, _) = run_cli(&[
        "run",
        &s,
        "--controller",
        "c1",
        "--metrics",
        &metrics.display().to_string(),
        "--set",
        "duration=2.0",
        "--set",
        "seed=99",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 0);
    let other: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_ne!(
        other["joints"]["boom"]["measured_mae_deg"],
        runs[0].0["joints"]["boom"]["measured_mae_deg"]
    );
}

#[test]
fn sigint_finishes_the_mcap_and_marks_the_metrics_interrupted() {
    let dir = temp_dir("sigint");
    let mcap = dir.join("r.mcap");
    let metrics = dir.join("m.json");
    let child = imstwin()
        .args([
            "run",
            &scenario("flat-ground.toml").display().to_string(),
            "--out",
        ])
        .arg(&mcap)
        .arg("--metrics")
        .arg(&metrics)
        .args([
            "--set",
            "duration=3000",
            "--set",
            "snapshots.times=[]",
            "--quiet",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let it get going, then interrupt it.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = child.id() as i32;
    // SAFETY: plain kill(2) on our own child.
    let rc = unsafe { libc_kill(pid, 2) };
    assert_eq!(rc, 0);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "exit code; stderr: {err}");
    assert!(err.contains("interrupted"), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_eq!(m["interrupted"], true);
    let t_end = m["duration_s"].as_f64().unwrap();
    assert!(t_end > 0.0 && t_end < 3000.0, "stopped at {t_end}");
    let r = read_mcap(&mcap);
    let logs = &r.topics["/log"];
    assert!(logs.last().unwrap().1["message"]
        .as_str()
        .unwrap()
        .contains("INTERRUPTED"));
    assert!(r.topics["/control/boom"].len() > 10);
    assert!(r.attachments.iter().any(|a| a == "metrics.json"));
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

#[test]
fn an_unstable_configuration_stops_with_time_and_quantity_and_a_readable_mcap() {
    // A physics step of 5 ms with a stiff oil and tiny dead volumes makes
    // the explicit hydraulic-mechanical coupling blow up.
    let dir = temp_dir("unstable");
    let mcap = dir.join("r.mcap");
    let metrics = dir.join("m.json");
    let body = format!(
        r#"duration = 5.0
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
        scene_path()
    );
    let file = write_scenario(&dir, "unstable.toml", &body);
    let (code, _, err) = run_cli(&[
        "run",
        &file.display().to_string(),
        "--out",
        &mcap.display().to_string(),
        "--metrics",
        &metrics.display().to_string(),
    ]);
    assert_eq!(code, 1, "a failed run exits 1; stderr: {err}");
    assert!(err.contains("simulation failed at t ="), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let failure = m["failure"].as_str().expect("failure recorded");
    assert!(
        failure.contains("pressure") || failure.contains("velocity") || failure.contains("MuJoCo"),
        "names the quantity: {failure}"
    );
    let r = read_mcap(&mcap);
    assert!(r.topics["/log"].last().unwrap().1["message"]
        .as_str()
        .unwrap()
        .contains("FAILED"));
}

#[test]
fn sigterm_during_a_sweep_keeps_the_finished_runs() {
    let dir = temp_dir("sigterm");
    let out = dir.join("s.jsonl");
    let child = imstwin()
        .args([
            "sweep",
            &scenario("flat-ground.toml").display().to_string(),
            "--runs",
            "400",
            "--jobs",
            "1",
            "--out",
        ])
        .arg(&out)
        .args(["--set", "duration=2.0", "--set", "snapshots.times=[]"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // SAFETY: plain kill(2) on our own child.
    assert_eq!(unsafe { libc_kill(child.id() as i32, 15) }, 0);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines = std::fs::read_to_string(&out).unwrap();
    let n = lines.lines().count();
    assert!(n > 0 && n < 400, "{n} runs kept");
    for l in lines.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(
            v["metrics"]["interrupted"], false,
            "only finished runs are kept"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["interrupted"], true);
}
