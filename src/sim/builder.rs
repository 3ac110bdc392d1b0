//! Building the twin from a scenario and a model: the actuated joints from
//! the MJCF's name contract, the reference, the initial state (payload
//! included, holding pressures that balance it), the circuit, and one
//! controller per joint from the registry.
//!
//! The scenario's per-joint tables are read here only, by joint NAME, in
//! the small functions at the end of this file.

use super::accumulator::MetricsAccumulator;
use super::disturbance::payload_mass;
use super::friction::FrictionLinearisation;
use super::kinematics::set_pose;
use super::ledger::MechLedger;
use super::machine::{actuated_joints, ActuatedJoint};
use super::reference::Reference;
use super::sample::{BodyPose, JointSample, Sample};
use super::twin::{energy_of, piston_reference, set_payload, Twin};
use crate::control::{JointController, JointSensors, JointState, Measurement, PlantNominal};
use crate::description::MachineInfo;
use crate::error::{Error, Result};
use crate::hydraulics::{ActuatorParams, Circuit, CircuitParams};
use crate::mujoco::{Data, Model, ObjKind};
use crate::registry::{self, Setup};
use crate::scenario::{ActuatorConfig, JointWaypoint, MachineDraw, Scenario, TrajectoryConfig};
use std::path::Path;

// python: the type of [`Twin::with_controllers`]'s factory.
/// Makes one joint's controller from its [`Setup`] (error: the message).
pub type ControllerFactory<'f> =
    dyn FnMut(&Setup) -> std::result::Result<Box<dyn JointController>, String> + 'f;

/// Reference samples per second checked against the cylinders' strokes.
const REFERENCE_CHECK_HZ: f64 = 100.0;
/// Distance the reference keeps from the cylinders' end stops [deg].
const STROKE_MARGIN_DEG: f64 = 0.5;
/// Low-side chamber pressure of the initial holding state above tank [Pa].
const HOLDING_LOW_ABOVE_TANK_PA: f64 = 0.3e6;

impl Twin {
    /// Build the twin for `scenario` on `model` with controller `kind`.
    /// `file` names the scenario in error messages.
    pub fn new(model: &Model, scenario: &Scenario, kind: &str, file: &str) -> Result<Twin> {
        Twin::with_controllers(model, scenario, kind, file, &mut |s| {
            registry::build(kind, s)
        })
    }

