//! MuJoCo's errors and warnings, turned into [`MjError`].
//!
//! MuJoCo reports a fatal error through the global `mju_user_error` hook and
//! a warning through `mju_user_warning`. Both are set once, before the first
//! MuJoCo call of ours:
//!
//! - the error handler unwinds (`extern "C-unwind"`, with
//!   [`std::panic::resume_unwind`], which does *not* run the process's panic
//!   hook) back to the [`guarded`] wrapper call that caused it, which turns it
//!   into [`MjError::Fatal`]; MuJoCo's default handler would end the process;
//! - the warning handler stores the text in a thread-local list, read when
//!   the warning counters in `mjData` show a new warning.
//!
//! The library never replaces the process's panic hook. The error path
//! unwinds, so a `panic = "abort"` build is refused at compile time: there a
//! MuJoCo error would end the process.
//!
//! MuJoCo's XML compiler installs its own *thread-local* handlers while it
//! compiles (2.2.2 `engine_util_errmem.c`), so loading a model on one thread
//! while another steps is safe.

use super::ffi;
use std::cell::RefCell;
use std::ffi::CStr;
use std::os::raw::c_char;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::Once;

#[cfg(panic = "abort")]
compile_error!(
    "imstwin needs panic = \"unwind\": a MuJoCo error unwinds from MuJoCo's error handler back \
     to the wrapper call that caused it; with panic = \"abort\" it would end the process"
);

/// Errors from MuJoCo, each with the context needed to act on it.
#[derive(Debug, thiserror::Error)]
pub enum MjError {
    #[error("MuJoCo could not load {path}: {message}")]
    Load { path: String, message: String },
    #[error("MuJoCo library version {library} does not match the header version {header} imstwin was built against")]
    Version { library: i32, header: i32 },
    #[error("the model has no {kind} named '{name}'")]
    NotFound { kind: &'static str, name: String },
    #[error("{kind} id {id} is out of range: the model has {count} (allowed 0..{count})")]
    BadId {
        kind: &'static str,
        id: usize,
        count: usize,
    },
    #[error("model mismatch: {0}")]
    ModelMismatch(String),
    #[error("MuJoCo error: {0}")]
    Fatal(String),
    #[error("MuJoCo warning at t = {time:.6} s: {kind} ({detail}); MuJoCo resets the simulation on this, so the run stops here")]
    Warning {
        time: f64,
        kind: &'static str,
        detail: String,
    },
    #[error("the simulation data is unusable after an earlier MuJoCo error (call reset)")]
    Poisoned,
    #[error("this needs a Data on a private model copy (Data::with_private_model): {0}")]
    SharedModel(&'static str),
    #[error("render: {0}")]
    Render(String),
}

/// Check `id < count`, naming the kind in the error.
pub(crate) fn check_id(kind: &'static str, id: usize, count: usize) -> Result<(), MjError> {
    if id < count {
        Ok(())
    } else {
        Err(MjError::BadId { kind, id, count })
    }
}

pub(crate) const WARNING_NAMES: [&str; ffi::mjNWARNING as usize] = [
    "near-singular inertia matrix",
    "too many contacts",
    "too many constraints",
    "too many visual geoms",
    "bad number in qpos",
    "bad number in qvel",
    "bad number in qacc",
    "bad number in ctrl",
];

thread_local! {
    /// Warnings MuJoCo printed on this thread since the last take.
    static WARNINGS: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
}

/// The payload the error handler unwinds with.
struct MujocoUnwind(String);

extern "C-unwind" fn on_mujoco_error(msg: *const c_char) {
    // SAFETY: MuJoCo passes a NUL-terminated message that lives for the call.
    let text = unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned();
    // Unwind to the guarded wrapper call: MuJoCo must not carry on after an
    // error. resume_unwind skips the panic hook, so nothing is printed and
    // the process's hook stays the application's business.
    resume_unwind(Box::new(MujocoUnwind(text)));
}

extern "C-unwind" fn on_mujoco_warning(msg: *const c_char) {
    // SAFETY: as above.
    let text = unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned();
    WARNINGS.with(|w| w.borrow_mut().push(text));
}

/// Install the error and warning handlers (once per process).
pub(crate) fn install_handlers() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: the handlers are plain global function pointers in MuJoCo;
        // set once, before any other MuJoCo call of ours. The error handler is
        // declared C-unwind in Rust; MuJoCo's C frames are compiled with unwind
        // tables on Debian (x86-64 and aarch64 ABIs require them).
        unsafe {
            ffi::mju_user_error = Some(on_mujoco_error);
            ffi::mju_user_warning = Some(on_mujoco_warning);
        }
    });
}

/// Run `f` (which calls into MuJoCo) and turn a MuJoCo error into `Err`.
/// Any other panic keeps unwinding.
pub(crate) fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, MjError> {
    install_handlers();
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => Ok(v),
        Err(payload) => match payload.downcast::<MujocoUnwind>() {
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

/// Fail unless the library matches the header the bindings came from.
pub(crate) fn check_version() -> Result<(), MjError> {
    if library_version() != HEADER_VERSION {
        return Err(MjError::Version {
            library: library_version(),
            header: HEADER_VERSION,
        });
    }
    Ok(())
}
