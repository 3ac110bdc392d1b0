//! The output layer shared by every command: what an output may replace,
//! an exclusive lock per output, files written through a temporary sibling
//! renamed on finish, and stdout/stderr that end quietly on a closed pipe
//! and report a full device like any other write error.
//!
//! What an output path may be ([`classify`]):
//! - a regular file, new or existing, or a symbolic link to one in the
//!   same folder: written to `NAME.partial` beside it and renamed onto it
//!   when complete ([`Target::Replace`]), under a lock `.NAME.lock`;
//! - a character device (`/dev/null`, a terminal), a FIFO, or one of the
//!   process's own open files (`/dev/stdout`, `/dev/fd/N`): written through
//!   ([`Target::Through`]): opened for writing, never created, truncated,
//!   renamed onto or locked; the data is kept in a temporary file until it
//!   is complete and then copied in, so a reader gets a whole file or
//!   nothing;
//! - anything else is refused before any work (exit 2): a folder, a block
//!   device, a socket, a symbolic link to a file outside its folder or to
//!   nothing, and every input of the command ([`Inputs`]).
//!
//! [`plan`] checks every output of a command together before its work:
//! kinds, inputs, two outputs on one file, the locks, and opens the
//! written-through ones (a FIFO waits for its reader with SIGINT and
//! SIGTERM honoured).

use crate::error::{Error, Result};
use crate::scenario::LoadedScenario;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

pub use crate::input::canonical;

