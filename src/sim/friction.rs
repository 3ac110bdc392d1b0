//! Cylinder friction into MuJoCo, linearised about this step's velocity.
//!
//! Friction is stiff near standstill (slope ~ r F_c / v_t), so explicit
//! coupling would be unstable at the physics step. Its slope `s = dF/dv`
//! goes in as extra dof damping `c_n = c_pin + s m^2` (m = dL/dq), which
//! MuJoCo's Euler integrates implicitly, and the actuator force carries the
//! rest, so that overall the pin sees `F_fr(v_n) + s (v_n+1 - v_n)`
//! (`docs/hydraulics.md`).
//!
//! MuJoCo's damping has two parts within one step: `mj_step1` computes the
//! explicit passive force `-c v_n` with the damping in the model *then*,
//! which is the previous step's `c_n-1`; `mj_step2` adds the implicit part
//! `-c_n (qd_n+1 - qd_n)` with the damping set in between. The actuator
//! force therefore adds back `(c_n-1 - c_pin) qd_n / m` (what was really
//! applied), not `s_n v_n`: the difference `(c_n - c_n-1) qd_n` would
//! otherwise be a force that no ledger books.

use crate::hydraulics::ActuatorState;
use crate::hydraulics::FrictionParams;
use crate::mujoco::{Data, MjError};

/// Velocity step of the central difference for the friction slope [m/s].
const DV_M_S: f64 = 1e-5;

/// One cylinder's linearisation this step.
#[derive(Debug, Clone, Copy, Default)]
pub struct Linearised {
    /// Pressure force `A_A p_A - A_B p_B` [N] over the step.
    pub pressure_n: f64,
    /// Friction force at v_n [N].
    pub friction_n: f64,
    /// Friction slope dF/dv >= 0 [N s/m].
    pub slope_n_s_m: f64,
    /// Moment arm dL/dq [m/rad].
    pub moment_m: f64,
    /// Piston speed at t [m/s].
    pub v_m_s: f64,
}

/// The dampings MuJoCo holds now, and each cylinder's linearisation.
#[derive(Debug, Clone)]
pub struct FrictionLinearisation {
    /// The MJCF's own joint damping (pin friction) per dof [N m s/rad].
    base_damping: Vec<f64>,
    /// The damping set in the model per dof (used by the next `mj_step1`).
    set_damping: Vec<f64>,
    pub joints: Vec<Linearised>,
}

impl FrictionLinearisation {
    pub fn new(base_damping: Vec<f64>, joints: usize) -> Self {
        FrictionLinearisation {
            set_damping: base_damping.clone(),
            base_damping,
            joints: vec![Linearised::default(); joints],
        }
    }

    /// The MJCF's pin damping of `dof` [N m s/rad].
    pub fn base_damping(&self, dof: usize) -> f64 {
        self.base_damping[dof]
    }

    /// Linearise cylinder `j` (state `st` after the hydraulic step, pin
    /// force `force_n` from the circuit, piston speed `v` at t) on `dof`
    /// with tendon `tendon`, set the dof's damping and return the actuator
    /// force to apply [N]. `qd` is the dof's velocity at t [rad/s].
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &mut self,
        data: &mut Data<'static>,
        j: usize,
        friction: &FrictionParams,
        st: &ActuatorState,
        force_n: f64,
        v: f64,
        dof: usize,
        tendon: usize,
    ) -> Result<f64, MjError> {
        let slope = (friction.force(v + DV_M_S, st.p_a_pa, st.p_b_pa)
            - friction.force(v - DV_M_S, st.p_a_pa, st.p_b_pa))
            / (2.0 * DV_M_S);
        let slope = if slope.is_finite() {
            slope.max(0.0)
        } else {
            0.0
        };
        let moment = data.ten_moment_dof(tendon, dof);
        let qd = data.qvel()[dof];
        // What mj_step1 applied explicitly beyond the pin damping, -(c_n-1 - c_pin) qd_n,
        // is given back along the pin (moment m): +(c_n-1 - c_pin) qd_n / m.
        let explicit_extra = self.set_damping[dof] - self.base_damping[dof];
        let give_back = if moment.abs() > 1e-9 {
            explicit_extra * qd / moment
        } else {
            0.0
        };
        let c_n = self.base_damping[dof] + slope * moment * moment;
        data.set_dof_damping(dof, c_n)?;
        self.set_damping[dof] = c_n;
        self.joints[j] = Linearised {
            pressure_n: force_n + st.friction_n,
            friction_n: st.friction_n,
            slope_n_s_m: slope,
            moment_m: moment,
            v_m_s: v,
        };
        Ok(force_n + give_back)
    }
}
