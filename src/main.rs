//! The `spinrig` command line: parses arguments, runs one command, prints its result on stdout
//! (a table, or one JSON document with `--json`) and logs on stderr.
//!
//! Exit codes: 0 success, 1 an acceptance check failed, 2 bad input or usage, 74 a fault of
//! the machine (a full disk, a refused permission).

use clap::{Args, Parser, Subcommand};
use spinrig::config::{ConfigError, RigConfig};
use spinrig::effects::Effect;
use spinrig::pipeline::{GivenConfig, SessionResults};
use spinrig::predict::{PredictOptions, predict};
use spinrig::replay::ReplayOptions;
use spinrig::simulate::{Output, simulate};
use spinrig::source::sim::SimOptions;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "spinrig",
    version,
    about = "Data acquisition and processing for high-speed rotor test rigs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
}

#[derive(Args)]
struct DiagnoseArgs {
    /// Recordings (.mcap) or candump logs (.log) of hammer tests and run-ups of the same
    /// rotor.
    #[arg(required_unless_present_any = ["blind", "measured"])]
    files: Vec<PathBuf>,
    /// A table of values measured elsewhere (a report, another tool): free-free natural
    /// frequencies and critical speeds with their uncertainties and rigs (TOML; see
    /// docs/diagnose.md), diagnosed with the recordings, if any.
    #[arg(long, value_name = "FILE", conflicts_with = "blind")]
    measured: Vec<PathBuf>,
    /// Rig config instead of the one attached: `CONFIG` for every recording, or
    /// `RECORDING=CONFIG` for one (repeat for others; a hammer test and a run-up of one rotor
    /// are two rigs). A recording with none attached and none given is held against the
    /// embedded config its session's rig names.
    #[arg(long, value_name = "[RECORDING=]CONFIG")]
    config: Vec<String>,
    /// Override a value of each recording's config (TOML syntax; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write gap.svg (each observable's error before and after the verdict's effect) here.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Generate N simulated cases with hidden effects, diagnose each without the truth and
    /// print the confusion matrix and the scores.
    #[arg(long, value_name = "N", conflicts_with = "files")]
    blind: Option<usize>,
    /// Seed of the blind cases.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// With --blind: the ideal cases, whose truth damps, places and senses exactly as the
    /// model assumes (the earlier scores), instead of the realistic ones.
    #[arg(long, requires = "blind")]
    ideal: bool,
    /// With --blind: diagnose only case K of the run (its hidden effect and the whole
    /// diagnosis, as for recordings).
    #[arg(long, value_name = "K", requires = "blind")]
    case: Option<usize>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Directory of the session files; default $STATE_DIRECTORY (systemd) or ./sessions.
    #[arg(long, value_name = "DIR")]
    record_dir: Option<PathBuf>,
    /// Stop after this many seconds of data.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// No status line on stderr (it is off under systemd anyway).
    #[arg(long)]
    quiet: bool,
    /// No live view (Foxglove WebSocket server), whatever `daemon.live.enabled` says.
    #[arg(long)]
    no_live: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct AcceptArgs {
    /// Recordings (.mcap) or candump logs (.log) of hammer tests or run-ups.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    #[command(flatten)]
    config: AnalysisConfigArgs,
    /// Also write the checks as JUnit XML.
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ExportArgs {
    /// The recording (.mcap) or candump log (.log) of a hammer test or a run-up.
    file: PathBuf,
    #[command(flatten)]
    config: AnalysisConfigArgs,
    /// Write the averaged H1 and its coherence as UFF 58 (ASCII, double precision).
    #[arg(long, value_name = "OUT")]
    uff: Option<PathBuf>,
    /// Write the tables into this directory: hits.csv, frf.csv, modes.csv and comparison.csv
    /// for a hammer test; speed.csv, orders.csv, waterfall.csv, waterfall_peaks.csv,
    /// critical_speeds.csv and campbell.csv for a run-up.
    #[arg(long, value_name = "DIR")]
    csv: Option<PathBuf>,
    /// Write the plots here: frf.svg/.png (FRF with the prediction, coherence, rejected hits)
    /// for a hammer test; waterfall.png, campbell.svg/.png and bode.svg/.png for a run-up.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ConfigArgs {
    /// Rig config (TOML); default: the embedded etc-prototype rig.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override a config value, e.g. `--set daq.sample_rate_hz=25600` (TOML syntax; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// Which config analyses a recording: the attached one, unless these are given.
#[derive(Args)]
struct AnalysisConfigArgs {
    /// Rig config (TOML) instead of the one attached to the recording (a candump log, which
    /// has none, is decoded with it; default there: the embedded etc-prototype rig).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override a value of that config, e.g. `--set processing.runup.min_phase_shift_deg=60`
    /// (TOML syntax; repeatable). The recording's own channel facts (sample rate, units)
    /// always win.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl AnalysisConfigArgs {
    fn given(&self) -> Result<GivenConfig, Failure> {
        GivenConfig::load(self.config.as_deref(), &self.set)
            .map_err(|e| Failure::BadInput(e.to_string()))
    }
}

#[derive(Args)]
struct SimulateArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Output file: an MCAP recording, or a candump -l log if it ends in `.log`.
    #[arg(long, short, value_name = "FILE")]
    out: PathBuf,
    /// Random seed (default: simulator.seed of the config).
    #[arg(long)]
    seed: Option<u64>,
    /// Inject an unmodelled effect, `NAME:param=value,...` (repeatable).
    #[arg(long = "effect", value_name = "NAME:PARAMS")]
    effects: Vec<String>,
    /// Write the simulator's truth to this JSON file (never into the recording).
    #[arg(long, value_name = "FILE")]
    truth: Option<PathBuf>,
    /// Measurement point that is hit (hammer tests).
    #[arg(long, value_name = "POINT")]
    excitation: Option<String>,
    /// Measurement point of the accelerometer (hammer tests).
    #[arg(long, value_name = "POINT")]
    response: Option<String>,
    /// Number of hits (hammer tests).
    #[arg(long)]
    hits: Option<usize>,
    /// Share of hits that bounce into a double hit, 0-1.
    #[arg(long)]
    double_hit_rate: Option<f64>,
    /// Share of hits that overload the force channel, 0-1.
    #[arg(long)]
    overload_rate: Option<f64>,
    /// Pace at real time and time-stamp with the wall clock (as a live source).
    #[arg(long)]
    realtime: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ReplayArgs {
    /// The recording (.mcap) or candump log (.log).
    file: PathBuf,
    #[command(flatten)]
    config: AnalysisConfigArgs,
    /// Pace at the recording's clock instead of as fast as possible.
    #[arg(long)]
    realtime: bool,
    /// Record what is replayed into this MCAP file (a candump log becomes a recording).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RecoverArgs {
    /// The damaged recording.
    input: PathBuf,
    /// Where to write the repaired one.
    output: PathBuf,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct PredictArgs {
    /// Rig config (TOML); default: the embedded etc-prototype rig.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Identify the O-rings' Maxwell-Wiechert parameters from the data-driven model and use them.
    #[arg(long)]
    fit_supports: bool,
    /// Print one JSON document instead of tables.
    #[arg(long)]
    json: bool,
}

/// Writes to stdout; a reader that went away (a closed pipe, `| head`) is not an error of ours.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout().lock(), $($arg)*);
    }};
}

macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

/// Failure of a command, with its exit code.
enum Failure {
    /// Bad input or usage (exit 2): the message names the file, field or option.
    BadInput(String),
    /// An acceptance check failed (exit 1); the report was printed.
    Rejected,
    /// A fault of the machine (exit 74): a full disk, a refused permission.
    Machine(String),
}

impl Failure {
    /// A failure to write a recording: the machine's or the input's.
    fn record(e: &spinrig::record::RecordError) -> Self {
        match e.is_machine_fault() {
            true => Failure::Machine(e.to_string()),
            false => Failure::BadInput(e.to_string()),
        }
    }

