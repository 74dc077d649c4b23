//! The README's commands run as written, from a clean directory beside the repository's
//! configs and recordings, with `spinrig` the binary under test. Each ```sh block is one bash
//! script (`set -e`, so the first failing command fails it). Two readings, both the README's
//! own: `cargo run --release --` is `spinrig`, and the daemon, which runs until Ctrl-C, gets
//! its Ctrl-C after a few seconds (it must then exit 0 with its session recorded). `cargo
//! test --release` is what runs this test, and is not run again.

use std::path::Path;
use std::process::Command;

/// Seconds the daemon runs before its Ctrl-C.
const DAEMON_S: u32 = 4;

/// The ```sh blocks of `text`, each with its line number.
fn sh_blocks(text: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (n, line) in text.lines().enumerate() {
        match (&mut current, line.trim_start()) {
            (None, l) if l.starts_with("```sh") => current = Some((n + 1, String::new())),
            (Some(_), l) if l.starts_with("```") => blocks.extend(current.take()),
            (Some((_, b)), _) => {
                b.push_str(line);
                b.push('\n');
            }
            (None, _) => {}
        }
    }
    blocks
}

/// A README line as the test runs it (see the module's first lines).
fn as_run(line: &str) -> String {
    let line = match line.trim_start().strip_prefix("cargo run --release --") {
        Some(rest) => format!("spinrig{rest}"),
        None => line.to_string(),
    };
    let command = line.split('#').next().unwrap_or("").trim();
    if command == "cargo test --release" {
        return format!("# {line}");
    }
    if command == "spinrig run" || command.starts_with("spinrig run ") {
        return format!("timeout --preserve-status -s INT {DAEMON_S} {line}");
    }
    line
}

#[test]
fn every_readme_command_runs_as_written() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(repo.join("README.md")).unwrap();
    let blocks = sh_blocks(&readme);
    assert!(blocks.len() >= 3, "{} sh blocks", blocks.len());
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_spinrig"), bin.join("spinrig")).unwrap();
    let work = dir.path().join("work");
    std::fs::create_dir(&work).unwrap();
    for shared in ["rig-configs", "recordings", "foxglove"] {
        std::os::unix::fs::symlink(repo.join(shared), work.join(shared)).unwrap();
    }
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    for (line, block) in &blocks {
        let script: String = block.lines().map(|l| as_run(l) + "\n").collect();
        let started = std::time::Instant::now();
        let out = Command::new("bash")
            .args(["-e", "-c", &script])
            .current_dir(&work)
            .env("PATH", &path)
            .output()
            .unwrap();
        println!(
            "README.md:{line}: exit {:?} in {:.1} s",
            out.status.code(),
            started.elapsed().as_secs_f64()
        );
        assert!(
            out.status.success(),
            "README.md:{line}:\n{script}\nstdout:\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // the daemon recorded what it ran
    let sessions: Vec<_> = std::fs::read_dir(work.join("sessions"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert!(!sessions.is_empty());
}
