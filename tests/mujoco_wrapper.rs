//! The safe wrapper's promises, each against a case that breaks it: a
//! MuJoCo error comes back as `Err` (and the data is usable after reset),
//! the process's panic hook is left alone, ids are checked before they
//! reach C, setters keep sizes, a mass change runs `mj_setConst`, the
//! renderer refuses a data of another model and frees its GL state in its
//! own context, and the render worker draws off the calling thread.

use imstwin::mujoco::render::{CylinderGlyph, RenderSpec, RenderWorker, Renderer};
use imstwin::mujoco::{Data, MjError, Model, ObjKind};
use std::cell::Cell;
use std::path::PathBuf;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml");

fn temp_xml(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("imstwin-wrapper-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A 0.1 m box dropped from 0.3 m onto a plane, with a MuJoCo stack of
/// 150 mjtNum: enough for a step in the air, too small for the constraint
/// solver once the box lands (found by trying 100..5000 on 2.2.2: 100 and
/// 200 fail at the first contact step, 300 and more never fail).
fn tiny_stack_box() -> Model {
    let p = temp_xml(
        "tiny_stack.xml",
        r#"<mujoco><size nstack="150" njmax="40" nconmax="10"/>
        <worldbody><geom type="plane" size="0 0 1"/>
        <body pos="0 0 0.3"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="1"/></body>
        </worldbody></mujoco>"#,
    );
    Model::load(&p).expect("the tiny-stack model compiles")
}

/// Steps until the first error; returns (steps that passed, the error).
fn step_until_error(d: &mut Data<'_>, max: usize) -> (usize, Option<MjError>) {
    for k in 0..max {
        if let Err(e) = d.step() {
            return (k, Some(e));
        }
    }
    (max, None)
}

thread_local! {
    static HOOK_CALLS: Cell<usize> = const { Cell::new(0) };
}

#[test]
fn mujoco_error_comes_back_as_err_and_reset_recovers() {
    // Our own hook, counting panics on this thread: the library must
    // neither replace it nor run it for MuJoCo's error path.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        HOOK_CALLS.with(|c| c.set(c.get() + 1));
        default_hook(info);
    }));

    let model = tiny_stack_box();
    let mut d = Data::new(&model).unwrap();
    let (passed, err) = step_until_error(&mut d, 1000);
    // Free fall of 0.2 m takes sqrt(2 * 0.2 / 9.81) = 0.202 s: about 200
    // steps of 2 ms; the error is at first contact, not before.
    assert!(passed > 50, "failed in the air after {passed} steps");
    match err {
        Some(MjError::Fatal(msg)) => assert!(msg.contains("Stack overflow"), "{msg}"),
        other => panic!("expected MuJoCo's stack overflow, got {other:?}"),
    }
    assert!(d.ncon() > 0, "the error came with the first contacts");
    // The data is poisoned until reset, then works again, deterministically.
    assert!(matches!(d.step(), Err(MjError::Poisoned)));
    assert!(matches!(d.forward(), Err(MjError::Poisoned)));
    d.reset();
    assert_eq!(d.time(), 0.0);
    assert_eq!(d.qpos()[2], 0.3);
    let (again, err) = step_until_error(&mut d, 1000);
    assert_eq!(again, passed, "after reset the same steps pass");
    assert!(matches!(err, Some(MjError::Fatal(_))));
    d.reset();
    for _ in 0..10 {
        d.step().expect("usable after reset");
    }

    // MuJoCo's error path ran no panic hook ...
    assert_eq!(
        HOOK_CALLS.with(|c| c.get()),
        0,
        "the panic hook ran for a MuJoCo error"
    );
    // ... and ours is still installed: a real panic reaches it.
    let caught = std::panic::catch_unwind(|| panic!("a real panic"));
    assert!(caught.is_err());
    assert_eq!(
        HOOK_CALLS.with(|c| c.get()),
        1,
        "our panic hook was replaced"
    );
    let _ = std::panic::take_hook();
}