    /// A failure to write `path`.
    fn write(path: &std::path::Path, e: &std::io::Error) -> Self {
        let message = format!("{}: {e}", path.display());
        match spinrig::fault::is_machine_fault(e) {
            true => Failure::Machine(message),
            false => Failure::BadInput(message),
        }
    }
}

fn load_config(path: Option<&PathBuf>) -> Result<RigConfig, ConfigError> {
    load_config_with(path, &[]).map(|(c, _)| c)
}

/// The config and the text it was parsed from (what a recording attaches).
fn load_config_with(
    path: Option<&PathBuf>,
    overrides: &[String],
) -> Result<(RigConfig, String), ConfigError> {
    let (text, origin) = match path {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                file: p.clone(),
                source,
            })?,
            p.clone(),
        ),
        None => (
            spinrig::config::DEFAULT_CONFIG.to_string(),
            PathBuf::from(spinrig::config::DEFAULT_CONFIG_NAME),
        ),
    };
    let text = spinrig::config::apply_overrides(&text, &origin, overrides)?;
    let config = RigConfig::parse(&text, &origin)?;
    Ok((config, text))
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure::BadInput(e.to_string()))?;
    outln!("{text}");
    Ok(())
}

fn run_simulate(args: &SimulateArgs) -> Result<(), Failure> {
    let (config, text) = load_config_with(args.config.config.as_ref(), &args.config.set)
        .map_err(|e| Failure::BadInput(e.to_string()))?;
    let effects = args
        .effects
        .iter()
        .map(|e| Effect::parse(e))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure::BadInput(format!("--effect: {e}")))?;
    let options = SimOptions {
        seed: args.seed,
        start_ns: None,
        effects,
        excitation_point: args.excitation.clone(),
        response_point: args.response.clone(),
        hits: args.hits,
        double_hit_rate: args.double_hit_rate,
        overload_rate: args.overload_rate,
    };
    for (name, rate) in [
        ("--double-hit-rate", args.double_hit_rate),
        ("--overload-rate", args.overload_rate),
    ] {
        if let Some(r) = rate
            && !(0.0..=1.0).contains(&r)
        {
            return Err(Failure::BadInput(format!("{name}: {r} is outside 0 to 1")));
        }
    }
    let output = if args.out.extension().is_some_and(|e| e == "log") {
        Output::Candump(args.out.clone())
    } else {
        Output::Mcap(args.out.clone())
    };
    let report = simulate(
        &config,
        &text,
        &options,
        &output,
        args.truth.as_deref(),
        args.realtime,
    )
    .map_err(|e| match &e {
        spinrig::simulate::SimulateError::Record(r) => Failure::record(r),
        spinrig::simulate::SimulateError::Io { file, source } => Failure::write(file, source),
        e => Failure::BadInput(e.to_string()),
    })?;
    if args.json {
        return print_json(&report);
    }
    out!("{}", spinrig::render::simulate_summary(&report));
    Ok(())
}

