//! The simulated rig: hammer tests on a free-free config and spin-ups of a supported one, with
//! the embedded model as truth, streamed block by block and deterministic for a seed.
//!
//! A simulation sees the config with the injected effects applied; the recording gets the
//! config as written (the effects are what a diagnosis must find). The truth goes to a sidecar
//! only when asked for.

mod hammer;
mod runup;

pub use hammer::HammerSim;
pub use runup::RunupSim;

use crate::config::{ChannelSpec, RigConfig};
use crate::effects::{Effect, EffectError, magnetic_pull_limit_n_m};
use crate::fem::FemError;
use crate::proto::SampleBlock;
use crate::rig::RigModel;
use crate::session::{Session, TestKind};
use crate::signal::sample_time_ns;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

/// 2026-01-01T00:00:00Z: the default start of a simulated session, so that a seed repeats it
/// exactly.
pub const DEFAULT_START_NS: u64 = 1_767_225_600_000_000_000;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("rig '{rig}': {message}")]
    Setup { rig: String, message: String },
    #[error(transparent)]
    Effect(#[from] EffectError),
    #[error("rig '{rig}': model: {source}")]
    Model { rig: String, source: FemError },
}

/// What a simulation may be told beyond the config.
#[derive(Clone, Debug, Default)]
pub struct SimOptions {
    /// Overrides `simulator.seed`.
    pub seed: Option<u64>,
    pub start_ns: Option<u64>,
    pub effects: Vec<Effect>,
    /// Overrides `test.excitation_point` / `test.response_point` (measurement point names).
    pub excitation_point: Option<String>,
    pub response_point: Option<String>,
    pub hits: Option<usize>,
    pub double_hit_rate: Option<f64>,
    pub overload_rate: Option<f64>,
}

/// A running simulation.
pub enum Simulation {
    Hammer(Box<HammerSim>),
    Runup(Box<RunupSim>),
}

impl Simulation {
    /// Sets up the test that the config's `[test]` names.
    pub fn new(
        config: &RigConfig,
        config_toml: &str,
        options: &SimOptions,
    ) -> Result<Self, SimError> {
        Self::set_up(config, None, config_toml, options)
    }

    /// `new` with the config's model already built (`model.config` is the config): the
    /// simulated rig shares it unless the effects change it.
    pub fn with_model(
        model: &Arc<RigModel>,
        config_toml: &str,
        options: &SimOptions,
    ) -> Result<Self, SimError> {
        Self::set_up(&model.config, Some(model), config_toml, options)
    }

    fn set_up(
        config: &RigConfig,
        nominal: Option<&Arc<RigModel>>,
        config_toml: &str,
        options: &SimOptions,
    ) -> Result<Self, SimError> {
        let kind = config
            .test
            .as_ref()
            .map(|t| t.kind)
            .ok_or_else(|| SimError::Setup {
                rig: config.rig.name.clone(),
                message: "the config has no [test] section: say kind = \"hammer\" or \"runup\""
                    .into(),
            })?;
        if kind == TestKind::Runup {
            for (flag, set) in [
                ("--hits", options.hits.is_some()),
                ("--double-hit-rate", options.double_hit_rate.is_some()),
                ("--overload-rate", options.overload_rate.is_some()),
                ("--excitation", options.excitation_point.is_some()),
                ("--response", options.response_point.is_some()),
            ] {
                if set {
                    return Err(SimError::Setup {
                        rig: config.rig.name.clone(),
                        message: format!(
                            "{flag} applies to hammer tests; this config runs a run-up"
                        ),
                    });
                }
            }
        }
        let mut effective = config.clone();
        let mut applied = Vec::new();
        for e in &options.effects {
            if e.apply(&mut effective, kind)? {
                applied.push(e.clone());
            } else {
                tracing::warn!(
                    effect = e.name(),
                    "the effect does not apply to this test; ignored"
                );
            }
        }
        // a pull at or past the static stability limit leaves no rotor to spin
        let pull_n_m: f64 = applied
            .iter()
            .map(|e| match e {
                Effect::MagneticPull { stiffness_n_m } => *stiffness_n_m,
                _ => 0.0,
            })
            .sum();
        if pull_n_m > 0.0
            && let Some(margin_n_m) = magnetic_pull_limit_n_m(&effective)?
            && margin_n_m <= 0.0
        {
            return Err(SimError::Setup {
                rig: config.rig.name.clone(),
                message: format!(
                    "magnetic_pull: stiffness_n_m = {pull_n_m} is at or past this rig's static \
                     stability limit, {:.4e} N/m with the other effects: the rotor would be \
                     pulled onto its stops",
                    pull_n_m + margin_n_m
                ),
            });
        }
        let problems = effective.problems();
        if let Some(p) = problems.first() {
            return Err(SimError::Setup {
                rig: config.rig.name.clone(),
                message: format!("with the effects applied the config is invalid: {p}"),
            });
        }
        let seed = options
            .seed
            .unwrap_or_else(|| config.simulator.as_ref().map_or(0, |s| s.seed));
        let start_ns = options.start_ns.unwrap_or(DEFAULT_START_NS);
        let common = Common {
            rig: config.rig.name.clone(),
            config_toml: config_toml.to_string(),
            seed,
            start_ns,
            effects: applied,
            sample_rate_hz: config.daq.sample_rate_hz,
            block_size: config.daq.block_size,
            produced: 0,
            queue: VecDeque::new(),
        };
        let model = match nominal.filter(|m| m.config == effective) {
            Some(m) => Arc::clone(m),
            None => Arc::new(
                RigModel::build(&effective).map_err(|source| SimError::Model {
                    rig: config.rig.name.clone(),
                    source,
                })?,
            ),
        };
        Ok(match kind {
            TestKind::Hammer => {
                Simulation::Hammer(Box::new(HammerSim::new(config, model, options, common)?))
            }
            TestKind::Runup => Simulation::Runup(Box::new(RunupSim::new(model, common)?)),
        })
    }

