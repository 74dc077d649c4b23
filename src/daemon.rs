//! The daemon's wiring (`spinrig run`): a source (the simulated rig paced at real time in a
//! thread, or the CAN interface in a task that reopens it when it fails) feeds a bounded
//! channel; one tokio task records every block, runs the session's analysis on it (skipping
//! the analysis, counted and logged, when it falls behind; never the recording), publishes
//! to the live view, and answers signals: SIGTERM/SIGINT drain and finish the file, SIGHUP
//! starts a new file without losing a sample. Readiness, watchdog, status and stopping go to
//! systemd when it supervises the process. The processing itself lives in `analysis`, the
//! live view in `live`; nothing is computed here.

use crate::analysis::{HammerAnalysis, ResultMessage, RunupAnalysis};
use crate::config::{DaemonSource, RigConfig};
use crate::live::LiveView;
use crate::proto::{IngestEvent, SampleBlock};
use crate::record::{Recorder, Session, TestKind};
use crate::replay::Pacer;
use crate::source::can::socket::{CanReader, SocketError};
use crate::source::can::{Decoded, FrameDecoder};
use crate::source::sim::{SimOptions, Simulation};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::Sender;

/// Blocks waiting in the channel beyond which the analysis of a block is skipped.
const MAX_BACKLOG: usize = 64;
/// How often the open chunk goes to the file: what SIGKILL or a power cut can lose.
const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// Capacity of the source's channel, in feed items (blocks): about 7 s of three 51.2 kHz
/// channels in 1024-sample blocks.
const CHANNEL_CAPACITY: usize = 1024;

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Sim(#[from] crate::source::sim::SimError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    Live(#[from] crate::live::LiveError),
    #[error("{0}")]
    Setup(String),
    #[error("{file}: cannot write the session report: {message}")]
    Report { file: PathBuf, message: String },
}

/// Opens the CAN interface (a real socket, or a fake one in tests).
pub type CanOpener = Box<dyn FnMut() -> Result<CanReader, SocketError> + Send>;

/// Where the samples come from.
pub enum SourceSpec {
    /// The config's simulated rig, paced at real time.
    Simulator,
    /// CAN frames from the opener, reopened every `retry` after a failure.
    Can { opener: CanOpener, retry: Duration },
}

impl SourceSpec {
    /// The source the config asks for (`daemon.source`).
    pub fn from_config(config: &RigConfig) -> Self {
        match config.daemon.source {
            DaemonSource::Simulator => SourceSpec::Simulator,
            DaemonSource::Can => {
                let interface = config
                    .can
                    .as_ref()
                    .map_or_else(|| "can0".to_string(), |c| c.interface.clone());
                SourceSpec::Can {
                    opener: Box::new(move || CanReader::open(&interface)),
                    retry: Duration::from_secs_f64(config.daemon.can_retry_s),
                }
            }
        }
    }
}

#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Where the session files go (`<rig>-<start_ns>-<n>.mcap`).
    pub record_dir: PathBuf,
    /// Stop by itself after this much data (otherwise at the end of the simulated session or
    /// on a signal).
    pub duration_s: Option<f64>,
    /// A status line on stderr every second.
    pub status_line: bool,
    /// Start the live view (`daemon.live`).
    pub live: bool,
    /// Stops the run as SIGTERM does (for programs that embed the daemon).
    pub shutdown: Option<Arc<tokio::sync::Notify>>,
}

/// What a run did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunReport {
    pub source: String,
    pub files: Vec<String>,
    /// One per acquisition session (a CAN interface that came back starts a new one).
    pub reports: Vec<String>,
    pub blocks: u64,
    pub samples: u64,
    pub results_messages: u64,
    /// Blocks recorded but not analysed because the analysis fell behind.
    pub skipped_analysis: u64,
    /// Ingest events (lost, out-of-order frames...) recorded on `/spinrig/ingest`.
    pub ingest_events: u64,
    /// Times the source failed while running (each one logged and reported to systemd).
    pub source_failures: u64,
    /// The live view's port (0: not started).
    pub live_port: u16,
    /// Messages sent to live-view subscribers.
    pub live_messages: u64,
    pub stopped_by: String,
    pub wall_time_s: f64,
}

