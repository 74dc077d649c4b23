//! The `spinrig` command line: parses arguments, runs one command, prints its result on stdout
//! (a table, or one JSON document with `--json`) and logs on stderr.
//!
//! Exit codes: 0 success, 1 an acceptance check failed, 2 bad input or usage.

use clap::{Args, Parser, Subcommand};
use spinrig::config::{ConfigError, RigConfig};
use spinrig::predict::{PredictOptions, predict};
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

/// Failure of a command, with its exit code.
enum Failure {
    BadInput(String),
}

fn load_config(path: Option<&PathBuf>) -> Result<RigConfig, ConfigError> {
    match path {
        Some(p) => RigConfig::load(p),
        None => RigConfig::parse(
            spinrig::config::DEFAULT_CONFIG,
            std::path::Path::new(spinrig::config::DEFAULT_CONFIG_NAME),
        ),
    }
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
        println!("{text}");
    } else {
        print!("{}", spinrig::report::predict_table(&p));
    }
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("SPINRIG_LOG")
                .unwrap_or_else(|_| "warn".into()),
        )
        .init();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Predict(args) => run_predict(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(message)) => {
            eprintln!("spinrig: {message}");
            ExitCode::from(2)
        }
    }
}
