//! [`Data`]: simulation state bound to one model, stepping with MuJoCo's
//! errors and warnings turned into `Err`; [`Pose`]: a copy of the state that
//! moves between models of the same layout (lean physics -> full pictures)
//! and threads (the render worker).

use super::error::{
    check_id, guarded, install_handlers, take_warning_messages, MjError, WARNING_NAMES,
};
use super::ffi;
use super::model::Model;
use std::ptr::NonNull;

/// The model a [`Data`] runs: shared (read-only, e.g. across sweep
/// workers) or a private copy the data may change (payload mass, damping).
enum ModelRef<'m> {
    Shared(&'m Model),
    Private(Box<Model>),
}

/// Simulation state bound to one model.
pub struct Data<'m> {
    model: ModelRef<'m>,
    ptr: NonNull<ffi::mjData>,
    /// Scratch data for `mj_setConst` (it overwrites the state it runs on);
    /// made on the first mass change.
    scratch: Option<NonNull<ffi::mjData>>,
    poisoned: bool,
    warnings_seen: [i32; ffi::mjNWARNING as usize],
    /// Contact gating (private models only): see [`ContactGate`].
    gate: Option<ContactGate>,
}

// SAFETY: mjData is plain memory owned by this value; it is only touched
// through &self/&mut self, so moving it to another thread is fine. A shared
// model is Sync.
unsafe impl Send for Data<'_> {}

impl Drop for Data<'_> {
    fn drop(&mut self) {
        // SAFETY: created by mj_makeData, deleted exactly once, before the
        // (possibly private) model they belong to.
        unsafe {
            if let Some(s) = self.scratch.take() {
                ffi::mj_deleteData(s.as_ptr());
            }
            ffi::mj_deleteData(self.ptr.as_ptr());
        }
    }
}

/// A copy of the state that fixes a picture or a restart: time, positions,
/// velocities, actuator activations and mocap poses. Plain data: it can be
/// sent to another thread and set on any [`Data`] of a model with the same
/// state layout ([`Model::check_same_state_layout`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// Simulated time [s].
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub act: Vec<f64>,
    /// Mocap body positions [m], nmocap x 3.
    pub mocap_pos: Vec<f64>,
    /// Mocap body orientations (w, x, y, z), nmocap x 4.
    pub mocap_quat: Vec<f64>,
}

/// Size-preserving option setters on a [`Data`]'s private model (what
/// `private_model_mut` hands out instead of `&mut Model`, which would let a
/// caller swap in a model of other sizes under the data).
/// The handle holds the data's exclusive borrow, so nothing else reads
/// the model while it changes; its methods take `&self` so that several
/// options can be set through one handle.
pub struct PrivateModel<'d> {
    ptr: NonNull<ffi::mjModel>,
    _borrow: std::marker::PhantomData<&'d mut Model>,
}

impl PrivateModel<'_> {
    fn opt(&self) -> *mut ffi::mjOption {
        // SAFETY: the pointer is the private model's, exclusively borrowed
        // for the handle's lifetime; only `opt` is touched (no size).
        unsafe { std::ptr::addr_of_mut!((*self.ptr.as_ptr()).opt) }
    }
    /// Physics step [s].
    pub fn set_timestep(&self, dt: f64) {
        // SAFETY: see opt().
        unsafe { (*self.opt()).timestep = dt };
    }
    /// Turn MuJoCo's potential/kinetic energy computation on or off.
    pub fn set_energy_enabled(&self, on: bool) {
        let flag = ffi::mjENBL_ENERGY as i32;
        // SAFETY: see opt().
        unsafe {
            let o = &mut *self.opt();
            o.enableflags = if on {
                o.enableflags | flag
            } else {
                o.enableflags & !flag
            };
        }
    }
    /// Turn contact constraints on or off.
    pub fn set_contacts_enabled(&self, on: bool) {
        let flag = ffi::mjDSBL_CONTACT as i32;
        // SAFETY: see opt().
        unsafe {
            let o = &mut *self.opt();
            o.disableflags = if on {
                o.disableflags & !flag
            } else {
                o.disableflags | flag
            };
        }
    }
}

fn make_data(model: &Model) -> Result<NonNull<ffi::mjData>, MjError> {
    // SAFETY: valid model.
    let raw = guarded(|| unsafe { ffi::mj_makeData(model.as_ptr()) })?;
    NonNull::new(raw).ok_or_else(|| MjError::Fatal("mj_makeData failed".into()))
}