/// What a source sends the daemon's loop.
pub enum Feed {
    /// The source is open (READY=1 the first time).
    Opened(String),
    /// An acquisition starts: every block until the next `Session` belongs to it.
    Session(Box<Session>),
    Block(SampleBlock),
    Event(IngestEvent),
    /// The source failed; it is retried when `retrying`.
    Failed {
        message: String,
        retrying: bool,
    },
}

enum Analysis {
    Hammer(Box<HammerAnalysis>),
    Runup(Box<RunupAnalysis>),
}

fn analysis_for(config: &RigConfig, session: &Session) -> Result<Analysis, DaemonError> {
    Ok(match session.test {
        TestKind::Runup => Analysis::Runup(Box::new(
            RunupAnalysis::new(config).map_err(DaemonError::Setup)?,
        )),
        TestKind::Hammer => Analysis::Hammer(Box::new(
            HammerAnalysis::new(
                config,
                session.excitation_point_mm.unwrap_or(0.0),
                session.response_point_mm.unwrap_or(0.0),
            )
            .map_err(DaemonError::Setup)?,
        )),
    })
}

fn notify(state: sd_notify::NotifyState<'_>) {
    // outside systemd there is no socket: nothing to tell
    let _ = sd_notify::notify(&[state]);
}

fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The simulated rig in a thread, paced at real time and stamped with the wall clock from the
/// moment its first block goes out (not from when it was made).
fn start_simulator(
    sim: Simulation,
    limit_s: Option<f64>,
    tx: Sender<Feed>,
) -> Result<std::thread::JoinHandle<()>, DaemonError> {
    let mut session = sim.session();
    Ok(std::thread::spawn(move || {
        let shift_ns = wall_ns().saturating_sub(session.start_ns);
        session.start_ns += shift_ns;
        if tx
            .blocking_send(Feed::Opened("simulated rig".into()))
            .is_err()
            || tx.blocking_send(Feed::Session(Box::new(session))).is_err()
        {
            return;
        }
        let mut pacer = Pacer::new();
        let mut first: Option<u64> = None;
        for mut b in sim {
            pacer.wait_until(b.t0_ns);
            let t0 = *first.get_or_insert(b.t0_ns);
            if limit_s.is_some_and(|l| (b.t0_ns - t0) as f64 * 1e-9 >= l) {
                break;
            }
            b.t0_ns += shift_ns;
            if tx.blocking_send(Feed::Block(b)).is_err() {
                break; // the daemon is stopping
            }
        }
    }))
}

