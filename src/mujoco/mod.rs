//! The one module that talks to C: a safe wrapper over Debian's MuJoCo 2.2.2.
//!
//! - [`Model`] owns an `mjModel` (loaded from MJCF, MuJoCo's own error text
//!   in the `Err`, library version checked against the header).
//! - [`Data`] owns an `mjData` bound to a model; stepping returns an error
//!   when MuJoCo raised a warning during the step (MuJoCo *resets the
//!   simulation* on a bad acceleration and only counts a warning, which would
//!   silently corrupt every result after it) or a fatal error.
//! - MuJoCo's global error and warning handlers are replaced once, so that a
//!   MuJoCo error never ends the process: the error handler unwinds
//!   (`extern "C-unwind"`) back to the wrapper call that caused it, which
//!   turns it into [`MjError::Fatal`] and marks the data as unusable.
//!
//! Nothing outside this module touches a raw pointer.

mod ffi;
pub mod render;

use std::cell::RefCell;
use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Once;

/// Errors from MuJoCo, each with the context needed to act on it.
#[derive(Debug, thiserror::Error)]
pub enum MjError {
    #[error("MuJoCo could not load {path}: {message}")]
    Load { path: String, message: String },
    #[error("MuJoCo library version {library} does not match the header version {header} imstwin was built against")]
    Version { library: i32, header: i32 },
    #[error("the model has no {kind} named '{name}'")]
    NotFound { kind: &'static str, name: String },
    #[error("MuJoCo error: {0}")]
    Fatal(String),
    #[error("MuJoCo warning at t = {time:.6} s: {kind} ({detail}); MuJoCo resets the simulation on this, so the run stops here")]
    Warning {
        time: f64,
        kind: &'static str,
        detail: String,
    },
    #[error("the simulation data is unusable after an earlier MuJoCo error")]
    Poisoned,
    #[error("render: {0}")]
    Render(String),
}

/// Object kinds that can be looked up by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjKind {
    Body,
    Joint,
    Geom,
    Site,
    Camera,
    Tendon,
    Actuator,
}

impl ObjKind {
    fn raw(self) -> i32 {
        (match self {
            ObjKind::Body => ffi::mjOBJ_BODY,
            ObjKind::Joint => ffi::mjOBJ_JOINT,
            ObjKind::Geom => ffi::mjOBJ_GEOM,
            ObjKind::Site => ffi::mjOBJ_SITE,
            ObjKind::Camera => ffi::mjOBJ_CAMERA,
            ObjKind::Tendon => ffi::mjOBJ_TENDON,
            ObjKind::Actuator => ffi::mjOBJ_ACTUATOR,
        }) as i32
    }
    fn label(self) -> &'static str {
        match self {
            ObjKind::Body => "body",
            ObjKind::Joint => "joint",
            ObjKind::Geom => "geom",
            ObjKind::Site => "site",
            ObjKind::Camera => "camera",
            ObjKind::Tendon => "tendon",
            ObjKind::Actuator => "actuator",
        }
    }
}

const WARNING_NAMES: [&str; ffi::mjNWARNING as usize] = [
    "near-singular inertia matrix",
    "too many contacts",
    "too many constraints",
    "too many visual geoms",
    "bad number in qpos",
    "bad number in qvel",
    "bad number in qacc",
    "bad number in ctrl",
];

// ---------------------------------------------------------------------------
// Error and warning handlers

thread_local! {
    /// Warnings MuJoCo printed on this thread since the last take.
    static WARNINGS: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
}

/// The payload the error handler unwinds with.
struct MujocoPanic(String);

extern "C-unwind" fn on_mujoco_error(msg: *const c_char) {
    // SAFETY: MuJoCo passes a NUL-terminated message that lives for the call.
    let text = unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned();
    // Unwind to the guarded wrapper call: MuJoCo must not carry on after an
    // error, and its default handler would end the process.
    std::panic::panic_any(MujocoPanic(text));
}

extern "C-unwind" fn on_mujoco_warning(msg: *const c_char) {
    // SAFETY: as above.
    let text = unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned();
    WARNINGS.with(|w| w.borrow_mut().push(text));
}

