//! A 1-DOF test rig: actuator 0 of a [`Circuit`] drives a point mass `m`
//! \[kg\] against a constant external force `F_ext` \[N\] (positive = in the
//! extending direction, e.g. `-m g` for a mass hanging on a vertical
//! cylinder).
//!
//! Step `h` (semi-implicit Euler, the same pattern as MuJoCo's
//! `mj_step1` -> hydraulics -> `mj_step2`):
//!
//! 1. `circuit.advance(h, x_n, v_n)` with the held velocity `v_n`;
//! 2. `v_n+1 = v_n + h (F + F_ext) / m`, `F` the pin force `advance`
//!    returns (end-of-step by default, see
//!    [`ForceOutput`](super::ForceOutput));
//! 3. `x_n+1 = x_n + h v_n+1`, then the end stops: a hard, inelastic clamp
//!    to `[0, stroke]` (velocity into the stop set to zero).
//!
//! Other actuators of the circuit, if any, are held still where they are.

use super::circuit::Circuit;

/// Point mass on actuator 0.
#[derive(Debug, Clone)]
pub struct Rig {
    pub circuit: Circuit,
    /// Moving mass \[kg\].
    pub mass_kg: f64,
    /// Constant external force on the mass \[N\], + = extending direction.
    pub external_force_n: f64,
    /// Piston position \[m\] and velocity \[m/s\].
    pub x_m: f64,
    pub v_m_s: f64,
    /// Time \[s\].
    pub t_s: f64,
    /// Force applied in the last step \[N\].
    pub last_force_n: f64,
    /// Work of the external force `int F_ext v dt` \[J\] (v_n+1, the velocity
    /// the position update uses).
    pub external_work_j: f64,
    stroke_m: f64,
    positions: Vec<f64>,
    velocities: Vec<f64>,
    forces: Vec<f64>,
}

impl Rig {
    /// Places the piston at `x0_m` at rest (sets the circuit's position and
    /// resets its ledger).
    pub fn new(mut circuit: Circuit, mass_kg: f64, external_force_n: f64, x0_m: f64) -> Self {
        assert!(mass_kg > 0.0, "rig mass must be > 0");
        circuit.set_position(0, x0_m);
        let n = circuit.len();
        let positions = (0..n)
            .map(|i| circuit.actuator_state(i).position_m)
            .collect();
        Self {
            stroke_m: circuit.cylinder(0).stroke_m,
            circuit,
            mass_kg,
            external_force_n,
            x_m: x0_m,
            v_m_s: 0.0,
            t_s: 0.0,
            last_force_n: 0.0,
            external_work_j: 0.0,
            positions,
            velocities: vec![0.0; n],
            forces: vec![0.0; n],
        }
    }

    /// One step of length `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        self.positions[0] = self.x_m;
        self.velocities[0] = self.v_m_s;
        self.circuit
            .advance(dt_s, &self.positions, &self.velocities, &mut self.forces);
        let force = self.forces[0];
        self.last_force_n = force;
        self.v_m_s += dt_s * (force + self.external_force_n) / self.mass_kg;
        self.x_m += dt_s * self.v_m_s;
        if self.x_m <= 0.0 {
            self.x_m = 0.0;
            self.v_m_s = self.v_m_s.max(0.0);
        } else if self.x_m >= self.stroke_m {
            self.x_m = self.stroke_m;
            self.v_m_s = self.v_m_s.min(0.0);
        }
        self.external_work_j += self.external_force_n * self.v_m_s * dt_s;
        self.t_s += dt_s;
    }

    /// Runs until `t_end_s` in steps of `dt_s`, calling `before_step` (to
    /// set commands, record samples) before every step.
    pub fn run_until(&mut self, t_end_s: f64, dt_s: f64, mut before_step: impl FnMut(&mut Rig)) {
        while self.t_s < t_end_s - 0.5 * dt_s {
            before_step(self);
            self.step(dt_s);
        }
    }
}
