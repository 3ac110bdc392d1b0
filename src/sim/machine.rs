//! The machine as data, from the MJCF name contract (`mjcf/README.md`):
//! every hinge joint `NAME` with a tendon and an actuator `NAME_cyl` and the
//! pin sites `NAME_cyl_barrel` / `NAME_cyl_rod` is an actuated joint, in
//! model order. A joint that carries none of these names is passive (the
//! links of a four-bar). A joint that carries some but not all of them, or
//! that is not a hinge, is an error naming the MJCF file and the name.
//!
//! Also here: the model's kinematic tree as plain data
//! ([`crate::description`]), so that `log/` never reads MuJoCo.

use super::kinematics::{CylinderMap, Hinge, JointIds};
use crate::description::{
    BodyInfo, GeomInfo, GeomShape, InertialInfo, JointInfo, JointLimits, MachineInfo,
};
use crate::error::{Error, Result};
use crate::mujoco::{GeomType, MjError, Model, ObjKind};
use std::collections::BTreeMap;
use std::path::Path;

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

/// The names of the actuated joints of `model` (loaded from `file`, for
/// the messages), in model order.
pub fn joint_names(model: &Model, file: &Path) -> Result<Vec<String>> {
    Ok(discover_joints(model, &file.display().to_string())?
        .into_iter()
        .map(|ids| model.name(ObjKind::Joint, ids.joint))
        .collect())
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

/// The model's kinematic tree, mass properties and geometry, for the URDF
/// (joint limits are set by the builder).
pub fn body_infos(model: &Model) -> Vec<BodyInfo> {
    bodies_from_model(model, &BTreeMap::new())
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
            build: serde_json::Value::Null,
        }
    }
}

/// MuJoCo's default geom colour: a geom with this `rgba` takes its
/// material's colour.
const MUJOCO_DEFAULT_RGBA: [f32; 4] = [0.5, 0.5, 0.5, 1.0];

/// The effort and velocity bounds the hydraulics put on each of the twin's
/// joints (`boom`, `arm`, `bucket`; other names are skipped), by joint
/// name, for [`bodies_from_model`] or [`set_joint_limits`]:
/// [`JointLimits::from_cylinder`] with
/// - pin force = highest supply pressure x bore area (the pump's cut-off
///   `max_pressure_pa`, or the constant supply pressure);
/// - piston speed = the largest flow into the smaller (rod-side) area: the
///   pump's displacement limit, capped by one valve edge passing its rated
///   flow `Q_N` at the whole supply pressure (`Q_N sqrt(2 p_max / dp_N)`, the
///   rating being for two edges in series);
/// - moment arms `dL/dq` sampled at 64 angles over the stroke from the
///   joint's cylinder map (MuJoCo's tendon Jacobian).
pub fn hydraulic_joint_limits(
    scenario: &crate::scenario::Scenario,
    joints: &[(&str, &CylinderMap)],
) -> BTreeMap<String, JointLimits> {
    use crate::hydraulics::SupplyParams;
    let (p_max_pa, pump_flow_m3_s) = match &scenario.supply {
        SupplyParams::Pump(p) => (p.max_pressure_pa, Some(p.max_flow_m3_s())),
        SupplyParams::ConstantPressure(c) => (c.pressure_pa, None),
    };
    let machine = &scenario.machine;
    let mut limits = BTreeMap::new();
    for &(name, map) in joints {
        let Ok(actuator) = machine.actuator(name) else {
            continue;
        };
        let cylinder = &actuator.cylinder;
        let valve = &actuator.valve;
        let valve_flow_m3_s = valve.rated_flow_lpm / 60_000.0
            * (2.0 * p_max_pa / valve.rated_pressure_drop_pa).sqrt();
        let flow_m3_s = pump_flow_m3_s.map_or(valve_flow_m3_s, |q| q.min(valve_flow_m3_s));
        let speed_m_s = flow_m3_s / cylinder.area_b_m2().min(cylinder.area_a_m2());
        let force_n = p_max_pa * cylinder.area_a_m2().max(cylinder.area_b_m2());
        let [q0, q1] = map.q_stroke;
        let arms: Vec<f64> = (0..64)
            .map(|k| map.length(q0 + (q1 - q0) * k as f64 / 63.0).1)
            .collect();
        if let Some(l) = JointLimits::from_cylinder(force_n, speed_m_s, &arms) {
            limits.insert(name.to_string(), l);
        }
    }
    limits
}

