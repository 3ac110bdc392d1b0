//! The hydraulic circuit: one supply, a tank, and per actuator a cylinder
//! whose two chambers each have their own 3-way port valve (IMS).
//!
//! State: chamber pressures `p_A`, `p_B` and spools per actuator; supply
//! pressure and pump flow when the supply is a pump. [`Circuit::advance`]
//! moves the state from `t` to `t + dt` with the pistons moving at the
//! given constant velocities from the given positions.
//!
//! ## Chamber equations \[Pa/s\]
//!
//! `p_A' = beta(p_A)/V_A (Q_in,A - Q_out,A - A_A v - Q_leak)`
//!
//! `p_B' = beta(p_B)/V_B (Q_in,B - Q_out,B + A_B v + Q_leak)`
//!
//! `Q_leak = c_leak (p_A - p_B)`, `Q_in = orifice(K_v a_in, p_s - p)`,
//! `Q_out = orifice(K_v a_out, p - p_T)`. (`A v` is applied as `dV/h` of the
//! positions; past an end stop the volume follows the piston,
//! `CylinderParams::volumes_m3`.)
//!
//! ## Integration: linearised backward Euler (Rosenbrock-Euler)
//!
//! The pressures are stiff (orifice pole `beta K_c / V` up to ~1e5 1/s at
//! the end of the stroke with an open edge), so each sub-step `h` solves
//!
//! `(I - h J) dp = h f(p_n)`,   `p_n+1 = max(p_n + dp, P_FLOOR)`
//!
//! with the analytic Jacobian of the flows (`beta/V` frozen at `p_n`; the
//! `beta'(p)` term is added to the diagonal only where it is stabilising).
//! Each edge enters `J` with its chord conductance `Q/dp` by default
//! ([`EdgeLinearisation::Chord`], a W-method: same first order, same exact
//! steady states, and a discrete maximum principle, so a 2 ms step from
//! 0.2 MPa into a 0.05 L chamber lands at, not 10 % above, the supply
//! pressure); `Tangent` uses `dQ/d(dp)` (Rosenbrock-Euler proper).
//! `J` couples each chamber to itself, to its sibling (internal leakage) and
//! every chamber to the supply node through its meter-in edge: an arrowhead
//! matrix. Each actuator's 2x2 block is eliminated onto the supply node
//! (Schur complement), the scalar supply equation is solved, and the
//! chambers are back-substituted: O(n), no allocation. Spools (exact
//! second-order step) and the pump's flow lag (exact first-order step) are
//! advanced explicitly before each pressure update; they are slow compared
//! with `h`. With a constant-pressure supply the blocks are independent.
//!
//! Sub-steps: `ceil(dt / max_substep_s)` equal steps (default 0.5 ms: two
//! per 1 ms physics step).
//!
//! ## Per sub-step, in order
//!
//! 1. supervisory layer (pump supply): fed ports from the commands, the
//!    pressure and flow set points, the flow-sharing factor (supply.rs);
//! 2. valve electronics and spools: command -> hysteresis (play) -> overlap
//!    compensation -> sharing -> spool set point -> 2nd-order spool; the
//!    edges open by the spool travel beyond the lap (valve.rs);
//! 3. swivel angle (pump);
//! 4. the implicit pressure update, with each port's relief and make-up
//!    valves on the diagonal of its chamber;
//! 5. the ledger, the cavitation clamp, the LuGre friction state and the
//!    pin forces.

use super::cylinder::{CylinderParams, FrictionParams, FrictionState, PortValveParams};
use super::energy::{ActuatorEnergy, EnergyLedger};
use super::fluid::{Fluid, P_FLOOR};
use super::supply::{PumpParams, SupplyParams, SwivelLoop};
pub use super::types::{ActuatorParams, ActuatorState, CircuitParams, ForceOutput, SupplyState};
use super::valve::{
    edge_openings, orifice_flow_linearised, play, EdgeLinearisation, SpoolDynamics, SpoolState,
    ValveParams,
};

/// One chamber and its port valve.
#[derive(Debug, Clone, Default)]
struct Port {
    /// Command [-1, 1].
    u: f64,
    /// Command after the hysteresis play \[-\].
    u_held: f64,
    /// `valve.spool_setpoint(u_held)` and `valve.commanded_meter_in_opening(u_held)`,
    /// computed when `u_held` changes (once per advance; both are 0 at
    /// `u_held` = 0).
    s_set: f64,
    meter_in_open: f64,
    spool: SpoolState,
    /// Pressure [Pa gauge].
    p: f64,
    // Per sub-step scratch.
    beta: f64,
    dbeta: f64,
    g0: f64,
    q_in: f64,
    k_in: f64,
    q_out: f64,
    k_out: f64,
    /// Port relief flow to tank and its slope.
    q_pr: f64,
    k_pr: f64,
    /// Make-up flow from the tank line and its (positive) slope `-dQ/dp`.
    q_mu: f64,
    k_mu: f64,
    /// Linearised end-of-sub-step flows \[m^3/s\].
    q_in_lin: f64,
    q_out_lin: f64,
    q_pr_lin: f64,
    q_mu_lin: f64,
}

