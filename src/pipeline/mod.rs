//! The session pipeline, one for every source and every command: a typed session and the
//! rig config chosen for it (`choose_config`, one rule) set up a `Processing`, the
//! dispatch by test kind; source events (`events`, from the sources of `sources` or the CAN
//! socket) feed it block by block; it yields results messages as it goes and the session's
//! `SessionResults` at the end. `replay` (and with it `accept`, `export`, `diagnose`), the
//! daemon (`run`) and the blind cases all drive it.
//!
//! The recording's own channel facts win over the config's: a block's sample rate sets the
//! analysis' rate, and a channel the processing needs that the recording lacks, or whose unit
//! differs from the config's, is a `PipelineError::Contradiction`.

pub mod checks;
pub mod config;
pub mod events;
pub mod ingest;
pub mod sources;

pub use config::{ChosenConfig, GivenConfig, choose_config};
pub use events::{Driven, DurationLimit, Pacer, Source, SourceEvent, StopReason, read_ahead};

use crate::analysis::{HammerAnalysis, HammerResults, ResultMessage, RunupAnalysis, RunupResults};
use crate::config::{ConfigError, RigConfig};
use crate::fem::FemError;
use crate::proto::SampleBlock;
use crate::rig::RigModel;
use crate::session::{Session, TestKind};
use crate::signal::ChannelRole;
use std::collections::BTreeSet;
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Setup(String),
    /// Options that contradict each other or name nothing.
    #[error("{0}")]
    Usage(String),
    #[error("the rig's model: {0}")]
    Model(#[from] FemError),
    #[error(transparent)]
    Analysis(#[from] crate::analysis::AnalysisError),
    #[error("{0}")]
    Session(#[from] crate::session::SessionError),
    /// The recording and the config disagree where the analysis cannot reconcile them.
    #[error("the recording and the rig config {config} disagree: {message}")]
    Contradiction { config: String, message: String },
}

/// A session's results, by test kind.
#[derive(Clone, Debug, serde::Serialize)]
#[serde(untagged)]
pub enum SessionResults {
    /// `hits`, `frf`, `modes`, `comparison`, `verdict`.
    Hammer(Box<HammerResults>),
    /// `speed`, `order_1x`, `order_2x`, `critical_speeds`, `balance`, ...
    Runup(Box<RunupResults>),
}

impl SessionResults {
    pub fn test(&self) -> TestKind {
        match self {
            SessionResults::Hammer(_) => TestKind::Hammer,
            SessionResults::Runup(_) => TestKind::Runup,
        }
    }

    pub fn hammer(&self) -> Option<&HammerResults> {
        match self {
            SessionResults::Hammer(h) => Some(h),
            SessionResults::Runup(_) => None,
        }
    }

    pub fn runup(&self) -> Option<&RunupResults> {
        match self {
            SessionResults::Runup(r) => Some(r),
            SessionResults::Hammer(_) => None,
        }
    }
}

/// The analysis of one test kind: the dispatch, here and nowhere else.
enum Analysis {
    Hammer(Box<HammerAnalysis>),
    Runup(Box<RunupAnalysis>),
}

impl Analysis {
    /// `emit`: results messages are wanted as the blocks come, so nothing of the set-up is
    /// left to run beside the analysis (`RunupAnalysis::beside`).
    fn new(rig: &Arc<RigModel>, session: &Session, emit: bool) -> Result<Self, PipelineError> {
        Ok(match session.points()? {
            None => Analysis::Runup(Box::new(match emit {
                true => RunupAnalysis::new(rig)?,
                false => RunupAnalysis::beside(rig)?,
            })),
            Some((excitation_mm, response_mm)) => Analysis::Hammer(Box::new(HammerAnalysis::new(
                rig,
                excitation_mm,
                response_mm,
            )?)),
        })
    }
}

/// One session's processing: set up from its config and session, fed blocks, its results
/// messages and the operator's status line as it goes, its results at the end.
pub struct Processing {
    config: RigConfig,
    model: Arc<RigModel>,
    origin: String,
    session: Session,
    analysis: Analysis,
    /// The rate the analysis is set up at (the recording's, once a block has come).
    rate_hz: f64,
    rate_from_blocks: bool,
    /// Channels the processing needs: (role, name).
    needed: Vec<(ChannelRole, String)>,
    seen: BTreeSet<String>,
    /// Whether results messages are wanted (a recorder or live view takes them).
    emit: bool,
    status: String,
    verdict: String,
}

impl Processing {
    /// Sets up the session's analysis with `config` (from `origin`, for messages); `emit`:
    /// results messages are wanted as the blocks come.
    pub fn new(
        chosen: &ChosenConfig,
        session: &Session,
        emit: bool,
    ) -> Result<Self, PipelineError> {
        let config = chosen.config();
        let model = chosen.model()?;
        let analysis = Analysis::new(&model, session, emit)?;
        let mut needed = Vec::new();
        let roles: &[ChannelRole] = match session.test {
            TestKind::Hammer => &[ChannelRole::Force, ChannelRole::Response],
            TestKind::Runup => &[ChannelRole::Response],
        };
        for &role in roles {
            let name = match (&analysis, role) {
                (Analysis::Hammer(a), ChannelRole::Response) => a.response_channel().to_string(),
                _ => config
                    .channel(role)
                    .map(|c| c.name.clone())
                    .unwrap_or_default(),
            };
            needed.push((role, name));
        }
        Ok(Self {
            config: config.clone(),
            model,
            origin: chosen.origin().to_string(),
            session: session.clone(),
            analysis,
            rate_hz: config.daq.sample_rate_hz,
            rate_from_blocks: false,
            needed,
            seen: BTreeSet::new(),
            emit,
            status: String::new(),
            verdict: String::new(),
        })
    }

    pub fn session(&self) -> &Session {
        &self.session
    }

    pub fn config(&self) -> &RigConfig {
        &self.config
    }

    /// The model the session is held against (the chosen config's; the recording's sample
    /// rate, which may differ from the config's, does not change it).
    pub fn model(&self) -> &Arc<RigModel> {
        &self.model
    }

    /// The config as the analysis uses it: the chosen one with the recording's channel facts.
    fn contradiction(&self, message: String) -> PipelineError {
        PipelineError::Contradiction {
            config: self.origin.clone(),
            message,
        }
    }

    /// Checks a block's channel facts against the config's; the first block's rate becomes
    /// the analysis' rate (the analysis is set up again if the config said another).
    fn facts(&mut self, b: &SampleBlock) -> Result<(), PipelineError> {
        if let Some(spec) = self.config.channels.iter().find(|c| c.name == b.channel)
            && self.needed.iter().any(|(_, n)| n == &b.channel)
            && !b.unit.is_empty()
            && b.unit != spec.unit
        {
            return Err(self.contradiction(format!(
                "channel '{}' is in {} in the recording and in {} in the config (channels[].unit)",
                b.channel, b.unit, spec.unit
            )));
        }
        if !self.seen.contains(&b.channel) {
            self.seen.insert(b.channel.clone());
        }
        if !self.rate_from_blocks {
            self.rate_from_blocks = true;
            if b.sample_rate_hz.is_finite()
                && b.sample_rate_hz > 0.0
                && b.sample_rate_hz != self.rate_hz
            {
                tracing::info!(
                    recording_hz = b.sample_rate_hz,
                    config_hz = self.rate_hz,
                    "the recording's sample rate wins over the config's daq.sample_rate_hz"
                );
                self.config.daq.sample_rate_hz = b.sample_rate_hz;
                self.rate_hz = b.sample_rate_hz;
                // new processors at the recording's rate; the model does not depend on it
                match &mut self.analysis {
                    Analysis::Hammer(a) => a.resample(&self.config),
                    Analysis::Runup(a) => a.resample(&self.config),
                }?;
            }
        } else if self.needed.iter().any(|(_, n)| n == &b.channel)
            && b.sample_rate_hz != self.rate_hz
        {
            return Err(self.contradiction(format!(
                "channel '{}' is sampled at {} Hz, the session's other channels at {} Hz (daq.sample_rate_hz)",
                b.channel, b.sample_rate_hz, self.rate_hz
            )));
        }
        Ok(())
    }

    /// Feeds one block; the results messages it completed go to `out` (when `emit`).
    pub fn push(
        &mut self,
        b: &SampleBlock,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) -> Result<(), PipelineError> {
        self.push_block(b, None, out)
    }

    /// `push` for a block that went through the block checks: `finite` is what they found
    /// of its samples (`checks::Checkup`), which are not scanned again.
    pub fn push_checked(
        &mut self,
        b: &SampleBlock,
        finite: bool,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) -> Result<(), PipelineError> {
        self.push_block(b, Some(finite), out)
    }

    fn push_block(
        &mut self,
        b: &SampleBlock,
        finite: Option<bool>,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) -> Result<(), PipelineError> {
        self.facts(b)?;
        match &mut self.analysis {
            Analysis::Hammer(a) => {
                let hits = a.push(b);
                if !hits.is_empty() && self.emit {
                    let r = a.results();
                    self.status = format!(
                        "hits {} accepted, {} rejected; {}",
                        r.hits.iter().filter(|h| h.accepted).count(),
                        r.hits.iter().filter(|h| !h.accepted).count(),
                        r.verdict
                            .as_ref()
                            .map_or("no verdict yet", |v| v.reason.as_str())
                    );
                    out.extend(r.messages(&hits, b.t0_ns));
                }
            }
            Analysis::Runup(a) => {
                if !finite.unwrap_or_else(|| checks::non_finite(&b.samples).is_none()) {
                    // left out of the speed, the orders and the waterfall: a gap to them
                    // (the checks counted it as an ingest event)
                    return Ok(());
                }
                let from = out.len();
                a.push(b, out);
                if let Some(e) = a.take_failure() {
                    return Err(e.into());
                }
                if !self.emit {
                    out.truncate(from);
                    return Ok(());
                }
                for (_, m) in &out[from..] {
                    match m {
                        ResultMessage::Critical(c) => {
                            self.verdict = if c.found {
                                format!(
                                    "{} critical {:.0} rpm against {:.0} predicted ({:+.2} %): {}",
                                    c.sweep,
                                    c.measured_rpm,
                                    c.predicted_rpm,
                                    c.error_pct,
                                    if c.passed { "passed" } else { "FAILED" }
                                )
                            } else {
                                format!(
                                    "{} critical near {:.0} rpm not found: FAILED",
                                    c.sweep, c.predicted_rpm
                                )
                            };
                        }
                        ResultMessage::Speed(s) => {
                            self.status = format!("speed {:.0} rpm ({})", s.speed_rpm, s.source);
                            if !self.verdict.is_empty() {
                                self.status += "; ";
                                self.status += &self.verdict;
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
        Ok(())
    }

    /// The operator's line: speed and the critical-speed check, or hits and the verdict.
    pub fn status(&self) -> &str {
        &self.status
    }

    /// The session's results (the last messages of a run-up go to `out`). A channel the
    /// processing needs that never came is a contradiction of the recording and the config.
    pub fn finish(
        &mut self,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) -> Result<SessionResults, PipelineError> {
        if !self.seen.is_empty()
            && let Some((role, name)) = self.needed.iter().find(|(_, n)| !self.seen.contains(n))
        {
            return Err(self.contradiction(format!(
                "the config's {} channel '{name}' is not in the recording, whose channels are {} (channels[].name)",
                format!("{role:?}").to_lowercase(),
                self.seen.iter().cloned().collect::<Vec<_>>().join(", ")
            )));
        }
        Ok(match &mut self.analysis {
            Analysis::Hammer(a) => SessionResults::Hammer(Box::new(a.results())),
            Analysis::Runup(a) => {
                let from = out.len();
                let r = a.finish(out)?;
                if !self.emit {
                    out.truncate(from);
                }
                SessionResults::Runup(Box::new(r))
            }
        })
    }
}
