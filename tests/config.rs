//! Rig config validation: every committed config loads; broken ones are refused with the file
//! and the field named, never a panic.

use spinrig::config::{ConfigError, RigConfig};
use std::path::{Path, PathBuf};

fn committed(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("rig-configs")
        .join(name)
}

fn prototype_text() -> String {
    std::fs::read_to_string(committed("etc-prototype.toml")).unwrap()
}

/// Parses `text` as `broken.toml` and returns the error's text.
fn error_of(text: &str) -> String {
    match RigConfig::parse(text, Path::new("broken.toml")) {
        Ok(_) => panic!("a broken config was accepted"),
        Err(e) => {
            let s = e.to_string();
            assert!(s.starts_with("broken.toml"), "the file is named first: {s}");
            s
        }
    }
}

#[test]
fn committed_configs_load() {
    for name in [
        "etc-prototype.toml",
        "free-free.toml",
        "free-free-spacer.toml",
    ] {
        let c = RigConfig::load(&committed(name)).unwrap_or_else(|e| panic!("{e}"));
        assert!(!c.rig.name.is_empty());
    }
}

#[test]
fn a_missing_field_is_named() {
    let text = prototype_text().replacen("bearing_mass_kg = 0.007\n", "", 1);
    let e = error_of(&text);
    assert!(e.contains("bearing_mass_kg"), "{e}");
}

#[test]
fn a_negative_value_is_named_with_its_path() {
    let text = prototype_text().replacen(
        "ball_stiffness_n_m = 3.0e8",
        "ball_stiffness_n_m = -3.0e8",
        1,
    );
    let e = error_of(&text);
    assert!(
        e.contains("supports[0].ball_stiffness_n_m: must be positive"),
        "{e}"
    );
}

#[test]
fn a_support_outside_the_shaft_is_refused() {
    let text = prototype_text().replacen("position_mm = ", "position_mm = 900.0 # ", 1);
    let e = error_of(&text);
    assert!(
        e.contains("position_mm: 900 mm is outside the shaft"),
        "{e}"
    );
}

#[test]
fn an_inner_diameter_above_the_outer_is_refused() {
    let text = prototype_text().replacen("inner_diameter_mm = 8.0", "inner_diameter_mm = 40.0", 1);
    let e = error_of(&text);
    assert!(
        e.contains("active_part.inner_diameter_mm: 40 mm is not smaller than outer_diameter_mm"),
        "{e}"
    );
}

#[test]
fn an_unknown_material_is_refused_with_the_known_ones() {
    let text = prototype_text().replacen("material = \"crovac\"", "material = \"unobtainium\"", 1);
    let e = error_of(&text);
    assert!(
        e.contains("active_part.material: unknown material 'unobtainium'"),
        "{e}"
    );
    assert!(e.contains("crovac"), "lists the defined materials: {e}");
}

#[test]
fn a_misspelt_key_is_refused() {
    let text = prototype_text().replacen("max_speed_rpm", "max_sped_rpm", 1);
    let e = error_of(&text);
    assert!(e.contains("max_sped_rpm"), "{e}");
}

#[test]
fn a_part_bored_smaller_than_its_seat_is_refused() {
    let text = prototype_text().replacen("inner_diameter_mm = 8.0", "inner_diameter_mm = 6.0", 1);
    let e = error_of(&text);
    assert!(
        e.contains("active_part.inner_diameter_mm: 6 mm is smaller than the shaft under it"),
        "{e}"
    );
}

#[test]
fn semi_structural_needs_its_modulus() {
    let text = prototype_text().replacen(
        "semi_structural_youngs_modulus_pa",
        "# semi_structural_youngs_modulus_pa",
        1,
    );
    let e = error_of(&text);
    assert!(
        e.contains("active_part.semi_structural_youngs_modulus_pa: required"),
        "{e}"
    );
}

