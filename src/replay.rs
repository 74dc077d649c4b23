//! Replaying a session file: an MCAP recording or a candump log driven through the session
//! pipeline in file order, as fast as possible or paced at real time, tallied per channel,
//! analysed, and optionally re-recorded. What a damaged file still held is read; what was
//! lost is reported. `replay`, `accept`, `export` and `diagnose` read their files here.

use crate::config::RigConfig;
use crate::pipeline::ingest::{Checked, CheckedEvents};
use crate::pipeline::sources::{CandumpSource, FileSource, McapSource, is_candump};
use crate::pipeline::{
    Driven, GivenConfig, PipelineError, Processing, SessionResults, SourceEvent, choose_config,
    read_ahead,
};
use crate::record::Recorder;
use crate::rig::RigModel;
use crate::session::Session;
use crate::signal::Tallies;
use crate::source::can::{CandumpError, DecodeStats};
use crate::source::mcap::{McapReadError, SummaryStats, summary_stats};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Mcap(#[from] McapReadError),
    #[error(transparent)]
    Candump(#[from] CandumpError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error("{file}: {message}")]
    Input { file: PathBuf, message: String },
    /// The recording is damaged; what was read before the damage is in the report.
    /// (`error` names the file.)
    #[error("{error}\n  {explanation}")]
    Damaged {
        file: PathBuf,
        error: String,
        explanation: String,
    },
    #[error("{file}: cannot be analysed: {message}")]
    NotAnalysed { file: PathBuf, message: String },
    /// A block that contradicts its channel (`pipeline::checks`).
    #[error("{file}: {error}")]
    Block {
        file: PathBuf,
        error: crate::pipeline::checks::BlockError,
    },
}

/// One ingest event found by the block checks, for people.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IngestNote {
    pub channel: String,
    pub kind: String,
    /// Seconds from the first block of the file.
    pub time_s: f64,
    pub t_ns: u64,
    pub count: u64,
    pub detail: String,
}

/// Ingest events listed one by one (the rest only counted, in `ingest_events`).
const INGEST_NOTES: usize = 20;

/// Files from this size on are decoded on a thread of their own, ahead of their analysis;
/// smaller ones on the analysis' thread, where each block's memory serves the next one. The
/// thread costs its start, its hand-offs and the first touch of the blocks in flight (up to
/// 4 MB), which only a long session earns back (docs/performance.md, "Reading ahead").
const READ_AHEAD_FROM_BYTES: u64 = 48 << 20;

/// What a replay read, and what it could not.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ReplayReport {
    pub file: String,
    pub format: String,
    /// The `spinrig.session` metadata record as written (a candump log's: its config's).
    pub session: BTreeMap<String, String>,
    /// The same, read as a session (`None`: it is none).
    #[serde(skip)]
    pub contract: Option<Session>,
    pub config_attached: bool,
    pub channels: Tallies,
    /// Messages per `/spinrig/...` topic.
    pub results: BTreeMap<String, u64>,
    /// Ingest events (lost frames and the like) per kind, from the recording or the decoder.
    pub ingest_events: BTreeMap<String, u64>,
    /// The first of the events the block checks found, one by one.
    pub ingest_notes: Vec<IngestNote>,
    pub ingest_notes_left_off: u64,
    pub skipped_topics: BTreeMap<String, u64>,
    /// Decoder counts, for candump logs.
    pub decode: Option<DecodeStats>,
    /// The file ended properly (MCAP summary and footer; candump: every line parsed).
    pub complete: bool,
    pub damage: Option<Damage>,
    pub wall_time_s: f64,
    /// Of `wall_time_s`, the set-up the session's analysis waited for before its first block
    /// (the session's config chosen and parsed, its model and what the analysis computes of it
    /// at once; a run-up's Campbell sweep goes on beside the analysis, unless the replay is
    /// recorded): the rest is reading and analysing the data.
    pub setup_s: f64,
    /// The session's results: a hammer test's `hits`, `frf`, `modes`, `comparison`,
    /// `verdict`; a run-up's `speed`, `order_1x`, `order_2x`, `critical_speeds`, `balance`...
    #[serde(flatten)]
    pub analysis: Option<SessionResults>,
    /// Why the session could not be analysed, when it could not.
    pub analysis_error: Option<String>,
    /// The rig config the session was analysed with (`pipeline::choose_config`), with the
    /// recording's channel facts.
    #[serde(skip)]
    pub analysis_config: Option<Box<RigConfig>>,
    /// The model the session was held against, for a diagnosis to hold it against again.
    #[serde(skip)]
    pub analysis_model: Option<Arc<RigModel>>,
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
    /// Chunks skipped whole; the chunks after each were read.
    pub damaged_chunks: Vec<crate::source::mcap::ChunkDamage>,
}

