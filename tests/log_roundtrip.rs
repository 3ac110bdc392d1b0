//! The logging layer, written and read back: MCAP messages, attachments and
//! metadata through the mcap crate's reader (and Python's `mcap` when it is
//! installed), the Foxglove JSON shapes, the URDF through urdf-rs, and the
//! PNG plots through the png decoder.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use imstwin::description::{BodyInfo, GeomInfo, GeomShape, JointInfo};
use imstwin::log::foxglove::{
    number_object_schema, CompressedImage, FoxgloveSchema, FrameTransform, FrameTransforms, Log,
    LogLevel, Quaternion, RobotDescription, Timestamp, Vector3,
};
use imstwin::log::messages::{fields, ControlMsg};
use imstwin::log::plot::{bar_chart, line_plot, stacked_line_plots, Panel, Series};
use imstwin::log::urdf::{body_pose_in_parent, quat_to_rpy, rpy_to_quat, urdf_from_bodies};
use imstwin::log::{LogError, McapLog, CHUNK_SIZE_BYTES, METADATA_NAME};
use serde::Serialize;
use serde_json::Value;

/// Fields of `/control/<joint>`: the recorder's own message type.
fn control_fields() -> Vec<String> {
    fields::<ControlMsg>()
}

fn control_schema() -> String {
    let f = control_fields();
    let f: Vec<&str> = f.iter().map(|s| s.as_str()).collect();
    number_object_schema("imstwin.Control", &f)
}

/// One `/control/<joint>` message as the recorder writes it, with made-up
/// smooth signals.
fn control_at(t: f64) -> ControlMsg {
    let reference = 0.4 * (0.5 * t).sin();
    let truth = reference - 0.02 * (-t).exp();
    let funnel = 0.1 * (-2.0 * t).exp() + 0.005;
    ControlMsg {
        t_s: t,
        reference_mm: reference * 1e3,
        measured_mm: (truth + 1e-4 * (37.0 * t).sin()) * 1e3,
        truth_mm: truth * 1e3,
        error_mm: (truth - reference) * 1e3,
        funnel_upper_mm: funnel * 1e3,
        funnel_lower_mm: -funnel * 1e3,
        velocity_estimate_mm_s: 200.0 * (0.5 * t).cos(),
        velocity_true_mm_s: 200.0 * (0.5 * t).cos() + 1.0,
        pressure_estimate_mpa: 12.5 + (t * 3.0).sin(),
        u_a: 0.3,
        u_b: -0.3,
        ..ControlMsg::default()
    }
}

/// A scratch directory for this test binary's outputs.
fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::create_dir_all(&dir).expect("create test output dir");
    dir
}

/// A tiny RGB PNG (a 4x3 gradient) made with the png crate.
fn tiny_png() -> Vec<u8> {
    let (w, h) = (4_u32, 3_u32);
    let pixels: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i * 20) as u8, 255 - (i * 20) as u8, 128])
        .collect();
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().unwrap();
        writer.write_image_data(&pixels).unwrap();
    }
    bytes
}

/// An excavator-like tree: world -> base (welded) -> boom -> arm -> bucket.
fn excavator_bodies() -> Vec<BodyInfo> {
    let rust = [0.85_f32, 0.55, 0.1, 1.0];
    vec![
        BodyInfo {
            name: "world".into(),
            parent: None,
            pos: [0.0; 3],
            quat: [1.0, 0.0, 0.0, 0.0],
            joint: None,
            inertial: None,
            geoms: vec![],
        },
        BodyInfo {
            name: "base".into(),
            parent: Some(0),
            pos: [0.1, -0.2, 1.2],
            // 30 deg about z.
            quat: [
                (15f64).to_radians().cos(),
                0.0,
                0.0,
                (15f64).to_radians().sin(),
            ],
            joint: None,
            inertial: None,
            geoms: vec![GeomInfo {
                shape: GeomShape::Box {
                    half: [1.0, 0.8, 0.4],
                },
                pos: [0.0, 0.0, -0.4],
                quat: [1.0, 0.0, 0.0, 0.0],
                rgba: [0.3, 0.3, 0.3, 1.0],
                collision: false,
            }],
        },
        BodyInfo {
            name: "boom".into(),
            parent: Some(1),
            pos: [0.5, 0.0, 0.3],
            // A rotation about a skew axis: all of roll, pitch and yaw non-zero.
            quat: normalize([0.9, 0.2, -0.3, 0.25]),
            joint: Some(JointInfo {
                name: "boom".into(),
                axis: [0.0, 2.0, 0.0],
                range: Some([-0.6, 1.1]),
                pos: [0.0; 3],
                damping_n_m_s_per_rad: 0.0,
                limits: None,
            }),
            inertial: None,
            geoms: vec![GeomInfo {
                shape: GeomShape::Capsule {
                    radius: 0.15,
                    half_length: 1.2,
                },
                pos: [1.2, 0.0, 0.0],
                // Capsule along the body x axis: 90 deg about y.
                quat: [0.5_f64.sqrt(), 0.0, 0.5_f64.sqrt(), 0.0],
                rgba: rust,
                collision: false,
            }],
        },
        BodyInfo {
            name: "arm".into(),
            parent: Some(2),
            pos: [2.4, 0.0, 0.0],
            quat: [1.0, 0.0, 0.0, 0.0],
            joint: Some(JointInfo {
                name: "arm".into(),
                axis: [0.0, 1.0, 0.0],
                range: None,
                pos: [0.0; 3],
                damping_n_m_s_per_rad: 0.0,
                limits: None,
            }),
            inertial: None,
            geoms: vec![GeomInfo {
                shape: GeomShape::Cylinder {
                    radius: 0.1,
                    half_length: 0.8,
                },
                pos: [0.8, 0.0, 0.0],
                quat: [0.5_f64.sqrt(), 0.0, 0.5_f64.sqrt(), 0.0],
                rgba: rust,
                collision: false,
            }],
        },
        BodyInfo {
            name: "bucket".into(),
            parent: Some(3),
            pos: [1.6, 0.0, 0.0],
            quat: [1.0, 0.0, 0.0, 0.0],
            joint: Some(JointInfo {
                name: "bucket".into(),
                axis: [0.0, 1.0, 0.0],
                range: Some([-1.0, 0.5]),
                pos: [0.0; 3],
                damping_n_m_s_per_rad: 0.0,
                limits: None,
            }),
            inertial: None,
            geoms: vec![GeomInfo {
                shape: GeomShape::Sphere { radius: 0.3 },
                pos: [0.3, 0.0, 0.0],
                quat: [1.0, 0.0, 0.0, 0.0],
                rgba: [0.2, 0.2, 0.2, 0.8],
                collision: false,
            }],
        },
    ]
}