/// The CAN source: opens the interface, decodes frames into blocks, and on a failure reports
/// it, flushes what was decoded and tries again every `retry`. Each opening is a new
/// acquisition (sample indices restart), announced by a `Feed::Session` at its first frame.
async fn can_source(
    config: RigConfig,
    config_toml: String,
    mut opener: CanOpener,
    retry: Duration,
    tx: Sender<Feed>,
) {
    let mut last_error = String::new();
    let mut out = Vec::new();
    loop {
        let mut reader = match opener() {
            Ok(r) => r,
            Err(e) => {
                let message = e.to_string();
                // the same failure again and again is reported once
                if message != last_error {
                    last_error = message.clone();
                    let failed = Feed::Failed {
                        message,
                        retrying: true,
                    };
                    if tx.send(failed).await.is_err() {
                        return;
                    }
                }
                tokio::select! {
                    _ = tokio::time::sleep(retry) => continue,
                    _ = tx.closed() => return,
                }
            }
        };
        last_error.clear();
        let interface = config.can.as_ref().map_or("can", |c| c.interface.as_str());
        if tx.send(Feed::Opened(interface.into())).await.is_err() {
            return;
        }
        let mut decoder = FrameDecoder::new(&config);
        let mut announced = false;
        let failure = loop {
            let frame = tokio::select! {
                f = reader.next_frame() => f,
                _ = tx.closed() => return,
            };
            let frame = match frame {
                Ok(f) => f,
                Err(e) => break e.to_string(),
            };
            decoder.push(&frame, &mut out);
            if !announced && let Some(start_ns) = decoder.start_ns() {
                announced = true;
                let session = Session::from_config(&config, &config_toml, "can", start_ns);
                if tx.send(Feed::Session(Box::new(session))).await.is_err() {
                    return;
                }
            }
            for d in out.drain(..) {
                let feed = match d {
                    Decoded::Block(b) => Feed::Block(b),
                    Decoded::Event(e) => Feed::Event(e),
                };
                if tx.send(feed).await.is_err() {
                    return;
                }
            }
        };
        decoder.finish(&mut out);
        for d in out.drain(..) {
            if let Decoded::Block(b) = d
                && tx.send(Feed::Block(b)).await.is_err()
            {
                return;
            }
        }
        last_error = failure.clone();
        let failed = Feed::Failed {
            message: failure,
            retrying: true,
        };
        if tx.send(failed).await.is_err() {
            return;
        }
        tokio::select! {
            _ = tokio::time::sleep(retry) => {}
            _ = tx.closed() => return,
        }
    }
}

/// The acquisition being recorded: its file and its analysis.
struct Current {
    session: Session,
    analysis: Analysis,
    recorder: Recorder<BufWriter<File>>,
    path: PathBuf,
    file_index: usize,
    files: Vec<String>,
    last_t0_ns: u64,
    blocks: u64,
    skipped: u64,
}

impl Current {
    /// Records a block (every block reaches the file, analysed or not).
    fn record(&mut self, b: &SampleBlock, report: &mut RunReport) -> Result<(), DaemonError> {
        self.last_t0_ns = b.t0_ns;
        self.recorder.write_block(b)?;
        self.blocks += 1;
        report.blocks += 1;
        report.samples += b.samples.len() as u64;
        Ok(())
    }
}

