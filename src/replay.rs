//! Replaying sessions: an MCAP recording or a candump log streamed in file order, as fast as
//! possible or paced at real time, tallied per channel, and optionally re-recorded. What a
//! damaged file still held is read; what was lost is reported.

use crate::config::RigConfig;
use crate::proto::{IngestEvent, SampleBlock};
use crate::record::{Recorder, Session};
use crate::signal::Tallies;
use crate::source::can::{CandumpError, CandumpReader, DecodeStats, Decoded, FrameDecoder};
use crate::source::mcap::{Item, McapReadError, McapReader, SummaryStats, prelude, summary_stats};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Mcap(#[from] McapReadError),
    #[error(transparent)]
    Candump(#[from] CandumpError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error("{file}: {message}")]
    Input { file: PathBuf, message: String },
}

/// What a replay read, and what it could not.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ReplayReport {
    pub file: String,
    pub format: String,
    /// The `spinrig.session` metadata record.
    pub session: BTreeMap<String, String>,
    pub config_attached: bool,
    pub channels: Tallies,
    /// Messages per `/spinrig/...` topic.
    pub results: BTreeMap<String, u64>,
    /// Ingest events (lost frames and the like) per kind, from the recording or the decoder.
    pub ingest_events: BTreeMap<String, u64>,
    pub skipped_topics: BTreeMap<String, u64>,
    /// Decoder counts, for candump logs.
    pub decode: Option<DecodeStats>,
    /// The file ended properly (MCAP summary and footer; candump: every line parsed).
    pub complete: bool,
    pub damage: Option<Damage>,
    pub wall_time_s: f64,
    /// Hammer sessions: `hits`, `frf`, `modes`, `comparison`, `verdict`.
    #[serde(flatten)]
    pub hammer: Option<crate::analysis::HammerResults>,
    /// Spin-up sessions: `speed`, `order_1x`, `order_2x`, `critical_speeds`, `balance`, ...
    #[serde(flatten)]
    pub runup: Option<crate::analysis::RunupResults>,
    /// Why the session could not be analysed, when it could not.
    pub analysis_error: Option<String>,
    /// The rig config the session was analysed with (the attached one or `--config`).
    #[serde(skip)]
    pub analysis_config: Option<Box<RigConfig>>,
}

/// Where a file was damaged and what is known to be lost.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Damage {
    pub error: String,
    pub messages_read: u64,
    pub last_log_time_ns: Option<u64>,
    /// From the file's own summary, when it still has one.
    pub summary: Option<SummaryStats>,
    pub messages_lost: Option<u64>,
    pub explanation: String,
}

/// How to replay.
#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    /// Pace at the recording's own clock instead of as fast as possible.
    pub realtime: bool,
    /// Re-record what is replayed (a candump log becomes an MCAP recording).
    pub record: Option<PathBuf>,
    /// Process the session (hammer test or run-up) with the attached rig config ...
    pub analyse: bool,
    /// ... or with this one instead.
    pub config: Option<RigConfig>,
}

/// The analysis of one session, by test kind.
pub enum SessionAnalysis {
    Hammer(Box<crate::analysis::HammerAnalysis>),
    Runup(Box<crate::analysis::RunupAnalysis>),
}

/// Sleeps so that data time `t_ns` is not delivered before its wall-clock moment.
pub struct Pacer {
    start_wall: Instant,
    start_data_ns: Option<u64>,
}

impl Default for Pacer {
    fn default() -> Self {
        Self::new()
    }
}