fn normalize(q: [f64; 4]) -> [f64; 4] {
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    q.map(|c| c / n)
}

/// The rotation matrix of URDF rpy, built independently: Rz(yaw) Ry(pitch) Rx(roll).
fn rpy_matrix([r, p, y]: [f64; 3]) -> [[f64; 3]; 3] {
    let rx = [
        [1.0, 0.0, 0.0],
        [0.0, r.cos(), -r.sin()],
        [0.0, r.sin(), r.cos()],
    ];
    let ry = [
        [p.cos(), 0.0, p.sin()],
        [0.0, 1.0, 0.0],
        [-p.sin(), 0.0, p.cos()],
    ];
    let rz = [
        [y.cos(), -y.sin(), 0.0],
        [y.sin(), y.cos(), 0.0],
        [0.0, 0.0, 1.0],
    ];
    matmul(rz, matmul(ry, rx))
}

fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// Rotation matrix of a unit quaternion `[w, x, y, z]`, from the textbook formula.
fn quat_matrix([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [
            w * w + x * x - y * y - z * z,
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            w * w - x * x + y * y - z * z,
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            w * w - x * x - y * y + z * z,
        ],
    ]
}

fn assert_matrix_close(a: [[f64; 3]; 3], b: [[f64; 3]; 3], tol: f64, what: &str) {
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (a[i][j] - b[i][j]).abs() < tol,
                "{what}: element ({i},{j}) differs: {a:?} vs {b:?}"
            );
        }
    }
}

fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < tol, "{what}: {a:?} vs {b:?}");
    }
}