#[test]
fn all_problems_are_reported_at_once() {
    let text = prototype_text()
        .replacen("ball_stiffness_n_m = 3.0e8", "ball_stiffness_n_m = -1.0", 2)
        .replacen("bearing_mass_kg = 0.007", "bearing_mass_kg = 0.0", 1);
    match RigConfig::parse(&text, Path::new("broken.toml")) {
        Err(ConfigError::Invalid { problems, .. }) => assert_eq!(problems.len(), 3, "{problems:?}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn garbage_is_a_parse_error_not_a_panic() {
    for text in [
        "",
        "[[[",
        "rig = 3",
        "\u{0}\u{1}binary",
        "[rig]\nname = \"x\"\n",
    ] {
        let _ = error_of(text);
    }
}

#[test]
fn a_missing_file_is_named() {
    let e = RigConfig::load(Path::new("/nonexistent/rig.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("/nonexistent/rig.toml: cannot read"), "{e}");
}

#[test]
fn a_mesh_or_sweep_too_fine_to_compute_is_refused() {
    let text = prototype_text().replacen(
        "max_element_length_mm = 1.0",
        "max_element_length_mm = 1e-6",
        1,
    );
    let e = error_of(&text);
    assert!(
        e.contains("mesh.max_element_length_mm") && e.contains("elements"),
        "{e}"
    );
    let text =
        prototype_text().replacen("campbell_speeds = 121", "campbell_speeds = 1000000000", 1);
    let e = error_of(&text);
    assert!(
        e.contains("analysis.campbell_speeds: must be 2 to 2000"),
        "{e}"
    );
}

fn free_free_text() -> String {
    std::fs::read_to_string(committed("free-free.toml")).unwrap()
}

#[test]
fn a_can_layout_that_does_not_fit_its_frame_is_named() {
    let text = free_free_text().replacen("samples_per_frame = 21", "samples_per_frame = 22", 1);
    let e = error_of(&text);
    assert!(
        e.contains("channels[0].can.samples_per_frame")
            && e.contains("22 i24 samples and the counter byte need 67 bytes"),
        "{e}"
    );
    let classic = free_free_text().replacen("fd = true", "fd = false", 1);
    let e = error_of(&classic);
    assert!(e.contains("a classic CAN frame holds 8"), "{e}");
}

#[test]
fn acquisition_mistakes_are_named() {
    let cases = [
        (
            "id = 0x102",
            "id = 0x101",
            "channels[1].can.id: 0x101 is also used by channels[0]",
        ),
        (
            "role = \"force\"",
            "role = \"torque\"",
            "unknown variant `torque`",
        ),
        (
            "response_point = \"accelerometer\"",
            "response_point = \"nose\"",
            "test.response_point: unknown measurement point 'nose'",
        ),
        (
            "sample_rate_hz = 51200.0",
            "sample_rate_hz = 0.0",
            "daq.sample_rate_hz: 0 is outside 100 to 10000000 Hz",
        ),
        (
            "pulse_ms = 0.2",
            "pulse_ms = 20.0",
            "simulator.hammer.pulse_ms",
        ),
        (
            "spacing_s = [0.4, 0.6]",
            "spacing_s = [0.6, 0.4]",
            "simulator.hammer.spacing_s",
        ),
        (
            "double_hit_rate = 0.0",
            "double_hit_rate = 1.5",
            "simulator.hammer.double_hit_rate",
        ),
        ("scale = 6.0e-3", "scale = 0.0", "channels[1].can.scale"),
    ];
    for (from, to, want) in cases {
        let text = free_free_text().replacen(from, to, 1);
        assert_ne!(text, free_free_text(), "{from} not found");
        let e = error_of(&text);
        assert!(e.contains(want), "{to}: {e}");
    }
    let text = prototype_text().replacen("ramp_to_rpm = 60000.0", "ramp_to_rpm = 160000.0", 1);
    let e = error_of(&text);
    assert!(
        e.contains("simulator.runup.profile[0].ramp_to_rpm: 160000 rpm is above rig.max_speed_rpm"),
        "{e}"
    );
    let text = prototype_text().replacen("case_mass_kg = 2.0\n", "", 1);
    let e = error_of(&text);
    assert!(e.contains("rig.case_mass_kg"), "{e}");
}

#[test]
fn run_up_processing_and_acceptance_mistakes_are_named() {
    let text = prototype_text()
        .replace("order_block_revs = 16", "order_block_revs = 1")
        .replace("waterfall_frame = 8192", "waterfall_frame = 64")
        .replace("max_one_x = 20.0", "max_one_x = -1.0")
        .replace(
            "critical_speed_tolerance_pct = 5.0",
            "critical_speed_tolerance_pct = 0.0",
        );
    let e = error_of(&text);
    for field in [
        "processing.runup.order_block_revs",
        "processing.runup.waterfall_frame",
        "acceptance.max_one_x",
        "acceptance.critical_speed_tolerance_pct",
    ] {
        assert!(e.contains(field), "{field} in {e}");
    }
}

#[test]
fn daemon_section_errors_name_the_field() {
    for (set, field) in [
        ("daemon.can_retry_s=0.0", "daemon.can_retry_s"),
        ("daemon.live.host=\" \"", "daemon.live.host"),
        (
            "daemon.live.display_rate_hz=-1.0",
            "daemon.live.display_rate_hz",
        ),
        // serde's own message: the line `source = "serial"` and the variants it takes
        (
            "daemon.source=\"serial\"",
            "expected one of `simulator`, `can`, `replay`",
        ),
        ("daemon.source=\"replay\"", "daemon.replay_file"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_spinrig"))
            .args(["run", "--duration", "1", "--set", set])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(field), "{set}: {err}");
    }
}
