//! The twin: MuJoCo, the hydraulic circuit, the sensors and one controller
//! per joint, advanced one physics step at a time.
//!
//! One step, top to bottom (`Twin::step`):
//! 1. the payload's mass for this instant goes into the bucket;
//! 2. `mj_step1`: positions, velocities, tendon lengths and velocities at t;
//! 3. at the control period, each joint's sensors are sampled and its
//!    controller computes new valve commands (zero-order hold between);
//! 4. the hydraulics advance over [t, t + dt] with the pistons moving at the
//!    tendon velocities, giving the mean pin force of each cylinder;
//! 5. those forces go onto the tendon actuators, the soil force onto the
//!    bucket tip;
//! 6. `mj_step2`: accelerations and integration to t + dt;
//! 7. bookkeeping: energy ledgers, tracking statistics, physical checks.

use super::disturbance::{payload_inertia, payload_mass, soil_force};
use super::kinematics::{site_xz_at_home, CylinderMap, JointIds};
use super::metrics::*;
use super::reference::{JointSample, PlanarArm, Reference};
use crate::control::{
    self, Command, JointController, JointSensors, Measurement, PlantNominal,
    Reference as PistonRef, Telemetry, TrueSignals,
};
use crate::error::{Error, Result};
use crate::hydraulics::{
    ActuatorParams, ActuatorState, Circuit, CircuitParams, SupplyParams, SupplyState, P_ATM,
};
use crate::mujoco::{Data, Model, ObjKind};
use crate::scenario::{Scenario, JOINTS};
use std::collections::BTreeMap;

/// Highest gauge pressure the twin accepts as physical [Pa]: far above any
/// relief setting; beyond it the run stops as numerically failed.
const PRESSURE_LIMIT_PA: f64 = 100.0e6;
/// Piston speed above which a chamber counts as returning [m/s].
const MOVING_M_S: f64 = 2.0e-3;

/// What one joint did at the last control tick (for logs).
#[derive(Debug, Clone, Copy, Default)]
pub struct JointSnapshot {
    pub measurement: Measurement,
    pub reference: PistonRef,
    pub command: Command,
    pub telemetry: Telemetry,
    /// Reference joint angle [rad] at the current time.
    pub q_ref: f64,
}

/// Running energy bookkeeping on the MuJoCo side [J].
#[derive(Debug, Clone, Default)]
struct MechLedger {
    /// Pressure-force work on the pins, with MuJoCo's pin velocities.
    pressure_work: f64,
    /// Cylinder friction work as MuJoCo applied it (implicit slope).
    friction_loss: f64,
    damping_loss: f64,
    end_stop_work: f64,
    external_work: f64,
    payload_energy: f64,
    /// Potential and kinetic energy at the start [J].
    e_start: [f64; 2],
}

pub struct Twin {
    data: Data<'static>,
    ids: [JointIds; 3],
    maps: [CylinderMap; 3],
    reference: Reference,
    circuit: Circuit,
    controllers: Vec<Box<dyn JointController>>,
    sensors: Vec<JointSensors>,
    commands: [Command; 3],
    snapshots: [JointSnapshot; 3],
    scenario: Scenario,
    controller_name: String,
    dt: f64,
    control_every: u64,
    step_index: u64,
    tip_site: usize,
    payload_body: usize,
    payload_site: usize,
    payload_now_kg: f64,
    gravity: f64,
    // Scratch, per step.
    x_p: [f64; 3],
    v_p: [f64; 3],
    force: [f64; 3],
    /// Pressure force, friction force at v_n, friction slope dF/dv >= 0,
    /// moment arm dL/dq, per cylinder, this step.
    press_force: [f64; 3],
    fric_force: [f64; 3],
    fric_slope: [f64; 3],
    moment: [f64; 3],
    /// The MJCF's own joint damping (pin friction) per dof.
    base_damping: Vec<f64>,
    qvel_prev: Vec<f64>,
    // Accounting.
    mech: MechLedger,
    err_true: [ErrorStats; 3],
    err_meas: [ErrorStats; 3],
    err_mm: [ErrorStats; 3],
    ret_pressure: [Mean; 3],
    outlet_pressure: [Mean; 3],
    peak_pa: [f64; 3],
    min_abs_pa: [f64; 3],
}

