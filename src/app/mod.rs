//! The commands behind the CLI (kept out of main.rs so tests can call them).

mod check;
mod compare;
mod load;
mod run;
mod snapshot;
mod summary;

pub use check::*;
pub use compare::*;
pub use load::*;
pub use run::*;
pub use snapshot::*;
pub use summary::*;

use crate::error::{Error, Result};
use crate::output;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub use crate::run::{
    cylinder_glyphs, machine_info_for_logs, mcap_message_count, model_error, RunOptions,
    RunOutcome, StopFlag,
};

/// Run one scenario on one model with the registry's controllers (see
/// [`crate::run::run_scenario`]).
pub fn run_loaded(
    model: &crate::mujoco::Model,
    loaded: &crate::scenario::LoadedScenario,
    opts: &RunOptions,
) -> Result<RunOutcome> {
    crate::run::run_scenario(
        &crate::run::Machine::one(model),
        loaded,
        opts,
        crate::run::Controllers::Registry,
    )
}

/// Install SIGINT/SIGTERM handlers that set the returned flag.
pub fn install_signal_handlers() -> StopFlag {
    let flag: StopFlag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // A second installation fails (tests call this repeatedly); the flag
    // then never trips, which is what a test without signals wants.
    if ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)).is_ok() {
        // Waits for a FIFO (an input or an output) end on it too.
        crate::input::set_stop_flag(flag.clone());
    }
    flag
}

/// A shipped file (`mjcf/scene.xml`, `scenarios/flat-ground.toml`) for a
/// command's default: looked up in `$IMSTWIN_HOME`, the current folder,
/// `<exe>/../share/imstwin` and the folders above the executable (a
/// checkout's `target/release/imstwin`), never at a path fixed at build
/// time. Exit 2 listing the places tried when none has it.
pub fn find_shipped(rel: &str) -> Result<PathBuf> {
    let mut places: Vec<PathBuf> = Vec::new();
    if let Some(home) = std::env::var_os("IMSTWIN_HOME") {
        places.push(PathBuf::from(home));
    }
    if let Ok(cwd) = std::env::current_dir() {
        places.push(cwd);
    }
    if let Some(exe_dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        places.push(exe_dir.join("../share/imstwin"));
        places.extend(exe_dir.ancestors().take(4).map(Path::to_path_buf));
    }
    for p in &places {
        let c = p.join(rel);
        if c.is_file() {
            return Ok(c);
        }
    }
    Err(Error::Usage(format!(
        "no {rel} found in {}; give the file explicitly or set IMSTWIN_HOME to the folder holding mjcf/ and scenarios/",
        places
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )))
}

/// The shipped scene (for the no-scenario snapshot).
pub fn default_scene() -> Result<PathBuf> {
    find_shipped("mjcf/scene.xml")
}

/// The process's command line (arguments that are not UTF-8 shown lossily).
pub use crate::output::command_line;

pub(crate) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    output::write_json(path, value)
}