impl<'m> Data<'m> {
    /// Data on a shared model (its options and masses stay as loaded).
    pub fn new(model: &'m Model) -> Result<Data<'m>, MjError> {
        install_handlers();
        Ok(Data {
            model: ModelRef::Shared(model),
            ptr: make_data(model)?,
            scratch: None,
            poisoned: false,
            warnings_seen: [0; ffi::mjNWARNING as usize],
            gate: None,
        })
    }

    /// Data on a private copy of `model` (`mj_copyModel`), so that the
    /// setters below may change it without touching anyone else's model.
    pub fn with_private_model(model: &Model) -> Result<Data<'static>, MjError> {
        install_handlers();
        let copy = Box::new(model.try_clone()?);
        let ptr = make_data(&copy)?;
        let gate = ContactGate::new(&copy);
        Ok(Data {
            model: ModelRef::Private(copy),
            ptr,
            scratch: None,
            poisoned: false,
            warnings_seen: [0; ffi::mjNWARNING as usize],
            gate,
        })
    }

    pub fn model(&self) -> &Model {
        match &self.model {
            ModelRef::Shared(m) => m,
            ModelRef::Private(m) => m,
        }
    }

    fn private(&mut self, what: &'static str) -> Result<&mut Model, MjError> {
        match &mut self.model {
            ModelRef::Private(m) => Ok(m),
            ModelRef::Shared(_) => Err(MjError::SharedModel(what)),
        }
    }

