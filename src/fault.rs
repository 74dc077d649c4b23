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

impl crate::record::RecordError {
    /// Writing the recording failed for a reason of the machine's.
    pub fn is_machine_fault(&self) -> bool {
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