    // python: the one hook for controllers from outside the registry (the
    // Python package's). `factory` makes each joint's controller from its
    // [`Setup`]; `kind` names the controller in the metrics and logs.
    /// Build the twin with the controllers `factory` makes, one per joint.
    pub fn with_controllers(
        model: &Model,
        scenario: &Scenario,
        kind: &str,
        file: &str,
        factory: &mut ControllerFactory<'_>,
    ) -> Result<Twin> {
        let inconsistent = |message: String| Error::Inconsistent {
            file: file.to_string(),
            message,
        };
        let mjcf_file = Path::new(file)
            .parent()
            .unwrap_or(Path::new(""))
            .join(&scenario.machine.mjcf)
            .display()
            .to_string();
        let joints = actuated_joints(model, &mjcf_file)?;
        let n = joints.len();
        let names: Vec<&str> = joints.iter().map(|j| j.name.as_str()).collect();
        // A joint table the MJCF lacks: the message names the MJCF as well
        // as the scenario key, so the user knows which model to look at.
        scenario.check_joints(file, &names).map_err(|e| match e {
            crate::scenario::ScenarioError::Key { file, key, message } => {
                crate::scenario::ScenarioError::Key {
                    file,
                    key,
                    message: format!("{message}; the MJCF is {mjcf_file}"),
                }
            }
            other => other,
        })?;
        let model_err = |source| Error::Model {
            file: mjcf_file.clone(),
            source,
        };
        let mut data = Data::with_private_model(model)?;
        let dt = scenario.sim.physics_dt;
        let ratio = scenario.sim.control_dt / dt;
        if (ratio - ratio.round()).abs() > 1e-6 {
            return Err(inconsistent(format!(
                "sim.control_dt = {} must be a whole multiple of sim.physics_dt = {dt}",
                scenario.sim.control_dt
            )));
        }
        let control_every = (ratio.round() as u64).max(1);
        let energy_every = ((1.0 / scenario.sim.log_hz / dt).round() as u64).max(1);
        let tip_site = model.id(ObjKind::Site, "bucket_tip").map_err(model_err)?;
        let payload_body = model.id(ObjKind::Body, "payload").map_err(model_err)?;
        let payload_site = model.id(ObjKind::Site, "payload").map_err(model_err)?;
        let gravity = -model.gravity()[2];

        // The reference, and where the machine starts.
        let initial = initial_pose_rad(scenario, &joints).map_err(inconsistent)?;
        let reference =
            build_reference(model, scenario, &joints, initial.as_deref()).map_err(inconsistent)?;
        check_reference(&reference, &joints, scenario.duration).map_err(inconsistent)?;
        let mut ref_now = vec![JointState::default(); n];
        reference
            .sample_into(0.0, &mut ref_now)
            .map_err(inconsistent)?;
        let start: Vec<f64> = initial.unwrap_or_else(|| ref_now.iter().map(|r| r.q).collect());
        for (j, joint) in joints.iter().enumerate() {
            let [lo, hi] = joint.map.q_stroke;
            if start[j] < lo || start[j] > hi {
                return Err(inconsistent(format!(
                    "initial pose of {} = {:.2} deg: its cylinder's stroke allows {:.2} .. {:.2} deg",
                    joint.name,
                    start[j].to_degrees(),
                    lo.to_degrees(),
                    hi.to_degrees()
                )));
            }
        }

        // Physics options for this run (on the private copy).
        {
            let pm = data.private_model_mut()?;
            pm.set_timestep(dt);
            // Energies are computed at the start and the end only (a
            // scratch evaluation), not every step: the flag costs ~1 us/step.
            pm.set_energy_enabled(false);
            if scenario.soil.enabled {
                // The soil model is the ground while digging.
                pm.set_contacts_enabled(false);
            }
        }

        // The machine as built: the link masses (mass and inertia scaled
        // together, the centre of mass kept) on the private model the twin
        // steps; the controllers' nominal keeps the MJCF's (`empty` below is
        // made from the shared model).
        let drawer = scenario.machine.drawer(scenario.seed);
        let mut link_masses = Vec::new();
        for b in 0..model.nbody() {
            let m0 = model.body_mass()[b];
            if model.body_jntnum()[b] <= 0 || m0.is_nan() || m0 <= 0.0 {
                continue;
            }
            let name = model.name(ObjKind::Body, b);
            let m = drawer.body_mass(&name, m0);
            if m != m0 {
                let s = m / m0;
                let i0 = model.body_inertia()[b];
                data.set_body_inertial(b, m, [i0[0] * s, i0[1] * s, i0[2] * s])?;
            }
            link_masses.push((name, m0, m));
        }
        let (fluid, built_joints) = scenario.machine.built(scenario.seed);

        // The initial state: payload present at t = 0 in the bucket first
        // (so the holding pressures carry it), then the pose, at rest. The
        // payload body sits where the scenario puts the load's centre.
        if let Some(point) = scenario.payload.point {
            check_payload_parent(model, payload_body, &mjcf_file).map_err(inconsistent)?;
            data.set_body_pos(payload_body, point)?;
        }
        let payload_now_kg = payload_mass(&scenario.payload, 0.0);
        if payload_now_kg > 0.0 {
            set_payload(&mut data, payload_body, payload_now_kg)?;
        }
        // four-bar: the start pose with every linkage loop closed (set_pose
        // runs mj_forward).
        let pose: Vec<(&str, f64)> = joints
            .iter()
            .zip(&start)
            .map(|(joint, &q)| (joint.name.as_str(), q))
            .collect();
        set_pose(model, &mut data, &pose)?;

        // The circuit, with each stroke from the MJCF tendon range.
        let mut params = CircuitParams {
            tank_pressure_pa: scenario.machine.tank_pressure_pa,
            max_substep_s: scenario.sim.hydraulic_substep,
            edge_linearisation: scenario.machine.edge_linearisation,
            force_output: scenario.machine.force_output,
            fluid: fluid.clone(),
            supply: scenario.supply.clone(),
            actuators: Vec::with_capacity(n),
        };
        for joint in &joints {
            let a = built_joints
                .get(&joint.name)
                .cloned()
                .map_or_else(|| actuator_config(scenario, &joint.name), Ok)
                .map_err(inconsistent)?;
            let mut cylinder = a.cylinder.clone();
            cylinder.stroke_m = joint.map.stroke_m;
            params.actuators.push(ActuatorParams {
                name: joint.cylinder_name(),
                cylinder,
                valve: a.valve.clone(),
            });
        }
        params
            .validate()
            .map_err(|e| inconsistent(format!("hydraulics: {e}")))?;
        let mut circuit =
            Circuit::new(&params).map_err(|e| inconsistent(format!("hydraulics: {e}")))?;
        // Chamber pressures that hold the machine (and payload) still
        // against gravity: bias force of the dof over the moment arm.
        for (j, joint) in joints.iter().enumerate() {
            // four-bar: gravity reduced through the closed chain over dL/dq.
            let holding_n = joint.map.holding_force_n(&data, &joint.ids);
            circuit.set_position(
                j,
                data.ten_length()[joint.ids.tendon] - joint.map.retracted_m,
            );
            circuit.set_holding_pressures(
                j,
                holding_n,
                scenario.machine.tank_pressure_pa + HOLDING_LOW_ABOVE_TANK_PA,
            );
        }

        // Controllers and sensors, one per joint. The controllers' nominal
        // inertia is the machine's as the MJCF describes it (empty bucket).
        let mut sensor_params = scenario.sensors.clone();
        sensor_params.seed = scenario.seed;
        let mut empty = Data::new(model)?;
        empty.qpos_mut().copy_from_slice(data.qpos());
        empty.forward()?;
        // The same machine with the rated payload in the bucket: the
        // heaviest load the controllers' margins are made for.
        let rated_kg = rated_payload_kg(model, scenario);
        let mut rated = Data::with_private_model(model)?;
        if rated_kg > 0.0 {
            if let Some(point) = scenario.payload.point {
                rated.set_body_pos(payload_body, point)?;
            }
            set_payload(&mut rated, payload_body, rated_kg)?;
        }
        rated.qpos_mut().copy_from_slice(data.qpos());
        rated.forward()?;
        let mut controllers = Vec::with_capacity(n);
        let mut sensors = Vec::with_capacity(n);
        for (j, joint) in joints.iter().enumerate() {
            let nominal =
                nominal_for_joint(&empty, &rated, scenario, joint).map_err(inconsistent)?;
            // What the controller will see first (noise-free) and is asked.
            let st = circuit.actuator_state(j);
            let first = Measurement {
                t: 0.0,
                position_m: data.ten_length()[joint.ids.tendon] - joint.map.retracted_m,
                p_a_pa: st.p_a_pa,
                p_b_pa: st.p_b_pa,
                p_s_pa: circuit.supply_state().pressure_pa,
            };
            let r0 = piston_reference(&joint.map, &ref_now[j]);
            let setup = Setup {
                joint: &joint.name,
                config: &scenario.controller,
                nominal: &nominal,
                dt_s: scenario.sim.control_dt,
                first: &first,
                reference: &r0,
            };
            controllers.push(factory(&setup).map_err(inconsistent)?);
            sensors.push(
                JointSensors::new(&sensor_params, j as u64)
                    .map_err(|e| inconsistent(e.to_string()))?,
            );
        }

        let mut info = MachineInfo::new(data.model(), &joints);
        let build = MachineDraw::record(
            scenario.machine.build,
            scenario.seed,
            &fluid,
            &built_joints,
            &link_masses,
        );
        info.build = serde_json::to_value(&build).unwrap_or_default();
        // log: joint effort/velocity limits for the URDF, from the hydraulics.
        let maps: Vec<(&str, &crate::sim::CylinderMap)> =
            joints.iter().map(|j| (j.name.as_str(), &j.map)).collect();
        crate::description::set_joint_limits(
            &mut info.bodies,
            &super::machine::hydraulic_joint_limits(scenario, &maps),
        );
        let sample = Sample {
            joints: vec![JointSample::default(); n],
            passive_q_rad: vec![0.0; info.passive_joint_names.len()],
            passive_qd_rad_s: vec![0.0; info.passive_joint_names.len()],
            bodies: vec![BodyPose::default(); model.nbody()],
            ..Sample::default()
        };
        let soil = if scenario.soil.enabled {
            Some(super::soil::SoilLink::new(
                model,
                &scenario.soil,
                gravity,
                file,
            )?)
        } else {
            None
        };
        let force = (0..n).map(|j| circuit.pin_force_n(j)).collect();
        let mut twin = Twin {
            soil,
            qvel_prev: data.qvel().to_vec(),
            ledger: MechLedger::new(energy_of(&data)),
            friction: FrictionLinearisation::new(model.dof_damping().to_vec(), n),
            data,
            info,
            build,
            reference,
            circuit,
            controllers,
            sensors,
            scenario: scenario.clone(),
            controller_name: kind.to_string(),
            dt,
            control_every,
            energy_every,
            step_index: 0,
            tip_site,
            payload_body,
            payload_site,
            payload_now_kg,
            gravity,
            ref_now,
            ref_memo: None,
            x_p: vec![0.0; n],
            v_p: vec![0.0; n],
            x_p_prev: vec![0.0; n],
            v_p_prev: vec![0.0; n],
            v_disp: vec![0.0; n],
            moment: vec![0.0; n],
            force,
            acc: MetricsAccumulator::new(n, scenario.sim.control_dt),
            sample,
            pending_tick: false,
            joints,
        };
        // The step loop starts with MuJoCo's kinematics at t = 0 (set_pose
        // ran mj_forward) and the hydraulics there.
        twin.read_pistons();
        twin.x_p_prev.copy_from_slice(&twin.x_p);
        Ok(twin)
    }
}