    /// Size-preserving option setters on the private model copy (timestep,
    /// energy and contact flags); `Err` on a shared model.
    pub fn private_model_mut(&mut self) -> Result<PrivateModel<'_>, MjError> {
        let model = self.private("private_model_mut")?;
        Ok(PrivateModel {
            ptr: model.ptr,
            _borrow: std::marker::PhantomData,
        })
    }

    /// Physics step [s] of this run (private model).
    pub fn set_timestep(&mut self, dt: f64) -> Result<(), MjError> {
        self.private("set_timestep")?.set_timestep(dt);
        Ok(())
    }
    /// MuJoCo's energy computation on or off for this run (private model).
    pub fn set_energy_enabled(&mut self, on: bool) -> Result<(), MjError> {
        self.private("set_energy_enabled")?.set_energy_enabled(on);
        Ok(())
    }
    /// Contacts on or off for this run (private model).
    pub fn set_contacts_enabled(&mut self, on: bool) -> Result<(), MjError> {
        self.private("set_contacts_enabled")?
            .set_contacts_enabled(on);
        Ok(())
    }

    /// Set the damping of `dof` [N m s/rad] on the private model. MuJoCo's
    /// Euler integrator treats dof damping implicitly, which is how the twin
    /// makes the stiff slope of cylinder friction stable.
    pub fn set_dof_damping(&mut self, dof: usize, damping: f64) -> Result<(), MjError> {
        let model = self.private("set_dof_damping")?;
        check_id("dof", dof, model.nv())?;
        // SAFETY: private model owned and mutably borrowed; dof < nv checked.
        unsafe { *model.ptr.as_mut().dof_damping.add(dof) = damping };
        Ok(())
    }

    /// Set the friction loss [N] of tendon `t` on the private model.
    pub fn set_tendon_frictionloss(
        &mut self,
        t: usize,
        frictionloss_n: f64,
    ) -> Result<(), MjError> {
        let model = self.private("set_tendon_frictionloss")?;
        check_id("tendon", t, model.ntendon())?;
        // SAFETY: as set_dof_damping; t < ntendon checked.
        unsafe { *model.ptr.as_mut().tendon_frictionloss.add(t) = frictionloss_n };
        Ok(())
    }

    /// Set the damping [N s/m] of tendon `t` on the private model.
    pub fn set_tendon_damping(&mut self, t: usize, damping_n_s_per_m: f64) -> Result<(), MjError> {
        let model = self.private("set_tendon_damping")?;
        check_id("tendon", t, model.ntendon())?;
        // SAFETY: as set_dof_damping; t < ntendon checked.
        unsafe { *model.ptr.as_mut().tendon_damping.add(t) = damping_n_s_per_m };
        Ok(())
    }

    /// Set the position of `body`'s frame in its parent's frame [m]
    /// (`body_pos`), then `mj_setConst` as in [`Data::set_body_inertial`].
    /// The kinematics follow at the next `mj_step1` / `mj_forward`. Only on
    /// a private model.
    pub fn set_body_pos(&mut self, body: usize, pos: [f64; 3]) -> Result<(), MjError> {
        if pos.iter().any(|v| !v.is_finite()) {
            return Err(MjError::Fatal(format!(
                "set_body_pos: position {pos:?} m must be finite"
            )));
        }
        {
            let model = self.private("set_body_pos")?;
            check_id("body", body, model.nbody())?;
            // SAFETY: the private model is owned by this Data and borrowed
            // mutably here; body < nbody was checked.
            unsafe {
                let m = model.ptr.as_mut();
                for (k, v) in pos.iter().enumerate() {
                    *m.body_pos.add(3 * body + k) = *v;
                }
            }
        }
        self.set_const("set_body_pos")
    }

    /// `mj_setConst` on the private model (on a scratch data, so the state
    /// of this one is untouched).
    fn set_const(&mut self, what: &'static str) -> Result<(), MjError> {
        if self.scratch.is_none() {
            self.scratch = Some(make_data(self.model())?);
        }
        let scratch = self
            .scratch
            .map(|s| s.as_ptr())
            .unwrap_or(std::ptr::null_mut());
        let ModelRef::Private(model) = &mut self.model else {
            return Err(MjError::SharedModel(what));
        };
        let m = model.ptr.as_ptr();
        // SAFETY: private model owned here, scratch data made for it; the
        // model is not borrowed elsewhere (&mut self).
        guarded(|| unsafe { ffi::mj_setConst(m, scratch) })?;
        Ok(())
    }

    /// Set the mass [kg] and principal moments of inertia [kg m^2] of
    /// `body` (its inertial frame stays), then `mj_setConst` so that every
    /// constant derived from the masses (subtree masses, `dof_M0`, the
    /// inverse weights the constraint solver scales with, `stat`) follows.
    /// Only on a private model. `mj_setConst` runs on a scratch data, so the
    /// state of this one is untouched.
    pub fn set_body_inertial(
        &mut self,
        body: usize,
        mass: f64,
        inertia: [f64; 3],
    ) -> Result<(), MjError> {
        if !(mass > 0.0 && mass.is_finite()) || inertia.iter().any(|i| !(*i > 0.0 && i.is_finite()))
        {
            return Err(MjError::Fatal(format!(
                "set_body_inertial: mass {mass} kg and inertia {inertia:?} kg m^2 must be positive and finite"
            )));
        }
        {
            let model = self.private("set_body_inertial")?;
            check_id("body", body, model.nbody())?;
            // SAFETY: the private model is owned by this Data and borrowed
            // mutably here; body < nbody was checked.
            unsafe {
                let m = model.ptr.as_mut();
                *m.body_mass.add(body) = mass;
                for (k, v) in inertia.iter().enumerate() {
                    *m.body_inertia.add(3 * body + k) = *v;
                }
            }
        }
        self.set_const("set_body_inertial")
    }

    fn raw(&self) -> &ffi::mjData {
        // SAFETY: valid while self lives.
        unsafe { self.ptr.as_ref() }
    }

    /// Call into MuJoCo on this data, then fail on any new warning.
    fn call(
        &mut self,
        f: unsafe extern "C-unwind" fn(*const ffi::mjModel, *mut ffi::mjData),
    ) -> Result<(), MjError> {
        if self.poisoned {
            return Err(MjError::Poisoned);
        }
        let (m, d) = (self.model().as_ptr(), self.ptr.as_ptr());
        // SAFETY: valid model and data, bound together at construction.
        if let Err(e) = guarded(|| unsafe { f(m, d) }) {
            self.poisoned = true;
            return Err(e);
        }
        self.check_warnings()
    }

    fn check_warnings(&mut self) -> Result<(), MjError> {
        // Allocation-free on the common path (no new warning): this runs
        // twice per twin step.
        let warnings = self.raw().warning;
        for (i, w) in warnings.iter().enumerate() {
            if w.number != self.warnings_seen[i] {
                self.warnings_seen[i] = w.number;
                let mut detail = take_warning_messages().join("; ");
                if detail.is_empty() {
                    detail = format!("warning info {}", w.lastinfo);
                }
                return Err(MjError::Warning {
                    time: self.time(),
                    kind: WARNING_NAMES[i],
                    detail,
                });
            }
        }
        Ok(())
    }

    /// Run `f` (a MuJoCo call that computes the kinematics at the current
    /// `qpos`, then collides) with contact gating: when [`ContactGate`]
    /// proves that no geom pair can come within its contact margin at this
    /// `qpos`, the contact stage is switched off for this call only (the
    /// flag is restored at once, so the model is never seen gated). MuJoCo
    /// then finds the zero contacts it would have found, without its
    /// broadphase and narrowphase: the step is bit for bit the same.
    fn call_gated(
        &mut self,
        f: unsafe extern "C-unwind" fn(*const ffi::mjModel, *mut ffi::mjData),
    ) -> Result<(), MjError> {
        let Some(mut gate) = self.gate.take() else {
            return self.call(f);
        };
        let skip = gate.enabled
            && self.model().contacts_enabled()
            && gate.no_contact_possible(self.model(), self.raw());
        let flag = ffi::mjDSBL_CONTACT as i32;
        if skip {
            if let ModelRef::Private(m) = &mut self.model {
                // SAFETY: the private model is owned by this data and
                // mutably borrowed; only an option flag changes.
                unsafe { m.ptr.as_mut() }.opt.disableflags |= flag;
            }
        }
        gate.record_kinematics_qpos(self.qpos());
        let out = self.call(f);
        if skip {
            if let ModelRef::Private(m) = &mut self.model {
                // SAFETY: as above; the flag goes back to what it was.
                unsafe { m.ptr.as_mut() }.opt.disableflags &= !flag;
            }
            gate.skipped += 1;
        }
        gate.calls += 1;
        gate.valid = out.is_ok();
        self.gate = Some(gate);
        out
    }

    /// A full step (`mj_step`).
    pub fn step(&mut self) -> Result<(), MjError> {
        self.call_gated(ffi::mj_step)
    }
    /// First half of a step: positions and velocities are computed, forces
    /// may be set before [`Data::step2`].
    pub fn step1(&mut self) -> Result<(), MjError> {
        self.call_gated(ffi::mj_step1)
    }
    /// Second half of a step: forces, accelerations and integration.
    pub fn step2(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_step2)
    }
    /// Forward dynamics without integration (`mj_forward`).
    pub fn forward(&mut self) -> Result<(), MjError> {
        self.snapshot_kinematics_qpos();
        let out = self.call(ffi::mj_forward);
        if let Some(g) = self.gate.as_mut() {
            g.valid = out.is_ok();
        }
        out
    }
    /// Kinematics and tendon lengths only: `mj_kinematics`, `mj_comPos`,
    /// `mj_tendon` (cheap; enough for site positions and tendon lengths).
    pub fn kinematics(&mut self) -> Result<(), MjError> {
        self.snapshot_kinematics_qpos();
        let out = self
            .call(ffi::mj_kinematics)
            .and_then(|_| self.call(ffi::mj_comPos))
            .and_then(|_| self.call(ffi::mj_tendon));
        if let Some(g) = self.gate.as_mut() {
            g.valid = out.is_ok();
        }
        out
    }

    fn snapshot_kinematics_qpos(&mut self) {
        if let Some(mut g) = self.gate.take() {
            g.record_kinematics_qpos(self.qpos());
            self.gate = Some(g);
        }
    }

    /// Contact gating on or off (on by default for a data with a private
    /// model; a data on a shared model cannot gate, since gating flips an
    /// option of the model for the length of one call). Off gives MuJoCo's
    /// own collision stage every step, which is what the equivalence tests
    /// compare against.
    pub fn set_contact_gating(&mut self, on: bool) {
        if let Some(g) = self.gate.as_mut() {
            g.enabled = on;
        }
    }
    /// Gated calls so far and how many of them skipped the contact stage
    /// (None without a gate).
    pub fn contact_gating_counts(&self) -> Option<(u64, u64)> {
        self.gate.as_ref().map(|g| (g.calls, g.skipped))
    }
    /// Reset to the model's initial state (qpos0, zero velocity, t = 0);
    /// makes a data poisoned by a MuJoCo error usable again
    /// (`mj_resetData` clears MuJoCo's stack too).
    pub fn reset(&mut self) {
        // SAFETY: valid model and data.
        unsafe { ffi::mj_resetData(self.model().as_ptr(), self.ptr.as_ptr()) };
        if let Some(g) = self.gate.as_mut() {
            g.valid = false; // mj_resetData zeroes the geom poses
        }
        self.poisoned = false;
        self.warnings_seen = [0; ffi::mjNWARNING as usize];
        take_warning_messages();
    }

    /// Number of contacts found in the last collision stage.
    pub fn ncon(&self) -> usize {
        self.raw().ncon.max(0) as usize
    }

    pub fn time(&self) -> f64 {
        self.raw().time
    }
    pub fn set_time(&mut self, t: f64) {
        // SAFETY: exclusive access.
        unsafe { self.ptr.as_mut() }.time = t;
    }

    pub fn qpos(&self) -> &[f64] {
        slice!(self.raw().qpos, self.model().nq())
    }
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.raw().qpos, self.model().nq())
    }
    pub fn qvel(&self) -> &[f64] {
        slice!(self.raw().qvel, self.model().nv())
    }
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.raw().qvel, self.model().nv())
    }
    pub fn qacc(&self) -> &[f64] {
        slice!(self.raw().qacc, self.model().nv())
    }
    pub fn ctrl(&self) -> &[f64] {
        slice!(self.raw().ctrl, self.model().nu())
    }
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.raw().ctrl, self.model().nu())
    }
    /// Generalised forces applied by the user (nv).
    pub fn qfrc_applied_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.raw().qfrc_applied, self.model().nv())
    }
    /// Bias forces C(q, v) (gravity, Coriolis), nv.
    pub fn qfrc_bias(&self) -> &[f64] {
        slice!(self.raw().qfrc_bias, self.model().nv())
    }
    /// Actuator forces in joint space, nv.
    pub fn qfrc_actuator(&self) -> &[f64] {
        slice!(self.raw().qfrc_actuator, self.model().nv())
    }
    /// Generalised forces applied by the user (nv).
    pub fn qfrc_applied(&self) -> &[f64] {
        slice!(self.raw().qfrc_applied, self.model().nv())
    }
    /// Constraint forces (limits, contacts), nv.
    pub fn qfrc_constraint(&self) -> &[f64] {
        slice!(self.raw().qfrc_constraint, self.model().nv())
    }
    /// Passive forces (joint damping, springs), nv.
    pub fn qfrc_passive(&self) -> &[f64] {
        slice!(self.raw().qfrc_passive, self.model().nv())
    }
    pub fn ten_length(&self) -> &[f64] {
        slice!(self.raw().ten_length, self.model().ntendon())
    }
    pub fn ten_velocity(&self) -> &[f64] {
        slice!(self.raw().ten_velocity, self.model().ntendon())
    }
    /// d(tendon length)/d(qvel of `dof`) for tendon `t`, without allocating.
    pub fn ten_moment_dof(&self, t: usize, dof: usize) -> f64 {
        let nv = self.model().nv();
        let m = self.model().as_ptr();
        // SAFETY: valid model.
        let sparse = unsafe { ffi::mj_isSparse(m) } != 0;
        let d = self.raw();
        let nt = self.model().ntendon();
        if sparse {
            let nnz = slice!(d.ten_J_rownnz, nt)[t] as usize;
            let adr = slice!(d.ten_J_rowadr, nt)[t] as usize;
            let col = slice!(d.ten_J_colind, nt * nv);
            let val = slice!(d.ten_J, nt * nv);
            (adr..adr + nnz)
                .find(|&k| col[k] as usize == dof)
                .map(|k| val[k])
                .unwrap_or(0.0)
        } else {
            slice!(d.ten_J, nt * nv)[t * nv + dof]
        }
    }
    /// The tendon `t`'s Jacobian row (at the last kinematics) times the dof
    /// velocities `qvel` (nv): its rate of length for those velocities,
    /// without allocating.
    pub fn ten_moment_dot(&self, t: usize, qvel: &[f64]) -> f64 {
        let nv = self.model().nv();
        let m = self.model().as_ptr();
        // SAFETY: valid model.
        let sparse = unsafe { ffi::mj_isSparse(m) } != 0;
        let d = self.raw();
        let nt = self.model().ntendon();
        assert!(
            t < nt && qvel.len() == nv,
            "ten_moment_dot: tendon {t}, {} velocities",
            qvel.len()
        );
        if sparse {
            let nnz = slice!(d.ten_J_rownnz, nt)[t] as usize;
            let adr = slice!(d.ten_J_rowadr, nt)[t] as usize;
            let col = slice!(d.ten_J_colind, nt * nv);
            let val = slice!(d.ten_J, nt * nv);
            (adr..adr + nnz)
                .map(|k| val[k] * qvel[col[k] as usize])
                .sum()
        } else {
            let val = slice!(d.ten_J, nt * nv);
            val[t * nv..(t + 1) * nv]
                .iter()
                .zip(qvel)
                .map(|(j, v)| j * v)
                .sum()
        }
    }
    /// d(tendon length)/d(qvel) for tendon `t` (its row of the Jacobian, nv).
    pub fn ten_moment(&self, t: usize) -> Vec<f64> {
        let nv = self.model().nv();
        let m = self.model().as_ptr();
        // SAFETY: valid model.
        let sparse = unsafe { ffi::mj_isSparse(m) } != 0;
        let d = self.raw();
        let mut row = vec![0.0; nv];
        if sparse {
            let nnz = slice!(d.ten_J_rownnz, self.model().ntendon())[t] as usize;
            let adr = slice!(d.ten_J_rowadr, self.model().ntendon())[t] as usize;
            let col = slice!(d.ten_J_colind, self.model().ntendon() * nv);
            let val = slice!(d.ten_J, self.model().ntendon() * nv);
            for k in adr..adr + nnz {
                row[col[k] as usize] = val[k];
            }
        } else {
            let val = slice!(d.ten_J, self.model().ntendon() * nv);
            row.copy_from_slice(&val[t * nv..(t + 1) * nv]);
        }
        row
    }
    pub fn actuator_force(&self) -> &[f64] {
        slice!(self.raw().actuator_force, self.model().nu())
    }
    /// Body frame positions in world (nbody x 3).
    pub fn xpos(&self) -> &[[f64; 3]] {
        slice!(self.raw().xpos as *const [f64; 3], self.model().nbody())
    }
    /// Body frame orientations in world, (w, x, y, z).
    pub fn xquat(&self) -> &[[f64; 4]] {
        slice!(self.raw().xquat as *const [f64; 4], self.model().nbody())
    }
    /// Site positions in world (nsite x 3).
    pub fn site_xpos(&self) -> &[[f64; 3]] {
        slice!(
            self.raw().site_xpos as *const [f64; 3],
            self.model().nsite()
        )
    }
    /// Potential and kinetic energy [J] (needs the energy flag).
    pub fn energy(&self) -> [f64; 2] {
        self.raw().energy
    }
    /// Compute `energy` for the current state (positions and velocities).
    pub fn compute_energy(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_energyPos)?;
        self.call(ffi::mj_energyVel)
    }
    /// Joint-space inertia matrix, dense nv x nv, row-major (after forward).
    pub fn full_inertia(&self) -> Vec<f64> {
        let nv = self.model().nv();
        let mut out = vec![0.0; nv * nv];
        // SAFETY: dst has nv*nv elements; qM is valid after mj_forward/step1.
        unsafe { ffi::mj_fullM(self.model().as_ptr(), out.as_mut_ptr(), self.raw().qM) };
        out
    }
    /// Add the generalised force of a world-frame force [N] acting at a
    /// world point [m] on `body` to `qfrc_applied` (`mj_applyFT`).
    pub fn apply_force(
        &mut self,
        force: [f64; 3],
        point: [f64; 3],
        body: usize,
    ) -> Result<(), MjError> {
        check_id("body", body, self.model().nbody())?;
        let torque = [0.0; 3];
        let m = self.model().as_ptr();
        let d = self.ptr.as_ptr();
        // SAFETY: valid model/data; qfrc_applied has nv entries; body < nbody
        // checked above.
        unsafe {
            ffi::mj_applyFT(
                m,
                d,
                force.as_ptr(),
                torque.as_ptr(),
                point.as_ptr(),
                body as i32,
                (*d).qfrc_applied,
            )
        };
        Ok(())
    }
    /// Linear velocity of a site in world coordinates [m/s] (after step1 or
    /// forward).
    pub fn site_velocity(&self, site: usize) -> Result<[f64; 3], MjError> {
        check_id("site", site, self.model().nsite())?;
        let mut res = [0.0; 6];
        // SAFETY: valid model/data, res has 6 entries, site < nsite checked.
        unsafe {
            ffi::mj_objectVelocity(
                self.model().as_ptr(),
                self.ptr.as_ptr(),
                ffi::mjOBJ_SITE as i32,
                site as i32,
                res.as_mut_ptr(),
                0,
            )
        };
        Ok([res[3], res[4], res[5]])
    }

    /// A copy of the state (time, qpos, qvel, act, mocap).
    pub fn pose(&self) -> Pose {
        let m = self.model();
        let d = self.raw();
        Pose {
            time: d.time,
            qpos: self.qpos().to_vec(),
            qvel: self.qvel().to_vec(),
            act: slice!(d.act, m.na()).to_vec(),
            mocap_pos: slice!(d.mocap_pos, 3 * m.nmocap()).to_vec(),
            mocap_quat: slice!(d.mocap_quat, 4 * m.nmocap()).to_vec(),
        }
    }

    /// Set a state taken with [`Data::pose`] (from this model or one with
    /// the same state layout); the error names the array whose length does
    /// not fit. Positions-dependent quantities need a `forward` or
    /// `kinematics` after it.
    pub fn set_pose(&mut self, pose: &Pose) -> Result<(), MjError> {
        let (nq, nv, na, nmocap) = {
            let m = self.model();
            (m.nq(), m.nv(), m.na(), m.nmocap())
        };
        for (name, have, want) in [
            ("qpos", pose.qpos.len(), nq),
            ("qvel", pose.qvel.len(), nv),
            ("act", pose.act.len(), na),
            ("mocap_pos", pose.mocap_pos.len(), 3 * nmocap),
            ("mocap_quat", pose.mocap_quat.len(), 4 * nmocap),
        ] {
            if have != want {
                return Err(MjError::ModelMismatch(format!(
                    "pose {name} has {have} values, this model needs {want}"
                )));
            }
        }
        self.set_time(pose.time);
        self.qpos_mut().copy_from_slice(&pose.qpos);
        self.qvel_mut().copy_from_slice(&pose.qvel);
        let d = self.raw();
        let (act, mp, mq) = (d.act, d.mocap_pos, d.mocap_quat);
        slice_mut!(act, na).copy_from_slice(&pose.act);
        slice_mut!(mp, 3 * nmocap).copy_from_slice(&pose.mocap_pos);
        slice_mut!(mq, 4 * nmocap).copy_from_slice(&pose.mocap_quat);
        Ok(())
    }

    /// Copy the state of `src` (e.g. the lean physics data) into this data
    /// (e.g. of the full model, for a picture) and compute its kinematics.
    /// Refused unless the two models have the same state layout.
    pub fn copy_pose_from(&mut self, src: &Data<'_>) -> Result<(), MjError> {
        self.model().check_same_state_layout(src.model())?;
        self.set_pose(&src.pose())?;
        self.kinematics()
    }

    /// Number of MuJoCo warnings of each kind so far.
    pub fn warning_counts(&self) -> [i32; ffi::mjNWARNING as usize] {
        let mut out = [0; ffi::mjNWARNING as usize];
        for (o, w) in out.iter_mut().zip(self.raw().warning.iter()) {
            *o = w.number;
        }
        out
    }
    pub(crate) fn as_ptr(&self) -> *mut ffi::mjData {
        self.ptr.as_ptr()
    }
}

