//! [`Model`]: a compiled `mjModel`, loaded in full or as the lean physics
//! model, with read-only views of its arrays and size-preserving setters.

use super::error::{check_version, guarded, install_handlers, MjError};
use super::ffi;
use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::path::Path;
use std::ptr::NonNull;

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
    pub(crate) fn label(self) -> &'static str {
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

/// A compiled MuJoCo model. Immutable while a [`Data`](super::Data) or a
/// renderer borrows it, so it can be shared across threads (each worker owns
/// its own `Data`). Its setters change values, never sizes.
pub struct Model {
    pub(crate) ptr: NonNull<ffi::mjModel>,
}

// SAFETY: an mjModel is plain memory; MuJoCo only reads it during simulation
// (`const mjModel*` everywhere), and every mutation here needs `&mut Model`.
unsafe impl Send for Model {}
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_loadXML/mj_copyModel and is deleted
        // exactly once.
        unsafe { ffi::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

/// A MuJoCo virtual file system holding in-memory files (2.2.2 `mjVFS`:
/// about 2 MB of fixed arrays, so it lives on the heap).
struct Vfs {
    raw: Box<ffi::mjVFS>,
}

impl Vfs {
    /// Files by base name (MuJoCo's VFS strips folders and lowercases).
    fn new(files: &[(String, Vec<u8>)], shown: &Path) -> Result<Vfs, MjError> {
        let load_err = |message: String| MjError::Load {
            path: shown.display().to_string(),
            message,
        };
        // SAFETY: mjVFS is plain old data (ints, chars, pointers); all zero is
        // its empty state (what mj_defaultVFS writes).
        let mut raw: Box<ffi::mjVFS> = unsafe {
            let layout = std::alloc::Layout::new::<ffi::mjVFS>();
            let p = std::alloc::alloc_zeroed(layout) as *mut ffi::mjVFS;
            if p.is_null() {
                std::alloc::handle_alloc_error(layout);
            }
            Box::from_raw(p)
        };
        // SAFETY: valid VFS struct.
        unsafe { ffi::mj_defaultVFS(&mut *raw) };
        let mut vfs = Vfs { raw };
        for (name, bytes) in files {
            let c = CString::new(name.as_str())
                .map_err(|_| load_err(format!("file name {name:?} contains a NUL byte")))?;
            if bytes.is_empty() {
                return Err(load_err(format!("{name} is empty")));
            }
            let size = i32::try_from(bytes.len())
                .map_err(|_| load_err(format!("{name} is larger than 2 GB")))?;
            // SAFETY: valid VFS and C string, positive size.
            let rc =
                guarded(|| unsafe { ffi::mj_makeEmptyFileVFS(&mut *vfs.raw, c.as_ptr(), size) })?;
            match rc {
                0 => {}
                1 => return Err(load_err("MuJoCo's virtual file system is full".into())),
                _ => {
                    return Err(load_err(format!(
                    "two files named {name} (MuJoCo's virtual file system keys files by base name)"
                )))
                }
            }
            // SAFETY: valid VFS and C string.
            let id = unsafe { ffi::mj_findFileVFS(&*vfs.raw, c.as_ptr()) };
            if id < 0 {
                return Err(load_err(format!(
                    "{name} vanished from the virtual file system"
                )));
            }
            let id = id as usize;
            // SAFETY: mj_makeEmptyFileVFS allocated `size` bytes at filedata[id].
            unsafe {
                std::ptr::copy_nonoverlapping(
                    bytes.as_ptr(),
                    vfs.raw.filedata[id] as *mut u8,
                    bytes.len(),
                )
            };
        }
        Ok(vfs)
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: frees what mj_makeEmptyFileVFS allocated, once.
        unsafe { ffi::mj_deleteVFS(&mut *self.raw) }
    }
}

fn load_with_vfs(path: &Path, vfs: Option<&Vfs>) -> Result<Model, MjError> {
    install_handlers();
    check_version()?;
    let shown = path.display().to_string();
    // The path's own bytes: a folder or file name that is not UTF-8 is
    // still the file's name (a lossy copy would name another file).
    let c_path =
        CString::new(std::os::unix::ffi::OsStrExt::as_bytes(path.as_os_str())).map_err(|_| {
            MjError::Load {
                path: shown.clone(),
                message: "path contains a NUL byte".into(),
            }
        })?;
    let mut err = [0 as c_char; 1000];
    let vfs_ptr = vfs.map_or(std::ptr::null(), |v| &*v.raw as *const ffi::mjVFS);
    // SAFETY: valid C string, a valid VFS or NULL, error buffer with its length.
    let raw = guarded(|| unsafe {
        ffi::mj_loadXML(c_path.as_ptr(), vfs_ptr, err.as_mut_ptr(), err.len() as i32)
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

impl Model {
    /// Load and compile an MJCF file as it is: the full model, with every
    /// visual geom (for pictures and the URDF).
    pub fn load(path: impl AsRef<Path>) -> Result<Model, MjError> {
        Model::from_xml(path)
    }

    /// Load and compile an MJCF (or MJB-less XML) file as it is.
    pub fn from_xml(path: impl AsRef<Path>) -> Result<Model, MjError> {
        load_with_vfs(path.as_ref(), None)
    }

    /// Load the *physics* model of an MJCF: the same file with every geom
    /// that can neither collide nor carry mass removed (the `visual` class:
    /// `contype = conaffinity = 0` in bodies with an explicit `<inertial>`),
    /// compiled from a rewritten copy of the XML in MuJoCo's virtual file
    /// system. Bodies, joints, sites, tendons, actuators and their ids are
    /// those of [`Model::load`], so a [`Pose`](super::Pose) copies across.
    /// See [`super::lean`] for the rules and what is refused.
    pub fn load_physics(path: impl AsRef<Path>) -> Result<Model, MjError> {
        let path = path.as_ref();
        let files = super::lean::lean_files(path)?;
        let vfs = Vfs::new(&files, path)?;
        load_with_vfs(path, Some(&vfs))
    }

    /// A deep copy (`mj_copyModel`).
    pub fn try_clone(&self) -> Result<Model, MjError> {
        // SAFETY: valid source model; NULL destination asks for a new one.
        let raw = guarded(|| unsafe { ffi::mj_copyModel(std::ptr::null_mut(), self.as_ptr()) })?;
        Ok(Model {
            ptr: NonNull::new(raw).ok_or_else(|| MjError::Fatal("mj_copyModel failed".into()))?,
        })
    }

    /// The size fields of the model (`nq` .. `nbuffer`), named.
    pub fn sizes(&self) -> Vec<(&'static str, i32)> {
        let m = self.raw();
        macro_rules! sizes {
            ($($f:ident)*) => { vec![$((stringify!($f), m.$f)),*] };
        }
        sizes!(nq nv nu na nbody njnt ngeom nsite ncam nlight nmesh nmeshvert nmeshtexvert
            nmeshface nmeshgraph nskin nskinvert nskintexvert nskinface nskinbone nskinbonevert
            nhfield nhfielddata ntex ntexdata nmat npair nexclude neq ntendon nwrap nsensor
            nnumeric nnumericdata ntext ntextdata ntuple ntupledata nkey nmocap nuser_body
            nuser_jnt nuser_geom nuser_site nuser_cam nuser_tendon nuser_actuator nuser_sensor
            nnames nM nD nemax njmax nconmax nstack nuserdata nsensordata nbuffer)
    }

    /// `Ok` when `other` has every size of this model (then a [`Data`]
    /// of one may be used with the other without an out-of-bounds read);
    /// the error names the first size that differs.
    ///
    /// [`Data`]: super::Data
    pub fn check_same_layout(&self, other: &Model) -> Result<(), MjError> {
        if self.ptr == other.ptr {
            return Ok(());
        }
        for ((name, a), (_, b)) in self.sizes().into_iter().zip(other.sizes()) {
            if a != b {
                return Err(MjError::ModelMismatch(format!(
                    "{name} = {a} here, {b} in the other model"
                )));
            }
        }
        Ok(())
    }

    /// `Ok` when a state of `other` can be copied into a data of this model
    /// and means the same pose: equal `nq`, `nv`, `na`, `nmocap`, `nbody`,
    /// `njnt`, `nsite`, `ntendon`, `nu`, joint types and qpos addresses.
    pub fn check_same_state_layout(&self, other: &Model) -> Result<(), MjError> {
        let pick = |m: &Model| {
            let r = m.raw();
            [
                ("nq", r.nq),
                ("nv", r.nv),
                ("na", r.na),
                ("nmocap", r.nmocap),
                ("nbody", r.nbody),
                ("njnt", r.njnt),
                ("nsite", r.nsite),
                ("ntendon", r.ntendon),
                ("nu", r.nu),
            ]
        };
        for ((name, a), (_, b)) in pick(self).into_iter().zip(pick(other)) {
            if a != b {
                return Err(MjError::ModelMismatch(format!(
                    "{name} = {a} here, {b} in the other model"
                )));
            }
        }
        if self.jnt_type() != other.jnt_type() || self.jnt_qposadr() != other.jnt_qposadr() {
            return Err(MjError::ModelMismatch(
                "the joints differ in type or qpos address".into(),
            ));
        }
        Ok(())
    }

    /// `Ok` when `other` has the same state layout and, bit for bit, the
    /// same mass properties (body mass, inertia, inertial frame, body
    /// frames, `dof_M0`, joint damping, armature, tendon and actuator
    /// parameters that enter the dynamics) and options. This is what makes a
    /// lean physics model step exactly like the full one; the error names
    /// the first array that differs.
    pub fn check_same_physics(&self, other: &Model) -> Result<(), MjError> {
        self.check_same_state_layout(other)?;
        fn same<T: PartialEq + Copy + std::fmt::Debug>(
            name: &str,
            a: &[T],
            b: &[T],
        ) -> Result<(), MjError> {
            match a.iter().zip(b).position(|(x, y)| x != y) {
                None if a.len() == b.len() => Ok(()),
                None => Err(MjError::ModelMismatch(format!("{name}: lengths differ"))),
                Some(i) => Err(MjError::ModelMismatch(format!(
                    "{name}[{i}] = {:?} here, {:?} in the other model",
                    a[i], b[i]
                ))),
            }
        }
        let (a, b) = (self.raw(), other.raw());
        let (nb, nj, nv, nt, nu) = (
            self.nbody(),
            self.njnt(),
            self.nv(),
            self.ntendon(),
            self.nu(),
        );
        macro_rules! cmp {
            ($($f:ident: $n:expr),* $(,)?) => {
                $( same(stringify!($f), slice!(a.$f, $n), slice!(b.$f, $n))?; )*
            };
        }
        cmp!(
            body_mass: nb, body_subtreemass: nb, body_inertia: 3 * nb, body_ipos: 3 * nb,
            body_iquat: 4 * nb, body_pos: 3 * nb, body_quat: 4 * nb, body_parentid: nb,
            body_weldid: nb, body_dofnum: nb, body_dofadr: nb,
            jnt_type: nj, jnt_pos: 3 * nj, jnt_axis: 3 * nj, jnt_range: 2 * nj,
            jnt_limited: nj, jnt_solref: 2 * nj, jnt_solimp: 5 * nj,
            dof_M0: nv, dof_damping: nv, dof_armature: nv, dof_frictionloss: nv,
            dof_invweight0: nv,
            tendon_range: 2 * nt, tendon_damping: nt, tendon_frictionloss: nt,
            tendon_stiffness: nt, tendon_solref_lim: 2 * nt, tendon_lengthspring: nt,
            actuator_gainprm: 10 * nu, actuator_biasprm: 10 * nu, actuator_trnid: 2 * nu,
            actuator_gear: 6 * nu,
        );
        same(
            "qpos0",
            slice!(a.qpos0, self.nq()),
            slice!(b.qpos0, self.nq()),
        )?;
        let (oa, ob) = (&a.opt, &b.opt);
        let opts = [
            ("opt.timestep", oa.timestep, ob.timestep),
            ("opt.tolerance", oa.tolerance, ob.tolerance),
            ("opt.impratio", oa.impratio, ob.impratio),
            ("stat.meaninertia", a.stat.meaninertia, b.stat.meaninertia),
        ];
        for (name, x, y) in opts {
            if x.to_bits() != y.to_bits() {
                return Err(MjError::ModelMismatch(format!(
                    "{name} = {x} here, {y} in the other model"
                )));
            }
        }
        same("opt.gravity", &oa.gravity, &ob.gravity)?;
        let flags = [
            ("opt.integrator", oa.integrator, ob.integrator),
            ("opt.iterations", oa.iterations, ob.iterations),
            ("opt.disableflags", oa.disableflags, ob.disableflags),
            ("opt.enableflags", oa.enableflags, ob.enableflags),
            ("opt.cone", oa.cone, ob.cone),
            ("opt.jacobian", oa.jacobian, ob.jacobian),
            ("opt.solver", oa.solver, ob.solver),
        ];
        for (name, x, y) in flags {
            if x != y {
                return Err(MjError::ModelMismatch(format!(
                    "{name} = {x} here, {y} in the other model"
                )));
            }
        }
        Ok(())
    }

    pub(super) fn raw(&self) -> &ffi::mjModel {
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
        if id >= self.count(kind) {
            return String::new();
        }
        // SAFETY: valid model, id < count checked above.
        let p = unsafe { ffi::mj_id2name(self.ptr.as_ptr(), kind.raw(), id as i32) };
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: names are NUL-terminated inside m->names.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    }

    /// How many objects of `kind` the model has.
    pub fn count(&self, kind: ObjKind) -> usize {
        let m = self.raw();
        (match kind {
            ObjKind::Body => m.nbody,
            ObjKind::Joint => m.njnt,
            ObjKind::Geom => m.ngeom,
            ObjKind::Site => m.nsite,
            ObjKind::Camera => m.ncam,
            ObjKind::Tendon => m.ntendon,
            ObjKind::Actuator => m.nu,
        })
        .max(0) as usize
    }

    /// Collision filter of geom `g`: (contype, conaffinity, group).
    pub fn geom_filter(&self, g: usize) -> Option<(i32, i32, i32)> {
        if g >= self.ngeom() {
            return None;
        }
        let m = self.raw();
        Some((
            slice!(m.geom_contype, self.ngeom())[g],
            slice!(m.geom_conaffinity, self.ngeom())[g],
            slice!(m.geom_group, self.ngeom())[g],
        ))
    }
    /// Body principal moments of inertia [kg m^2] (nbody x 3).
    pub fn body_inertia(&self) -> &[[f64; 3]] {
        slice!(self.raw().body_inertia as *const [f64; 3], self.nbody())
    }
    /// Mass of each body's subtree [kg] (`mj_setConst`).
    pub fn body_subtreemass(&self) -> &[f64] {
        slice!(self.raw().body_subtreemass, self.nbody())
    }
    /// Diagonal of the inertia matrix at qpos0 (`mj_setConst`), nv.
    pub fn dof_m0(&self) -> &[f64] {
        slice!(self.raw().dof_M0, self.nv())
    }
    /// Whether contacts are on (the `contact` disable flag is clear).
    pub fn contacts_enabled(&self) -> bool {
        self.raw().opt.disableflags & ffi::mjDSBL_CONTACT as i32 == 0
    }

    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    /// Actuator activations.
    pub fn na(&self) -> usize {
        self.raw().na as usize
    }
    /// Mocap bodies.
    pub fn nmocap(&self) -> usize {
        self.raw().nmocap as usize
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
    /// Whether joint `j` is a hinge (false for an id out of range).
    pub fn jnt_is_hinge(&self, j: usize) -> bool {
        self.jnt_type().get(j) == Some(&(ffi::mjJNT_HINGE as i32))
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
    /// Inverse effective mass of each tendon at qpos0 [1/kg]: the diagonal
    /// MuJoCo regularises a tendon limit with (`tendon_invweight0`).
    pub fn tendon_invweight0(&self) -> &[f64] {
        slice!(self.raw().tendon_invweight0, self.ntendon())
    }
    /// Each tendon limit's `solref` [time constant s, damping ratio].
    pub fn tendon_solref_limit(&self) -> &[[f64; 2]] {
        slice!(
            self.raw().tendon_solref_lim as *const [f64; 2],
            self.ntendon()
        )
    }
    /// Each tendon limit's `solimp` [dmin, dmax, width m, midpoint, power].
    pub fn tendon_solimp_limit(&self) -> &[[f64; 5]] {
        slice!(
            self.raw().tendon_solimp_lim as *const [f64; 5],
            self.ntendon()
        )
    }
    pub fn tendon_limited(&self) -> &[u8] {
        slice!(self.raw().tendon_limited, self.ntendon())
    }
    /// Sites along a spatial tendon whose path is a plain site-to-site line,
    /// in order (None if the path holds anything but sites).
    /// None as well for a tendon id out of range.
    pub fn tendon_sites(&self, t: usize) -> Option<Vec<usize>> {
        if t >= self.ntendon() {
            return None;
        }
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
    /// Geom shape of geom `g` in words MuJoCo's MJCF uses
    /// ([`GeomType::Other`] for an id out of range).
    pub fn geom_shape(&self, g: usize) -> GeomType {
        let Some(&t) = self.geom_type().get(g) else {
            return GeomType::Other;
        };
        match t as u32 {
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
