//! The snapshot command end to end: a real PNG through OSMesa, headless.

use std::process::Command;

fn imstwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_imstwin"))
}

#[test]
fn snapshot_writes_a_png_of_the_requested_size_that_is_not_blank() {
    let dir = std::env::temp_dir().join(format!("imstwin-snap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("s.png");
    let status = imstwin()
        .args(["snapshot", "--out"])
        .arg(&out)
        .args(["--width", "320", "--height", "240"])
        .env_remove("DISPLAY")
        .status()
        .unwrap();
    assert!(status.success());
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (320, 240));
    let px = &buf[..info.buffer_size()];
    let mean = px.iter().map(|&v| v as f64).sum::<f64>() / px.len() as f64;
    let spread =
        (px.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / px.len() as f64).sqrt();
    assert!(spread > 20.0, "picture looks blank: pixel spread {spread}");
    // The machine is yellow: some pixels must be strongly yellow (R, G high, B low).
    let yellow = px
        .chunks_exact(3)
        .filter(|p| p[0] > 180 && p[1] > 120 && p[2] < 80)
        .count();
    assert!(
        yellow > 500,
        "only {yellow} yellow pixels: is the machine in the picture?"
    );
}

#[test]
fn snapshot_refuses_a_size_beyond_the_offscreen_buffer() {
    let out = std::env::temp_dir().join("imstwin-too-big.png");
    let o = imstwin()
        .args(["snapshot", "--out"])
        .arg(&out)
        .args(["--width", "5000", "--height", "100"])
        .output()
        .unwrap();
    // Bad input: exit 2 (docs/errors.md), nothing written.
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("5000x100") && err.contains("offwidth"),
        "{err}"
    );
}
