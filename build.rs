//! Bindings to Debian's MuJoCo 2.2.2 (`libmujoco-dev`) through bindgen.
//!
//! Debian ships no pkg-config file for MuJoCo, so the lookup is:
//! 1. `MUJOCO_INCLUDE_DIR` / `MUJOCO_LIB_DIR` from the environment, if set;
//! 2. the Debian locations (`/usr/include/mujoco`, the multiarch lib dir).
//!
//! Every path that fails says which Debian package brings the missing piece.

use std::env;
use std::path::{Path, PathBuf};

// libosmesa6 (the runtime library, loaded when a picture is made) is not
// needed to build; the README's command installs libosmesa6-dev, which
// brings it.
const PACKAGES: &str = "apt-get install -y libmujoco-dev libclang-dev";

fn fail(msg: &str) -> ! {
    eprintln!("\nerror: {msg}\n  on Debian: {PACKAGES}\n");
    panic!("{msg} (install with: {PACKAGES})");
}

fn include_dir() -> PathBuf {
    if let Ok(dir) = env::var("MUJOCO_INCLUDE_DIR") {
        let dir = PathBuf::from(dir);
        if !dir.join("mujoco.h").is_file() {
            fail(&format!(
                "MUJOCO_INCLUDE_DIR={} does not contain mujoco.h",
                dir.display()
            ));
        }
        return dir;
    }
    let debian = PathBuf::from("/usr/include/mujoco");
    if debian.join("mujoco.h").is_file() {
        return debian;
    }
    fail("MuJoCo headers not found (looked for /usr/include/mujoco/mujoco.h; set MUJOCO_INCLUDE_DIR to override)");
}

fn lib_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(dir) = env::var("MUJOCO_LIB_DIR") {
        dirs.push(PathBuf::from(dir));
    }
    let arch = env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_else(|_| "x86_64".into());
    let os = env::var("CARGO_CFG_TARGET_OS").unwrap_or_else(|_| "linux".into());
    let triple = match arch.as_str() {
        "x86_64" => "x86_64-linux-gnu",
        "aarch64" => "aarch64-linux-gnu",
        other => {
            if os == "linux" {
                eprintln!("note: unusual arch {other}; relying on MUJOCO_LIB_DIR or /usr/lib");
            }
            ""
        }
    };
    if !triple.is_empty() {
        dirs.push(Path::new("/usr/lib").join(triple));
    }
    dirs.push(PathBuf::from("/usr/lib"));
    dirs.push(PathBuf::from("/usr/local/lib"));
    dirs
}

fn find_lib(dirs: &[PathBuf], name: &str, package: &str) -> PathBuf {
    for dir in dirs {
        if dir.join(format!("lib{name}.so")).exists() {
            return dir.clone();
        }
    }
    fail(&format!(
        "lib{name}.so not found in {:?} (Debian package {package}; set MUJOCO_LIB_DIR to override)",
        dirs
    ));
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    git_revision();
    println!("cargo:rerun-if-env-changed=MUJOCO_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");

    let include = include_dir();
    let dirs = lib_dirs();
    let mujoco_dir = find_lib(&dirs, "mujoco", "libmujoco-dev");
    println!("cargo:rustc-link-search=native={}", mujoco_dir.display());
    println!("cargo:rustc-link-lib=dylib=mujoco");
    // OSMesa is not linked: src/mujoco/ffi.rs loads libOSMesa.so.8 with
    // dlopen when the first picture is made (linking it maps and relocates
    // LLVM in every process, ~42 MB RSS). Nothing of it is needed to build.

    // The headers include each other as <mujoco/...> in newer versions and
    // "..." in 2.2.2; give clang both the folder and its parent.
    let parent = include.parent().unwrap_or(Path::new("/usr/include"));
    let header = include.join("mujoco.h");
    println!("cargo:rerun-if-changed={}", header.display());

    let bindings = bindgen::Builder::default()
        .header(header.to_string_lossy())
        .clang_arg(format!("-I{}", include.display()))
        .clang_arg(format!("-I{}", parent.display()))
        .allowlist_function("mj.*")
        .allowlist_type("mj.*")
        .allowlist_var("mj.*")
        // MuJoCo's error handler (ours) unwinds through MuJoCo's C frames back
        // to the wrapper; calls that may unwind must be declared C-unwind.
        .override_abi(bindgen::Abi::CUnwind, "mj.*")
        .default_enum_style(bindgen::EnumVariation::Consts)
        .prepend_enum_name(false)
        .derive_default(true)
        .layout_tests(false)
        .generate_comments(false)
        .generate()
        .unwrap_or_else(|e| {
            fail(&format!(
                "bindgen could not parse {} ({e}); libclang comes with libclang-dev",
                header.display()
            ))
        });
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    bindings
        .write_to_file(out.join("mujoco_bindings.rs"))
        .expect("write bindings to OUT_DIR");
}

/// The git revision the crate is built from, for the MCAP metadata
/// (`IMSTWIN_GIT_REVISION`; absent outside a checkout, e.g. from a tarball).
fn git_revision() {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    if let Some(rev) = git(&["rev-parse", "--short=12", "HEAD"]) {
        println!("cargo:rustc-env=IMSTWIN_GIT_REVISION={rev}");
        // Rebuilt when HEAD moves to another branch or its branch moves.
        let mut watch = vec!["HEAD".to_string()];
        watch.extend(git(&["symbolic-ref", "-q", "HEAD"]));
        for r in watch {
            if let Some(path) = git(&["rev-parse", "--git-path", &r]) {
                println!("cargo:rerun-if-changed={path}");
            }
        }
    }
}
