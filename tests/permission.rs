//! A refused permission is the machine's fault: exit 74 (not 2, bad input), the path and the
//! OS reason in the message, and what was already recorded stays readable.
//!
//! Root passes every permission check, so under root the commands run as `nobody` (uid 65534)
//! through `setpriv`; under another user they run directly against a directory made read-only.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const NOBODY: u32 = 65534;

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// `spinrig ARGS` as a user that the permission bits apply to.
fn unprivileged(args: &[&std::ffi::OsStr]) -> Command {
    let bin = env!("CARGO_BIN_EXE_spinrig");
    if is_root() {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups", bin])
            .args(args);
        c
    } else {
        let mut c = Command::new(bin);
        c.args(args);
        c
    }
}

/// A directory that the unprivileged user may enter but not write.
fn read_only_dir(parent: &Path, name: &str) -> std::path::PathBuf {
    let d = parent.join(name);
    std::fs::create_dir(&d).unwrap();
    std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o555)).unwrap();
    d
}

/// A temporary directory the unprivileged user can reach.
fn reachable_tempdir() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    std::fs::set_permissions(t.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    t
}

fn assert_permission_fault(out: &Output, path: &Path, what: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(74),
        "{what}: a refused permission is exit 74: {err}"
    );
    assert!(
        err.contains(&path.display().to_string()),
        "{what}: the message names {}: {err}",
        path.display()
    );
    assert!(
        err.contains("Permission denied"),
        "{what}: the message gives the OS reason: {err}"
    );
}

#[test]
fn writing_into_a_directory_without_permission_is_exit_74_naming_the_path() {
    let t = reachable_tempdir();
    let ro = read_only_dir(t.path(), "locked");
    let out_file = ro.join("hammer.mcap");
    let out = unprivileged(&[
        "simulate".as_ref(),
        "--config".as_ref(),
        common::config_path("free-free.toml").as_os_str(),
        "--hits".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        out_file.as_os_str(),
    ])
    .output()
    .unwrap();
    assert_permission_fault(&out, &ro, "simulate --out");
    assert!(!out_file.exists());

    let out = unprivileged(&[
        "run".as_ref(),
        "--quiet".as_ref(),
        "--no-live".as_ref(),
        "--duration".as_ref(),
        "1".as_ref(),
        "--record-dir".as_ref(),
        ro.as_os_str(),
    ])
    .output()
    .unwrap();
    assert_permission_fault(&out, &ro, "run --record-dir");
}

#[test]
fn a_directory_locked_while_the_daemon_records_ends_it_with_74_and_the_file_readable() {
    let t = reachable_tempdir();
    let dir = t.path().join("sessions");
    std::fs::create_dir(&dir).unwrap();
    if is_root() {
        std::os::unix::fs::chown(&dir, Some(NOBODY), Some(NOBODY)).unwrap();
    }
    let mut child = unprivileged(&[
        "run".as_ref(),
        "--quiet".as_ref(),
        "--no-live".as_ref(),
        "--record-dir".as_ref(),
        dir.as_os_str(),
    ])
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    // wait for the first session file, let it hold a second of data, then lock the directory
    // and ask for a new file (SIGHUP): the new file cannot be made
    let until = Instant::now() + Duration::from_secs(20);
    while std::fs::read_dir(&dir).unwrap().count() == 0 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    // the owner (nobody, or this user) loses write permission on its own directory
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o555)).unwrap();
    let ok = Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let until = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("the daemon did not end after the failed rotation");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(status.code(), Some(74), "{err}");
    assert!(err.contains("Permission denied"), "{err}");
    let files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    // the file that was open is finished: replay reads it whole, with no damage
    let report = common::replay_json(&files[0]);
    let samples = report["channels"]["accel"]["samples"].as_u64().unwrap_or(0);
    assert!(samples > 0, "{report}");
    assert_eq!(report["complete"], true, "{report}");
    assert!(report["damage"].is_null(), "{report}");
}