#[derive(Debug, Clone)]
struct Actuator {
    name: String,
    cylinder: CylinderParams,
    friction: FrictionParams,
    ports_params: PortValveParams,
    valve: ValveParams,
    area_a: f64,
    area_b: f64,
    leak_c: f64,
    k_v: f64,
    k_relief: f64,
    k_makeup: f64,
    p_cr: f64,
    leak_fraction: f64,
    spool_dynamics: SpoolDynamics,
    ports: [Port; 2],
    fric: FrictionState,
    /// Position at the end of the last advance \[m\] (volumes).
    x_m: f64,
    /// The last position whose chamber volumes were computed, and those
    /// volumes (a sub-step starts where the last one ended).
    vol_at_x: f64,
    vol_at: (f64, f64),
    // Per-advance inputs.
    x_start: f64,
    /// Piston speed the seal friction sees (held at the step's start) \[m/s\].
    v: f64,
    /// Piston speed the chambers are displaced with over the step \[m/s\]
    /// (the held speed, or the coupling's prediction, see `advance_with`).
    v_disp: f64,
    /// `friction.stribeck_factor(v)` for this advance (v is constant in it).
    stribeck_factor: f64,
    // Per sub-step scratch: volumes, block solve.
    vol1: [f64; 2],
    dvol: [f64; 2],
    yb: [f64; 2],
    yc: [f64; 2],
    // Outputs.
    q_leak: f64,
    force_end: f64,
    force_sum: f64,
    force_mean: f64,
    energy: ActuatorEnergy,
    stored_at_reset: f64,
}

impl Actuator {
    fn new(params: &ActuatorParams, p_init: f64) -> Self {
        let port = Port {
            p: p_init,
            ..Port::default()
        };
        let pv = params.cylinder.port_valves.clone();
        Self {
            name: params.name.clone(),
            cylinder: params.cylinder.clone(),
            friction: params.cylinder.friction.clone(),
            k_relief: pv.relief_gain(),
            k_makeup: pv.makeup_gain(),
            ports_params: pv,
            valve: params.valve.clone(),
            area_a: params.cylinder.area_a_m2(),
            area_b: params.cylinder.area_b_m2(),
            leak_c: params.cylinder.leakage_m3_per_s_pa,
            k_v: params.valve.flow_gain(),
            p_cr: params.valve.transition_pressure_pa,
            leak_fraction: params.valve.leak_fraction,
            spool_dynamics: SpoolDynamics::new(&params.valve),
            ports: [port.clone(), port],
            fric: FrictionState::default(),
            x_m: 0.0,
            vol_at_x: f64::NAN,
            vol_at: (0.0, 0.0),
            x_start: 0.0,
            v: 0.0,
            v_disp: 0.0,
            stribeck_factor: 1.0,
            vol1: [0.0; 2],
            dvol: [0.0; 2],
            yb: [0.0; 2],
            yc: [0.0; 2],
            q_leak: 0.0,
            force_end: 0.0,
            force_sum: 0.0,
            force_mean: 0.0,
            energy: ActuatorEnergy::default(),
            stored_at_reset: 0.0,
        }
    }

    /// Chamber volumes at `x_m` (`CylinderParams::volumes_m3`), reusing the
    /// last position's when `x_m` is the same number.
    fn volumes_m3(&mut self, x_m: f64) -> (f64, f64) {
        if x_m != self.vol_at_x {
            self.vol_at = self.cylinder.volumes_m3(x_m);
            self.vol_at_x = x_m;
        }
        self.vol_at
    }

    fn stored_energy(&self, fluid: &Fluid) -> f64 {
        let (va, vb) = self.cylinder.volumes_m3(self.x_m);
        va * fluid.energy_density(self.ports[0].p) + vb * fluid.energy_density(self.ports[1].p)
    }

    /// Pressure force `A_A p_A - A_B p_B` \[N\].
    fn pressure_force(&self) -> f64 {
        self.area_a * self.ports[0].p - self.area_b * self.ports[1].p
    }

    /// Re-evaluates the end force after a state change (initial
    /// conditions) with the present seal state.
    fn refresh_force(&mut self) {
        self.force_end = self.pressure_force() - self.fric.force_n;
    }
}

/// Pump runtime constants and state.
#[derive(Debug, Clone)]
struct Pump {
    params: PumpParams,
    q_max: f64,
    relief_gain: f64,
    swivel_loop: SwivelLoop,
    /// Supply pressure \[Pa\].
    p: f64,
    /// Swivel angle \[-\].
    alpha: f64,
    /// Meter-in flow drawn in the last sub-step (feed-forward) \[m^3/s\].
    q_draw: f64,
    /// Linearised relief flow of the last sub-step \[m^3/s\].
    q_relief: f64,
    target: f64,
    flow_setpoint: f64,
    demand: f64,
    share: f64,
}

