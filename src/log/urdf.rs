//! A URDF built from the machine's plain description
//! ([`crate::description`], which `sim::machine` reads from MuJoCo's
//! compiled model), for Foxglove's 3D panel and for any tool that imports
//! URDF (MuJoCo's own importer among them).
//!
//! # Frames: one URDF link per MuJoCo body, at the body frame
//!
//! Each body becomes a link of the same name (body 0, MuJoCo's `world`,
//! becomes the root link `world`). The joint from the parent link to the
//! link has the body's rest pose in its parent (`pos`, `quat`) as origin; a
//! body without joint gets a `fixed` joint, a hinge a `revolute` (with
//! `range`) or `continuous` (without) joint about its axis. Nothing is
//! named by hand: the tree is whatever bodies the MJCF has (passive
//! linkage bodies included).
//!
//! The /tf publisher sends, for every body, the pose of the body frame in
//! its parent body's frame: `parent_frame_id` = parent link name,
//! `child_frame_id` = body name (see [`body_pose_in_parent`]). Foxglove
//! places each link's visuals with those transforms, so what it shows is
//! exactly MuJoCo's pose, whatever the joint. (A URDF cannot close a loop:
//! a body held by an equality constraint, such as a four-bar's link, is a
//! plain child of its tree parent here and follows /tf like every body.)
//!
//! URDF rotates a joint about the child link origin, MuJoCo about the
//! joint's anchor (`JointInfo::pos`). The two agree when the anchor is at the
//! body origin (put the body frame at the pin); otherwise the URDF is right
//! at zero joint angle and under /tf, but a viewer that drives it from joint
//! angles alone would pivot about the body origin instead of the pin.
//!
//! # Dynamics
//!
//! - `<inertial>`: MuJoCo's body mass, centre of mass `body_ipos` as the
//!   inertial origin (rpy 0, i.e. the link's axes), and the full inertia
//!   tensor about the centre of mass in the link's axes,
//!   `R diag(body_inertia) R^T` with `R` the rotation of `body_iquat`.
//!   Reading it back (MuJoCo diagonalises it again) gives the MJCF's
//!   masses and inertias.
//! - `<limit>`: `lower`/`upper` from `jnt_range`; `effort` [N m] and
//!   `velocity` [rad/s] from [`JointLimits`] (the hydraulics bound them,
//!   not the MJCF: see [`JointLimits::from_cylinder`]).
//! - `<dynamics damping>`: MuJoCo's `dof_damping` [N m s/rad].
//!
//! # Looks
//!
//! - Colour: the geom's (`GeomInfo::rgba`, as MuJoCo draws it).
//! - Geoms that can collide (`GeomInfo::collision`) become `<collision>`
//!   elements; the others become `<visual>` elements.
//! - Capsules become a cylinder and two spheres (URDF 1.0 has no capsule).
//! - Meshes become boxes (a URDF mesh needs a file or URL, and an MCAP has
//!   neither): the mesh's thinnest axis (in MuJoCo's mesh frame, the
//!   principal axes) is the extrusion, and the convex hull of the vertices
//!   seen along it is cut into strips at most [`MESH_STRIP_M`] wide along
//!   its longer axis; each strip is one box spanning the hull's chord at the
//!   strip's middle. For a plate (the bucket's side plates: a 12 mm prism of
//!   the bucket profile) the boxes cover the plate's outline to within
//!   `MESH_STRIP_M / 2 * tan(edge slope)` at each slanted edge.

use urdf_rs as urdf;

use super::LogError;
use crate::description::{
    normalized_quat, quat_to_matrix, BodyInfo, GeomInfo, GeomShape, InertialInfo, JointInfo,
    JointLimits,
};

/// Widest strip [m] of the boxes that stand for a mesh (see the module doc).
pub const MESH_STRIP_M: f64 = 0.04;