/// `payload.point` is in the bucket's body frame: the MJCF's `payload` body
/// must be a child of `bucket` with no rotation of its own, so that its
/// position in its parent's frame is that point.
fn check_payload_parent(model: &Model, payload: usize, mjcf_file: &str) -> Result<(), String> {
    let parent = model.body_parent()[payload] as usize;
    let q = model.body_quat()[payload];
    let unrotated = (q[0] - 1.0).abs() <= 1e-12 && q[1..].iter().all(|v| v.abs() <= 1e-12);
    if model.name(ObjKind::Body, parent) != "bucket" || !unrotated {
        return Err(format!(
            "payload.point is in the bucket's frame, so the MJCF's `payload` body must be an unrotated child of `bucket`; in {mjcf_file} it is a child of `{}` with quat {q:?}",
            model.name(ObjKind::Body, parent)
        ));
    }
    Ok(())
}

/// The rated payload of the nominal model [kg]: `[controller.nominal]
/// rated_payload_kg`, or the heaped capacity of the MJCF's bucket (ISO 7451
/// / SAE J296, [`crate::terrain::bucket::BucketGeometry`]) filled with the densest
/// loose soil class; 0 for a model whose bucket the soil cannot read.
pub fn rated_payload_kg(model: &Model, scenario: &Scenario) -> f64 {
    scenario
        .controller
        .nominal
        .rated_payload_kg
        .unwrap_or_else(|| {
            super::soil::bucket_spec(model)
                .and_then(|spec| crate::terrain::bucket::BucketGeometry::new(&spec))
                .map_or(0.0, |g| {
                    g.heaped_m3 * crate::scenario::rated_payload_density_kg_m3()
                })
        })
}