impl Twin {
    /// Build the twin for `scenario` on `model` with controller `kind`.
    /// `file` names the scenario in error messages.
    pub fn new(model: &Model, scenario: &Scenario, kind: &str, file: &str) -> Result<Twin> {
        let inconsistent = |message: String| Error::Inconsistent {
            file: file.to_string(),
            message,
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
        let control_every = ratio.round() as u64;
        let m = model;
        let ids = [
            JointIds::find(m, JOINTS[0])?,
            JointIds::find(m, JOINTS[1])?,
            JointIds::find(m, JOINTS[2])?,
        ];
        let maps = [
            CylinderMap::build(m, &ids[0], 721)?,
            CylinderMap::build(m, &ids[1], 721)?,
            CylinderMap::build(m, &ids[2], 721)?,
        ];
        let tip_site = m.id(ObjKind::Site, "bucket_tip")?;
        let payload_body = m.id(ObjKind::Body, "payload")?;
        let payload_site = m.id(ObjKind::Site, "payload")?;
        let home = site_xz_at_home(
            m,
            &["boom_pivot", "arm_pivot", "bucket_pivot", "bucket_tip"],
        )?;
        let arm = PlanarArm::from_home_points(&[home[0], home[1], home[2], home[3]]);
        let reference = Reference::new(&scenario.trajectory, &arm);
        check_reference(&reference, &maps, scenario.duration).map_err(inconsistent)?;
        let gravity = -m.gravity()[2];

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

        // Start at rest, on the reference unless the scenario says otherwise.
        let q0 = reference.sample(0.0).map_err(inconsistent)?;
        let start: [f64; 3] = match scenario.initial.pose_deg {
            Some(p) => p.map(f64::to_radians),
            None => [q0[0].0, q0[1].0, q0[2].0],
        };
        for j in 0..3 {
            let [lo, hi] = maps[j].q_stroke;
            if start[j] < lo || start[j] > hi {
                return Err(inconsistent(format!(
                    "initial.pose_deg[{j}] = {:.2}: the {} cylinder's stroke allows {:.2} .. {:.2} deg",
                    start[j].to_degrees(),
                    JOINTS[j],
                    lo.to_degrees(),
                    hi.to_degrees()
                )));
            }
            data.qpos_mut()[ids[j].qpos] = start[j];
        }
        data.forward()?;

        // The circuit, with each stroke from the MJCF tendon range.
        let mut params = CircuitParams {
            tank_pressure_pa: scenario.machine.tank_pressure_pa,
            max_substep_s: scenario.sim.hydraulic_substep,
            edge_linearisation: scenario.machine.edge_linearisation,
            force_output: scenario.machine.force_output,
            fluid: scenario.machine.fluid.clone(),
            supply: scenario.supply.clone(),
            actuators: Vec::new(),
        };
        for j in 0..3 {
            let a = scenario.machine.actuator(j);
            let mut cylinder = a.cylinder.clone();
            cylinder.stroke_m = maps[j].stroke_m;
            params.actuators.push(ActuatorParams {
                name: format!("{}_cyl", JOINTS[j]),
                cylinder,
                valve: a.valve.clone(),
            });
        }
        params
            .validate()
            .map_err(|e| inconsistent(format!("hydraulics: {e}")))?;
        let mut circuit =
            Circuit::new(&params).map_err(|e| inconsistent(format!("hydraulics: {e}")))?;
        // Chamber pressures that hold the arm still against gravity.
        let bias = data.qfrc_bias().to_vec();
        let mut holding = [0.0; 3];
        for j in 0..3 {
            let moment = data.ten_moment(ids[j].tendon)[ids[j].dof];
            holding[j] = bias[ids[j].dof] / moment;
            let x = data.ten_length()[ids[j].tendon] - maps[j].retracted_m;
            circuit.set_position(j, x);
            circuit.set_holding_pressures(j, holding[j], scenario.machine.tank_pressure_pa + 0.3e6);
        }

        // Controllers and sensors, one per joint.
        let mut sensor_params = scenario.sensors.clone();
        sensor_params.seed = scenario.seed;
        let mut controllers: Vec<Box<dyn JointController>> = Vec::new();
        let mut sensors = Vec::new();
        let inertia = data.full_inertia();
        let nv = m.nv();
        for j in 0..3 {
            let dof = ids[j].dof;
            let moment = data.ten_moment(ids[j].tendon)[dof];
            let (area_a, area_b) = circuit.areas_m2(j);
            let cyl = &params.actuators[j].cylinder;
            let kv = params.actuators[j].valve.flow_gain();
            let nominal = PlantNominal {
                area_a_m2: area_a,
                area_b_m2: area_b,
                stroke_m: maps[j].stroke_m,
                dead_volume_a_m3: cyl.dead_volume_a_m3,
                dead_volume_b_m3: cyl.dead_volume_b_m3,
                bulk_modulus_pa: circuit.fluid().bulk_modulus(10.0e6),
                kv_a: kv,
                kv_b: kv,
                supply_pressure_pa: nominal_supply_pa(&scenario.supply),
                tank_pressure_pa: scenario.machine.tank_pressure_pa,
                // Joint inertia seen at the piston: M_jj / (dL/dq)^2.
                mass_eq_kg: inertia[dof * nv + dof] / (moment * moment),
                viscous_n_s_per_m: cyl.friction.viscous_n_s_per_m,
                spool_bandwidth_hz: params.actuators[j].valve.spool_frequency_hz,
                load_force_n: 0.0,
                air_fraction: scenario.machine.fluid.air_fraction,
                polytropic_index: scenario.machine.fluid.polytropic_index,
            };
            // What the controller will see first (noise-free) and is asked.
            let x0 = data.ten_length()[ids[j].tendon] - maps[j].retracted_m;
            let st = circuit.actuator_state(j);
            let first = Measurement {
                t: 0.0,
                position_m: x0,
                p_a_pa: st.p_a_pa,
                p_b_pa: st.p_b_pa,
                p_s_pa: circuit.supply_state().pressure_pa,
            };
            let r0 = piston_reference(&maps[j], q0[j]);
            controllers.push(
                make_controller(kind, j, scenario, &nominal, &first, &r0).map_err(inconsistent)?,
            );
            sensors.push(
                JointSensors::new(&sensor_params, j as u64)
                    .map_err(|e| inconsistent(e.to_string()))?,
            );
        }
        let qvel_prev = data.qvel().to_vec();
        let e_start = energy_of(&data);
        let base_damping = m.dof_damping().to_vec();
        Ok(Twin {
            data,
            ids,
            maps,
            reference,
            circuit,
            controllers,
            sensors,
            commands: [Command::default(); 3],
            snapshots: [JointSnapshot::default(); 3],
            scenario: scenario.clone(),
            controller_name: kind.to_string(),
            dt,
            control_every,
            step_index: 0,
            tip_site,
            payload_body,
            payload_site,
            payload_now_kg: 0.0,
            gravity,
            x_p: [0.0; 3],
            v_p: [0.0; 3],
            force: [0.0; 3],
            press_force: [0.0; 3],
            fric_force: [0.0; 3],
            fric_slope: [0.0; 3],
            moment: [0.0; 3],
            base_damping,
            qvel_prev,
            mech: MechLedger {
                e_start,
                ..MechLedger::default()
            },
            err_true: Default::default(),
            err_meas: Default::default(),
            err_mm: Default::default(),
            ret_pressure: Default::default(),
            outlet_pressure: Default::default(),
            peak_pa: [f64::NEG_INFINITY; 3],
            min_abs_pa: [f64::INFINITY; 3],
        })
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.data.time()
    }
    pub fn data(&self) -> &Data<'static> {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut Data<'static> {
        &mut self.data
    }
    pub fn circuit(&self) -> &Circuit {
        &self.circuit
    }
    pub fn joint(&self, j: usize) -> &JointSnapshot {
        &self.snapshots[j]
    }
    pub fn joint_ids(&self, j: usize) -> &JointIds {
        &self.ids[j]
    }
    pub fn cylinder_map(&self, j: usize) -> &CylinderMap {
        &self.maps[j]
    }
    pub fn actuator_state(&self, j: usize) -> ActuatorState {
        self.circuit.actuator_state(j)
    }
    pub fn supply_state(&self) -> SupplyState {
        self.circuit.supply_state()
    }
    pub fn physics_dt(&self) -> f64 {
        self.dt
    }
    /// Payload in the bucket now [kg].
    pub fn payload_kg(&self) -> f64 {
        self.payload_now_kg
    }

    /// Advance one physics step (see the module doc for the order).
    pub fn step(&mut self) -> Result<()> {
        let dt = self.dt;
        let t = self.data.time();

        // 1. The payload for this instant (changes the mass matrix).
        self.update_payload(t)?;

        // 2. Kinematics and velocities at t (and energies, flag on).
        self.data
            .step1()
            .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;
        for j in 0..3 {
            let tendon = self.ids[j].tendon;
            self.x_p[j] = self.data.ten_length()[tendon] - self.maps[j].retracted_m;
            self.v_p[j] = self.data.ten_velocity()[tendon];
        }

        // 3. Controllers at their period, on sampled sensors.
        if self.step_index % self.control_every == 0 {
            self.control_tick(t)?;
        }

        // 4. Hydraulics over [t, t + dt].
        for j in 0..3 {
            self.circuit
                .set_command(j, self.commands[j].u_a, self.commands[j].u_b);
        }
        self.circuit
            .advance(dt, &self.x_p, &self.v_p, &mut self.force);

        // 5. Forces into MuJoCo: cylinders on their tendons, soil on the tip.
        //    Cylinder friction is stiff near standstill (slope ~ r F_c / v_t);
        //    its slope goes in as extra dof damping, which MuJoCo's Euler
        //    integrates implicitly, and the actuator force carries the rest:
        //    F(v_n) + c (v_n - v_next) overall (docs/hydraulics.md).
        for j in 0..3 {
            self.apply_cylinder(j)?;
        }
        self.data.qfrc_applied_mut().fill(0.0);
        if self.scenario.soil.enabled {
            let tip = self.data.site_xpos()[self.tip_site];
            let vel = self.data.site_velocity(self.tip_site);
            let f = soil_force(&self.scenario.soil, tip, vel, self.gravity);
            let bucket = self.data.model().site_bodyid()[self.tip_site] as usize;
            self.data.apply_force(f, tip, bucket);
        }
        self.qvel_prev.copy_from_slice(self.data.qvel());

        // 6. Accelerations and integration to t + dt.
        self.data
            .step2()
            .map_err(|e| self.numerical(format!("MuJoCo: {e}")))?;

        // 7. Bookkeeping at t + dt.
        self.step_index += 1;
        self.account(dt)
    }

    fn apply_cylinder(&mut self, j: usize) -> Result<()> {
        let st = self.circuit.actuator_state(j);
        let v = self.v_p[j];
        // friction: the LuGre seal's slope dF/dv (bristle state held), from the circuit.
        let slope = st.friction_slope_n_s_per_m;
        let slope = if slope.is_finite() {
            slope.max(0.0)
        } else {
            0.0
        };
        let (dof, tendon) = (self.ids[j].dof, self.ids[j].tendon);
        let moment = self.data.ten_moment_dof(tendon, dof);
        self.moment[j] = moment;
        self.fric_slope[j] = slope;
        self.fric_force[j] = st.friction_n;
        self.press_force[j] = self.force[j] + st.friction_n;
        self.data
            .set_dof_damping(dof, self.base_damping[dof] + slope * moment * moment)?;
        self.data.ctrl_mut()[self.ids[j].actuator] = self.force[j] + slope * v;
        Ok(())
    }

    fn numerical(&self, message: String) -> Error {
        Error::Numerical {
            time: self.data.time(),
            message,
        }
    }

    fn update_payload(&mut self, t: f64) -> Result<()> {
        let m = payload_mass(&self.scenario.payload, t);
        if (m - self.payload_now_kg).abs() < 1e-9 {
            return Ok(());
        }
        // Energy of the mass that came in (or left), at the payload's place
        // and speed: counted in the mechanical ledger.
        let dm = m - self.payload_now_kg;
        if self.step_index > 0 {
            let z = self.data.site_xpos()[self.payload_site][2];
            let v = self.data.site_velocity(self.payload_site);
            let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            self.mech.payload_energy += dm * (self.gravity * z + 0.5 * v2);
        }
        let inertia = payload_inertia(m, [0.5, 0.6, 0.4]);
        self.data.set_body_inertial(
            self.payload_body,
            m.max(1e-6),
            inertia.map(|i| i.max(1e-9)),
        )?;
        self.payload_now_kg = m;
        Ok(())
    }

    fn control_tick(&mut self, t: f64) -> Result<()> {
        let sample = self
            .reference
            .sample(t)
            .map_err(|e| self.numerical(format!("reference: {e}")))?;
        let p_s = self.circuit.supply_state().pressure_pa;
        for j in 0..3 {
            let st = self.circuit.actuator_state(j);
            let truth = TrueSignals {
                position_m: self.x_p[j],
                p_a_pa: st.p_a_pa,
                p_b_pa: st.p_b_pa,
                p_s_pa: p_s,
            };
            let meas = self.sensors[j].sample(t, &truth);
            let reference = self.piston_reference(j, &sample);
            let cmd = control::sanitize_command(self.controllers[j].update(&meas, &reference));
            self.commands[j] = cmd;
            let telemetry = self.controllers[j].telemetry();
            self.snapshots[j] = JointSnapshot {
                measurement: meas,
                reference,
                command: cmd,
                telemetry,
                q_ref: sample[j].0,
            };
            // Measured tracking error, as the controller saw it, in joint angle.
            let q_meas = self.maps[j].joint_angle(meas.position_m + self.maps[j].retracted_m);
            self.err_meas[j].add(
                t,
                (q_meas - sample[j].0).to_degrees(),
                self.scenario.sim.control_dt,
            );
        }
        Ok(())
    }

    fn piston_reference(&self, j: usize, s: &JointSample) -> PistonRef {
        piston_reference(&self.maps[j], s[j])
    }

    fn account(&mut self, dt: f64) -> Result<()> {
        let t = self.data.time();
        // Mechanical ledger, with each step's mean velocity (v_n + v_n+1)/2,
        // which makes the kinetic energy change of the discrete update exact.
        let nv = self.qvel_prev.len();
        {
            let qvel = self.data.qvel();
            let con = self.data.qfrc_constraint();
            let qfrc_applied = self.data.qfrc_applied();
            let mut applied = 0.0;
            for k in 0..nv {
                let v = 0.5 * (qvel[k] + self.qvel_prev[k]);
                if !v.is_finite() {
                    return Err(self.numerical(format!("joint velocity of dof {k} is {v}")));
                }
                // Pin friction: the MJCF damping, applied implicitly (v_n+1).
                self.mech.damping_loss += self.base_damping[k] * qvel[k] * v * dt;
                self.mech.end_stop_work += con[k] * v * dt;
                applied += qfrc_applied[k] * v * dt;
            }
            // Work done BY the arm on the environment is minus the work the
            // soil force does on the arm.
            self.mech.external_work -= applied;
            for j in 0..3 {
                let dof = self.ids[j].dof;
                let (vn, vn1) = (self.v_p[j], self.moment[j] * qvel[dof]);
                let vmid = 0.5 * (vn + vn1);
                self.mech.pressure_work += self.press_force[j] * vmid * dt;
                self.mech.friction_loss +=
                    (self.fric_force[j] + self.fric_slope[j] * (vn1 - vn)) * vmid * dt;
            }
        }
        // Tracking against the reference at t (true joint angles).
        let q_ref = self
            .reference
            .angles(t)
            .map_err(|e| self.numerical(format!("reference: {e}")))?;
        for j in 0..3 {
            let q = self.data.qpos()[self.ids[j].qpos];
            self.snapshots[j].q_ref = q_ref[j];
            self.err_true[j].add(t, (q - q_ref[j]).to_degrees(), dt);
            let x_ref = self.maps[j].piston(q_ref[j]).0;
            let x = self.maps[j].piston(q).0;
            self.err_mm[j].add(t, (x - x_ref) * 1e3, dt);
            // Pressures: physical bounds, return side, peaks.
            let st = self.circuit.actuator_state(j);
            for (p, chamber) in [(st.p_a_pa, "A"), (st.p_b_pa, "B")] {
                if !p.is_finite() || p > PRESSURE_LIMIT_PA || p + P_ATM < -1.0 {
                    return Err(self.numerical(format!(
                        "{}_cyl chamber {chamber} pressure {:.4} MPa is outside physical bounds [-0.101, {}] MPa",
                        JOINTS[j],
                        p / 1e6,
                        PRESSURE_LIMIT_PA / 1e6
                    )));
                }
            }
            self.peak_pa[j] = self.peak_pa[j].max(st.p_a_pa.max(st.p_b_pa));
            self.min_abs_pa[j] = self.min_abs_pa[j].min((st.p_a_pa.min(st.p_b_pa)) + P_ATM);
            // Return pressure: the chamber being emptied while the cylinder
            // drives its load (pressure force and velocity agree). When the
            // load overruns (boom lowering), the emptied chamber holds the
            // load and meters the motion, so its pressure is the load's, not
            // a return pressure; `outlet` keeps that case too.
            let v = self.v_p[j];
            if v.abs() > MOVING_M_S {
                let (area_a, area_b) = self.circuit.areas_m2(j);
                let outlet = if v > 0.0 { st.p_b_pa } else { st.p_a_pa };
                self.outlet_pressure[j].add(outlet);
                if (area_a * st.p_a_pa - area_b * st.p_b_pa) * v > 0.0 {
                    self.ret_pressure[j].add(outlet);
                }
            }
        }
        let s = self.circuit.supply_state();
        if !s.pressure_pa.is_finite() || s.pressure_pa > PRESSURE_LIMIT_PA {
            return Err(self.numerical(format!(
                "supply pressure {:.4} MPa is outside physical bounds",
                s.pressure_pa / 1e6
            )));
        }
        Ok(())
    }

    /// The metrics of the run so far.
    pub fn metrics(&self, scenario_name: &str, wall_s: f64) -> Metrics {
        let ledger = self.circuit.energy_ledger();
        let mut joints = BTreeMap::new();
        let mut actuators = BTreeMap::new();
        for j in 0..3 {
            joints.insert(
                JOINTS[j].to_string(),
                JointMetrics {
                    mae_deg: self.err_true[j].mae(),
                    std_deg: self.err_true[j].std(),
                    itae_deg_s: self.err_true[j].itae(),
                    max_abs_deg: self.err_true[j].max_abs(),
                    funnel_violations: self.controllers[j].funnel_violations(),
                    measured_mae_deg: self.err_meas[j].mae(),
                    measured_max_abs_deg: self.err_meas[j].max_abs(),
                    mae_mm: self.err_mm[j].mae(),
                },
            );
            let a = &ledger.actuators[j];
            actuators.insert(
                format!("{}_cyl", JOINTS[j]),
                ActuatorMetrics {
                    avg_return_pressure_mpa: self.ret_pressure[j].get() / 1e6,
                    avg_outlet_pressure_mpa: self.outlet_pressure[j].get() / 1e6,
                    peak_pressure_mpa: finite_or_zero(self.peak_pa[j]) / 1e6,
                    min_abs_pressure_mpa: finite_or_zero(self.min_abs_pa[j]) / 1e6,
                    throttle_loss_j: a.throttle_j(),
                    return_throttle_loss_j: a.throttle_a_out_j + a.throttle_b_out_j,
                    useful_work_j: a.hydraulic_work_j,
                    friction_loss_j: a.friction_j,
                    leakage_loss_j: a.leakage_j,
                },
            );
        }
        let e0 = self.mech.e_start;
        let e1 = energy_of(&self.data);
        let mech = MechanicalMetrics {
            cylinder_work_j: self.mech.pressure_work,
            friction_loss_j: self.mech.friction_loss,
            kinetic_change_j: e1[1] - e0[1],
            potential_change_j: e1[0] - e0[0],
            external_work_j: self.mech.external_work,
            joint_damping_loss_j: self.mech.damping_loss,
            end_stop_work_j: -self.mech.end_stop_work,
            payload_energy_j: self.mech.payload_energy,
            hydraulic_work_j: ledger.useful_work_j,
            coupling_error: (ledger.useful_work_j - self.mech.pressure_work)
                / ledger
                    .useful_work_j
                    .abs()
                    .max(self.mech.pressure_work.abs())
                    .max(1.0),
            balance_error: 0.0,
        };
        let residual = mech.cylinder_work_j
            - mech.friction_loss_j
            - mech.kinetic_change_j
            - mech.potential_change_j
            - mech.external_work_j
            - mech.joint_damping_loss_j
            - mech.end_stop_work_j
            + mech.payload_energy_j;
        let scale = mech
            .cylinder_work_j
            .abs()
            .max(mech.potential_change_j.abs())
            .max(mech.friction_loss_j.abs())
            .max(1.0);
        let mechanical = MechanicalMetrics {
            balance_error: residual / scale,
            ..mech
        };
        let duration = self.data.time();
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
                balance_error: ledger.balance_error,
            },
            mechanical,
            wall_s,
            realtime_factor: if wall_s > 0.0 { duration / wall_s } else { 0.0 },
            interrupted: false,
            failure: None,
            imstwin_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// Potential and kinetic energy [J] of the state in `data` (positions and
/// velocities), evaluated on a scratch copy so the run's data is untouched.
fn energy_of(data: &Data<'_>) -> [f64; 2] {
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

/// The supply pressure a controller may assume [Pa].
fn nominal_supply_pa(s: &SupplyParams) -> f64 {
    match s {
        SupplyParams::ConstantPressure(c) => c.pressure_pa,
        SupplyParams::Pump(p) => p.setpoint_pa.unwrap_or(p.max_pressure_pa),
    }
}

/// Joint reference -> piston reference by the chain rule through the
/// cylinder's length map: x = L(q) - L0, x' = L' q', x'' = L'' q'^2 + L' q''.
fn piston_reference(map: &CylinderMap, (q, qd, qdd): (f64, f64, f64)) -> PistonRef {
    let (x, d1, d2) = map.piston(q);
    PistonRef {
        position_m: x,
        velocity_m_s: d1 * qd,
        accel_m_s2: d2 * qd * qd + d1 * qdd,
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// Every reference angle over the run must lie inside its cylinder's stroke.
fn check_reference(r: &Reference, maps: &[CylinderMap; 3], duration: f64) -> Result<(), String> {
    let n = (duration * 100.0).ceil() as usize;
    for k in 0..=n {
        let t = (k as f64 / 100.0).min(duration);
        let q = r.angles(t)?;
        for j in 0..3 {
            let [lo, hi] = maps[j].q_stroke;
            let margin = 0.5f64.to_radians();
            if q[j] < lo + margin || q[j] > hi - margin {
                return Err(format!(
                    "trajectory at t = {t:.2} s needs {} at {:.2} deg; its cylinder's stroke allows {:.2} .. {:.2} deg \
                     (keep 0.5 deg off the end stops)",
                    JOINTS[j],
                    q[j].to_degrees(),
                    lo.to_degrees(),
                    hi.to_degrees()
                ));
            }
        }
    }
    Ok(())
}

/// The controller of `kind` for joint `j` with the scenario's gains.
fn make_controller(
    kind: &str,
    j: usize,
    scenario: &Scenario,
    nominal: &PlantNominal,
    first: &Measurement,
    r0: &PistonRef,
) -> std::result::Result<Box<dyn JointController>, String> {
    let dt = scenario.sim.control_dt;
    let name = JOINTS[j];
    let ctl = &scenario.controller;
    let r: std::result::Result<Box<dyn JointController>, control::ControlError> = match kind {
        "c1" => control::C1Controller::c1(ctl.c1.get(j), nominal, dt)
            .and_then(|c| c.check_initial(first, r0).map(|_| c))
            .map(|c| Box::new(c) as _),
        "c2" => control::C1Controller::c2(ctl.c1.get(j), nominal, dt).map(|c| Box::new(c) as _),
        "pid" => control::PidController::new(ctl.pid.get(j), nominal, dt).map(|c| Box::new(c) as _),
        "open-loop" => {
            control::OpenLoopController::new(ctl.open_loop.get(j)).map(|c| Box::new(c) as _)
        }
        other => {
            return Err(format!(
                "unknown controller \"{other}\"; allowed: c1, c2, pid, open-loop"
            ))
        }
    };
    r.map_err(|e| format!("controller.{kind}.{name}: {e}"))
}
