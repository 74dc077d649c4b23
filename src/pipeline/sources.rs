//! The file and simulated sources as `Source`s of the same events: an MCAP recording (its
//! session contract read wherever the writer put it), a candump log decoded through a rig
//! config's frame layouts, and the simulated rig. The CAN socket, an async source, sends the
//! same events from the daemon (`daemon::can_source`).

use super::events::{Source, SourceEvent, StopReason};
use crate::config::RigConfig;
use crate::proto::IngestEvent;
use crate::session::{CONFIG_ATTACHMENT, SESSION_METADATA, Session};
use crate::source::can::{CandumpError, CandumpReader, DecodeStats, Decoded, FrameDecoder};
use crate::source::mcap::{Item, McapReadError, McapReader, ReadStats};
use crate::source::sim::Simulation;
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// An MCAP recording as a source.
pub struct McapSource {
    reader: McapReader<BufReader<File>>,
    file: PathBuf,
    /// The `spinrig.session` record as written, and the attached config (`None`: none).
    metadata: BTreeMap<String, String>,
    config_toml: Option<String>,
    announced: bool,
    pending: VecDeque<SourceEvent>,
    error: Option<McapReadError>,
}

impl McapSource {
    pub fn open(path: &Path) -> Result<Self, McapReadError> {
        let reader = McapReader::open(path)?;
        // the session record and the config wherever the writer put them: the analysis and
        // a re-recording need both before the first block
        let head = crate::source::mcap::prelude(path);
        Ok(Self {
            reader,
            file: path.to_path_buf(),
            metadata: head
                .metadata
                .get(SESSION_METADATA)
                .cloned()
                .unwrap_or_default(),
            config_toml: head
                .attachments
                .get(CONFIG_ATTACHMENT)
                .map(|c| String::from_utf8_lossy(c).into_owned()),
            announced: false,
            pending: VecDeque::new(),
            error: None,
        })
    }

    /// The session record as written (empty: none).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    pub fn config_attached(&self) -> bool {
        self.config_toml.is_some()
    }

    pub fn stats(&self) -> &ReadStats {
        self.reader.stats()
    }

    /// The damage that ended the stream, if any.
    pub fn error(&self) -> Option<&McapReadError> {
        self.error.as_ref()
    }

    fn announce(&mut self) -> SourceEvent {
        self.announced = true;
        if self.metadata.is_empty() {
            return SourceEvent::NoSession(format!(
                "{}: the recording has no {SESSION_METADATA} metadata record",
                self.file.display()
            ));
        }
        let text = self.config_toml.as_deref().unwrap_or("");
        match Session::from_metadata(&self.metadata, text) {
            Ok(s) => SourceEvent::Session(Box::new(s)),
            Err(e) => SourceEvent::NoSession(format!("{}: {e}", self.file.display())),
        }
    }
}

impl Iterator for McapSource {
    type Item = SourceEvent;
    fn next(&mut self) -> Option<SourceEvent> {
        if let Some(e) = self.pending.pop_front() {
            return Some(e);
        }
        if self.error.is_some() {
            return None;
        }
        if !self.announced && !self.metadata.is_empty() {
            // the prelude found the session: its consumer sets up while the first chunk is read
            return Some(self.announce());
        }
        loop {
            let item = match self.reader.next()? {
                Ok(i) => i,
                Err(e) => {
                    let message = e.to_string();
                    self.error = Some(e);
                    return Some(SourceEvent::Failed {
                        message,
                        retrying: false,
                    });
                }
            };
            match item {
                Item::Block(b) => {
                    if !self.announced {
                        let first = self.announce();
                        self.pending.push_back(SourceEvent::Block(b));
                        return Some(first);
                    }
                    return Some(SourceEvent::Block(b));
                }
                Item::Message { topic, data, .. } => {
                    if topic == "/spinrig/ingest"
                        && let Ok(e) = <IngestEvent as prost::Message>::decode(data.as_slice())
                    {
                        self.pending.push_back(SourceEvent::Ingest(e));
                    }
                    return Some(SourceEvent::Recorded { topic });
                }
                // read already by the prelude, unless it stopped short of them
                Item::Metadata { name, metadata }
                    if name == SESSION_METADATA && self.metadata.is_empty() =>
                {
                    self.metadata = metadata;
                }
                Item::Attachment { name, data, .. }
                    if name == CONFIG_ATTACHMENT && self.config_toml.is_none() =>
                {
                    self.config_toml = Some(String::from_utf8_lossy(&data).into_owned());
                }
                _ => {}
            }
        }
    }
}

impl Source for McapSource {
    fn end_reason(&self) -> StopReason {
        match self.error {
            Some(_) => StopReason::Failed,
            None => StopReason::EndOfRecording,
        }
    }
}

/// A candump `-l` log decoded through a rig config's CAN frame layouts; its session is the
/// config's (`[test]`), starting at the first frame.
pub struct CandumpSource {
    reader: CandumpReader<BufReader<File>>,
    decoder: FrameDecoder,
    file: PathBuf,
    config: RigConfig,
    config_toml: String,
    announced: bool,
    finished: bool,
    out: Vec<Decoded>,
    pending: VecDeque<SourceEvent>,
    error: Option<CandumpError>,
}

