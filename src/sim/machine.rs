//! The machine as data, from the MJCF name contract (`mjcf/README.md`):
//! every hinge joint `NAME` with a tendon and an actuator `NAME_cyl` and the
//! pin sites `NAME_cyl_barrel` / `NAME_cyl_rod` is an actuated joint, in
//! model order. A joint that carries none of these names is passive (the
//! links of a four-bar). A joint that carries some but not all of them, or
//! that is not a hinge, is an error naming the MJCF file and the name.
//!
//! Also here: the model's kinematic tree as plain data for the URDF, so that
//! `log/` never reads MuJoCo.

use super::kinematics::{CylinderMap, Hinge, JointIds};
use crate::error::{Error, Result};
use crate::log::urdf::BodyInfo;
use crate::mujoco::{MjError, Model, ObjKind};

/// Samples of each cylinder's length map over its joint's range.
const MAP_SAMPLES: usize = 721;

/// One actuated joint: its name, its MuJoCo ids and its cylinder's length map.
#[derive(Debug, Clone)]
pub struct ActuatedJoint {
    pub name: String,
    pub ids: JointIds,
    pub map: CylinderMap,
    /// The joint axis' component along world +y at home (+1 or -1 for the
    /// planar front): the IK's convention is a +y axis for every joint.
    pub axis_y: f64,
}

impl ActuatedJoint {
    /// The actuator's name (`NAME_cyl`), as the hydraulics and logs use it.
    pub fn cylinder_name(&self) -> String {
        format!("{}_cyl", self.name)
    }
}

/// The contract names of joint `name`.
fn contract_names(name: &str) -> [(ObjKind, String); 4] {
    let cyl = format!("{name}_cyl");
    [
        (ObjKind::Tendon, cyl.clone()),
        (ObjKind::Actuator, cyl.clone()),
        (ObjKind::Site, format!("{cyl}_barrel")),
        (ObjKind::Site, format!("{cyl}_rod")),
    ]
}

/// The actuated joints of `model` (loaded from `file`, for the messages),
/// in model order, with their ids. Passive joints are skipped.
pub fn discover_joints(model: &Model, file: &str) -> Result<Vec<JointIds>> {
    // A cylinder (tendon or actuator NAME_cyl) whose joint NAME is missing,
    // e.g. a renamed joint: an error naming the MJCF and both names, not a
    // silently dropped cylinder.
    for (kind, count) in [
        (ObjKind::Tendon, model.ntendon()),
        (ObjKind::Actuator, model.nu()),
    ] {
        for i in 0..count {
            let cyl = model.name(kind, i);
            let Some(joint) = cyl.strip_suffix("_cyl") else {
                continue;
            };
            if model.id(ObjKind::Joint, joint).is_err() {
                return Err(Error::Inconsistent {
                    file: file.to_string(),
                    message: format!(
                        "the model has a {} named '{cyl}' but no joint named '{joint}' for it to \
                         drive (the cylinder contract in mjcf/README.md: hinge joint NAME with \
                         tendon and actuator NAME_cyl)",
                        kind_label(kind)
                    ),
                });
            }
        }
    }
    let mut found = Vec::new();
    for j in 0..model.njnt() {
        let name = model.name(ObjKind::Joint, j);
        if name.is_empty() {
            continue;
        }
        let names = contract_names(&name);
        let present: Vec<bool> = names.iter().map(|(k, n)| model.id(*k, n).is_ok()).collect();
        if !present.iter().any(|&p| p) {
            continue; // passive joint
        }
        if let Some(k) = present.iter().position(|&p| !p) {
            let (kind, missing) = &names[k];
            return Err(Error::Inconsistent {
                file: file.to_string(),
                message: format!(
                    "the model has no {} named '{missing}', which joint '{name}' needs: it has other \
                     cylinder names of the contract in mjcf/README.md (tendon and actuator NAME_cyl, \
                     sites NAME_cyl_barrel and NAME_cyl_rod)",
                    kind_label(*kind)
                ),
            });
        }
        if !model.jnt_is_hinge(j) {
            return Err(Error::Inconsistent {
                file: file.to_string(),
                message: format!(
                    "joint '{name}' carries the cylinder names '{name}_cyl' but is not a hinge; \
                     actuated joints must be hinges (a new actuator type is needed for others)"
                ),
            });
        }
        found.push(JointIds::find(model, &name).map_err(|source| Error::Model {
            file: file.to_string(),
            source,
        })?);
    }
    if found.is_empty() {
        return Err(Error::Model {
            file: file.to_string(),
            source: MjError::NotFound {
                kind: "actuated joint",
                name: "NAME' (no hinge joint NAME with tendon, actuator NAME_cyl and sites NAME_cyl_barrel/_rod"
                    .into(),
            },
        });
    }
    Ok(found)
}

fn kind_label(kind: ObjKind) -> &'static str {
    match kind {
        ObjKind::Tendon => "tendon",
        ObjKind::Actuator => "actuator",
        ObjKind::Site => "site",
        ObjKind::Joint => "joint",
        ObjKind::Body => "body",
        ObjKind::Geom => "geom",
        ObjKind::Camera => "camera",
    }
}

/// The actuated joints with their length maps and axis signs.
pub fn actuated_joints(model: &Model, file: &str) -> Result<Vec<ActuatedJoint>> {
    let model_err = |source| Error::Model {
        file: file.to_string(),
        source,
    };
    discover_joints(model, file)?
        .into_iter()
        .map(|ids| {
            let name = model.name(ObjKind::Joint, ids.joint);
            let map = CylinderMap::build(model, &ids, MAP_SAMPLES).map_err(model_err)?;
            let axis = model.jnt_axis()[ids.joint];
            Ok(ActuatedJoint {
                name,
                ids,
                map,
                axis_y: if axis[1] >= 0.0 { 1.0 } else { -1.0 },
            })
        })
        .collect()
}

/// The model's kinematic tree, mass properties and geometry, for the URDF.
// log: the extraction lives in log::urdf::bodies_from_model (dynamics,
// materials, collisions, meshes); joint limits are set by the builder.
pub fn body_infos(model: &Model) -> Vec<BodyInfo> {
    crate::log::urdf::bodies_from_model(model, &std::collections::BTreeMap::new())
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
    /// The machine as built (`[machine] build`): what was drawn, for the
    /// metrics and the MCAP metadata.
    pub build: crate::scenario::MachineDraw,
}

/// The passive linkage hinges of `joints`, in the order of
/// `MachineInfo::passive_joint_names`.
pub fn passive_hinges(joints: &[ActuatedJoint]) -> impl Iterator<Item = &Hinge> {
    joints
        .iter()
        .filter_map(|j| j.map.linkage())
        .flat_map(|l| l.passive.iter())
}

impl MachineInfo {
    pub fn new(model: &Model, joints: &[ActuatedJoint]) -> MachineInfo {
        MachineInfo {
            joint_names: joints.iter().map(|j| j.name.clone()).collect(),
            cylinder_names: joints.iter().map(|j| j.cylinder_name()).collect(),
            passive_joint_names: passive_hinges(joints)
                .map(|h| model.name(ObjKind::Joint, h.joint).to_string())
                .collect(),
            bodies: body_infos(model),
            body_fixed: (0..model.nbody())
                .map(|b| model.body_jntnum()[b] == 0)
                .collect(),
            mujoco_version: crate::mujoco::library_version(),
            build: crate::scenario::MachineDraw::default(),
        }
    }
}
