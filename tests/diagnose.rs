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
    let band = [200.0, 6500.0];
    let model = dir.path().join("model.mcap");
    simulate(&model, &["--config", config, "--hits", "6"]);
    let r = analysed(&model);
    let items = hammer_gap(r.hammer.as_ref().unwrap(), band);
    show("hammer, the model", &items);
    assert!(
        items
            .iter()
            .any(|i| i.observable.starts_with("free_free.mode1"))
    );
    assert!(items.iter().any(|i| i.observable.starts_with("frf.")));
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
    let items = hammer_gap(r.hammer.as_ref().unwrap(), band);
    show("hammer, 5 g the model lacks", &items);
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    assert!(loc.at_standstill && !loc.in_rotation);
    assert!(loc.modes.contains(&1), "{loc:?}");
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
