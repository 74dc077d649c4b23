//! Absurd but well-formed values are refused where they are loaded, naming the field, with
//! exit 2: none panics, allocates without bound or runs without end.

use std::path::Path;
use std::process::{Command, Output};

fn spinrig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run spinrig")
}

#[test]
fn absurd_config_values_are_exit_2_naming_the_field() {
    for (set, field) in [
        // these panicked (index out of bounds) or aborted on allocation before
        ("rig.max_speed_rpm=1e30", "rig.max_speed_rpm"),
        ("rig.max_speed_rpm=1e12", "rig.max_speed_rpm"),
        ("daq.sample_rate_hz=1e30", "daq.sample_rate_hz"),
        (
            "mesh.max_element_length_mm=1e30",
            "mesh.max_element_length_mm",
        ),
        (
            "materials.ss316l.youngs_modulus_pa=1e30",
            "materials.ss316l.youngs_modulus_pa",
        ),
        (
            "simulator.runup.profile=[{hold_s=1e30}]",
            "simulator.runup.profile[0].hold_s",
        ),
    ] {
        let o = spinrig(&["accept", "recordings/runup-60krpm.mcap", "--set", set]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(field), "{set}: {err}");
        assert!(!err.contains("panicked"), "{set}: {err}");
    }
}

#[test]
fn absurd_options_are_exit_2_before_anything_runs() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("h.mcap");
    let out = out.to_str().expect("path");
    for hits in ["100000000", "0"] {
        let o = spinrig(&[
            "simulate",
            "--config",
            "rig-configs/free-free.toml",
            "--hits",
            hits,
            "-o",
            out,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--hits {hits}: {err}");
        assert!(err.contains("--hits"), "{err}");
        assert!(!Path::new(out).exists());
    }
    let o = spinrig(&["run", "--duration", "nan", "--no-live", "--record-dir", out]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--duration"), "{err}");
}
