//! The foundation: Debian's MuJoCo through the safe wrapper, the machine's
//! MJCF, its cylinder kinematics, and MuJoCo's error paths.

use imstwin::mujoco::{Data, MjError, Model, ObjKind};

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml");
const JOINTS: [&str; 3] = ["boom", "arm", "bucket"];

fn scene() -> Model {
    Model::from_xml(SCENE).expect("scene loads")
}

#[test]
fn scene_loads_and_every_name_is_found() {
    let m = scene();
    assert_eq!(
        imstwin::mujoco::library_version(),
        imstwin::mujoco::HEADER_VERSION
    );
    assert_eq!(m.nq(), 3, "boom, arm, bucket hinges; swing locked");
    for j in JOINTS {
        let joint = m.id(ObjKind::Joint, j).unwrap();
        assert!(m.jnt_is_hinge(joint));
        m.id(ObjKind::Body, j).unwrap();
        let cyl = format!("{j}_cyl");
        let t = m.id(ObjKind::Tendon, &cyl).unwrap();
        let a = m.id(ObjKind::Actuator, &cyl).unwrap();
        assert_eq!(
            m.actuator_trnid()[a][0] as usize,
            t,
            "actuator {cyl} drives tendon {cyl}"
        );
        assert!(
            m.tendon_limited()[t] != 0,
            "tendon {cyl} has its stroke as range"
        );
        let sites = m.tendon_sites(t).expect("site-to-site tendon");
        assert_eq!(sites.len(), 2);
        assert_eq!(
            sites[0],
            m.id(ObjKind::Site, &format!("{cyl}_barrel")).unwrap()
        );
        assert_eq!(
            sites[1],
            m.id(ObjKind::Site, &format!("{cyl}_rod")).unwrap()
        );
    }
    for s in ["bucket_tip", "boom_pivot", "arm_pivot", "bucket_pivot"] {
        m.id(ObjKind::Site, s).unwrap();
    }
    m.id(ObjKind::Camera, "overview").unwrap();
    match m.id(ObjKind::Joint, "swing_nonexistent") {
        Err(MjError::NotFound { kind, name }) => {
            assert_eq!(kind, "joint");
            assert_eq!(name, "swing_nonexistent");
        }
        other => panic!("expected NotFound, got {:?}", other.map(|_| ())),
    }
}