#[test]
fn ids_are_checked_before_they_reach_c() {
    let model = Model::load(SCENE).unwrap();
    let mut d = Data::with_private_model(&model).unwrap();
    d.forward().unwrap();
    let (nbody, nsite, nv, nt) = (model.nbody(), model.nsite(), model.nv(), model.ntendon());
    let bad = |r: Result<(), MjError>, kind: &str, id: usize| match r {
        Err(MjError::BadId { kind: k, id: i, .. }) => {
            assert_eq!((k, i), (kind, id));
        }
        other => panic!("{kind} {id}: expected BadId, got {other:?}"),
    };
    bad(d.apply_force([1.0; 3], [0.0; 3], nbody), "body", nbody);
    bad(d.site_velocity(nsite).map(|_| ()), "site", nsite);
    bad(d.set_dof_damping(nv, 1.0), "dof", nv);
    bad(d.set_body_inertial(nbody, 1.0, [1.0; 3]), "body", nbody);
    bad(d.set_tendon_damping(nt, 1.0), "tendon", nt);
    bad(d.set_tendon_frictionloss(nt, 1.0), "tendon", nt);
    // Nothing was applied by the refused calls.
    assert!(d.qfrc_applied().iter().all(|&f| f == 0.0));
    // The valid ids work.
    let tip = model.id(ObjKind::Site, "bucket_tip").unwrap();
    let bucket = model.id(ObjKind::Body, "bucket").unwrap();
    d.apply_force([0.0, 0.0, -1000.0], d.site_xpos()[tip], bucket)
        .unwrap();
    assert!(d.qfrc_applied().iter().any(|&f| f != 0.0));
    assert_eq!(d.site_velocity(tip).unwrap(), [0.0; 3]);
    // Rust-side lookups answer without panicking.
    assert_eq!(model.name(ObjKind::Body, nbody), "");
    assert!(!model.jnt_is_hinge(model.njnt()));
    assert!(model.tendon_sites(nt).is_none());
    assert!(model.geom_filter(model.ngeom()).is_none());
}

#[test]
fn setters_need_a_private_model_and_keep_sizes() {
    let model = Model::load(SCENE).unwrap();
    let mut shared = Data::new(&model).unwrap();
    for r in [
        shared.set_timestep(5e-4),
        shared.set_contacts_enabled(false),
        shared.set_energy_enabled(false),
        shared.set_dof_damping(0, 1.0),
        shared.set_body_inertial(1, 1.0, [1.0; 3]),
        shared.private_model_mut().map(|_| ()),
    ] {
        assert!(matches!(r, Err(MjError::SharedModel(_))), "{r:?}");
    }
    let mut d = Data::with_private_model(&model).unwrap();
    d.set_timestep(5e-4).unwrap();
    d.set_contacts_enabled(false).unwrap();
    d.private_model_mut().unwrap().set_energy_enabled(true);
    assert_eq!(d.model().timestep(), 5e-4);
    assert!(!d.model().contacts_enabled());
    // The shared model is untouched, and the private one has its sizes.
    assert_eq!(model.timestep(), 1e-3);
    assert!(model.contacts_enabled());
    model.check_same_layout(d.model()).unwrap();
}

#[test]
fn a_mass_change_runs_set_const_and_leaves_the_state() {
    let model = Model::load(SCENE).unwrap();
    let mut d = Data::with_private_model(&model).unwrap();
    let payload = model.id(ObjKind::Body, "payload").unwrap();
    let bucket = model.id(ObjKind::Body, "bucket").unwrap();
    let bucket_dof = model.jnt_dofadr()[model.id(ObjKind::Joint, "bucket").unwrap()] as usize;
    d.qpos_mut()[0] = 0.2;
    d.qvel_mut()[1] = -0.1;
    d.forward().unwrap();
    let (qpos, qvel) = (d.qpos().to_vec(), d.qvel().to_vec());
    let m0_before = d.model().dof_m0()[bucket_dof];
    let sub_before = d.model().body_subtreemass()[bucket];
    d.set_body_inertial(payload, 200.0, [5.0, 6.0, 4.0])
        .unwrap();
    // Subtree mass: the bucket now carries the 200 kg (less the 1e-6 kg
    // placeholder); dof_M0 of the bucket grows by at least m r^2 of the
    // payload's offset from the bucket pivot (0.36 m, 0.36 m in x-z).
    let sub_after = d.model().body_subtreemass()[bucket];
    assert!(
        (sub_after - sub_before - (200.0 - 1e-6)).abs() < 1e-9,
        "{sub_before} -> {sub_after}"
    );
    let r2 = 0.36f64.powi(2) + 0.36f64.powi(2);
    let m0_after = d.model().dof_m0()[bucket_dof];
    assert!(
        m0_after - m0_before >= 200.0 * r2 - 1e-9,
        "{m0_before} -> {m0_after}"
    );
    // mj_setConst ran on scratch data: this state is as it was.
    assert_eq!(d.qpos(), &qpos[..]);
    assert_eq!(d.qvel(), &qvel[..]);
    // Refused values leave the model alone.
    assert!(d.set_body_inertial(payload, -1.0, [1.0; 3]).is_err());
    assert!(d
        .set_body_inertial(payload, 1.0, [f64::NAN, 1.0, 1.0])
        .is_err());
    assert_eq!(d.model().body_mass()[payload], 200.0);
}

fn glyphs(model: &Model) -> Vec<CylinderGlyph> {
    ["boom", "arm", "bucket"]
        .iter()
        .map(|j| CylinderGlyph {
            barrel_site: model.id(ObjKind::Site, &format!("{j}_cyl_barrel")).unwrap(),
            rod_site: model.id(ObjKind::Site, &format!("{j}_cyl_rod")).unwrap(),
            barrel_radius: 0.06,
            rod_radius: 0.03,
            barrel_length: 1.0,
            rod_length: 0.8,
        })
        .collect()
}