fn run_replay(args: &ReplayArgs) -> Result<(), Failure> {
    let options = ReplayOptions {
        realtime: args.realtime,
        record: args.record.clone(),
        analyse: true,
        config: args.config.given()?,
    };
    let report = spinrig::replay::replay(&args.file, &options).map_err(|e| replay_failure(&e))?;
    if args.json {
        print_json(&report)?;
    } else {
        out!("{}", spinrig::render::replay_table(&report));
    }
    if let Some(d) = &report.damage {
        return Err(Failure::BadInput(format!(
            "{}\n  {}",
            d.error, d.explanation
        )));
    }
    Ok(())
}

fn run_export(args: &ExportArgs) -> Result<(), Failure> {
    if args.uff.is_none() && args.csv.is_none() && args.plots.is_none() {
        return Err(Failure::BadInput(
            "export: say what to write: --uff OUT, --csv DIR and/or --plots DIR".into(),
        ));
    }
    let report = replay_analysed(&args.file, &args.config.given()?)?;
    let file = args.file.display();
    let mut title = format!(
        "{} ({})",
        report.session.get("rig").map_or("", String::as_str),
        args.file
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
    );
    let csv_err = |dir: &PathBuf| {
        let d = dir.clone();
        move |e: std::io::Error| Failure::write(&d, &e)
    };
    let plot_err = |e: spinrig::plots::PlotError| Failure::BadInput(e.to_string());
    let mut written: Vec<PathBuf> = Vec::new();
    match &report.analysis {
        Some(SessionResults::Hammer(results)) => {
            if let Some(out) = &args.uff {
                let frf = results.frf.as_ref().ok_or_else(|| {
                    Failure::BadInput(format!("{file}: no accepted hit, so no FRF to export"))
                })?;
                let session = report.contract.as_ref().ok_or_else(|| {
                    Failure::BadInput(format!("{file}: the recording holds no session"))
                })?;
                let (excitation_point_mm, response_point_mm) =
                    session.points().ok().flatten().unwrap_or_default();
                let info = spinrig::export::UffInfo {
                    rig: session.rig.clone(),
                    excitation_point_mm,
                    response_point_mm,
                    date: match session.start_ns {
                        0 => String::new(),
                        t => spinrig::export::utc_date(t),
                    },
                };
                let io = |e: std::io::Error| Failure::write(out, &e);
                let mut w = std::io::BufWriter::new(std::fs::File::create(out).map_err(io)?);
                spinrig::export::write_uff58(&mut w, frf, &info).map_err(io)?;
                std::io::Write::flush(&mut w).map_err(io)?;
                written.push(out.clone());
            }
            if let Some(dir) = &args.csv {
                written.extend(spinrig::export::write_csv(dir, results).map_err(csv_err(dir))?);
            }
            if let Some(dir) = &args.plots {
                title += &format!(
                    ": {}",
                    results
                        .verdict
                        .as_ref()
                        .map_or("no verdict", |v| v.reason.as_str())
                );
                written
                    .extend(spinrig::plots::hammer_plots(dir, results, &title).map_err(plot_err)?);
            }
        }
        Some(SessionResults::Runup(r)) => {
            if args.uff.is_some() {
                return Err(Failure::BadInput(format!(
                    "{file}: a run-up has no FRF: --uff is for hammer tests (use --csv or --plots)"
                )));
            }
            if let Some(dir) = &args.csv {
                written.extend(spinrig::export::write_runup_csv(dir, r).map_err(csv_err(dir))?);
            }
            if let Some(dir) = &args.plots {
                written.extend(spinrig::plots::runup_plots(dir, r, &title).map_err(plot_err)?);
            }
        }
        None => {
            return Err(Failure::BadInput(format!(
                "{file}: a {} session; export covers hammer tests and run-ups",
                report.session.get("test").map_or("unknown", String::as_str)
            )));
        }
    }
    let written: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    if args.json {
        return print_json(&serde_json::json!({ "written": written }));
    }
    for w in written {
        outln!("wrote {w}");
    }
    Ok(())
}