/// The command line this process was started with, for the metadata and
/// the output locks.
pub fn command_line() -> String {
    std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Where an output goes (module doc).
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A regular file at this path (the one given, or the file a symbolic
    /// link in the same folder names): `NAME.partial` renamed onto it.
    Replace(PathBuf),
    /// Written through: a character device or FIFO at `path`, or the
    /// process's open file descriptor `fd`.
    Through {
        path: PathBuf,
        fd: Option<i32>,
        kind: &'static str,
    },
}

impl Target {
    /// The file the data ends up in.
    pub fn path(&self) -> &Path {
        match self {
            Target::Replace(p) => p,
            Target::Through { path, .. } => path,
        }
    }
    pub fn is_through(&self) -> bool {
        matches!(self, Target::Through { .. })
    }
}

/// The descriptor `p` names if it is one of the process's own open files:
/// `/dev/stdout`, `/dev/stderr`, `/dev/stdin`, `/dev/fd/N`,
/// `/proc/self/fd/N`, `/proc/<our pid>/fd/N`.
fn own_fd(p: &Path) -> Option<i32> {
    let s = p.to_str()?;
    match s {
        "/dev/stdin" => return Some(0),
        "/dev/stdout" => return Some(1),
        "/dev/stderr" => return Some(2),
        _ => {}
    }
    let n = s
        .strip_prefix("/dev/fd/")
        .or_else(|| s.strip_prefix("/proc/self/fd/"))
        .or_else(|| {
            s.strip_prefix(&format!("/proc/{}/fd/", std::process::id()))
                .map(|r| r as &str)
        })?;
    n.parse().ok()
}

/// The descriptor a chain of symbolic links from `p` ends on, if any
/// (`out.mcap -> /dev/stdout -> /proc/self/fd/1`).
fn own_fd_through_links(p: &Path) -> Option<i32> {
    let mut cur = p.to_path_buf();
    for _ in 0..40 {
        if let Some(fd) = own_fd(&cur) {
            return Some(fd);
        }
        let next = std::fs::read_link(&cur).ok()?;
        cur = if next.is_absolute() {
            next
        } else {
            cur.parent().unwrap_or(Path::new("/")).join(next)
        };
    }
    None
}

fn refuse(what: &str, p: &Path, why: String) -> Error {
    Error::Usage(format!("{what} {}: {why}", p.display()))
}

/// What the output `what` at `p` may be (module doc); exit 2 for what it
/// may not.
pub fn classify(what: &str, p: &Path) -> Result<Target> {
    if let Some(fd) = own_fd_through_links(p) {
        if fd == 0 {
            return Err(refuse(
                what,
                p,
                "is the standard input; an output cannot be written there".into(),
            ));
        }
        return Ok(Target::Through {
            path: p.to_path_buf(),
            fd: Some(fd),
            kind: "an open file of this process",
        });
    }
    let link = match std::fs::symlink_metadata(p) {
        Err(_) => return Ok(Target::Replace(p.to_path_buf())),
        Ok(m) => m,
    };
    let (meta, dest) = if link.file_type().is_symlink() {
        let target = std::fs::canonicalize(p).map_err(|_| {
            refuse(
                what,
                p,
                "is a symbolic link to nothing; give the file itself (the link would be replaced by a file)"
                    .into(),
            )
        })?;
        let meta = std::fs::metadata(&target).map_err(|e| Error::output(p, e))?;
        if meta.file_type().is_file() {
            let folder = canonical(p.parent().unwrap_or(Path::new(".")));
            if target.parent() != Some(folder.as_path()) {
                return Err(refuse(
                    what,
                    p,
                    format!(
                        "is a symbolic link to {}, outside its folder; give that file itself",
                        target.display()
                    ),
                ));
            }
        }
        (meta, target)
    } else {
        (link, p.to_path_buf())
    };
    let ft = meta.file_type();
    if ft.is_file() {
        Ok(Target::Replace(dest))
    } else if ft.is_char_device() || ft.is_fifo() {
        Ok(Target::Through {
            path: dest,
            fd: None,
            kind: if ft.is_fifo() {
                "a FIFO"
            } else {
                "a character device"
            },
        })
    } else if ft.is_dir() {
        Err(refuse(
            what,
            p,
            "is a folder; give a file path (the folder is kept as it is)".into(),
        ))
    } else {
        Err(refuse(
            what,
            p,
            format!(
                "is {}; outputs are regular files, character devices (/dev/null) or FIFOs",
                crate::input::kind_of(&ft)
            ),
        ))
    }
}

/// Refuse (exit 2) any output that is an input or another output, or that
/// may not be an output at all ([`classify`]). Each entry is (what, path),
/// e.g. ("--out", "run.mcap"); both names are in the message.
pub fn check_distinct(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<()> {
    let mut ins = Inputs::new();
    for (w, p) in inputs {
        ins.add(w, p);
    }
    check_outputs(&ins, outputs).map(|_| ())
}

/// Check the outputs of a command against its inputs and each other
/// ([`classify`], inputs, one file for two outputs) without taking any
/// lock or creating anything: for the checks a command makes before it
/// loads its model; [`plan`] repeats them and takes the locks.
pub fn check(inputs: &Inputs, outputs: &[(&str, &Path)]) -> Result<()> {
    check_outputs(inputs, outputs).map(|_| ())
}

/// Classify every output and refuse inputs and outputs that meet.
fn check_outputs(inputs: &Inputs, outputs: &[(&str, &Path)]) -> Result<Vec<Target>> {
    let mut targets: Vec<Target> = Vec::new();
    for (what, p) in outputs {
        let t = classify(what, p)?;
        let hit = inputs.find(t.path()).or_else(|| match &t {
            Target::Through { fd: Some(_), .. } => None,
            _ => inputs.find(p),
        });
        if let Some(input) = hit {
            return Err(Error::Usage(format!(
                "{what} {} is the same file as {} {}: an output never overwrites an input; choose another path",
                p.display(),
                input.what,
                input.path.display()
            )));
        }
        targets.push(t);
    }
    for (i, t) in targets.iter().enumerate() {
        // Two outputs may both discard into a character device; any other
        // file can hold only one of them.
        let shared_device = matches!(
            t,
            Target::Through {
                kind: "a character device",
                ..
            }
        );
        if shared_device {
            continue;
        }
        for (j, u) in targets.iter().enumerate().skip(i + 1) {
            let same = match (t, u) {
                (Target::Through { fd: Some(a), .. }, Target::Through { fd: Some(b), .. }) => {
                    a == b
                }
                _ => canonical(t.path()) == canonical(u.path()),
            };
            if same {
                return Err(Error::Usage(format!(
                    "{} {} and {} {} are the same file: give each output its own path",
                    outputs[i].0,
                    outputs[i].1.display(),
                    outputs[j].0,
                    outputs[j].1.display()
                )));
            }
        }
    }
    Ok(targets)
}

/// Every output of a command, checked together before its work, and the
/// locks held until it ends ([`plan`]).
pub struct OutputPlan {
    pub targets: Vec<(String, PathBuf, Target)>,
    _locks: Vec<OutputLock>,
}

impl OutputPlan {
    /// The target of the output given as `p`.
    pub fn target(&self, p: &Path) -> Option<&Target> {
        self.targets
            .iter()
            .find(|(_, given, _)| given == p)
            .map(|(_, _, t)| t)
    }
}

/// Check the outputs of a command against its inputs and each other,
/// create their folders, take their locks and open the written-through
/// ones, all before any work.
pub fn plan(inputs: &Inputs, outputs: &[(&str, &Path)], command_line: &str) -> Result<OutputPlan> {
    let targets = check_outputs(inputs, outputs)?;
    let mut locks = Vec::new();
    for t in &targets {
        match t {
            Target::Replace(dest) => locks.push(OutputLock::acquire(dest, command_line)?),
            Target::Through { .. } => preopen(t)?,
        }
    }
    Ok(OutputPlan {
        targets: outputs
            .iter()
            .zip(targets)
            .map(|((w, p), t)| (w.to_string(), p.to_path_buf(), t))
            .collect(),
        _locks: locks,
    })
}

/// Written-through targets opened by [`plan`], taken by their writer.
static OPENED: Mutex<Vec<(PathBuf, File)>> = Mutex::new(Vec::new());

fn preopen(t: &Target) -> Result<()> {
    let Target::Through { path, .. } = t else {
        return Ok(());
    };
    let f = open_through(t)?;
    if let Ok(mut v) = OPENED.lock() {
        v.push((path.clone(), f));
    }
    Ok(())
}

/// Open a written-through target for writing: never created or truncated;
/// a FIFO's open waits for its reader on a helper thread, with SIGINT and
/// SIGTERM honoured.
fn open_through(t: &Target) -> Result<File> {
    let Target::Through { path, fd, .. } = t else {
        return Err(Error::output(t.path(), "not a written-through output"));
    };
    if let Some(pre) = OPENED.lock().ok().and_then(|mut v| {
        let i = v.iter().position(|(p, _)| p == path)?;
        Some(v.remove(i).1)
    }) {
        return Ok(pre);
    }
    if let Some(fd) = fd {
        use std::os::fd::{AsFd, BorrowedFd};
        let owned = match fd {
            1 => std::io::stdout().as_fd().try_clone_to_owned(),
            2 => std::io::stderr().as_fd().try_clone_to_owned(),
            // SAFETY: `fd` is a descriptor the process has open (the path
            // named it in /proc/self/fd or /dev/fd); borrowed only to dup it.
            n => unsafe { BorrowedFd::borrow_raw(*n) }.try_clone_to_owned(),
        }
        .map_err(|e| Error::output(path, e))?;
        return Ok(File::from(owned));
    }
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.clone();
    std::thread::Builder::new()
        .name("imstwin-open".into())
        .spawn(move || {
            let _ = tx.send(OpenOptions::new().write(true).open(&p));
        })
        .map_err(|e| Error::output(path, e))?;
    loop {
        match rx.recv_timeout(std::time::Duration::from_millis(50)) {
            Ok(r) => return r.map_err(|e| Error::output(path, e)),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if crate::input::stop_flag_set() {
                    return Err(Error::Stopped(format!(
                        "{}: stopped while waiting for the FIFO's reader; nothing was written",
                        path.display()
                    )));
                }
            }
            Err(_) => return Err(Error::output(path, "opening it failed")),
        }
    }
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
/// kernel drops it), so a stale lock file never blocks a later run. A
/// written-through output (a device, a FIFO) takes no lock: nothing is
/// created beside it.
pub struct OutputLock {
    held: Option<(File, PathBuf)>,
}

impl OutputLock {
    /// Take the lock for `out` (exit 2 naming the holder if another run has
    /// it). Creates `out`'s folder.
    pub fn acquire(out: &Path, command_line: &str) -> Result<OutputLock> {
        let out = match classify("output", out)? {
            Target::Replace(dest) => dest,
            Target::Through { .. } => return Ok(OutputLock { held: None }),
        };
        ensure_parent(&out)?;
        let path = lock_path(&out);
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
            let written = file
                .set_len(0)
                .and_then(|_| writeln!(file, "pid {}: {}", std::process::id(), command_line));
            if let Err(e) = written {
                // A full disk: no lock file is left behind (we hold it).
                let _ = std::fs::remove_file(&path);
                return Err(Error::output(&path, e));
            }
            return Ok(OutputLock {
                held: Some((file, path)),
            });
        }
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        if let Some((file, path)) = self.held.take() {
            // Remove while still holding the lock (see `acquire`'s inode check).
            let _ = std::fs::remove_file(&path);
            let _ = file.unlock();
        }
    }
}

static TEMP_COUNT: AtomicU64 = AtomicU64::new(0);

/// Where one output's data is until it is complete, and how it gets to its
/// target: renamed onto a regular file, copied into a written-through one.
/// Dropping it without [`Destination::commit`] leaves the data where it is
/// (an unfinished MCAP keeps its finished chunks); see [`AtomicFile`] for
/// files that are worth nothing unfinished.
#[derive(Debug)]
pub struct Destination {
    target: Target,
    tmp: PathBuf,
}

impl Destination {
    /// The destination `dest` ([`classify`]); its folder is created.
    pub fn new(dest: &Path) -> Result<Destination> {
        Self::with_tmp(dest, None)
    }

    /// As [`Destination::new`], through the temporary file `tmp` (in the
    /// destination's folder) for a regular file.
    pub fn with_tmp(dest: &Path, tmp: Option<&Path>) -> Result<Destination> {
        let target = classify("output", dest)?;
        let tmp = match &target {
            Target::Replace(d) => {
                ensure_parent(d)?;
                tmp.map(Path::to_path_buf)
                    .unwrap_or_else(|| partial_path(d))
            }
            Target::Through { path, .. } => {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "output".into());
                std::env::temp_dir().join(format!(
                    "imstwin-{}-{}-{name}.partial",
                    std::process::id(),
                    TEMP_COUNT.fetch_add(1, Ordering::Relaxed)
                ))
            }
        };
        Ok(Destination { target, tmp })
    }

    /// Where the data is written until it is committed.
    pub fn partial(&self) -> &Path {
        &self.tmp
    }

    pub fn target(&self) -> &Target {
        &self.target
    }

    /// Create the temporary file (a new one: in the system's temporary
    /// folder it must not be someone else's).
    pub fn create_file(&self) -> Result<File> {
        let mut o = OpenOptions::new();
        o.write(true).read(true);
        if self.target.is_through() {
            o.create_new(true);
        } else {
            o.create(true).truncate(true);
        }
        o.open(&self.tmp).map_err(|e| Error::output(&self.tmp, e))
    }

    /// Move the complete data to the target: rename onto a regular file,
    /// copy into a written-through one (then remove the temporary file).
    pub fn commit(self) -> Result<PathBuf> {
        match &self.target {
            Target::Replace(dest) => {
                std::fs::rename(&self.tmp, dest).map_err(|e| {
                    Error::output(
                        dest,
                        format!(
                            "renaming {} onto it: {e} (the data is in {})",
                            self.tmp.display(),
                            self.tmp.display()
                        ),
                    )
                })?;
                Ok(dest.clone())
            }
            Target::Through { path, .. } => {
                let mut out = open_through(&self.target)?;
                let mut src = File::open(&self.tmp).map_err(|e| Error::output(&self.tmp, e))?;
                std::io::copy(&mut src, &mut out)
                    .and_then(|_| out.flush())
                    .map_err(|e| {
                        Error::output(path, format!("{e} (the data is in {})", self.tmp.display()))
                    })?;
                let _ = std::fs::remove_file(&self.tmp);
                Ok(path.clone())
            }
        }
    }
}