// ---------------------------------------------------------------------------
// Contact gating

/// Extra clearance [m] a pair must keep beyond its margins and its motion
/// bound before the contact stage is skipped: covers rounding between this
/// bound and MuJoCo's own distance computation (which works in doubles on
/// the same poses, so errors are ~1e-15 m; 1 mm is many orders above).
const GATE_CLEARANCE_M: f64 = 1e-3;

/// Proves, before a step, that MuJoCo's collision stage would find no
/// contact, so that it can be skipped (MuJoCo 2.2.2 runs its broadphase over
/// every geom each step: with the bucket away from the ground that is about
/// a tenth of the twin's step for nothing).
///
/// The proof: the geom poses of the last kinematics (at `qpos_k`) and a
/// bound on how far any geom point can have moved since. For hinge joints
/// every point `p` moves with `|dp/dq_i| = |axis_i x (p - anchor_i)| <=
/// |p - anchor_i|`; with `S = sum |q_i - q_k,i|` over hinges, `L` the
/// largest distance from any joint anchor to the geom's centre plus its
/// bounding radius, and `T = sum |q_i - q_k,i|` over slides, a point moves at
/// most `delta = (S L + T) / (1 - 2 S)` (the distances to the anchors grow
/// by at most `2 delta` along the way; valid for `S < 1/4`). Geoms of bodies
/// welded to the world do not move. A pair's distance has the lower bound
/// (plane, other): the other's lowest point along the plane normal (exact
/// support of sphere, capsule, box, cylinder, ellipsoid; the bounding
/// sphere for a mesh); (other, other): centre distance minus both bounding
/// radii. The stage is skipped only if every candidate pair keeps
/// `bound - delta_1 - delta_2 > margin_1 + margin_2 + 1 mm`.
///
/// Candidate pairs are those MuJoCo's filter can pass: different bodies and
/// `(contype_1 & conaffinity_2) | (contype_2 & conaffinity_1) != 0`
/// (parent-child filtering and `<exclude>` are ignored: more pairs, never
/// fewer). No gating at all (MuJoCo's stage every step) with explicit
/// `<pair>`s, mocap bodies, ball or free joints, a height field in a
/// candidate pair, a plane on a moving body, or a collision mode other than
/// `all`.
#[derive(Debug, Clone)]
struct ContactGate {
    enabled: bool,
    /// Geom pairs (g1, g2), g1 a plane if either is.
    pairs: Vec<(usize, usize)>,
    /// Geoms in some pair, with whether their body is welded to the world.
    geoms: Vec<(usize, bool)>,
    /// Per geom id: index into `geoms` (usize::MAX if in no pair).
    slot: Vec<usize>,
    hinges: Vec<(usize, usize)>, // (joint id, qpos address)
    slides: Vec<usize>,          // qpos addresses
    qpos_k: Vec<f64>,
    /// `qpos_k` and the data's geom poses belong together.
    valid: bool,
    delta: Vec<f64>,
    calls: u64,
    skipped: u64,
}

