//! The lean physics model (`Model::load_physics`: the MJCF without its
//! visual-only geoms) against the full one (`Model::load`): same masses and
//! inertias bit for bit, bare-step trajectories bitwise identical without
//! contact and within 1e-9 with bucket-floor contacts, poses copied across
//! for pictures, and the guards that refuse a model of another layout.

use imstwin::mujoco::{Data, MjError, Model, ObjKind};
use imstwin::sim::{CylinderMap, JointIds};

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml");

fn models() -> (Model, Model) {
    (
        Model::load(SCENE).expect("full model loads"),
        Model::load_physics(SCENE).expect("lean model loads"),
    )
}

/// Cylinder forces that hold the front still at its current pose, plus
/// `extra_n` on each cylinder, indexed by actuator. Four-bar: the bucket
/// tendon spans the arm and the side link, so its moment on the `bucket`
/// dof is zero; the holding force goes through the linkage chain
/// (`CylinderMap::holding_force_n`: reduced bias / chain slope dL/dq).
fn holding_ctrl(d: &mut Data<'_>, extra_n: [f64; 3]) -> [f64; 3] {
    d.forward().unwrap();
    let m = d.model();
    let mut out = [0.0; 3];
    for (j, name) in ["boom", "arm", "bucket"].iter().enumerate() {
        let ids = JointIds::find(m, name).unwrap();
        let map = CylinderMap::build(m, &ids, 181).unwrap();
        let f = map.holding_force_n(d, &ids);
        assert!(f.is_finite(), "{name}: holding force {f} N");
        out[ids.actuator] = f + extra_n[j];
    }
    out
}

/// Step both datas with the same cylinder forces; returns the largest
/// |qpos| difference, whether any contact occurred, and the steps run.
fn run_pair(full: &Model, lean: &Model, extra_n: [f64; 3], steps: usize) -> (f64, usize, bool) {
    let mut df = Data::new(full).unwrap();
    let mut dl = Data::new(lean).unwrap();
    let ctrl = holding_ctrl(&mut df, extra_n);
    assert_eq!(ctrl, holding_ctrl(&mut dl, extra_n), "same holding forces");
    let mut worst = 0.0f64;
    let mut contacts = 0;
    let mut bitwise = true;
    for k in 0..steps {
        // A slow swing on top, so every joint moves.
        let s = (k as f64 * 1e-3 * 3.0).sin();
        for (i, c) in ctrl.iter().enumerate() {
            df.ctrl_mut()[i] = c * (1.0 + 0.02 * s);
            dl.ctrl_mut()[i] = c * (1.0 + 0.02 * s);
        }
        df.step().unwrap();
        dl.step().unwrap();
        assert_eq!(df.ncon(), dl.ncon(), "same contacts at step {k}");
        contacts = contacts.max(df.ncon());
        for (a, b) in df.qpos().iter().zip(dl.qpos()) {
            worst = worst.max((a - b).abs());
            bitwise &= a.to_bits() == b.to_bits();
        }
        for (a, b) in df.qvel().iter().zip(dl.qvel()) {
            bitwise &= a.to_bits() == b.to_bits();
        }
    }
    (worst, contacts, bitwise)
}

#[test]
fn lean_model_drops_only_visual_geoms() {
    let (full, lean) = models();
    // Every geom left in the lean model can collide (the bucket's four
    // collision geoms and the floor); the full one has the visual ones too.
    assert!(
        lean.ngeom() < full.ngeom(),
        "{} vs {}",
        lean.ngeom(),
        full.ngeom()
    );
    for g in 0..lean.ngeom() {
        let (contype, conaffinity, _) = lean.geom_filter(g).unwrap();
        assert!(
            contype != 0 || conaffinity != 0,
            "lean geom {g} cannot collide"
        );
    }
    let collidable = |m: &Model| {
        (0..m.ngeom())
            .filter(|&g| {
                let (a, b, _) = m.geom_filter(g).unwrap();
                a != 0 || b != 0
            })
            .count()
    };
    assert_eq!(collidable(&full), lean.ngeom());
    for name in ["floor", "bucket_edge", "bucket_bottom"] {
        full.id(ObjKind::Geom, name).unwrap();
        lean.id(ObjKind::Geom, name).unwrap();
    }
    // Ids of everything else are the full model's.
    for (kind, n) in [
        (ObjKind::Body, full.nbody()),
        (ObjKind::Joint, full.njnt()),
        (ObjKind::Site, full.nsite()),
        (ObjKind::Tendon, full.ntendon()),
        (ObjKind::Actuator, full.nu()),
    ] {
        for i in 0..n {
            assert_eq!(full.name(kind, i), lean.name(kind, i), "{kind:?} {i}");
        }
    }
}

#[test]
fn lean_model_has_the_same_masses_and_inertias() {
    let (full, lean) = models();
    full.check_same_physics(&lean).expect("same physics");
    // The same, spelled out for the arrays a reader checks first.
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(full.body_mass()), bits(lean.body_mass()));
    assert_eq!(
        bits(&full.body_inertia().concat()),
        bits(&lean.body_inertia().concat())
    );
    assert_eq!(bits(full.dof_m0()), bits(lean.dof_m0()));
    assert!(full.dof_m0().iter().all(|&m| m > 0.0));
}