/// The unfinished data at `p`, if there is any: an empty file is removed
/// (it holds nothing to recover) and `None` returned.
pub fn keep_partial(p: &Path) -> Option<PathBuf> {
    match std::fs::metadata(p) {
        Ok(m) if m.len() > 0 => Some(p.to_path_buf()),
        Ok(_) => {
            let _ = std::fs::remove_file(p);
            None
        }
        Err(_) => None,
    }
}

/// A file written at `dir/NAME.partial` and renamed to `dir/NAME` by
/// [`AtomicFile::commit`] (or copied into a written-through target): a
/// reader never sees a half-written `NAME`, and an earlier `NAME` stays
/// intact until the new one is complete. Dropped uncommitted (a write
/// failed), the temporary file is removed.
pub struct AtomicFile {
    file: Option<File>,
    dest: Option<Destination>,
}

impl AtomicFile {
    pub fn create(dest: &Path) -> Result<AtomicFile> {
        Self::open(Destination::new(dest)?)
    }

    /// As [`AtomicFile::create`], through the temporary file `tmp` (in
    /// `dest`'s folder).
    pub fn create_via(dest: &Path, tmp: &Path) -> Result<AtomicFile> {
        Self::open(Destination::with_tmp(dest, Some(tmp))?)
    }

    fn open(d: Destination) -> Result<AtomicFile> {
        let file = d.create_file()?;
        Ok(AtomicFile {
            file: Some(file),
            dest: Some(d),
        })
    }

