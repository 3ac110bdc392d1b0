//! The twin: MuJoCo, the hydraulic circuit, the sensors and one controller
//! per actuated joint, advanced one physics step at a time. Built by
//! `builder.rs`; one step reads top to bottom in [`Twin::step`] and leaves
//! one [`Sample`] (the state at the step's start) for metrics and logs.

use super::accumulator::MetricsAccumulator;
use super::bounds;
use super::disturbance::{payload_inertia, payload_mass};
use super::friction::FrictionLinearisation;
use super::kinematics::{CylinderMap, JointIds};
use super::ledger::MechLedger;
use super::limits;
use super::machine::{passive_hinges, ActuatedJoint};
use super::metrics::*;
use super::reference::Reference;
use super::sample::{
    return_pressure, BodyPose, CylinderDims, EnergySample, Sample, SceneSetup, SupplySample,
    REFERENCE_PATH_HZ,
};
use super::soil::SoilLink;
use crate::control::{
    self, Command, JointController, JointSensors, JointState, Reference as PistonRef, Telemetry,
    TrueSignals,
};
use crate::description::MachineInfo;
use crate::error::{Error, Result};
use crate::hydraulics::Circuit;
use crate::mujoco::Data;
use crate::scenario::Scenario;

/// Payload box of soil [m] (the heaped load of a 0.25 m^3 bucket) for its
/// moments of inertia.
pub(super) const PAYLOAD_BOX_M: [f64; 3] = [0.5, 0.6, 0.4];

pub struct Twin {
    pub(super) data: Data<'static>,
    pub(super) joints: Vec<ActuatedJoint>,
    pub(super) info: MachineInfo,
    /// The machine as built (`[machine] build`), for the metrics.
    pub(super) build: crate::scenario::MachineDraw,
    pub(super) reference: Reference,
    pub(super) circuit: Circuit,
    pub(super) controllers: Vec<Box<dyn JointController>>,
    pub(super) sensors: Vec<JointSensors>,
    pub(super) scenario: Scenario,
    pub(super) controller_name: String,
    pub(super) dt: f64,
    pub(super) control_every: u64,
    /// The hydraulic ledger goes into the sample every this many steps.
    pub(super) energy_every: u64,
    pub(super) step_index: u64,
    pub(super) tip_site: usize,
    pub(super) payload_body: usize,
    pub(super) payload_site: usize,
    pub(super) payload_now_kg: f64,
    pub(super) gravity: f64,
    // Per step, one entry per joint (allocated once).
    pub(super) ref_now: Vec<JointState>,
    /// The tip path's last sampled state and its IK (`Reference::sample_into_memo`).
    pub(super) ref_memo: Option<(crate::control::trajectory::TipState, [JointState; 3])>,
    /// Piston positions and speeds at MuJoCo's present kinematics (t) [m, m/s].
    pub(super) x_p: Vec<f64>,
    pub(super) v_p: Vec<f64>,
    /// Piston positions a step before (the staggered coupling's interval start) [m].
    pub(super) x_p_prev: Vec<f64>,
    /// Piston speeds of the step before [m/s] (the coupling's predictor).
    pub(super) v_p_prev: Vec<f64>,
    /// Piston speeds the chambers are displaced with this step [m/s].
    pub(super) v_disp: Vec<f64>,
    /// dL/dq of each cylinder through its chain at the sample's angle
    /// [m/rad] (the sample's joint torque and the step's friction use it).
    pub(super) moment: Vec<f64>,
    /// Pin force of each cylinder from the last hydraulic advance [N].
    pub(super) force: Vec<f64>,
    pub(super) qvel_prev: Vec<f64>,
    pub(super) friction: FrictionLinearisation,
    pub(super) ledger: MechLedger,
    pub(super) acc: MetricsAccumulator,
    pub(super) sample: Sample,
    /// python: a step begun by `begin_tick` waits for `apply_commands`.
    pub(super) pending_tick: bool,
    /// The soil the bucket digs (`[soil] enabled`): its force and payload.
    pub(super) soil: Option<SoilLink>,
}