impl ContactGate {
    fn new(model: &Model) -> Option<ContactGate> {
        let m = model.raw();
        let ng = model.ngeom();
        if m.npair > 0 || m.nmocap > 0 || m.opt.collision != ffi::mjCOL_ALL as i32 {
            return None;
        }
        let gtype = slice!(m.geom_type, ng);
        let contype = slice!(m.geom_contype, ng);
        let conaff = slice!(m.geom_conaffinity, ng);
        let gbody = slice!(m.geom_bodyid, ng);
        let weld = slice!(m.body_weldid, model.nbody());
        let plane = ffi::mjGEOM_PLANE as i32;
        let mut pairs = Vec::new();
        for g1 in 0..ng {
            for g2 in g1 + 1..ng {
                if gbody[g1] == gbody[g2]
                    || (contype[g1] & conaff[g2]) == 0 && (contype[g2] & conaff[g1]) == 0
                {
                    continue;
                }
                let (t1, t2) = (gtype[g1], gtype[g2]);
                if t1 == plane && t2 == plane {
                    continue; // MuJoCo has no plane-plane collision
                }
                if t1 == ffi::mjGEOM_HFIELD as i32 || t2 == ffi::mjGEOM_HFIELD as i32 {
                    return None;
                }
                let (a, b) = if t2 == plane { (g2, g1) } else { (g1, g2) };
                if gtype[a] == plane && weld[gbody[a] as usize] != 0 {
                    return None; // a moving plane
                }
                pairs.push((a, b));
            }
        }
        let mut slot = vec![usize::MAX; ng];
        let mut geoms = Vec::new();
        for &(a, b) in &pairs {
            for g in [a, b] {
                if slot[g] == usize::MAX {
                    slot[g] = geoms.len();
                    geoms.push((g, weld[gbody[g] as usize] == 0));
                }
            }
        }
        let mut hinges = Vec::new();
        let mut slides = Vec::new();
        let jtype = model.jnt_type();
        let qadr = model.jnt_qposadr();
        for j in 0..model.njnt() {
            match jtype[j] as u32 {
                ffi::mjJNT_HINGE => hinges.push((j, qadr[j] as usize)),
                ffi::mjJNT_SLIDE => slides.push(qadr[j] as usize),
                _ => return None,
            }
        }
        Some(ContactGate {
            enabled: true,
            delta: vec![0.0; geoms.len()],
            pairs,
            geoms,
            slot,
            hinges,
            slides,
            qpos_k: vec![0.0; model.nq()],
            valid: false,
            calls: 0,
            skipped: 0,
        })
    }