/// Builds the URDF text of `bodies` (MuJoCo's body order, body 0 = `world`).
///
/// Fixed joints are named `<parent>_to_<child>`. Errors name the body or
/// joint at fault: a bad tree, duplicate names, non-finite or zero
/// quaternions and axes, inverted ranges, non-positive sizes or masses,
/// inertias that are not positive or break the triangle inequality.
pub fn urdf_from_bodies(robot_name: &str, bodies: &[BodyInfo]) -> Result<String, LogError> {
    let fail = |detail: String| LogError::Urdf {
        robot: robot_name.to_string(),
        detail,
    };
    check_tree(bodies).map_err(&fail)?;

    let mut links = Vec::with_capacity(bodies.len());
    let mut joints = Vec::with_capacity(bodies.len().saturating_sub(1));
    let mut joint_names = std::collections::BTreeSet::new();
    for (index, body) in bodies.iter().enumerate() {
        // The link with its inertial, visuals and collisions.
        links.push(link_from_body(body).map_err(&fail)?);
        let Some(parent_index) = body.parent else {
            continue;
        };
        // The joint from the parent link: origin = rest pose in the parent.
        let parent = &bodies[parent_index];
        let quat = normalized_quat(body.quat).ok_or_else(|| {
            fail(format!(
                "body '{}' (#{index}): quat {:?} is not a rotation",
                body.name, body.quat
            ))
        })?;
        check_finite(&body.pos).map_err(|_| {
            fail(format!(
                "body '{}' (#{index}): pos {:?} is not finite",
                body.name, body.pos
            ))
        })?;
        let origin = urdf::Pose {
            xyz: urdf::Vec3(tidy(body.pos)),
            rpy: urdf::Vec3(tidy(quat_to_rpy(quat))),
        };
        let joint = match &body.joint {
            None => urdf::Joint {
                name: format!("{}_to_{}", parent.name, body.name),
                joint_type: urdf::JointType::Fixed,
                origin,
                parent: urdf::LinkName {
                    link: parent.name.clone(),
                },
                child: urdf::LinkName {
                    link: body.name.clone(),
                },
                axis: urdf::Axis::default(),
                limit: urdf::JointLimit::default(),
                calibration: None,
                dynamics: None,
                mimic: None,
                safety_controller: None,
            },
            Some(hinge) => hinge_joint(hinge, parent, body, origin).map_err(&fail)?,
        };
        if !joint_names.insert(joint.name.clone()) {
            return Err(fail(format!(
                "joint name '{}' (of body '{}') is used twice",
                joint.name, body.name
            )));
        }
        joints.push(joint);
    }

    let robot = urdf::Robot {
        name: robot_name.to_string(),
        version: None,
        links,
        joints,
        materials: Vec::new(),
    };
    let xml = urdf::write_to_string(&robot).map_err(|e| fail(format!("writing XML: {e}")))?;
    Ok(format!(
        "<?xml version=\"1.0\"?>\n{}\n",
        with_mujoco_extension(&xml)
    ))
}

/// MuJoCo's URDF extension, right after `<robot ...>`: keep the visuals
/// (MuJoCo drops URDF visuals by default) and one body per link (MuJoCo
/// fuses links on fixed joints into their parent by default). Other URDF
/// readers ignore the unknown element.
pub const MUJOCO_EXTENSION: &str =
    r#"<mujoco><compiler discardvisual="false" fusestatic="false" angle="radian"/></mujoco>"#;

fn with_mujoco_extension(xml: &str) -> String {
    match xml
        .find("<robot")
        .and_then(|start| xml[start..].find('>').map(|end| start + end + 1))
    {
        Some(at) => format!("{}\n  {MUJOCO_EXTENSION}{}", &xml[..at], &xml[at..]),
        None => xml.to_string(),
    }
}

