//! The `spinrig` binary as a user runs it: exit codes, stdout and stderr.

use std::path::Path;

mod common;
use common::{json_ok as json_of, spinrig};

#[test]
fn predict_json_on_the_embedded_default_is_one_document() {
    let v = json_of(&["predict".as_ref(), "--json".as_ref()]);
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
    let v = json_of(&[
        "predict".as_ref(),
        "--json".as_ref(),
        "--config".as_ref(),
        cfg.as_os_str(),
    ]);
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

#[test]
fn fit_supports_reports_the_identification_beside_the_configured_element() {
    let v = json_of(&[
        "predict".as_ref(),
        "--json".as_ref(),
        "--fit-supports".as_ref(),
    ]);
    let fits = v["support_fit"].as_array().expect("support_fit");
    assert_eq!(fits.len(), 2);
    for f in fits {
        let (c, x) = (&f["configured_error"], &f["fitted_error"]);
        // the fit is at least as good as Table 4.5 on the thesis' own objective
        assert!(x["weighted_mse"].as_f64().unwrap() <= c["weighted_mse"].as_f64().unwrap());
        assert!(f["fitted"]["k1_n_m"].as_f64().unwrap() > 0.0);
    }
    // and the predictions use the fitted element
    assert!(
        v["critical_speeds"]
            .as_array()
            .is_some_and(|c| !c.is_empty())
    );
}

#[test]
fn simulate_refuses_a_bad_effect_and_a_bad_override_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("spinrig-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_file = dir.join("x.mcap");
    for (args, want) in [
        (
            vec!["--effect", "support_stiffness:scale=9"],
            "scale = 9 is outside",
        ),
        (vec!["--effect", "warp:x=1"], "effect 'warp': unknown"),
        (
            vec!["--set", "daq.sample_rate_hz=-5"],
            "daq.sample_rate_hz: -5 is outside 100 to 10000000 Hz",
        ),
        (vec!["--set", "nonsense"], "expected key.path=value"),
        (vec!["--hits", "3"], "--hits applies to hammer tests"),
        // the default rig's static stability limit under a pull at the active part is 7.94e5
        // N/m (the unit test in `effects` holds it to the rigid-body closed form), less on
        // softer O-rings
        (
            vec!["--effect", "magnetic_pull:stiffness_n_m=8e5"],
            "is at or past this rig's static stability limit",
        ),
        (
            vec![
                "--effect",
                "magnetic_pull:stiffness_n_m=7e5",
                "--effect",
                "support_stiffness:scale=0.8",
            ],
            "stability limit, 6.4",
        ),
    ] {
        let out = spinrig()
            .arg("simulate")
            .args(&args)
            .arg("-o")
            .arg(&out_file)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(out.stdout.is_empty());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn long_work_draws_no_progress_when_stderr_is_not_a_terminal() {
    // piped, as under CI, a pipeline or systemd, a successful run writes nothing on stderr:
    // no bar and no blind case's own logs (the bar's terminal rule itself is seen in a tmux
    // capture, in the note: indicatif also hides a bar off a terminal)
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h.mcap");
    let o = spinrig()
        .args([
            "simulate",
            "--config",
            "rig-configs/free-free.toml",
            "--hits",
            "3",
            "-o",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stderr), "");
    let o = spinrig()
        .args(["diagnose", "--blind", "1", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stderr), "");
    serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap();
}
