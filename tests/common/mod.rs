//! Helpers the integration tests share: running the `spinrig` binary as a user does.
#![allow(dead_code)] // each test crate uses some of them

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn spinrig() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spinrig"))
}

/// A committed rig config.
pub fn config_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("rig-configs")
        .join(name)
}

/// Runs `spinrig ARGS`, which must succeed; its stdout.
pub fn run_ok(args: &[&OsStr]) -> Vec<u8> {
    let out = spinrig().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "spinrig {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Runs `spinrig ARGS`, which must succeed, and parses its stdout as one JSON document.
pub fn json_ok(args: &[&OsStr]) -> serde_json::Value {
    serde_json::from_slice(&run_ok(args)).expect("stdout is one JSON document")
}

/// `spinrig replay --json FILE`, which must succeed: its report.
pub fn replay_json(path: &Path) -> serde_json::Value {
    json_ok(&[OsStr::new("replay"), OsStr::new("--json"), path.as_os_str()])
}