/// The revolute (limited) or continuous joint of a hinge.
fn hinge_joint(
    hinge: &JointInfo,
    parent: &BodyInfo,
    body: &BodyInfo,
    origin: urdf::Pose,
) -> Result<urdf::Joint, String> {
    if hinge.name.is_empty() {
        return Err(format!("the joint of body '{}' has no name", body.name));
    }
    let norm = hinge.axis.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 1e-12) {
        return Err(format!(
            "joint '{}': axis {:?} has no direction",
            hinge.name, hinge.axis
        ));
    }
    let axis = hinge.axis.map(|c| c / norm);
    let JointLimits {
        effort_n_m,
        velocity_rad_s,
    } = hinge.limits.unwrap_or_default();
    let non_negative = |v: f64| v.is_finite() && v >= 0.0;
    if !non_negative(effort_n_m) || !non_negative(velocity_rad_s) {
        return Err(format!(
            "joint '{}': effort {effort_n_m} N m and velocity {velocity_rad_s} rad/s must be finite and >= 0",
            hinge.name
        ));
    }
    let (joint_type, limit) = match hinge.range {
        Some([lower, upper]) => {
            if !(lower.is_finite() && upper.is_finite() && lower <= upper) {
                return Err(format!(
                    "joint '{}': range [{lower}, {upper}] rad is not an interval",
                    hinge.name
                ));
            }
            let limit = urdf::JointLimit {
                lower,
                upper,
                effort: effort_n_m,
                velocity: velocity_rad_s,
                ..urdf::JointLimit::default()
            };
            (urdf::JointType::Revolute, limit)
        }
        None => {
            // Infinite bounds are left out of the XML.
            let limit = urdf::JointLimit {
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
                effort: effort_n_m,
                velocity: velocity_rad_s,
                ..urdf::JointLimit::default()
            };
            (urdf::JointType::Continuous, limit)
        }
    };
    let damping = hinge.damping_n_m_s_per_rad;
    if !(damping.is_finite() && damping >= 0.0) {
        return Err(format!(
            "joint '{}': damping {damping} N m s/rad must be finite and >= 0",
            hinge.name
        ));
    }
    Ok(urdf::Joint {
        name: hinge.name.clone(),
        joint_type,
        origin,
        parent: urdf::LinkName {
            link: parent.name.clone(),
        },
        child: urdf::LinkName {
            link: body.name.clone(),
        },
        axis: urdf::Axis {
            xyz: urdf::Vec3(axis),
        },
        limit,
        calibration: None,
        dynamics: (damping > 0.0).then_some(urdf::Dynamics {
            damping,
            friction: 0.0,
        }),
        mimic: None,
        safety_controller: None,
    })
}

/// The `<inertial>` of a body (mass 0 and zero inertia for a massless one).
fn inertial_of(body: &BodyInfo) -> Result<urdf::Inertial, String> {
    let Some(inertial) = body.inertial else {
        return Ok(urdf::Inertial::default());
    };
    let InertialInfo {
        mass_kg,
        com_m,
        principal_kg_m2: d,
        ..
    } = inertial;
    if !(mass_kg.is_finite() && mass_kg > 0.0) {
        return Err(format!(
            "body '{}': mass {mass_kg} kg must be > 0",
            body.name
        ));
    }
    check_finite(&com_m).map_err(|_| {
        format!(
            "body '{}': centre of mass {com_m:?} is not finite",
            body.name
        )
    })?;
    // Principal moments: positive and each at most the sum of the others
    // (with MuJoCo's own slack of 1e-10 relative).
    let triangle = (0..3).all(|i| d[i] <= (d[(i + 1) % 3] + d[(i + 2) % 3]) * (1.0 + 1e-10));
    if !(d.iter().all(|v| v.is_finite() && *v > 0.0) && triangle) {
        return Err(format!(
            "body '{}': principal inertia {d:?} kg m^2 must be > 0 and obey the triangle inequality",
            body.name
        ));
    }
    normalized_quat(inertial.principal_quat).ok_or_else(|| {
        format!(
            "body '{}': inertia axes quat {:?} is not a rotation",
            body.name, inertial.principal_quat
        )
    })?;
    let t = inertial.tensor_in_body_kg_m2();
    Ok(urdf::Inertial {
        origin: urdf::Pose {
            xyz: urdf::Vec3(tidy(com_m)),
            rpy: urdf::Vec3([0.0; 3]),
        },
        mass: urdf::Mass { value: mass_kg },
        inertia: urdf::Inertia {
            ixx: t[0][0],
            ixy: t[0][1],
            ixz: t[0][2],
            iyy: t[1][1],
            iyz: t[1][2],
            izz: t[2][2],
        },
    })
}

/// One URDF shape placed in the body frame.
struct Part {
    geometry: urdf::Geometry,
    pos: [f64; 3],
    quat: [f64; 4],
    suffix: String,
}

