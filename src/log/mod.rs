//! What a run leaves behind: an MCAP file for Foxglove and the plots and
//! tables of a comparison. Reads the twin's [`Sample`](crate::sim::Sample)s
//! and its [`MachineInfo`](crate::sim::MachineInfo); nothing here talks
//! to MuJoCo.
//!
//! - `recorder`: what is due at each sample (log and tf rates, `/scene`
//!   through `scene_schedule`), handed to the `writer` inline or on a
//!   writer thread (`writer_thread`);
//! - `writer`: builds the messages (`messages`, `scene`) and writes them
//!   with `mcap_writer` ([`McapLog`]);
//! - `encode`: the wire format of every channel of a file ([`Encoding`]:
//!   JSON, protobuf with Foxglove's schemas, ROS 2 CDR); `decode`: every
//!   encoding read back exactly (the export); `live`: the same messages
//!   served to Foxglove over its WebSocket protocol while the run goes;
//! - `foxglove`: the wire types and their JSON schemas; `precision`: the
//!   decimal places each signal is written with; `meta`: the build's and
//!   the run's metadata;
//! - `urdf`: the URDF of the machine's plain description;
//! - `trace`, `report`, `plot`: the decimated in-memory trace, compare's
//!   tables and PNG plots.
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
pub mod messages;
pub mod meta;
pub mod plot;
pub mod precision;
pub mod scene;
pub mod scene_schedule;
pub mod urdf;
mod writer;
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
