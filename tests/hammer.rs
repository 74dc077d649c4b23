//! Hammer-test analysis end to end, as `spinrig replay --json` gives it: on the committed
//! recordings the modes against the simulator's truth, the hit verdicts against the injected
//! faults, the comparison with the model; and a rotor that is not the model's fails it.

use std::path::PathBuf;
use std::process::Command;

mod common;
use common::{replay_json as replay, run_ok};

#[test]
fn committed_hammer_recordings_give_the_truths_modes_and_pass_the_comparison() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings");
    for name in ["hammer-collocated", "hammer-noncollocated", "hammer-spacer"] {
        let v = replay(&dir.join(format!("{name}.mcap")));
        let truth: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{name}.truth.json"))).unwrap(),
        )
        .unwrap();
        // hits: accepted exactly when the truth says the hit was clean
        let hits = v["hits"].as_array().unwrap();
        let want = truth["hits"].as_array().unwrap();
        assert_eq!(hits.len(), want.len(), "{name}");
        for (h, w) in hits.iter().zip(want) {
            let clean = !w["overload"].as_bool().unwrap() && !w["double_hit"].as_bool().unwrap();
            assert_eq!(h["accepted"].as_bool(), Some(clean), "{name}: {h}");
            assert_eq!(h["reason"].is_null(), clean, "{name}: {h}");
        }
        // FRF keys and form
        let frf = &v["frf"];
        assert!(frf["form"].as_str().unwrap().starts_with("accelerance"));
        for key in ["freq_hz", "h1_re", "h1_im", "coherence"] {
            assert!(frf[key].as_array().is_some_and(|a| !a.is_empty()), "{key}");
        }
        // modes against the truth: frequency within 0.5 %, damping within 10 %
        let modes = v["modes"].as_array().unwrap();
        for t in truth["modes"].as_array().unwrap() {
            let (tf, tz) = (
                t["freq_hz"].as_f64().unwrap(),
                t["damping_ratio"].as_f64().unwrap(),
            );
            if tf > 6500.0 {
                continue;
            }
            let m = modes
                .iter()
                .min_by(|a, b| {
                    let da = (a["freq_hz"].as_f64().unwrap() - tf).abs();
                    let db = (b["freq_hz"].as_f64().unwrap() - tf).abs();
                    da.total_cmp(&db)
                })
                .unwrap();
            let (mf, mz) = (
                m["freq_hz"].as_f64().unwrap(),
                m["damping_ratio"].as_f64().unwrap(),
            );
            println!(
                "{name}: {mf:.2} Hz (truth {tf:.2}, {:+.4} %), zeta {mz:.3e} (truth {tz:.3e}, {:+.1} %)",
                (mf / tf - 1.0) * 100.0,
                (mz / tz - 1.0) * 100.0
            );
            assert!((mf / tf - 1.0).abs() < 0.005, "{name}: {mf} vs {tf}");
            assert!((mz / tz - 1.0).abs() < 0.10, "{name}: {mz} vs {tz}");
        }
        // the comparison: every mode within the config's 3 %, and the FRFs correlate
        let cmp = v["comparison"].as_array().unwrap();
        assert_eq!(cmp.len(), 2, "{name}: two predicted modes in 200-6500 Hz");
        for c in cmp {
            for key in ["mode", "measured_hz", "predicted_hz", "error_pct"] {
                assert!(!c[key].is_null(), "{name}: {key}");
            }
        }
        assert_eq!(v["verdict"]["passed"], true, "{name}");
        let frac = v["verdict"]["frac"].as_f64().unwrap();
        println!("{name}: FRAC {frac:.5}");
        assert!(frac > 0.99, "{name}: FRAC {frac}");
    }
}

#[test]
fn a_rotor_with_an_unmodelled_mass_fails_the_comparison() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("heavy.mcap");
    let status = Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .args([
            "simulate",
            "--hits",
            "4",
            "--effect",
            "added_mass:mass_g=5,position_mm=93",
            "--config",
        ])
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/free-free.toml"))
        .arg("-o")
        .arg(&path)
        .status()
        .unwrap();
    assert!(status.success());
    let v = replay(&path);
    let verdict = &v["verdict"];
    println!("{verdict}");
    assert_eq!(verdict["passed"], false);
    let first = &v["comparison"][0];
    // 5 g at the far end: the first bending mode falls from 2968 to about 2650 Hz
    let err = first["error_pct"].as_f64().unwrap();
    assert!(err < -3.0, "{first}");
}

#[test]
fn replay_record_writes_the_results_topics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("with-results.mcap");
    let status = Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .arg("replay")
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings/hammer-collocated.mcap"))
        .arg("--record")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let v = replay(&out);
    // 8 hits judged, 5 accepted: an FRF, modes and a comparison after each accepted one
    assert_eq!(v["results"]["/spinrig/hits"], 8);
    for topic in ["/spinrig/frf", "/spinrig/modes", "/spinrig/comparison"] {
        assert_eq!(v["results"][topic], 5, "{topic}");
    }
    // and the re-recorded session analyses the same
    assert_eq!(v["verdict"]["passed"], true);
}

#[test]
fn export_writes_uff58_and_csv_and_refuses_uff_for_a_runup() {
    let dir = tempfile::tempdir().unwrap();
    let rec = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let uff = dir.path().join("h.uff");
    let csv = dir.path().join("csv");
    let spacer = rec.join("hammer-spacer.mcap");
    run_ok(&[
        "export".as_ref(),
        spacer.as_ref(),
        "--uff".as_ref(),
        uff.as_ref(),
        "--csv".as_ref(),
        csv.as_ref(),
        "--plots".as_ref(),
        csv.as_ref(),
    ]);
    for plot in ["frf.svg", "frf.png"] {
        let bytes = std::fs::read(csv.join(plot)).unwrap();
        assert!(bytes.len() > 10_000, "{plot}: {} bytes", bytes.len());
    }
    let svg = std::fs::read_to_string(csv.join("frf.svg")).unwrap();
    assert!(
        svg.contains("embedded model") && svg.contains("6 hits, 6 accepted"),
        "labels in the SVG"
    );
    let text = std::fs::read_to_string(&uff).unwrap();
    // two data sets (H1 and coherence), each opened and closed by -1 lines
    assert_eq!(text.lines().filter(|l| l.trim() == "58").count(), 2);
    assert!(
        text.lines()
            .nth(2)
            .unwrap()
            .starts_with("H1 accelerance, 6 hits averaged")
    );
    let modes = std::fs::read_to_string(dir.path().join("csv/modes.csv")).unwrap();
    assert_eq!(modes.lines().count(), 3, "{modes}");
    assert!(modes.starts_with("freq_hz,damping_ratio"));
    let out = Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .arg("export")
        .arg(rec.join("runup-60krpm.mcap"))
        .arg("--uff")
        .arg(&uff)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("a run-up has no FRF") && err.contains("runup-60krpm.mcap"),
        "{err}"
    );
}