/// The URDF shapes of one geom (several for a capsule or a mesh).
fn parts_of(geom: &GeomInfo, context: &dyn Fn() -> String) -> Result<Vec<Part>, String> {
    let quat = normalized_quat(geom.quat)
        .ok_or_else(|| format!("{}: quat {:?} is not a rotation", context(), geom.quat))?;
    check_finite(&geom.pos)
        .map_err(|_| format!("{}: pos {:?} is not finite", context(), geom.pos))?;
    // A point of the geom frame in the body frame.
    let place = |p: [f64; 3]| {
        let r = quat_rotate(quat, p);
        [geom.pos[0] + r[0], geom.pos[1] + r[1], geom.pos[2] + r[2]]
    };
    let one = |geometry| {
        vec![Part {
            geometry,
            pos: geom.pos,
            quat,
            suffix: String::new(),
        }]
    };
    Ok(match &geom.shape {
        GeomShape::Box { half } => {
            check_positive(half)
                .map_err(|_| format!("{}: box half sizes {half:?} must be > 0", context()))?;
            one(urdf::Geometry::Box {
                size: urdf::Vec3(half.map(|h| 2.0 * h)),
            })
        }
        &GeomShape::Cylinder {
            radius,
            half_length,
        } => {
            check_positive(&[radius, half_length]).map_err(|_| {
                format!(
                    "{}: cylinder radius {radius}, half length {half_length} must be > 0",
                    context()
                )
            })?;
            one(urdf::Geometry::Cylinder {
                radius,
                length: 2.0 * half_length,
            })
        }
        &GeomShape::Sphere { radius } => {
            check_positive(&[radius])
                .map_err(|_| format!("{}: sphere radius {radius} must be > 0", context()))?;
            one(urdf::Geometry::Sphere { radius })
        }
        &GeomShape::Capsule {
            radius,
            half_length,
        } => {
            check_positive(&[radius, half_length]).map_err(|_| {
                format!(
                    "{}: capsule radius {radius}, half length {half_length} must be > 0",
                    context()
                )
            })?;
            // Cylinder along the geom z axis, a sphere capping each end.
            let mut parts = one(urdf::Geometry::Cylinder {
                radius,
                length: 2.0 * half_length,
            });
            for (sign, suffix) in [(1.0, "_cap_top"), (-1.0, "_cap_bottom")] {
                parts.push(Part {
                    geometry: urdf::Geometry::Sphere { radius },
                    pos: place([0.0, 0.0, sign * half_length]),
                    quat,
                    suffix: suffix.to_string(),
                });
            }
            parts
        }
        GeomShape::Mesh { vertices } => {
            let boxes = mesh_as_boxes(vertices, MESH_STRIP_M)
                .ok_or_else(|| format!("{}: mesh has no extent to draw", context()))?;
            boxes
                .into_iter()
                .enumerate()
                .map(|(k, (centre, half))| Part {
                    geometry: urdf::Geometry::Box {
                        size: urdf::Vec3(half.map(|h| 2.0 * h)),
                    },
                    pos: place(centre),
                    quat,
                    suffix: format!("_strip{k}"),
                })
                .collect()
        }
    })
}

/// Boxes standing for a mesh (module doc): `(centre, half extents)` in the
/// mesh frame, axis-aligned. `None` for fewer than 3 distinct vertices or a
/// mesh without thickness.
pub fn mesh_as_boxes(vertices: &[[f64; 3]], strip_m: f64) -> Option<Vec<([f64; 3], [f64; 3])>> {
    if vertices.len() < 3 || !vertices.iter().all(|v| check_finite(v).is_ok()) {
        return None;
    }
    let lo = |k: usize| vertices.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min);
    let hi = |k: usize| {
        vertices
            .iter()
            .map(|v| v[k])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let extent = |k: usize| hi(k) - lo(k);
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|&a, &b| extent(a).total_cmp(&extent(b)));
    // thin = extrusion axis, along = strip direction, across = chord direction.
    let [thin, across, along] = axes;
    if !(extent(thin) > 0.0 && extent(across) > 0.0) {
        return None;
    }
    let hull = convex_hull(vertices.iter().map(|v| [v[along], v[across]]).collect());
    if hull.len() < 3 {
        return None;
    }
    let (a0, a1) = (lo(along), hi(along));
    let n = ((a1 - a0) / strip_m).ceil().max(1.0) as usize;
    let width = (a1 - a0) / n as f64;
    let thin_mid = 0.5 * (lo(thin) + hi(thin));
    let mut boxes = Vec::with_capacity(n);
    for i in 0..n {
        let a = a0 + (i as f64 + 0.5) * width;
        // The hull's chord on the line `along = a`.
        let mut b_lo = f64::INFINITY;
        let mut b_hi = f64::NEG_INFINITY;
        for k in 0..hull.len() {
            let (p, q) = (hull[k], hull[(k + 1) % hull.len()]);
            if (p[0] - a) * (q[0] - a) <= 0.0 && p[0] != q[0] {
                let b = p[1] + (q[1] - p[1]) * (a - p[0]) / (q[0] - p[0]);
                b_lo = b_lo.min(b);
                b_hi = b_hi.max(b);
            }
        }
        if b_hi > b_lo {
            let mut centre = [0.0; 3];
            let mut half = [0.0; 3];
            centre[along] = a;
            half[along] = 0.5 * width;
            centre[across] = 0.5 * (b_lo + b_hi);
            half[across] = 0.5 * (b_hi - b_lo);
            centre[thin] = thin_mid;
            half[thin] = 0.5 * extent(thin);
            boxes.push((centre, half));
        }
    }
    (!boxes.is_empty()).then_some(boxes)
}

/// Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain).
fn convex_hull(mut points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    points.sort_by(|p, q| p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1])));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The link of a body: its inertial, then one visual or collision per
/// URDF shape of each geom.
fn link_from_body(body: &BodyInfo) -> Result<urdf::Link, String> {
    let mut visual = Vec::new();
    let mut collision = Vec::new();
    for (i, geom) in body.geoms.iter().enumerate() {
        let context = || format!("body '{}', geom #{i}", body.name);
        let kind = if geom.collision { "collision" } else { "geom" };
        for part in parts_of(geom, &context)? {
            let name = Some(format!("{}_{kind}{i}{}", body.name, part.suffix));
            let origin = urdf::Pose {
                xyz: urdf::Vec3(tidy(part.pos)),
                rpy: urdf::Vec3(tidy(quat_to_rpy(part.quat))),
            };
            if geom.collision {
                collision.push(urdf::Collision {
                    name,
                    origin,
                    geometry: part.geometry,
                });
            } else {
                visual.push(urdf::Visual {
                    name,
                    origin,
                    geometry: part.geometry,
                    material: Some(urdf::Material {
                        name: rgba_name(geom.rgba),
                        color: Some(urdf::Color {
                            rgba: urdf::Vec4(geom.rgba.map(f32_to_f64_shortest)),
                        }),
                        texture: None,
                    }),
                });
            }
        }
    }
    Ok(urdf::Link {
        name: body.name.clone(),
        inertial: inertial_of(body)?,
        visual,
        collision,
    })
}

/// A material name from its colour (`rgba_242_173_20_255`), so that equal
/// colours share one name and different ones never clash.
fn rgba_name(rgba: [f32; 4]) -> String {
    let c = rgba.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
    format!("rgba_{}_{}_{}_{}", c[0], c[1], c[2], c[3])
}

/// The pose of a body frame in its parent body frame, from both world
/// poses (MuJoCo's `xpos`, `xquat` `[w, x, y, z]`): what /tf sends for the
/// body. Returns `(translation [m], quaternion [w, x, y, z])`.
pub fn body_pose_in_parent(
    parent_pos_in_world: [f64; 3],
    parent_quat_in_world: [f64; 4],
    body_pos_in_world: [f64; 3],
    body_quat_in_world: [f64; 4],
) -> ([f64; 3], [f64; 4]) {
    // parent_from_world = inverse(world_from_parent).
    let world_from_parent = normalized_quat(parent_quat_in_world).unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let parent_from_world = quat_conjugate(world_from_parent);
    let offset_in_world = [
        body_pos_in_world[0] - parent_pos_in_world[0],
        body_pos_in_world[1] - parent_pos_in_world[1],
        body_pos_in_world[2] - parent_pos_in_world[2],
    ];
    let pos_in_parent = quat_rotate(parent_from_world, offset_in_world);
    let world_from_body = normalized_quat(body_quat_in_world).unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let mut parent_from_body = quat_mul(parent_from_world, world_from_body);
    // Keep w >= 0 so consecutive messages do not flip sign.
    if parent_from_body[0] < 0.0 {
        parent_from_body = parent_from_body.map(|c| -c);
    }
    (pos_in_parent, parent_from_body)
}

