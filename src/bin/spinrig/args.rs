//! The command line's arguments: every command and its options, as `clap` parses them.

use clap::{Args, Parser, Subcommand};
use spinrig::config::ConfigError;
use spinrig::pipeline::GivenConfig;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "spinrig",
    version,
    about = "Data acquisition and processing for high-speed rotor test rigs"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Predictions of the embedded rotordynamic model: free-free modes, Campbell diagram,
    /// critical speeds, unbalance response, burst speed.
    Predict(PredictArgs),
    /// Simulate a hammer test or a spin-up (the config's [test]) into a recording.
    Simulate(SimulateArgs),
    /// Replay a recording (.mcap) or a candump -l log (.log) and report what it holds.
    Replay(ReplayArgs),
    /// Rewrite a recording whose writer died into a valid, indexed file.
    Recover(RecoverArgs),
    /// Export a session's results: UFF 58 (FRF and coherence) and CSV tables.
    Export(ExportArgs),
    /// The daemon: the simulated rig of the config at real time, recorded and analysed, until
    /// it ends or SIGTERM/SIGINT; SIGHUP starts a new session file.
    Run(RunArgs),
    /// Acceptance checks of recordings against the rig config's limits and the model
    /// (exit 0 all passed, 1 a check failed, 2 bad input).
    Accept(AcceptArgs),
    /// The sim-to-real gap: where recordings leave the model, which unmodelled effect explains
    /// it, how far the gap shrinks with it (and on the recordings not fitted); `--blind N`
    /// checks the diagnosis on simulated sessions whose effect it is not told.
    Diagnose(DiagnoseArgs),
    /// Two-plane balancing from run-ups: each plane's unbalance and the correction mass, by
    /// the model from one run-up, and by influence coefficients from a reference run-up and
    /// one trial run per plane.
    Balance(BalanceArgs),
}

