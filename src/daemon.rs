//! The daemon's wiring (`spinrig run`): a source thread paced at real time feeding blocks
//! through a bounded channel to one tokio task that records every block, runs the session's
//! analysis on it (skipping the analysis, counted and logged, when it falls behind; never the
//! recording), and answers signals: SIGTERM/SIGINT drain and finish the file, SIGHUP starts a
//! new file without losing a sample. Readiness, watchdog and stopping go to systemd when it
//! supervises the process. The processing itself lives in `analysis`; nothing is computed here.

use crate::analysis::{HammerAnalysis, ResultMessage, RunupAnalysis};
use crate::config::RigConfig;
use crate::proto::SampleBlock;
use crate::record::{Recorder, Session, TestKind};
use crate::replay::Pacer;
use crate::source::sim::{SimOptions, Simulation};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Blocks waiting in the channel beyond which the analysis of a block is skipped.
const MAX_BACKLOG: usize = 64;

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Sim(#[from] crate::source::sim::SimError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error("{0}")]
    Setup(String),
}

#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Where the session files go (`<rig>-<n>.mcap`).
    pub record_dir: PathBuf,
    /// Stop by itself after this much data (otherwise at the end of the simulated session or
    /// on a signal).
    pub duration_s: Option<f64>,
    /// A status line on stderr every second.
    pub status_line: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunReport {
    pub files: Vec<String>,
    pub blocks: u64,
    pub samples: u64,
    pub results_messages: u64,
    /// Blocks recorded but not analysed because the analysis fell behind.
    pub skipped_analysis: u64,
    pub stopped_by: String,
    pub wall_time_s: f64,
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

/// Runs the simulated rig of `config` at real time until it ends, `duration_s` passes or a
/// signal stops it.
pub async fn run(
    config: &RigConfig,
    config_toml: &str,
    options: &RunOptions,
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
    // a live source: stamped with the wall clock
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let sim_options = SimOptions {
        start_ns: Some(now_ns),
        ..Default::default()
    };
    let sim = Simulation::new(config, config_toml, &sim_options)?;
    let session = sim.session();
    let mut analysis = analysis_for(config, &session)?;
    std::fs::create_dir_all(&options.record_dir)
        .map_err(|e| DaemonError::Setup(format!("{}: {e}", options.record_dir.display())))?;
    let mut report = RunReport::default();
    let file_for = |n: usize| -> PathBuf {
        options
            .record_dir
            .join(format!("{}-{}-{n:03}.mcap", session.rig, session.start_ns))
    };
    let mut file_index = 1;
    let mut path = file_for(file_index);
    let mut recorder: Recorder<BufWriter<File>> = Recorder::create(&path, &session)?;

    let (tx, mut rx) = tokio::sync::mpsc::channel::<SampleBlock>(1024);
    let limit_s = options.duration_s;
    let source = std::thread::spawn(move || {
        let mut pacer = Pacer::new();
        let mut first: Option<u64> = None;
        for b in sim {
            pacer.wait_until(b.t0_ns);
            let t0 = *first.get_or_insert(b.t0_ns);
            if limit_s.is_some_and(|l| (b.t0_ns - t0) as f64 * 1e-9 >= l) {
                break;
            }
            if tx.blocking_send(b).is_err() {
                break; // the daemon is stopping
            }
        }
    });
    notify(sd_notify::NotifyState::Ready);
    tracing::info!(file = %path.display(), test = ?session.test, "running: source open");
    let watchdog = sd_notify::watchdog_enabled().map(|d| d / 2);
    let mut watchdog_tick = tokio::time::interval(watchdog.unwrap_or(Duration::from_secs(3600)));
    let mut status_tick = tokio::time::interval(Duration::from_secs(1));
    let mut messages: Vec<(&'static str, ResultMessage)> = Vec::new();
    let mut status = String::new();
    let mut last_t0_ns = 0u64;
    report.stopped_by = "end of the simulated session".into();
    loop {
        tokio::select! {
            block = rx.recv() => {
                let Some(b) = block else { break };
                last_t0_ns = b.t0_ns;
                recorder.write_block(&b)?;
                report.blocks += 1;
                report.samples += b.samples.len() as u64;
                if rx.len() > MAX_BACKLOG {
                    report.skipped_analysis += 1;
                    tracing::warn!(backlog = rx.len(), "analysis behind: block recorded, not analysed");
                    continue;
                }
                match &mut analysis {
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
                    Analysis::Runup(a) => a.push(&b, &mut messages),
                }
                for (topic, m) in messages.drain(..) {
                    if let (Analysis::Runup(_), ResultMessage::Speed(s)) = (&analysis, &m) {
                        status = format!("speed {:.0} rpm ({})", s.speed_rpm, s.source);
                    }
                    if let ResultMessage::Critical(c) = &m {
                        tracing::info!(measured_rpm = c.measured_rpm, predicted_rpm = c.predicted_rpm, passed = c.passed, "critical speed");
                    }
                    recorder.write_result(topic, &m, b.t0_ns)?;
                    report.results_messages += 1;
                }
            }
            _ = sigterm.recv() => { report.stopped_by = "SIGTERM".into(); break; }
            _ = sigint.recv() => { report.stopped_by = "SIGINT".into(); break; }
            _ = sighup.recv() => {
                // a new file: the blocks still in the channel go to it, so none is lost
                let stats = recorder.finish()?;
                tracing::info!(file = %path.display(), blocks = stats.blocks, "session file closed (SIGHUP)");
                report.files.push(path.display().to_string());
                file_index += 1;
                path = file_for(file_index);
                recorder = Recorder::create(&path, &session)?;
            }
            _ = watchdog_tick.tick(), if watchdog.is_some() => notify(sd_notify::NotifyState::Watchdog),
            _ = status_tick.tick(), if options.status_line => {
                if !status.is_empty() {
                    eprintln!("spinrig: {status}; {} blocks recorded", report.blocks);
                }
            }
        }
    }
    notify(sd_notify::NotifyState::Stopping);
    // drain: stop the source, record what it had already sent
    rx.close();
    while let Some(b) = rx.recv().await {
        last_t0_ns = b.t0_ns;
        recorder.write_block(&b)?;
        report.blocks += 1;
        report.samples += b.samples.len() as u64;
    }
    if let Analysis::Runup(a) = &analysis {
        a.finish(&mut messages);
        for (topic, m) in messages.drain(..) {
            recorder.write_result(topic, &m, last_t0_ns)?;
            report.results_messages += 1;
        }
    }
    recorder.finish()?;
    report.files.push(path.display().to_string());
    let _ = source.join();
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
