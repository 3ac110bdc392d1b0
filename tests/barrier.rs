//! The barrier's slope limit (docs/controllers.md, "Barrier slope limit"):
//! C1's step-1 surface, the funnel transform G, is continued as a straight
//! line where its slope reaches `limit r0`, and the automatic limit is the
//! largest position-loop gain that keeps a 45 degree phase margin behind
//! the loop's lags with the rated payload in the bucket, all from the
//! nominal model.

mod common;
use common::*;
use imstwin::control::{C1Params, PlantNominal};
use std::f64::consts::PI;

/// The automatic limit is `max(1, (pi/4) / (c1 T))` with T the sum of the
/// loop's lags, each worked out here from the nominal model by hand.
#[test]
fn automatic_limit_is_the_45_degree_margin_of_the_lag_sum() {
    let p = C1Params::default();
    let n = PlantNominal {
        mass_eq_kg: 3000.0,
        mass_eq_rated_kg: 9000.0,
        io_latency_s: 0.002,
        ..PlantNominal::default()
    };
    let dt = 0.01;
    let v_a = n.dead_volume_a_m3 + 0.5 * n.area_a_m2 * n.stroke_m;
    let v_b = n.dead_volume_b_m3 + 0.5 * n.area_b_m2 * n.stroke_m;
    let w_h = (n.bulk_modulus_pa * (n.area_a_m2.powi(2) / v_a + n.area_b_m2.powi(2) / v_b)
        / 9000.0)
        .sqrt();
    let zeta_h = (p.c2 + p.c3) / (2.0 * (p.c2 * p.c3 + w_h * w_h).sqrt());
    let spool = 2.0 * n.spool_damping / (2.0 * PI * n.spool_bandwidth_hz);
    let lag = dt / 2.0 + 0.002 + spool + p.tau2_s + p.tau3_s + 2.0 * zeta_h / w_h;
    let filter = 1.0 / (2.0 * PI * p.ppc_gain_filter_hz);
    let want = ((PI / 4.0) / (p.c1 * (lag + filter))).max(1.0);
    let (w, z) = p.oil_column(&n);
    assert!((w / w_h - 1.0).abs() < 1e-12 && (z / zeta_h - 1.0).abs() < 1e-12);
    assert!((p.loop_lag_s(&n, dt) / lag - 1.0).abs() < 1e-12);
    let got = p.auto_barrier_slope_limit(&n, dt);
    assert!((got / want - 1.0).abs() < 1e-12, "{got} against {want}");
    assert!(got > 1.0, "this loop has margin to spare: {got}");
    // Four times the rated mass halves the oil column's frequency, and a
    // slower column leaves less margin: the limit falls.
    let heavy = PlantNominal {
        mass_eq_rated_kg: 36000.0,
        ..n.clone()
    };
    assert!((p.oil_column(&heavy).0 / w - 0.5).abs() < 1e-12);
    assert!(p.auto_barrier_slope_limit(&heavy, dt) < got);
    // A loop whose lags already use the margin at c1 stays linear (1).
    let slow = C1Params {
        tau2_s: 0.5,
        ..C1Params::default()
    };
    assert_eq!(slow.auto_barrier_slope_limit(&n, dt), 1.0);
    // with_nominal resolves "auto" on the delay-scaled gains.
    let resolved = p.with_nominal(&n, dt);
    let scaled = C1Params {
        c1: resolved.c1,
        c2: resolved.c2,
        c3: resolved.c3,
        ..C1Params::default()
    };
    assert_eq!(
        resolved.slope_limit(),
        scaled.auto_barrier_slope_limit(&n, dt)
    );
}

/// The rated payload defaults to the MJCF bucket's heaped capacity in the
/// densest loose soil class, and writing that value as the key changes
/// nothing (an override that restates its default).
#[test]
fn rated_payload_default_is_the_heaped_bucket_and_restating_it_changes_nothing() {
    use imstwin::app::{load_model, load_scenario};
    let path = scenario("payload/pick-place.toml");
    let loaded = load_scenario(&path, &[], Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let kg = imstwin::sim::rated_payload_kg(&model, &loaded.scenario);
    // Heaped capacity 0.27-0.31 m^3 (terrain::bucket's geometry test) times
    // the dense sand's loose density 1750 / 1.15 kg/m^3.
    let rho = 1750.0 / 1.15;
    assert!(kg > 0.27 * rho && kg < 0.31 * rho, "{kg} kg");
    let short = ["duration=3.0", "snapshots.times=[]"];
    let a = run_metrics("payload/pick-place.toml", &short, Some("c1"));
    let restated = format!("controller.nominal.rated_payload_kg={kg:?}");
    let b = run_metrics(
        "payload/pick-place.toml",
        &[short[0], short[1], &restated],
        Some("c1"),
    );
    assert_eq!(
        serde_json::to_string(&a.joints).unwrap(),
        serde_json::to_string(&b.joints).unwrap()
    );
    // A different rated payload is another controller.
    let c = run_metrics(
        "payload/pick-place.toml",
        &[
            short[0],
            short[1],
            "controller.nominal.rated_payload_kg=3000.0",
        ],
        Some("c1"),
    );
    assert_ne!(
        serde_json::to_string(&a.joints).unwrap(),
        serde_json::to_string(&c.joints).unwrap()
    );
}

/// A loop with a phase margin of 45 degrees amplifies a disturbance at its
/// crossover by at most `1 / (2 sin(22.5 deg)) = 1.31` (the distance of the
/// Nyquist curve from -1 is at least `2 sin(PM/2)` there). So C1, whose
/// barrier adds gain only up to that margin, tracks no worse than 1.31x its
/// own linear loop (the gain-matched C2) on the loaded pick-and-place of the
/// design set. The barrier without the limit (capped gain 2, no slope
/// limit) breaks that bound: the test can tell.
#[test]
fn barrier_is_never_much_worse_than_its_linear_loop_with_a_loaded_bucket() {
    let bound = 1.0 / (2.0 * (PI / 8.0).sin());
    let seeds = [1u64, 2];
    let mean = |controller: &str, extra: &[String]| {
        let mut acc = [0.0; 3];
        for s in seeds {
            let mut set = vec![format!("seed={s}"), "snapshots.times=[]".to_string()];
            set.extend(extra.iter().cloned());
            let set: Vec<&str> = set.iter().map(String::as_str).collect();
            let m = run_metrics("payload/pick-place.toml", &set, Some(controller));
            for (j, name) in JOINTS.iter().enumerate() {
                acc[j] += m.joints[*name].mae_deg / seeds.len() as f64;
            }
        }
        acc
    };
    let linear = mean("c2-matched", &[]);
    let c1 = mean("c1", &[]);
    let unlimited: Vec<String> = JOINTS
        .iter()
        .flat_map(|j| {
            [
                format!("controller.c1.{j}.ppc_gain_cap=2.0"),
                format!("controller.c1.{j}.barrier_slope_limit=1e6"),
            ]
        })
        .collect();
    let old = mean("c1", &unlimited);
    println!("c2-matched {linear:.4?}, c1 {c1:.4?}, unlimited barrier {old:.4?} deg");
    for j in 0..3 {
        assert!(
            c1[j] <= bound * linear[j],
            "{}: C1 {:.4} deg above {bound:.2}x its linear loop's {:.4}",
            JOINTS[j],
            c1[j],
            linear[j]
        );
    }
    assert!(
        (0..3).any(|j| old[j] > bound * linear[j]),
        "the unlimited barrier should break the bound: {old:.4?} against {linear:.4?}"
    );
}
