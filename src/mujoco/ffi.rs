//! Raw bindings: bindgen's output over Debian's `mujoco.h`, plus the three
//! OSMesa entry points the renderer needs (declared by hand: three
//! prototypes do not justify a second bindgen pass over the GL headers).
//! Nothing in here is used outside `crate::mujoco`.
#![allow(
    non_upper_case_globals,
    non_camel_case_types,
    non_snake_case,
    dead_code,
    unused_imports,
    clippy::all
)]

include!(concat!(env!("OUT_DIR"), "/mujoco_bindings.rs"));

/// Opaque `OSMesaContext`.
pub type OSMesaContext = *mut std::os::raw::c_void;

/// `GL_RGBA`, the format `OSMesaCreateContextExt` gets (as `OSMESA_RGBA`).
pub const OSMESA_RGBA: u32 = 0x1908;
/// `GL_UNSIGNED_BYTE`, the buffer element type for `OSMesaMakeCurrent`.
pub const GL_UNSIGNED_BYTE: u32 = 0x1401;

extern "C" {
    pub fn OSMesaCreateContextExt(
        format: u32,
        depth_bits: i32,
        stencil_bits: i32,
        accum_bits: i32,
        sharelist: OSMesaContext,
    ) -> OSMesaContext;
    pub fn OSMesaMakeCurrent(
        ctx: OSMesaContext,
        buffer: *mut std::os::raw::c_void,
        kind: u32,
        width: i32,
        height: i32,
    ) -> u8;
    pub fn OSMesaDestroyContext(ctx: OSMesaContext);
}
