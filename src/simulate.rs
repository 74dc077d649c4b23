//! `spinrig simulate`: runs the simulated rig into an MCAP recording or a candump log, as fast
//! as possible or at real time, and writes the truth sidecar when asked.

use crate::config::RigConfig;
use crate::pipeline::Pacer;
use crate::record::{RecordStats, Recorder};
use crate::source::can::{FrameEncoder, format_candump_line};
use crate::source::sim::{SimError, SimOptions, Simulation};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error("{file}: {source}")]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("rig '{0}' defines no CAN layout (channels[].can): cannot write a candump log")]
    NoCanLayout(String),
}

/// Where the session goes.
#[derive(Clone, Debug)]
pub enum Output {
    Mcap(PathBuf),
    Candump(PathBuf),
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct SimulateReport {
    pub output: String,
    pub test: String,
    pub rig: String,
    pub seed: u64,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
    pub blocks: u64,
    pub samples: u64,
    pub can_frames: u64,
    pub bytes: u64,
    pub truth: Option<String>,
    pub wall_time_s: f64,
}

/// Whole seconds of the session simulated, told to a `Progress` as they pass.
struct SecondsDone {
    start_ns: u64,
    told: u64,
}

impl SecondsDone {
    fn at(&mut self, t_ns: u64, progress: &dyn crate::progress::Progress) {
        let done = t_ns.saturating_sub(self.start_ns) / 1_000_000_000;
        if done > self.told {
            progress.advance(done - self.told);
            self.told = done;
        }
    }
}

/// Simulates one session of `config` into `output` (which takes its place only once whole),
/// and its truth into `truth`; at real time with `realtime`. `progress` is told of each
/// simulated second.
pub fn simulate(
    config: &RigConfig,
    config_toml: &str,
    options: &SimOptions,
    output: &Output,
    truth: Option<&Path>,
    realtime: bool,
    progress: &dyn crate::progress::Progress,
) -> Result<SimulateReport, SimulateError> {
    let started = std::time::Instant::now();
    let mut options = options.clone();
    if realtime && options.start_ns.is_none() {
        options.start_ns = Some(
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64),
        );
    }
    let mut sim = Simulation::new(config, config_toml, &options)?;
    let session = sim.session();
    // the truth is computed before the session runs, and written after it is in place
    let truth_text = match truth {
        Some(path) => Some((
            path,
            serde_json::to_string_pretty(&sim.truth()?).map_err(|e| SimulateError::Io {
                file: path.to_path_buf(),
                source: e.into(),
            })? + "\n",
        )),
        None => None,
    };
    let mut pacer = Pacer::new(1.0);
    progress.begin(Some(sim.duration_s().ceil() as u64), "simulated s");
    let mut seconds = SecondsDone {
        start_ns: session.start_ns,
        told: 0,
    };
    let (mut blocks, mut samples, mut frames) = (0u64, 0u64, 0u64);
    let path = match output {
        Output::Mcap(p) | Output::Candump(p) => p.clone(),
    };
    let io = |source| SimulateError::Io {
        file: path.clone(),
        source,
    };
    // the session takes the place of its destination only once it is whole
    let staged = crate::output::Staged::new(&path);
    match output {
        Output::Mcap(_) => {
            let mut rec = Recorder::create(staged.partial(), &session)?;
            for block in sim.by_ref() {
                if realtime {
                    pacer.wait_until(block.t0_ns);
                }
                seconds.at(block.t0_ns, progress);
                rec.write_block(&block)?;
            }
            let RecordStats {
                blocks: b,
                samples: s,
                ..
            } = rec.finish()?;
            blocks = b;
            samples = s;
        }
        Output::Candump(_) => {
            let mut enc = FrameEncoder::new(config);
            if !config.channels.iter().any(|c| c.can.is_some()) {
                return Err(SimulateError::NoCanLayout(config.rig.name.clone()));
            }
            let interface = config
                .can
                .as_ref()
                .map_or("can0".to_string(), |c| c.interface.clone());
            let mut w = BufWriter::new(File::create(staged.partial()).map_err(io)?);
            let mut out = Vec::new();
            let per_round = sim.channels().len().max(1) as u64;
            let mut produced = 0u64;
            let mut stream = sim.by_ref().peekable();
            while let Some(block) = stream.next() {
                blocks += 1;
                samples += block.samples.len() as u64;
                seconds.at(block.t0_ns, progress);
                enc.encode(&block, &mut out);
                produced += 1;
                // the simulator gives one block per channel per round: write a round in time order
                if !produced.is_multiple_of(per_round) && stream.peek().is_some() {
                    continue;
                }
                out.sort_by_key(|f| f.t_ns);
                for f in out.drain(..) {
                    if realtime {
                        pacer.wait_until(f.t_ns);
                    }
                    writeln!(w, "{}", format_candump_line(&f, &interface)).map_err(io)?;
                    frames += 1;
                }
            }
            w.flush().map_err(io)?;
        }
    }
    staged.commit().map_err(io)?;
    if let Some((truth_path, text)) = truth_text {
        crate::output::write_staged(truth_path, text.as_bytes()).map_err(|source| {
            SimulateError::Io {
                file: truth_path.to_path_buf(),
                source,
            }
        })?;
    }
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    Ok(SimulateReport {
        output: path.display().to_string(),
        test: session.test.as_str().into(),
        rig: session.rig,
        seed: sim.common().seed,
        duration_s: sim.duration_s(),
        sample_rate_hz: sim.common().sample_rate_hz,
        blocks,
        samples,
        can_frames: frames,
        bytes,
        truth: truth.map(|p| p.display().to_string()),
        wall_time_s: started.elapsed().as_secs_f64(),
    })
}