fn install_handlers() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Keep the default panic hook from printing our controlled unwinds.
        let default_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if info.payload().downcast_ref::<MujocoPanic>().is_none() {
                default_hook(info);
            }
        }));
        // SAFETY: the handlers are plain global function pointers in MuJoCo;
        // set once, before any other MuJoCo call of ours. The error handler is
        // declared C-unwind in Rust; MuJoCo's C frames are compiled with unwind
        // tables on Debian (the Python bindings rely on the same property).
        unsafe {
            ffi::mju_user_error = Some(on_mujoco_error);
            ffi::mju_user_warning = Some(on_mujoco_warning);
        }
    });
}

/// Run `f` (which calls into MuJoCo) and turn a MuJoCo error into `Err`.
fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, MjError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => Ok(v),
        Err(payload) => match payload.downcast::<MujocoPanic>() {
            Ok(p) => Err(MjError::Fatal(p.0)),
            Err(other) => resume_unwind(other),
        },
    }
}

/// Warnings MuJoCo printed on this thread since the last call.
pub fn take_warning_messages() -> Vec<String> {
    WARNINGS.with(|w| std::mem::take(&mut *w.borrow_mut()))
}

/// The MuJoCo library version (e.g. 222 for 2.2.2).
pub fn library_version() -> i32 {
    // SAFETY: no arguments, no state.
    unsafe { ffi::mj_version() }
}

/// The version of the header the bindings were generated from.
pub const HEADER_VERSION: i32 = ffi::mjVERSION_HEADER as i32;

// ---------------------------------------------------------------------------
// Model

/// A compiled MuJoCo model. Immutable once built, so it can be shared across
/// threads (each worker owns its own [`Data`]).
pub struct Model {
    ptr: NonNull<ffi::mjModel>,
}

