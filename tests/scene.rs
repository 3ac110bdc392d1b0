//! What the pictures and the 3-D view show of the work: the terrain's
//! surface as it is at each instant (the row under the bucket's plane,
//! cut and heaped), the payload sized from the fill's loose volume, the
//! reference tip path, in a dig-cycle run's MCAP and snapshots.

mod common;

use imstwin::app::{cylinder_glyphs, load_model, load_scenario};
use imstwin::drawing::SoilPart;
use imstwin::mujoco::render::{Image, Renderer};
use imstwin::sim::sample::render_overlay;
use imstwin::sim::Twin;

/// The drag of `scenarios/dig-cycle.toml` runs the reference tip at
/// z = -0.20 m from x = 4.40 to 3.70 m (its waypoints).
const DRAG_DEPTH_M: f64 = 0.20;
/// Bound on the tip's tracking error in the soil [m]: the piston errors
/// the funnels allow (2.5 cm, dig-cycle.toml `l_inf_m`) are bounds on the
/// cylinders; times the lever ratios to the tip (boom ~4.7 m / ~0.35 m,
/// arm ~2.4 m / ~0.3 m) a millimetre at a piston is ~1 cm at the tip: 5 cm
/// is what the pictures must resolve.
const TIP_ERROR_BOUND_M: f64 = 0.05;
/// The dig cycle's bucket is curled and lifted over the spoil heap from
/// 9.8 to 12.3 s (its waypoints): at 12 s the dig is in the bucket.
const LIFTED_S: f64 = 12.0;

fn dig_twin(model: &imstwin::mujoco::Model) -> (Twin, imstwin::scenario::LoadedScenario) {
    let loaded = load_scenario(&common::scenario("dig-cycle.toml"), &[], None).unwrap();
    let twin = Twin::new(model, &loaded.scenario, "c1", "dig-cycle.toml").unwrap();
    (twin, loaded)
}

/// The drawn soil is the terrain as it is: at every 0.1 s of the whole
/// dig cycle the slice the pictures and `/scene` draw is the terrain's
/// row under the bucket's plane, cell for cell (bit for bit), so it
/// changes as the terrain does; at the end it shows the cut and the spoil
/// heap. The cut's cross-section times the cutting width is the bank
/// volume the terrain lost (mass balance: lost mass / bank density),
/// within what the row leaves out: the two edge cells the bucket's side
/// plates half cover (2 x 5 cm of 70 cm) and the trench walls that
/// slumped into the band (a 0.2 m wall settling from vertical to the
/// wall angle fills about h^2 cot(wall) / 2 per side, under 10 % of the
/// 0.7 x 0.2 m cut): 25 %.
#[test]
fn the_drawing_is_the_terrain_as_it_changes() {
    let loaded0 = load_scenario(&common::scenario("dig-cycle.toml"), &[], None).unwrap();
    let model = load_model(&loaded0.mjcf_path).unwrap();
    let (mut twin, loaded) = dig_twin(&model);
    let duration = loaded.scenario.duration;
    let mut revisions = std::collections::BTreeSet::new();
    let mut checked = 0;
    let mut next = 0.1;
    let mut loaded_at = None;
    // The terrain's row under the bucket's plane before each step: the
    // sample describes the state at the step's start.
    let mut row_before: Vec<f64> = Vec::new();
    while twin.time() < duration - 1e-9 {
        {
            let grid = twin.soil().expect("soil is enabled").grid();
            let j = grid.row(0.0);
            row_before.clear();
            row_before.extend((0..grid.nx).map(|i| grid.surface(grid.idx(i, j))));
        }
        twin.step().unwrap();
        if twin.time() + 1e-9 < next {
            continue;
        }
        next += 0.1;
        let soil = twin.soil().expect("soil is enabled");
        let grid = soil.grid();
        let cut = twin.sample().soil_cut.clone().expect("soil is enabled");
        assert_eq!(cut.surface_z_m.len(), grid.nx);
        for (i, z) in row_before.iter().enumerate() {
            assert_eq!(
                cut.surface_z_m[i].to_bits(),
                z.to_bits(),
                "t = {:.3} s: drawn cell {i} of the row is not the terrain's",
                twin.sample().t_s
            );
        }
        revisions.insert(grid.revision);
        checked += 1;
        if loaded_at.is_none() && twin.time() >= LIFTED_S {
            let ledger = soil.ledger();
            let area: f64 = cut.surface_z_m.iter().map(|z| -z.min(0.0) * cut.dx_m).sum();
            loaded_at = Some((
                area * soil.bucket.cut_width_m,
                (ledger.initial_kg - ledger.terrain_kg) / soil.params.density_kg_m3,
                ledger,
            ));
        }
    }
    assert!(checked > 150, "{checked} instants checked");
    assert!(
        revisions.len() > 20,
        "the drawing changed {} times over the dig",
        revisions.len()
    );
    let cut = twin.sample().soil_cut.clone().unwrap();
    let drawing = cut.drawing();
    let boxes = drawing.boxes();
    // The cut: a floor box as deep as the drag.
    let floor = boxes
        .iter()
        .filter(|b| b.2 == SoilPart::CutFloor)
        .map(|b| b.0[2] + 0.5 * b.1[2])
        .fold(f64::INFINITY, f64::min);
    assert!(
        (-floor - DRAG_DEPTH_M).abs() < TIP_ERROR_BOUND_M,
        "the drawn cut is {} m deep, the drag {DRAG_DEPTH_M} m",
        -floor
    );
    // The heap: the dumped soil drawn above the ground.
    let heap_top = boxes
        .iter()
        .map(|b| b.0[2] + 0.5 * b.1[2])
        .fold(f64::NEG_INFINITY, f64::max);
    let row_top = cut
        .surface_z_m
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(row_top > 0.05, "no spoil heap on the row: top {row_top} m");
    assert!(
        (heap_top - row_top).abs() <= 1e-3,
        "the heap is drawn to {heap_top} m, the terrain's is {row_top} m"
    );
    // The row's cut cross-section against the mass the terrain lost.
    let (cut_m3, lost_m3, ledger) = loaded_at.unwrap();
    println!("at {LIFTED_S} s: drawn cut {cut_m3:.4} m^3, terrain lost {lost_m3:.4} m^3 of bank soil; {ledger:?}");
    assert!(lost_m3 > 0.05, "the bucket lifted {lost_m3} m^3");
    assert!(
        (cut_m3 / lost_m3 - 1.0).abs() < 0.25,
        "drawn cut {cut_m3} m^3, the terrain lost {lost_m3} m^3"
    );
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("field {k} in {v}"))
}

