//! The `spinrig` command line, a thin shell over the library: parses the arguments (`args`),
//! runs one command (`commands`: call, render), prints its result on stdout (a table, or one
//! JSON document with `--json`), logs on stderr, and turns the outcome into the exit code.
//!
//! Exit codes: 0 success, 1 an acceptance check failed, 2 bad input or usage, 74 a fault of
//! the machine (a full disk, a refused permission).

mod args;
mod commands;
mod progress;

use args::{Cli, Command};
use clap::Parser;
use spinrig::fault::Fault;
use std::process::ExitCode;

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

pub(crate) use {out, outln};

/// How a command ended, when not well: its exit code is a value, not a panic or a print.
pub enum Failure {
    /// Bad input or usage (exit 2): the message names the file, field or option.
    BadInput(String),
    /// An acceptance check failed (exit 1); the report was printed.
    Rejected,
    /// A fault of the machine (exit 74): a full disk, a refused permission.
    Machine(String),
}

/// Every library error knows whose fault it is.
impl<E: Fault> From<E> for Failure {
    fn from(e: E) -> Self {
        match e.is_machine_fault() {
            true => Failure::Machine(e.to_string()),
            false => Failure::BadInput(e.to_string()),
        }
    }
}

impl Failure {
    /// A failure to write `path`.
    pub fn write(path: &std::path::Path, e: &std::io::Error) -> Self {
        let message = format!("{}: {e}", path.display());
        match spinrig::fault::is_machine_fault(e) {
            true => Failure::Machine(message),
            false => Failure::BadInput(message),
        }
    }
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
                    .with_writer(progress::LogWriter)
                    .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())),
            )
            .init(),
    }
}

/// glibc's malloc grows a thread's heap by what is asked plus 128 kB, and gives back what is
/// freed at its top: a replay's reader thread, whose sample blocks the analysis frees on
/// another thread, then grows and shrinks its heap page by page, each step a system call, a
/// TLB shootdown across the cores and fresh pages to fault in. Growing it 4 MB at a time took
/// a fifth off a hammer replay's time after its set-up, at a few MB of resident memory.
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt sets one of glibc malloc's parameters; it is called before any other
    // thread exists, and a refusal (return 0) only leaves the default in place
    unsafe {
        libc::mallopt(libc::M_TOP_PAD, 4 << 20);
    }
}

fn main() -> ExitCode {
    tune_allocator();
    let cli = Cli::parse();
    init_logging(&cli);
    let result = match &cli.command {
        Command::Predict(args) => commands::predict(args),
        Command::Simulate(args) => commands::simulate(args),
        Command::Replay(args) => commands::replay(args),
        Command::Recover(args) => commands::recover(args),
        Command::Export(args) => commands::export(args),
        Command::Accept(args) => commands::accept(args),
        Command::Diagnose(args) => commands::diagnose(args),
        Command::Run(args) => commands::run(args),
        Command::Balance(args) => commands::balance(args),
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
