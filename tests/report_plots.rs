//! `compare`'s error plots are drawn at the error's scale: the funnel,
//! which opens at ~100 mm, is clipped to a few times its steady bound, and
//! a last panel overlays every controller's error (the paper's Figures
//! 7-8).

mod common;

use imstwin::log::report::{clip_funnel, FUNNEL_CLIP};

#[test]
fn the_funnel_is_clipped_to_a_few_times_its_steady_bound() {
    let upper = [100.0, 40.0, 5.0, 1.2, 1.0, f64::NAN, 1.0];
    let got = clip_funnel(&upper);
    let bound = FUNNEL_CLIP * 1.0;
    assert_eq!(got[0], bound);
    assert_eq!(got[1], bound);
    assert_eq!(got[3], 1.2);
    assert!(got[5].is_nan());
    let lower: Vec<f64> = upper.iter().map(|v| -v).collect();
    assert_eq!(clip_funnel(&lower)[0], -bound);
}

#[test]
fn compare_writes_the_error_plots() {
    let dir = common::temp_dir("compare-plots");
    let (code, _, err) = common::run_cli(&[
        "compare",
        common::scenario("flat-ground.toml").to_str().unwrap(),
        "--controllers",
        "c1,pid",
        "--out-dir",
        dir.to_str().unwrap(),
        "--quiet",
        "--set",
        "duration=3",
        "--set",
        "snapshots.times=[]",
    ]);
    assert_eq!(code, 0, "{err}");
    for j in ["boom", "arm", "bucket"] {
        let png = std::fs::read(dir.join(format!("error_funnel_{j}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG"), "{j}");
    }
}