impl Pacer {
    pub fn new() -> Self {
        Self {
            start_wall: Instant::now(),
            start_data_ns: None,
        }
    }
    pub fn wait_until(&mut self, t_ns: u64) {
        let start = *self.start_data_ns.get_or_insert(t_ns);
        let due = Duration::from_nanos(t_ns.saturating_sub(start));
        let now = self.start_wall.elapsed();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// Replays an MCAP recording; `on_item` sees every item in file order.
pub fn replay_mcap(
    path: &Path,
    options: &ReplayOptions,
    mut on_item: impl FnMut(&Item),
) -> Result<ReplayReport, ReplayError> {
    let started = Instant::now();
    let mut reader = McapReader::open(path)?;
    let mut report = ReplayReport {
        file: path.display().to_string(),
        format: "mcap".into(),
        ..Default::default()
    };
    let mut pacer = Pacer::new();
    let mut recorder: Option<Recorder<BufWriter<File>>> = None;
    let mut pending_session: Option<Session> = None;
    let mut config_text: Option<String> = None;
    let mut analysis: Option<SessionAnalysis> = None;
    let mut messages = Vec::new();
    let mut analysis_tried = false;
    let mut error = None;
    // the session record and the config wherever the writer put them: the analysis and the
    // re-recording need both before the first block
    let head = prelude(path);
    if let Some(m) = head.metadata.get(crate::record::SESSION_METADATA) {
        report.session = m.clone();
    }
    if let Some(c) = head.attachments.get(crate::record::CONFIG_ATTACHMENT) {
        report.config_attached = true;
        config_text = Some(String::from_utf8_lossy(c).into_owned());
        if options.record.is_some() {
            pending_session = Some(session_from(&report.session, c, "mcap"));
        }
    }
    let mut session_seen = !report.session.is_empty();
    let mut config_seen = config_text.is_some();
    for item in reader.by_ref() {
        let item = match item {
            Ok(i) => i,
            Err(e) => {
                error = Some(e);
                break;
            }
        };
        match &item {
            Item::Block(b) => {
                if options.realtime {
                    pacer.wait_until(b.t0_ns);
                }
                report.channels.entry(b.channel.clone()).or_default().add(b);
                if options.analyse && !analysis_tried {
                    analysis_tried = true;
                    match session_analysis(
                        path,
                        &report.session,
                        config_text.as_deref(),
                        options.config.as_ref(),
                    ) {
                        Ok(Some((a, config))) => {
                            analysis = Some(a);
                            report.analysis_config = Some(Box::new(config));
                        }
                        Ok(None) => {}
                        Err(e) => {
                            tracing::warn!(file = %path.display(), "not analysed: {e}");
                            report.analysis_error = Some(e);
                        }
                    }
                }
                match analysis.as_mut() {
                    Some(SessionAnalysis::Hammer(a)) => {
                        let new_hits = a.push(b);
                        if !new_hits.is_empty() && recorder.is_some() {
                            messages.extend(a.results().messages(&new_hits, b.t0_ns));
                        }
                    }
                    Some(SessionAnalysis::Runup(a)) => a.push(b, &mut messages),
                    None => {}
                }
                if let Some(rec) = recorder.as_mut() {
                    for (topic, m) in messages.drain(..) {
                        rec.write_result(topic, &m, b.t0_ns)?;
                    }
                }
                messages.clear();
            }
            Item::Message { topic, data, .. } => {
                *report.results.entry(topic.clone()).or_insert(0) += 1;
                if topic == "/spinrig/ingest"
                    && let Ok(e) = <IngestEvent as prost::Message>::decode(data.as_slice())
                {
                    *report.ingest_events.entry(e.kind).or_insert(0) += e.count;
                }
            }
            // read already by the prelude (unless it stopped short of them)
            Item::Metadata { name, metadata }
                if name == crate::record::SESSION_METADATA && !session_seen =>
            {
                report.session = metadata.clone();
                session_seen = true;
            }
            Item::Attachment { name, data, .. }
                if name == crate::record::CONFIG_ATTACHMENT && !config_seen =>
            {
                report.config_attached = true;
                config_seen = true;
                config_text = Some(String::from_utf8_lossy(data).into_owned());
                if options.record.is_some() && recorder.is_none() {
                    pending_session = Some(session_from(&report.session, data, "mcap"));
                }
            }
            _ => {}
        }
        if recorder.is_none() && pending_session.is_none() && matches!(item, Item::Block(_)) {
            // a recording without a config attachment (an external writer) is still recorded
            pending_session = options
                .record
                .as_ref()
                .map(|_| session_from(&report.session, b"", "mcap"));
        }
        if let (Some(out), Some(session)) = (&options.record, pending_session.take()) {
            recorder = Some(Recorder::create(out, &session)?);
        }
        if let (Some(rec), Item::Block(b)) = (recorder.as_mut(), &item) {
            rec.write_block(b)?;
        }
        on_item(&item);
    }
    match analysis {
        Some(SessionAnalysis::Hammer(a)) => report.hammer = Some(a.results()),
        Some(SessionAnalysis::Runup(a)) => report.runup = Some(a.finish(&mut messages)),
        None => {}
    }
    if let Some(mut rec) = recorder {
        let end_ns = report
            .channels
            .values()
            .map(|c| c.last_t0_ns)
            .max()
            .unwrap_or(0);
        for (topic, m) in messages.drain(..) {
            rec.write_result(topic, &m, end_ns)?;
        }
        rec.finish()?;
    }
    let stats = reader.stats().clone();
    report.skipped_topics = stats.skipped_topics.clone();
    report.complete = stats.complete && error.is_none();
    if let Some(e) = error {
        let summary = summary_stats(path);
        let lost = summary
            .as_ref()
            .map(|s| s.message_count.saturating_sub(stats.messages));
        let explanation = match (&summary, lost) {
            (Some(_), Some(n)) => format!(
                "the file's summary lists {} messages; {n} of them could not be read",
                stats.messages + n
            ),
            _ => "the file has no summary (its writer did not finish): everything after the \
                  last complete chunk is lost; `spinrig recover` rewrites what is left into a \
                  valid file"
                .into(),
        };
        report.damage = Some(Damage {
            error: e.to_string(),
            messages_read: stats.messages,
            last_log_time_ns: stats.last_log_time_ns,
            summary,
            messages_lost: lost,
            explanation,
        });
    }
    report.wall_time_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// The analysis a recording asks for, with its attached config or `config`, and the config it
/// used: `None` for a test kind that has none.
fn session_analysis(
    path: &Path,
    session: &BTreeMap<String, String>,
    config_text: Option<&str>,
    config: Option<&RigConfig>,
) -> Result<Option<(SessionAnalysis, RigConfig)>, String> {
    let test = session.get("test").map(String::as_str);
    if !matches!(test, Some("hammer" | "runup")) {
        return Ok(None);
    }
    let parsed;
    let config = match (config, config_text) {
        (Some(c), _) => c,
        (None, Some(text)) => {
            let origin = PathBuf::from(format!(
                "{}:{}",
                path.display(),
                crate::record::CONFIG_ATTACHMENT
            ));
            parsed = RigConfig::parse(text, &origin).map_err(|e| e.to_string())?;
            &parsed
        }
        (None, None) => {
            // none attached, none given: the embedded config of the session's rig
            let rig = session.get("rig").map(String::as_str).unwrap_or("");
            let (c, file) = crate::config::embedded_named(rig).map_err(|e| {
                format!(
                    "no rig config: the recording has none attached, none was given (--config), and {e}"
                )
            })?;
            tracing::info!(file = %path.display(), config = file, "no rig config attached: using the embedded config of rig '{rig}'");
            parsed = c;
            &parsed
        }
    };
    if test == Some("runup") {
        return crate::analysis::RunupAnalysis::new(config)
            .map(|a| Some((SessionAnalysis::Runup(Box::new(a)), config.clone())));
    }
    let point = |key: &str| -> Result<f64, String> {
        session
            .get(key)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("spinrig.session has no {key}"))
    };
    crate::analysis::HammerAnalysis::new(
        config,
        point("excitation_point_mm")?,
        point("response_point_mm")?,
    )
    .map(|a| Some((SessionAnalysis::Hammer(Box::new(a)), config.clone())))
}

pub(crate) fn session_from(
    meta: &BTreeMap<String, String>,
    config: &[u8],
    source: &str,
) -> Session {
    let test = match meta.get("test").map(String::as_str) {
        Some("runup") => crate::record::TestKind::Runup,
        _ => crate::record::TestKind::Hammer,
    };
    let known = [
        "test",
        "rig",
        "excitation_point_mm",
        "response_point_mm",
        "source",
        "start_ns",
    ];
    Session {
        test,
        rig: meta.get("rig").cloned().unwrap_or_default(),
        excitation_point_mm: meta.get("excitation_point_mm").and_then(|v| v.parse().ok()),
        response_point_mm: meta.get("response_point_mm").and_then(|v| v.parse().ok()),
        source: source.into(),
        start_ns: meta
            .get("start_ns")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0),
        config_toml: String::from_utf8_lossy(config).into_owned(),
        extra: meta
            .iter()
            .filter(|(k, _)| !known.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    }
}

/// Replays a candump `-l` log through the config's frame layouts; `on_block` sees every
/// decoded block.
pub fn replay_candump(
    path: &Path,
    config: &RigConfig,
    config_toml: &str,
    options: &ReplayOptions,
    mut on_block: impl FnMut(&SampleBlock),
) -> Result<ReplayReport, ReplayError> {
    let started = Instant::now();
    let mut decoder = FrameDecoder::new(config);
    if !decoder.has_channels() {
        return Err(ReplayError::Input {
            file: path.to_path_buf(),
            message: format!(
                "rig '{}' defines no CAN layout for any channel (channels[].can): a candump log cannot be decoded",
                config.rig.name
            ),
        });
    }
    let mut report = ReplayReport {
        file: path.display().to_string(),
        format: "candump".into(),
        config_attached: true,
        ..Default::default()
    };
    let mut recorder: Option<Recorder<BufWriter<File>>> = None;
    let mut pacer = Pacer::new();
    let mut out = Vec::new();
    let mut error = None;
    let reader = CandumpReader::open(path)?;
    let mut handle = |out: &mut Vec<Decoded>,
                      report: &mut ReplayReport,
                      recorder: &mut Option<Recorder<BufWriter<File>>>|
     -> Result<(), ReplayError> {
        for d in out.drain(..) {
            match d {
                Decoded::Block(b) => {
                    report
                        .channels
                        .entry(b.channel.clone())
                        .or_default()
                        .add(&b);
                    if let Some(r) = recorder.as_mut() {
                        r.write_block(&b)?;
                    }
                    on_block(&b);
                }
                Decoded::Event(e) => {
                    *report.ingest_events.entry(e.kind.clone()).or_insert(0) += e.count;
                    if let Some(r) = recorder.as_mut() {
                        r.write("/spinrig/ingest", &e, e.t_ns)?;
                    }
                }
            }
        }
        Ok(())
    };
    for frame in reader {
        let frame = match frame {
            Ok(f) => f,
            Err(e) => {
                error = Some(e);
                break;
            }
        };
        if options.realtime {
            pacer.wait_until(frame.t_ns);
        }
        if recorder.is_none()
            && let Some(p) = &options.record
        {
            let mut session = Session::from_config(config, config_toml, "candump", frame.t_ns);
            session
                .extra
                .insert("candump_file".to_string(), path.display().to_string());
            recorder = Some(Recorder::create(p, &session)?);
        }
        decoder.push(&frame, &mut out);
        handle(&mut out, &mut report, &mut recorder)?;
    }
    decoder.finish(&mut out);
    handle(&mut out, &mut report, &mut recorder)?;
    if let Some(r) = recorder {
        r.finish()?;
    }
    report.decode = Some(decoder.stats().clone());
    report.complete = error.is_none();
    if let Some(e) = error {
        report.damage = Some(Damage {
            error: e.to_string(),
            messages_read: decoder.stats().frames,
            last_log_time_ns: None,
            summary: None,
            messages_lost: None,
            explanation: "the log was read up to the bad line; the rest of it was not read".into(),
        });
    }
    report.wall_time_s = started.elapsed().as_secs_f64();
    Ok(report)
}