/// The controller's nominal model of joint `joint`: the one place it is
/// made. What the controller believes comes from the scenario's
/// `[controller.nominal]` table (frozen from the unperturbed plant when the
/// scenario was loaded, so a sweep's perturbation of the plant never reaches
/// it); the stroke from the MJCF; the inertia from `data` (the empty machine
/// at the start pose) seen at the piston, `M_jj / (dL/dq)^2`, times the
/// table's mass factor; the rated mass the same from `rated` (the machine
/// with the rated payload in the bucket, same pose).
pub fn nominal_for_joint(
    data: &Data<'_>,
    rated: &Data<'_>,
    scenario: &Scenario,
    joint: &ActuatedJoint,
) -> Result<PlantNominal, String> {
    let nj = scenario
        .controller
        .nominal
        .joint(&joint.name)
        .map_err(|e| e.to_string())?;
    let ns = scenario
        .controller
        .nominal
        .shared()
        .map_err(|e| e.to_string())?;
    let dof = joint.ids.dof;
    let moment = joint.map.piston(data.qpos()[joint.ids.qpos]).1;
    // four-bar: the chain's reduced inertia, not the hinge's own entry.
    let inertia = joint.map.reduced_inertia(data, dof, &data.full_inertia());
    let inertia_rated = joint.map.reduced_inertia(rated, dof, &rated.full_inertia());
    Ok(PlantNominal {
        area_a_m2: nj.area_a_m2(),
        area_b_m2: nj.area_b_m2(),
        stroke_m: joint.map.stroke_m,
        dead_volume_a_m3: nj.dead_volume_a_m3,
        dead_volume_b_m3: nj.dead_volume_b_m3,
        bulk_modulus_pa: ns.bulk_modulus_pa * nj.bulk_modulus_factor,
        kv_a: nj.kv_a(),
        kv_b: nj.kv_b(),
        supply_pressure_pa: ns.supply_pressure_pa,
        tank_pressure_pa: ns.tank_pressure_pa,
        mass_eq_kg: nj.mass_factor * inertia / (moment * moment),
        mass_eq_rated_kg: nj.mass_factor * inertia_rated / (moment * moment),
        viscous_n_s_per_m: nj.viscous_believed_n_s_per_m(),
        spool_bandwidth_hz: nj.spool_frequency_hz,
        load_force_n: 0.0,
        air_fraction: ns.air_fraction,
        polytropic_index: ns.polytropic_index,
        spool_damping: nj.spool_damping,
        valve_transition_pressure_pa: nj.transition_pressure_pa,
        valve_overlap_fraction: nj.overlap_fraction,
        valve_overlap_compensation: nj.overlap_compensation,
        valve_compensation_ramp: nj.compensation_ramp,
        position_noise_sigma_m: ns.position_noise_sigma_m,
        pressure_noise_sigma_pa: ns.pressure_noise_sigma_pa,
        io_latency_s: ns.io_latency_s,
    })
}

