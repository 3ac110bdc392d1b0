//! A writer thread that owns a log's state and applies the commands it is
//! sent, in order, through a bounded channel (memory stays bounded; a slow
//! disk holds the sender back), with a second channel that hands used
//! buffers back for reuse so that the sending loop does not allocate.
//!
//! Commands cross in batches of `batch`: each send to a thread that sleeps
//! in `recv` is a `futex` wake (on this VM a few microseconds of the
//! sender's time and an IPI; a logged 12 s run made ~1,950 futex calls
//! with one command per message), so the sender keeps up to `batch`
//! commands and hands them over together. [`WriterThread::finish`] and
//! dropping the sender hand over what is pending first.
//!
//! Errors: the first error of [`Serve::apply`] (or a panic on the thread)
//! is kept in a shared slot and flagged at once; the thread then stops
//! applying commands, drops the receiver (so a blocked sender wakes) and
//! drops its state (which, for an MCAP, finishes the file as far as it
//! can, errors unchecked, exactly as dropping it on the caller's thread
//! would). The sender sees the flag on its next call.

use super::LogError;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;

/// What a writer thread runs: a state that applies commands.
pub(crate) trait Serve: Send + 'static {
    type Command: Send + 'static;
    /// A buffer a command carries and that is handed back after use.
    type Spare: Send + 'static;
    /// Apply one command; a used buffer goes to `spare`.
    fn apply(
        &mut self,
        cmd: Self::Command,
        spare: &mut dyn FnMut(Self::Spare),
    ) -> Result<(), LogError>;
    /// The last command: finish the output, checking every step.
    fn finish(self) -> Result<(), LogError>;
    /// Records written so far.
    fn written(&self) -> u64;
}

/// What the thread and the sender share.
struct Shared {
    /// Set as soon as `error` holds an error.
    failed: AtomicBool,
    error: Mutex<Option<LogError>>,
    written: AtomicU64,
}

enum Message<C> {
    Commands(Vec<C>),
    Finish,
}

/// The sending side of a writer thread. Dropping it closes the channel,
/// lets the thread apply what is queued, drop its state, and joins it.
pub(crate) struct WriterThread<S: Serve> {
    tx: Option<SyncSender<Message<S::Command>>>,
    spares: Receiver<S::Spare>,
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
    path: PathBuf,
    /// Commands not yet handed over (at most `batch`).
    pending: Vec<S::Command>,
    batch: usize,
}

/// The text of a panic's payload.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

impl<S: Serve> WriterThread<S> {
    /// Move `state` onto a new thread named `name`, with room for
    /// `capacity` commands in flight, handed over `batch` at a time (so
    /// at most `capacity + batch` are queued and pending). `path` names the
    /// output in errors.
    pub fn spawn(
        state: S,
        capacity: usize,
        batch: usize,
        name: &str,
        path: PathBuf,
    ) -> Result<WriterThread<S>, LogError> {
        let batch = batch.clamp(1, capacity.max(1));
        let (tx, rx) = mpsc::sync_channel::<Message<S::Command>>((capacity / batch).max(1));
        // One more than can be in flight: handing a buffer back never blocks.
        let (spare_tx, spares) = mpsc::sync_channel::<S::Spare>(capacity + 2);
        let shared = Arc::new(Shared {
            failed: AtomicBool::new(false),
            error: Mutex::new(None),
            written: AtomicU64::new(0),
        });
        let thread_shared = shared.clone();
        let thread_path = path.clone();
        let handle = std::thread::Builder::new()
            .name(name.to_string())
            .spawn(move || run(state, rx, spare_tx, &thread_shared, thread_path))
            .map_err(|source| LogError::Io {
                path: path.clone(),
                action: "starting the MCAP writer thread",
                source,
            })?;
        Ok(WriterThread {
            tx: Some(tx),
            spares,
            shared,
            handle: Some(handle),
            path,
            pending: Vec::with_capacity(batch),
            batch,
        })
    }

    /// A used buffer handed back by the thread, if one is waiting.
    pub fn spare(&self) -> Option<S::Spare> {
        self.spares.try_recv().ok()
    }