/// The model's kinematic tree, mass properties, joint data and geoms.
/// A geom's colour is its own `rgba` when it differs from MuJoCo's default
/// grey (it then wins over the material, as in MuJoCo's renderer), else its
/// material's `rgba`; a geom that can collide (`contype` or `conaffinity`
/// non-zero) is marked `collision`.
/// `limits` gives effort and velocity bounds by joint name (joints not in
/// it get none). Geoms of kinds URDF cannot show (planes, height fields,
/// ellipsoids) are left out.
pub fn bodies_from_model(model: &Model, limits: &BTreeMap<String, JointLimits>) -> Vec<BodyInfo> {
    let mut bodies = Vec::with_capacity(model.nbody());
    for b in 0..model.nbody() {
        let mut name = model.name(ObjKind::Body, b);
        if b == 0 {
            name = "world".into();
        } else if name.is_empty() {
            name = format!("body{b}");
        }
        let joint = if model.body_jntnum()[b] > 0 {
            let j = model.body_jntadr()[b] as usize;
            model.jnt_is_hinge(j).then(|| {
                let joint_name = model.name(ObjKind::Joint, j);
                JointInfo {
                    axis: model.jnt_axis()[j],
                    range: (model.jnt_limited()[j] != 0).then(|| model.jnt_range()[j]),
                    pos: model.jnt_pos()[j],
                    damping_n_m_s_per_rad: model.dof_damping()[model.jnt_dofadr()[j] as usize],
                    limits: limits.get(&joint_name).copied(),
                    name: joint_name,
                }
            })
        } else {
            None
        };
        let mass_kg = model.body_mass()[b];
        let inertial = (mass_kg > 0.0).then(|| InertialInfo {
            mass_kg,
            com_m: model.body_ipos()[b],
            principal_quat: model.body_iquat()[b],
            principal_kg_m2: model.body_inertia()[b],
        });
        let geoms = (0..model.ngeom())
            .filter(|&g| model.geom_bodyid()[g] as usize == b)
            .filter_map(|g| geom_from_model(model, g))
            .collect();
        bodies.push(BodyInfo {
            name,
            parent: (b > 0).then(|| model.body_parent()[b] as usize),
            pos: model.body_pos()[b],
            quat: model.body_quat()[b],
            joint,
            inertial,
            geoms,
        });
    }
    bodies
}

fn geom_from_model(model: &Model, g: usize) -> Option<GeomInfo> {
    let s = model.geom_size()[g];
    let shape = if model.geom_is_mesh(g) {
        let mesh = usize::try_from(model.geom_dataid()[g]).ok()?;
        let vertices = model
            .mesh_vertices(mesh)?
            .iter()
            .map(|v| v.map(f64::from))
            .collect();
        GeomShape::Mesh { vertices }
    } else {
        match model.geom_shape(g) {
            GeomType::Box => GeomShape::Box { half: s },
            GeomType::Sphere => GeomShape::Sphere { radius: s[0] },
            GeomType::Cylinder => GeomShape::Cylinder {
                radius: s[0],
                half_length: s[1],
            },
            GeomType::Capsule => GeomShape::Capsule {
                radius: s[0],
                half_length: s[1],
            },
            _ => return None,
        }
    };
    let own = model.geom_rgba()[g];
    let rgba = match usize::try_from(model.geom_matid()[g]) {
        Ok(mat) if own == MUJOCO_DEFAULT_RGBA => model.mat_rgba().get(mat).copied().unwrap_or(own),
        _ => own,
    };
    Some(GeomInfo {
        shape,
        pos: model.geom_pos()[g],
        quat: model.geom_quat()[g],
        rgba,
        collision: model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0,
    })
}
