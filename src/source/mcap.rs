//! Streaming reader of spinrig recordings (MCAP): sample blocks, other messages, metadata and
//! attachments in file order, with memory bounded by the largest chunk. A chunk that fails its
//! CRC or does not decompress is skipped whole and listed (`ReadStats::damaged_chunks`), and
//! the chunks after it are read; where the file's framing itself is broken (a torn end, a
//! damaged record length) it stops, says where, and, when the file still has its summary, how
//! much was lost.

use crate::proto::SampleBlock;
use crate::record::DAQ_PREFIX;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use prost::Name;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum McapReadError {
    #[error("{file}: cannot open the recording: {source}")]
    Open {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}: damaged at or after byte {offset}: {message}")]
    Damaged {
        file: PathBuf,
        offset: u64,
        message: String,
    },
    #[error(
        "{file}: message {sequence} on '{topic}' (log time {log_time_ns} ns) is not a valid \
         {schema}: {message}"
    )]
    Decode {
        file: PathBuf,
        topic: String,
        sequence: u32,
        log_time_ns: u64,
        schema: String,
        message: String,
    },
    #[error(
        "{file}: message {sequence} on '{topic}' (log time {log_time_ns} ns) is a block of channel '{channel}': a /daq/ topic carries its own channel's blocks"
    )]
    WrongChannel {
        file: PathBuf,
        topic: String,
        sequence: u32,
        log_time_ns: u64,
        channel: String,
    },
    #[error("{file}: topic '{topic}' must carry protobuf {expected}, it carries {found}")]
    WrongSchema {
        file: PathBuf,
        topic: String,
        expected: String,
        found: String,
    },
}

/// One record of a recording, owned.
#[derive(Clone, Debug)]
pub enum Item {
    /// A raw block from a `/daq/<channel>` topic.
    Block(SampleBlock),
    /// Any other message on a spinrig topic (`/spinrig/...`), still encoded.
    Message {
        topic: String,
        schema: String,
        log_time_ns: u64,
        data: Vec<u8>,
    },
    Metadata {
        name: String,
        metadata: BTreeMap<String, String>,
    },
    Attachment {
        name: String,
        media_type: String,
        data: Vec<u8>,
    },
}

/// What a reader has seen so far.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ReadStats {
    pub messages: u64,
    pub bytes_read: u64,
    /// Messages on topics that are neither `/daq/...` nor `/spinrig/...`, skipped, per topic.
    pub skipped_topics: BTreeMap<String, u64>,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
    /// The file ended with its summary and footer.
    pub complete: bool,
    /// Chunks skipped because they were damaged (the chunks after them were read).
    pub damaged_chunks: Vec<ChunkDamage>,
}

/// The records of a chunk, decompressed and checked here rather than by the mcap crate's
/// chunk reader, whose record lengths are unbounded: every size the file states is bounded
/// before it becomes an allocation.
fn chunk_records(
    header: &mcap::records::ChunkHeader,
    data: &[u8],
    scratch: &mut Vec<u8>,
    out: &mut Vec<(u8, std::ops::Range<usize>)>,
) -> Result<(), String> {
    if header.uncompressed_size > CHUNK_LIMIT {
        return Err(format!(
            "uncompressed size {} is over the {CHUNK_LIMIT}-byte limit",
            header.uncompressed_size
        ));
    }
    let size = header.uncompressed_size as usize;
    let plain: &[u8] = match header.compression.as_str() {
        "" => {
            scratch.clear();
            scratch.extend_from_slice(data);
            scratch
        }
        "zstd" => {
            scratch.clear();
            scratch.reserve(size);
            zstd::bulk::Decompressor::new()
                .and_then(|mut d| d.decompress_to_buffer(data, scratch))
                .map_err(|e| format!("zstd: {e}"))?;
            scratch
        }
        other => return Err(format!("compression '{other}' is not supported")),
    };
    if plain.len() != size {
        return Err(format!(
            "{} bytes uncompressed where the header says {size}",
            plain.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(plain);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "CRC {crc:08x} where the header says {:08x}",
                header.uncompressed_crc
            ));
        }
    }
    // every record checked now, so that a damaged chunk is skipped whole; each is parsed
    // again from the kept buffer when it is handed out
    let mut at = 0;
    while at < plain.len() {
        let rest = &plain[at..];
        let (&op, after) = rest.split_first().ok_or("empty")?;
        let (len, after) = after
            .split_first_chunk::<8>()
            .ok_or("a record header cut short")?;
        let len = u64::from_le_bytes(*len);
        if len > after.len() as u64 {
            return Err(format!("a record of {len} bytes runs past the chunk's end"));
        }
        let start = at + 9;
        let end = start + len as usize;
        mcap::parse_record(op, &plain[start..end]).map_err(|e| format!("bad record: {e}"))?;
        out.push((op, start..end));
        at = end;
    }
    Ok(())
}

