//! A URDF built from MuJoCo's kinematic tree, for Foxglove's 3D panel.
//!
//! # Frames: one URDF link per MuJoCo body, at the body frame
//!
//! Each body becomes a link of the same name (body 0, MuJoCo's `world`,
//! becomes the root link `world`), with its geoms as visuals placed in the
//! body frame. The joint from the parent link to the link has the body's
//! rest pose in its parent (`pos`, `quat`) as origin; a body without joint
//! gets a `fixed` joint, a hinge a `revolute` (with `range`) or `continuous`
//! (without) joint about its axis.
//!
//! The /tf publisher sends, for every body, the pose of the body frame in
//! its parent body's frame: `parent_frame_id` = parent link name,
//! `child_frame_id` = body name (see [`body_pose_in_parent`]). Foxglove
//! places each link's visuals with those transforms, so what it shows is
//! exactly MuJoCo's pose, whatever the joint.
//!
//! URDF rotates a joint about the child link origin, MuJoCo about the
//! joint's anchor (`JointInfo::pos`). The two agree when the anchor is at the
//! body origin (put the body frame at the pin); otherwise the URDF is right at zero joint angle and under /tf, but
//! a viewer that drives it from joint angles alone would pivot about the
//! body origin instead of the pin.

use urdf_rs as urdf;

use super::LogError;

/// One MuJoCo body, as the sim copies it from `mjModel`.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyInfo {
    /// Body name; body 0 must be `world`.
    pub name: String,
    /// Index of the parent body, `None` only for body 0 (and smaller than
    /// this body's index, as in MuJoCo's body order).
    pub parent: Option<usize>,
    /// Body frame origin in the parent body frame [m] (`body_pos`).
    pub pos: [f64; 3],
    /// Body frame orientation in the parent body frame, `[w, x, y, z]` (`body_quat`).
    pub quat: [f64; 4],
    /// The hinge joining the body to its parent, `None` for a welded body.
    pub joint: Option<JointInfo>,
    /// Geoms attached to the body.
    pub geoms: Vec<GeomInfo>,
}

/// A MuJoCo hinge joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    /// Rotation axis in the body frame (any length > 0).
    pub axis: [f64; 3],
    /// Limits `[lower, upper]` [rad], `None` for an unlimited joint.
    pub range: Option<[f64; 2]>,
    /// Joint anchor in the body frame [m] (see the module doc).
    pub pos: [f64; 3],
}

/// Geom shapes, with MuJoCo's size conventions (half sizes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GeomShape {
    /// Half extents along x, y, z [m].
    Box {
        half: [f64; 3],
    },
    /// Along the geom's z axis [m].
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// Along the geom's z axis; `half_length` of the cylindrical part [m].
    Capsule {
        radius: f64,
        half_length: f64,
    },
}

/// A geom in its body's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeomInfo {
    pub shape: GeomShape,
    /// [m], in the body frame.
    pub pos: [f64; 3],
    /// `[w, x, y, z]`, in the body frame.
    pub quat: [f64; 4],
    pub rgba: [f32; 4],
}

/// Builds the URDF text of `bodies` (MuJoCo's body order, body 0 = `world`).
///
/// Capsules become a cylinder and two spheres, since URDF 1.0 has no capsule.
/// Fixed joints are named `<parent>_to_<child>`. Errors name the body or
/// joint at fault: a bad tree, duplicate names, non-finite or zero
/// quaternions and axes, inverted ranges, non-positive sizes.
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
        // The link with its visuals.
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
    Ok(format!("<?xml version=\"1.0\"?>\n{xml}\n"))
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
    let (joint_type, limit) = match hinge.range {
        Some([lower, upper]) => {
            if !(lower.is_finite() && upper.is_finite() && lower <= upper) {
                return Err(format!(
                    "joint '{}': range [{lower}, {upper}] rad is not an interval",
                    hinge.name
                ));
            }
            // Effort and velocity limits live in the MJCF and the hydraulics,
            // not here; URDF requires the attributes, so they are 0.
            let limit = urdf::JointLimit {
                lower,
                upper,
                effort: 0.0,
                velocity: 0.0,
                ..urdf::JointLimit::default()
            };
            (urdf::JointType::Revolute, limit)
        }
        None => {
            // Infinite bounds are left out of the XML.
            let limit = urdf::JointLimit {
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
                effort: 0.0,
                velocity: 0.0,
                ..urdf::JointLimit::default()
            };
            (urdf::JointType::Continuous, limit)
        }
    };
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
        dynamics: None,
        mimic: None,
        safety_controller: None,
    })
}