    /// Where the data is until it is committed.
    pub fn partial(&self) -> &Path {
        self.dest.as_ref().map_or(Path::new(""), |d| d.partial())
    }

    pub fn file(&mut self) -> &mut File {
        self.file.as_mut().expect("AtomicFile used after commit")
    }

    /// Flush to the device and move onto the destination.
    pub fn commit(mut self) -> Result<PathBuf> {
        let file = self.file.take().expect("AtomicFile committed twice");
        let d = self.dest.take().expect("AtomicFile committed twice");
        if let Err(e) = file.sync_all() {
            let _ = std::fs::remove_file(d.partial());
            return Err(Error::output(d.partial(), e));
        }
        drop(file);
        d.commit()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(d) = self.dest.take() {
            let _ = std::fs::remove_file(d.partial());
        }
    }
}

/// Write `bytes` to `dest` through a temporary file.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_are_written_through_folders_refused() {
        assert!(matches!(
            classify("--out", Path::new("/dev/null")).unwrap(),
            Target::Through {
                fd: None,
                kind: "a character device",
                ..
            }
        ));
        assert!(matches!(
            classify("--out", Path::new("/dev/stdout")).unwrap(),
            Target::Through { fd: Some(1), .. }
        ));
        let e = classify("--out", Path::new("/tmp"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("is a folder"), "{e}");
        assert!(classify("--out", Path::new("/dev/stdin")).is_err());
    }
}

// The inputs of a command: every file it reads, so that no output lands
// on one ([`check`], [`plan`]).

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
        let canonical = crate::input::canonical(path);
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
    pub fn of_run(loaded: &LoadedScenario) -> Result<Inputs> {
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
    pub fn add_model(&mut self, mjcf: &Path) -> Result<()> {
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
                Err(Error::Model {
                    file: mjcf.display().to_string(),
                    source,
                })
            }
        }
    }

    /// The input `p` is, if it is one (same path after resolving `..` and
    /// symbolic links, or the same file through a hard link).
    pub fn find(&self, p: &Path) -> Option<&InputFile> {
        let canonical = crate::input::canonical(p);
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
        let dir = crate::input::canonical(dir);
        self.files
            .iter()
            .filter(move |f| f.canonical.parent() == Some(dir.as_path()))
    }
}