fn run_daemon(args: &RunArgs) -> Result<(), Failure> {
    let (config, text) = load_config_with(args.config.config.as_ref(), &args.config.set)
        .map_err(|e| Failure::BadInput(e.to_string()))?;
    let options = spinrig::daemon::RunOptions {
        record_dir: args
            .record_dir
            .clone()
            .unwrap_or_else(spinrig::daemon::default_record_dir),
        duration_s: args.duration,
        status_line: !args.quiet && !spinrig::daemon::under_systemd(),
        live: !args.no_live,
        shutdown: None,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::BadInput(format!("cannot start the runtime: {e}")))?;
    let report = runtime
        .block_on(spinrig::daemon::run(&config, &text, &options))
        .map_err(|e| match &e {
            spinrig::daemon::DaemonError::Record(r) => Failure::record(r),
            e => Failure::BadInput(e.to_string()),
        })?;
    let ended = report.source_error.clone().map(|e| {
        Failure::BadInput(format!(
            "the source failed: {e}; what it gave until then is recorded in {}",
            report.files.join(", ")
        ))
    });
    if args.json {
        print_json(&report)?;
        return ended.map_or(Ok(()), Err);
    }
    out!("{}", spinrig::render::run_summary(&report));
    ended.map_or(Ok(()), Err)
}

/// Each recording's `--config`: `CONFIG` for all of them, `RECORDING=CONFIG` for one (by
/// its path as given or its file name), with the `--set` overrides for every one.
fn configs_per_file(
    specs: &[String],
    overrides: &[String],
    files: &[PathBuf],
) -> Result<Vec<GivenConfig>, Failure> {
    let load = |path: Option<&std::path::Path>| {
        GivenConfig::load(path, overrides).map_err(|e| Failure::BadInput(e.to_string()))
    };
    let mut out: Vec<Option<GivenConfig>> = vec![None; files.len()];
    let mut every: Option<GivenConfig> = None;
    for spec in specs {
        let target = spec
            .split_once('=')
            .filter(|_| !std::path::Path::new(spec).is_file());
        let Some((recording, config)) = target else {
            if every.is_some() {
                return Err(Failure::BadInput(format!(
                    "--config {spec}: a config for every recording was given twice (use RECORDING=CONFIG for one)"
                )));
            }
            every = Some(load(Some(std::path::Path::new(spec)))?);
            continue;
        };
        let matches: Vec<usize> = files
            .iter()
            .enumerate()
            .filter(|(_, f)| {
                f.as_os_str() == recording
                    || f.file_name()
                        .is_some_and(|n| n == std::ffi::OsStr::new(recording))
            })
            .map(|(i, _)| i)
            .collect();
        let [i] = matches[..] else {
            return Err(Failure::BadInput(format!(
                "--config {spec}: '{recording}' is {} of the recordings given",
                if matches.is_empty() {
                    "none"
                } else {
                    "more than one"
                }
            )));
        };
        out[i] = Some(load(Some(std::path::Path::new(config)))?);
    }
    let none = load(None)?;
    Ok(out
        .into_iter()
        .map(|c| c.or_else(|| every.clone()).unwrap_or_else(|| none.clone()))
        .collect())
}

