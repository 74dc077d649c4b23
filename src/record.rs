//! The MCAP recorder: raw sample blocks on `/daq/<channel>`, results on `/spinrig/...`, the
//! `spinrig.session` metadata record and the rig config as an attachment, in zstd chunks that
//! are closed at least once a second so that a killed process loses at most the last second.
//!
//! Memory is bounded by one open chunk (a second of data, or `MAX_CHUNK_BYTES`).

use crate::proto::{FILE_DESCRIPTOR_SET, SampleBlock};
use crate::session::Session;
pub use crate::session::{CONFIG_ATTACHMENT, SESSION_METADATA};
use mcap::records::MessageHeader;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Longest time data may wait in an open chunk, by the wall clock or by the data's own clock.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);
/// An open chunk is closed once it holds this much uncompressed data.
pub const MAX_CHUNK_BYTES: u64 = 8 << 20;
/// The zstd level of the chunks: a fast (negative) level, at which zstd keeps its matches but
/// stores the literals as they are. Recorded samples are noise-like f32 words, whose literals
/// entropy coding barely shrinks: on a 170 s session level 3 makes the chunks 9 % smaller for
/// about 15 times the compression and 10 times the decompression CPU of this level (`zstd -b3`
/// against `zstd --fast=1 -b` on its chunks' data), and CPU is what a rig that records and
/// analyses hundreds of channels at 51.2 kHz runs short of. Every zstd reader reads them.
pub const ZSTD_LEVEL: i32 = -1;
/// Topic prefix of raw channels.
pub const DAQ_PREFIX: &str = "/daq/";

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{file}: cannot create the recording: {source}")]
    Create {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{file}: writing the recording failed: {}",
        crate::fault::mcap_message(source)
    )]
    Write {
        file: PathBuf,
        source: mcap::McapError,
    },
    #[error("{file}: block of channel '{channel}' is empty or has no sample rate")]
    BadBlock { file: PathBuf, channel: String },
}

/// Counts of what a recorder wrote.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RecordStats {
    pub messages: u64,
    pub blocks: u64,
    pub samples: u64,
    pub chunks_closed: u64,
}

/// Streams a session into an MCAP file.
pub struct Recorder<W: Write + Seek> {
    file: PathBuf,
    writer: mcap::Writer<W>,
    schemas: HashMap<String, u16>,
    channels: HashMap<String, u16>,
    sequence: u32,
    last_flush_wall: Instant,
    last_flush_data_ns: Option<u64>,
    open_chunk: bool,
    stats: RecordStats,
}

impl Recorder<BufWriter<File>> {
    /// Creates `path` and writes the header, the session metadata and the config attachment.
    pub fn create(path: &Path, session: &Session) -> Result<Self, RecordError> {
        Self::create_with(
            path,
            session.metadata(),
            &session.config_toml,
            session.start_ns,
        )
    }

    /// `create`, but only if nothing is at `path` yet (an existing file is an error of kind
    /// `AlreadyExists`, and stays as it is).
    pub fn create_new(path: &Path, session: &Session) -> Result<Self, RecordError> {
        let file = File::options().write(true).create_new(true).open(path);
        Self::on_file(
            file,
            path,
            session.metadata(),
            &session.config_toml,
            session.start_ns,
        )
    }

    /// `create` with a metadata record as given (a recording whose session record is not a
    /// spinrig session, re-recorded as it is) and the config text (`""`: none).
    pub fn create_with(
        path: &Path,
        metadata: BTreeMap<String, String>,
        config_toml: &str,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        Self::on_file(File::create(path), path, metadata, config_toml, start_ns)
    }

