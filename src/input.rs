//! The input layer: every file a command reads is read here, bounded, and
//! every file a run depends on is listed here, so the output layer
//! (`output.rs`) can refuse an output that is one of them.
//!
//! Reading: a regular file is read up to a limit of its kind (its size is
//! checked before it is read); a FIFO (a pipe, `<(...)` in bash) is read
//! up to the same limit on a helper thread while the caller waits with
//! SIGINT and SIGTERM honoured (opening a FIFO blocks until a writer comes,
//! and the kernel restarts that wait after a signal handler); a folder, a
//! device, a socket is refused: `/dev/zero` as a scenario is bad input, not
//! 24 GB of memory.
//!
//! What a run depends on ([`Inputs::of_run`]): the scenario file, the MJCF
//! and every file it includes, and the meshes, textures and height fields
//! they name (MuJoCo reads those itself). The MJCF is the only file a
//! scenario or a `--set` names (`machine.mjcf`), so the list covers a file
//! given through `--set` too.

use crate::scenario::LoadedScenario;
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

/// Largest scenario, MJCF file, sweep summary or metrics file read [bytes]
/// (the shipped ones are a few kB to 60 kB).
pub const MAX_TEXT_BYTES: u64 = 16 << 20;

/// Largest MCAP `export` reads [bytes]: it holds the file in memory (a
/// logged hour is about 300 MB).
pub const MAX_MCAP_BYTES: u64 = 4 << 30;

/// Largest line of a sweep's lines file [bytes] (a line is about 3 kB).
pub const MAX_LINE_BYTES: u64 = 1 << 20;

static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// The flag SIGINT and SIGTERM set (`app::install_signal_handlers`): a wait
/// for a FIFO ends when it is set.
pub fn set_stop_flag(flag: Arc<AtomicBool>) {
    let _ = STOP.set(flag);
}

/// Whether SIGINT or SIGTERM has come (the flag of [`set_stop_flag`]).
pub fn stop_flag_set() -> bool {
    STOP.get().is_some_and(|f| f.load(Ordering::Relaxed))
}

/// Why an input could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// Not there, not readable, not a file, or over its limit (bad input).
    #[error("{file}: {message}")]
    Bad { file: String, message: String },
    /// A signal came while waiting for a FIFO's writer.
    #[error("{file}: interrupted by signal while waiting to read it")]
    Interrupted { file: String },
}

impl From<InputError> for crate::Error {
    fn from(e: InputError) -> Self {
        match e {
            InputError::Bad { .. } => crate::Error::Usage(e.to_string()),
            InputError::Interrupted { file } => crate::Error::Stopped(format!(
                "{file}: stopped while waiting to read it; nothing was written"
            )),
        }
    }
}

/// What kind of file `path` is, for messages.
pub fn kind_of(ft: &std::fs::FileType) -> &'static str {
    if ft.is_dir() {
        "a folder"
    } else if ft.is_char_device() {
        "a character device"
    } else if ft.is_block_device() {
        "a block device"
    } else if ft.is_socket() {
        "a socket"
    } else if ft.is_fifo() {
        "a FIFO"
    } else if ft.is_symlink() {
        "a symbolic link"
    } else {
        "a regular file"
    }
}

fn limit_text(limit: u64) -> String {
    if limit >= 1 << 30 {
        format!("{} GiB", limit >> 30)
    } else {
        format!("{} MiB", limit >> 20)
    }
}

