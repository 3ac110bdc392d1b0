//! The machine as plain data: its bodies (kinematic tree, mass
//! properties, geoms), hinges and their bounds, and what the logs need to
//! know of it once, at the start ([`MachineInfo`]). Read from the MJCF by
//! `sim::machine`; written as a URDF and on `/tf` by `log`.

use std::collections::BTreeMap;

/// One MuJoCo body, as `sim::machine::bodies_from_model` copies it from
/// `mjModel`.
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
    /// Mass properties, `None` for a massless body (MuJoCo's `world`).
    pub inertial: Option<InertialInfo>,
    /// Geoms attached to the body.
    pub geoms: Vec<GeomInfo>,
}

/// A body's mass properties, as MuJoCo stores them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertialInfo {
    /// [kg] (`body_mass`).
    pub mass_kg: f64,
    /// Centre of mass in the body frame [m] (`body_ipos`).
    pub com_m: [f64; 3],
    /// Principal axes in the body frame, `[w, x, y, z]` (`body_iquat`).
    pub principal_quat: [f64; 4],
    /// Principal moments about the centre of mass [kg m^2] (`body_inertia`).
    pub principal_kg_m2: [f64; 3],
}

impl InertialInfo {
    /// The inertia tensor about the centre of mass in the body frame's axes
    /// [kg m^2], `R diag(I) R^T` (row-major, symmetric).
    pub fn tensor_in_body_kg_m2(&self) -> [[f64; 3]; 3] {
        let r =
            quat_to_matrix(normalized_quat(self.principal_quat).unwrap_or([1.0, 0.0, 0.0, 0.0]));
        let d = self.principal_kg_m2;
        let mut t = [[0.0; 3]; 3];
        for (i, row) in t.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = (0..3).map(|k| r[i][k] * d[k] * r[j][k]).sum();
            }
        }
        // Exact symmetry, and rounding noise (1e-16 of the trace) to 0.
        let trace = d.iter().sum::<f64>().abs();
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            {
                let mut v = 0.5 * (t[i][j] + t[j][i]);
                if v.abs() <= 1e-13 * trace {
                    v = 0.0;
                }
                t[i][j] = v;
                t[j][i] = v;
            }
        }
        t
    }
}

/// Effort and velocity bounds of a joint, for URDF's `<limit>`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointLimits {
    /// Largest joint torque [N m].
    pub effort_n_m: f64,
    /// Largest joint speed [rad/s].
    pub velocity_rad_s: f64,
}

impl JointLimits {
    /// The bounds a hydraulic cylinder puts on its joint: a pin force of at
    /// most `max_force_n` and a piston speed of at most
    /// `max_piston_speed_m_s`, through the moment arm `|dL/dq|` [m/rad]
    /// sampled over the stroke (`moment_arms_m`). Effort = force x the
    /// largest arm; velocity = speed / the smallest arm.
    ///
    /// `None` if the inputs are not positive and finite.
    pub fn from_cylinder(
        max_force_n: f64,
        max_piston_speed_m_s: f64,
        moment_arms_m: &[f64],
    ) -> Option<JointLimits> {
        let arms: Vec<f64> = moment_arms_m.iter().map(|a| a.abs()).collect();
        let max_arm = arms.iter().cloned().fold(f64::NAN, f64::max);
        let min_arm = arms.iter().cloned().fold(f64::NAN, f64::min);
        let ok = |v: f64| v.is_finite() && v > 0.0;
        (ok(max_force_n) && ok(max_piston_speed_m_s) && ok(max_arm) && ok(min_arm)).then(|| {
            JointLimits {
                effort_n_m: max_force_n * max_arm,
                velocity_rad_s: max_piston_speed_m_s / min_arm,
            }
        })
    }
}

/// Sets the effort and velocity bounds of the bodies' joints by joint name.
pub fn set_joint_limits(bodies: &mut [BodyInfo], limits: &BTreeMap<String, JointLimits>) {
    for joint in bodies.iter_mut().filter_map(|b| b.joint.as_mut()) {
        if let Some(l) = limits.get(&joint.name) {
            joint.limits = Some(*l);
        }
    }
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
    /// Viscous damping [N m s/rad] (`dof_damping`).
    pub damping_n_m_s_per_rad: f64,
    /// Effort and velocity bounds; `None` writes 0 (URDF requires both
    /// attributes; 0 means "not known" to every importer we know).
    pub limits: Option<JointLimits>,
}

/// Geom shapes, with MuJoCo's size conventions (half sizes).
#[derive(Debug, Clone, PartialEq)]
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
    /// Vertices [m] in the geom frame (MuJoCo's mesh frame).
    Mesh {
        vertices: Vec<[f64; 3]>,
    },
}

/// A geom in its body's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GeomInfo {
    pub shape: GeomShape,
    /// [m], in the body frame.
    pub pos: [f64; 3],
    /// `[w, x, y, z]`, in the body frame.
    pub quat: [f64; 4],
    /// Colour as MuJoCo draws it (see the module doc).
    pub rgba: [f32; 4],
    /// True for a geom that takes part in contacts: a `<collision>`.
    pub collision: bool,
}

/// `q / |q|`, or `None` for a zero or non-finite quaternion.
pub(crate) fn normalized_quat(q: [f64; 4]) -> Option<[f64; 4]> {
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    (norm.is_finite() && norm > 1e-12).then(|| q.map(|c| c / norm))
}

/// Rotation matrix (row-major) of a unit quaternion `[w, x, y, z]`.
pub(crate) fn quat_to_matrix([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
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

/// What the logs need to know of the machine, once, at the start: the
/// actuated joints' names, the bodies for the URDF and /tf, and which
/// bodies are welded to their parent (their transform never changes).
#[derive(Debug, Clone)]
pub struct MachineInfo {
    pub joint_names: Vec<String>,
    pub cylinder_names: Vec<String>,
    /// The passive linkage hinges (four-bar: side link, then H-link of each
    /// actuated joint that has a linkage, in the joints' order), as
    /// `Sample::passive_q_rad` lists them; logged on /joint_states so a
    /// reader can rebuild the whole configuration.
    pub passive_joint_names: Vec<String>,
    pub bodies: Vec<BodyInfo>,
    /// Per body: true if it has no joint of its own (a static transform).
    pub body_fixed: Vec<bool>,
    /// The MuJoCo library's version number (e.g. 222), for the metadata.
    pub mujoco_version: i32,
    /// The machine as built (`[machine] build`): what was drawn, as JSON,
    /// for the MCAP metadata (the metrics' `machine` is the same draw).
    pub build: serde_json::Value,
}