impl CandumpSource {
    /// Opens `path`, to be decoded with `config` (whose TOML text is `config_toml`).
    pub fn open(path: &Path, config: &RigConfig, config_toml: &str) -> Result<Self, CandumpError> {
        let decoder = FrameDecoder::new(config);
        if !decoder.has_channels() {
            return Err(CandumpError::NoLayout {
                file: path.to_path_buf(),
                rig: config.rig.name.clone(),
            });
        }
        Ok(Self {
            reader: CandumpReader::open(path)?,
            decoder,
            file: path.to_path_buf(),
            config: config.clone(),
            config_toml: config_toml.to_string(),
            announced: false,
            finished: false,
            out: Vec::new(),
            pending: VecDeque::new(),
            error: None,
        })
    }

    pub fn stats(&self) -> &DecodeStats {
        self.decoder.stats()
    }

    pub fn error(&self) -> Option<&CandumpError> {
        self.error.as_ref()
    }

    fn queue_decoded(&mut self) {
        for d in self.out.drain(..) {
            self.pending.push_back(match d {
                Decoded::Block(b) => SourceEvent::Block(b),
                Decoded::Event(e) => SourceEvent::Ingest(e),
            });
        }
    }
}

impl Iterator for CandumpSource {
    type Item = SourceEvent;
    fn next(&mut self) -> Option<SourceEvent> {
        loop {
            if let Some(e) = self.pending.pop_front() {
                return Some(e);
            }
            if self.finished {
                return None;
            }
            match self.reader.next() {
                Some(Ok(frame)) => {
                    self.decoder.push(&frame, &mut self.out);
                    if !self.announced
                        && let Some(start_ns) = self.decoder.start_ns()
                    {
                        self.announced = true;
                        let mut session = Session::from_config(
                            &self.config,
                            &self.config_toml,
                            "candump",
                            start_ns,
                        );
                        session
                            .extra
                            .insert("candump_file".into(), self.file.display().to_string());
                        self.pending
                            .push_back(SourceEvent::Session(Box::new(session)));
                    }
                    self.queue_decoded();
                }
                other => {
                    // the end, or a bad line: what was decoded still goes out
                    self.finished = true;
                    self.decoder.finish(&mut self.out);
                    self.queue_decoded();
                    if let Some(Err(e)) = other {
                        self.pending.push_back(SourceEvent::Failed {
                            message: e.to_string(),
                            retrying: false,
                        });
                        self.error = Some(e);
                    }
                }
            }
        }
    }
}

impl Source for CandumpSource {
    fn end_reason(&self) -> StopReason {
        match self.error {
            Some(_) => StopReason::Failed,
            None => StopReason::EndOfLog,
        }
    }
}

/// The simulated rig as a source: its session, then its blocks.
pub struct SimSource {
    sim: Simulation,
    session: Option<Session>,
}

impl SimSource {
    pub fn new(sim: Simulation) -> Self {
        Self {
            session: Some(sim.session()),
            sim,
        }
    }

    /// The session it will announce.
    pub fn session(&self) -> Session {
        self.sim.session()
    }
}

impl Iterator for SimSource {
    type Item = SourceEvent;
    fn next(&mut self) -> Option<SourceEvent> {
        if let Some(s) = self.session.take() {
            return Some(SourceEvent::Session(Box::new(s)));
        }
        self.sim.next().map(SourceEvent::Block)
    }
}

impl Source for SimSource {
    fn end_reason(&self) -> StopReason {
        StopReason::EndOfSimulation
    }
}

/// A session file: a recording or a candump log (by its extension, `.log`).
pub enum FileSource {
    Mcap(Box<McapSource>),
    Candump(Box<CandumpSource>),
}

/// Whether `path` is a candump log (by its extension).
pub fn is_candump(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "log")
}

impl FileSource {
    /// The session the file will announce, as far as it is known before reading it (for a
    /// consumer that sets up its processing first): the recording's record, or the log's
    /// config's.
    pub fn session_hint(&self) -> Option<Session> {
        match self {
            FileSource::Mcap(s) => {
                Session::from_metadata(&s.metadata, s.config_toml.as_deref().unwrap_or("")).ok()
            }
            FileSource::Candump(s) => Some(Session::from_config(
                &s.config,
                &s.config_toml,
                "candump",
                0,
            )),
        }
    }
}

impl Iterator for FileSource {
    type Item = SourceEvent;
    fn next(&mut self) -> Option<SourceEvent> {
        match self {
            FileSource::Mcap(s) => s.next(),
            FileSource::Candump(s) => s.next(),
        }
    }
}

impl Source for FileSource {
    fn end_reason(&self) -> StopReason {
        match self {
            FileSource::Mcap(s) => s.end_reason(),
            FileSource::Candump(s) => s.end_reason(),
        }
    }
}
