//! Every option of every command and every field of its `--json` output is named on the
//! command's docs page: the reference pages are checked against what the binary prints.

use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

mod common;
use common::spinrig;

/// Objects whose keys are data (channel names, topics, event kinds, verdicts), not fields:
/// their values' fields are checked, not their keys.
const KEYED_BY_DATA: [&str; 6] = [
    "channels",
    "results",
    "confusion",
    "skipped_topics",
    "ingest_events",
    "parameters",
];

fn fields(v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                out.insert(k.clone());
                match (KEYED_BY_DATA.contains(&k.as_str()), x) {
                    (true, Value::Object(inner)) => inner.values().for_each(|y| fields(y, out)),
                    _ => fields(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| fields(x, out)),
        _ => {}
    }
}

fn json_of(args: &[&str], dir: &Path) -> Value {
    let out = spinrig().args(args).current_dir(dir).output().unwrap();
    assert!(
        out.status.success(),
        "spinrig {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn every_json_field_is_named_on_its_commands_page() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = repo.join("rig-configs/free-free.toml");
    let cfg = cfg.to_str().unwrap();
    let runup = repo.join("recordings/runup-60krpm.mcap");
    let runup = runup.to_str().unwrap();
    let prototype = repo.join("rig-configs/etc-prototype.toml");
    let prototype = prototype.to_str().unwrap();
    let h = d.join("h.mcap");
    let h = h.to_str().unwrap();
    let runs: Vec<(&str, Vec<&str>)> = vec![
        ("predict", vec!["predict", "--json"]),
        (
            "simulate",
            vec![
                "simulate", "--config", cfg, "--hits", "4", "-o", h, "--json",
            ],
        ),
        ("replay", vec!["replay", h, "--json"]),
        ("replay", vec!["replay", runup, "--json"]),
        ("accept", vec!["accept", h, runup, "--json"]),
        ("export", vec!["export", h, "--csv", "csv", "--json"]),
        ("recover", vec!["recover", h, "again.mcap", "--json"]),
        // the committed run-up predates `[balancing]`: the current config gives it
        (
            "balance",
            vec!["balance", runup, "--config", prototype, "--json"],
        ),
        (
            "diagnose",
            vec!["diagnose", "--blind", "1", "--case", "0", "--json"],
        ),
        ("diagnose", vec!["diagnose", "--blind", "1", "--json"]),
        (
            "run",
            vec![
                "run",
                "--duration",
                "1",
                "--no-live",
                "--record-dir",
                "s",
                "--json",
            ],
        ),
    ];
    let mut unnamed = Vec::new();
    for (page, args) in &runs {
        let mut text =
            std::fs::read_to_string(repo.join(format!("docs/commands/{page}.md"))).unwrap();
        if *page == "diagnose" {
            text += &std::fs::read_to_string(repo.join("docs/diagnose.md")).unwrap();
        }
        let mut found = BTreeSet::new();
        fields(&json_of(args, d), &mut found);
        let missing: Vec<_> = found
            .iter()
            .filter(|k| !text.contains(&format!("`{k}`")))
            .collect();
        println!(
            "spinrig {}: {} fields, {} not named",
            args.join(" "),
            found.len(),
            missing.len()
        );
        if !missing.is_empty() {
            unnamed.push(format!("docs/commands/{page}.md lacks {missing:?}"));
        }
    }
    assert!(unnamed.is_empty(), "{unnamed:#?}");
}

#[test]
fn every_option_is_named_on_its_commands_page() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut unnamed = Vec::new();
    for page in [
        "predict", "simulate", "replay", "accept", "export", "diagnose", "balance", "run",
        "recover",
    ] {
        let help = spinrig().args([page, "--help"]).output().unwrap();
        assert!(help.status.success());
        let help = String::from_utf8_lossy(&help.stdout).into_owned();
        let mut text =
            std::fs::read_to_string(repo.join(format!("docs/commands/{page}.md"))).unwrap();
        if page == "diagnose" {
            text += &std::fs::read_to_string(repo.join("docs/diagnose.md")).unwrap();
        }
        // the long names clap lists at the start of its option lines
        let options: BTreeSet<String> = help
            .lines()
            .filter_map(|l| {
                let l = l.trim_start();
                let l = l
                    .strip_prefix('-')
                    .filter(|r| !r.starts_with('-'))
                    .map_or(l, |r| r.split_once(", ").map_or(l, |(_, long)| long));
                l.strip_prefix("--")
            })
            .map(|l| {
                let name: String = l
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                    .collect();
                format!("--{name}")
            })
            .filter(|o| o != "--help" && o != "--")
            .collect();
        let missing: Vec<_> = options
            .iter()
            .filter(|o| !text.contains(o.as_str()))
            .collect();
        println!(
            "spinrig {page}: {} options, {} not named",
            options.len(),
            missing.len()
        );
        if !missing.is_empty() {
            unnamed.push(format!("docs/commands/{page}.md lacks {missing:?}"));
        }
    }
    assert!(unnamed.is_empty(), "{unnamed:#?}");
}