/// Largest uncompressed chunk read (spinrig writes chunks of a few MB; other writers' are
/// smaller still).
const CHUNK_LIMIT: u64 = 64 << 20;

/// A chunk skipped whole: where it is, the time its messages spanned, what was wrong.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ChunkDamage {
    /// Byte offset of the chunk record in the file.
    pub offset: u64,
    pub message_start_time_ns: u64,
    pub message_end_time_ns: u64,
    pub message: String,
}

impl std::fmt::Display for ChunkDamage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the chunk at byte {} (messages logged from {} to {} ns) is damaged and was skipped: {}",
            self.offset, self.message_start_time_ns, self.message_end_time_ns, self.message
        )
    }
}

#[derive(Clone, Debug)]
struct ChannelInfo {
    topic: String,
    schema: String,
    encoding: String,
    /// Schema and encoding are `spinrig.v1.SampleBlock` in protobuf.
    sample_block: bool,
}

/// Streams a recording.
pub struct McapReader<R> {
    file: PathBuf,
    source: R,
    reader: LinearReader,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, ChannelInfo>,
    stats: ReadStats,
    /// The records of the chunk being read: opcode and place in `decompressed`.
    pending: std::collections::VecDeque<(u8, std::ops::Range<usize>)>,
    /// The last chunk's data decompressed (kept: each chunk reuses it).
    decompressed: Vec<u8>,
    done: bool,
}

impl McapReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<Self, McapReadError> {
        let f = File::open(path).map_err(|source| McapReadError::Open {
            file: path.to_path_buf(),
            source,
        })?;
        // small: the reader asks for chunks in pieces of up to 1 MB, which a buffer smaller
        // than them passes straight to the file instead of copying them once more
        Ok(Self::new(BufReader::with_capacity(64 << 10, f), path))
    }
}

