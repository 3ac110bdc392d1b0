//! The URDF the MCAP carries, read by an independent importer: pip MuJoCo
//! (current) imports it, and its bodies' masses, centres of mass and
//! inertia tensors match the MJCF's (compiled by MuJoCo 2.2.2) within
//! 1e-6 relative; joints keep their ranges and damping; visuals carry the
//! materials' colours; only the MJCF's collision geoms collide.
//!
//! Needs `python3 -m pip install mujoco` (the test FAILS, naming the
//! command, when it is missing). With IMSTWIN_URDF_PNG=path it also renders
//! the imported model there (docs/urdf-mujoco-import.png was made so).

mod common;

use std::collections::BTreeMap;
use std::process::Command;

use imstwin::description::JointLimits;
use imstwin::log::urdf::{mesh_as_boxes, urdf_from_bodies};
use imstwin::mujoco::{Model, ObjKind};
use imstwin::sim::machine::bodies_from_model;

fn import_with_pip_mujoco(urdf_path: &std::path::Path) -> serde_json::Value {
    let script = common::root().join("tests/urdf_import.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&script).arg(urdf_path);
    if let Ok(png) = std::env::var("IMSTWIN_URDF_PNG") {
        cmd.arg(png).env("MUJOCO_GL", "osmesa");
    }
    let out = cmd
        .output()
        .expect("python3 must be installed to run tests/urdf_import.py");
    assert!(
        out.status.success(),
        "pip MuJoCo could not import the URDF (install it with `python3 -m pip install mujoco`):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("tests/urdf_import.py prints JSON")
}

/// R diag(d) R^T for a unit quaternion (w, x, y, z).
fn tensor(quat: [f64; 4], d: [f64; 3]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = quat;
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = (0..3).map(|k| r[i][k] * d[k] * r[j][k]).sum();
        }
    }
    t
}

fn arr<const N: usize>(v: &serde_json::Value) -> [f64; N] {
    let a: Vec<f64> = v
        .as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    a.try_into().expect("length")
}

#[test]
fn pip_mujoco_imports_the_urdf_with_the_mjcf_dynamics_and_looks() {
    let model = Model::from_xml(common::root().join("mjcf/scene.xml")).unwrap();
    let mut limits = BTreeMap::new();
    limits.insert(
        "boom".to_string(),
        JointLimits {
            effort_n_m: 2.5e5,
            velocity_rad_s: 0.8,
        },
    );
    let urdf = urdf_from_bodies("excavator", &bodies_from_model(&model, &limits)).unwrap();
    assert!(
        urdf.contains(r#"effort="250000" velocity="0.8""#),
        "joint limits written"
    );
    let dir = common::temp_dir("urdf");
    let path = dir.join("excavator.urdf");
    std::fs::write(&path, &urdf).unwrap();
    let imported = import_with_pip_mujoco(&path);
    let bodies = &imported["bodies"];

    let mut compared = 0;
    for b in 0..model.nbody() {
        let name = if b == 0 {
            "world".to_string()
        } else {
            model.name(ObjKind::Body, b)
        };
        let got = &bodies[&name];
        assert!(
            got.is_object(),
            "body '{name}' missing from the import: {bodies}"
        );
        let mass = model.body_mass()[b];
        let got_mass = got["mass"].as_f64().unwrap();
        assert!(
            (got_mass - mass).abs() <= 1e-6 * mass.abs().max(1e-300),
            "body '{name}': mass {got_mass} kg imported, MJCF {mass} kg"
        );
        let com = model.body_ipos()[b];
        let got_com: [f64; 3] = arr(&got["ipos"]);
        for k in 0..3 {
            assert!(
                (got_com[k] - com[k]).abs() <= 1e-9,
                "body '{name}': centre of mass {got_com:?} m imported, MJCF {com:?} m"
            );
        }
        // Compare the tensors in the body frame: principal axes may come
        // back reordered or flipped, the tensor may not.
        let want = tensor(model.body_iquat()[b], model.body_inertia()[b]);
        let got_t = tensor(arr(&got["iquat"]), arr(&got["inertia"]));
        let scale = model.body_inertia()[b].iter().cloned().fold(0.0, f64::max);
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (got_t[i][j] - want[i][j]).abs() <= 1e-6 * scale,
                    "body '{name}': inertia[{i}][{j}] {} kg m^2 imported, MJCF {} kg m^2",
                    got_t[i][j],
                    want[i][j]
                );
            }
        }
        compared += 1;
    }
    assert_eq!(compared, model.nbody());
    assert!(
        bodies.as_object().unwrap().len() == model.nbody(),
        "every link a body, no more: {:?}",
        bodies.as_object().unwrap().keys().collect::<Vec<_>>()
    );

    // Joints: range and damping.
    for j in 0..model.njnt() {
        let name = model.name(ObjKind::Joint, j);
        let got = &imported["joints"][&name];
        let range: [f64; 2] = arr(&got["range"]);
        assert_eq!(range, model.jnt_range()[j], "joint '{name}' range");
        let damping = model.dof_damping()[model.jnt_dofadr()[j] as usize];
        assert!((got["damping"].as_f64().unwrap() - damping).abs() <= 1e-12 * damping);
    }

    // Looks: visual geoms never collide and take the materials' colours;
    // collision geoms sit exactly on the bodies whose MJCF geoms collide.
    let geoms = imported["geoms"].as_array().unwrap();
    let mut colliding_bodies_urdf = std::collections::BTreeSet::new();
    let mut visual_colours = std::collections::BTreeSet::new();
    for g in geoms {
        let body = g["body"].as_str().unwrap().to_string();
        if g["contype"].as_i64() != Some(0) || g["conaffinity"].as_i64() != Some(0) {
            colliding_bodies_urdf.insert(body);
        } else {
            let c: [f64; 4] = arr(&g["rgba"]);
            visual_colours.insert(c.map(|v| (v * 100.0).round() as i64));
        }
    }
    let mut colliding_bodies_mjcf = std::collections::BTreeSet::new();
    let mut mjcf_colours = std::collections::BTreeSet::new();
    for g in 0..model.ngeom() {
        let body = model.geom_bodyid()[g] as usize;
        if body == 0 {
            continue; // the floor is the scene's, not the robot's
        }
        if model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0 {
            colliding_bodies_mjcf.insert(model.name(ObjKind::Body, body));
        } else if let Ok(mat) = usize::try_from(model.geom_matid()[g]) {
            let c = model.mat_rgba()[mat];
            mjcf_colours.insert(c.map(|v| (f64::from(v) * 100.0).round() as i64));
        }
    }
    assert_eq!(
        colliding_bodies_urdf, colliding_bodies_mjcf,
        "collision geoms"
    );
    assert_eq!(
        visual_colours, mjcf_colours,
        "visual colours = the MJCF materials' colours (not MuJoCo's default grey)"
    );

    // The bucket's side plates (meshes) are there, as boxes.
    assert!(urdf.contains("bucket_geom4_strip0"), "side plate drawn");
}