/// How to replay.
#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    /// Pace at the recording's own clock instead of as fast as possible.
    pub realtime: bool,
    /// Re-record what is replayed (a candump log becomes an MCAP recording).
    pub record: Option<PathBuf>,
    /// Process the session (hammer test or run-up) ...
    pub analyse: bool,
    /// ... with the config the one rule chooses (`pipeline::choose_config`): given,
    /// attached, or embedded. A candump log is also decoded with it.
    pub config: GivenConfig,
}

/// Replays a recording (`.mcap`) or a candump log (`.log`) through the session pipeline.
/// A recording or candump log replayed and analysed with the config the one rule gives it
/// (`given`, else attached, else embedded), for the commands that need its results
/// (`accept`, `export`, `diagnose`): damage and an analysis that failed are errors naming the
/// file.
pub fn replay_analysed(path: &Path, given: &GivenConfig) -> Result<ReplayReport, ReplayError> {
    let options = ReplayOptions {
        analyse: true,
        config: given.clone(),
        ..Default::default()
    };
    let r = replay(path, &options)?;
    if let Some(d) = &r.damage {
        return Err(ReplayError::Damaged {
            file: path.to_path_buf(),
            error: d.error.clone(),
            explanation: d.explanation.clone(),
        });
    }
    if let Some(e) = &r.analysis_error {
        return Err(ReplayError::NotAnalysed {
            file: path.to_path_buf(),
            message: e.clone(),
        });
    }
    Ok(r)
}

pub fn replay(path: &Path, options: &ReplayOptions) -> Result<ReplayReport, ReplayError> {
    replay_reading_ahead_from(path, options, READ_AHEAD_FROM_BYTES)
}

