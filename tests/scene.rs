//! What the pictures and the 3-D view show of the work (issue 15, item 9):
//! the soil's cut from the soil model's state, the payload sized from its
//! mass, the reference tip path, in a dig-cycle run's MCAP and snapshots.

mod common;

use imstwin::app::{cylinder_glyphs, load_model, load_scenario};
use imstwin::mujoco::render::{Image, Renderer};
use imstwin::sim::disturbance::CUT_DX_M;
use imstwin::sim::sample::render_overlay;
use imstwin::sim::Twin;

/// The drag of `scenarios/dig-cycle.toml` runs the reference tip at
/// z = -0.20 m from x = 4.40 to 3.70 m (its waypoints); the cut there is
/// that deep give or take the tip's tracking error (measured below).
const DRAG_DEPTH_M: f64 = 0.20;
const DRAG_X_M: [f64; 2] = [3.70, 4.40];
/// Bound on the tip's tracking error in the soil [m]: the piston errors
/// the funnels allow (2.4 mm, dig-cycle.toml) times the lever ratios to the
/// tip (boom ~4.7 m / ~0.35 m, arm ~2.4 m / ~0.3 m) add up to ~5 cm; the
/// first test measures it on the run.
const TIP_ERROR_BOUND_M: f64 = 0.05;

/// The cut is the lowest the tip has been over each bin: checked against
/// the tip positions of every step, kept here independently (per 5 cm bin,
/// the lowest sampled tip height; the soil model also lowers the bins
/// between two samples, by at most the ~1 mm the tip moves in a step).
#[test]
fn the_cut_is_the_lowest_the_tip_has_been_along_x() {
    let loaded = load_scenario(&common::scenario("dig-cycle.toml"), &[], None).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "dig-cycle.toml").unwrap();
    let path = twin.scene_setup().unwrap().reference_tip_path_m;
    let mut lowest = std::collections::BTreeMap::<i64, f64>::new();
    let mut tip_error: f64 = 0.0;
    while twin.time() < 9.0 {
        twin.step().unwrap();
        let (t, tip) = (twin.sample().t_s, twin.sample().tip_m);
        // The path is sampled at 20 Hz from t = 0: compare on its instants.
        let k = (t * 20.0).round();
        if (t * 20.0 - k).abs() < 1e-6 {
            let p = path[k as usize];
            let e = ((tip[0] - p[0]).powi(2) + (tip[2] - p[2]).powi(2)).sqrt();
            tip_error = tip_error.max(e);
        }
        let k = (tip[0] / CUT_DX_M).floor() as i64;
        let z = lowest.entry(k).or_insert(0.0);
        *z = z.min(tip[2]);
    }
    let cut = twin.sample().soil_cut.clone().expect("soil is enabled");
    let mut compared = 0;
    for (k, z) in &lowest {
        let x = (*k as f64 + 0.5) * CUT_DX_M;
        let s = cut.surface_at(x);
        assert!(
            s <= *z + 1e-12 && s >= z - 2e-3,
            "bin at x = {x:.3} m: cut surface {s} m, lowest tip {z} m"
        );
        compared += 1;
    }
    assert!(compared > 10, "{compared} bins compared");
    assert!(
        tip_error < TIP_ERROR_BOUND_M,
        "tip tracking error {tip_error} m"
    );
    println!("tip tracking error up to {tip_error:.4} m");
    // The drag's depth over the drag's stretch.
    for k in 0..14 {
        let x = DRAG_X_M[0] + CUT_DX_M * (k as f64 + 0.5);
        let depth = cut.ground_z_m - cut.surface_at(x);
        assert!(
            (depth - DRAG_DEPTH_M).abs() <= tip_error,
            "cut depth at x = {x:.3} m: {depth} m, the drag runs at {DRAG_DEPTH_M} m (tip error {tip_error} m)"
        );
    }
    assert!((cut.max_depth_m() - DRAG_DEPTH_M).abs() <= tip_error);
    // Nothing is cut where the tip never went below the ground.
    assert_eq!(cut.surface_at(6.0), cut.ground_z_m);
    assert_eq!(cut.surface_at(1.0), cut.ground_z_m);
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("field {k} in {v}"))
}

