//! A streaming MCAP writer for JSON-encoded channels.
//!
//! Messages go into zstd-compressed chunks of about [`CHUNK_SIZE_BYTES`]
//! (uncompressed). A chunk is written to disk as soon as it is full, so a
//! crash loses at most the last chunk (a few seconds of a run) and memory
//! stays bounded by one chunk plus its message index, whatever the length of
//! the run. The summary (channel list, statistics, chunk and attachment
//! indexes) is written by [`McapLog::finish`], or, errors unchecked, when an
//! `McapLog` is dropped (e.g. while a panic unwinds). A killed process
//! leaves no summary, but its finished chunks still read linearly
//! (`mcap::read::Options::IgnoreEndMagic`, or `mcap recover`).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use serde::Serialize;

use super::LogError;

/// The id of a channel in one [`McapLog`], as returned by [`McapLog::channel`].
pub type ChannelId = u16;

/// Target uncompressed size of one chunk [bytes]. At the twin's logging rate
/// (~10 channels at 100 Hz plus /tf at 50 Hz, ~300 B per message) a chunk
/// fills in about three seconds of simulated time.
pub const CHUNK_SIZE_BYTES: u64 = 1024 * 1024;

/// Name of the metadata record written by [`McapLog::create`].
pub const METADATA_NAME: &str = "imstwin";

/// Message encoding of every channel.
const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every schema.
const SCHEMA_ENCODING: &str = "jsonschema";

/// Where an [`McapLog`] writes: a file, or (for fault-injection tests) any
/// seekable sink.
pub trait McapSink: Write + Seek + Send {
    /// Push everything written to stable storage (`fsync` for a file).
    fn sync(&mut self) -> std::io::Result<()>;
}

impl McapSink for File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_all()
    }
}

/// What the log remembers about one of its channels.
struct ChannelState {
    topic: String,
    /// Sequence number of the next message on this channel.
    next_sequence: u32,
}

/// An MCAP file being written: JSON messages on channels with JSON Schemas,
/// attachments and one metadata record.
///
/// ```no_run
/// # use std::collections::BTreeMap;
/// # use imstwin::log::{McapLog, foxglove::{FoxgloveSchema, RobotDescription}};
/// let mut log = McapLog::create("run.mcap".as_ref(), &BTreeMap::new())?;
/// let ch = log.channel("/robot_description", RobotDescription::NAME, RobotDescription::JSON_SCHEMA)?;
/// log.write(ch, 0, &RobotDescription { data: "<robot name=\"x\"/>".into() })?;
/// log.finish()?;
/// # Ok::<(), imstwin::log::LogError>(())
/// ```
pub struct McapLog {
    writer: mcap::Writer<BufWriter<Box<dyn McapSink>>>,
    path: PathBuf,
    channels: BTreeMap<ChannelId, ChannelState>,
    /// Reused for every message so that serializing allocates nothing once
    /// it has grown to the largest message.
    buf: Vec<u8>,
}

impl McapLog {
    /// Creates (truncates) the file at `path` and writes the header and a
    /// metadata record named [`METADATA_NAME`] holding `metadata`
    /// (scenario name, controller, git revision, ...).
    pub fn create(path: &Path, metadata: &BTreeMap<String, String>) -> Result<Self, LogError> {
        Self::create_with_profile(path, metadata, "")
    }

