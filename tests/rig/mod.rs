//! Shared test support: the plant and a closed-loop harness.
#![allow(dead_code)]

use imstwin::control::{
    sanitize_command, Command, JointController, JointSensors, PlantNominal, Reference,
    SensorParams, Telemetry, TrueSignals,
};
use imstwin::hydraulics::testrig;
use imstwin::hydraulics::{
    ActuatorParams, Circuit, CircuitParams, ConstantPressureParams, PumpParams, SupplyParams,
};

/// A 1-DOF plant the closed-loop tests can drive.
pub trait Plant {
    fn truth(&self) -> TrueSignals;
    fn x(&self) -> f64;
    fn v(&self) -> f64;
    /// The plant's seal friction force now [N], + opposing extension (the
    /// LuGre state's force, not a static curve).
    fn friction_n(&self) -> f64;
    fn step(&mut self, cmd: Command, dt: f64);
}

/// The project's hydraulics (`imstwin::hydraulics`, a read-only copy) on its 1-DOF mass rig.
pub struct HydRig {
    pub rig: testrig::Rig,
    /// Mechanical step of the rig [s].
    pub dt_mech: f64,
}

/// Configuration of the hydraulics rig used by the tests.
#[derive(Clone, Debug)]
pub struct HydRigConfig {
    pub circuit: CircuitParams,
    pub mass_kg: f64,
    pub external_force_n: f64,
    pub x0_m: f64,
    pub p_low0_pa: f64,
}

/// The controller tests' plant: the hydraulics defaults with the issue-11
/// small-signal effects switched off (zero-lap valve without hysteresis)
/// and the pre-issue-11 light seal (300 N preload, breakaway 1.3 x), so the
/// controllers' own logic is tested on the plant it was written for. The
/// rig-faithful plant (overlap, hysteresis, 0.29 MPa breakaway) is tested in
/// tests/rig_plant.rs and through the full twin.
pub fn ideal_actuator() -> ActuatorParams {
    let mut a = ActuatorParams {
        name: "rig".into(),
        ..ActuatorParams::default()
    };
    a.valve.overlap_fraction = 0.0;
    a.valve.overlap_compensation = 0.0;
    a.valve.hysteresis_fraction = 0.0;
    a.cylinder.friction.coulomb_n = 300.0;
    a.cylinder.friction.breakaway_ratio = 1.3;
    a
}

impl Default for HydRigConfig {
    /// A 100/60 mm x 0.8 m cylinder (the hydraulics defaults), 75 L/min port valves,
    /// a constant 16 MPa supply, tank at 0 gauge (so the paper's 0.15 MPa return
    /// set point is reachable), 8 t reflected mass, a 5 t gravity load.
    fn default() -> Self {
        let circuit = CircuitParams {
            tank_pressure_pa: 0.0,
            supply: SupplyParams::ConstantPressure(ConstantPressureParams {
                pressure_pa: 16.0e6,
            }),
            actuators: vec![ideal_actuator()],
            ..CircuitParams::default()
        };
        Self {
            circuit,
            mass_kg: 8000.0,
            external_force_n: -5000.0 * 9.81,
            x0_m: 0.15,
            p_low0_pa: 0.15e6,
        }
    }
}

impl HydRigConfig {
    /// Same rig fed by the load-sensing pump (supply pressure varies with the load).
    pub fn with_pump(mut self) -> Self {
        self.circuit.supply = SupplyParams::Pump(PumpParams::default());
        self
    }
}

impl HydRig {
    pub fn new(cfg: &HydRigConfig) -> Self {
        let circuit = Circuit::new(&cfg.circuit).expect("valid circuit");
        let mut rig = testrig::Rig::new(circuit, cfg.mass_kg, cfg.external_force_n, cfg.x0_m);
        rig.circuit
            .set_holding_pressures(0, -cfg.external_force_n, cfg.p_low0_pa);
        if let SupplyParams::Pump(p) = &cfg.circuit.supply {
            rig.circuit.set_supply_pressure(p.standby_pa);
        }
        Self {
            rig,
            dt_mech: 1.0e-3,
        }
    }