fn replay_failure(e: &spinrig::replay::ReplayError) -> Failure {
    match e {
        spinrig::replay::ReplayError::Record(r) => Failure::record(r),
        e => Failure::BadInput(e.to_string()),
    }
}

/// A recording or candump log replayed and analysed with the config the one rule gives it
/// (`given`, else attached, else embedded); damage and analysis errors are bad input naming
/// the file.
fn replay_analysed(
    path: &std::path::Path,
    given: &GivenConfig,
) -> Result<spinrig::replay::ReplayReport, Failure> {
    let options = ReplayOptions {
        analyse: true,
        config: given.clone(),
        ..Default::default()
    };
    let file = path.display().to_string();
    let r = spinrig::replay::replay(path, &options).map_err(|e| replay_failure(&e))?;
    if let Some(d) = &r.damage {
        return Err(Failure::BadInput(format!(
            "{file}: {}\n  {}",
            d.error, d.explanation
        )));
    }
    if let Some(e) = &r.analysis_error {
        return Err(Failure::BadInput(format!(
            "{file}: cannot be analysed: {e}"
        )));
    }
    Ok(r)
}

fn run_diagnose(args: &DiagnoseArgs) -> Result<(), Failure> {
    if let Some(k) = args.case {
        let (case, d) =
            spinrig::blind::case(k, args.seed, !args.ideal).map_err(Failure::BadInput)?;
        if args.json {
            return print_json(&serde_json::json!({ "case": case, "diagnosis": d }));
        }
        out!(
            "case {k} of seed {}: hidden {} (nuisance E {:+.2} %, density {:+.2} %, diameters {:+.2} %, noise x{:.2})\n{}",
            args.seed,
            serde_json::to_string(&case.hidden).unwrap_or_default(),
            100.0 * case.nuisance[0],
            100.0 * case.nuisance[1],
            100.0 * case.nuisance[2],
            case.nuisance[3],
            spinrig::diagnose::fit::table(&d)
        );
        return Ok(());
    }
    if let Some(n) = args.blind {
        let report = spinrig::blind::run(n, args.seed, !args.ideal).map_err(Failure::BadInput)?;
        if args.json {
            return print_json(&report);
        }
        out!("{}", report.table());
        return Ok(());
    }
    let configs = configs_per_file(&args.config, &args.set, &args.files)?;
    let started = std::time::Instant::now();
    let mut sessions = Vec::new();
    for (path, config) in args.files.iter().zip(&configs) {
        let file = path.display().to_string();
        let r = replay_analysed(path, config)?;
        let label = path
            .file_name()
            .map_or(file.clone(), |n| n.to_string_lossy().into_owned());
        sessions.push(
            spinrig::diagnose::MeasuredSession::from_replay(&r, &label)
                .map_err(|e| Failure::BadInput(format!("{file}: {e}")))?,
        );
    }
    for table in &args.measured {
        sessions.extend(spinrig::measured::sessions(table).map_err(Failure::BadInput)?);
    }
    let analysed_s = started.elapsed().as_secs_f64();
    let d = spinrig::diagnose::diagnose(&sessions).map_err(Failure::BadInput)?;
    tracing::info!(
        analysed_s,
        diagnosed_s = started.elapsed().as_secs_f64() - analysed_s,
        evaluations = d.evaluations,
        "diagnosis done"
    );
    if let Some(dir) = &args.plots {
        spinrig::plots::gap_plot(dir, &d).map_err(|e| Failure::BadInput(e.to_string()))?;
    }
    if args.json {
        return print_json(&d);
    }
    out!("{}", spinrig::diagnose::fit::table(&d));
    Ok(())
}

