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

use std::io::Read;
use std::os::unix::fs::FileTypeExt;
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
pub fn for_each_line<E: From<InputError>>(
    path: &Path,
    mut f: impl FnMut(usize, &str, u64) -> Result<(), E>,
) -> Result<(), E> {
    use std::io::BufRead;
    let file = path.display().to_string();
    let bad = |message: String| {
        E::from(InputError::Bad {
            file: file.clone(),
            message,
        })
    };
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

/// The absolute, symlink-free form of `p`, also for a file that does not
/// exist yet (its folder is resolved; a missing folder is taken as given,
/// made absolute).
pub fn canonical(p: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(p) {
        return c;
    }
    let abs = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    };
    match (abs.parent(), abs.file_name()) {
        (Some(dir), Some(name)) if !dir.as_os_str().is_empty() => canonical(dir).join(name),
        _ => abs,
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