    /// As [`McapLog::create`], with the header's `profile` (`ros2` for a
    /// ROS 2 bag).
    pub fn create_with_profile(
        path: &Path,
        metadata: &BTreeMap<String, String>,
        profile: &str,
    ) -> Result<Self, LogError> {
        let file = File::create(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            action: "creating the MCAP file",
            source,
        })?;
        Self::with_sink_profile(Box::new(file), path, metadata, profile)
    }

    /// As [`McapLog::create`], into any sink; `path` only names it in
    /// errors. Used by the fault-injection tests (a sink that fails after N
    /// bytes).
    pub fn with_sink(
        sink: Box<dyn McapSink>,
        path: &Path,
        metadata: &BTreeMap<String, String>,
    ) -> Result<Self, LogError> {
        Self::with_sink_profile(sink, path, metadata, "")
    }

    /// As [`McapLog::with_sink`], with the header's `profile`.
    pub fn with_sink_profile(
        sink: Box<dyn McapSink>,
        path: &Path,
        metadata: &BTreeMap<String, String>,
        profile: &str,
    ) -> Result<Self, LogError> {
        // Single-threaded compression: no hidden worker threads next to the
        // step loop (and rayon in parameter sweeps). Compressing a 60 s run
        // this way costs ~0.1 s.
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Level 1: the profile of a logged run showed zstd's default
            // level at ~15 % of the run; level 1 compresses this JSON almost
            // as well at a fraction of the cost.
            .compression_level(1)
            .chunk_size(Some(CHUNK_SIZE_BYTES))
            .compression_threads(0)
            .profile(profile)
            .library(concat!("imstwin/", env!("CARGO_PKG_VERSION")));
        let writer = options
            .create(BufWriter::new(sink))
            .map_err(|e| mcap_error(path, "header".to_string(), e))?;
        let mut log = Self {
            writer,
            path: path.to_path_buf(),
            channels: BTreeMap::new(),
            buf: Vec::with_capacity(4096),
        };
        log.writer
            .write_metadata(&Metadata {
                name: METADATA_NAME.to_string(),
                metadata: metadata.clone(),
            })
            .map_err(|e| mcap_error(path, "metadata record".to_string(), e))?;
        Ok(log)
    }

    /// Registers a JSON channel on `topic` whose messages follow the JSON
    /// Schema `json_schema` named `schema_name` (e.g. `foxglove.FrameTransforms`).
    ///
    /// Identical schemas are stored once; registering the same topic with the
    /// same schema again returns the same id.
    pub fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        json_schema: &str,
    ) -> Result<ChannelId, LogError> {
        self.channel_with(
            topic,
            schema_name,
            SCHEMA_ENCODING,
            json_schema.as_bytes(),
            MESSAGE_ENCODING,
        )
    }

    /// Registers a channel on `topic` with any schema and message encoding
    /// (`protobuf`, `cdr`, ...; see [`crate::log::encode`]).
    pub fn channel_with(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema: &[u8],
        message_encoding: &str,
    ) -> Result<ChannelId, LogError> {
        let schema_id = self
            .writer
            .add_schema(schema_name, schema_encoding, schema)
            .map_err(|e| mcap_error(&self.path, format!("schema {schema_name}"), e))?;
        let id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| mcap_error(&self.path, format!("channel {topic}"), e))?;
        self.channels.entry(id).or_insert_with(|| ChannelState {
            topic: topic.to_string(),
            next_sequence: 0,
        });
        Ok(id)
    }

    /// Writes an encoded message on channel `ch` at `log_time_ns`.
    pub fn write_bytes(
        &mut self,
        ch: ChannelId,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), LogError> {
        let Some(state) = self.channels.get_mut(&ch) else {
            return Err(LogError::UnknownChannel {
                path: self.path.clone(),
                channel: ch,
            });
        };
        let header = MessageHeader {
            channel_id: ch,
            sequence: state.next_sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        state.next_sequence = state.next_sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_error(&self.path, format!("message on {}", state.topic), e))
    }

    /// The topic of channel `ch` (for errors).
    pub fn topic(&self, ch: ChannelId) -> &str {
        self.channels.get(&ch).map_or("", |c| c.topic.as_str())
    }

    /// Serializes `msg` to JSON and writes it on channel `ch` at
    /// `log_time_ns` [ns of simulated time] (also used as publish time).
    pub fn write<T: Serialize>(
        &mut self,
        ch: ChannelId,
        log_time_ns: u64,
        msg: &T,
    ) -> Result<(), LogError> {
        let Some(state) = self.channels.get_mut(&ch) else {
            return Err(LogError::UnknownChannel {
                path: self.path.clone(),
                channel: ch,
            });
        };
        // Serialize into the reused buffer.
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).map_err(|e| LogError::Serialize {
            path: self.path.clone(),
            topic: state.topic.clone(),
            message: e.to_string(),
        })?;
        let header = MessageHeader {
            channel_id: ch,
            sequence: state.next_sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        state.next_sequence = state.next_sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| mcap_error(&self.path, format!("message on {}", state.topic), e))
    }

    /// Stores a file (a plot, the scenario TOML, the MJCF) in the log.
    /// This closes the current chunk, so attach at the start or the end of a
    /// run rather than at every step.
    /// Attach a file: `log_time_ns` on the run's clock (simulated time),
    /// `create_time_ns` when its content was made (wall clock, Unix ns).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        log_time_ns: u64,
        create_time_ns: u64,
    ) -> Result<(), LogError> {
        let attachment = mcap::Attachment {
            log_time: log_time_ns,
            create_time: create_time_ns,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: Cow::Borrowed(data),
        };
        self.writer
            .attach(&attachment)
            .map_err(|e| mcap_error(&self.path, format!("attachment {name}"), e))
    }

    /// Closes the current chunk and flushes it to the file, so that a reader
    /// (or a crash) sees everything written so far.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.writer
            .flush()
            .map_err(|e| mcap_error(&self.path, "flush".to_string(), e))
    }

    /// Writes the last chunk, the summary and the footer, then flushes and
    /// syncs the file, returning every error on the way. (Dropping an
    /// `McapLog` instead also finishes the file, but swallows errors.)
    pub fn finish(self) -> Result<(), LogError> {
        let Self {
            mut writer, path, ..
        } = self;
        writer
            .finish()
            .map_err(|e| mcap_error(&path, "summary and footer".to_string(), e))?;
        let mut file = writer.into_inner().into_inner().map_err(|e| LogError::Io {
            path: path.clone(),
            action: "flushing the MCAP file",
            source: e.into_error(),
        })?;
        file.sync().map_err(|source| LogError::Io {
            path,
            action: "syncing the MCAP file",
            source,
        })
    }
}

/// Wraps an error of the mcap crate, keeping only its text (with the texts
/// of its sources: mcap's I/O variant says no more than "I/O error").
fn mcap_error(path: &Path, action: String, e: mcap::McapError) -> LogError {
    let mut message = e.to_string();
    let mut source = std::error::Error::source(&e);
    while let Some(inner) = source {
        message.push_str(": ");
        message.push_str(&inner.to_string());
        source = inner.source();
    }
    LogError::Mcap {
        path: path.to_path_buf(),
        action,
        message,
    }
}
