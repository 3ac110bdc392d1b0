//! The mechanical energy ledger on the MuJoCo side [J]: cylinder pressure
//! work = friction + change of kinetic and potential energy + external work
//! + pin damping + end-stop work - payload energy brought in.
//!
//! Each step books every generalized force MuJoCo applied with the step's
//! mean dof velocity (qd_n + qd_n+1)/2, which makes the kinetic energy
//! change of the discrete update exact: a cylinder's forces through its
//! tendon's Jacobian at t_n (the pin speed J qd), the dampings as MuJoCo's
//! Euler applies them, `-c_n-1 qd_n - c_n (qd_n+1 - qd_n)`.

use super::friction::{FrictionLinearisation, Linearised};
use super::metrics::MechanicalMetrics;

#[derive(Debug, Clone, Default)]
pub struct MechLedger {
    /// Pressure-force work on the pins, with MuJoCo's pin velocities.
    pub pressure_work: f64,
    /// Cylinder friction work as MuJoCo applied it (explicit part through
    /// the tendon, implicit slope as dof damping).
    pub friction_loss: f64,
    pub damping_loss: f64,
    pub end_stop_work: f64,
    pub external_work: f64,
    pub payload_energy: f64,
    /// Potential and kinetic energy at the start [J].
    pub e_start: [f64; 2],
}

impl MechLedger {
    pub fn new(e_start: [f64; 2]) -> Self {
        MechLedger {
            e_start,
            ..MechLedger::default()
        }
    }

    /// Book one step of length `dt`: per dof, velocities at the start and
    /// end (`qvel_prev`, `qvel`), the dampings MuJoCo held (`damping`),
    /// constraint and applied forces; per cylinder its linearisation
    /// (`cylinders`, with the pin speed at the start) and its pin speed at
    /// the step's end through the same Jacobian (`v_end`). Err with the dof
    /// whose velocity is not finite.
    #[allow(clippy::too_many_arguments)]
    pub fn add_step(
        &mut self,
        dt: f64,
        qvel_prev: &[f64],
        qvel: &[f64],
        damping: &FrictionLinearisation,
        qfrc_constraint: &[f64],
        qfrc_applied: &[f64],
        cylinders: &[Linearised],
        v_end: impl Fn(usize) -> f64,
    ) -> Result<(), usize> {
        let mut applied = 0.0;
        for k in 0..qvel.len() {
            let v = 0.5 * (qvel[k] + qvel_prev[k]);
            if !v.is_finite() {
                return Err(k);
            }
            // Pin friction: the MJCF damping, applied implicitly (v_n+1).
            let c_pin = damping.base_damping(k);
            self.damping_loss += c_pin * qvel[k] * v * dt;
            // The seals' slope on top of it (friction.rs): explicit at
            // the last mj_step1's level, implicit at this step's.
            let (c_exp, c_imp) = damping.damping(k);
            self.friction_loss += ((c_exp - c_pin) * qvel_prev[k]
                + (c_imp - c_pin) * (qvel[k] - qvel_prev[k]))
                * v
                * dt;
            self.end_stop_work += qfrc_constraint[k] * v * dt;
            applied += qfrc_applied[k] * v * dt;
        }
        // Work done BY the arm on the environment is minus the work the
        // soil force does on the arm.
        self.external_work -= applied;
        for (j, c) in cylinders.iter().enumerate() {
            let vmid = 0.5 * (c.v_m_s + v_end(j));
            self.pressure_work += c.pressure_n * vmid * dt;
            // What the tendon carried besides the pressure force: the
            // friction (and the explicit damping given back).
            self.friction_loss += (c.pressure_n - c.ctrl_n) * vmid * dt;
        }
        Ok(())
    }

    /// The ledger's metrics, with the energies `e_end` [potential, kinetic]
    /// now and the hydraulic ledger's work on the pistons.
    pub fn metrics(&self, e_end: [f64; 2], hydraulic_work_j: f64) -> MechanicalMetrics {
        let e0 = self.e_start;
        let mech = MechanicalMetrics {
            cylinder_work_j: self.pressure_work,
            friction_loss_j: self.friction_loss,
            kinetic_change_j: e_end[1] - e0[1],
            potential_change_j: e_end[0] - e0[0],
            external_work_j: self.external_work,
            joint_damping_loss_j: self.damping_loss,
            end_stop_work_j: -self.end_stop_work,
            payload_energy_j: self.payload_energy,
            hydraulic_work_j,
            coupling_error: (hydraulic_work_j - self.pressure_work)
                / hydraulic_work_j
                    .abs()
                    .max(self.pressure_work.abs())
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
        MechanicalMetrics {
            balance_error: residual / scale,
            ..mech
        }
    }
}
