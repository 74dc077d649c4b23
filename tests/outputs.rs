//! No command destroys data: an output that is one of the inputs is refused, and `recover`
//! of a file that is no MCAP recording writes nothing (a write that fails half way leaving its
//! destination as it was is `output`'s unit test).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn spinrig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .args(args)
        .output()
        .expect("run spinrig")
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
}

/// A copy of a shipped recording in `dir`, and its bytes.
fn good_copy(dir: &Path) -> (PathBuf, Vec<u8>) {
    let bytes = std::fs::read(shipped("hammer-collocated.mcap")).expect("shipped recording");
    let path = dir.join("good.mcap");
    std::fs::write(&path, &bytes).expect("copy");
    (path, bytes)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn recover_of_a_file_that_is_no_recording_is_refused_and_leaves_the_output_alone() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (good, bytes) = good_copy(dir.path());
    let garbage = dir.path().join("garbage.bin");
    std::fs::write(&garbage, b"this is not an MCAP file, only some text\n").expect("write");
    let o = spinrig(&[
        "recover",
        garbage.to_str().expect("path"),
        good.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not an MCAP recording"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(&good).expect("read"), bytes);
    // nothing left beside it either
    assert_eq!(std::fs::read_dir(dir.path()).expect("dir").count(), 2);
}

#[test]
fn replay_refuses_to_record_over_its_own_input() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (good, bytes) = good_copy(dir.path());
    let same = dir.path().join(".").join("good.mcap");
    let o = spinrig(&[
        "replay",
        good.to_str().expect("path"),
        "--record",
        same.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("refusing to overwrite the input"));
    assert_eq!(std::fs::read(&good).expect("read"), bytes);
}