#[test]
fn renderer_refuses_a_data_of_another_model_and_bad_glyphs() {
    let full = Model::load(SCENE).unwrap();
    let lean = Model::load_physics(SCENE).unwrap();
    let mut r = Renderer::new(&full, 64, 48).unwrap();
    // A lean data has the full model's bodies but not its geoms.
    let mut dl = Data::new(&lean).unwrap();
    dl.forward().unwrap();
    match r.render(&mut dl, Some("overview"), &[]) {
        Err(MjError::Render(m)) => {
            assert!(m.contains("another model") && m.contains("ngeom"), "{m}")
        }
        other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
    }
    // A glyph on a site the model does not have.
    let mut df = Data::new(&full).unwrap();
    df.forward().unwrap();
    let mut g = glyphs(&full);
    g[0].rod_site = full.nsite();
    assert!(matches!(
        r.render(&mut df, Some("overview"), &g),
        Err(MjError::BadId { kind: "site", .. })
    ));
    // The private copy a twin runs on is of the same layout: accepted.
    let mut dp = Data::with_private_model(&full).unwrap();
    dp.forward().unwrap();
    let img = r.render(&mut dp, Some("overview"), &glyphs(&full)).unwrap();
    assert!(img.pixel_spread() > 5.0);
}

#[test]
fn dropping_a_renderer_frees_its_own_gl_state() {
    let model = Model::load(SCENE).unwrap();
    let mut d = Data::new(&model).unwrap();
    d.forward().unwrap();
    let g = glyphs(&model);
    let mut a = Renderer::new(&model, 96, 72).unwrap();
    let mut b = Renderer::new(&model, 96, 72).unwrap();
    let before = b.render(&mut d, Some("overview"), &g).unwrap();
    let _ = a.render(&mut d, Some("overview"), &g).unwrap();
    // b's context is not current now; a's is. Make b's current (render),
    // then drop a: its Drop must switch back to a's context, or it frees
    // GL objects of b's (same names in both contexts: b's framebuffer).
    let _ = b.render(&mut d, Some("overview"), &g).unwrap();
    drop(a);
    let after = b.render(&mut d, Some("overview"), &g).unwrap();
    assert!(before.pixel_spread() > 5.0);
    let blank = after.rgb.iter().filter(|&&v| v == 0).count();
    assert!(
        before.rgb == after.rgb,
        "b draws another picture after a is dropped ({blank} of {} bytes zero, spread {:.1})",
        after.rgb.len(),
        after.pixel_spread()
    );
}

#[test]
fn render_worker_draws_off_the_calling_thread() {
    let model = Model::load_physics(SCENE).unwrap();
    let full = Model::load(SCENE).unwrap();
    let mut d = Data::new(&model).unwrap();
    let mut worker = RenderWorker::spawn(RenderSpec {
        mjcf: PathBuf::from(SCENE),
        width: 80,
        height: 60,
        camera: Some("overview".into()),
        cylinders: glyphs(&full),
    })
    .unwrap();
    d.forward().unwrap();
    worker.submit(d.pose()).unwrap();
    for _ in 0..200 {
        d.step().unwrap();
    }
    worker.submit(d.pose()).unwrap();
    let mut frames = worker.ready();
    let (rest, totals) = worker.finish().unwrap();
    frames.extend(rest);
    assert_eq!(frames.len(), 2);
    assert_eq!(totals.frames + frames.len() - totals.frames, 2);
    assert_eq!(frames[0].time, 0.0);
    assert!((frames[1].time - 0.2).abs() < 1e-9);
    for f in &frames {
        let png = f.png.as_ref().expect("a picture");
        assert_eq!(&png[1..4], b"PNG");
    }
    // The same pose rendered here (full model, same camera) gives the
    // same picture as the worker's first frame.
    let mut r = Renderer::new(&full, 80, 60).unwrap();
    let mut df = Data::new(&full).unwrap();
    df.forward().unwrap();
    let here = r.render(&mut df, Some("overview"), &glyphs(&full)).unwrap();
    assert_eq!(frames[0].png.as_ref().unwrap(), &here.encode_png().unwrap());
    assert!(totals.setup_s > 0.0 && totals.render_s > 0.0);

    // A spec that cannot load reports it per frame, naming the file.
    let worker = RenderWorker::spawn(RenderSpec {
        mjcf: PathBuf::from("/nonexistent/scene.xml"),
        width: 80,
        height: 60,
        camera: None,
        cylinders: Vec::new(),
    })
    .unwrap();
    worker.submit(d.pose()).unwrap();
    let (frames, _) = worker.finish().unwrap();
    match &frames[0].png {
        Err(e) => assert!(e.to_string().contains("/nonexistent/scene.xml"), "{e}"),
        Ok(_) => panic!("a missing MJCF rendered"),
    }
}
