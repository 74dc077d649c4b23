//! The `spinrig` binary as a user runs it: exit codes, stdout and stderr.

use std::path::Path;
use std::process::Command;

fn spinrig() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spinrig"))
}

#[test]
fn predict_json_on_the_embedded_default_is_one_document() {
    let out = spinrig().args(["predict", "--json"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("stdout is one JSON document");
    for key in [
        "free_free_hz",
        "critical_speeds",
        "first_flexural_critical_rpm",
        "separation_margin_pct",
        "unbalance_peak_um",
        "burst_speed_rpm",
        "campbell",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let crit = v["critical_speeds"].as_array().unwrap();
    assert!(!crit.is_empty());
    for c in crit {
        assert!(c["rpm"].is_f64() && c["damping_ratio"].is_f64() && c["mode"].is_string());
        assert!(["forward", "backward"].contains(&c["whirl"].as_str().unwrap()));
    }
    let ff: Vec<f64> = v["free_free_hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(ff.windows(2).all(|w| w[0] < w[1]), "ascending: {ff:?}");
}

#[test]
fn predict_on_a_free_free_config_gives_the_free_free_part() {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/free-free.toml");
    let out = spinrig()
        .args(["predict", "--json", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["free_free_hz"].as_array().is_some_and(|a| a.len() >= 2));
    assert!(v.get("critical_speeds").is_none());
}

#[test]
fn a_bad_config_exits_2_naming_file_and_field() {
    let dir = std::env::temp_dir().join(format!("spinrig-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml"),
    )
    .unwrap()
    .replacen("orings = 2", "orings = 0", 1);
    std::fs::write(&path, text).unwrap();
    let out = spinrig()
        .args(["predict", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("supports[0].orings"),
        "{err}"
    );
    assert!(out.stdout.is_empty(), "nothing on stdout on failure");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn usage_errors_exit_2() {
    let out = spinrig()
        .args(["predict", "--no-such-flag"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = spinrig().arg("no-such-command").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}
