//! The daemon's wiring (`spinrig run`): a source of `pipeline` events (the simulated rig or a
//! replayed recording or candump log, paced in a thread, or the CAN interface in a task that
//! reopens it when it fails) feeds a bounded channel; one tokio task records every block,
//! feeds the session pipeline's `Processing` (skipping
//! the analysis, counted and logged, when it falls behind; never the recording), publishes
//! to the live view, and answers signals: SIGTERM/SIGINT drain and finish the file, SIGHUP
//! starts a new file without losing a sample. Readiness, watchdog, status and stopping go to
//! systemd when it supervises the process. The processing itself lives in `pipeline` and
//! `analysis`, the live view in `live`; nothing is computed here.

mod acquisition;
mod lag;
mod sources;
mod usage;

pub use acquisition::Acquisition;
use sources::{can_source, start_blocking};
pub use usage::ProcessUsage;

use crate::config::{DaemonSource, RigConfig};
use crate::live::LiveView;
use crate::pipeline::sources::{CandumpSource, FileSource, McapSource, SimSource, is_candump};
use crate::pipeline::{
    ChosenConfig, GivenConfig, PipelineError, Processing, SourceEvent, StopReason, choose_config,
};
use crate::session::Session;
use crate::source::can::socket::{CanReader, SocketError};
use crate::source::sim::{SimOptions, Simulation};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often the open chunk goes to the file: what SIGKILL or a power cut can lose.
const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// Capacity of the source's channel, in feed items (blocks): about 7 s of three 51.2 kHz
/// channels in 1024-sample blocks.
const CHANNEL_CAPACITY: usize = 1024;
/// How long a stopping daemon waits for its source thread to notice.
const SOURCE_STOP: Duration = Duration::from_millis(300);

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Sim(#[from] crate::source::sim::SimError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    Live(#[from] crate::live::LiveError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error("{0}")]
    Setup(String),
    #[error("{file}: cannot write the session report: {source}")]
    Report {
        file: PathBuf,
        source: std::io::Error,
    },
}

/// Opens the CAN interface (a real socket, or a fake one in tests).
pub type CanOpener = Box<dyn FnMut() -> Result<CanReader, SocketError> + Send>;

/// Where the samples come from.
pub enum SourceSpec {
    /// The config's simulated rig, paced at real time.
    Simulator,
    /// CAN frames from the opener, reopened every `retry` after a failure.
    Can { opener: CanOpener, retry: Duration },
    /// A recording (or a candump log) played at `speed` times real time, with its own time
    /// stamps.
    Replay { file: PathBuf, speed: f64 },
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
            DaemonSource::Replay => SourceSpec::Replay {
                file: config.daemon.replay_file.clone().unwrap_or_default(),
                speed: config.daemon.replay_speed,
            },
        }
    }
}