fn quat_rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    // v' = v + 2 r x (r x v + w v), r = (x, y, z)
    let r = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(r, v);
    let t = [t[0] + w * v[0], t[1] + w * v[1], t[2] + w * v[2]];
    let u = cross(r, t);
    [v[0] + 2.0 * u[0], v[1] + 2.0 * u[1], v[2] + 2.0 * u[2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The cylinder length from the pin triangle (pivot, barrel pin, rod pin)
/// by the law of cosines, for a sweep of the joint angle, against MuJoCo's
/// tendon length.
#[test]
fn tendon_length_is_the_pin_triangle_law_of_cosines() {
    let m = scene();
    let mut d = Data::new(&m).unwrap();
    for name in JOINTS {
        let joint = m.id(ObjKind::Joint, name).unwrap();
        let body = m.jnt_bodyid()[joint] as usize;
        let cyl = format!("{name}_cyl");
        let t = m.id(ObjKind::Tendon, &cyl).unwrap();
        let barrel = m.id(ObjKind::Site, &format!("{cyl}_barrel")).unwrap();
        let rod = m.id(ObjKind::Site, &format!("{cyl}_rod")).unwrap();
        assert_eq!(
            m.site_bodyid()[rod] as usize,
            body,
            "rod pin rides on the joint's body"
        );
        assert_eq!(
            m.site_bodyid()[barrel],
            m.body_parent()[body],
            "barrel pin sits on the parent body"
        );
        // The triangle at the home pose.
        d.qpos_mut().fill(0.0);
        d.kinematics().unwrap();
        let xq = d.xquat()[body];
        let pivot = {
            let a = quat_rotate(xq, m.jnt_pos()[joint]);
            let p = d.xpos()[body];
            [p[0] + a[0], p[1] + a[1], p[2] + a[2]]
        };
        let axis = quat_rotate(xq, m.jnt_axis()[joint]);
        let u = sub(d.site_xpos()[barrel], pivot);
        let w = sub(d.site_xpos()[rod], pivot);
        let (ua, wa) = (dot(u, axis), dot(w, axis));
        let up = sub(u, [axis[0] * ua, axis[1] * ua, axis[2] * ua]);
        let wp = sub(w, [axis[0] * wa, axis[1] * wa, axis[2] * wa]);
        let (a, b) = (dot(up, up).sqrt(), dot(wp, wp).sqrt());
        let cr = [
            up[1] * wp[2] - up[2] * wp[1],
            up[2] * wp[0] - up[0] * wp[2],
            up[0] * wp[1] - up[1] * wp[0],
        ];
        let theta0 = dot(axis, cr).atan2(dot(up, wp));
        let range = m.jnt_range()[joint];
        let qpos = m.jnt_qposadr()[joint] as usize;
        let mut worst: f64 = 0.0;
        for k in 0..=40 {
            let q = range[0] + (range[1] - range[0]) * k as f64 / 40.0;
            d.qpos_mut().fill(0.0);
            d.qpos_mut()[qpos] = q;
            d.kinematics().unwrap();
            let theta = theta0 + q;
            let expected = (a * a + b * b - 2.0 * a * b * theta.cos() + (ua - wa).powi(2)).sqrt();
            worst = worst.max((d.ten_length()[t] - expected).abs());
        }
        assert!(worst < 1e-9, "{name}: law of cosines off by {worst:e} m");
    }
}

/// With zero actuator force the arm falls under gravity until the cylinder
/// end stops (tendon limits) hold it, and MuJoCo raises no warning. Without
/// the floor, the boom comes down onto its retracted stop; the arm and
/// bucket hang as damped pendulums inside their strokes.
#[test]
fn arm_falls_onto_its_end_stops_without_warnings() {
    let mut m = scene();
    m.set_contacts_enabled(false);
    m.set_energy_enabled(true);
    let mut d = Data::new(&m).unwrap();
    d.forward().unwrap();
    d.compute_energy().unwrap();
    let e0 = d.energy()[0] + d.energy()[1];
    let t = m.id(ObjKind::Tendon, "boom_cyl").unwrap();
    let l0 = d.ten_length()[t];
    let steps = (8.0 / m.timestep()) as usize;
    let mut min_len = [f64::INFINITY; 3];
    for _ in 0..steps {
        d.ctrl_mut().fill(0.0);
        d.step().expect("no MuJoCo warning while falling");
        for (k, l) in d.ten_length().iter().enumerate() {
            min_len[k] = min_len[k].min(*l);
        }
    }
    assert!(d.warning_counts().iter().all(|&n| n == 0));
    // The boom ends on its retracted stop, having moved there.
    let [lo, _] = m.tendon_range()[t];
    let l = d.ten_length()[t];
    assert!(
        (l - lo).abs() < 3e-3,
        "boom cylinder {l} m is not on its stop {lo} m"
    );
    assert!(l0 - l > 0.1, "boom fell from {l0} m to {l} m");
    assert!(d.qvel()[0].abs() < 1e-3, "boom at rest on its stop");
    // No cylinder ever went meaningfully through its end stop.
    for k in 0..3 {
        let [lo, _] = m.tendon_range()[k];
        assert!(
            min_len[k] > lo - 5e-3,
            "tendon {k} overran its stop: {} < {lo}",
            min_len[k]
        );
    }
    // The fall dissipated energy (pin friction, the stop) and made none.
    d.compute_energy().unwrap();
    let e1 = d.energy()[0] + d.energy()[1];
    assert!(e1 < e0 - 100.0, "energy {e0} J -> {e1} J");
}

#[test]
fn a_broken_mjcf_gives_mujocos_message() {
    let dir = std::env::temp_dir().join(format!("imstwin-broken-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.xml");
    std::fs::write(
        &path,
        r#"<mujoco><worldbody><body><geom type="box" size="1 1"/></body></worldbody></mujoco>"#,
    )
    .unwrap();
    match Model::from_xml(&path) {
        Err(MjError::Load { path: p, message }) => {
            assert!(p.ends_with("broken.xml"));
            // MuJoCo's own words about the box size.
            assert!(
                message.to_lowercase().contains("size"),
                "message: {message}"
            );
        }
        other => panic!("expected a load error, got {:?}", other.map(|_| ())),
    }
    match Model::from_xml(dir.join("missing.xml")) {
        Err(MjError::Load { message, .. }) => assert!(!message.is_empty()),
        other => panic!("expected a load error, got {:?}", other.map(|_| ())),
    }
}

/// A NaN control makes MuJoCo reset the simulation and count a warning;
/// the wrapper must turn that into an error instead of carrying on.
#[test]
fn a_mujoco_warning_stops_the_step() {
    let m = scene();
    let mut d = Data::new(&m).unwrap();
    d.ctrl_mut()[0] = f64::NAN;
    match d.step() {
        Err(MjError::Warning { kind, .. }) => assert!(kind.contains("ctrl"), "{kind}"),
        other => panic!("expected a warning error, got {other:?}"),
    }
}