/// The reference of the scenario for `joints`; `Hold` holds the initial
/// pose (q = 0, the home pose, unless `initial` gives one).
pub fn build_reference(
    model: &Model,
    scenario: &Scenario,
    joints: &[ActuatedJoint],
    initial: Option<&[f64]>,
) -> Result<Reference, String> {
    match &scenario.trajectory {
        TrajectoryConfig::Hold => Ok(Reference::hold(
            initial.map_or_else(|| vec![0.0; joints.len()], <[f64]>::to_vec),
        )),
        TrajectoryConfig::Joint { waypoints } => {
            for (i, w) in waypoints.iter().enumerate() {
                check_waypoint_names(i, w, joints)?;
            }
            let per_joint = joints
                .iter()
                .map(|j| {
                    waypoints
                        .iter()
                        .enumerate()
                        .map(|(i, w)| Ok((w.t, waypoint_deg(i, w, &j.name)?.to_radians())))
                        .collect::<Result<Vec<_>, String>>()
                })
                .collect::<Result<Vec<_>, String>>()?;
            Reference::joints(per_joint).map_err(|e| format!("trajectory: {e}"))
        }
        TrajectoryConfig::Tip { waypoints } => {
            let [a, b, c] = joints else {
                return Err(format!(
                    "a tip trajectory needs a planar front of three actuated joints; the model has {}",
                    joints.len()
                ));
            };
            let mut d = Data::new(model).map_err(|e| e.to_string())?;
            d.kinematics().map_err(|e| e.to_string())?;
            let mut xz = [[0.0; 2]; 4];
            let sites = [
                format!("{}_pivot", a.name),
                format!("{}_pivot", b.name),
                format!("{}_pivot", c.name),
                "bucket_tip".to_string(),
            ];
            for (p, s) in xz.iter_mut().zip(&sites) {
                let id = model
                    .id(ObjKind::Site, s)
                    .map_err(|e| format!("tip trajectory: {e}"))?;
                let w = d.site_xpos()[id];
                *p = [w[0], w[2]];
            }
            Reference::tip(waypoints, [a, b, c], xz).map_err(|e| format!("trajectory: {e}"))
        }
    }
}