/// The boxes standing for a plate cover its outline: for a convex polygon
/// the chord is linear in `along` within a strip without a vertex, so the
/// midpoint box is exact there; a strip holding a vertex errs at most
/// `w^2 * (sum of the two chains' largest |slope|)`. Area error bound:
/// `n_vertices * w^2 * 2 * max |slope|`.
#[test]
fn mesh_boxes_cover_the_bucket_side_plate() {
    let model = Model::from_xml(common::root().join("mjcf/scene.xml")).unwrap();
    let bodies = bodies_from_model(&model, &BTreeMap::new());
    let bucket = bodies.iter().find(|b| b.name == "bucket").unwrap();
    let mut plates = 0;
    for g in &bucket.geoms {
        let imstwin::description::GeomShape::Mesh { vertices } = &g.shape else {
            continue;
        };
        plates += 1;
        let strip = 0.04;
        let boxes = mesh_as_boxes(vertices, strip).unwrap();
        // Thin axis: the plate thickness, 12 mm in the MJCF.
        let thickness = boxes[0].1.iter().cloned().fold(f64::INFINITY, f64::min) * 2.0;
        assert!((thickness - 0.012).abs() < 1e-6, "thickness {thickness}");
        // Polygon area (shoelace) of the plate in its plane.
        let thin = (0..3)
            .min_by(|&a, &b| boxes[0].1[a].total_cmp(&boxes[0].1[b]))
            .unwrap();
        let (u, v) = match thin {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let mut pts: Vec<[f64; 2]> = vertices.iter().map(|p| [p[u], p[v]]).collect();
        let c = pts
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
        let c = [c[0] / pts.len() as f64, c[1] / pts.len() as f64];
        pts.sort_by(|a, b| {
            (a[1] - c[1])
                .atan2(a[0] - c[0])
                .total_cmp(&(b[1] - c[1]).atan2(b[0] - c[0]))
        });
        pts.dedup_by(|a, b| (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
        let area: f64 = (0..pts.len())
            .map(|i| {
                let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
                p[0] * q[1] - q[0] * p[1]
            })
            .sum::<f64>()
            .abs()
            / 2.0;
        let box_area: f64 = boxes.iter().map(|(_, h)| 4.0 * h[u] * h[v]).sum();
        let max_slope = (0..pts.len())
            .map(|i| {
                let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
                let (du, dv) = ((q[0] - p[0]).abs(), (q[1] - p[1]).abs());
                // slope of the chord direction against the strip direction,
                // whichever axis the strips run along
                (dv / du.max(1e-12))
                    .min(du / dv.max(1e-12))
                    .max(dv.min(du) / dv.max(du))
            })
            .fold(0.0, f64::max);
        let bound = pts.len() as f64 * strip * strip * 2.0 * max_slope.max(1.0);
        assert!(
            (box_area - area).abs() <= bound,
            "plate area {area} m^2, boxes {box_area} m^2, bound {bound} m^2"
        );
        assert!(area > 0.2, "the bucket profile is ~0.3 m^2, got {area}");
    }
    assert_eq!(plates, 2, "two side plates in the MJCF");
}

#[test]
fn cylinder_limits_use_the_extreme_moment_arms() {
    // 1e5 N through arms from 0.2 to 0.5 m/rad: 5e4 N m; 0.3 m/s / 0.2 = 1.5 rad/s.
    let l = JointLimits::from_cylinder(1e5, 0.3, &[0.3, -0.5, 0.2, 0.4]).unwrap();
    assert!((l.effort_n_m - 5e4).abs() < 1e-9);
    assert!((l.velocity_rad_s - 1.5).abs() < 1e-12);
    assert!(JointLimits::from_cylinder(1e5, 0.3, &[]).is_none());
    assert!(JointLimits::from_cylinder(-1.0, 0.3, &[0.2]).is_none());
}