/// Writes every kind of record, reads the file back with the mcap crate and
/// compares message by message, then runs the Python checker on it.
#[test]
fn mcap_round_trip_messages_attachments_metadata() {
    let path = out_dir("mcap").join("round_trip.mcap");
    let metadata: BTreeMap<String, String> = [
        ("scenario", "dig_cycle"),
        ("controller", "ppc"),
        ("dt_s", "0.001"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();

    let mut log = McapLog::create(&path, &metadata).unwrap();
    let urdf = urdf_from_bodies("excavator", &excavator_bodies()).unwrap();
    let ch_robot = log
        .channel(
            "/robot_description",
            RobotDescription::NAME,
            RobotDescription::JSON_SCHEMA,
        )
        .unwrap();
    let ch_tf = log
        .channel("/tf", FrameTransforms::NAME, FrameTransforms::JSON_SCHEMA)
        .unwrap();
    let control_schema = control_schema();
    let ch_boom = log
        .channel("/control/boom", "imstwin.Control", &control_schema)
        .unwrap();
    let ch_arm = log
        .channel("/control/arm", "imstwin.Control", &control_schema)
        .unwrap();
    let ch_image = log
        .channel(
            "/snapshot",
            CompressedImage::NAME,
            CompressedImage::JSON_SCHEMA,
        )
        .unwrap();
    let ch_log = log.channel("/log", Log::NAME, Log::JSON_SCHEMA).unwrap();
    // The same topic and schema again gives the same channel.
    assert_eq!(
        log.channel("/control/boom", "imstwin.Control", &control_schema)
            .unwrap(),
        ch_boom
    );

    // What was written, in order: (topic, log time, JSON text).
    let mut expected: Vec<(String, u64, Vec<u8>)> = Vec::new();
    let mut write = |log: &mut McapLog, ch, topic: &str, t_ns: u64, msg: &dyn erased::Json| {
        msg.write_to(log, ch, t_ns);
        expected.push((topic.to_string(), t_ns, msg.to_json()));
    };

    write(
        &mut log,
        ch_robot,
        "/robot_description",
        0,
        &RobotDescription { data: urdf.clone() },
    );
    let mut tf = FrameTransforms {
        transforms: ["base", "boom", "arm", "bucket"]
            .iter()
            .zip(["world", "base", "boom", "arm"])
            .map(|(child, parent)| FrameTransform {
                parent_frame_id: parent.to_string(),
                child_frame_id: child.to_string(),
                ..FrameTransform::default()
            })
            .collect(),
    };
    // 1 s of a run: control at 100 Hz, /tf at 50 Hz.
    for step in 0..=100_u64 {
        let t_ns = step * 10_000_000;
        let t = t_ns as f64 * 1e-9;
        write(&mut log, ch_boom, "/control/boom", t_ns, &control_at(t));
        write(&mut log, ch_arm, "/control/arm", t_ns, &control_at(2.0 * t));
        if step % 2 == 0 {
            for (i, transform) in tf.transforms.iter_mut().enumerate() {
                transform.timestamp = Timestamp::from_ns(t_ns);
                transform.translation = Vector3 {
                    x: 1.0 + i as f64,
                    y: 0.0,
                    z: 0.1 * t,
                };
                let half = 0.25 * t;
                transform.rotation = Quaternion::from_wxyz([half.cos(), 0.0, half.sin(), 0.0]);
            }
            write(&mut log, ch_tf, "/tf", t_ns, &tf);
        }
    }
    let png_bytes = tiny_png();
    let snapshot =
        CompressedImage::png(Timestamp::from_ns(500_000_000), "camera", png_bytes.clone());
    write(&mut log, ch_image, "/snapshot", 500_000_000, &snapshot);
    let warning = Log {
        timestamp: Timestamp::from_ns(750_000_000),
        level: LogLevel::Warning,
        message: "relief valve open on boom_cyl (p_a = 31.2 MPa)".into(),
        name: "hydraulics".into(),
        file: "src/hydraulics/supply.rs".into(),
        line: 42,
    };
    write(&mut log, ch_log, "/log", 750_000_000, &warning);
    let scenario_toml = b"[scenario]\nname = \"dig_cycle\"\nduration_s = 1.0\n".to_vec();
    log.attach("scenario.toml", "application/toml", &scenario_toml, 0, 0)
        .unwrap();
    log.attach(
        "snapshot.png",
        "image/png",
        &png_bytes,
        500_000_000,
        500_000_000,
    )
    .unwrap();
    log.finish().unwrap();

    // Read back every message, in file order.
    let bytes = std::fs::read(&path).unwrap();
    let mut got = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        assert_eq!(channel.message_encoding, "json", "{}", channel.topic);
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema", "{}", channel.topic);
        let expected_schema = match channel.topic.as_str() {
            "/tf" => FrameTransforms::NAME,
            "/snapshot" => CompressedImage::NAME,
            "/log" => Log::NAME,
            "/robot_description" => RobotDescription::NAME,
            _ => "imstwin.Control",
        };
        assert_eq!(schema.name, expected_schema, "{}", channel.topic);
        let _: Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
        assert_eq!(message.publish_time, message.log_time);
        got.push((
            channel.topic.clone(),
            message.log_time,
            message.data.to_vec(),
        ));
    }
    // Same topics, times and JSON text, in the same order; every message parses.
    // (Bytes, not parsed values: serde_json's default float parser may be
    // one ulp off on reading, which is the reader's business, not the log's.)
    assert_eq!(got.len(), expected.len());
    for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert_eq!(
            (&g.0, g.1),
            (&e.0, e.1),
            "message #{i}: topic or time differs"
        );
        assert!(g.2 == e.2, "message #{i} on {}: JSON differs", g.0);
        let parsed: Value =
            serde_json::from_slice(&g.2).unwrap_or_else(|e| panic!("message #{i}: {e}"));
        assert!(parsed.is_object(), "message #{i} is not a JSON object");
    }
    let parsed = |topic: &str| -> Value {
        let (_, _, json) = got.iter().find(|(t, ..)| t == topic).unwrap();
        serde_json::from_slice(json).unwrap()
    };
    // The control fields are all there; the image decodes back to the same
    // PNG bytes; the log level is an integer.
    let boom = parsed("/control/boom");
    for field in control_fields() {
        assert!(boom[&field].is_number(), "/control/boom lacks {field}");
    }
    // And it reads back as the recorder's type, field for field.
    // (serde_json parses floats to within an ulp or so, hence the tolerance.)
    let back: ControlMsg = serde_json::from_value(boom.clone()).unwrap();
    let (back, sent) = (
        serde_json::to_value(back).unwrap(),
        serde_json::to_value(control_at(0.0)).unwrap(),
    );
    for field in control_fields() {
        let (a, b) = (
            back[&field].as_f64().unwrap(),
            sent[&field].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() <= 1e-12 * b.abs().max(1.0),
            "{field}: {a} vs {b}"
        );
    }
    let image: CompressedImage = serde_json::from_value(parsed("/snapshot")).unwrap();
    assert_eq!(image, snapshot);
    assert_eq!(parsed("/log")["level"], 3);
    let tf_read: FrameTransforms = serde_json::from_value(parsed("/tf")).unwrap();
    assert_eq!(tf_read.transforms.len(), 4);
    assert_eq!(tf_read.transforms[1].parent_frame_id, "base");
    let description: RobotDescription =
        serde_json::from_value(parsed("/robot_description")).unwrap();
    assert_eq!(description.data, urdf);

    // Summary: counts, attachments, metadata.
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("finish() wrote a summary");
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, expected.len() as u64);
    assert_eq!(stats.channel_count, 6);
    assert_eq!(
        stats.schema_count, 5,
        "the two control channels share one schema"
    );
    assert_eq!(stats.attachment_count, 2);
    assert_eq!(stats.metadata_count, 1);
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));

    let attachments: Vec<_> = summary
        .attachment_indexes
        .iter()
        .map(|index| mcap::read::attachment(&bytes, index).unwrap())
        .collect();
    assert_eq!(attachments.len(), 2);
    assert_eq!(attachments[0].name, "scenario.toml");
    assert_eq!(attachments[0].media_type, "application/toml");
    assert_eq!(&attachments[0].data[..], &scenario_toml[..]);
    assert_eq!(attachments[0].log_time, 0);
    assert_eq!(attachments[1].name, "snapshot.png");
    assert_eq!(&attachments[1].data[..], &png_bytes[..]);
    assert_eq!(attachments[1].log_time, 500_000_000);

    assert_eq!(summary.metadata_indexes.len(), 1);
    let read_metadata = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(read_metadata.name, METADATA_NAME);
    assert_eq!(read_metadata.metadata, metadata);

    run_python_checker(
        &path,
        &[
            "/robot_description",
            "/tf",
            "/control/boom",
            "/control/arm",
            "/snapshot",
            "/log",
        ],
    );
}