// SAFETY: an mjModel is plain memory; MuJoCo only reads it during simulation
// (`const mjModel*` everywhere), and every mutation here needs `&mut Model`.
unsafe impl Send for Model {}
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_loadXML and is deleted exactly once.
        unsafe { ffi::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

/// Read-only typed slice over an mjModel/mjData array.
macro_rules! slice {
    ($ptr:expr, $len:expr) => {{
        let p = $ptr;
        let n = $len as usize;
        if n == 0 || p.is_null() {
            &[]
        } else {
            // SAFETY: MuJoCo allocates the array with this length for the
            // lifetime of the owning model/data, borrowed with `self`.
            unsafe { std::slice::from_raw_parts(p, n) }
        }
    }};
}

macro_rules! slice_mut {
    ($ptr:expr, $len:expr) => {{
        let p = $ptr;
        let n = $len as usize;
        if n == 0 || p.is_null() {
            &mut []
        } else {
            // SAFETY: as `slice!`, borrowed mutably with `&mut self`.
            unsafe { std::slice::from_raw_parts_mut(p, n) }
        }
    }};
}

impl Model {
    /// Load and compile an MJCF (or MJB-less XML) file.
    pub fn from_xml(path: impl AsRef<Path>) -> Result<Model, MjError> {
        install_handlers();
        let path = path.as_ref();
        let shown = path.display().to_string();
        if library_version() != HEADER_VERSION {
            return Err(MjError::Version {
                library: library_version(),
                header: HEADER_VERSION,
            });
        }
        let c_path =
            CString::new(path.to_string_lossy().as_bytes()).map_err(|_| MjError::Load {
                path: shown.clone(),
                message: "path contains a NUL byte".into(),
            })?;
        let mut err = [0 as c_char; 1000];
        // SAFETY: valid C string, null VFS, error buffer with its length.
        let raw = guarded(|| unsafe {
            ffi::mj_loadXML(
                c_path.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr(),
                err.len() as i32,
            )
        })?;
        match NonNull::new(raw) {
            Some(ptr) => Ok(Model { ptr }),
            None => {
                // SAFETY: MuJoCo NUL-terminates the message inside the buffer.
                let message = unsafe { CStr::from_ptr(err.as_ptr()) }
                    .to_string_lossy()
                    .trim()
                    .to_string();
                Err(MjError::Load {
                    path: shown,
                    message: if message.is_empty() {
                        "unknown error".into()
                    } else {
                        message
                    },
                })
            }
        }
    }

    fn raw(&self) -> &ffi::mjModel {
        // SAFETY: valid for the lifetime of self.
        unsafe { self.ptr.as_ref() }
    }

    /// Look an object up by name; the error names what was missing.
    pub fn id(&self, kind: ObjKind, name: &str) -> Result<usize, MjError> {
        let not_found = || MjError::NotFound {
            kind: kind.label(),
            name: name.to_string(),
        };
        let c = CString::new(name).map_err(|_| not_found())?;
        // SAFETY: valid model and C string.
        let id = unsafe { ffi::mj_name2id(self.ptr.as_ptr(), kind.raw(), c.as_ptr()) };
        if id < 0 {
            Err(not_found())
        } else {
            Ok(id as usize)
        }
    }

    /// The name of object `id` of `kind` ("" for unnamed objects).
    pub fn name(&self, kind: ObjKind, id: usize) -> String {
        // SAFETY: valid model; MuJoCo returns NULL for a bad id.
        let p = unsafe { ffi::mj_id2name(self.ptr.as_ptr(), kind.raw(), id as i32) };
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: names are NUL-terminated inside m->names.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    }

    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    pub fn njnt(&self) -> usize {
        self.raw().njnt as usize
    }
    pub fn ngeom(&self) -> usize {
        self.raw().ngeom as usize
    }
    pub fn nsite(&self) -> usize {
        self.raw().nsite as usize
    }
    pub fn ntendon(&self) -> usize {
        self.raw().ntendon as usize
    }

    /// Physics step [s].
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }
    pub fn set_timestep(&mut self, dt: f64) {
        // SAFETY: exclusive access through &mut self.
        unsafe { self.ptr.as_mut() }.opt.timestep = dt;
    }
    /// Gravity [m/s^2] in world coordinates.
    pub fn gravity(&self) -> [f64; 3] {
        self.raw().opt.gravity
    }
    /// Turn MuJoCo's potential/kinetic energy computation on or off.
    pub fn set_energy_enabled(&mut self, on: bool) {
        // SAFETY: exclusive access through &mut self.
        let opt = &mut unsafe { self.ptr.as_mut() }.opt;
        let flag = ffi::mjENBL_ENERGY as i32;
        if on {
            opt.enableflags |= flag;
        } else {
            opt.enableflags &= !flag;
        }
    }
    /// Turn contact constraints on or off (the soil model replaces the
    /// floor contact when digging).
    pub fn set_contacts_enabled(&mut self, on: bool) {
        // SAFETY: exclusive access through &mut self.
        let opt = &mut unsafe { self.ptr.as_mut() }.opt;
        let flag = ffi::mjDSBL_CONTACT as i32;
        if on {
            opt.disableflags &= !flag;
        } else {
            opt.disableflags |= flag;
        }
    }
    /// Offscreen framebuffer size from `<visual><global offwidth offheight>`.
    pub fn offscreen_size(&self) -> (u32, u32) {
        let g = &self.raw().vis.global;
        (g.offwidth.max(0) as u32, g.offheight.max(0) as u32)
    }

    pub fn body_parent(&self) -> &[i32] {
        slice!(self.raw().body_parentid, self.nbody())
    }
    /// Body frame position in its parent's frame (nbody x 3).
    pub fn body_pos(&self) -> &[[f64; 3]] {
        slice!(self.raw().body_pos as *const [f64; 3], self.nbody())
    }
    /// Body frame orientation in its parent's frame, (w, x, y, z).
    pub fn body_quat(&self) -> &[[f64; 4]] {
        slice!(self.raw().body_quat as *const [f64; 4], self.nbody())
    }
    pub fn body_mass(&self) -> &[f64] {
        slice!(self.raw().body_mass, self.nbody())
    }
    pub fn body_jntnum(&self) -> &[i32] {
        slice!(self.raw().body_jntnum, self.nbody())
    }
    pub fn body_jntadr(&self) -> &[i32] {
        slice!(self.raw().body_jntadr, self.nbody())
    }
    pub fn jnt_type(&self) -> &[i32] {
        slice!(self.raw().jnt_type, self.njnt())
    }
    pub fn jnt_is_hinge(&self, j: usize) -> bool {
        self.jnt_type()[j] == ffi::mjJNT_HINGE as i32
    }
    pub fn jnt_qposadr(&self) -> &[i32] {
        slice!(self.raw().jnt_qposadr, self.njnt())
    }
    pub fn jnt_dofadr(&self) -> &[i32] {
        slice!(self.raw().jnt_dofadr, self.njnt())
    }
    pub fn jnt_bodyid(&self) -> &[i32] {
        slice!(self.raw().jnt_bodyid, self.njnt())
    }
    /// Joint axis in the body frame.
    pub fn jnt_axis(&self) -> &[[f64; 3]] {
        slice!(self.raw().jnt_axis as *const [f64; 3], self.njnt())
    }
    /// Joint anchor in the body frame.
    pub fn jnt_pos(&self) -> &[[f64; 3]] {
        slice!(self.raw().jnt_pos as *const [f64; 3], self.njnt())
    }
    pub fn jnt_limited(&self) -> &[u8] {
        slice!(self.raw().jnt_limited, self.njnt())
    }
    /// Joint range [rad] (hinge).
    pub fn jnt_range(&self) -> &[[f64; 2]] {
        slice!(self.raw().jnt_range as *const [f64; 2], self.njnt())
    }
    /// Joint damping per dof [N m s/rad].
    pub fn dof_damping(&self) -> &[f64] {
        slice!(self.raw().dof_damping, self.nv())
    }
    pub fn site_bodyid(&self) -> &[i32] {
        slice!(self.raw().site_bodyid, self.nsite())
    }
    /// Site position in its body's frame.
    pub fn site_pos(&self) -> &[[f64; 3]] {
        slice!(self.raw().site_pos as *const [f64; 3], self.nsite())
    }
    /// Tendon length range [m] (the cylinder end stops).
    pub fn tendon_range(&self) -> &[[f64; 2]] {
        slice!(self.raw().tendon_range as *const [f64; 2], self.ntendon())
    }
    pub fn tendon_limited(&self) -> &[u8] {
        slice!(self.raw().tendon_limited, self.ntendon())
    }
    /// Sites along a spatial tendon whose path is a plain site-to-site line,
    /// in order (None if the path holds anything but sites).
    pub fn tendon_sites(&self, t: usize) -> Option<Vec<usize>> {
        let m = self.raw();
        let adr = slice!(m.tendon_adr, self.ntendon())[t] as usize;
        let num = slice!(m.tendon_num, self.ntendon())[t] as usize;
        let wraps = slice!(m.wrap_type, m.nwrap);
        let objs = slice!(m.wrap_objid, m.nwrap);
        (adr..adr + num)
            .map(|w| (wraps[w] == ffi::mjWRAP_SITE as i32).then_some(objs[w] as usize))
            .collect()
    }
    pub fn actuator_trnid(&self) -> &[[i32; 2]] {
        slice!(self.raw().actuator_trnid as *const [i32; 2], self.nu())
    }
    pub fn geom_type(&self) -> &[i32] {
        slice!(self.raw().geom_type, self.ngeom())
    }
    pub fn geom_bodyid(&self) -> &[i32] {
        slice!(self.raw().geom_bodyid, self.ngeom())
    }
    pub fn geom_size(&self) -> &[[f64; 3]] {
        slice!(self.raw().geom_size as *const [f64; 3], self.ngeom())
    }
    pub fn geom_pos(&self) -> &[[f64; 3]] {
        slice!(self.raw().geom_pos as *const [f64; 3], self.ngeom())
    }
    pub fn geom_quat(&self) -> &[[f64; 4]] {
        slice!(self.raw().geom_quat as *const [f64; 4], self.ngeom())
    }
    pub fn geom_rgba(&self) -> &[[f32; 4]] {
        slice!(self.raw().geom_rgba as *const [f32; 4], self.ngeom())
    }
    /// Geom shape of geom `g` in words MuJoCo's MJCF uses.
    pub fn geom_shape(&self, g: usize) -> GeomType {
        match self.geom_type()[g] as u32 {
            ffi::mjGEOM_PLANE => GeomType::Plane,
            ffi::mjGEOM_SPHERE => GeomType::Sphere,
            ffi::mjGEOM_CAPSULE => GeomType::Capsule,
            ffi::mjGEOM_CYLINDER => GeomType::Cylinder,
            ffi::mjGEOM_BOX => GeomType::Box,
            ffi::mjGEOM_ELLIPSOID => GeomType::Ellipsoid,
            _ => GeomType::Other,
        }
    }
    pub(crate) fn as_ptr(&self) -> *const ffi::mjModel {
        self.ptr.as_ptr()
    }
}