impl<R: Read> McapReader<R> {
    /// Reads a recording from `source`; `name` names it in errors.
    pub fn new(source: R, name: &Path) -> Self {
        // chunks come whole and are opened here, so that a damaged one is skipped alone; the
        // chunk CRCs cover the messages (the data section CRC would only fail again at the end)
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(false)
            .with_record_length_limit(1 << 30);
        Self {
            file: name.to_path_buf(),
            source,
            reader: LinearReader::new_with_options(options),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            stats: ReadStats::default(),
            pending: Default::default(),
            decompressed: Vec::new(),
            done: false,
        }
    }

    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }

    fn damaged(&mut self, message: String) -> McapReadError {
        self.done = true;
        McapReadError::Damaged {
            file: self.file.clone(),
            offset: self.stats.bytes_read,
            message,
        }
    }

    /// The next raw record, owned; `None` at the end of the file.
    pub fn next_record(&mut self) -> Option<Result<Record<'static>, McapReadError>> {
        match self.fill()? {
            Err(e) => Some(Err(e)),
            Ok(Some(record)) => Some(Ok(record)),
            Ok(None) => {
                let (op, range) = self.pending.pop_front()?;
                let parsed = mcap::parse_record(op, &self.decompressed[range])
                    .map(|r| r.into_owned())
                    .map_err(|e| format!("bad record: {e}"));
                Some(parsed.map_err(|m| self.damaged(m)))
            }
        }
    }

    /// Reads on until a chunk's records wait in `pending` (`Ok(None)`) or a record outside
    /// chunks comes (`Ok(Some)`); `None` at the end of the file.
    fn fill(&mut self) -> Option<Result<Option<Record<'static>>, McapReadError>> {
        if !self.pending.is_empty() {
            return Some(Ok(None));
        }
        if self.done {
            return None;
        }
        loop {
            if !self.pending.is_empty() {
                return Some(Ok(None));
            }
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    let message = match &e {
                        mcap::McapError::UnexpectedEof => {
                            "the file ends inside a record (the writer did not finish)".to_string()
                        }
                        other => other.to_string(),
                    };
                    return Some(Err(self.damaged(message)));
                }
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    // in pieces: a damaged length costs only the bytes that are there
                    let buf = self.reader.insert(need.min(1 << 20));
                    let n = loop {
                        match self.source.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => {
                                return Some(Err(self.damaged(format!("read failed: {e}"))));
                            }
                        }
                    };
                    self.reader.notify_read(n);
                    self.stats.bytes_read += n as u64;
                }
                LinearReadEvent::Record { opcode, data } => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(Record::Chunk { header, data }) => {
                            // opened from the reader's buffer: no copy of the compressed data
                            let mut records = Vec::new();
                            let read =
                                chunk_records(&header, &data, &mut self.decompressed, &mut records);
                            let chunk_len = data.len() as u64;
                            self.chunk_read(header, chunk_len, read, records);
                            continue;
                        }
                        Ok(r) => r.into_owned(),
                        Err(e) => {
                            return Some(Err(self.damaged(format!("bad record: {e}"))));
                        }
                    };
                    if let Record::Footer(_) = record {
                        self.stats.complete = true;
                    }
                    return Some(Ok(Some(record)));
                }
            }
        }
    }

    /// Queues the records of a chunk (`chunk_len` bytes of data, ending where the reader
    /// stands), or lists it as damaged.
    fn chunk_read(
        &mut self,
        header: mcap::records::ChunkHeader,
        chunk_len: u64,
        read: Result<(), String>,
        records: Vec<(u8, std::ops::Range<usize>)>,
    ) {
        let end = self.stats.bytes_read;
        let (start_ns, end_ns) = (header.message_start_time, header.message_end_time);
        // opcode and length, the header's fixed fields and its compression string, the data
        let record_len = 9 + 40 + header.compression.len() as u64 + chunk_len;
        match read {
            Ok(()) => self.pending.extend(records),
            Err(e) => {
                let damage = ChunkDamage {
                    offset: end.saturating_sub(record_len),
                    message_start_time_ns: start_ns,
                    message_end_time_ns: end_ns,
                    message: e,
                };
                tracing::warn!(file = %self.file.display(), "{damage}");
                self.stats.damaged_chunks.push(damage);
            }
        }
    }

    fn item(&mut self, record: Record<'_>) -> Option<Result<Item, McapReadError>> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
                None
            }
            Record::Channel(c) => {
                let (schema, _) = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let sample_block =
                    schema == SampleBlock::full_name() && c.message_encoding == "protobuf";
                self.channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        schema,
                        encoding: c.message_encoding,
                        sample_block,
                    },
                );
                None
            }
            Record::Message { header, data } => {
                let Some(channel) = self.channels.get(&header.channel_id) else {
                    return Some(Err(self.damaged(format!(
                        "message {} refers to channel {} that was never defined",
                        header.sequence, header.channel_id
                    ))));
                };
                self.stats.messages += 1;
                self.stats.first_log_time_ns.get_or_insert(header.log_time);
                self.stats.last_log_time_ns = Some(header.log_time);
                if channel.topic.starts_with(DAQ_PREFIX) {
                    if !channel.sample_block {
                        let channel = channel.clone();
                        self.done = true;
                        return Some(Err(McapReadError::WrongSchema {
                            file: self.file.clone(),
                            topic: channel.topic,
                            expected: SampleBlock::full_name(),
                            found: format!("{} ({})", channel.schema, channel.encoding),
                        }));
                    }
                    match crate::proto::decode_sample_block(data.as_ref()) {
                        Ok(block) if channel.topic[DAQ_PREFIX.len()..] != block.channel => {
                            let topic = channel.topic.clone();
                            self.done = true;
                            Some(Err(McapReadError::WrongChannel {
                                file: self.file.clone(),
                                topic,
                                sequence: header.sequence,
                                log_time_ns: header.log_time,
                                channel: block.channel,
                            }))
                        }
                        Ok(block) => Some(Ok(Item::Block(block))),
                        Err(e) => {
                            let channel = channel.clone();
                            self.done = true;
                            Some(Err(McapReadError::Decode {
                                file: self.file.clone(),
                                topic: channel.topic,
                                sequence: header.sequence,
                                log_time_ns: header.log_time,
                                schema: channel.schema,
                                message: e.to_string(),
                            }))
                        }
                    }
                } else if channel.topic.starts_with("/spinrig/") {
                    Some(Ok(Item::Message {
                        topic: channel.topic.clone(),
                        schema: channel.schema.clone(),
                        log_time_ns: header.log_time,
                        data: data.into_owned(),
                    }))
                } else {
                    let topic = channel.topic.clone();
                    *self.stats.skipped_topics.entry(topic).or_insert(0) += 1;
                    None
                }
            }
            Record::Metadata(m) => Some(Ok(Item::Metadata {
                name: m.name,
                metadata: m.metadata,
            })),
            Record::Attachment { header, data, .. } => Some(Ok(Item::Attachment {
                name: header.name,
                media_type: header.media_type,
                data: data.into_owned(),
            })),
            _ => None,
        }
    }
}

