//! What a run leaves behind: an MCAP file for Foxglove (`McapLog`, the
//! Foxglove message types in `foxglove`, a URDF built from MuJoCo's kinematic
//! tree in `urdf`) and PNG plots for reports (`plot`).
//!
//! Pure Rust: nothing here talks to MuJoCo; the sim copies what it needs
//! (body poses, joint signals) into these plain types.
//!
//! A run's [`Recorder`] writes on a writer thread by default
//! ([`WriteMode::Thread`]): the step loop decides what is due at each
//! sample and queues a copy of the sample's numbers (recycled buffers,
//! a bounded queue of [`recorder::WRITER_QUEUE`] commands); the thread owns
//! the [`McapLog`] and builds, serializes, compresses and writes. The file
//! is the one the inline mode ([`WriteMode::Inline`],
//! `IMSTWIN_MCAP_WRITER=inline`) writes, record for record.

pub mod decode;
pub mod encode;
mod error;
pub mod foxglove;
pub mod live;
mod mcap_writer;
pub mod plot;
pub mod sha256;
pub mod urdf;
mod writer_thread;

pub use error::LogError;
pub use mcap_writer::{ChannelId, McapLog, McapSink, CHUNK_SIZE_BYTES, METADATA_NAME};

pub mod recorder;
pub mod report;
pub mod trace;

pub use encode::Encoding;
pub use foxglove::LogLevel;
pub use recorder::{Recorder, WriteMode};
pub use trace::Trace;