/// `replay`, a file of `read_ahead_from_bytes` or more read ahead on a thread of its own.
fn replay_reading_ahead_from(
    path: &Path,
    options: &ReplayOptions,
    read_ahead_from_bytes: u64,
) -> Result<ReplayReport, ReplayError> {
    let started = Instant::now();
    if let Some(out) = &options.record
        && crate::output::same_file(path, out)
    {
        return Err(ReplayError::Input {
            file: out.clone(),
            message: "--record names the file being replayed: refusing to overwrite the input"
                .into(),
        });
    }
    // the re-recording takes the place of its destination only once it is whole
    let staged = options.record.as_deref().map(crate::output::Staged::new);
    let file = path.display().to_string();
    let mut report = ReplayReport {
        file: file.clone(),
        ..Default::default()
    };
    // a log is decoded with the config the rule gives a session without an attachment
    let decode_config = match is_candump(path) {
        true => Some(
            choose_config(path, None, &options.config, None).map_err(|e| ReplayError::Input {
                file: path.to_path_buf(),
                message: format!("the config to decode the log with: {e}"),
            })?,
        ),
        false => None,
    };
    let source = match &decode_config {
        Some(c) => {
            report.format = "candump".into();
            FileSource::Candump(Box::new(CandumpSource::open(path, c.config(), c.text())?))
        }
        None => {
            report.format = "mcap".into();
            let s = McapSource::open(path)?;
            report.session = s.metadata().clone();
            report.config_attached = s.config_attached();
            FileSource::Mcap(Box::new(s))
        }
    };
    // blocks are checked and tallied where they are read
    let mut events = CheckedEvents::new(Driven::new(source, options.realtime.then_some(1.0), None));
    let mut processing: Option<Processing> = None;
    let mut recorder: Option<Recorder<BufWriter<File>>> = None;
    let mut messages = Vec::new();
    let mut last_t0_ns = 0;
    let mut first_t0_ns = None;
    let not_analysed = |report: &mut ReplayReport, e: &dyn std::fmt::Display| {
        tracing::warn!(file = %file, "not analysed: {e}");
        report.analysis_error = Some(e.to_string());
    };
    let mut consume = |events: &mut dyn Iterator<Item = Checked>| -> Result<(), ReplayError> {
        for event in events {
            let event = match event {
                Checked::Event(e) => e,
                Checked::Contradiction(error) => {
                    return Err(ReplayError::Block {
                        file: path.to_path_buf(),
                        error,
                    });
                }
                Checked::Block {
                    block: b,
                    checkup,
                    found,
                } => {
                    let t0 = *first_t0_ns.get_or_insert(b.t0_ns);
                    for e in found {
                        *report.ingest_events.entry(e.kind.clone()).or_insert(0) += e.count;
                        if report.ingest_notes.len() < INGEST_NOTES {
                            report.ingest_notes.push(IngestNote {
                                time_s: (e.t_ns as f64 - t0 as f64) * 1e-9,
                                channel: e.channel,
                                kind: e.kind,
                                t_ns: e.t_ns,
                                count: e.count,
                                detail: e.detail,
                            });
                        } else {
                            report.ingest_notes_left_off += 1;
                        }
                    }
                    if let Some(used) = checkup.apply(&b) {
                        last_t0_ns = last_t0_ns.max(used.t0_ns);
                        if let Some(p) = processing.as_mut()
                            && let Err(e) = p.push_checked(&used, checkup.finite, &mut messages)
                        {
                            not_analysed(&mut report, &e);
                            processing = None;
                        }
                    }
                    if let Some(rec) = recorder.as_mut() {
                        // re-recorded as read: the checks find the same on the copy
                        rec.write_block(&b)?;
                        for (topic, m) in messages.drain(..) {
                            rec.write_result(topic, &m, b.t0_ns)?;
                        }
                    }
                    messages.clear();
                    continue;
                }
            };
            match event {
                SourceEvent::Session(session) => {
                    if report.session.is_empty() {
                        report.session = session.fields();
                    }
                    if options.analyse {
                        let setting_up = Instant::now();
                        // a log's session carries the config it was decoded with
                        let chosen = match &decode_config {
                            Some(c) => Ok(c.clone()),
                            None => choose_config(path, Some(&session), &options.config, None),
                        };
                        // a config or --set the user gave that does not load is bad input, not a
                        // session that cannot be analysed
                        if options.config.is_given()
                            && let Err(e @ PipelineError::Config(_)) = chosen
                        {
                            return Err(e.into());
                        }
                        let set_up = chosen
                            .and_then(|c| Processing::new(&c, &session, options.record.is_some()));
                        report.setup_s += setting_up.elapsed().as_secs_f64();
                        match set_up {
                            Ok(p) => processing = Some(p),
                            Err(e) => not_analysed(&mut report, &e),
                        }
                    }
                    if let Some(out) = &staged {
                        recorder = Some(Recorder::create(out.partial(), &session)?);
                    }
                    report.contract = Some(*session);
                }
                SourceEvent::NoSession(reason) => {
                    if options.analyse {
                        not_analysed(&mut report, &reason);
                    }
                    if let Some(out) = &staged {
                        // re-recorded as it is: the record as written, no config
                        let mut meta = report.session.clone();
                        meta.insert(
                            "writer".into(),
                            format!("spinrig {}", env!("CARGO_PKG_VERSION")),
                        );
                        recorder = Some(Recorder::create_with(out.partial(), meta, "", 0)?);
                    }
                }
                // handed on checked, as `Checked::Block`
                SourceEvent::Block(_) => {}
                SourceEvent::Ingest(e) => {
                    *report.ingest_events.entry(e.kind.clone()).or_insert(0) += e.count;
                    if let Some(rec) = recorder.as_mut() {
                        rec.write("/spinrig/ingest", &e, e.t_ns)?;
                    }
                }
                SourceEvent::Recorded { topic } => {
                    *report.results.entry(topic).or_insert(0) += 1;
                }
                SourceEvent::Opened(_) | SourceEvent::Failed { .. } | SourceEvent::End(_) => {}
            }
        }
        Ok(())
    };
    // a long file is decoded on a thread of its own, ahead of its analysis; a paced replay
    // and a short file are read as they go
    let long = std::fs::metadata(path).is_ok_and(|m| m.len() >= read_ahead_from_bytes);
    let (events, consumed) = match options.realtime || !long {
        true => {
            let r = consume(&mut events);
            (events, r)
        }
        false => read_ahead(events, consume),
    };
    consumed?;
    let (events, tallies) = events.into_parts();
    report.channels = tallies;
    if let Some(p) = processing.as_mut() {
        match p.finish(&mut messages) {
            Ok(r) => {
                report.analysis = Some(r);
                report.analysis_config = Some(Box::new(p.config().clone()));
                report.analysis_model = Some(Arc::clone(p.model()));
            }
            Err(e) => not_analysed(&mut report, &e),
        }
    }
    if let Some(mut rec) = recorder {
        for (topic, m) in messages.drain(..) {
            rec.write_result(topic, &m, last_t0_ns)?;
        }
        rec.finish()?;
        if let Some(out) = staged {
            let dest = out.dest().to_path_buf();
            out.commit()
                .map_err(|source| crate::record::RecordError::Create { file: dest, source })?;
        }
    }
    match events.into_source() {
        FileSource::Mcap(s) => {
            let stats = s.stats().clone();
            report.skipped_topics = stats.skipped_topics.clone();
            report.complete = stats.complete && s.error().is_none();
            let chunks = &stats.damaged_chunks;
            if s.error().is_some() || !chunks.is_empty() {
                let summary = summary_stats(path);
                let lost = summary
                    .as_ref()
                    .map(|s| s.message_count.saturating_sub(stats.messages));
                let (error, explanation) = match (s.error(), chunks.first()) {
                    (Some(e), _) => {
                        let explanation = match (e, &summary, lost) {
                            (McapReadError::Damaged { .. }, Some(_), Some(n)) => format!(
                                "the file's summary lists {} messages; {n} of them could not be read",
                                stats.messages + n
                            ),
                            (McapReadError::Damaged { .. }, _, _) => {
                                "the file has no summary (its writer did not finish, or the damage \
                                 broke its framing): everything after the last complete chunk is \
                                 lost; `spinrig recover` rewrites what is left into a valid file"
                                    .into()
                            }
                            _ => "the message breaks the recording contract; the messages before \
                                  it were read, the rest of the file was not"
                                .into(),
                        };
                        let explanation = match chunks.is_empty() {
                            true => explanation,
                            false => format!(
                                "{explanation}; before it, {} damaged chunk(s) were skipped",
                                chunks.len()
                            ),
                        };
                        (e.to_string(), explanation)
                    }
                    (None, first) => (
                        first.map_or_else(String::new, |c| format!("{file}: {c}")),
                        format!(
                            "{} damaged chunk(s) skipped, every other chunk read{}",
                            chunks.len(),
                            lost.map_or(String::new(), |n| format!(
                                "; the file's summary lists {} messages, {n} of them were in the damaged chunks",
                                stats.messages + n
                            ))
                        ),
                    ),
                };
                report.damage = Some(Damage {
                    error,
                    messages_read: stats.messages,
                    last_log_time_ns: stats.last_log_time_ns,
                    summary,
                    messages_lost: lost,
                    explanation,
                    damaged_chunks: chunks.clone(),
                });
            }
        }
        FileSource::Candump(s) => {
            report.decode = Some(s.stats().clone());
            report.complete = s.error().is_none();
            if let Some(e) = s.error() {
                report.damage = Some(Damage {
                    error: e.to_string(),
                    messages_read: s.stats().frames,
                    last_log_time_ns: None,
                    summary: None,
                    messages_lost: None,
                    explanation: "the log was read up to the bad line; the rest of it was not read"
                        .into(),
                    damaged_chunks: Vec::new(),
                });
            }
        }
    }
    report.wall_time_s = started.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The report less its timings.
    fn results(r: &ReplayReport) -> serde_json::Value {
        let mut v = serde_json::to_value(r).unwrap();
        let m = v.as_object_mut().unwrap();
        m.remove("wall_time_s");
        m.remove("setup_s");
        v
    }

    /// A file read ahead on a thread of its own and one read on the analysis' thread give
    /// the same report: the committed recordings are under the size that takes the thread,
    /// so both ways are asked for here.
    #[test]
    fn reading_ahead_or_not_gives_the_same_report() {
        let options = ReplayOptions {
            analyse: true,
            ..Default::default()
        };
        for name in [
            "hammer-collocated.mcap",
            "runup-60krpm.mcap",
            "can-session.log",
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("recordings")
                .join(name);
            let ahead = replay_reading_ahead_from(&path, &options, 0).unwrap();
            let inline = replay_reading_ahead_from(&path, &options, u64::MAX).unwrap();
            assert!(ahead.analysis.is_some(), "{name}");
            assert_eq!(results(&ahead), results(&inline), "{name}");
        }
    }
}
