//! Raw bindings: bindgen's output over Debian's `mujoco.h`, plus the three
//! OSMesa entry points the renderer needs, resolved from `libOSMesa.so.8`
//! with `dlopen` the first time a render context is made ([`osmesa`]).
//! The binary does not link OSMesa: it links LLVM (llvmpipe), whose
//! relocations cost every process ~42 MB of RSS at start even when it never
//! renders. Nothing in here is used outside `crate::mujoco`.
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

/// The OSMesa library asked for by default (Debian: package `libosmesa6`).
pub const OSMESA_LIBRARY: &str = "libOSMesa.so.8";
/// Environment variable naming another OSMesa library (a file name looked
/// up as `dlopen` does, or a path), e.g. a Mesa built elsewhere.
pub const OSMESA_LIBRARY_ENV: &str = "IMSTWIN_OSMESA_LIBRARY";

/// The three OSMesa entry points, resolved from the loaded library.
pub struct OsMesa {
    pub CreateContextExt: unsafe extern "C" fn(
        format: u32,
        depth_bits: i32,
        stencil_bits: i32,
        accum_bits: i32,
        sharelist: OSMesaContext,
    ) -> OSMesaContext,
    pub MakeCurrent: unsafe extern "C" fn(
        ctx: OSMesaContext,
        buffer: *mut c_void,
        kind: u32,
        width: i32,
        height: i32,
    ) -> u8,
    pub DestroyContext: unsafe extern "C" fn(ctx: OSMesaContext),
}

use std::ffi::{c_char, c_int, c_void, CStr, CString};

// glibc >= 2.34 has these in libc itself (no -ldl); older glibc's libc.so
// links libdl's symbols through the same names.
const RTLD_NOW: c_int = 0x2;
const RTLD_GLOBAL: c_int = 0x100;
extern "C" {
    fn dlopen(filename: *const c_char, flags: c_int) -> *mut c_void;
    fn dlsym(handle: *mut c_void, symbol: *const c_char) -> *mut c_void;
    fn dlerror() -> *mut c_char;
}

fn last_dl_error() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated string valid until
    // the next dl* call on this thread; copied at once.
    unsafe {
        let e = dlerror();
        if e.is_null() {
            "no reason given".into()
        } else {
            CStr::from_ptr(e).to_string_lossy().into_owned()
        }
    }
}

/// OSMesa, loaded on the first call and kept for the process (never
/// closed: MuJoCo's GL loader keeps the gl* pointers it looked up). A
/// missing library or entry point is an error naming the library and the
/// Debian package, every time it is asked for (the first answer is kept).
///
/// `RTLD_GLOBAL`: Debian's libmujoco links no GL; `mjr_makeContext` finds
/// `OSMesaGetProcAddress` and the gl* functions among the process's
/// global symbols, as it did when the binary linked OSMesa.
pub fn osmesa() -> Result<&'static OsMesa, String> {
    static LOADED: std::sync::OnceLock<Result<OsMesa, String>> = std::sync::OnceLock::new();
    LOADED
        .get_or_init(load_osmesa)
        .as_ref()
        .map_err(Clone::clone)
}

fn load_osmesa() -> Result<OsMesa, String> {
    let (name, from_env) = match std::env::var(OSMESA_LIBRARY_ENV) {
        Ok(v) if !v.is_empty() => (v, true),
        _ => (OSMESA_LIBRARY.to_string(), false),
    };
    let origin = if from_env {
        format!(" (from {OSMESA_LIBRARY_ENV}; the default is {OSMESA_LIBRARY})")
    } else {
        String::new()
    };
    let advice = "pictures need OSMesa; on Debian: apt-get install -y libosmesa6";
    let cname = CString::new(name.as_str())
        .map_err(|_| format!("{OSMESA_LIBRARY_ENV}={name:?} contains a NUL byte"))?;
    // SAFETY: a NUL-terminated name; loading runs the library's
    // initialisers (Mesa's: no global state of ours is touched).
    let handle = unsafe { dlopen(cname.as_ptr(), RTLD_NOW | RTLD_GLOBAL) };
    if handle.is_null() {
        return Err(format!(
            "cannot load {name}{origin} to make a render context: {}; {advice}",
            last_dl_error()
        ));
    }
    let sym = |symbol: &str| -> Result<*mut c_void, String> {
        let c = CString::new(symbol).expect("symbol names have no NUL");
        // SAFETY: a valid handle from dlopen and a NUL-terminated name.
        let p = unsafe { dlsym(handle, c.as_ptr()) };
        if p.is_null() {
            Err(format!(
                "{name}{origin} has no {symbol} ({}); is it OSMesa? {advice}",
                last_dl_error()
            ))
        } else {
            Ok(p)
        }
    };
    let (create, make_current, destroy) = (
        sym("OSMesaCreateContextExt")?,
        sym("OSMesaMakeCurrent")?,
        sym("OSMesaDestroyContext")?,
    );
    // SAFETY: OSMesa's own prototypes (GL/osmesa.h), matched above; the
    // library stays loaded for the process.
    unsafe {
        Ok(OsMesa {
            CreateContextExt: std::mem::transmute::<*mut c_void, _>(create),
            MakeCurrent: std::mem::transmute::<*mut c_void, _>(make_current),
            DestroyContext: std::mem::transmute::<*mut c_void, _>(destroy),
        })
    }
}

/// Give the pages of freed heap memory back to the system (glibc's
/// `malloc_trim`, every arena): after the last picture, llvmpipe's freed
/// buffers and JIT scratch would otherwise stay resident in the render
/// thread's arena. A no-op elsewhere than glibc.
pub fn release_freed_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn malloc_trim(pad: usize) -> c_int;
        }
        // SAFETY: glibc's malloc_trim takes no pointers; safe at any time.
        unsafe {
            malloc_trim(0);
        }
    }
}