    /// What the controller may know of this rig: exact geometry and valves, a
    /// nominal bulk modulus, the mass 5/8 of the truth, viscous friction only, load unknown.
    pub fn nominal(cfg: &HydRigConfig) -> PlantNominal {
        let a = &cfg.circuit.actuators[0];
        let c = &a.cylinder;
        let kv = a.valve.flow_gain();
        let ps = match &cfg.circuit.supply {
            SupplyParams::ConstantPressure(cp) => cp.pressure_pa,
            SupplyParams::Pump(p) => p.standby_pa + p.margin_pa,
        };
        PlantNominal {
            area_a_m2: c.area_a_m2(),
            area_b_m2: c.area_b_m2(),
            stroke_m: c.stroke_m,
            dead_volume_a_m3: c.dead_volume_a_m3,
            dead_volume_b_m3: c.dead_volume_b_m3,
            bulk_modulus_pa: 1.2e9,
            kv_a: kv,
            kv_b: kv,
            supply_pressure_pa: ps,
            tank_pressure_pa: cfg.circuit.tank_pressure_pa,
            mass_eq_kg: 5000.0,
            viscous_n_s_per_m: c.friction.viscous_n_s_per_m,
            spool_bandwidth_hz: a.valve.spool_frequency_hz,
            load_force_n: 0.0,
            air_fraction: cfg.circuit.fluid.air_fraction,
            polytropic_index: cfg.circuit.fluid.polytropic_index,
            spool_damping: a.valve.spool_damping,
            valve_transition_pressure_pa: a.valve.transition_pressure_pa,
            valve_overlap_fraction: a.valve.overlap_fraction,
            valve_overlap_compensation: a.valve.overlap_compensation,
            valve_compensation_ramp: a.valve.compensation_ramp,
            ..PlantNominal::default()
        }
    }
}

impl Plant for HydRig {
    fn truth(&self) -> TrueSignals {
        let s = self.rig.circuit.actuator_state(0);
        TrueSignals {
            position_m: self.rig.x_m,
            p_a_pa: s.p_a_pa,
            p_b_pa: s.p_b_pa,
            p_s_pa: self.rig.circuit.supply_state().pressure_pa,
        }
    }
    fn x(&self) -> f64 {
        self.rig.x_m
    }
    fn v(&self) -> f64 {
        self.rig.v_m_s
    }
    fn friction_n(&self) -> f64 {
        self.rig.circuit.actuator_state(0).friction_n
    }
    fn step(&mut self, cmd: Command, dt: f64) {
        self.rig.circuit.set_command(0, cmd.u_a, cmd.u_b);
        let n = (dt / self.dt_mech).round().max(1.0) as usize;
        let h = dt / n as f64;
        for _ in 0..n {
            self.rig.step(h);
        }
    }
}

/// One logged control tick.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    pub t: f64,
    pub r: Reference,
    pub x: f64,
    pub v: f64,
    pub pa: f64,
    pub pb: f64,
    /// The plant's friction force at t [N] (LuGre state).
    pub fr: f64,
    pub cmd: Command,
    pub tel: Telemetry,
}

/// Closed loop: sample sensors, update the controller, hold the command for dt.
pub fn run(
    ctrl: &mut dyn JointController,
    rig: &mut dyn Plant,
    sensors: &SensorParams,
    joint: u64,
    reference: &dyn Fn(f64) -> Reference,
    t_end: f64,
    dt: f64,
) -> Vec<Tick> {
    let mut sens = JointSensors::new(sensors, joint).expect("sensor params");
    let n = (t_end / dt).round() as usize;
    let mut log = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * dt;
        let tr: TrueSignals = rig.truth();
        let m = sens.sample(t, &tr);
        let r = reference(t);
        let cmd = ctrl.update(&m, &r);
        assert_eq!(
            cmd,
            sanitize_command(cmd),
            "command out of range or not finite at t = {t}"
        );
        log.push(Tick {
            t,
            r,
            x: rig.x(),
            v: rig.v(),
            pa: tr.p_a_pa,
            pb: tr.p_b_pa,
            fr: rig.friction_n(),
            cmd,
            tel: ctrl.telemetry(),
        });
        rig.step(cmd, dt);
    }
    log
}

/// Mean absolute true tracking error over t >= t_from [m].
pub fn mae(log: &[Tick], t_from: f64) -> f64 {
    let v: Vec<f64> = log
        .iter()
        .filter(|k| k.t >= t_from)
        .map(|k| (k.x - k.r.position_m).abs())
        .collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

pub fn max_abs_err(log: &[Tick], t_from: f64) -> f64 {
    log.iter()
        .filter(|k| k.t >= t_from)
        .map(|k| (k.x - k.r.position_m).abs())
        .fold(0.0, f64::max)
}

/// Mean true pressure of the chamber being emptied (the return side) while moving [Pa]:
/// B when extending, A when retracting, over ticks with |v_ref| > v_min.
pub fn mean_meter_out_pressure(log: &[Tick], t_from: f64, v_min: f64) -> f64 {
    let v: Vec<f64> = log
        .iter()
        .filter(|k| k.t >= t_from && k.r.velocity_m_s.abs() > v_min)
        .map(|k| if k.r.velocity_m_s > 0.0 { k.pb } else { k.pa })
        .collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Mean true pressure of the low (non-load) chamber under C1 [Pa].
pub fn mean_low_chamber_pressure(log: &[Tick], t_from: f64) -> f64 {
    let v: Vec<f64> = log
        .iter()
        .filter(|k| k.t >= t_from)
        .map(|k| if k.tel.load_chamber == 0 { k.pb } else { k.pa })
        .collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}