/// The bytes of `path`, at most `limit` of them (module doc).
pub fn read(path: &Path, limit: u64) -> Result<Vec<u8>, InputError> {
    let file = path.display().to_string();
    let bad = |message: String| InputError::Bad {
        file: file.clone(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let ft = meta.file_type();
    if ft.is_fifo() {
        return read_fifo(path, limit);
    }
    if !ft.is_file() {
        return Err(bad(format!(
            "is {}, not a file: inputs are regular files or FIFOs",
            kind_of(&ft)
        )));
    }
    if meta.len() > limit {
        return Err(bad(format!(
            "is {} bytes; files of this kind are read up to {} ({limit} bytes)",
            meta.len(),
            limit_text(limit)
        )));
    }
    let f = std::fs::File::open(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    read_limited(f, limit).map_err(bad)
}

/// The text of `path` (UTF-8), at most `limit` bytes.
pub fn read_text(path: &Path, limit: u64) -> Result<String, InputError> {
    let bytes = read(path, limit)?;
    String::from_utf8(bytes).map_err(|e| InputError::Bad {
        file: path.display().to_string(),
        message: format!("cannot read: not UTF-8 text ({e})"),
    })
}

fn read_limited(f: impl Read, limit: u64) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    f.take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("cannot read: {e}"))?;
    if out.len() as u64 > limit {
        return Err(format!(
            "is longer than {} ({limit} bytes), the limit for files of this kind",
            limit_text(limit)
        ));
    }
    Ok(out)
}

/// Open and read a FIFO on a helper thread; wait for it with the stop flag
/// checked every 50 ms. On a signal the thread is left blocked in its open
/// (the process is about to end).
fn read_fifo(path: &Path, limit: u64) -> Result<Vec<u8>, InputError> {
    let file = path.display().to_string();
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.to_path_buf();
    std::thread::Builder::new()
        .name("imstwin-fifo".into())
        .spawn(move || {
            let r = std::fs::File::open(&p)
                .map_err(|e| format!("cannot read: {e}"))
                .and_then(|f| read_limited(f, limit));
            let _ = tx.send(r);
        })
        .map_err(|e| InputError::Bad {
            file: file.clone(),
            message: format!("cannot start reading: {e}"),
        })?;
    loop {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(r) => {
                return r.map_err(|message| InputError::Bad {
                    file: file.clone(),
                    message,
                })
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if stop_flag_set() {
                    return Err(InputError::Interrupted { file });
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(InputError::Bad {
                    file,
                    message: "cannot read: the reading thread ended".into(),
                })
            }
        }
    }
}

/// Call `f` with every line of the text file `path` (its index, the line
/// without its end of line, and the bytes it takes in the file with it),
/// each at most [`MAX_LINE_BYTES`]; the file is streamed, never held whole.
/// A FIFO or device is refused (the lines file of a sweep is a file).
pub fn for_each_line(
    path: &Path,
    mut f: impl FnMut(usize, &str, u64) -> crate::Result<()>,
) -> crate::Result<()> {
    use std::io::BufRead;
    let file = path.display().to_string();
    let bad = |message: String| crate::Error::Usage(format!("{file}: {message}"));
    let meta = std::fs::metadata(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    if !meta.file_type().is_file() {
        return Err(bad(format!(
            "is {}, not a file",
            kind_of(&meta.file_type())
        )));
    }
    let fh = std::fs::File::open(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let mut r = std::io::BufReader::new(fh);
    let mut buf = Vec::new();
    let mut n = 0;
    loop {
        buf.clear();
        let got = (&mut r)
            .take(MAX_LINE_BYTES + 1)
            .read_until(b'\n', &mut buf)
            .map_err(|e| bad(format!("cannot read: {e}")))?;
        if got == 0 {
            return Ok(());
        }
        if buf.len() as u64 > MAX_LINE_BYTES && buf.last() != Some(&b'\n') {
            return Err(bad(format!(
                "line {} is longer than {MAX_LINE_BYTES} bytes: not a sweep line",
                n + 1
            )));
        }
        while matches!(buf.last(), Some(b'\n' | b'\r')) {
            buf.pop();
        }
        let line = std::str::from_utf8(&buf)
            .map_err(|_| bad(format!("line {}: not UTF-8 text", n + 1)))?;
        f(n, line, got as u64)?;
        n += 1;
    }
}

/// One file a command depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct InputFile {
    /// What it is, for messages: `scenario`, `MJCF`, `MJCF include`, `mesh`.
    pub what: String,
    /// As given (or as the MJCF names it, joined to its folder).
    pub path: PathBuf,
    canonical: PathBuf,
    /// Device and inode when the file exists (a hard link is the same file).
    id: Option<(u64, u64)>,
}

/// Every file a command depends on.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Inputs {
    files: Vec<InputFile>,
}

impl Inputs {
    pub fn new() -> Inputs {
        Inputs::default()
    }

    /// Add one input (a second mention of the same file is dropped).
    pub fn add(&mut self, what: &str, path: &Path) {
        let canonical = crate::output::canonical(path);
        let id = std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()));
        if self
            .files
            .iter()
            .any(|f| f.canonical == canonical || (id.is_some() && f.id == id))
        {
            return;
        }
        self.files.push(InputFile {
            what: what.to_string(),
            path: path.to_path_buf(),
            canonical,
            id,
        });
    }

    /// The scenario, the MJCF, every file it includes and the assets they
    /// name.
    pub fn of_run(loaded: &LoadedScenario) -> crate::Result<Inputs> {
        let mut inputs = Inputs::new();
        inputs.add("scenario", &loaded.path);
        for p in crate::scenario::included_files(&loaded.path) {
            inputs.add("scenario include", &p);
        }
        inputs.add_model(&loaded.mjcf_path)?;
        Ok(inputs)
    }

    /// The MJCF at `mjcf`, its includes and their assets. An MJCF that
    /// cannot be listed because it is missing or broken is left to MuJoCo
    /// to report in its own words when the command loads it (only the
    /// file itself is listed then); one that MuJoCo loads but that cannot
    /// be listed is an error (its includes would go unprotected), and so
    /// is an include or asset that is not a regular file (MuJoCo would
    /// block on a FIFO).
    pub fn add_model(&mut self, mjcf: &Path) -> crate::Result<()> {
        match crate::mujoco::lean::model_files(mjcf) {
            Ok(files) => {
                for (what, p) in files {
                    self.add(what, &p);
                }
                Ok(())
            }
            Err(source) => {
                let refused = source
                    .to_string()
                    .contains("not a file (MuJoCo reads it by name)");
                if !refused && (!mjcf.exists() || crate::mujoco::Model::from_xml(mjcf).is_err()) {
                    self.add("MJCF", mjcf);
                    return Ok(());
                }
                Err(crate::Error::Model {
                    file: mjcf.display().to_string(),
                    source,
                })
            }
        }
    }

    /// The input `p` is, if it is one (same path after resolving `..` and
    /// symbolic links, or the same file through a hard link).
    pub fn find(&self, p: &Path) -> Option<&InputFile> {
        let canonical = crate::output::canonical(p);
        let id = std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()));
        self.files
            .iter()
            .find(|f| f.canonical == canonical || (id.is_some() && f.id == id))
    }

    pub fn files(&self) -> &[InputFile] {
        &self.files
    }

    /// The files in `dir` (its canonical form).
    pub fn in_folder(&self, dir: &Path) -> impl Iterator<Item = &InputFile> {
        let dir = crate::output::canonical(dir);
        self.files
            .iter()
            .filter(move |f| f.canonical.parent() == Some(dir.as_path()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_folders_and_oversized_files_are_refused_without_reading() {
        let e = read(Path::new("/dev/zero"), MAX_TEXT_BYTES).unwrap_err();
        assert!(e.to_string().contains("a character device"), "{e}");
        let e = read(Path::new("/"), MAX_TEXT_BYTES).unwrap_err();
        assert!(e.to_string().contains("a folder"), "{e}");
        let dir = std::env::temp_dir().join(format!("imstwin-input-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; 2000]).unwrap();
        let e = read(&big, 1000).unwrap_err();
        assert!(e.to_string().contains("is 2000 bytes"), "{e}");
        assert_eq!(read(&big, 2000).unwrap().len(), 2000);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
