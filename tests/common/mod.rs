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

/// A frame as the kernel hands it to a SocketCAN reader (`can_frame` or `canfd_frame`): the
/// ID (with the extended flag), the length, flags and padding, then 8 or 64 data bytes.
pub fn raw_can_frame(f: &spinrig::source::can::CanFrame) -> Vec<u8> {
    let id = f.id | if f.extended { 0x8000_0000 } else { 0 };
    let mut v = id.to_ne_bytes().to_vec();
    v.push(f.data.len() as u8);
    v.extend_from_slice(&[0, 0, 0]);
    let size = if f.fd { 64 } else { 8 };
    v.extend_from_slice(&f.data);
    v.resize(8 + size, 0);
    v
}

/// A datagram socket standing in for systemd's NOTIFY_SOCKET, read with a 200 ms timeout.
pub fn notify_socket(dir: &Path) -> (std::os::unix::net::UnixDatagram, PathBuf) {
    let path = dir.join("notify.sock");
    let sock = std::os::unix::net::UnixDatagram::bind(&path).unwrap();
    sock.set_read_timeout(Some(std::time::Duration::from_millis(200)))
        .unwrap();
    (sock, path)
}