    fn on_file(
        file: std::io::Result<File>,
        path: &Path,
        metadata: BTreeMap<String, String>,
        config_toml: &str,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        let file = file.map_err(|source| RecordError::Create {
            file: path.to_path_buf(),
            source,
        })?;
        Self::with_metadata(
            BufWriter::with_capacity(1 << 20, file),
            path,
            metadata,
            config_toml,
            start_ns,
        )
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording on `w`; `name` names it in errors.
    pub fn new(w: W, name: &Path, session: &Session) -> Result<Self, RecordError> {
        Self::with_metadata(
            w,
            name,
            session.metadata(),
            &session.config_toml,
            session.start_ns,
        )
    }

    fn with_metadata(
        w: W,
        name: &Path,
        metadata: BTreeMap<String, String>,
        config_toml: &str,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        let file = name.to_path_buf();
        let err = |source| RecordError::Write {
            file: file.clone(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // mcap takes the level as a u32 and hands zstd `level as i32`: the bits of a
            // negative level come back unchanged (`chunks_are_written_at_the_fast_level`)
            .compression_level(ZSTD_LEVEL as u32)
            .chunk_size(Some(MAX_CHUNK_BYTES))
            .profile("spinrig")
            .library(format!("spinrig {}", env!("CARGO_PKG_VERSION")))
            .create(w)
            .map_err(err)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: SESSION_METADATA.into(),
                metadata,
            })
            .map_err(err)?;
        writer
            .attach(&mcap::Attachment {
                log_time: start_ns,
                create_time: start_ns,
                name: CONFIG_ATTACHMENT.into(),
                media_type: "application/toml".into(),
                data: std::borrow::Cow::Borrowed(config_toml.as_bytes()),
            })
            .map_err(err)?;
        writer.flush().map_err(err)?;
        Ok(Self {
            file,
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
            last_flush_wall: Instant::now(),
            last_flush_data_ns: None,
            open_chunk: false,
            stats: RecordStats::default(),
        })
    }

    fn err(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            file: self.file.clone(),
            source,
        }
    }

    /// Adds the channel of a topic not seen yet (and its schema, if new).
    fn new_channel(&mut self, topic: &str, schema: &str) -> Result<u16, RecordError> {
        let schema_id = match self.schemas.get(schema) {
            Some(&id) => id,
            None => {
                let id = self
                    .writer
                    .add_schema(schema, "protobuf", FILE_DESCRIPTOR_SET)
                    .map_err(|e| self.err(e))?;
                self.schemas.insert(schema.to_string(), id);
                id
            }
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, "protobuf", &BTreeMap::new())
            .map_err(|e| self.err(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Records a raw block on `/daq/<channel>`, logged at its `t0_ns`.
    pub fn write_block(&mut self, block: &SampleBlock) -> Result<(), RecordError> {
        if block.samples.is_empty() || block.sample_rate_hz.is_nan() || block.sample_rate_hz <= 0.0
        {
            return Err(RecordError::BadBlock {
                file: self.file.clone(),
                channel: block.channel.clone(),
            });
        }
        let topic = format!("{DAQ_PREFIX}{}", block.channel);
        self.write(&topic, block, block.t0_ns)?;
        self.stats.blocks += 1;
        self.stats.samples += block.samples.len() as u64;
        Ok(())
    }

    /// Records any spinrig message on `topic` at `log_time_ns`.
    pub fn write<M: prost::Message + prost::Name>(
        &mut self,
        topic: &str,
        message: &M,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        let channel_id = match self.channels.get(topic) {
            Some(&id) => id,
            None => self.new_channel(topic, &M::full_name())?,
        };
        let data = message.encode_to_vec();
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| self.err(e))?;
        self.stats.messages += 1;
        self.open_chunk = true;
        let data_start = *self.last_flush_data_ns.get_or_insert(log_time_ns);
        let data_age = Duration::from_nanos(log_time_ns.saturating_sub(data_start));
        if data_age >= FLUSH_INTERVAL || self.last_flush_wall.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Records a results message on its topic.
    pub fn write_result(
        &mut self,
        topic: &str,
        message: &crate::analysis::ResultMessage,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        crate::analysis::each_message!(message, m => self.write(topic, m, log_time_ns))
    }

    /// Closes the open chunk and pushes it to the file.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if self.open_chunk {
            self.writer.flush().map_err(|e| self.err(e))?;
            self.stats.chunks_closed += 1;
            self.open_chunk = false;
        }
        self.last_flush_wall = Instant::now();
        self.last_flush_data_ns = None;
        Ok(())
    }

    /// Writes a metadata record (e.g. ingest counts at the end of a session).
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: name.into(),
                metadata,
            })
            .map_err(|e| self.err(e))
    }

    pub fn stats(&self) -> &RecordStats {
        &self.stats
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        self.flush()?;
        self.writer.finish().map_err(|e| self.err(e))?;
        let mut inner = self.writer.into_inner();
        inner.flush().map_err(|e| RecordError::Write {
            file: self.file.clone(),
            source: e.into(),
        })?;
        Ok(self.stats)
    }
}