impl Twin {
    /// Simulated time [s] (the end of the last step): steps taken times the
    /// step, not MuJoCo's accumulated `time` (which drifts by an ulp a
    /// step: 11.999999999998789 after 12 s at 1 ms).
    pub fn time(&self) -> f64 {
        self.step_index as f64 * self.dt
    }
    pub fn data(&self) -> &Data<'static> {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut Data<'static> {
        &mut self.data
    }
    /// The scenario the twin runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn circuit(&self) -> &Circuit {
        &self.circuit
    }
    /// The state at the start of the last step (time `sample().t_s`).
    pub fn sample(&self) -> &Sample {
        &self.sample
    }
    /// Names, bodies and static frames of the machine, for the logs.
    pub fn machine_info(&self) -> &MachineInfo {
        &self.info
    }
    /// The actuated joints, in model order.
    pub fn joints(&self) -> &[ActuatedJoint] {
        &self.joints
    }
    pub fn joint_ids(&self, j: usize) -> &JointIds {
        &self.joints[j].ids
    }
    pub fn cylinder_map(&self, j: usize) -> &CylinderMap {
        &self.joints[j].map
    }
    pub fn physics_dt(&self) -> f64 {
        self.dt
    }
    /// Payload in the bucket now [kg].
    pub fn payload_kg(&self) -> f64 {
        self.payload_now_kg
    }
    /// The soil the bucket digs, if the scenario has one.
    pub fn soil(&self) -> Option<&crate::terrain::Soil> {
        self.soil.as_ref().map(|l| &l.soil)
    }
    /// The time and bucket pose of the last step's soil update (a bench
    /// replays them through a copy of the soil).
    pub fn soil_pose(&self) -> Option<(f64, crate::terrain::BucketPose)> {
        self.soil.as_ref().and_then(|l| l.last_pose)
    }

    /// Advance one physics step from t to t + dt.
    pub fn step(&mut self) -> Result<()> {
        if self.pending_tick {
            return Err(Error::Usage(
                "step: a step begun by begin_tick waits for apply_commands".into(),
            ));
        }
        let t = self.time();

        // 1. The reference at t. MuJoCo's kinematics (mj_step1) and the
        //    hydraulics are at t already: the last step (or the builder)
        //    left them there.
        self.begin_step(t)?;

        // 2. Controllers at their period, on sampled sensors; valve
        //    commands are held until the next tick.
        let tick = self.step_index.is_multiple_of(self.control_every);
        if tick {
            self.sense(t);
            for j in 0..self.joints.len() {
                let held = &self.sample.joints[j];
                let cmd = self.controllers[j].update(&held.measurement, &held.controller_reference);
                let telemetry = self.controllers[j].telemetry();
                self.actuate(j, cmd, telemetry);
            }
        }

        // 3.-9. The sample at t, MuJoCo and the hydraulics to t + dt.
        self.finish_step(t, tick)
    }

    // python: the step split for an outside agent (`imstwin.Sim`): the
    // same phases as `step`, stopped between the sensors and the commands.
    /// Physics steps taken so far.
    pub fn step_index(&self) -> u64 {
        self.step_index
    }

    /// True if the next step starts with a control tick.
    pub fn tick_next(&self) -> bool {
        self.step_index.is_multiple_of(self.control_every)
    }

    /// Begin the next step and stop after its sensors are sampled (phases
    /// 1-2 of [`Twin::step`] up to the controllers): the measurements and
    /// piston references are in `sample().joints[j].measurement` and
    /// `.controller_reference`, and the rest of `sample()` is the true
    /// state at this instant. Finish it with [`Twin::apply_commands`].
    pub fn begin_tick(&mut self) -> Result<()> {
        if self.pending_tick {
            return Err(Error::Usage(
                "begin_tick: the step begun at this tick waits for apply_commands".into(),
            ));
        }
        let t = self.time();
        self.begin_step(t)?;
        self.sense(t);
        let energy = self.step_index.is_multiple_of(self.energy_every);
        self.fill_sample(t, true, energy);
        self.pending_tick = true;
        Ok(())
    }

    /// Finish the step [`Twin::begin_tick`] began with one command (and
    /// the telemetry for the logs) per joint, as a controller's update
    /// would have returned them (sanitised the same way).
    pub fn apply_commands(&mut self, commands: &[Command], telemetry: &[Telemetry]) -> Result<()> {
        let n = self.joints.len();
        if !self.pending_tick || !self.tick_next() || commands.len() != n || telemetry.len() != n {
            return Err(Error::Usage(format!(
                "apply_commands: needs a begun control tick and {n} commands; tick begun {}, {} commands",
                self.pending_tick,
                commands.len()
            )));
        }
        self.pending_tick = false;
        for j in 0..n {
            self.actuate(j, commands[j], telemetry[j]);
        }
        let t = self.time();
        self.finish_step(t, true)
    }

    /// Phase 1 of a step at t: the reference.
    fn begin_step(&mut self, t: f64) -> Result<()> {
        self.reference
            .sample_into_memo(t, &mut self.ref_now, &mut self.ref_memo)
            .map_err(|e| self.numerical(format!("reference: {e}")))
    }

    /// Phases 3-9 of a step at t.
    fn finish_step(&mut self, t: f64, tick: bool) -> Result<()> {
        let dt = self.dt;
        let coupling = self.scenario.sim.coupling;

        // 3. The sample at t, before anything moves on.
        let energy = self.step_index.is_multiple_of(self.energy_every);
        self.fill_sample(t, tick, energy);
        // What the sample reports (flows, forces, energies) is finite and
        // physically bounded, or the run stops here.
        limits::check_sample(&self.sample, |j| self.joints[j].cylinder_name())
            .map_err(|m| self.numerical(m))?;
        self.acc.add(&self.sample, dt, tick);

        // 4. A coupling that runs ahead of MuJoCo (`predicted`, `held`):
        //    the hydraulics over [t, t + dt] now, the chambers displaced at
        //    the speed it predicts, the seals at v_n (config.rs, `Coupling`).
        if !coupling.trails() {
            self.predict_displacement();
            self.circuit
                .advance_with(dt, &self.x_p, &self.v_p, &self.v_disp, &mut self.force);
            self.check_hydraulics()?;
        }

        // 5. Forces into MuJoCo: each cylinder's pin force (staggered: the
        //    pressures at t) on its tendon with its friction linearised
        //    (friction.rs), the soil on the bucket tip.
        for j in 0..self.joints.len() {
            let ids = &self.joints[j].ids;
            let (dof, actuator) = (ids.dof, ids.actuator);
            // four-bar: dL/dq through the chain (the bucket tendon spans the
            // side link only, not the bucket hinge), at the angle of t, as
            // the sample of phase 3 computed it.
            let moment = self.moment[j];
            let ctrl = self.friction.apply(
                &mut self.data,
                j,
                &self.circuit.actuator_state(j),
                self.force[j],
                self.v_p[j],
                dof,
                moment,
            )?;
            self.data.ctrl_mut()[actuator] = ctrl;
        }
        self.data.qfrc_applied_mut().fill(0.0);
        if let Some(link) = self.soil.as_mut() {
            // The soil: the resistance on the cutting edge from the terrain
            // as it is, then the cut, the fill, the pour (terrain/mod.rs).
            let pose = link.pose(&self.data, self.tip_site)?; // wrap: checked id
            let f = link.soil.step(t, dt, &pose);
            link.last_pose = Some((t, pose));
            let tip = self.data.site_xpos()[self.tip_site];
            let bucket = link.bucket_body;
            self.data.apply_force(f, tip, bucket)?; // wrap: checked id
            if link.soil.cycles().len() > link.n_cycle_pump {
                link.cycle_pump_j[link.n_cycle_pump] = self.circuit.energy_ledger().pump_j;
                link.n_cycle_pump += 1;
            }
        }
        self.qvel_prev.copy_from_slice(self.data.qvel());

        // 6. mj_step2: accelerations and integration to t + dt.
        self.data
            .step2()
            .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;

        // 7. The mechanical ledger over the step.
        let joints = &self.joints;
        let data = &self.data;
        self.ledger
            .add_step(
                dt,
                &self.qvel_prev,
                data.qvel(),
                &self.friction,
                data.qfrc_constraint(),
                data.qfrc_applied(),
                &self.friction.joints,
                // The tendon Jacobian is still t's (mj_step1 recomputes it).
                |j| data.ten_moment_dot(joints[j].ids.tendon, data.qvel()),
            )
            .map_err(|k| Error::Numerical {
                time: self.time(),
                message: format!("joint velocity of dof {k} is not finite"),
            })?;
        self.step_index += 1;

        // 8. The payload for t + dt (it changes the mass matrix), then
        //    mj_step1: kinematics, tendon lengths and velocities at t + dt.
        self.x_p_prev.copy_from_slice(&self.x_p);
        self.update_payload(self.time())?;
        self.data
            .step1()
            .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;
        self.read_pistons();

        // 9. The staggered coupling: the hydraulics over [t, t + dt] with
        //    the displacement MuJoCo has just integrated, so the chambers
        //    end where the pistons are; the seals see the same speed.
        if coupling.trails() {
            for j in 0..self.x_p.len() {
                self.v_disp[j] = (self.x_p[j] - self.x_p_prev[j]) / dt;
            }
            self.circuit.advance_with(
                dt,
                &self.x_p_prev,
                &self.v_disp,
                &self.v_disp,
                &mut self.force,
            );
            self.check_hydraulics()?;
        }
        Ok(())
    }

    /// The hydraulic state's physical bounds after an advance.
    fn check_hydraulics(&self) -> Result<()> {
        for (j, joint) in self.joints.iter().enumerate() {
            let st = self.circuit.actuator_state(j);
            bounds::check_actuator(|| joint.cylinder_name(), &st).map_err(|m| self.numerical(m))?;
            bounds::check_piston(
                || joint.cylinder_name(),
                st.position_m,
                self.circuit.cylinder(j),
            )
            .map_err(|m| self.numerical(m))?;
        }
        bounds::check_supply(&self.circuit.supply_state()).map_err(|m| self.numerical(m))
    }

    /// The state at the end of the run (time `time()`) as a sample: the
    /// kinematics are recomputed at t (`mj_forward`), the controllers' held
    /// values stay. For the logs' last record; the metrics have counted
    /// every step already.
    pub fn final_sample(&mut self) -> Result<&Sample> {
        let t = self.time();
        self.data
            .forward()
            .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;
        self.read_pistons();
        self.reference
            .sample_into(t, &mut self.ref_now)
            .map_err(|e| self.numerical(format!("reference: {e}")))?;
        self.fill_sample(t, false, true);
        Ok(&self.sample)
    }

    /// Piston positions [m] at MuJoCo's present kinematics (`time()`).
    pub fn piston_positions(&self) -> &[f64] {
        &self.x_p
    }

    /// Piston positions and speeds from MuJoCo's tendons (after step1).
    pub(super) fn read_pistons(&mut self) {
        for (j, joint) in self.joints.iter().enumerate() {
            let tendon = joint.ids.tendon;
            self.x_p[j] = self.data.ten_length()[tendon] - joint.map.retracted_m;
            self.v_p[j] = self.data.ten_velocity()[tendon];
        }
    }

    /// The chambers' displacement speed over this step: `2 v_n - v_n-1`
    /// (`Predicted`, the interval velocities extrapolated to the step's
    /// middle) or `v_n` (`Held`); then `v_n` becomes the previous speed.
    fn predict_displacement(&mut self) {
        let first = self.step_index == 0;
        let coupling = self.scenario.sim.coupling;
        for j in 0..self.v_p.len() {
            let (v, prev) = (self.v_p[j], self.v_p_prev[j]);
            self.v_disp[j] = coupling.displacement_m_s(v, (!first).then_some(prev));
            self.v_p_prev[j] = v;
        }
    }

    fn numerical(&self, message: String) -> Error {
        Error::Numerical {
            time: self.time(),
            message,
        }
    }

    /// Put the payload mass for time `t` into the bucket; its energy at the
    /// payload's place and speed goes into the mechanical ledger (a mass
    /// present at t = 0 is in the initial state instead, see the builder).
    pub(super) fn update_payload(&mut self, t: f64) -> Result<()> {
        if let Some(link) = self.soil.as_mut() {
            // The fill from the dig (its energy booked at the bucket's
            // motion now; at t = 0 the bucket is empty).
            link.update_payload(
                &mut self.data,
                self.payload_body,
                self.payload_site,
                &mut self.ledger,
                self.gravity,
                self.step_index > 0,
            )?;
            self.payload_now_kg = link.set.mass_kg;
            return Ok(());
        }
        let m = payload_mass(&self.scenario.payload, t);
        if (m - self.payload_now_kg).abs() < 1e-9 {
            return Ok(());
        }
        let dm = m - self.payload_now_kg;
        if self.step_index > 0 {
            let z = self.data.site_xpos()[self.payload_site][2];
            let v = self.data.site_velocity(self.payload_site)?; // wrap: checked id
            let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            self.ledger.payload_energy += dm * (self.gravity * z + 0.5 * v2);
        }
        set_payload(&mut self.data, self.payload_body, m)?;
        self.payload_now_kg = m;
        Ok(())
    }

    /// The sensors of every joint at t and the piston references, into
    /// the sample's held values (the controllers' inputs).
    fn sense(&mut self, t: f64) {
        let p_s = self.circuit.supply_state().pressure_pa;
        for (j, joint) in self.joints.iter().enumerate() {
            let st = self.circuit.actuator_state(j);
            let truth = TrueSignals {
                position_m: self.x_p[j],
                p_a_pa: st.p_a_pa,
                p_b_pa: st.p_b_pa,
                p_s_pa: p_s,
            };
            let meas = self.sensors[j].sample(t, &truth);
            let held = &mut self.sample.joints[j];
            held.measurement = meas;
            held.q_measured_rad = joint
                .map
                .joint_angle(meas.position_m + joint.map.retracted_m);
            held.controller_reference = piston_reference(&joint.map, &self.ref_now[j]);
        }
    }

    /// Joint `j`'s command (held until the next tick) and telemetry.
    fn actuate(&mut self, j: usize, cmd: Command, telemetry: Telemetry) {
        let cmd = control::sanitize_command(cmd);
        self.circuit.set_command(j, cmd.u_a, cmd.u_b);
        let held = &mut self.sample.joints[j];
        held.command = cmd;
        held.telemetry = telemetry;
    }

    /// The sample at t: MuJoCo's state after `mj_step1`, the reference at
    /// t, the hydraulic state at t (`predicted`, `held`: as the last
    /// advance left it, the pressures of t with the chambers displaced by
    /// the predicted speed), the controller's held values.
    fn fill_sample(&mut self, t: f64, tick: bool, energy: bool) {
        let s = &mut self.sample;
        s.t_s = t;
        s.control_tick = tick;
        let (qpos, qvel) = (self.data.qpos(), self.data.qvel());
        let site_xpos = self.data.site_xpos();
        for (j, joint) in self.joints.iter().enumerate() {
            let st = self.circuit.actuator_state(j);
            let (area_a, area_b) = self.circuit.areas_m2(j);
            let v = self.v_p[j];
            let r = &self.ref_now[j];
            let js = &mut s.joints[j];
            js.q_rad = qpos[joint.ids.qpos];
            js.qd_rad_s = qvel[joint.ids.dof];
            js.q_ref_rad = r.q;
            js.qd_ref_rad_s = r.qd;
            js.x_m = self.x_p[j];
            js.v_m_s = v;
            js.x_ref = piston_reference(&joint.map, r);
            js.p_a_pa = st.p_a_pa;
            js.p_b_pa = st.p_b_pa;
            js.flow_a_m3_s = st.flow_a_m3_s;
            js.flow_b_m3_s = st.flow_b_m3_s;
            js.spool_a = st.spool_a;
            js.spool_b = st.spool_b;
            js.pressure_force_n = area_a * st.p_a_pa - area_b * st.p_b_pa;
            // friction: the LuGre seal's force as the circuit computed it.
            js.friction_n = st.friction_n;
            js.force_n = js.pressure_force_n - js.friction_n;
            // four-bar: the joint torque through the chain, F dL/dq.
            let moment = joint.map.piston(js.q_rad).1;
            self.moment[j] = moment;
            js.effort_n_m = js.force_n * moment;
            js.barrel_pin_m = site_xpos[joint.ids.barrel_site];
            js.rod_pin_m = site_xpos[joint.ids.rod_site];
            (js.return_pressure_pa, js.outlet_pressure_pa) =
                return_pressure(v, st.p_a_pa, st.p_b_pa, area_a, area_b);
        }
        for (k, h) in passive_hinges(&self.joints).enumerate() {
            s.passive_q_rad[k] = qpos[h.qpos];
            s.passive_qd_rad_s[k] = qvel[h.dof];
        }
        let sup = self.circuit.supply_state();
        s.supply = SupplySample {
            pressure_pa: sup.pressure_pa,
            pump_flow_m3_s: sup.pump_flow_m3_s,
            relief_flow_m3_s: sup.relief_flow_m3_s,
            target_pa: sup.target_pa,
        };
        s.payload_kg = self.payload_now_kg;
        s.tip_m = site_xpos[self.tip_site];
        if let Some(link) = self.soil.as_mut() {
            s.soil = Some(link.sample());
            // The pictures' slice of the terrain (cloned only when it changed).
            if s.soil_cut.as_ref() != Some(&link.cut) {
                match &mut s.soil_cut {
                    Some(c) => c.clone_from(&link.cut),
                    None => s.soil_cut = Some(link.cut.clone()),
                }
            }
        }
        for (b, (p, q)) in s
            .bodies
            .iter_mut()
            .zip(self.data.xpos().iter().zip(self.data.xquat()))
        {
            *b = BodyPose {
                pos_m: *p,
                quat_wxyz: *q,
            };
        }
        s.energy = energy.then(|| {
            let e = self.circuit.energy_ledger();
            EnergySample {
                pump_j: e.pump_j,
                useful_work_j: e.useful_work_j,
                throttle_loss_j: e.throttle_j,
                relief_loss_j: e.relief_j,
                leakage_loss_j: e.leakage_j,
                stored_change_j: e.stored_change_j,
                balance_error: e.balance_error,
            }
        });
    }

    /// What the pictures draw that is fixed over the run: cylinder sizes,
    /// the reference tip path (the reference joint angles through MuJoCo's
    /// forward kinematics on a scratch copy, at [`REFERENCE_PATH_HZ`]), the
    /// soil and payload sizing. Reads nothing the run changes.
    pub fn scene_setup(&self) -> Result<SceneSetup> {
        let mut cylinders = Vec::new();
        let mut p_max_pa: f64 = 0.0;
        for joint in &self.joints {
            let c = self
                .scenario
                .machine
                .actuator(&joint.name)
                .map_err(|e| self.numerical(e.to_string()))?
                .cylinder;
            p_max_pa = p_max_pa.max(c.port_valves.relief_cracking_pa);
            cylinders.push(CylinderDims {
                name: joint.cylinder_name(),
                retracted_m: joint.map.retracted_m,
                stroke_m: joint.map.stroke_m,
                bore_m: c.bore_m,
                rod_m: c.rod_m,
            });
        }
        let mut scratch = Data::with_private_model(self.data.model())
            .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;
        let n = (self.scenario.duration * REFERENCE_PATH_HZ).ceil() as usize;
        let mut r = vec![control::JointState::default(); self.joints.len()];
        let mut path = Vec::with_capacity(n + 1);
        for k in 0..=n {
            let t = (k as f64 / REFERENCE_PATH_HZ).min(self.scenario.duration);
            if self.reference.sample_into(t, &mut r).is_err() {
                continue;
            }
            for (joint, rj) in self.joints.iter().zip(&r) {
                scratch.qpos_mut()[joint.ids.qpos] = rj.q;
            }
            scratch
                .kinematics()
                .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;
            path.push(scratch.site_xpos()[self.tip_site]);
        }
        Ok(SceneSetup {
            cylinders,
            p_max_pa,
            reference_tip_path_m: path,
            // The payload box holds the fill's loose volume.
            soil_density_kg_m3: self
                .soil
                .as_ref()
                .map_or(self.scenario.soil.density_kg_m3(), |l| {
                    l.soil.params.loose_density_kg_m3()
                }),
            payload_box_m: PAYLOAD_BOX_M,
            soil_uncut: self.soil.as_ref().map(|l| {
                super::disturbance::SoilCut::from_grid(
                    l.soil.grid(),
                    l.soil.bucket.cut_width_m,
                    0.0,
                )
            }),
        })
    }

    /// The metrics of the run so far.
    pub fn metrics(&self, scenario_name: &str, wall_s: f64) -> Metrics {
        let ledger = self.circuit.energy_ledger();
        let mut joints = Named::new();
        let mut actuators = Named::new();
        for (j, joint) in self.joints.iter().enumerate() {
            joints.insert(
                joint.name.clone(),
                self.acc.joint(
                    j,
                    self.controllers[j].funnel_violations(),
                    &self.controllers[j].telemetry(),
                ),
            );
            actuators.insert(
                joint.cylinder_name(),
                self.acc.actuator(j, &ledger.actuators[j]),
            );
        }
        let mechanical = self
            .ledger
            .metrics(energy_of(&self.data), ledger.useful_work_j);
        let duration = self.time();
        Metrics {
            scenario: scenario_name.to_string(),
            controller: self.controller_name.clone(),
            seed: self.scenario.seed,
            duration_s: duration,
            sim: SimMetrics {
                physics_dt: self.dt,
                control_dt: self.scenario.sim.control_dt,
                hydraulic_substep: self.scenario.sim.hydraulic_substep,
            },
            joints,
            actuators,
            energy: EnergyMetrics {
                pump_j: ledger.pump_j,
                useful_work_j: ledger.useful_work_j,
                throttle_loss_j: ledger.throttle_j,
                relief_loss_j: ledger.relief_j,
                leakage_loss_j: ledger.leakage_j,
                stored_change_j: ledger.stored_change_j,
                makeup_loss_j: ledger.makeup_j,
                transport_j: ledger.transport_j,
                cavitation_j: ledger.cavitation_j,
                return_line_loss_j: ledger.return_line_j,
                supply_relief_loss_j: ledger.supply_relief_j,
                port_relief_loss_j: ledger.port_relief_j,
                pump_leakage_loss_j: ledger.pump_leakage_j,
                friction_loss_j: ledger.friction_j,
                balance_error: ledger.balance_error,
                supply_mean_pressure_mpa: ledger.mean_supply_pressure_pa / 1e6,
                supply_saturated_s: ledger.saturated_s,
                efficiency: ledger.efficiency(),
            },
            mechanical,
            wall_s,
            realtime_factor: if wall_s > 0.0 { duration / wall_s } else { 0.0 },
            interrupted: false,
            failure: None,
            imstwin_version: env!("CARGO_PKG_VERSION").to_string(),
            machine: self.build.clone(),
            identity: None,
            work: self
                .soil
                .as_ref()
                .map(|l| l.metrics(ledger.pump_j, duration, &self.scenario.soil)),
        }
    }
}