// log: model arrays for the URDF/scene export (a second `impl Model`).
mod model_info;

/// Geom shapes (the ones a URDF export can show).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeomType {
    Plane,
    Sphere,
    Capsule,
    Cylinder,
    Box,
    Ellipsoid,
    Other,
}

// ---------------------------------------------------------------------------
// Data

/// The model a [`Data`] runs: shared (read-only, e.g. across sweep
/// workers) or a private copy the data may change (payload mass).
enum ModelRef<'m> {
    Shared(&'m Model),
    Private(Box<Model>),
}

/// Simulation state bound to one model.
pub struct Data<'m> {
    model: ModelRef<'m>,
    ptr: NonNull<ffi::mjData>,
    poisoned: bool,
    warnings_seen: [i32; ffi::mjNWARNING as usize],
}

// SAFETY: mjData is plain memory owned by this value; it is only touched
// through &self/&mut self, so moving it to another thread is fine.
unsafe impl Send for Data<'_> {}

impl Drop for Data<'_> {
    fn drop(&mut self) {
        // SAFETY: created by mj_makeData, deleted exactly once.
        unsafe { ffi::mj_deleteData(self.ptr.as_ptr()) }
    }
}

impl<'m> Data<'m> {
    pub fn new(model: &'m Model) -> Result<Data<'m>, MjError> {
        install_handlers();
        // SAFETY: valid model.
        let raw = guarded(|| unsafe { ffi::mj_makeData(model.as_ptr()) })?;
        let ptr = NonNull::new(raw).ok_or_else(|| MjError::Fatal("mj_makeData failed".into()))?;
        Ok(Data {
            model: ModelRef::Shared(model),
            ptr,
            poisoned: false,
            warnings_seen: [0; ffi::mjNWARNING as usize],
        })
    }

    /// Data on a private copy of `model` (`mj_copyModel`), so that
    /// [`Data::set_body_inertial`] may change it without touching anyone
    /// else's model.
    pub fn with_private_model(model: &Model) -> Result<Data<'static>, MjError> {
        install_handlers();
        // SAFETY: valid source model; NULL destination asks for a new one.
        let raw = guarded(|| unsafe { ffi::mj_copyModel(std::ptr::null_mut(), model.as_ptr()) })?;
        let copy = Box::new(Model {
            ptr: NonNull::new(raw).ok_or_else(|| MjError::Fatal("mj_copyModel failed".into()))?,
        });
        // SAFETY: valid model.
        let raw = guarded(|| unsafe { ffi::mj_makeData(copy.as_ptr()) })?;
        let ptr = NonNull::new(raw).ok_or_else(|| MjError::Fatal("mj_makeData failed".into()))?;
        Ok(Data {
            model: ModelRef::Private(copy),
            ptr,
            poisoned: false,
            warnings_seen: [0; ffi::mjNWARNING as usize],
        })
    }

