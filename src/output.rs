//! Output safety shared by every command: outputs that never clobber
//! inputs, an exclusive lock per output, files written through a temporary
//! sibling renamed on finish, and stdout/stderr that end quietly on a closed
//! pipe and report a full device like any other write error.

use crate::error::{Error, Result};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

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

/// Refuse (exit 2) any output that is an input or another output. Each
/// entry is (what, path), e.g. ("--out", "run.mcap"); both names are in the
/// message.
pub fn check_distinct(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<()> {
    for (i, (what, p)) in outputs.iter().enumerate() {
        let c = canonical(p);
        for (iw, ip) in inputs {
            if canonical(ip) == c {
                return Err(Error::Usage(format!(
                    "{what} {} is the same file as {iw} {}: an output never overwrites an input; choose another path",
                    p.display(),
                    ip.display()
                )));
            }
        }
        for (ow, op) in &outputs[i + 1..] {
            if canonical(op) == c {
                return Err(Error::Usage(format!(
                    "{what} {} and {ow} {} are the same file: give each output its own path",
                    p.display(),
                    op.display()
                )));
            }
        }
    }
    Ok(())
}

/// `dir/.NAME.lock` for an output `dir/NAME`.
fn lock_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!(".{name}.lock"))
}

/// The temporary sibling an output is written to until it is finished:
/// `dir/NAME.partial`.
pub fn partial_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    out.with_file_name(name)
}

fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::output(dir, e))?;
    }
    Ok(())
}

/// An exclusive lock on one output path, held from before the work starts
/// until the output is finished. The lock is an advisory `flock` on
/// `dir/.NAME.lock`, which holds the holder's pid and command line and is
/// removed on drop. A process that dies releases its lock with it (the
/// kernel drops it), so a stale lock file never blocks a later run.
pub struct OutputLock {
    file: File,
    path: PathBuf,
}

impl OutputLock {
    /// Take the lock for `out` (exit 2 naming the holder if another run has
    /// it). Creates `out`'s folder.
    pub fn acquire(out: &Path, command_line: &str) -> Result<OutputLock> {
        ensure_parent(out)?;
        let path = lock_path(out);
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| Error::output(&path, e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    let _ = file.read_to_string(&mut holder);
                    let holder = holder.trim();
                    return Err(Error::Usage(format!(
                        "{}: another imstwin run is writing this output ({}); wait for it to end or choose another path",
                        out.display(),
                        if holder.is_empty() { "holder unknown" } else { holder }
                    )));
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(Error::output(&path, e)),
            }
            // The previous holder may have removed the file between our open
            // and our lock: then we hold a lock on an orphan; start again.
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            file.set_len(0).map_err(|e| Error::output(&path, e))?;
            writeln!(file, "pid {}: {}", std::process::id(), command_line)
                .map_err(|e| Error::output(&path, e))?;
            return Ok(OutputLock { file, path });
        }
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Remove while still holding the lock (see `acquire`'s inode check).
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// A file written at `dir/NAME.partial` and renamed to `dir/NAME` by
/// [`AtomicFile::commit`]: a reader never sees a half-written `NAME`, and
/// an earlier `NAME` stays intact until the new one is complete.
pub struct AtomicFile {
    file: Option<File>,
    tmp: PathBuf,
    dest: PathBuf,
}

impl AtomicFile {
    pub fn create(dest: &Path) -> Result<AtomicFile> {
        Self::create_via(dest, &partial_path(dest))
    }

    /// As [`AtomicFile::create`], through the temporary file `tmp` (in
    /// `dest`'s folder).
    pub fn create_via(dest: &Path, tmp: &Path) -> Result<AtomicFile> {
        ensure_parent(dest)?;
        let tmp = tmp.to_path_buf();
        let file = File::create(&tmp).map_err(|e| Error::output(&tmp, e))?;
        Ok(AtomicFile {
            file: Some(file),
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// Where the data is until it is committed.
    pub fn partial(&self) -> &Path {
        &self.tmp
    }

    pub fn file(&mut self) -> &mut File {
        self.file.as_mut().expect("AtomicFile used after commit")
    }

    /// Write, flush to the device and rename onto the destination.
    pub fn commit(mut self) -> Result<PathBuf> {
        let file = self.file.take().expect("AtomicFile committed twice");
        file.sync_all().map_err(|e| Error::output(&self.tmp, e))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.dest).map_err(|e| {
            Error::output(
                &self.dest,
                format!(
                    "renaming {} onto it: {e} (the data is in {})",
                    self.tmp.display(),
                    self.tmp.display()
                ),
            )
        })?;
        Ok(self.dest.clone())
    }
}

/// Write `bytes` to `dest` through a temporary sibling.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(dest)?;
    let tmp = f.partial().to_path_buf();
    f.file()
        .write_all(bytes)
        .map_err(|e| Error::output(&tmp, e))?;
    f.commit().map(|_| ())
}

/// Pretty JSON (one trailing newline) to `dest`, atomically.
pub fn write_json(dest: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::output(dest, e))?;
    write_atomic(dest, (text + "\n").as_bytes())
}

static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);

/// Print to stdout. A closed pipe (`| head`) ends printing quietly for the
/// rest of the process (the command goes on and writes its files); any
/// other error (a full device) is an output error.
pub fn print(text: &str) -> Result<()> {
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return Ok(());
    }
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            STDOUT_CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(Error::output(Path::new("<stdout>"), e)),
    }
}

/// Print to stderr, ignoring every error (there is nowhere left to report
/// it).
pub fn eprint(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(text.as_bytes()).and_then(|_| err.flush());
}
