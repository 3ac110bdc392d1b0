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
use crate::mujoco::{Data, MjError};

/// One cylinder's linearisation this step.
#[derive(Debug, Clone, Copy, Default)]
pub struct Linearised {
    /// Pressure force `A_A p_A - A_B p_B` [N] over the step.
    pub pressure_n: f64,
    /// Actuator force put on the tendon [N]: pressure force minus friction
    /// plus the explicit damping given back.
    pub ctrl_n: f64,
    /// Piston speed at t [m/s].
    pub v_m_s: f64,
}

/// The dampings MuJoCo holds now, and each cylinder's linearisation.
#[derive(Debug, Clone)]
pub struct FrictionLinearisation {
    /// The MJCF's own joint damping (pin friction) per dof [N m s/rad].
    base_damping: Vec<f64>,
    /// The damping set in the model per dof (used by the next `mj_step1`,
    /// and implicitly by this step's `mj_step2`).
    set_damping: Vec<f64>,
    /// The damping the last `mj_step1` applied explicitly per dof.
    explicit_damping: Vec<f64>,
    pub joints: Vec<Linearised>,
}

impl FrictionLinearisation {
    pub fn new(base_damping: Vec<f64>, joints: usize) -> Self {
        FrictionLinearisation {
            set_damping: base_damping.clone(),
            explicit_damping: base_damping.clone(),
            base_damping,
            joints: vec![Linearised::default(); joints],
        }
    }

    /// The MJCF's pin damping of `dof` [N m s/rad].
    pub fn base_damping(&self, dof: usize) -> f64 {
        self.base_damping[dof]
    }

    /// The dampings of `dof` in this step [N m s/rad]: explicit (what
    /// `mj_step1` applied, `-c qd_n`) and implicit (what `mj_step2`
    /// integrates, `-c (qd_n+1 - qd_n)`).
    pub fn damping(&self, dof: usize) -> (f64, f64) {
        (self.explicit_damping[dof], self.set_damping[dof])
    }

    /// Linearise cylinder `j` (state `st` after the hydraulic step, pin
    /// force `force_n` from the circuit, piston speed `v` at t) on `dof`
    /// with moment arm `moment` = dL/dq through the chain [m/rad], set the dof's damping and return the actuator
    /// force to apply [N]. `qd` is the dof's velocity at t [rad/s].
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &mut self,
        data: &mut Data<'static>,
        j: usize,
        st: &ActuatorState,
        force_n: f64,
        v: f64,
        dof: usize,
        moment: f64,
    ) -> Result<f64, MjError> {
        // friction: the LuGre seal's slope dF/dv (bristle state held), as
        // the circuit computed it with the friction force.
        let slope = st.friction_slope_n_s_per_m;
        let slope = if slope.is_finite() {
            slope.max(0.0)
        } else {
            0.0
        };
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
        self.explicit_damping[dof] = self.set_damping[dof];
        self.set_damping[dof] = c_n;
        let ctrl = force_n + give_back;
        self.joints[j] = Linearised {
            pressure_n: force_n + st.friction_n,
            ctrl_n: ctrl,
            v_m_s: v,
        };
        Ok(ctrl)
    }
}