/// Results messages to the recorder and the live view.
fn emit(
    current: &mut Current,
    live: &mut Option<LiveView>,
    messages: &mut Vec<(&'static str, ResultMessage)>,
    report: &mut RunReport,
    t_ns: u64,
) -> Result<(), DaemonError> {
    for (topic, m) in messages.drain(..) {
        if let ResultMessage::Critical(c) = &m {
            tracing::info!(
                measured_rpm = c.measured_rpm,
                predicted_rpm = c.predicted_rpm,
                passed = c.passed,
                "critical speed"
            );
        }
        current.recorder.write_result(topic, &m, t_ns)?;
        if let Some(l) = live.as_mut() {
            l.result(topic, &m, t_ns)?;
        }
        report.results_messages += 1;
    }
    Ok(())
}

/// Finishes an acquisition: the analysis' last results, the file's summary and index, and
/// the session report (`<first file>.report.json`).
fn finish(
    mut current: Current,
    live: &mut Option<LiveView>,
    report: &mut RunReport,
) -> Result<(), DaemonError> {
    let mut messages = Vec::new();
    let results = match &current.analysis {
        Analysis::Runup(a) => serde_json::to_value(a.finish(&mut messages)),
        Analysis::Hammer(a) => serde_json::to_value(a.results()),
    }
    .unwrap_or(serde_json::Value::Null);
    let t = current.last_t0_ns;
    emit(&mut current, live, &mut messages, report, t)?;
    let stats = current.recorder.finish()?;
    tracing::info!(file = %current.path.display(), blocks = stats.blocks, "session file finished");
    current.files.push(current.path.display().to_string());
    let report_path = current
        .files
        .first()
        .map_or_else(|| current.path.clone(), PathBuf::from)
        .with_extension("report.json");
    let doc = serde_json::json!({
        "rig": current.session.rig,
        "test": current.session.test.as_str(),
        "source": current.session.source,
        "start_ns": current.session.start_ns,
        "files": current.files,
        "blocks": current.blocks,
        "skipped_analysis": current.skipped,
        "results": results,
    });
    let text = serde_json::to_string_pretty(&doc).unwrap_or_default();
    std::fs::write(&report_path, text).map_err(|e| DaemonError::Report {
        file: report_path.clone(),
        message: e.to_string(),
    })?;
    report.files.extend(current.files);
    report.reports.push(report_path.display().to_string());
    Ok(())
}

fn file_for(dir: &Path, session: &Session, n: usize) -> PathBuf {
    dir.join(format!("{}-{}-{n:03}.mcap", session.rig, session.start_ns))
}

/// Runs the config's source (`daemon.source`) until it ends, `duration_s` passes or a signal
/// stops it.
pub async fn run(
    config: &RigConfig,
    config_toml: &str,
    options: &RunOptions,
) -> Result<RunReport, DaemonError> {
    run_with_source(
        config,
        config_toml,
        options,
        SourceSpec::from_config(config),
    )
    .await
}

/// Runs with the given source.
pub async fn run_with_source(
    config: &RigConfig,
    config_toml: &str,
    options: &RunOptions,
    source: SourceSpec,
) -> Result<RunReport, DaemonError> {
    use tokio::signal::unix::{SignalKind, signal};
    let started = Instant::now();
    // handlers first: a signal during the set-up must not kill the process half-made
    let mut sigterm = signal(SignalKind::terminate())
        .map_err(|e| DaemonError::Setup(format!("SIGTERM handler: {e}")))?;
    let mut sigint = signal(SignalKind::interrupt())
        .map_err(|e| DaemonError::Setup(format!("SIGINT handler: {e}")))?;
    let mut sighup = signal(SignalKind::hangup())
        .map_err(|e| DaemonError::Setup(format!("SIGHUP handler: {e}")))?;
    std::fs::create_dir_all(&options.record_dir)
        .map_err(|e| DaemonError::Setup(format!("{}: {e}", options.record_dir.display())))?;
    let mut report = RunReport::default();
    let mut live = if options.live && config.daemon.live.enabled {
        let l = LiveView::start(&config.daemon.live, &config.rig.name).await?;
        report.live_port = l.port();
        tracing::info!(
            url = %format!("ws://{}:{}", config.daemon.live.host, l.port()),
            "live view: open it in Foxglove (Open connection, Foxglove WebSocket)"
        );
        Some(l)
    } else {
        None
    };

    // the model's set-up (most of a second for a run-up) is done before the source starts,
    // so the first blocks find the analysis ready; a later session (a CAN interface that came
    // back) builds its own
    let sim = match &source {
        SourceSpec::Simulator => Some(Simulation::new(
            config,
            config_toml,
            // a live source: stamped with the wall clock
            &SimOptions {
                start_ns: Some(wall_ns()),
                ..Default::default()
            },
        )?),
        SourceSpec::Can { .. } => None,
    };
    let expected = sim.as_ref().map_or_else(
        || Session::from_config(config, config_toml, "can", 0),
        Simulation::session,
    );
    let mut prepared = Some((expected.test, analysis_for(config, &expected)?));
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Feed>(CHANNEL_CAPACITY);
    let mut sim_thread = None;
    let mut can_task = None;
    match source {
        SourceSpec::Simulator => {
            report.source = "simulator".into();
            report.stopped_by = "end of the simulated session".into();
            if let Some(sim) = sim {
                sim_thread = Some(start_simulator(sim, options.duration_s, tx)?);
            }
        }
        SourceSpec::Can { opener, retry } => {
            report.source = "can".into();
            report.stopped_by = "end of the source".into();
            can_task = Some(tokio::spawn(can_source(
                config.clone(),
                config_toml.to_string(),
                opener,
                retry,
                tx,
            )));
        }
    }
    let watchdog = sd_notify::watchdog_enabled().map(|d| d / 2);
    let mut watchdog_tick = tokio::time::interval(watchdog.unwrap_or(Duration::from_secs(3600)));
    let mut status_tick = tokio::time::interval(Duration::from_secs(1));
    // a killed process loses its open chunk: close it twice a second
    let mut flush_tick = tokio::time::interval(FLUSH_INTERVAL);
    let systemd = under_systemd();
    let shutdown = options.shutdown.clone().unwrap_or_default();
    let mut messages: Vec<(&'static str, ResultMessage)> = Vec::new();
    let mut current: Option<Current> = None;
    let mut ready = false;
    let mut status = String::from("waiting for the source");
    let mut first_t0_ns: Option<u64> = None;
    let mut behind = 0u64;
    loop {
        tokio::select! {
            feed = rx.recv() => {
                let Some(feed) = feed else { break };
                match feed {
                    Feed::Opened(what) => {
                        if !ready {
                            ready = true;
                            notify(sd_notify::NotifyState::Ready);
                        }
                        status = format!("{what} open");
                        notify(sd_notify::NotifyState::Status(&status));
                        tracing::info!(source = %what, "source open");
                    }
                    Feed::Session(session) => {
                        if let Some(c) = current.take() {
                            finish(c, &mut live, &mut report)?;
                        }
                        let path = file_for(&options.record_dir, &session, 1);
                        let recorder = Recorder::create(&path, &session)?;
                        tracing::info!(file = %path.display(), test = ?session.test, "recording");
                        let analysis = match prepared.take() {
                            Some((test, a)) if test == session.test => a,
                            _ => analysis_for(config, &session)?,
                        };
                        current = Some(Current {
                            analysis,
                            session: *session,
                            recorder,
                            path,
                            file_index: 1,
                            files: Vec::new(),
                            last_t0_ns: 0,
                            blocks: 0,
                            skipped: 0,
                        });
                    }
                    Feed::Block(b) => {
                        let Some(c) = current.as_mut() else { continue };
                        c.record(&b, &mut report)?;
                        if let Some(l) = live.as_mut() {
                            l.block(&b)?;
                        }
                        let t0 = *first_t0_ns.get_or_insert(b.t0_ns);
                        if report.source == "can"
                            && options.duration_s.is_some_and(|l| (b.t0_ns - t0) as f64 * 1e-9 >= l)
                        {
                            report.stopped_by = "duration".into();
                            break;
                        }
                        if rx.len() > MAX_BACKLOG {
                            if behind == 0 {
                                tracing::warn!(backlog = rx.len(), "analysis behind: blocks are recorded but not analysed until it catches up");
                            }
                            behind += 1;
                            report.skipped_analysis += 1;
                            c.skipped += 1;
                            continue;
                        }
                        if behind > 0 {
                            tracing::warn!(skipped_blocks = behind, "analysis caught up");
                            behind = 0;
                        }
                        match &mut c.analysis {
                            Analysis::Hammer(a) => {
                                let hits = a.push(&b);
                                if !hits.is_empty() {
                                    let r = a.results();
                                    status = format!(
                                        "hits {} accepted, {} rejected; {}",
                                        r.hits.iter().filter(|h| h.accepted).count(),
                                        r.hits.iter().filter(|h| !h.accepted).count(),
                                        r.verdict.as_ref().map_or("no verdict yet", |v| v.reason.as_str())
                                    );
                                    messages.extend(r.messages(&hits, b.t0_ns));
                                }
                            }
                            Analysis::Runup(a) => {
                                a.push(&b, &mut messages);
                                if let Some((_, ResultMessage::Speed(s))) = messages
                                    .iter()
                                    .rev()
                                    .find(|(_, m)| matches!(m, ResultMessage::Speed(_)))
                                {
                                    status = format!("speed {:.0} rpm ({})", s.speed_rpm, s.source);
                                }
                            }
                        }
                        emit(c, &mut live, &mut messages, &mut report, b.t0_ns)?;
                    }
                    Feed::Event(e) => {
                        if let Some(c) = current.as_mut() {
                            c.recorder.write("/spinrig/ingest", &e, e.t_ns)?;
                        }
                        report.ingest_events += e.count;
                    }
                    Feed::Failed { message, retrying } => {
                        report.source_failures += 1;
                        tracing::error!(retrying, "source failed: {message}");
                        status = format!(
                            "source failed: {message}{}",
                            if retrying { "; retrying" } else { "" }
                        );
                        notify(sd_notify::NotifyState::Status(&status));
                        // what was recorded stays a whole, valid file
                        if let Some(c) = current.take() {
                            finish(c, &mut live, &mut report)?;
                        }
                    }
                }
            }
            _ = sigterm.recv() => { report.stopped_by = "SIGTERM".into(); break; }
            _ = sigint.recv() => { report.stopped_by = "SIGINT".into(); break; }
            _ = shutdown.notified() => { report.stopped_by = "shutdown".into(); break; }
            _ = sighup.recv() => {
                // a new file: the blocks still in the channel go to it, so none is lost
                if let Some(c) = current.as_mut() {
                    let next = file_for(&options.record_dir, &c.session, c.file_index + 1);
                    let recorder = Recorder::create(&next, &c.session)?;
                    let stats = std::mem::replace(&mut c.recorder, recorder).finish()?;
                    tracing::info!(file = %c.path.display(), blocks = stats.blocks, "session file closed (SIGHUP)");
                    c.files.push(c.path.display().to_string());
                    c.file_index += 1;
                    c.path = next;
                }
            }
            _ = flush_tick.tick() => {
                if let Some(c) = current.as_mut() {
                    c.recorder.flush()?;
                }
            }
            _ = watchdog_tick.tick(), if watchdog.is_some() => notify(sd_notify::NotifyState::Watchdog),
            _ = status_tick.tick() => {
                let blocks = report.blocks;
                let line = format!("{status}; {blocks} blocks recorded");
                if systemd {
                    notify(sd_notify::NotifyState::Status(&line));
                } else if options.status_line && current.is_some() {
                    eprintln!("spinrig: {line}");
                }
            }
        }
    }
    notify(sd_notify::NotifyState::Stopping);
    // drain: stop the source, record what it had already sent
    rx.close();
    while let Some(feed) = rx.recv().await {
        match (feed, current.as_mut()) {
            (Feed::Block(b), Some(c)) => c.record(&b, &mut report)?,
            (Feed::Event(e), Some(c)) => {
                c.recorder.write("/spinrig/ingest", &e, e.t_ns)?;
                report.ingest_events += e.count;
            }
            _ => {}
        }
    }
    if let Some(c) = current.take() {
        finish(c, &mut live, &mut report)?;
    }
    if let Some(t) = can_task {
        t.abort();
    }
    if let Some(t) = sim_thread {
        let _ = t.join();
    }
    if let Some(l) = live {
        report.live_messages = l.published();
        l.stop().await;
    }
    report.wall_time_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// True when systemd (or journald) supervises the process: no status line then.
pub fn under_systemd() -> bool {
    std::env::var_os("INVOCATION_ID").is_some() || std::env::var_os("JOURNAL_STREAM").is_some()
}

/// The default directory of session files: systemd's state directory, else `./sessions`.
pub fn default_record_dir() -> PathBuf {
    std::env::var_os("STATE_DIRECTORY")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new("sessions").to_path_buf())
}