#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Where the session files go (`<rig>_<UTC start>_<n>.mcap`).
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
    /// Blocks recorded but not analysed because the analysis fell behind (more than
    /// `daemon.max_analysis_lag_s` of data waiting).
    pub skipped_analysis: u64,
    /// The data those blocks span, in seconds, and the episodes of falling behind.
    pub skipped_analysis_s: f64,
    pub analysis_lag_episodes: u64,
    /// Ingest events: lost, out-of-order frames... (recorded on `/spinrig/ingest`), and what
    /// the block checks found (non-finite samples, duplicated blocks...).
    pub ingest_events: u64,
    /// Blocks that contradicted their channel (a rate or unit that changed): not recorded,
    /// the session no longer analysed, the run's exit 2.
    pub rejected_blocks: u64,
    /// Times the source failed while running (each one logged and reported to systemd).
    pub source_failures: u64,
    /// A failure that ended the source for good (a damaged replay file); the run exits 2.
    pub source_error: Option<String>,
    /// The live view's port (0: not started).
    pub live_port: u16,
    /// Messages sent to live-view subscribers.
    pub live_messages: u64,
    pub stopped_by: String,
    pub wall_time_s: f64,
    /// CPU time of the whole process (with the simulator's thread when it is the source).
    pub cpu_s: f64,
    /// CPU time of the daemon's loop thread: recording, analysis, live view.
    pub loop_cpu_s: f64,
    /// Peak resident memory of the process.
    pub peak_rss_mb: f64,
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
    if let Some(d) = options.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        return Err(DaemonError::Setup(format!(
            "--duration: {d} is no positive number of seconds"
        )));
    }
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

    // the model's set-up (most of a second for a run-up) is done before a live source
    // starts, so the first blocks find the analysis ready; a later session (a CAN interface
    // that came back) or a replayed one builds its own
    let own = ChosenConfig::new(config.clone(), config_toml, "the daemon's config");
    let (tx, mut rx) = tokio::sync::mpsc::channel::<sources::Feed>(CHANNEL_CAPACITY);
    let tx = sources::FeedSender(tx);
    let mut prepared: Option<Processing> = None;
    let mut replay_file: Option<PathBuf> = None;
    let mut sim_thread = None;
    let mut can_task = None;
    match source {
        SourceSpec::Simulator => {
            // a live source: stamped with the wall clock
            // one model for the simulated rig and the analysis of its session
            let model = own.model().map_err(PipelineError::from)?;
            let sim = Simulation::with_model(
                &model,
                config_toml,
                &SimOptions {
                    start_ns: Some(wall_ns()),
                    ..Default::default()
                },
            )?;
            prepared = Some(Processing::new(&own, &sim.session(), true)?);
            report.source = "simulator".into();
            report.stopped_by = StopReason::EndOfSimulation.as_str().into();
            let source = SimSource::new(sim);
            sim_thread = Some(start_blocking(
                source,
                "simulated rig".into(),
                1.0,
                options.duration_s,
                true,
                tx,
            ));
        }
        SourceSpec::Replay { file, speed } => {
            let setup =
                |e: &dyn std::fmt::Display| DaemonError::Setup(format!("daemon.replay_file: {e}"));
            let source = if is_candump(&file) {
                FileSource::Candump(Box::new(
                    CandumpSource::open(&file, config, config_toml).map_err(|e| setup(&e))?,
                ))
            } else {
                FileSource::Mcap(Box::new(McapSource::open(&file).map_err(|e| setup(&e))?))
            };
            // set up before the first block is sent, as for a live source
            if let Some(hint) = source.session_hint() {
                let chosen =
                    choose_config(&file, Some(&hint), &GivenConfig::default(), Some(&own))?;
                prepared = Some(Processing::new(&chosen, &hint, true)?);
            }
            report.source = "replay".into();
            report.stopped_by = StopReason::EndOfRecording.as_str().into();
            sim_thread = Some(start_blocking(
                source,
                file.display().to_string(),
                speed,
                options.duration_s,
                false,
                tx,
            ));
            replay_file = Some(file);
        }
        SourceSpec::Can { opener, retry } => {
            let expected = Session::from_config(config, config_toml, "can", 0);
            prepared = Some(Processing::new(&own, &expected, true)?);
            report.source = "can".into();
            report.stopped_by = StopReason::EndOfSource.as_str().into();
            can_task = Some(tokio::spawn(can_source(
                config.clone(),
                config_toml.to_string(),
                opener,
                retry,
                options.duration_s,
                tx,
            )));
        }
    }
    // a replayed session is analysed by the config the one rule gives it (its attached one),
    // a live one by the daemon's
    let processing_for = |session: &Session| -> Result<Processing, DaemonError> {
        let chosen = match &replay_file {
            Some(file) => choose_config(file, Some(session), &GivenConfig::default(), Some(&own))?,
            None => own.clone(),
        };
        Ok(Processing::new(&chosen, session, true)?)
    };
    let watchdog = sd_notify::watchdog_enabled().map(|d| d / 2);
    let mut watchdog_tick = tokio::time::interval(watchdog.unwrap_or(Duration::from_secs(3600)));
    let mut status_tick = tokio::time::interval(Duration::from_secs(1));
    // a killed process loses its open chunk: close it twice a second
    let mut flush_tick = tokio::time::interval(FLUSH_INTERVAL);
    let systemd = under_systemd();
    let shutdown = options.shutdown.clone().unwrap_or_default();
    let mut current: Option<Acquisition> = None;
    let mut ready = false;
    let mut status = String::from("waiting for the source");
    // data seconds a block may wait in the queue before the analysis skips (and records)
    // until it has caught up: the wait in real time, times the source's pace
    let data_per_wall_s = match &replay_file {
        Some(_) => config.daemon.replay_speed,
        None => 1.0,
    };
    let mut lag = lag::LagRule::new(config.daemon.max_analysis_lag_s);
    // the loop and the drain; on a failure (a full disk, a vanished directory) the session
    // is still finished as far as the machine allows before the error ends the run
    let outcome: Result<(), DaemonError> = async {
        loop {
            tokio::select! {
                feed = rx.recv() => {
                    let Some((sent, feed)) = feed else { break };
                    match feed {
                        SourceEvent::Opened(what) => {
                            if !ready {
                                ready = true;
                                notify(sd_notify::NotifyState::Ready);
                            }
                            status = format!("{what} open");
                            notify(sd_notify::NotifyState::Status(&status));
                            tracing::info!(source = %what, "source open");
                        }
                        SourceEvent::Session(session) => {
                            if let Some(c) = current.take() {
                                c.finish(&mut live, &mut report)?;
                            }
                            let processing = match prepared.take() {
                                Some(p) if p.session().test == session.test
                                    && p.session().points() == session.points() => p,
                                _ => processing_for(&session)?,
                            };
                            current = Some(Acquisition::with_processing(*session, processing, &options.record_dir)?);
                        }
                        SourceEvent::NoSession(reason) => {
                            // an external writer's recording: recorded and analysed as a session
                            // of the daemon's own rig
                            tracing::warn!("{reason}; taken as a session of the daemon's rig '{}'", config.rig.name);
                            if let Some(c) = current.take() {
                                c.finish(&mut live, &mut report)?;
                            }
                            let session = Session::from_config(config, config_toml, "mcap", 0);
                            let processing = Processing::new(&own, &session, true)?;
                            current = Some(Acquisition::with_processing(session, processing, &options.record_dir)?);
                        }
                        SourceEvent::Block(b) => {
                            let Some(c) = current.as_mut() else { continue };
                            let analyse = lag.analyse(sent.elapsed().as_secs_f64() * data_per_wall_s, &b);
                            c.block(&b, analyse, &mut live, &mut report)?;
                            if !c.status().is_empty() {
                                status = c.status().to_string();
                            }
                        }
                        SourceEvent::Ingest(e) => {
                            if let Some(c) = current.as_mut() {
                                c.recorder.write("/spinrig/ingest", &e, e.t_ns)?;
                            }
                            report.ingest_events += e.count;
                        }
                        SourceEvent::Recorded { .. } => {}
                        SourceEvent::Failed { message, retrying } => {
                            if retrying && !ready {
                                // a CAN interface missing at start: the daemon is up and waits
                                // for it (a Type=notify start must not time out and loop)
                                ready = true;
                                notify(sd_notify::NotifyState::Ready);
                            }
                            report.source_failures += 1;
                            if !retrying {
                                report.source_error = Some(message.clone());
                            }
                            tracing::error!(retrying, "source failed: {message}");
                            status = match (retrying, current.is_some() || report.blocks > 0) {
                                (true, false) => format!("waiting for the source: {message}; retrying"),
                                (true, true) => format!("source failed: {message}; retrying"),
                                (false, _) => format!("source failed: {message}"),
                            };
                            notify(sd_notify::NotifyState::Status(&status));
                            // what was recorded stays a whole, valid file
                            if let Some(c) = current.take() {
                                c.finish(&mut live, &mut report)?;
                            }
                        }
                        SourceEvent::End(reason) => {
                            report.stopped_by = reason.as_str().into();
                            break;
                        }
                    }
                }
                _ = sigterm.recv() => { report.stopped_by = "SIGTERM".into(); break; }
                _ = sigint.recv() => { report.stopped_by = "SIGINT".into(); break; }
                _ = shutdown.notified() => { report.stopped_by = "shutdown".into(); break; }
                _ = sighup.recv() => {
                    // a new file: the blocks still in the channel go to it, so none is lost
                    if let Some(c) = current.as_mut() {
                        c.next_file()?;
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
                    let skipped_s = lag.skipped_s();
                    let line = if skipped_s > 0.0 {
                        format!("{status}; {blocks} blocks recorded; {skipped_s:.1} s of data not analysed (behind)")
                    } else {
                        format!("{status}; {blocks} blocks recorded")
                    };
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
        while let Some((_, feed)) = rx.recv().await {
            match (feed, current.as_mut()) {
                (SourceEvent::Block(b), Some(c)) => {
                    c.ingest(&b, &mut None, &mut report)?;
                }
                (SourceEvent::Ingest(e), Some(c)) => {
                    c.recorder.write("/spinrig/ingest", &e, e.t_ns)?;
                    report.ingest_events += e.count;
                }
                _ => {}
            }
        }
        Ok(())
    }
    .await;
    lag.end(false);
    report.skipped_analysis_s = lag.skipped_s();
    report.analysis_lag_episodes = lag.episodes;
    if let Err(e) = outcome {
        if let Some(c) = current.take()
            && let Err(f) = c.finish(&mut live, &mut report)
        {
            tracing::error!("the session could not be finished after the failure either: {f}");
        }
        if let Some(t) = can_task {
            t.abort();
        }
        return Err(e);
    }
    if let Some(c) = current.take() {
        c.finish(&mut live, &mut report)?;
    }
    if let Some(t) = can_task {
        t.abort();
    }
    if let Some(t) = sim_thread {
        // the source thread ends at its next send; one that sleeps (a slow replay) or reads
        // is not waited for long: SIGTERM ends the daemon within a second
        let until = Instant::now() + SOURCE_STOP;
        while !t.is_finished() && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        if t.is_finished() {
            let _ = t.join();
        } else {
            tracing::debug!("the source thread is still busy; not waited for");
        }
    }
    if let Some(l) = live {
        report.live_messages = l.published();
        l.stop().await;
    }
    report.wall_time_s = started.elapsed().as_secs_f64();
    let usage = ProcessUsage::now();
    report.cpu_s = usage.cpu_s;
    report.loop_cpu_s = usage.this_thread_cpu_s;
    report.peak_rss_mb = usage.peak_rss_mb;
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
