//! Which failures are the machine's rather than the input's: a full disk, a refused
//! permission, a read-only or failing file system. They have their own exit code
//! (`MACHINE_FAULT_EXIT`), so that a supervisor restarts after them and a pipeline tells them
//! from bad input.

/// Exit code of a machine fault (sysexits' EX_IOERR).
pub const MACHINE_FAULT_EXIT: u8 = 74;

/// Whether an I/O error is the machine's fault (not a path or a file the user gave wrong).
pub fn is_machine_fault(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    !matches!(
        e.kind(),
        NotFound | InvalidInput | InvalidData | UnexpectedEof | IsADirectory | NotADirectory
    )
}

/// An MCAP writer's error as people read it: its I/O error itself ("No space left on device")
/// rather than the crate's wrapper text.
pub fn mcap_message(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// An error that knows whether it is the machine's fault or the input's: what a command's
/// exit code is made of (`MACHINE_FAULT_EXIT`, or 2 for bad input).
pub trait Fault: std::fmt::Display {
    fn is_machine_fault(&self) -> bool;
}

/// Errors of reading, parsing and analysing what the user gave: never the machine's.
macro_rules! input_faults {
    ($($t:ty),* $(,)?) => {
        $(impl Fault for $t {
            fn is_machine_fault(&self) -> bool {
                false
            }
        })*
    };
}

input_faults!(
    crate::config::ConfigError,
    crate::pipeline::PipelineError,
    crate::plots::PlotError,
    crate::fem::FemError,
    crate::effects::EffectError,
    crate::analysis::AnalysisError,
    crate::diagnose::DiagnoseError,
    crate::blind::BlindError,
    crate::measured::MeasuredError,
    crate::balance::BalanceError,
);

impl Fault for crate::record::RecordError {
    /// Writing the recording failed for a reason of the machine's.
    fn is_machine_fault(&self) -> bool {
        use crate::record::RecordError;
        match self {
            RecordError::Create { source, .. } => is_machine_fault(source),
            RecordError::Write { source, .. } => match source {
                mcap::McapError::Io(e) => is_machine_fault(e),
                _ => false,
            },
            RecordError::BadBlock { .. } => false,
        }
    }
}

impl Fault for crate::replay::ReplayError {
    /// Only the re-recording (`--record`) writes; reading the input is the input's.
    fn is_machine_fault(&self) -> bool {
        match self {
            crate::replay::ReplayError::Record(r) => r.is_machine_fault(),
            _ => false,
        }
    }
}

impl Fault for crate::recover::RecoverError {
    fn is_machine_fault(&self) -> bool {
        match self {
            crate::recover::RecoverError::Write {
                source: mcap::McapError::Io(e),
                ..
            } => is_machine_fault(e),
            _ => false,
        }
    }
}

impl Fault for crate::simulate::SimulateError {
    fn is_machine_fault(&self) -> bool {
        use crate::simulate::SimulateError;
        match self {
            SimulateError::Record(r) => r.is_machine_fault(),
            SimulateError::Io { source, .. } => is_machine_fault(source),
            _ => false,
        }
    }
}

impl Fault for crate::daemon::DaemonError {
    fn is_machine_fault(&self) -> bool {
        match self {
            crate::daemon::DaemonError::Record(r) => r.is_machine_fault(),
            crate::daemon::DaemonError::Report { source, .. } => is_machine_fault(source),
            _ => false,
        }
    }
}

impl Fault for crate::accept::AcceptError {
    fn is_machine_fault(&self) -> bool {
        match self {
            crate::accept::AcceptError::Replay(r) => r.is_machine_fault(),
            crate::accept::AcceptError::Unfit { .. } => false,
        }
    }
}

impl Fault for crate::export::ExportError {
    fn is_machine_fault(&self) -> bool {
        use crate::export::ExportError;
        match self {
            ExportError::Write { source, .. } => is_machine_fault(source),
            ExportError::Replay(r) => r.is_machine_fault(),
            _ => false,
        }
    }
}