#[derive(Args)]
pub struct BalanceArgs {
    /// The reference run-up (.mcap or .log), then one trial run per plane, each with a known
    /// trial mass on its plane.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// The trial mass of each trial run, in their order: `PLANE:MASS_MG@ANGLE_DEG`, with
    /// `/RADIUS_MM` when not at the config's balancing.radius_mm (default: each run's session
    /// metadata, `trial_mass`).
    #[arg(long = "trial-mass", value_name = "PLANE:MASS_MG@ANGLE_DEG")]
    pub trial_mass: Vec<spinrig::balance::runs::TrialMassArg>,
    #[command(flatten)]
    pub config: AnalysisConfigArgs,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct DiagnoseArgs {
    /// Recordings (.mcap) or candump logs (.log) of hammer tests and run-ups of the same
    /// rotor.
    #[arg(required_unless_present_any = ["blind", "measured"])]
    pub files: Vec<PathBuf>,
    /// A table of values measured elsewhere (a report, another tool): free-free natural
    /// frequencies and critical speeds with their uncertainties and rigs (TOML; see
    /// docs/diagnose.md), diagnosed with the recordings, if any.
    #[arg(long, value_name = "FILE", conflicts_with = "blind")]
    pub measured: Vec<PathBuf>,
    /// Rig config instead of the one attached: `CONFIG` for every recording, or
    /// `RECORDING=CONFIG` for one (repeat for others; a hammer test and a run-up of one rotor
    /// are two rigs). A recording with none attached and none given is held against the
    /// embedded config its session's rig names.
    #[arg(long, value_name = "[RECORDING=]CONFIG")]
    pub config: Vec<String>,
    /// Override a value of each recording's config (TOML syntax; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Write gap.svg (each observable's error before and after the verdict's effect) here.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Generate N simulated cases with hidden effects, diagnose each without the truth and
    /// print the confusion matrix and the scores.
    #[arg(long, value_name = "N", conflicts_with = "files")]
    pub blind: Option<usize>,
    /// Seed of the blind cases.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// With --blind: the ideal cases, whose truth damps, places and senses exactly as the
    /// model assumes (the earlier scores), instead of the realistic ones.
    #[arg(long, requires = "blind")]
    pub ideal: bool,
    /// With --blind: diagnose only case K of the run (its hidden effect and the whole
    /// diagnosis, as for recordings).
    #[arg(long, value_name = "K", requires = "blind")]
    pub case: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Directory of the session files; default $STATE_DIRECTORY (systemd) or ./sessions.
    #[arg(long, value_name = "DIR")]
    pub record_dir: Option<PathBuf>,
    /// Stop after this many seconds of data.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// No status line on stderr (it is off under systemd anyway).
    #[arg(long)]
    pub quiet: bool,
    /// No live view (Foxglove WebSocket server), whatever `daemon.live.enabled` says.
    #[arg(long)]
    pub no_live: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct AcceptArgs {
    /// Recordings (.mcap) or candump logs (.log) of hammer tests or run-ups.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub config: AnalysisConfigArgs,
    /// Also write the checks as JUnit XML.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct ExportArgs {
    /// The recording (.mcap) or candump log (.log) of a hammer test or a run-up.
    pub file: PathBuf,
    #[command(flatten)]
    pub config: AnalysisConfigArgs,
    /// Write the averaged H1 and its coherence as UFF 58 (ASCII, double precision).
    #[arg(long, value_name = "OUT")]
    pub uff: Option<PathBuf>,
    /// Write the tables into this directory: hits.csv, frf.csv, modes.csv and comparison.csv
    /// for a hammer test; speed.csv, orders.csv, waterfall.csv, waterfall_peaks.csv,
    /// critical_speeds.csv and campbell.csv for a run-up.
    #[arg(long, value_name = "DIR")]
    pub csv: Option<PathBuf>,
    /// Write the plots here: frf.svg/.png (FRF with the prediction, coherence, rejected hits)
    /// for a hammer test; waterfall.png, campbell.svg/.png and bode.svg/.png for a run-up.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct ConfigArgs {
    /// Rig config (TOML); default: the embedded etc-prototype rig.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override a config value, e.g. `--set daq.sample_rate_hz=25600` (TOML syntax; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Which config analyses a recording: the attached one, unless these are given.
#[derive(Args)]
pub struct AnalysisConfigArgs {
    /// Rig config (TOML) instead of the one attached to the recording (a candump log, which
    /// has none, is decoded with it; default there: the embedded etc-prototype rig).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override a value of that config, e.g. `--set processing.runup.min_phase_shift_deg=60`
    /// (TOML syntax; repeatable). The recording's own channel facts (sample rate, units)
    /// always win.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl AnalysisConfigArgs {
    pub fn given(&self) -> Result<GivenConfig, ConfigError> {
        GivenConfig::load(self.config.as_deref(), &self.set)
    }
}

impl ConfigArgs {
    pub fn given(&self) -> Result<GivenConfig, ConfigError> {
        GivenConfig::load(self.config.as_deref(), &self.set)
    }
}

#[derive(Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Output file: an MCAP recording, or a candump -l log if it ends in `.log`.
    #[arg(long, short, value_name = "FILE")]
    pub out: PathBuf,
    /// Random seed (default: simulator.seed of the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Inject an unmodelled effect, `NAME:param=value,...` (repeatable).
    #[arg(long = "effect", value_name = "NAME:PARAMS")]
    pub effects: Vec<String>,
    /// Write the simulator's truth to this JSON file (never into the recording).
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Measurement point that is hit (hammer tests).
    #[arg(long, value_name = "POINT")]
    pub excitation: Option<String>,
    /// Measurement point of the accelerometer (hammer tests).
    #[arg(long, value_name = "POINT")]
    pub response: Option<String>,
    /// Number of hits (hammer tests).
    #[arg(long)]
    pub hits: Option<usize>,
    /// Share of hits that bounce into a double hit, 0-1.
    #[arg(long)]
    pub double_hit_rate: Option<f64>,
    /// Share of hits that overload the force channel, 0-1.
    #[arg(long)]
    pub overload_rate: Option<f64>,
    /// Pace at real time and time-stamp with the wall clock (as a live source).
    #[arg(long)]
    pub realtime: bool,
    /// A trial mass on the rotor of a run-up, `PLANE:MASS_MG@ANGLE_DEG[/RADIUS_MM]` (default
    /// radius: balancing.radius_mm), recorded in the session metadata for `spinrig balance`.
    #[arg(long = "trial-mass", value_name = "PLANE:MASS_MG@ANGLE_DEG")]
    pub trial_mass: Option<spinrig::balance::runs::TrialMassArg>,
    /// Make the corrections of a `spinrig balance --json` output on the rotor of a run-up
    /// (repeatable: corrections made one after the other).
    #[arg(long = "correct", value_name = "BALANCE_JSON")]
    pub correct: Vec<PathBuf>,
    /// Which method's corrections `--correct` makes: `model` or `influence_coefficients`
    /// (default: the influence coefficients' when the file has them, else the model's).
    #[arg(long = "correct-by", value_name = "METHOD", requires = "correct")]
    pub correct_by: Option<String>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The recording (.mcap) or candump log (.log).
    pub file: PathBuf,
    #[command(flatten)]
    pub config: AnalysisConfigArgs,
    /// Pace at the recording's clock instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// Record what is replayed into this MCAP file (a candump log becomes a recording).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct RecoverArgs {
    /// The damaged recording.
    pub input: PathBuf,
    /// Where to write the repaired one.
    pub output: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct PredictArgs {
    /// Rig config (TOML); default: the embedded etc-prototype rig.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Identify the O-rings' Maxwell-Wiechert parameters from the data-driven model and use them.
    #[arg(long)]
    pub fit_supports: bool,
    /// Print one JSON document instead of tables.
    #[arg(long)]
    pub json: bool,
}