/// Every reference angle over the run must lie inside its cylinder's stroke.
fn check_reference(r: &Reference, joints: &[ActuatedJoint], duration: f64) -> Result<(), String> {
    let n = (duration * REFERENCE_CHECK_HZ).ceil() as usize;
    let mut q = vec![JointState::default(); joints.len()];
    let margin = STROKE_MARGIN_DEG.to_radians();
    for k in 0..=n {
        let t = (k as f64 / REFERENCE_CHECK_HZ).min(duration);
        r.sample_into(t, &mut q)?;
        for (joint, s) in joints.iter().zip(&q) {
            let [lo, hi] = joint.map.q_stroke;
            if s.q < lo + margin || s.q > hi - margin {
                return Err(format!(
                    "trajectory at t = {t:.2} s needs {} at {:.2} deg; its cylinder's stroke allows {:.2} .. {:.2} deg \
                     (keep {STROKE_MARGIN_DEG} deg off the end stops)",
                    joint.name,
                    s.q.to_degrees(),
                    lo.to_degrees(),
                    hi.to_degrees()
                ));
            }
        }
    }
    Ok(())
}

// The scenario's per-joint tables, by joint name (the only place that knows
// their layout; see the scenario issue for the maps keyed by name).

/// The scenario's cylinder and valves of joint `name`.
fn actuator_config(scenario: &Scenario, name: &str) -> Result<ActuatorConfig, String> {
    scenario.machine.actuator(name).map_err(|e| e.to_string())
}

fn joint_names(joints: &[ActuatedJoint]) -> String {
    joints
        .iter()
        .map(|j| format!("{}_deg", j.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Waypoint `i` names exactly the model's actuated joints.
fn check_waypoint_names(
    i: usize,
    w: &JointWaypoint,
    joints: &[ActuatedJoint],
) -> Result<(), String> {
    for name in w.deg.keys() {
        if !joints.iter().any(|j| &j.name == name) {
            return Err(format!(
                "trajectory.waypoints[{i}].{name}_deg: the model has no actuated joint '{name}' (allowed: {})",
                joint_names(joints)
            ));
        }
    }
    Ok(())
}

/// Waypoint `i`'s angle of joint `name` [deg].
fn waypoint_deg(i: usize, w: &JointWaypoint, name: &str) -> Result<f64, String> {
    w.deg.get(name).copied().ok_or_else(|| {
        format!("trajectory.waypoints[{i}]: missing {name}_deg (every waypoint gives every actuated joint)")
    })
}

/// The scenario's initial pose [rad], in the joints' order, if it gives one.
fn initial_pose_rad(
    scenario: &Scenario,
    joints: &[ActuatedJoint],
) -> Result<Option<Vec<f64>>, String> {
    let Some(p) = &scenario.initial.pose_deg else {
        return Ok(None);
    };
    if p.len() != joints.len() {
        return Err(format!(
            "initial.pose_deg has {} values: allowed exactly {}, one per actuated joint in the model's order ({})",
            p.len(),
            joints.len(),
            joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
        ));
    }
    Ok(Some(p.iter().map(|d| d.to_radians()).collect()))
}