/// In the MCAP: `/scene` draws the cut as deep as the drag and the payload
/// as a box of the payload's volume (mass / soil density, 380 kg / 1600
/// kg/m^3 once the bucket is full); `/reference_path` is the scenario's
/// tip path (its lowest point the drag depth, its highest "over the cut");
/// the 3-D channels are `foxglove.SceneUpdate`.
#[test]
fn the_mcap_draws_the_cut_the_payload_and_the_reference_path() {
    let mcap = common::run_to_mcap("scene", "dig-cycle.toml", "9.5", "[]");
    let bytes = std::fs::read(&mcap).unwrap();
    let mut scene = Vec::new();
    let mut path = Vec::new();
    let mut cylinders = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone());
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.as_str() {
            "/scene" => scene.push((m.log_time, v)),
            "/reference_path" => path.push((m.log_time, v)),
            "/cylinders" => cylinders += 1,
            _ => continue,
        }
        assert_eq!(schema.as_deref(), Some("foxglove.SceneUpdate"));
    }
    // /cylinders with every /tf (50 Hz over 9.5 s).
    assert!(cylinders >= 470, "{cylinders} /cylinders messages");
    // /scene: written when it changes, at most 10 Hz.
    assert!(scene.len() >= 10, "{} /scene messages", scene.len());
    for w in scene.windows(2) {
        assert!(w[1].0 - w[0].0 >= 99_000_000, "/scene faster than 10 Hz");
    }
    let (t_last, last) = scene.last().unwrap();
    assert!(*t_last > 8_800_000_000, "the last /scene is at {t_last} ns");
    let entity = |id: &str| {
        last["entities"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["id"] == id)
            .cloned()
            .unwrap_or_else(|| panic!("no {id} entity in {last}"))
    };
    let soil = entity("soil");
    assert_eq!(soil["frame_id"], "world");
    let tops: Vec<f64> = soil["cubes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| num(&c["pose"]["position"], "z") + 0.5 * num(&c["size"], "z"))
        .collect();
    let deepest = tops.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        (-deepest - DRAG_DEPTH_M).abs() < TIP_ERROR_BOUND_M,
        "the drawn cut is {} m deep, the drag {DRAG_DEPTH_M} m",
        -deepest
    );
    let payload = entity("payload");
    assert_eq!(payload["frame_id"], "payload");
    assert_eq!(payload["frame_locked"], true);
    let size = &payload["cubes"][0]["size"];
    let volume = num(size, "x") * num(size, "y") * num(size, "z");
    let expected = 380.0 / 1600.0;
    assert!(
        (volume / expected - 1.0).abs() < 5e-3,
        "payload box {volume} m^3, 380 kg of 1600 kg/m^3 soil is {expected} m^3"
    );
    // Before the load comes in (t < 4.3 s), the payload is deleted.
    let (_, first) = &scene[0];
    assert_eq!(first["deletions"][0]["id"], "payload");

    assert_eq!(path.len(), 1, "/reference_path once");
    assert_eq!(path[0].0, 0);
    let points = path[0].1["entities"][0]["lines"][0]["points"]
        .as_array()
        .unwrap()
        .clone();
    // 20 Hz over the run's 9.5 s.
    assert!(points.len() > 190, "{} path points", points.len());
    let zs: Vec<f64> = points.iter().map(|p| num(p, "z")).collect();
    let (lo, hi) = zs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
            (a.min(*z), b.max(*z))
        });
    assert!(
        (lo + DRAG_DEPTH_M).abs() < 2e-3,
        "path's lowest point {lo} m"
    );
    // Up to 9.5 s the highest waypoint is "over the cut", 0.30 m at 2.8 s.
    assert!((hi - 0.30).abs() < 2e-3, "path's highest point {hi} m");
}

/// Pixels that look like soil: brown (red > green > blue, each step of
/// 15..90 in 8-bit, under the renderer's lighting), not the machine's
/// yellow (green - blue > 100) nor the grey steel.
fn soil_pixels(img: &Image) -> usize {
    img.rgb
        .chunks_exact(3)
        .filter(|p| {
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            (15..=90).contains(&(r - g)) && (15..=90).contains(&(g - b))
        })
        .count()
}

/// The snapshot mid-dig shows the soil, the payload and the path: with the
/// overlay a large share of the picture is soil-coloured (the bed fills the
/// lower part of the overview camera's view), without it almost none is
/// (the checkered floor is blue-grey).
#[test]
fn the_dig_snapshot_shows_the_soil_and_the_payload() {
    let loaded = load_scenario(&common::scenario("dig-cycle.toml"), &[], None).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "dig-cycle.toml").unwrap();
    while twin.time() < 8.8 {
        twin.step().unwrap();
    }
    let glyphs = cylinder_glyphs(&model, &loaded.mjcf_path, &loaded.scenario).unwrap();
    let setup = twin.scene_setup().unwrap();
    let overlay = render_overlay(&setup, twin.sample());
    assert!(overlay.payload.is_some(), "the bucket is full at 8.8 s");
    assert!(overlay.world_boxes.len() > 5);
    assert!(overlay.path_m.len() > 300);
    let mut r = Renderer::new(&model, 320, 240).unwrap();
    let bare = r
        .render(twin.data_mut(), Some("overview"), &glyphs)
        .unwrap();
    let drawn = r
        .render_with(twin.data_mut(), Some("overview"), &glyphs, &overlay)
        .unwrap();
    let n = (320 * 240) as f64;
    let (bare_soil, drawn_soil) = (
        soil_pixels(&bare) as f64 / n,
        soil_pixels(&drawn) as f64 / n,
    );
    assert!(
        bare_soil < 0.02,
        "{bare_soil} of the bare picture looks like soil"
    );
    assert!(
        drawn_soil > 0.2,
        "only {drawn_soil} of the picture with the overlay is soil-coloured"
    );
    if let Ok(p) = std::env::var("IMSTWIN_DIG_PNG") {
        std::fs::write(&p, drawn.encode_png().unwrap()).unwrap();
    }
}