/// Set the payload body's mass [kg] and its inertia as a box of soil.
pub(super) fn set_payload(data: &mut Data<'static>, body: usize, mass_kg: f64) -> Result<()> {
    let inertia = payload_inertia(mass_kg, PAYLOAD_BOX_M);
    data.set_body_inertial(body, mass_kg.max(1e-6), inertia.map(|i| i.max(1e-9)))?;
    Ok(())
}

/// Potential and kinetic energy [J] of the state in `data` (positions and
/// velocities), evaluated on a scratch copy so the run's data is untouched.
pub(super) fn energy_of(data: &Data<'_>) -> [f64; 2] {
    let Ok(mut scratch) = Data::with_private_model(data.model()) else {
        return [f64::NAN; 2];
    };
    if let Ok(m) = scratch.private_model_mut() {
        m.set_energy_enabled(true);
    }
    scratch.qpos_mut().copy_from_slice(data.qpos());
    scratch.qvel_mut().copy_from_slice(data.qvel());
    if scratch.forward().is_err() || scratch.compute_energy().is_err() {
        return [f64::NAN; 2];
    }
    scratch.energy()
}

/// Joint reference -> piston reference by the chain rule through the
/// cylinder's length map: x = L(q) - L0, x' = L' q', x'' = L'' q'^2 + L' q''.
pub(super) fn piston_reference(map: &CylinderMap, r: &JointState) -> PistonRef {
    control::trajectory::piston_reference(r, map.piston(r.q))
}