    fn record_kinematics_qpos(&mut self, qpos: &[f64]) {
        self.qpos_k.copy_from_slice(qpos);
    }

    /// True when no candidate pair can be within its margin at the data's
    /// current `qpos` (see the type's documentation for the bound).
    fn no_contact_possible(&mut self, model: &Model, d: &ffi::mjData) -> bool {
        if !self.valid {
            return false;
        }
        if self.pairs.is_empty() {
            return true;
        }
        let m = model.raw();
        let (ng, nq, nj) = (model.ngeom(), model.nq(), model.njnt());
        let qpos = slice!(d.qpos, nq);
        let (mut s, mut t) = (0.0, 0.0);
        for &(_, a) in &self.hinges {
            s += (qpos[a] - self.qpos_k[a]).abs();
        }
        for &a in &self.slides {
            t += (qpos[a] - self.qpos_k[a]).abs();
        }
        if !(s < 0.25 && t.is_finite()) {
            return false;
        }
        let xpos = slice!(d.geom_xpos as *const [f64; 3], ng);
        let xmat = slice!(d.geom_xmat as *const [f64; 9], ng);
        let anchor = slice!(d.xanchor as *const [f64; 3], nj);
        let rbound = slice!(m.geom_rbound, ng);
        let size = slice!(m.geom_size as *const [f64; 3], ng);
        let gtype = slice!(m.geom_type, ng);
        let margin = slice!(m.geom_margin, ng);
        for (k, &(g, fixed)) in self.geoms.iter().enumerate() {
            self.delta[k] = if fixed || (s == 0.0 && t == 0.0) {
                0.0
            } else {
                let c = xpos[g];
                let mut l2: f64 = 0.0;
                for &(j, _) in &self.hinges {
                    let d = sub(&c, &anchor[j]);
                    l2 = l2.max(dot(&d, &d));
                }
                (s * (l2.sqrt() + rbound[g]) + t) / (1.0 - 2.0 * s)
            };
        }
        for &(a, b) in &self.pairs {
            let lower = if gtype[a] == ffi::mjGEOM_PLANE as i32 {
                let r = &xmat[a];
                let n = [r[2], r[5], r[8]];
                let c = xpos[b];
                let h = dot(&n, &sub(&c, &xpos[a]));
                h - support_along(gtype[b], &size[b], &xmat[b], rbound[b], &n)
            } else {
                dist(&xpos[a], &xpos[b]) - rbound[a] - rbound[b]
            };
            let need = margin[a]
                + margin[b]
                + GATE_CLEARANCE_M
                + self.delta[self.slot[a]]
                + self.delta[self.slot[b]];
            // NaN (a broken pose) also refuses.
            if lower.partial_cmp(&need) != Some(std::cmp::Ordering::Greater) {
                return false;
            }
        }
        true
    }
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let d = sub(a, b);
    dot(&d, &d).sqrt()
}

