//! The foundation: Debian's MuJoCo through the safe wrapper, the machine's
//! MJCF, its cylinder kinematics, and MuJoCo's error paths.

use imstwin::mujoco::{Data, MjError, Model, ObjKind};
use imstwin::sim::kinematics::{set_pose, Linkage};
use imstwin::sim::{CylinderMap, JointIds};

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
    assert_eq!(
        m.nq(),
        5,
        "boom, arm, bucket hinges and the two passive linkage hinges; swing locked"
    );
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
    // The bucket cylinder drives a four-bar: see `bucket_four_bar_matches_closed_form`.
    for name in ["boom", "arm"] {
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
    for (k, (&[lo, _], &min)) in m.tendon_range().iter().zip(&min_len).enumerate() {
        assert!(min > lo - 5e-3, "tendon {k} overran its stop: {min} < {lo}");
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

/// Rotate (x, z) about +y by `t` [rad] (x' = x cos t + z sin t).
fn rot_y(v: [f64; 2], t: f64) -> [f64; 2] {
    [
        v[0] * t.cos() + v[1] * t.sin(),
        -v[0] * t.sin() + v[1] * t.cos(),
    ]
}

fn xz(p: [f64; 3]) -> [f64; 2] {
    [p[0], p[2]]
}

/// The bucket cylinder's length over the bucket's whole stroke from an
/// independent closed-form four-bar (circle intersection in the arm's
/// frame, built only from the MJCF's pin coordinates `body_pos` /
/// `site_pos`) against the twin's map, which closes the loop with MuJoCo's
/// kinematics: within 1e-6 m. The range is at least 160 deg and the moment
/// arm varies 2-3x over it.
#[test]
fn bucket_four_bar_matches_closed_form() {
    let m = scene();
    let jb = m.id(ObjKind::Joint, "bucket").unwrap();
    let jl = m.id(ObjKind::Joint, "bucket_link").unwrap();
    let jh = m.id(ObjKind::Joint, "bucket_hlink").unwrap();
    for j in [jb, jl, jh] {
        assert_eq!(m.jnt_axis()[j], [0.0, 1.0, 0.0], "planar linkage about +y");
        assert_eq!(m.jnt_pos()[j], [0.0; 3], "hinge at its body's origin");
    }
    let body = |j: usize| m.jnt_bodyid()[j] as usize;
    let arm = m.id(ObjKind::Body, "arm").unwrap();
    assert_eq!(m.body_parent()[body(jb)] as usize, arm);
    assert_eq!(m.body_parent()[body(jl)] as usize, arm);
    assert_eq!(m.body_parent()[body(jh)] as usize, body(jb));
    // No body carries a rotation: every frame is parallel to the arm's at qpos 0.
    for b in [body(jb), body(jl), body(jh)] {
        assert_eq!(m.body_quat()[b], [1.0, 0.0, 0.0, 0.0]);
    }
    let site = |n: &str| m.id(ObjKind::Site, n).unwrap();
    // Pins in the arm frame: bucket pivot B, side-link pivot K, barrel C;
    // H-link pin on the bucket Q0 (bucket frame); link lengths.
    let b = xz(m.body_pos()[body(jb)]);
    let k = xz(m.body_pos()[body(jl)]);
    let c = xz(m.site_pos()[site("bucket_cyl_barrel")]);
    let q0 = xz(m.body_pos()[body(jh)]);
    let kp = xz(m.site_pos()[site("bucket_cyl_rod")]);
    let qp = xz(m.site_pos()[site("bucket_hlink_rod")]);
    let l1 = kp[0].hypot(kp[1]);
    let l2 = qp[0].hypot(qp[1]);
    // Assembled at qpos 0: both ends of P agree; that fixes the branch.
    let p_home = [k[0] + kp[0], k[1] + kp[1]];
    let p_home2 = [b[0] + q0[0] + qp[0], b[1] + q0[1] + qp[1]];
    assert!((p_home[0] - p_home2[0]).hypot(p_home[1] - p_home2[1]) < 1e-12);
    let cross = |u: [f64; 2], v: [f64; 2]| u[0] * v[1] - u[1] * v[0];
    let q_home = [b[0] + q0[0], b[1] + q0[1]];
    let branch = cross(
        [q_home[0] - k[0], q_home[1] - k[1]],
        [p_home[0] - k[0], p_home[1] - k[1]],
    )
    .signum();
    let closed_form = |theta: f64| {
        let r = rot_y(q0, theta);
        let q = [b[0] + r[0], b[1] + r[1]];
        let (dx, dz) = (q[0] - k[0], q[1] - k[1]);
        let d = dx.hypot(dz);
        assert!(d < l1 + l2 && d > (l1 - l2).abs(), "loop opens at {theta}");
        let a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
        let h = (l1 * l1 - a * a).sqrt();
        let (ex, ez) = (dx / d, dz / d);
        // Perpendicular on the assembled side: cross(e, n) has the branch's sign.
        let p = [
            k[0] + a * ex - branch * h * ez,
            k[1] + a * ez + branch * h * ex,
        ];
        (p[0] - c[0]).hypot(p[1] - c[1])
    };
    let ids = JointIds::find(&m, "bucket").unwrap();
    let map = CylinderMap::build(&m, &ids, 721).unwrap();
    assert!(
        map.linkage().is_some(),
        "the bucket is driven through its four-bar"
    );
    let [lo, hi] = map.q_stroke;
    let range_deg = (hi - lo).to_degrees();
    assert!(
        range_deg >= 160.0,
        "bucket range {range_deg:.1} deg < 160 deg"
    );
    let [l_ret, l_ext] = m.tendon_range()[ids.tendon];
    assert!((closed_form(lo) - l_ret).abs() < 1e-6);
    assert!((closed_form(hi) - l_ext).abs() < 1e-6);
    let mut worst: f64 = 0.0;
    let (mut smin, mut smax) = (f64::INFINITY, 0.0f64);
    let n = 400;
    for i in 0..=n {
        let theta = lo + (hi - lo) * (i as f64 + 0.5 * (i % 2) as f64) / (n as f64 + 0.5);
        let (l, slope, _) = map.length(theta);
        worst = worst.max((l - closed_form(theta)).abs());
        // Slope of the closed form by central differences.
        let h = 1e-6;
        let fd = (closed_form(theta + h) - closed_form(theta - h)) / (2.0 * h);
        assert!(
            (slope - fd).abs() < 1e-6,
            "slope at {theta}: {slope} vs {fd}"
        );
        assert!(slope > 0.0, "monotone over the stroke (no singular point)");
        smin = smin.min(slope);
        smax = smax.max(slope);
    }
    assert!(worst < 1e-6, "map vs closed form: {worst:e} m");
    let ratio = smax / smin;
    assert!(
        (2.0..=3.0).contains(&ratio),
        "moment arm {smin:.3}..{smax:.3} m/rad, ratio {ratio:.2}"
    );
    println!(
        "bucket range {:.2} .. {:.2} deg ({range_deg:.1} deg), dL/dq {smin:.4} .. {smax:.4} m/rad (x{ratio:.2}), worst {worst:e} m",
        lo.to_degrees(),
        hi.to_degrees()
    );
}

/// The map's slope dL/dq through the chain against central finite
/// differences of MuJoCo's own tendon length, the loop closed by
/// `set_pose` at each angle (no interpolant involved on the MuJoCo side).
#[test]
fn bucket_slope_matches_mujoco_finite_differences() {
    let m = scene();
    let ids = JointIds::find(&m, "bucket").unwrap();
    let map = CylinderMap::build(&m, &ids, 721).unwrap();
    let mut d = Data::new(&m).unwrap();
    let mut length = |q: f64| {
        d.reset();
        let r = set_pose(&m, &mut d, &[("boom", 0.2), ("arm", -0.3), ("bucket", q)]).unwrap();
        assert!(r < 1e-12, "loop closed to {r:e} m");
        d.ten_length()[ids.tendon]
    };
    let [lo, hi] = map.q_stroke;
    for i in 0..=30 {
        let q = lo + (hi - lo) * (i as f64 + 0.3) / 31.0;
        let h = 1e-5;
        let fd = (length(q + h) - length(q - h)) / (2.0 * h);
        let (l, slope, _) = map.length(q);
        assert!((l - length(q)).abs() < 1e-9, "length at {q}");
        // Central-difference error (third derivative x h^2 / 6) < 1e-9 here.
        assert!((slope - fd).abs() < 1e-7, "slope at {q}: {slope} vs {fd}");
    }
}

/// Free fall of the whole front with zero cylinder forces and no floor
/// (the boom comes down onto its stop, the bucket swings through its
/// chain): the connect constraint keeps the rod-pin ends together. The
/// soft constraint (solref 0.002 s, impedance d >= 0.99) leaves a residual
/// of (1 - d) / d * a0 / k with k = 1 / (d^2 tau^2) = 2.55e5 1/s^2: at rest
/// (a0 ~ g) 0.4 um, so 5 um bounds it; while the boom hits its stop the
/// link accelerations reach ~ 100 g: 40 um, bounded here by 0.1 mm (an
/// excavator pin's radial clearance is of that order or more).
#[test]
fn the_closed_linkage_holds_under_gravity() {
    let mut m = scene();
    m.set_contacts_enabled(false);
    let mut d = Data::new(&m).unwrap();
    let loops = Linkage::all(&m).unwrap();
    assert_eq!(loops.len(), 1, "one four-bar (the bucket's)");
    let l = &loops[0];
    set_pose(&m, &mut d, &[("boom", 0.3), ("arm", 0.2), ("bucket", 0.5)]).unwrap();
    assert!(l.residual_norm(&d) < 1e-12);
    let mut worst: f64 = 0.0;
    for _ in 0..8000 {
        d.ctrl_mut().fill(0.0);
        d.step().expect("no MuJoCo warning");
        worst = worst.max(l.residual_norm(&d));
    }
    d.forward().unwrap();
    let rest = l.residual_norm(&d);
    println!("loop residual: worst {worst:e} m, at rest {rest:e} m");
    assert!(worst < 1e-4, "loop opened by {worst:e} m");
    assert!(rest < 5e-6, "loop residual at rest {rest:e} m");
}

/// Every shipped scenario's reference stays inside the new strokes (0.5 deg
/// off the stops, as the twin checks) and asks the pump for at most 100
/// L/min at any instant (the rig's pump gives 106.5 L/min), except
/// saturation.toml, which must ask for over 1.5x the pump: demand = sum
/// over cylinders of the meter-in area (cap side extending, annulus
/// retracting) times the reference piston speed dL/dq * qd through each
/// joint's chain, sampled every millisecond.
#[test]
fn shipped_scenarios_fit_the_stroke_and_the_pump() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4);
    let mut over = Vec::new();
    for path in files {
        let loaded = imstwin::scenario::load(&path, &[]).unwrap();
        let sc = &loaded.scenario;
        let m = Model::from_xml(&loaded.mjcf_path).unwrap();
        // The machine's own joints (the knuckle boom has four).
        let joints =
            imstwin::sim::actuated_joints(&m, &loaded.mjcf_path.display().to_string()).unwrap();
        let maps: Vec<CylinderMap> = joints
            .iter()
            .map(|j| CylinderMap::build(&m, &JointIds::find(&m, &j.name).unwrap(), 721).unwrap())
            .collect();
        let r = imstwin::sim::build_reference(&m, sc, &joints, None).unwrap();
        let mut states = vec![imstwin::control::JointState::default(); joints.len()];
        let n = (sc.duration * 1000.0).round() as usize;
        let (mut peak_lpm, mut t_peak) = (0.0f64, 0.0);
        // Waypoint times, to report the peak of each segment.
        let times: Vec<f64> = match &sc.trajectory {
            imstwin::scenario::TrajectoryConfig::Tip { waypoints } => {
                waypoints.iter().map(|w| w.t).collect()
            }
            imstwin::scenario::TrajectoryConfig::Joint { waypoints } => {
                waypoints.iter().map(|w| w.t).collect()
            }
            imstwin::scenario::TrajectoryConfig::Hold => vec![0.0, sc.duration],
        };
        let mut seg_peak = vec![0.0f64; times.len()];
        for k in 0..=n {
            let t = k as f64 * 1e-3;
            r.sample_into(t, &mut states).unwrap();
            let mut q_lpm = 0.0;
            for j in 0..joints.len() {
                let (q, qd) = (states[j].q, states[j].qd);
                let [lo, hi] = maps[j].q_stroke;
                let margin = 0.5f64.to_radians();
                assert!(
                    q > lo + margin && q < hi - margin,
                    "{}: {} at {:.2} deg at t = {t}",
                    path.display(),
                    joints[j].name,
                    q.to_degrees()
                );
                let v = maps[j].length(q).1 * qd;
                let cyl = &sc.machine.actuator(&joints[j].name).unwrap().cylinder;
                let area = if v > 0.0 {
                    cyl.area_a_m2()
                } else {
                    cyl.area_b_m2()
                };
                q_lpm += area * v.abs() * 60_000.0;
            }
            let seg = times.iter().rposition(|&w| w <= t).unwrap_or(0);
            seg_peak[seg] = seg_peak[seg].max(q_lpm);
            if q_lpm > peak_lpm {
                peak_lpm = q_lpm;
                t_peak = t;
            }
        }
        println!(
            "{}: peak pump demand {peak_lpm:.1} L/min at t = {t_peak:.3} s; per segment {:?}",
            path.display(),
            seg_peak
                .iter()
                .map(|p| (p * 10.0).round() / 10.0)
                .collect::<Vec<_>>()
        );
        // saturation.toml exists to show saturation (issue 11: "unless a
        // scenario exists to show saturation"); it must really ask for more.
        let shows_saturation = path.file_name().is_some_and(|n| n == "saturation.toml");
        if shows_saturation {
            assert!(
                peak_lpm > 1.5 * 106.5,
                "{}: a saturation scenario that fits the pump ({peak_lpm:.1} L/min)",
                path.display()
            );
        } else if peak_lpm > 100.0 {
            over.push(format!(
                "{}: the reference asks {peak_lpm:.1} L/min at t = {t_peak:.3} s (> 100)",
                path.display()
            ));
        }
    }
    assert!(over.is_empty(), "{over:#?}");
}