/// In the MCAP: `/scene` draws the terrain's cut as deep as the drag (the
/// deepest cell of the terrain's row at that instant, to the drawn
/// millimetre) and the payload as a box of the fill's loose volume;
/// `/reference_path` is the scenario's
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
    // The floor of the cut: the tops of the cubes of the cut floor's colour.
    let cut_color = imstwin::drawing::CUT_COLOR;
    let tops: Vec<f64> = soil["cubes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| {
            let col = &c["color"];
            ["r", "g", "b"]
                .iter()
                .zip(cut_color)
                .all(|(k, v)| (num(col, k) - v).abs() < 1e-9)
        })
        .map(|c| num(&c["pose"]["position"], "z") + 0.5 * num(&c["size"], "z"))
        .collect();
    assert!(!tops.is_empty(), "no cut floor drawn");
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
    // The same run in this process, to the last /scene's instant: the box
    // holds the fill's loose volume (mass / loose density), no more than
    // the bucket's rated heaped capacity.
    let loaded = load_scenario(&common::scenario("dig-cycle.toml"), &[], None).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "dig-cycle.toml").unwrap();
    while ((twin.sample().t_s * 1e9).round() as u64) < *t_last {
        twin.step().unwrap();
    }
    let soil = twin.soil().unwrap();
    let loose = soil.params.loose_density_kg_m3();
    let payload_kg = twin.sample().payload_kg;
    let expected = payload_kg / loose;
    let row_min = twin
        .sample()
        .soil_cut
        .as_ref()
        .unwrap()
        .surface_z_m
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert!(
        (deepest - (row_min * 1e3).round() / 1e3).abs() < 1e-6,
        "the drawn cut reaches {deepest} m, the terrain {row_min} m"
    );
    assert!(payload_kg > 0.0 && payload_kg <= soil.rated_kg() * (1.0 + 1e-9));
    assert!(
        (volume / expected - 1.0).abs() < 5e-3,
        "payload box {volume} m^3, {payload_kg} kg of {loose} kg/m^3 loose soil is {expected} m^3"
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
