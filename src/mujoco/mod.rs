//! The one module that talks to C: a safe wrapper over Debian's MuJoCo 2.2.2.
//!
//! - [`error`]: [`MjError`], MuJoCo's error and warning handlers (a MuJoCo
//!   error unwinds back to the wrapper call that caused it and becomes
//!   [`MjError::Fatal`]; the library never touches the panic hook; a
//!   `panic = "abort"` build is refused at compile time).
//! - [`model`]: [`Model`], loaded in full ([`Model::load`]) or as the lean
//!   physics model without visual-only geoms ([`Model::load_physics`], rules
//!   in [`lean`]), with size-preserving setters only.
//! - [`data`]: [`Data`], stepping with MuJoCo's warnings turned into errors
//!   (MuJoCo *resets the simulation* on a bad acceleration and only counts a
//!   warning), id-checked calls, size-preserving setters on a private model
//!   copy, and [`Pose`] to carry a state across models and threads.
//! - [`render`]: headless OSMesa pictures and the [`render::RenderWorker`]
//!   that takes them off the step loop's thread.
//!
//! Nothing outside this module touches a raw pointer, and no safe function
//! here lets a caller cause undefined behaviour: every id that goes to C is
//! checked against the model, a renderer refuses a data of another layout,
//! and nothing hands out `&mut` to a model a data runs on.

mod ffi;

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

pub mod data;
pub mod error;
pub mod lean;
pub mod model;
// log: model arrays for the URDF/scene export (a second `impl Model`).
mod model_info;
pub mod render;

pub use data::{Data, Pose, PrivateModel};
pub use error::{library_version, take_warning_messages, MjError, HEADER_VERSION};
pub use model::{GeomType, Model, ObjKind};