/// Runs tests/check_mcap.py on `path` if python3 with `mcap` is there.
fn run_python_checker(path: &Path, topics: &[&str]) {
    let has_mcap = Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_mcap {
        println!("note: python3 with the 'mcap' package not found; skipped tests/check_mcap.py");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/check_mcap.py");
    let output = Command::new("python3")
        .arg(&script)
        .arg(path)
        .args(topics)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    println!("{stdout}");
    assert!(
        output.status.success(),
        "check_mcap.py failed ({}):\n{stdout}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    // A missing topic must fail the checker, or the check above proves nothing.
    let missing = Command::new("python3")
        .arg(&script)
        .arg(path)
        .arg("/no/such/topic")
        .output()
        .unwrap();
    assert_eq!(
        missing.status.code(),
        Some(1),
        "check_mcap.py accepted a missing topic"
    );
}

/// Chunks reach the file while the run goes on (a crash loses little), are
/// about CHUNK_SIZE_BYTES each, and a long run keeps a bounded chunk size.
#[test]
fn mcap_chunks_stream_to_disk_during_the_run() {
    let path = out_dir("mcap").join("streaming.mcap");
    let mut log = McapLog::create(&path, &BTreeMap::new()).unwrap();
    let schema = control_schema();
    let channels: Vec<_> = ["boom", "arm", "bucket"]
        .iter()
        .map(|joint| {
            log.channel(&format!("/control/{joint}"), "imstwin.Control", &schema)
                .unwrap()
        })
        .collect();
    // 40 s at 100 Hz on three channels: 12000 messages, ~4 MB of JSON.
    let mut written_json_bytes = 0_u64;
    let mut size_at_half = 0;
    for step in 0..4000_u64 {
        let t_ns = step * 10_000_000;
        for &ch in &channels {
            let sample = control_at(t_ns as f64 * 1e-9);
            written_json_bytes += serde_json::to_vec(&sample).unwrap().len() as u64;
            log.write(ch, t_ns, &sample).unwrap();
        }
        if step == 2000 {
            size_at_half = std::fs::metadata(&path).unwrap().len();
        }
    }
    assert!(
        written_json_bytes > 3 * CHUNK_SIZE_BYTES,
        "the test must fill several chunks ({written_json_bytes} B)"
    );
    // By mid-run at least one compressed chunk is on disk.
    assert!(
        size_at_half > 10_000,
        "nothing reached the file by mid-run ({size_at_half} B)"
    );
    log.finish().unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(
        summary.chunk_indexes.len() >= 3,
        "{} chunks",
        summary.chunk_indexes.len()
    );
    for chunk in &summary.chunk_indexes {
        // A chunk closes after the message that crosses the target size.
        assert!(
            chunk.uncompressed_size < CHUNK_SIZE_BYTES + 4096,
            "{chunk:?}"
        );
        assert!(chunk.compressed_size < chunk.uncompressed_size);
    }
    assert_eq!(summary.stats.unwrap().message_count, 12000);
    println!(
        "streaming.mcap: {} chunks, {} B on disk for {} B of JSON",
        summary.chunk_indexes.len(),
        bytes.len(),
        written_json_bytes
    );
}

/// A process killed mid-run (no finish, no drop) leaves a file whose
/// completed chunks still read back.
#[test]
fn mcap_killed_run_keeps_its_finished_chunks() {
    let path = out_dir("mcap").join("killed.mcap");
    let mut log = McapLog::create(&path, &BTreeMap::new()).unwrap();
    let schema = control_schema();
    let ch = log
        .channel("/control/boom", "imstwin.Control", &schema)
        .unwrap();
    let steps = 8000_u64;
    for step in 0..steps {
        log.write(ch, step * 10_000_000, &control_at(step as f64 * 0.01))
            .unwrap();
    }
    // As if the process died here: nothing more reaches the file.
    std::mem::forget(log);

    let bytes = std::fs::read(&path).unwrap();
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let mut recovered = 0_u64;
    for message in mcap::MessageStream::new_with_options(&bytes, options).unwrap() {
        match message {
            Ok(m) => {
                assert_eq!(m.log_time, recovered * 10_000_000, "messages in order");
                recovered += 1;
            }
            // The unfinished tail.
            Err(_) => break,
        }
    }
    // Everything but the last (unwritten) chunk, i.e. a few seconds at most.
    let lost = steps - recovered;
    println!("killed.mcap: recovered {recovered} of {steps} messages");
    assert!(
        recovered > 0 && lost < 4000,
        "recovered {recovered} of {steps}"
    );
}

#[test]
fn mcap_errors_name_the_file() {
    let missing_dir = out_dir("mcap").join("no_such_dir").join("x.mcap");
    let err = McapLog::create(&missing_dir, &BTreeMap::new())
        .err()
        .unwrap();
    assert!(matches!(err, LogError::Io { .. }));
    assert!(err.to_string().contains("no_such_dir"), "{err}");

    let path = out_dir("mcap").join("errors.mcap");
    let mut log = McapLog::create(&path, &BTreeMap::new()).unwrap();
    let err = log
        .write(
            77,
            0,
            &RobotDescription {
                data: String::new(),
            },
        )
        .unwrap_err();
    assert!(matches!(err, LogError::UnknownChannel { channel: 77, .. }));
    assert!(err.to_string().contains("errors.mcap"), "{err}");
    log.finish().unwrap();
}

#[test]
fn foxglove_json_shapes() {
    // Timestamps split at the second.
    assert_eq!(
        Timestamp::from_ns(1_500_000_001),
        Timestamp {
            sec: 1,
            nsec: 500_000_001
        }
    );
    assert_eq!(Timestamp::from_ns(1_500_000_001).as_ns(), 1_500_000_001);
    assert_eq!(
        Timestamp::from_ns(999_999_999),
        Timestamp {
            sec: 0,
            nsec: 999_999_999
        }
    );

    // MuJoCo's [w, x, y, z] lands in Foxglove's x, y, z, w.
    let q = Quaternion::from_wxyz([0.1, 0.2, 0.3, 0.4]);
    assert_eq!((q.x, q.y, q.z, q.w), (0.2, 0.3, 0.4, 0.1));

    let tf = FrameTransforms {
        transforms: vec![FrameTransform {
            timestamp: Timestamp::from_ns(2_000_000_500),
            parent_frame_id: "base".into(),
            child_frame_id: "boom".into(),
            translation: Vector3 {
                x: 1.0,
                y: 2.0,
                z: 3.0,
            },
            rotation: Quaternion::IDENTITY,
        }],
    };
    let json = serde_json::to_value(&tf).unwrap();
    assert_eq!(
        json,
        serde_json::json!({"transforms": [{
            "timestamp": {"sec": 2, "nsec": 500},
            "parent_frame_id": "base", "child_frame_id": "boom",
            "translation": {"x": 1.0, "y": 2.0, "z": 3.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
        }]})
    );

    // Image data is standard base64 in JSON.
    let image = CompressedImage::png(Timestamp::default(), "", vec![0, 1, 2, 250, 251, 255]);
    let json = serde_json::to_value(&image).unwrap();
    assert_eq!(json["data"], "AAEC+vv/");
    assert_eq!(json["format"], "png");
    assert_eq!(
        serde_json::from_value::<CompressedImage>(json).unwrap(),
        image
    );

    // Log levels are integers 1..5 and nothing else parses.
    let levels = [
        LogLevel::Debug,
        LogLevel::Info,
        LogLevel::Warning,
        LogLevel::Error,
        LogLevel::Fatal,
    ];
    for (i, level) in levels.iter().enumerate() {
        assert_eq!(serde_json::to_value(level).unwrap(), i as u64 + 1);
    }
    assert!(serde_json::from_str::<LogLevel>("9").is_err());

    // Every schema is JSON titled with its schema name.
    for (name, schema) in [
        (FrameTransforms::NAME, FrameTransforms::JSON_SCHEMA),
        (CompressedImage::NAME, CompressedImage::JSON_SCHEMA),
        (Log::NAME, Log::JSON_SCHEMA),
        (RobotDescription::NAME, RobotDescription::JSON_SCHEMA),
    ] {
        let value: Value = serde_json::from_str(schema).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(value["title"], name);
        assert_eq!(value["type"], "object");
    }
    let tf_schema: Value = serde_json::from_str(FrameTransforms::JSON_SCHEMA).unwrap();
    let item = &tf_schema["properties"]["transforms"]["items"]["properties"];
    for field in [
        "timestamp",
        "parent_frame_id",
        "child_frame_id",
        "translation",
        "rotation",
    ] {
        assert!(
            item.get(field).is_some(),
            "FrameTransform schema lacks {field}"
        );
    }
    assert_eq!(item["rotation"]["properties"]["w"]["type"], "number");

    let energy: Value = serde_json::from_str(&number_object_schema(
        "imstwin.Energy",
        &["pump_j", "useful_work_j", "balance_error"],
    ))
    .unwrap();
    assert_eq!(energy["title"], "imstwin.Energy");
    assert_eq!(energy["type"], "object");
    assert_eq!(energy["properties"].as_object().unwrap().len(), 3);
    // log: the writer writes NaN as null, so the schema allows it; the
    // description carries the unit of the name's suffix.
    assert_eq!(
        energy["properties"]["useful_work_j"]["type"],
        serde_json::json!(["number", "null"])
    );
    assert_eq!(
        energy["properties"]["useful_work_j"]["description"],
        "useful_work_j [J]"
    );
}

#[test]
fn urdf_round_trips_through_urdf_rs() {
    let bodies = excavator_bodies();
    let text = urdf_from_bodies("excavator", &bodies).unwrap();
    let robot = urdf_rs::read_from_string(&text).unwrap();
    assert_eq!(robot.name, "excavator");

    // One link per body, same names.
    let link_names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(link_names, ["world", "base", "boom", "arm", "bucket"]);

    // Joints: fixed for the welded base, revolute with limits, continuous without.
    let joint = |name: &str| {
        robot
            .joints
            .iter()
            .find(|j| j.name == name)
            .unwrap_or_else(|| panic!("no joint {name}"))
    };
    assert_eq!(robot.joints.len(), 4);
    let base = joint("world_to_base");
    assert_eq!(base.joint_type, urdf_rs::JointType::Fixed);
    assert_eq!(
        (base.parent.link.as_str(), base.child.link.as_str()),
        ("world", "base")
    );
    let boom = joint("boom");
    assert_eq!(boom.joint_type, urdf_rs::JointType::Revolute);
    assert_eq!(
        (boom.parent.link.as_str(), boom.child.link.as_str()),
        ("base", "boom")
    );
    assert_close(
        &[boom.limit.lower, boom.limit.upper],
        &[-0.6, 1.1],
        1e-12,
        "boom limits",
    );
    assert_close(
        &boom.axis.xyz.0,
        &[0.0, 1.0, 0.0],
        1e-12,
        "boom axis normalized",
    );
    assert_eq!(joint("arm").joint_type, urdf_rs::JointType::Continuous);
    let bucket = joint("bucket");
    assert_close(
        &[bucket.limit.lower, bucket.limit.upper],
        &[-1.0, 0.5],
        1e-12,
        "bucket limits",
    );

    // Origins: the body pose in its parent, rotation exact through rpy.
    for body in &bodies[1..] {
        let j = robot
            .joints
            .iter()
            .find(|j| j.child.link == body.name)
            .unwrap();
        assert_close(
            &j.origin.xyz.0,
            &body.pos,
            1e-12,
            &format!("{} origin xyz", body.name),
        );
        assert_matrix_close(
            rpy_matrix(j.origin.rpy.0),
            quat_matrix(normalize(body.quat)),
            1e-9,
            &format!("{} origin rotation", body.name),
        );
    }
    let boom_rpy = joint("boom").origin.rpy.0;
    assert!(
        boom_rpy.iter().all(|a| a.abs() > 0.05),
        "test rotation is non-trivial: {boom_rpy:?}"
    );

    // Visuals: capsule = cylinder + 2 spheres at its ends; sizes are full sizes.
    let boom_link = &robot.links[2];
    assert_eq!(boom_link.visual.len(), 3);
    match boom_link.visual[0].geometry {
        urdf_rs::Geometry::Cylinder { radius, length } => {
            assert_close(&[radius, length], &[0.15, 2.4], 1e-12, "capsule cylinder")
        }
        ref other => panic!("capsule body should be a cylinder, got {other:?}"),
    }
    // The capsule lies along the body x axis, centred at x = 1.2: caps at 0 and 2.4.
    let mut cap_x: Vec<f64> = boom_link.visual[1..]
        .iter()
        .map(|v| v.origin.xyz.0[0])
        .collect();
    cap_x.sort_by(f64::total_cmp);
    assert_close(&cap_x, &[0.0, 2.4], 1e-9, "capsule caps");
    match robot.links[1].visual[0].geometry {
        urdf_rs::Geometry::Box { size } => {
            assert_close(&size.0, &[2.0, 1.6, 0.8], 1e-12, "box size")
        }
        ref other => panic!("base should be a box, got {other:?}"),
    }
    let color = boom_link.visual[0]
        .material
        .as_ref()
        .unwrap()
        .color
        .as_ref()
        .unwrap();
    assert_close(&color.rgba.0, &[0.85, 0.55, 0.1, 1.0], 1e-12, "rgba");
}

#[test]
fn rpy_conversion_matches_urdf_convention() {
    // A non-trivial rotation, through rpy and back.
    let q = normalize([0.7, -0.3, 0.5, 0.4]);
    let rpy = quat_to_rpy(q);
    assert_matrix_close(rpy_matrix(rpy), quat_matrix(q), 1e-12, "quat -> rpy");
    let back = rpy_to_quat(rpy);
    let sign = if back[0] * q[0] < 0.0 { -1.0 } else { 1.0 };
    assert_close(&back.map(|c| sign * c), &q, 1e-12, "rpy -> quat");

    // Known angles: roll 0.3, pitch -0.4, yaw 1.2.
    let known = [0.3, -0.4, 1.2];
    assert_close(&quat_to_rpy(rpy_to_quat(known)), &known, 1e-12, "known rpy");
    assert_matrix_close(
        quat_matrix(rpy_to_quat(known)),
        rpy_matrix(known),
        1e-12,
        "rpy_to_quat",
    );

    // Gimbal lock: pitch +-90 deg still gives the same rotation.
    for pitch in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
        let q = rpy_to_quat([0.7, pitch, -0.2]);
        let rpy = quat_to_rpy(q);
        assert_matrix_close(rpy_matrix(rpy), quat_matrix(q), 1e-9, "gimbal lock");
    }
}

#[test]
fn body_pose_in_parent_inverts_composition() {
    // world_from_parent and parent_from_body, composed into world_from_body.
    let parent_pos = [1.0, -2.0, 0.5];
    let parent_q = normalize([0.8, 0.1, 0.5, -0.2]);
    let local_pos = [0.3, 0.4, -0.1];
    let local_q = normalize([0.6, -0.4, 0.2, 0.3]);
    let r = quat_matrix(parent_q);
    let body_pos: Vec<f64> = (0..3)
        .map(|i| parent_pos[i] + (0..3).map(|k| r[i][k] * local_pos[k]).sum::<f64>())
        .collect();
    // MuJoCo's xquat of the body: world_from_parent * parent_from_body.
    let body_q = hamilton(parent_q, local_q);

    let (pos, q) = body_pose_in_parent(
        parent_pos,
        parent_q,
        [body_pos[0], body_pos[1], body_pos[2]],
        body_q,
    );
    assert_close(&pos, &local_pos, 1e-12, "translation");
    assert_matrix_close(quat_matrix(q), quat_matrix(local_q), 1e-12, "rotation");
    assert!(q[0] >= 0.0, "w kept non-negative");
}

/// Hamilton product of `[w, x, y, z]` quaternions.
fn hamilton(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

#[test]
fn urdf_errors_name_the_body() {
    let mut bodies = excavator_bodies();
    bodies[3].name = "boom".into();
    let err = urdf_from_bodies("excavator", &bodies)
        .unwrap_err()
        .to_string();
    assert!(err.contains("'boom'") && err.contains("twice"), "{err}");

    let mut bodies = excavator_bodies();
    bodies[2].parent = Some(4);
    let err = urdf_from_bodies("excavator", &bodies)
        .unwrap_err()
        .to_string();
    assert!(err.contains("boom") && err.contains("parent"), "{err}");

    let mut bodies = excavator_bodies();
    bodies[4].joint.as_mut().unwrap().range = Some([0.5, -0.5]);
    let err = urdf_from_bodies("excavator", &bodies)
        .unwrap_err()
        .to_string();
    assert!(err.contains("bucket") && err.contains("range"), "{err}");

    let mut bodies = excavator_bodies();
    bodies[2].quat = [0.0; 4];
    let err = urdf_from_bodies("excavator", &bodies)
        .unwrap_err()
        .to_string();
    assert!(err.contains("boom") && err.contains("quat"), "{err}");

    let mut bodies = excavator_bodies();
    bodies[0].name = "ground".into();
    assert!(urdf_from_bodies("excavator", &bodies).is_err());
}

/// Decodes a PNG and returns (width, height, variance of the grey level).
fn png_stats(path: &Path) -> (u32, u32, f64) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let grey: Vec<f64> = buf[..info.buffer_size()]
        .chunks(3)
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let mean = grey.iter().sum::<f64>() / grey.len() as f64;
    let variance = grey.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / grey.len() as f64;
    (info.width, info.height, variance)
}

fn assert_plot(path: &Path, size: (u32, u32)) {
    let (w, h, variance) = png_stats(path);
    assert_eq!((w, h), size, "{}", path.display());
    assert!(
        variance > 50.0,
        "{} looks blank (grey variance {variance:.1})",
        path.display()
    );
}

#[test]
fn plots_render_legible_pngs() {
    let dir = out_dir("plots");
    let ts: Vec<f64> = (0..=1000).map(|i| i as f64 * 0.01).collect();
    let reference: Vec<f64> = ts.iter().map(|t| 0.4 * (0.5 * t).sin()).collect();
    let truth: Vec<f64> = ts
        .iter()
        .map(|t| 0.4 * (0.5 * t).sin() - 0.05 * (-t).exp())
        .collect();
    // A measurement with a gap of NaNs and an infinity.
    let measured: Vec<f64> = truth
        .iter()
        .enumerate()
        .map(|(i, y)| {
            if (400..450).contains(&i) {
                f64::NAN
            } else if i == 700 {
                f64::INFINITY
            } else {
                y + 0.002
            }
        })
        .collect();
    let funnel_upper: Vec<f64> = ts.iter().map(|t| 0.1 * (-2.0 * t).exp() + 0.005).collect();
    let funnel_lower: Vec<f64> = funnel_upper.iter().map(|f| -f).collect();
    let error: Vec<f64> = truth.iter().zip(&reference).map(|(a, b)| a - b).collect();
    let constant = vec![12.5; ts.len()];

    let size = (1000, 600);
    let line = dir.join("line_plot.png");
    line_plot(
        &line,
        "Boom tracking (PPC)",
        "time [s]",
        "boom angle [rad]",
        &[
            Series {
                name: "reference",
                xs: &ts,
                ys: &reference,
                dashed: true,
            },
            Series {
                name: "true position",
                xs: &ts,
                ys: &truth,
                dashed: false,
            },
            Series {
                name: "measured (gap = NaN)",
                xs: &ts,
                ys: &measured,
                dashed: false,
            },
        ],
        size,
    )
    .unwrap();
    assert_plot(&line, size);

    let stacked = dir.join("stacked_line_plots.png");
    let stacked_size = (1000, 900);
    stacked_line_plots(
        &stacked,
        "Boom: tracking error in its funnel, supply pressure",
        &[
            Panel {
                title: "tracking error",
                y_label: "error [rad]",
                series: vec![
                    Series {
                        name: "error",
                        xs: &ts,
                        ys: &error,
                        dashed: false,
                    },
                    Series {
                        name: "funnel upper",
                        xs: &ts,
                        ys: &funnel_upper,
                        dashed: true,
                    },
                    Series {
                        name: "funnel lower",
                        xs: &ts,
                        ys: &funnel_lower,
                        dashed: true,
                    },
                ],
            },
            Panel {
                title: "supply pressure (constant)",
                y_label: "p_s [MPa]",
                series: vec![Series {
                    name: "p_s",
                    xs: &ts,
                    ys: &constant,
                    dashed: false,
                }],
            },
            Panel {
                title: "no data yet",
                y_label: "q [L/min]",
                series: vec![Series {
                    name: "q_relief",
                    xs: &[],
                    ys: &[],
                    dashed: false,
                }],
            },
        ],
        stacked_size,
    )
    .unwrap();
    assert_plot(&stacked, stacked_size);

    let bars = dir.join("bar_chart.png");
    let bar_size = (900, 600);
    bar_chart(
        &bars,
        "Energy per controller (dig cycle)",
        "energy [kJ]",
        &["PPC", "PID", "open loop"],
        &[
            ("pump", vec![182.0, 205.5, 240.1]),
            ("useful work", vec![96.0, 94.2, 90.0]),
            ("throttle loss", vec![61.3, 88.0, 120.4]),
            ("relief loss", vec![4.2, 12.9, f64::NAN]),
            ("stored change", vec![-3.5, 1.0, 2.2]),
        ],
        bar_size,
    )
    .unwrap();
    assert_plot(&bars, bar_size);

    // Degenerate inputs still give a picture (axes, title, legend).
    let empty = dir.join("empty_series.png");
    line_plot(
        &empty,
        "Nothing logged",
        "time [s]",
        "value",
        &[Series {
            name: "none",
            xs: &[],
            ys: &[],
            dashed: false,
        }],
        (400, 300),
    )
    .unwrap();
    assert_plot(&empty, (400, 300));
    let all_nan = dir.join("all_nan.png");
    let nans = vec![f64::NAN; 10];
    line_plot(
        &all_nan,
        "All NaN",
        "time [s]",
        "value",
        &[Series {
            name: "nan",
            xs: &nans,
            ys: &nans,
            dashed: true,
        }],
        (400, 300),
    )
    .unwrap();
    assert_plot(&all_nan, (400, 300));

    // Tiny values (a flow in m^3/s) get scientific tick labels, not "0.0".
    let tiny = dir.join("tiny_values.png");
    let flow: Vec<f64> = ts.iter().map(|t| 2e-5 * (0.8 * t).sin()).collect();
    line_plot(
        &tiny,
        "Boom cylinder flow",
        "time [s]",
        "q_a [m^3/s]",
        &[Series {
            name: "q_a",
            xs: &ts,
            ys: &flow,
            dashed: false,
        }],
        (700, 400),
    )
    .unwrap();
    assert_plot(&tiny, (700, 400));

    // Bad inputs are errors naming the plot.
    let err = bar_chart(
        &dir.join("bad.png"),
        "Bad bars",
        "J",
        &["a", "b"],
        &[("x", vec![1.0])],
        (400, 300),
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("Bad bars") && err.to_string().contains("bad.png"),
        "{err}"
    );
    assert!(line_plot(&dir.join("tiny.png"), "Tiny", "x", "y", &[], (10, 10)).is_err());
    println!("plots in {}", dir.display());
}

/// Object-safe "serialize me" so the round-trip test can keep one list of
/// differently-typed messages.
mod erased {
    use super::*;

    pub trait Json {
        fn write_to(&self, log: &mut McapLog, ch: u16, t_ns: u64);
        fn to_json(&self) -> Vec<u8>;
    }

    impl<T: Serialize> Json for T {
        fn write_to(&self, log: &mut McapLog, ch: u16, t_ns: u64) {
            log.write(ch, t_ns, self).unwrap();
        }
        fn to_json(&self) -> Vec<u8> {
            serde_json::to_vec(self).unwrap()
        }
    }
}