impl<R: Read> Iterator for McapReader<R> {
    type Item = Result<Item, McapReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.fill()? {
                Err(e) => return Some(Err(e)),
                Ok(Some(record)) => {
                    if let Some(item) = self.item(record) {
                        return Some(item);
                    }
                }
                Ok(None) => {
                    let Some((op, range)) = self.pending.pop_front() else {
                        continue;
                    };
                    // the record read in place from the chunk's buffer (taken out for the
                    // while: `item` needs the reader)
                    let buf = std::mem::take(&mut self.decompressed);
                    let item = match mcap::parse_record(op, &buf[range]) {
                        Ok(record) => self.item(record),
                        Err(e) => Some(Err(self.damaged(format!("bad record: {e}")))),
                    };
                    self.decompressed = buf;
                    if let Some(item) = item {
                        return Some(item);
                    }
                }
            }
        }
    }
}

/// Message count and time range from a recording's summary, read from its end (bounded
/// memory); `None` when the file has no valid footer or statistics.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SummaryStats {
    pub message_count: u64,
    pub message_start_time_ns: u64,
    pub message_end_time_ns: u64,
}

pub fn summary_stats(path: &Path) -> Option<SummaryStats> {
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
    let mut f = File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    let tail = FOOTER_LEN + MAGIC.len() as u64;
    if len < tail + MAGIC.len() as u64 {
        return None;
    }
    f.seek(SeekFrom::Start(len - tail)).ok()?;
    let mut buf = vec![0u8; tail as usize];
    f.read_exact(&mut buf).ok()?;
    if &buf[FOOTER_LEN as usize..] != MAGIC || buf[0] != 0x02 {
        return None;
    }
    let summary_start = u64::from_le_bytes(buf[9..17].try_into().ok()?);
    let footer_at = len - tail;
    if summary_start == 0 || summary_start >= footer_at || footer_at - summary_start > 64 << 20 {
        return None;
    }
    f.seek(SeekFrom::Start(summary_start)).ok()?;
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    f.read_exact(&mut summary).ok()?;
    let mut at = 0usize;
    while at + 9 <= summary.len() {
        let op = summary[at];
        let n = u64::from_le_bytes(summary[at + 1..at + 9].try_into().ok()?) as usize;
        let body = summary.get(at + 9..at + 9 + n)?;
        if let Ok(Record::Statistics(s)) = mcap::parse_record(op, body) {
            return Some(SummaryStats {
                message_count: s.message_count,
                message_start_time_ns: s.message_start_time,
                message_end_time_ns: s.message_end_time,
            });
        }
        at += 9 + n;
    }
    None
}

/// A recording's metadata records and attachments, wherever in the file its writer put them
/// (MCAP keeps both outside chunks: before the messages, between chunks, or after them, as
/// many writers do). Read by one pass over the top-level record headers that seeks past every
/// chunk and message, so its cost is one small read per chunk and its memory the records
/// themselves. Stops at the footer, at the end of the file, or where the file is damaged (what
/// was found before stays).
#[derive(Clone, Debug, Default)]
pub struct Prelude {
    /// Metadata records by name (the last of a name stands).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments by name (the first of a name stands, as the streaming reader keeps it).
    pub attachments: BTreeMap<String, Vec<u8>>,
}

/// Largest metadata record or attachment the prelude reads (a rig config is a few kB).
const PRELUDE_RECORD_LIMIT: u64 = 16 << 20;

pub fn prelude(path: &Path) -> Prelude {
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    let mut out = Prelude::default();
    let Ok(f) = File::open(path) else {
        return out;
    };
    let mut f = BufReader::with_capacity(64 << 10, f);
    let mut magic = [0u8; 8];
    if f.read_exact(&mut magic).is_err() || magic != MAGIC {
        return out;
    }
    let mut head = [0u8; 9];
    while f.read_exact(&mut head).is_ok() {
        let op = head[0];
        let len = u64::from_le_bytes([
            head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8],
        ]);
        const ATTACHMENT: u8 = 0x09;
        const METADATA: u8 = 0x0C;
        const FOOTER: u8 = 0x02;
        if op == FOOTER {
            break;
        }
        if (op == ATTACHMENT || op == METADATA) && len <= PRELUDE_RECORD_LIMIT {
            let mut body = vec![0u8; len as usize];
            if f.read_exact(&mut body).is_err() {
                break;
            }
            match mcap::parse_record(op, &body) {
                Ok(Record::Metadata(m)) => {
                    out.metadata.insert(m.name, m.metadata);
                }
                Ok(Record::Attachment { header, data, .. }) => {
                    out.attachments
                        .entry(header.name)
                        .or_insert_with(|| data.into_owned());
                }
                _ => break,
            }
        } else if i64::try_from(len)
            .ok()
            .and_then(|n| f.seek_relative(n).ok())
            .is_none()
        {
            break;
        }
    }
    out
}