#[test]
fn no_contact_trajectory_is_bitwise_identical() {
    let (full, lean) = models();
    // Boom pushed up 3 kN over holding: the bucket leaves the ground
    // (5 cm clear at home) and never comes back within 1.5 s.
    let (worst, contacts, bitwise) = run_pair(&full, &lean, [3000.0, 0.0, 0.0], 1500);
    assert_eq!(contacts, 0, "this motion must not touch the floor");
    assert!(bitwise, "qpos/qvel differ, by up to {worst:e} rad");
}

#[test]
fn contact_trajectory_agrees_to_1e_9() {
    let (full, lean) = models();
    // Boom pulled down 20 kN under holding: the bucket hits the floor
    // (5 cm below it at home) and stays on it.
    let (worst, contacts, bitwise) = run_pair(&full, &lean, [-20000.0, 0.0, 0.0], 1500);
    eprintln!(
        "with contacts: up to {contacts} contacts, worst |dq| {worst:e} rad, bitwise {bitwise}"
    );
    assert!(contacts > 0, "this motion must touch the floor");
    assert!(
        worst <= 1e-9,
        "lean and full differ by {worst:e} rad with contacts"
    );
}

#[test]
fn pose_copies_from_lean_to_full_for_pictures() {
    let (full, lean) = models();
    let mut dl = Data::new(&lean).unwrap();
    let ctrl = holding_ctrl(&mut dl, [2000.0, -1500.0, 800.0]);
    dl.ctrl_mut().copy_from_slice(&ctrl);
    for _ in 0..300 {
        dl.step().unwrap();
    }
    dl.kinematics().unwrap();
    let mut df = Data::new(&full).unwrap();
    df.copy_pose_from(&dl).unwrap();
    assert_eq!(df.time(), dl.time());
    assert_eq!(df.qpos(), dl.qpos());
    // The pins the cylinder glyphs are drawn between land on the same spot.
    assert_eq!(df.site_xpos(), dl.site_xpos());
    assert_eq!(df.xpos(), dl.xpos());
}

#[test]
fn guards_refuse_models_that_differ() {
    let (full, lean) = models();
    // Same physics, other layout: a Data of the lean model is not one of
    // the full model (the renderer relies on this).
    match full.check_same_layout(&lean) {
        Err(MjError::ModelMismatch(m)) => assert!(m.contains("ngeom"), "{m}"),
        other => panic!("expected a layout mismatch, got {other:?}"),
    }
    // Another mass: not the same physics, and the error names the array.
    let mut heavier = Data::with_private_model(&lean).unwrap();
    let payload = lean.id(ObjKind::Body, "payload").unwrap();
    heavier
        .set_body_inertial(payload, 100.0, [1.0, 1.0, 1.0])
        .unwrap();
    match full.check_same_physics(heavier.model()) {
        Err(MjError::ModelMismatch(m)) => assert!(m.starts_with("body_mass"), "{m}"),
        other => panic!("expected a mass mismatch, got {other:?}"),
    }
    // A model of another machine: the state layout differs.
    let dir = std::env::temp_dir().join(format!("imstwin-lean-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let other = dir.join("pendulum.xml");
    std::fs::write(
        &other,
        r#"<mujoco><worldbody><body><joint type="hinge"/><geom type="sphere" size="0.1" mass="1"/></body></worldbody></mujoco>"#,
    )
    .unwrap();
    let pendulum = Model::load_physics(&other).unwrap();
    let dp = Data::new(&pendulum).unwrap();
    let mut df = Data::new(&full).unwrap();
    match df.copy_pose_from(&dp) {
        Err(MjError::ModelMismatch(m)) => assert!(m.starts_with("nq"), "{m}"),
        other => panic!("expected a state mismatch, got {other:?}"),
    }
    // Its only geom is its mass (no <inertial>): the lean load keeps it.
    assert_eq!(pendulum.ngeom(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The twin itself on the lean model: every metric of a run that makes no
/// contact is bit for bit the full model's (wall clock aside). Flat ground
/// (bucket above the floor throughout) and the open-loop step, each under
/// its own controller, shortened to 3 s to keep the test quick.
#[test]
fn twin_metrics_are_identical_on_the_lean_model() {
    use imstwin::app::{load_model, load_physics_model, load_scenario, run_loaded, RunOptions};
    for file in ["flat-ground.toml", "open-loop-step.toml"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(file);
        let set = ["duration=3.0".to_string(), "snapshots.times=[]".to_string()];
        let loaded = load_scenario(&path, &set, None).unwrap();
        let full = load_model(&loaded.mjcf_path).unwrap();
        let lean = load_physics_model(&loaded.mjcf_path).unwrap();
        let opts = RunOptions {
            mcap: None,
            progress: false,
            stop: None,
            command_line: String::new(),
            trace: false,
            snapshots: false,
            log: Default::default(),
            realtime: false,
        };
        let a = run_loaded(&full, &loaded, &opts).unwrap();
        let b = run_loaded(&lean, &loaded, &opts).unwrap();
        assert!(a.stopped.is_none() && b.stopped.is_none(), "{file}");
        let json =
            |m: &imstwin::sim::Metrics| serde_json::to_string(&m.without_wall_clock()).unwrap();
        assert_eq!(json(&a.metrics), json(&b.metrics), "{file}: metrics differ");
    }
}