impl Pump {
    fn q(&self) -> f64 {
        self.alpha * self.q_max
    }
}

#[derive(Debug, Clone)]
enum Supply {
    Constant { p: f64, q_drawn: f64, q_relief: f64 },
    Pump(Box<Pump>),
}

/// The hydraulic circuit. Build with [`Circuit::new`], set commands with
/// [`Circuit::set_command`], step with [`Circuit::advance`].
#[derive(Debug, Clone)]
pub struct Circuit {
    fluid: Fluid,
    p_tank: f64,
    max_substep_s: f64,
    linearisation: EdgeLinearisation,
    force_output: ForceOutput,
    actuators: Vec<Actuator>,
    supply: Supply,
    step_cache_s: f64,
    // Ledger, supply side.
    duration_s: f64,
    pump_j: f64,
    relief_j: f64,
    pump_leakage_j: f64,
    saturated_s: f64,
    pressure_integral: f64,
    supply_stored_at_reset: f64,
}

impl Circuit {
    /// Validates `params` and builds the circuit with every chamber at tank
    /// pressure, spools centred, pistons at x = 0 and the supply at its
    /// stand-by (pump) or set pressure; the ledger starts from this state.
    pub fn new(params: &CircuitParams) -> Result<Self, super::ParamError> {
        params.validate()?;
        let supply = match &params.supply {
            SupplyParams::ConstantPressure(c) => Supply::Constant {
                p: c.pressure_pa,
                q_drawn: 0.0,
                q_relief: 0.0,
            },
            SupplyParams::Pump(p) => Supply::Pump(Box::new(Pump {
                q_max: p.max_flow_m3_s(),
                relief_gain: p.relief_gain(),
                swivel_loop: SwivelLoop::new(p),
                p: p.target_pressure(None),
                alpha: 0.0,
                q_draw: 0.0,
                q_relief: 0.0,
                target: p.target_pressure(None),
                flow_setpoint: 0.0,
                demand: 0.0,
                share: 1.0,
                params: p.clone(),
            })),
        };
        let mut circuit = Self {
            fluid: Fluid::new(&params.fluid),
            p_tank: params.tank_pressure_pa,
            max_substep_s: params.max_substep_s,
            linearisation: params.edge_linearisation,
            force_output: params.force_output,
            actuators: params
                .actuators
                .iter()
                .map(|a| Actuator::new(a, params.tank_pressure_pa))
                .collect(),
            supply,
            step_cache_s: f64::NAN,
            duration_s: 0.0,
            pump_j: 0.0,
            relief_j: 0.0,
            pump_leakage_j: 0.0,
            saturated_s: 0.0,
            pressure_integral: 0.0,
            supply_stored_at_reset: 0.0,
        };
        for a in &mut circuit.actuators {
            a.refresh_force();
        }
        circuit.reset_ledger();
        Ok(circuit)
    }

    /// Number of actuators.
    pub fn len(&self) -> usize {
        self.actuators.len()
    }

    /// True if there are no actuators (never for a validated circuit).
    pub fn is_empty(&self) -> bool {
        self.actuators.is_empty()
    }

    /// Name of actuator `i`.
    pub fn name(&self, i: usize) -> &str {
        &self.actuators[i].name
    }

    /// The fluid model in use.
    pub fn fluid(&self) -> &Fluid {
        &self.fluid
    }

    /// Tank pressure \[Pa\].
    pub fn tank_pressure_pa(&self) -> f64 {
        self.p_tank
    }

    /// Cap- and rod-side areas `(A_A, A_B)` of actuator `i` \[m^2\].
    pub fn areas_m2(&self, i: usize) -> (f64, f64) {
        (self.actuators[i].area_a, self.actuators[i].area_b)
    }

    /// Cylinder parameters of actuator `i`.
    pub fn cylinder(&self, i: usize) -> &CylinderParams {
        &self.actuators[i].cylinder
    }

    /// Valve parameters of actuator `i`.
    pub fn valve(&self, i: usize) -> &ValveParams {
        &self.actuators[i].valve
    }

    /// Friction slope `dF_fr/dv` of actuator `i` at the end of the last step
    /// [N s/m] (>= 0): the part of the friction the simulator integrates
    /// implicitly (LuGre, bristle state held).
    pub fn friction_slope_n_s_per_m(&self, i: usize) -> f64 {
        self.actuators[i].fric.slope_n_s_per_m
    }