    pub fn model(&self) -> &Model {
        match &self.model {
            ModelRef::Shared(m) => m,
            ModelRef::Private(m) => m,
        }
    }

    /// Set the damping of `dof` [N m s/rad] on the private model. MuJoCo's
    /// Euler integrator treats dof damping implicitly, which is how the twin
    /// makes the stiff slope of cylinder friction stable.
    pub fn set_dof_damping(&mut self, dof: usize, damping: f64) -> Result<(), MjError> {
        let ModelRef::Private(model) = &mut self.model else {
            return Err(MjError::Fatal(
                "set_dof_damping needs Data::with_private_model".into(),
            ));
        };
        if dof >= model.nv() {
            return Err(MjError::NotFound {
                kind: "dof",
                name: format!("#{dof}"),
            });
        }
        // SAFETY: private model owned and mutably borrowed; dof < nv checked.
        unsafe { *model.ptr.as_mut().dof_damping.add(dof) = damping };
        Ok(())
    }

    /// The private model copy, to change options for this run only.
    pub fn private_model_mut(&mut self) -> Result<&mut Model, MjError> {
        match &mut self.model {
            ModelRef::Private(m) => Ok(m),
            ModelRef::Shared(_) => Err(MjError::Fatal(
                "this data runs a shared model; use Data::with_private_model".into(),
            )),
        }
    }