fn run_accept(args: &AcceptArgs) -> Result<(), Failure> {
    let given = args.config.given()?;
    let mut report = spinrig::accept::AcceptReport::default();
    for path in &args.files {
        let file = path.display().to_string();
        let r = replay_analysed(path, &given)?;
        let test = r.session.get("test").cloned().unwrap_or_default();
        let checks = match &r.analysis {
            Some(SessionResults::Hammer(h)) => spinrig::accept::hammer_checks(&file, h),
            Some(SessionResults::Runup(u)) if u.order_1x.is_empty() => {
                return Err(Failure::BadInput(format!(
                    "{file}: no 1X cut: the recording has neither tacho edges nor a 1X line on '{}'",
                    u.response_channel
                )));
            }
            Some(SessionResults::Runup(u)) => spinrig::accept::runup_checks(&file, u),
            None => {
                return Err(Failure::BadInput(format!(
                    "{file}: the session's test is '{}'; accept checks hammer tests and run-ups",
                    if test.is_empty() {
                        "not recorded"
                    } else {
                        test.as_str()
                    }
                )));
            }
        };
        report.add(&file, &test, checks);
    }
    if let Some(out) = &args.junit {
        std::fs::write(out, report.junit()).map_err(|e| Failure::write(out, &e))?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        out!("{}", report.table());
    }
    if report.passed {
        Ok(())
    } else {
        Err(Failure::Rejected)
    }
}

fn run_recover(args: &RecoverArgs) -> Result<(), Failure> {
    let report = spinrig::recover::recover(&args.input, &args.output)
        .map_err(|e| Failure::BadInput(e.to_string()))?;
    if args.json {
        return print_json(&report);
    }
    out!(
        "{}",
        spinrig::render::recover_summary(&args.output, &report)
    );
    Ok(())
}

fn run_predict(args: &PredictArgs) -> Result<(), Failure> {
    let config = load_config(args.config.as_ref()).map_err(|e| Failure::BadInput(e.to_string()))?;
    tracing::info!(rig = %config.rig.name, "predicting");
    let p = predict(
        &config,
        PredictOptions {
            fit_supports: args.fit_supports,
        },
    )
    .map_err(|e| Failure::BadInput(format!("rig '{}': {e}", config.rig.name)))?;
    if args.json {
        let text =
            serde_json::to_string_pretty(&p).map_err(|e| Failure::BadInput(e.to_string()))?;
        outln!("{text}");
    } else {
        out!("{}", spinrig::report::predict_table(&p));
    }
    Ok(())
}

/// Logs to stderr, or to journald when systemd runs the daemon and journald answers.
fn init_logging(cli: &Cli) {
    use tracing_subscriber::prelude::*;
    // the daemon tells what it is doing; one-shot commands speak only of trouble
    let default = if matches!(cli.command, Command::Run(_)) {
        "info"
    } else {
        "warn"
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("SPINRIG_LOG")
        .unwrap_or_else(|_| default.into());
    let journald = (matches!(cli.command, Command::Run(_)) && spinrig::daemon::under_systemd())
        .then(|| tracing_journald::layer().ok())
        .flatten();
    let registry = tracing_subscriber::registry().with(filter);
    match journald {
        Some(j) => registry
            .with(j.with_syslog_identifier("spinrig".into()))
            .init(),
        None => registry
            .with(
                tracing_subscriber::fmt::layer()
                    .with_writer(std::io::stderr)
                    .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())),
            )
            .init(),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(&cli);
    let result = match &cli.command {
        Command::Predict(args) => run_predict(args),
        Command::Simulate(args) => run_simulate(args),
        Command::Replay(args) => run_replay(args),
        Command::Recover(args) => run_recover(args),
        Command::Export(args) => run_export(args),
        Command::Accept(args) => run_accept(args),
        Command::Diagnose(args) => run_diagnose(args),
        Command::Run(args) => run_daemon(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(message)) => {
            eprintln!("spinrig: {message}");
            ExitCode::from(2)
        }
        Err(Failure::Rejected) => ExitCode::from(1),
        Err(Failure::Machine(message)) => {
            eprintln!("spinrig: {message}");
            ExitCode::from(spinrig::fault::MACHINE_FAULT_EXIT)
        }
    }
}