/// Roll, pitch, yaw [rad] of a unit quaternion `[w, x, y, z]`, in URDF's
/// convention: `R = Rz(yaw) * Ry(pitch) * Rx(roll)` (fixed axes X, Y, Z).
/// At pitch = ±90° (gimbal lock) yaw is set to 0 and roll carries the rest.
pub fn quat_to_rpy(q: [f64; 4]) -> [f64; 3] {
    let r = quat_to_matrix(normalized_quat(q).unwrap_or([1.0, 0.0, 0.0, 0.0]));
    // cos(pitch) from the first column, which is (cy cp, sy cp, -sp).
    let cos_pitch = r[0][0].hypot(r[1][0]);
    let pitch = (-r[2][0]).atan2(cos_pitch);
    if cos_pitch > 1e-9 {
        let roll = r[2][1].atan2(r[2][2]);
        let yaw = r[1][0].atan2(r[0][0]);
        [roll, pitch, yaw]
    } else {
        // yaw = 0: r01 = sp sr, r11 = cr, r12 = -sr.
        let roll = (-r[1][2]).atan2(r[1][1]);
        [roll, pitch, 0.0]
    }
}

/// The unit quaternion `[w, x, y, z]` of URDF roll, pitch, yaw [rad]:
/// `q = qz(yaw) * qy(pitch) * qx(roll)`.
pub fn rpy_to_quat([roll, pitch, yaw]: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (roll * 0.5).sin_cos();
    let (sp, cp) = (pitch * 0.5).sin_cos();
    let (sy, cy) = (yaw * 0.5).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Checks body 0 is `world`, every parent comes before its child, and names
/// are non-empty and unique.
fn check_tree(bodies: &[BodyInfo]) -> Result<(), String> {
    let Some(world) = bodies.first() else {
        return Err("no bodies (body 0 must be MuJoCo's 'world')".to_string());
    };
    if world.name != "world" || world.parent.is_some() || world.joint.is_some() {
        return Err(format!(
            "body 0 must be 'world' with no parent and no joint, got '{}' (parent {:?}, joint {:?})",
            world.name,
            world.parent,
            world.joint.as_ref().map(|j| &j.name)
        ));
    }
    let mut names = std::collections::BTreeSet::new();
    for (index, body) in bodies.iter().enumerate() {
        if body.name.is_empty() {
            return Err(format!(
                "body #{index} has no name (URDF links and /tf frames need one)"
            ));
        }
        if !names.insert(body.name.as_str()) {
            return Err(format!(
                "body name '{}' (#{index}) is used twice",
                body.name
            ));
        }
        if index > 0 {
            match body.parent {
                Some(parent) if parent < index => {}
                other => {
                    return Err(format!(
                        "body '{}' (#{index}) has parent {other:?}; it must be a body before it",
                        body.name
                    ))
                }
            }
        }
    }
    Ok(())
}

fn check_finite(values: &[f64]) -> Result<(), ()> {
    values.iter().all(|v| v.is_finite()).then_some(()).ok_or(())
}

fn check_positive(values: &[f64]) -> Result<(), ()> {
    values
        .iter()
        .all(|v| v.is_finite() && *v > 0.0)
        .then_some(())
        .ok_or(())
}

/// Rounds to 1e-12 (m or rad) so that the XML reads `2.4` and `0` rather
/// than `2.4000000000000004` and `-0.00000000000000022`.
fn tidy(v: [f64; 3]) -> [f64; 3] {
    v.map(|x| {
        let rounded = (x * 1e12).round() / 1e12;
        // Also turns -0 into 0.
        if rounded == 0.0 {
            0.0
        } else {
            rounded
        }
    })
}

/// 0.1_f32 as 0.1_f64 rather than 0.10000000149011612, so the XML stays readable.
fn f32_to_f64_shortest(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

fn quat_conjugate([w, x, y, z]: [f64; 4]) -> [f64; 4] {
    [w, -x, -y, -z]
}

/// Hamilton product `a * b` of `[w, x, y, z]` quaternions.
fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// `q * v * q^-1` for a unit quaternion `q`.
fn quat_rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let r = quat_to_matrix(q);
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}