/// How far geom `g` (type, MuJoCo size, world rotation `xmat`, bounding
/// radius) reaches from its centre along unit direction `-n`: the support
/// of its shape (MuJoCo sizes: sphere r; capsule r, half-length; cylinder r,
/// half-height; box and ellipsoid half-sizes). Axis k of the geom frame in
/// world is column k of the row-major `xmat`.
fn support_along(gtype: i32, size: &[f64; 3], xmat: &[f64; 9], rbound: f64, n: &[f64; 3]) -> f64 {
    let axis_dot = |k: usize| xmat[k] * n[0] + xmat[3 + k] * n[1] + xmat[6 + k] * n[2];
    match gtype as u32 {
        ffi::mjGEOM_SPHERE => size[0],
        ffi::mjGEOM_CAPSULE => size[0] + size[1] * axis_dot(2).abs(),
        ffi::mjGEOM_CYLINDER => {
            let c = axis_dot(2);
            size[0] * (1.0 - c * c).max(0.0).sqrt() + size[1] * c.abs()
        }
        ffi::mjGEOM_BOX => (0..3).map(|k| size[k] * axis_dot(k).abs()).sum(),
        ffi::mjGEOM_ELLIPSOID => (0..3)
            .map(|k| (size[k] * axis_dot(k)).powi(2))
            .sum::<f64>()
            .sqrt(),
        _ => rbound,
    }
}