    pub fn session(&self) -> Session {
        match self {
            Simulation::Hammer(s) => s.session(),
            Simulation::Runup(s) => s.session(),
        }
    }

    /// Length of the session, s.
    pub fn duration_s(&self) -> f64 {
        match self {
            Simulation::Hammer(s) => s.duration_s(),
            Simulation::Runup(s) => s.duration_s(),
        }
    }

    /// The truth, for the sidecar file (computes predictions; call only when asked for).
    pub fn truth(&self) -> Result<serde_json::Value, SimError> {
        match self {
            Simulation::Hammer(s) => s.truth(),
            Simulation::Runup(s) => s.truth(),
        }
    }

    /// The channels it produces, one block each per round, in this order.
    pub fn channels(&self) -> &[ChannelSpec] {
        match self {
            Simulation::Hammer(s) => s.channels(),
            Simulation::Runup(s) => s.channels(),
        }
    }

    pub fn common(&self) -> &Common {
        match self {
            Simulation::Hammer(s) => &s.common,
            Simulation::Runup(s) => &s.common,
        }
    }
}

impl Iterator for Simulation {
    type Item = SampleBlock;
    fn next(&mut self) -> Option<SampleBlock> {
        match self {
            Simulation::Hammer(s) => s.next_block(),
            Simulation::Runup(s) => s.next_block(),
        }
    }
}

/// State shared by both kinds of simulation.
#[derive(Clone, Debug)]
pub struct Common {
    pub rig: String,
    pub config_toml: String,
    pub seed: u64,
    pub start_ns: u64,
    pub effects: Vec<Effect>,
    pub sample_rate_hz: f64,
    pub block_size: usize,
    /// Samples produced per channel so far.
    pub produced: u64,
    queue: VecDeque<SampleBlock>,
}

impl Common {
    fn session(&self, test: TestKind, exc_mm: Option<f64>, resp_mm: Option<f64>) -> Session {
        let mut extra = BTreeMap::new();
        extra.insert("seed".into(), self.seed.to_string());
        Session {
            test,
            rig: self.rig.clone(),
            excitation_point_mm: exc_mm,
            response_point_mm: resp_mm,
            source: "sim".into(),
            start_ns: self.start_ns,
            config_toml: self.config_toml.clone(),
            extra,
        }
    }

    /// Queues one block per channel from `buffers` (same length), starting at `produced`.
    fn push(&mut self, channels: &[ChannelSpec], buffers: &mut [Vec<f32>]) {
        let n = buffers.first().map_or(0, Vec::len);
        if n == 0 {
            return;
        }
        let t0 = sample_time_ns(self.start_ns, self.produced, self.sample_rate_hz);
        for (c, buf) in channels.iter().zip(buffers.iter_mut()) {
            self.queue.push_back(SampleBlock {
                channel: c.name.clone(),
                unit: c.unit.clone(),
                sample_rate_hz: self.sample_rate_hz,
                first_sample: self.produced,
                t0_ns: t0,
                samples: std::mem::take(buf),
            });
        }
        self.produced += n as u64;
    }

    fn pop(&mut self) -> Option<SampleBlock> {
        self.queue.pop_front()
    }

    /// What the next block call does for a session of `total` samples per channel.
    fn next(&mut self, total: u64) -> Next {
        if let Some(b) = self.pop() {
            return Next::Ready(b);
        }
        match total.saturating_sub(self.produced) {
            0 => Next::Done,
            remaining => Next::Generate(remaining.min(self.block_size as u64) as usize),
        }
    }
}

/// A queued block to hand out, the number of samples to generate for the next round, or the
/// end of the session.
enum Next {
    Ready(SampleBlock),
    Generate(usize),
    Done,
}

/// Clips to the channel's range, as the ADC does.
fn clip(x: f64, range: f64) -> f32 {
    x.clamp(-range, range) as f32
}