/// The link of a body: one visual per geom (three for a capsule).
fn link_from_body(body: &BodyInfo) -> Result<urdf::Link, String> {
    let mut visual = Vec::with_capacity(body.geoms.len());
    for (i, geom) in body.geoms.iter().enumerate() {
        let context = || format!("body '{}', geom #{i}", body.name);
        let quat = normalized_quat(geom.quat)
            .ok_or_else(|| format!("{}: quat {:?} is not a rotation", context(), geom.quat))?;
        check_finite(&geom.pos)
            .map_err(|_| format!("{}: pos {:?} is not finite", context(), geom.pos))?;
        let material = urdf::Material {
            name: format!("{}_geom{i}", body.name),
            color: Some(urdf::Color {
                rgba: urdf::Vec4(geom.rgba.map(f32_to_f64_shortest)),
            }),
            texture: None,
        };
        let make = |geometry: urdf::Geometry, pos: [f64; 3], part: &str| urdf::Visual {
            name: Some(format!("{}_geom{i}{part}", body.name)),
            origin: urdf::Pose {
                xyz: urdf::Vec3(tidy(pos)),
                rpy: urdf::Vec3(tidy(quat_to_rpy(quat))),
            },
            geometry,
            material: Some(material.clone()),
        };
        match geom.shape {
            GeomShape::Box { half } => {
                check_positive(&half)
                    .map_err(|_| format!("{}: box half sizes {half:?} must be > 0", context()))?;
                let size = urdf::Vec3(half.map(|h| 2.0 * h));
                visual.push(make(urdf::Geometry::Box { size }, geom.pos, ""));
            }
            GeomShape::Cylinder {
                radius,
                half_length,
            } => {
                check_positive(&[radius, half_length]).map_err(|_| {
                    format!(
                        "{}: cylinder radius {radius}, half length {half_length} must be > 0",
                        context()
                    )
                })?;
                let length = 2.0 * half_length;
                visual.push(make(
                    urdf::Geometry::Cylinder { radius, length },
                    geom.pos,
                    "",
                ));
            }
            GeomShape::Sphere { radius } => {
                check_positive(&[radius])
                    .map_err(|_| format!("{}: sphere radius {radius} must be > 0", context()))?;
                visual.push(make(urdf::Geometry::Sphere { radius }, geom.pos, ""));
            }
            GeomShape::Capsule {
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
                let length = 2.0 * half_length;
                visual.push(make(
                    urdf::Geometry::Cylinder { radius, length },
                    geom.pos,
                    "",
                ));
                for (sign, part) in [(1.0, "_cap_top"), (-1.0, "_cap_bottom")] {
                    let end_in_body = quat_rotate(quat, [0.0, 0.0, sign * half_length]);
                    let pos = [
                        geom.pos[0] + end_in_body[0],
                        geom.pos[1] + end_in_body[1],
                        geom.pos[2] + end_in_body[2],
                    ];
                    visual.push(make(urdf::Geometry::Sphere { radius }, pos, part));
                }
            }
        }
    }
    Ok(urdf::Link {
        name: body.name.clone(),
        inertial: urdf::Inertial::default(),
        visual,
        collision: Vec::new(),
    })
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

/// `q / |q|`, or `None` for a zero or non-finite quaternion.
fn normalized_quat(q: [f64; 4]) -> Option<[f64; 4]> {
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    (norm.is_finite() && norm > 1e-12).then(|| q.map(|c| c / norm))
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

/// Rotation matrix (row-major) of a unit quaternion `[w, x, y, z]`.
fn quat_to_matrix([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    [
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
    ]
}
