//! The mechanical energy ledger on the MuJoCo side [J]: cylinder pressure
//! work = friction + change of kinetic and potential energy + external work
//! + pin damping + end-stop work - payload energy brought in.
//!
//! Each step's terms use the step-mean velocity (v_n + v_n+1)/2, which makes
//! the kinetic energy change of the discrete update exact.

use super::friction::Linearised;
use super::metrics::MechanicalMetrics;

#[derive(Debug, Clone, Default)]
pub struct MechLedger {
    /// Pressure-force work on the pins, with MuJoCo's pin velocities.
    pub pressure_work: f64,
    /// Cylinder friction work as MuJoCo applied it (implicit slope).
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
    /// end (`qvel_prev`, `qvel`), pin damping `base_damping`, constraint and
    /// applied forces; per cylinder its linearisation and its dof. Err with
    /// the dof whose velocity is not finite.
    #[allow(clippy::too_many_arguments)]
    pub fn add_step(
        &mut self,
        dt: f64,
        qvel_prev: &[f64],
        qvel: &[f64],
        base_damping: impl Fn(usize) -> f64,
        qfrc_constraint: &[f64],
        qfrc_applied: &[f64],
        cylinders: &[Linearised],
        cylinder_dof: impl Fn(usize) -> usize,
    ) -> Result<(), usize> {
        let mut applied = 0.0;
        for k in 0..qvel.len() {
            let v = 0.5 * (qvel[k] + qvel_prev[k]);
            if !v.is_finite() {
                return Err(k);
            }
            // Pin friction: the MJCF damping, applied implicitly (v_n+1).
            self.damping_loss += base_damping(k) * qvel[k] * v * dt;
            self.end_stop_work += qfrc_constraint[k] * v * dt;
            applied += qfrc_applied[k] * v * dt;
        }
        // Work done BY the arm on the environment is minus the work the
        // soil force does on the arm.
        self.external_work -= applied;
        for (j, c) in cylinders.iter().enumerate() {
            let (vn, vn1) = (c.v_m_s, c.moment_m * qvel[cylinder_dof(j)]);
            let vmid = 0.5 * (vn + vn1);
            self.pressure_work += c.pressure_n * vmid * dt;
            self.friction_loss += (c.friction_n + c.slope_n_s_m * (vn1 - vn)) * vmid * dt;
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
