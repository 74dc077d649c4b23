//! Where the gap lies (`diagnose::gap`): on sessions simulated from the model nothing leaves
//! it beyond the measurement's uncertainty; with an effect the model lacks, the observables it
//! moves do, at standstill (an added mass, hammer test) or in rotation (stiffer O-rings,
//! spin-up), and the location names the mode or the speed range.

mod common;

use spinrig::diagnose::gap::{GapItem, hammer_gap, locate, runup_gap};
use spinrig::replay::{ReplayOptions, replay_mcap};
use std::ffi::OsStr;
use std::path::Path;

fn simulate(out: &Path, args: &[&str]) {
    let mut all: Vec<&OsStr> = vec![OsStr::new("simulate")];
    all.extend(args.iter().map(OsStr::new));
    all.extend([OsStr::new("-o"), out.as_os_str()]);
    common::run_ok(&all);
}

fn analysed(path: &Path) -> spinrig::replay::ReplayReport {
    let options = ReplayOptions {
        analyse: true,
        ..Default::default()
    };
    replay_mcap(path, &options, |_| {}).unwrap()
}

/// The gap of a hammer session against the free-free rig's model, with `effect` added if any.
fn hammer_gap_against(r: &spinrig::replay::ReplayReport, effect: Option<&str>) -> Vec<GapItem> {
    let path = common::config_path("free-free.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut cfg = spinrig::config::RigConfig::parse(&text, &path).unwrap();
    if let Some(e) = effect {
        spinrig::effects::Effect::parse(e)
            .unwrap()
            .apply(&mut cfg, spinrig::record::TestKind::Hammer)
            .unwrap();
    }
    let point = |k: &str| r.session[k].parse::<f64>().unwrap();
    let model = spinrig::analysis::HammerAnalysis::new(
        &cfg,
        point("excitation_point_mm"),
        point("response_point_mm"),
    )
    .unwrap();
    hammer_gap(
        &model.repredicted(r.hammer.as_ref().unwrap()),
        [200.0, 6500.0],
        &model.predicted_damping_ratios(),
    )
}

fn show(label: &str, items: &[GapItem]) {
    println!("{label}:");
    for i in items {
        println!(
            "  {:<40} measured {:>10.4} predicted {:>10.4} +/- {:>8.4} {:<5} {:>+7.2} % {:>7.1} sigma{}",
            i.observable,
            i.measured,
            i.predicted,
            i.std,
            i.unit,
            i.error_pct,
            i.sigmas,
            if i.significant { "  GAP" } else { "" }
        );
    }
}

#[test]
fn hammer_gap_is_empty_on_the_model_and_names_the_mode_an_added_mass_moves() {
    let dir = tempfile::tempdir().unwrap();
    let config = common::config_path("free-free.toml");
    let config = config.to_str().unwrap();
    let model = dir.path().join("model.mcap");
    simulate(&model, &["--config", config, "--hits", "6"]);
    let r = analysed(&model);
    let items = hammer_gap_against(&r, None);
    show("hammer, the model", &items);
    assert!(
        items
            .iter()
            .any(|i| i.observable.starts_with("free_free.mode1"))
    );
    assert!(items.iter().any(|i| i.observable.starts_with("frf.")));
    // the window-corrected damping against half the modal loss factor
    let zeta1 = items
        .iter()
        .find(|i| i.observable == "free_free.mode1.damping_ratio")
        .unwrap();
    assert!(zeta1.error_pct.abs() < 2.0, "{zeta1:?}");
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    assert!(loc.observables.is_empty(), "{loc:?}");

    let heavy = dir.path().join("heavy.mcap");
    simulate(
        &heavy,
        &[
            "--config",
            config,
            "--hits",
            "6",
            "--effect",
            "added_mass:mass_g=5,position_mm=93",
        ],
    );
    let r = analysed(&heavy);
    let items = hammer_gap_against(&r, None);
    show("hammer, 5 g the model lacks", &items);
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    assert!(loc.at_standstill && !loc.in_rotation);
    assert!(loc.modes.contains(&1), "{loc:?}");

    // the same measurement against the model with the effect added at its true size: the
    // gap closes (what the diagnosis will do with fitted parameters)
    let items = hammer_gap_against(&r, Some("added_mass:mass_g=5,position_mm=93"));
    show("hammer, 5 g, against the model with the 5 g added", &items);
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    let mode1 = items
        .iter()
        .find(|i| i.observable == "free_free.mode1.freq_hz")
        .unwrap();
    assert!(mode1.error_pct.abs() < 0.1, "{mode1:?}");
    assert!(!loc.modes.contains(&1), "{loc:?}");
    // not yet understood: the 400-1600 Hz levels stay 0.55-0.71 dB under the model with the
    // mass added, while they agree within 0.18 dB without it; the FRF bands are not used for
    // fitting until this is explained
}

#[test]
fn runup_gap_is_empty_on_the_model_and_places_stiffer_supports_at_the_critical() {
    let dir = tempfile::tempdir().unwrap();
    let ramp = "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]";
    let model = dir.path().join("model.mcap");
    simulate(&model, &["--seed", "21", "--set", ramp]);
    let r = analysed(&model);
    let items = runup_gap(r.runup.as_ref().unwrap());
    show("run-up, the model", &items);
    assert!(
        items
            .iter()
            .any(|i| i.observable == "critical.run-up.1.speed_rpm")
    );
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    assert!(
        !loc.observables.iter().any(|o| o.starts_with("critical")),
        "{loc:?}"
    );

    let stiff = dir.path().join("stiff.mcap");
    simulate(
        &stiff,
        &[
            "--seed",
            "21",
            "--set",
            ramp,
            "--effect",
            "support_stiffness:scale=1.21",
        ],
    );
    let r = analysed(&stiff);
    let items = runup_gap(r.runup.as_ref().unwrap());
    show("run-up, O-rings 21 % stiffer than modelled", &items);
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    assert!(loc.in_rotation && !loc.at_standstill);
    assert!(
        loc.observables
            .iter()
            .any(|o| o == "critical.run-up.1.speed_rpm"),
        "{loc:?}"
    );
    // the speed range spans the measured and the predicted critical (about 39.9 to 42.4 krpm)
    assert!(
        loc.speed_ranges_rpm
            .iter()
            .any(|&(a, b)| a < 41_000.0 && b > 41_000.0),
        "{loc:?}"
    );
}