    /// Whether the thread has failed (one atomic load).
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::Acquire)
    }

    /// The thread's error, taken out of the shared slot (`None` if it has
    /// not failed, or the error was taken before).
    pub fn take_error(&self) -> Option<LogError> {
        self.shared
            .error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
    }

    /// Queue `cmd`: kept until `batch` are pending, then handed over (which
    /// waits while the queue is full). Fails when the thread has stopped:
    /// its error, or a [`LogError::WriterThread`].
    pub fn send(&mut self, cmd: S::Command) -> Result<(), LogError> {
        if self.tx.is_none() {
            return Err(self.gone("the thread was already finished"));
        }
        self.pending.push(cmd);
        if self.pending.len() >= self.batch {
            self.hand_over()?;
        }
        Ok(())
    }

    /// Hand the pending commands to the thread.
    fn hand_over(&mut self) -> Result<(), LogError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let Some(tx) = self.tx.as_ref() else {
            return Err(self.gone("the thread was already finished"));
        };
        let cmds = std::mem::replace(&mut self.pending, Vec::with_capacity(self.batch));
        if tx.send(Message::Commands(cmds)).is_err() {
            // The thread dropped its receiver: it stopped. Its outcome is in
            // the shared slot once it has ended.
            self.join();
            return Err(self
                .take_error()
                .unwrap_or_else(|| self.gone("the thread stopped")));
        }
        Ok(())
    }

    /// Records written so far (as last reported by the thread).
    pub fn written(&self) -> u64 {
        self.shared.written.load(Ordering::Relaxed)
    }

    /// Apply what is queued, finish the output on the thread, join it and
    /// return its outcome.
    pub fn finish(mut self) -> Result<(), LogError> {
        // A failed hand-over leaves its error in the shared slot (or tx gone).
        let _ = self.hand_over();
        let sent = match self.tx.take() {
            Some(tx) => tx.send(Message::Finish).is_ok(),
            None => false,
        };
        self.join();
        match self.take_error() {
            Some(e) => Err(e),
            None if sent => Ok(()),
            None => Err(self.gone("the thread stopped before the log was finished")),
        }
    }

    fn gone(&self, why: &str) -> LogError {
        LogError::WriterThread {
            path: self.path.clone(),
            message: why.to_string(),
        }
    }

    fn join(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            // The thread catches its panics; a join error cannot carry more.
            let _ = h.join();
        }
    }
}

impl<S: Serve> Drop for WriterThread<S> {
    /// Close the channel: the thread applies what is queued, then drops its
    /// state (an MCAP is finished, errors unchecked, as on the caller's
    /// thread); wait for it.
    fn drop(&mut self) {
        let _ = self.hand_over();
        self.join();
    }
}

/// The thread's body.
fn run<S: Serve>(
    mut state: S,
    rx: Receiver<Message<S::Command>>,
    spare_tx: SyncSender<S::Spare>,
    shared: &Shared,
    path: PathBuf,
) {
    let fail = |e: LogError| {
        *shared.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
        shared.failed.store(true, Ordering::Release);
    };
    let served = catch_unwind(AssertUnwindSafe(|| -> Result<bool, LogError> {
        let mut give_back = |b: S::Spare| match spare_tx.try_send(b) {
            Ok(()) | Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {}
        };
        for msg in rx.iter() {
            match msg {
                Message::Commands(cmds) => {
                    for cmd in cmds {
                        state.apply(cmd, &mut give_back)?;
                    }
                    shared.written.store(state.written(), Ordering::Relaxed);
                }
                Message::Finish => return Ok(true),
            }
        }
        // The sender went away without finishing (dropped, e.g. while a
        // panic unwinds on its thread): everything queued was applied.
        Ok(false)
    }));
    let panicked = |p: Box<dyn std::any::Any + Send>| LogError::WriterThread {
        path: path.clone(),
        message: format!("panicked: {}", panic_text(&*p)),
    };
    match served {
        Ok(Ok(true)) => {
            drop(rx);
            match catch_unwind(AssertUnwindSafe(|| state.finish())) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => fail(e),
                Err(p) => fail(panicked(p)),
            }
        }
        Ok(Ok(false)) => {
            drop(rx);
            let _ = catch_unwind(AssertUnwindSafe(|| drop(state)));
        }
        Ok(Err(e)) => {
            fail(e);
            drop(rx);
            let _ = catch_unwind(AssertUnwindSafe(|| drop(state)));
        }
        Err(p) => {
            fail(panicked(p));
            drop(rx);
            let _ = catch_unwind(AssertUnwindSafe(|| drop(state)));
        }
    }
}