    /// Set the mass [kg] and principal moments of inertia [kg m^2] of
    /// `body` (its inertial frame stays). Only on a private model.
    pub fn set_body_inertial(
        &mut self,
        body: usize,
        mass: f64,
        inertia: [f64; 3],
    ) -> Result<(), MjError> {
        let ModelRef::Private(model) = &mut self.model else {
            return Err(MjError::Fatal(
                "set_body_inertial needs Data::with_private_model".into(),
            ));
        };
        if body >= model.nbody() {
            return Err(MjError::NotFound {
                kind: "body",
                name: format!("#{body}"),
            });
        }
        // SAFETY: the private model is owned by this Data and borrowed
        // mutably here; body < nbody was checked.
        unsafe {
            let m = model.ptr.as_mut();
            *m.body_mass.add(body) = mass;
            for (k, v) in inertia.iter().enumerate() {
                *m.body_inertia.add(3 * body + k) = *v;
            }
        }
        Ok(())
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
        let counts = self.warning_counts();
        let lastinfo: Vec<i32> = self.raw().warning.iter().map(|w| w.lastinfo).collect();
        for (i, &number) in counts.iter().enumerate() {
            if number != self.warnings_seen[i] {
                self.warnings_seen[i] = number;
                let mut detail = take_warning_messages().join("; ");
                if detail.is_empty() {
                    detail = format!("warning info {}", lastinfo[i]);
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

    /// A full step (`mj_step`).
    pub fn step(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_step)
    }
    /// First half of a step: positions and velocities are computed, forces
    /// may be set before [`Data::step2`].
    pub fn step1(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_step1)
    }
    /// Second half of a step: forces, accelerations and integration.
    pub fn step2(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_step2)
    }
    /// Forward dynamics without integration (`mj_forward`).
    pub fn forward(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_forward)
    }
    /// Kinematics and tendon lengths only: `mj_kinematics`, `mj_comPos`,
    /// `mj_tendon` (cheap; enough for site positions and tendon lengths).
    pub fn kinematics(&mut self) -> Result<(), MjError> {
        self.call(ffi::mj_kinematics)?;
        self.call(ffi::mj_comPos)?;
        self.call(ffi::mj_tendon)
    }
    /// Reset to the model's initial state (qpos0, zero velocity, t = 0).
    pub fn reset(&mut self) {
        // SAFETY: valid model and data.
        unsafe { ffi::mj_resetData(self.model().as_ptr(), self.ptr.as_ptr()) };
        self.poisoned = false;
        self.warnings_seen = [0; ffi::mjNWARNING as usize];
        take_warning_messages();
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
    /// world point on `body` to `qfrc_applied` (`mj_applyFT`).
    pub fn apply_force(&mut self, force: [f64; 3], point: [f64; 3], body: usize) {
        let torque = [0.0; 3];
        let m = self.model().as_ptr();
        let d = self.ptr.as_ptr();
        // SAFETY: valid model/data; qfrc_applied has nv entries; body < nbody
        // is checked by the caller through Model::id.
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
    }
    /// Linear velocity of a site in world coordinates [m/s] (after step1 or
    /// forward).
    pub fn site_velocity(&self, site: usize) -> [f64; 3] {
        let mut res = [0.0; 6];
        // SAFETY: valid model/data, res has 6 entries.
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
        [res[3], res[4], res[5]]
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