    /// Sets the valve commands of actuator `i`, each clamped to [-1, 1]
    /// (a non-finite command is taken as 0: the valve closes).
    pub fn set_command(&mut self, i: usize, u_a: f64, u_b: f64) {
        let clean = |u: f64| {
            if u.is_finite() {
                u.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        };
        let a = &mut self.actuators[i];
        a.ports[0].u = clean(u_a);
        a.ports[1].u = clean(u_b);
    }

    /// Initial condition: piston position of actuator `i` \[m\] for the
    /// volumes (before the first `advance`). Resets the ledger.
    pub fn set_position(&mut self, i: usize, x_m: f64) {
        self.actuators[i].x_m = x_m;
        self.reset_ledger();
    }

    /// Initial condition: chamber pressures of actuator `i` \[Pa\], clamped
    /// to the vapour floor. Resets the ledger.
    pub fn set_pressures(&mut self, i: usize, p_a_pa: f64, p_b_pa: f64) {
        let clean = |p: f64| if p.is_finite() { p.max(P_FLOOR) } else { 0.0 };
        let a = &mut self.actuators[i];
        a.ports[0].p = clean(p_a_pa);
        a.ports[1].p = clean(p_b_pa);
        a.refresh_force();
        self.reset_ledger();
    }

    /// Initial condition: chamber pressures such that actuator `i` exerts
    /// `force_n` statically with its low side at `p_low_pa`:
    /// `F >= 0`: `p_B = p_low`, `p_A = (F + A_B p_B)/A_A`; else
    /// `p_A = p_low`, `p_B = (A_A p_A - F)/A_B`. The seal starts unloaded
    /// (bristle deflection 0). Returns `(p_A, p_B)` after clamping to the
    /// vapour floor. Resets the ledger.
    pub fn set_holding_pressures(&mut self, i: usize, force_n: f64, p_low_pa: f64) -> (f64, f64) {
        let (aa, ab) = self.areas_m2(i);
        let (pa, pb) = if force_n >= 0.0 {
            ((force_n + ab * p_low_pa) / aa, p_low_pa)
        } else {
            (p_low_pa, (aa * p_low_pa - force_n) / ab)
        };
        self.set_pressures(i, pa, pb);
        (self.actuators[i].ports[0].p, self.actuators[i].ports[1].p)
    }

    /// Initial condition: the seal of actuator `i` at rest carrying
    /// `force_n` \[N\] (opposing extension positive; clamped to the breakaway
    /// level at the present pressures). Resets nothing else.
    pub fn set_friction_preload(&mut self, i: usize, force_n: f64) {
        let a = &mut self.actuators[i];
        let g = a.friction.stribeck_level(0.0, a.ports[0].p, a.ports[1].p);
        a.fric.hold(&a.friction, force_n, g);
        a.refresh_force();
    }

    /// Initial condition: spool positions of actuator `i` (clamped to
    /// [-1, 1], at rest). Resets nothing else.
    pub fn set_spools(&mut self, i: usize, s_a: f64, s_b: f64) {
        let a = &mut self.actuators[i];
        a.ports[0].spool = SpoolState {
            position: s_a.clamp(-1.0, 1.0),
            velocity_per_s: 0.0,
        };
        a.ports[1].spool = SpoolState {
            position: s_b.clamp(-1.0, 1.0),
            velocity_per_s: 0.0,
        };
    }

    /// Initial condition: supply pressure \[Pa\] (pump supply only; ignored
    /// for a constant-pressure source). Resets the ledger.
    pub fn set_supply_pressure(&mut self, p_pa: f64) {
        if let Supply::Pump(pump) = &mut self.supply {
            pump.p = p_pa.max(P_FLOOR);
        }
        self.reset_ledger();
    }

    /// Snapshot of actuator `i`.
    pub fn actuator_state(&self, i: usize) -> ActuatorState {
        let a = &self.actuators[i];
        let [pa, pb] = &a.ports;
        ActuatorState {
            position_m: a.x_m,
            p_a_pa: pa.p,
            p_b_pa: pb.p,
            spool_a: pa.spool.position,
            spool_b: pb.spool.position,
            flow_a_m3_s: pa.q_in_lin - pa.q_out_lin,
            flow_b_m3_s: pb.q_in_lin - pb.q_out_lin,
            leak_m3_s: a.q_leak,
            force_n: a.force_end,
            mean_force_n: a.force_mean,
            friction_n: a.fric.force_n,
            friction_slope_n_s_per_m: a.fric.slope_n_s_per_m,
            bristle_m: a.fric.z_m,
            port_relief_m3_s: [pa.q_pr_lin, pb.q_pr_lin],
            makeup_m3_s: [pa.q_mu_lin, pb.q_mu_lin],
        }
    }

    /// Pin force of actuator `i` at the end of the last step \[N\].
    pub fn pin_force_n(&self, i: usize) -> f64 {
        self.actuators[i].force_end
    }

    /// Snapshot of the supply.
    pub fn supply_state(&self) -> SupplyState {
        match &self.supply {
            Supply::Constant {
                p,
                q_drawn,
                q_relief,
            } => SupplyState {
                pressure_pa: *p,
                pump_flow_m3_s: q_drawn.max(0.0),
                relief_flow_m3_s: *q_relief,
                target_pa: *p,
                flow_setpoint_m3_s: q_drawn.max(0.0),
                demand_m3_s: q_drawn.max(0.0),
                share: 1.0,
                swivel: 0.0,
            },
            Supply::Pump(pump) => SupplyState {
                pressure_pa: pump.p,
                pump_flow_m3_s: pump.q(),
                relief_flow_m3_s: pump.q_relief,
                target_pa: pump.target,
                flow_setpoint_m3_s: pump.flow_setpoint,
                demand_m3_s: pump.demand,
                share: pump.share,
                swivel: pump.alpha,
            },
        }
    }

    fn supply_stored_energy(&self) -> f64 {
        match &self.supply {
            Supply::Constant { .. } => 0.0,
            Supply::Pump(pump) => pump.params.volume_m3 * self.fluid.energy_density(pump.p),
        }
    }

    /// Starts a new ledger window at the present state.
    pub fn reset_ledger(&mut self) {
        self.duration_s = 0.0;
        self.pump_j = 0.0;
        self.relief_j = 0.0;
        self.pump_leakage_j = 0.0;
        self.saturated_s = 0.0;
        self.pressure_integral = 0.0;
        self.supply_stored_at_reset = self.supply_stored_energy();
        for i in 0..self.actuators.len() {
            let stored = self.actuators[i].stored_energy(&self.fluid);
            let a = &mut self.actuators[i];
            a.energy = ActuatorEnergy::default();
            a.stored_at_reset = stored;
        }
    }

    /// The energy ledger since the last reset, with stored energies
    /// evaluated from the present state (allocates; not for the hot loop).
    pub fn energy_ledger(&self) -> EnergyLedger {
        let actuators = self
            .actuators
            .iter()
            .map(|a| ActuatorEnergy {
                stored_change_j: a.stored_energy(&self.fluid) - a.stored_at_reset,
                ..a.energy.clone()
            })
            .collect();
        EnergyLedger::assemble(
            self.duration_s,
            self.pump_j,
            self.relief_j,
            self.pump_leakage_j,
            self.supply_stored_energy() - self.supply_stored_at_reset,
            self.saturated_s,
            self.pressure_integral,
            actuators,
        )
    }

    /// Advances pressures, spools and pump by `dt_s` while piston `i` moves
    /// from `positions_m\[i\]` at constant `velocities_m_s\[i\]` (positive =
    /// extension). Fills `forces_n\[i\]` with the pin force
    /// `A_A p_A - A_B p_B - F_fr` \[N\] to apply over the next mechanical
    /// step: by default the end-of-step value, or the time mean over the
    /// step (see [`ForceOutput`]); both are in [`Circuit::actuator_state`].
    /// No allocation.
    ///
    /// Panics if a slice length differs from [`Circuit::len`] or if `dt_s`
    /// is not finite and > 0 (programming errors, not input errors).
    pub fn advance(
        &mut self,
        dt_s: f64,
        positions_m: &[f64],
        velocities_m_s: &[f64],
        forces_n: &mut [f64],
    ) {
        self.advance_with(dt_s, positions_m, velocities_m_s, velocities_m_s, forces_n);
    }

    /// [`Circuit::advance`] with the chambers displaced at
    /// `displacement_m_s\[i\]` over the step while the seal friction sees
    /// `velocities_m_s\[i\]`. The twin's staggered coupling passes the
    /// interval speed MuJoCo integrated in both; the predicted coupling the
    /// speed it extrapolates for the chambers (docs/hydraulics.md, "Coupling
    /// to MuJoCo"). With both slices equal this is `advance`.
    pub fn advance_with(
        &mut self,
        dt_s: f64,
        positions_m: &[f64],
        velocities_m_s: &[f64],
        displacement_m_s: &[f64],
        forces_n: &mut [f64],
    ) {
        let n = self.actuators.len();
        assert!(
            positions_m.len() == n
                && velocities_m_s.len() == n
                && displacement_m_s.len() == n
                && forces_n.len() == n,
            "advance: slices must have one entry per actuator ({n})"
        );
        assert!(dt_s.is_finite() && dt_s > 0.0, "advance: dt_s = {dt_s}");
        let n_sub = ((dt_s / self.max_substep_s) * (1.0 - 1e-12))
            .ceil()
            .max(1.0) as usize;
        let h = dt_s / n_sub as f64;
        if h != self.step_cache_s {
            self.step_cache_s = h;
            for a in &mut self.actuators {
                a.spool_dynamics.prepare(h);
            }
            if let Supply::Pump(pump) = &mut self.supply {
                pump.swivel_loop.prepare(h);
            }
        }
        for (i, a) in self.actuators.iter_mut().enumerate() {
            a.x_start = positions_m[i];
            a.v = velocities_m_s[i];
            a.v_disp = displacement_m_s[i];
            a.stribeck_factor = a.friction.stribeck_factor(a.v);
            a.force_sum = 0.0;
            let w = a.valve.hysteresis_fraction;
            for port in &mut a.ports {
                let held = play(port.u_held, port.u, w);
                if held.to_bits() != port.u_held.to_bits() {
                    port.u_held = held;
                    port.s_set = a.valve.spool_setpoint(held);
                    port.meter_in_open = a.valve.commanded_meter_in_opening(held);
                }
            }
        }
        for k in 0..n_sub {
            self.substep(h, k);
        }
        for (i, a) in self.actuators.iter_mut().enumerate() {
            a.x_m = a.x_start + a.v_disp * dt_s;
            a.force_mean = a.force_sum / n_sub as f64;
            forces_n[i] = match self.force_output {
                ForceOutput::End => a.force_end,
                ForceOutput::Mean => a.force_mean,
            };
        }
        self.duration_s += dt_s;
    }

    /// Supervisory layer of the pump (see supply.rs): pressure set point,
    /// demanded flow, flow set point and the sharing factor.
    fn supervise(&mut self) {
        let Supply::Pump(pump) = &mut self.supply else {
            return;
        };
        let mut p_ls: Option<f64> = None;
        for a in &self.actuators {
            for port in &a.ports {
                if port.meter_in_open > 0.0 {
                    p_ls = Some(p_ls.map_or(port.p, |m: f64| m.max(port.p)));
                }
            }
        }
        let target = pump.params.target_pressure(p_ls);
        let mut demand = 0.0;
        for a in &self.actuators {
            for port in &a.ports {
                let open = port.meter_in_open;
                if open > 0.0 {
                    let dp = (target - port.p).max(0.0);
                    demand += super::valve::orifice_flow(a.k_v * open, dp, a.p_cr).0;
                }
            }
        }
        let available = pump.q_max - pump.params.leakage_m3_per_s_pa * pump.p.max(0.0);
        pump.share = if demand > available && demand > 0.0 {
            (available / demand).clamp(0.0, 1.0)
        } else {
            1.0
        };
        pump.target = target;
        pump.demand = demand;
        pump.flow_setpoint = pump.params.flow_setpoint(demand, pump.p);
    }

    /// One linearly implicit pressure sub-step `k` of length `h`.
    fn substep(&mut self, h: f64, k: usize) {
        self.supervise();
        let share = match &self.supply {
            Supply::Pump(pump) => pump.share,
            Supply::Constant { .. } => 1.0,
        };
        let fluid = &self.fluid;
        let p_t = self.p_tank;
        let lin = self.linearisation;

        // Valve electronics and spools: the edges use the end-of-sub-step
        // openings.
        for a in &mut self.actuators {
            let lap = a.valve.overlap_fraction;
            for port in &mut a.ports {
                let mut s_set = port.s_set;
                if share < 1.0 && s_set > lap {
                    s_set = lap + share * (s_set - lap);
                }
                a.spool_dynamics.step(&mut port.spool, s_set);
            }
        }

        // Supply pressure and, for the pump, its swivel angle (explicit).
        let p_s = match &mut self.supply {
            Supply::Constant { p, .. } => *p,
            Supply::Pump(pump) => {
                let c_l = pump.params.leakage_m3_per_s_pa;
                let q_pc = pump.q_draw
                    + c_l * pump.p.max(0.0)
                    + (pump.target - pump.p) * pump.q_max / pump.params.pressure_band_pa;
                let cmd = q_pc.min(pump.flow_setpoint) / pump.q_max;
                pump.alpha = pump.swivel_loop.step(pump.alpha, cmd);
                if pump.share < 1.0 {
                    self.saturated_s += h;
                }
                pump.p
            }
        };
        let has_node = matches!(self.supply, Supply::Pump(_));

        // Assemble each actuator's block and eliminate it onto the supply.
        let t0 = k as f64 * h;
        let inv_h = 1.0 / h;
        let mut sum_q_in = 0.0; // sum of meter-in flows at p_n
        let mut sum_k_in = 0.0; // sum of their slopes
        let mut schur = 0.0; // sum r . yc
        let mut rhs_corr = 0.0; // sum r . yb
        for a in &mut self.actuators {
            let x0 = a.x_start + a.v_disp * t0;
            let x1 = a.x_start + a.v_disp * (t0 + h);
            // Where the last advance ended (the volume jump below).
            let old = if k == 0 {
                a.volumes_m3(a.x_m)
            } else {
                (0.0, 0.0)
            };
            let vol0 = a.volumes_m3(x0);
            let vol1 = a.volumes_m3(x1);
            a.vol1 = [vol1.0, vol1.1];
            a.dvol = [vol1.0 - vol0.0, vol1.1 - vol0.1];
            let pv = &a.ports_params;
            for (j, port) in a.ports.iter_mut().enumerate() {
                let state = fluid.state(port.p);
                port.beta = state.beta_pa;
                port.dbeta = state.dbeta_dp;
                port.g0 = state.energy_density_j_m3;
                if k == 0 {
                    // Volume jump between calls (the caller's position
                    // differs from where the last advance ended) at
                    // unchanged pressure: book its compression energy.
                    let old = if j == 0 { old.0 } else { old.1 };
                    let new = if j == 0 { vol0.0 } else { vol0.1 };
                    a.energy.transport_j += port.g0 * (new - old);
                }
                let s = port.spool.position;
                let opening = a.valve.opening(s) * s.signum();
                let (a_in, a_out) = edge_openings(opening, a.leak_fraction);
                let (q_in, k_in) = orifice_flow_linearised(a.k_v * a_in, p_s - port.p, a.p_cr, lin);
                let (q_out, k_out) =
                    orifice_flow_linearised(a.k_v * a_out, port.p - p_t, a.p_cr, lin);
                port.q_in = q_in;
                port.k_in = k_in;
                port.q_out = q_out;
                port.k_out = k_out;
                // Port relief (linear above cracking) and make-up check.
                let over = port.p - pv.relief_cracking_pa;
                (port.q_pr, port.k_pr) = if over > 0.0 {
                    (a.k_relief * over, a.k_relief)
                } else {
                    (0.0, 0.0)
                };
                let under = p_t - pv.makeup_opening_pa - port.p;
                (port.q_mu, port.k_mu) = if under > 0.0 && a.k_makeup > 0.0 {
                    orifice_flow_linearised(a.k_makeup, under, a.p_cr, lin)
                } else {
                    (0.0, 0.0)
                };
            }
            let [pa, pb] = &a.ports;
            let c = a.leak_c;
            let q_leak = c * (pa.p - pb.p);
            let net_a = pa.q_in - pa.q_out - pa.q_pr + pa.q_mu - q_leak - a.dvol[0] * inv_h;
            let net_b = pb.q_in - pb.q_out - pb.q_pr + pb.q_mu + q_leak - a.dvol[1] * inv_h;
            let ka = pa.beta / a.vol1[0];
            let kb = pb.beta / a.vol1[1];
            // Jacobian entries \[1/s\]; beta' only where it stabilises.
            let jaa = -ka * (pa.k_in + pa.k_out + pa.k_pr + pa.k_mu + c)
                + (pa.dbeta / a.vol1[0] * net_a).min(0.0);
            let jbb = -kb * (pb.k_in + pb.k_out + pb.k_pr + pb.k_mu + c)
                + (pb.dbeta / a.vol1[1] * net_b).min(0.0);
            let jab = ka * c;
            let jba = kb * c;
            // M = I - h J_cc, and its inverse applied to b and c.
            let m00 = 1.0 - h * jaa;
            let m01 = -h * jab;
            let m10 = -h * jba;
            let m11 = 1.0 - h * jbb;
            let inv_det = 1.0 / (m00 * m11 - m01 * m10);
            let (b0, b1) = (h * ka * net_a, h * kb * net_b);
            a.yb = [
                (m11 * b0 - m01 * b1) * inv_det,
                (m00 * b1 - m10 * b0) * inv_det,
            ];
            if has_node {
                // Column: d f_chamber / d p_s = k * k_in; c = -h that.
                let (c0, c1) = (-h * ka * pa.k_in, -h * kb * pb.k_in);
                a.yc = [
                    (m11 * c0 - m01 * c1) * inv_det,
                    (m00 * c1 - m10 * c0) * inv_det,
                ];
                // Row of the supply equation without its beta_s/V_s
                // factor (applied below): d(-q_in)/dp_c = +k_in.
                schur += pa.k_in * a.yc[0] + pb.k_in * a.yc[1];
                rhs_corr += pa.k_in * a.yb[0] + pb.k_in * a.yb[1];
            } else {
                a.yc = [0.0, 0.0];
            }
            sum_q_in += pa.q_in + pb.q_in;
            sum_k_in += pa.k_in + pb.k_in;
        }

        // Supply node: scalar Schur-complement equation.
        let dp_s = match &mut self.supply {
            Supply::Constant { .. } => 0.0,
            Supply::Pump(pump) => {
                let state = fluid.state(pump.p);
                let v_s = pump.params.volume_m3;
                let ks = state.beta_pa / v_s;
                let over = pump.p - pump.params.relief_cracking_pa;
                let (q_rel, k_rel) = if over > 0.0 {
                    (pump.relief_gain * over, pump.relief_gain)
                } else {
                    (0.0, 0.0)
                };
                let c_l = pump.params.leakage_m3_per_s_pa;
                let net_s = pump.q() - sum_q_in - q_rel - c_l * pump.p;
                let jss = -ks * (sum_k_in + k_rel + c_l) + (state.dbeta_dp / v_s * net_s).min(0.0);
                // Row entries r_c = -h * ks * k_in (factor ks*h applied here).
                let s = 1.0 - h * jss - (-h * ks) * schur;
                let rhs = h * ks * net_s - (-h * ks) * rhs_corr;
                let dp = rhs / s;
                pump.q_relief = q_rel + k_rel * dp;
                dp
            }
        };
        let p_s1 = p_s + dp_s;

        // Back-substitute, book the ledger, clamp, friction, forces. Powers
        // use the mid-sub-step pressures (p_n + p_n+1)/2 with the flows the
        // update used: every edge's loss then cancels exactly against its
        // two nodes, and each node's `p_mid V dp / beta_n` matches its stored
        // energy change to second order (with `p_n+1` it was first order:
        // the backward-Euler dissipation `V dp^2 / (2 beta)` per sub-step).
        let p_s_mid = 0.5 * (p_s + p_s1);
        let mut sum_q_in_lin = 0.0;
        for a in &mut self.actuators {
            let dp = [a.yb[0] - a.yc[0] * dp_s, a.yb[1] - a.yc[1] * dp_s];
            let p1 = [a.ports[0].p + dp[0], a.ports[1].p + dp[1]];
            let pm = [a.ports[0].p + 0.5 * dp[0], a.ports[1].p + 0.5 * dp[1]];
            let q_leak = a.leak_c * (p1[0] - p1[1]);
            a.q_leak = q_leak;
            let e = &mut a.energy;
            e.leakage_j += (pm[0] - pm[1]) * q_leak * h;
            e.hydraulic_work_j += pm[0] * a.dvol[0] + pm[1] * a.dvol[1];
            for j in 0..2 {
                let port = &mut a.ports[j];
                port.q_in_lin = port.q_in + port.k_in * (dp_s - dp[j]);
                port.q_out_lin = port.q_out + port.k_out * dp[j];
                port.q_pr_lin = port.q_pr + port.k_pr * dp[j];
                port.q_mu_lin = port.q_mu - port.k_mu * dp[j];
                sum_q_in_lin += port.q_in_lin;
                let throttle_in = (p_s_mid - pm[j]) * port.q_in_lin * h;
                let throttle_out = (pm[j] - p_t) * port.q_out_lin * h;
                if j == 0 {
                    e.throttle_a_in_j += throttle_in;
                    e.throttle_a_out_j += throttle_out;
                } else {
                    e.throttle_b_in_j += throttle_in;
                    e.throttle_b_out_j += throttle_out;
                }
                e.port_relief_j += (pm[j] - p_t) * port.q_pr_lin * h;
                e.makeup_j += (p_t - pm[j]) * port.q_mu_lin * h;
                e.port_relief_volume_m3[j] += port.q_pr_lin * h;
                e.makeup_volume_m3[j] += port.q_mu_lin * h;
                e.return_line_j += p_t * (port.q_out_lin + port.q_pr_lin - port.q_mu_lin) * h;
                e.transport_j += port.g0 * a.dvol[j];
                let mut p_new = p1[j];
                if p_new.is_nan() || p_new <= P_FLOOR {
                    // Cavitation: the chamber cannot go below the vapour
                    // floor; the energy the update put below it is lost.
                    if p_new.is_finite() {
                        e.cavitation_j += a.vol1[j]
                            * (fluid.energy_density(p_new) - fluid.energy_density(P_FLOOR));
                    }
                    p_new = P_FLOOR;
                }
                port.p = p_new;
            }
            let (pa, pb) = (a.ports[0].p, a.ports[1].p);
            // perf: g = F_c(p) * factor(v), the factor once per advance.
            let g = a.friction.coulomb_level(pa, pb) * a.stribeck_factor;
            a.fric.advance(&a.friction, a.v, h, g);
            let friction = a.fric.force_n;
            e.friction_j += friction * a.v * h;
            a.force_end = a.area_a * pa - a.area_b * pb - friction;
            a.force_sum += a.force_end;
        }

        match &mut self.supply {
            Supply::Constant {
                p,
                q_drawn,
                q_relief,
            } => {
                // Net back-flow into the source leaves over its main relief.
                *q_drawn = sum_q_in_lin;
                *q_relief = (-sum_q_in_lin).max(0.0);
                self.pump_j += *p * sum_q_in_lin.max(0.0) * h;
                self.relief_j += *p * *q_relief * h;
                self.pressure_integral += *p * h;
            }
            Supply::Pump(pump) => {
                self.pump_j += p_s_mid * pump.q() * h;
                self.relief_j += p_s_mid * pump.q_relief * h;
                self.pump_leakage_j += p_s_mid * pump.params.leakage_m3_per_s_pa * p_s1 * h;
                pump.q_draw = sum_q_in_lin;
                pump.p = if p_s1 > P_FLOOR { p_s1 } else { P_FLOOR };
                self.pressure_integral += pump.p * h;
            }
        }
    }
}
