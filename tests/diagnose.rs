//! Where the gap lies (`diagnose::gap`): on sessions simulated from the model nothing leaves
//! it beyond the measurement's uncertainty; with an effect the model lacks, the observables it
//! moves do, at standstill (an added mass, hammer test) or in rotation (stiffer O-rings,
//! spin-up), and the location names the mode or the speed range.

mod common;

use spinrig::diagnose::gap::{GapItem, locate, runup_gap};
use spinrig::diagnose::observe::{MeasuredSession, Scope};
use spinrig::replay::{ReplayOptions, replay};
use std::ffi::OsStr;
use std::path::Path;

fn simulate(out: &Path, args: &[&str]) {
    let mut all: Vec<&OsStr> = vec![OsStr::new("simulate")];
    all.extend(args.iter().map(OsStr::new));
    all.extend([OsStr::new("-o"), out.as_os_str()]);
    common::run_ok(&all);
}

/// The fast spin-up of these tests: to 60 krpm at 314 rad/s^2, half a second at speed.
const RAMP: &str =
    "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]";

/// A hammer test of the free-free rotor, 6 hits, with these `--effect`s.
fn simulate_hammer(out: &Path, effects: &[&str]) {
    let config = common::config_path("free-free.toml");
    let mut args = vec!["--config", config.to_str().unwrap(), "--hits", "6"];
    args.extend(effects.iter().flat_map(|e| ["--effect", *e]));
    simulate(out, &args);
}

/// A spin-up of the embedded default rig (seed 21, `RAMP`), with these `--effect`s.
fn simulate_runup(out: &Path, effects: &[&str]) {
    let mut args = vec!["--seed", "21", "--set", RAMP];
    args.extend(effects.iter().flat_map(|e| ["--effect", *e]));
    simulate(out, &args);
}

fn analysed(path: &Path) -> spinrig::replay::ReplayReport {
    let options = ReplayOptions {
        analyse: true,
        ..Default::default()
    };
    replay(path, &options).unwrap()
}

/// The gap of a hammer session against the free-free rig's model, with `effect` added if any
/// (what the diagnosis forms: `MeasuredSession::observe`).
fn hammer_gap_against(r: &spinrig::replay::ReplayReport, effect: Option<&str>) -> Vec<GapItem> {
    let path = common::config_path("free-free.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut cfg = spinrig::config::RigConfig::parse(&text, &path).unwrap();
    if let Some(e) = effect {
        spinrig::effects::Effect::parse(e)
            .unwrap()
            .apply(&mut cfg, spinrig::session::TestKind::Hammer)
            .unwrap();
    }
    MeasuredSession::from_replay(r, "hammer")
        .unwrap()
        .observe(&spinrig::rig::RigModel::build(&cfg).unwrap(), Scope::All)
        .unwrap()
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
    let model = dir.path().join("model.mcap");
    simulate_hammer(&model, &[]);
    let r = analysed(&model);
    let items = hammer_gap_against(&r, None);
    show("hammer, the model", &items);
    assert!(
        items
            .iter()
            .any(|i| i.observable.starts_with("free_free.mode1"))
    );
    assert!(items.iter().any(|i| i.observable.starts_with("frf.")));
    // the damping is the model's assumption, estimated from the data: no observable
    assert!(
        !items
            .iter()
            .any(|i| i.observable.ends_with(".damping_ratio")),
        "{items:?}"
    );
    let loc = locate(&items);
    println!("  -> {}", loc.summary);
    assert!(loc.observables.is_empty(), "{loc:?}");

    let heavy = dir.path().join("heavy.mcap");
    simulate_hammer(&heavy, &["added_mass:mass_g=5,position_mm=93"]);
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
    let model = dir.path().join("model.mcap");
    simulate_runup(&model, &[]);
    let r = analysed(&model);
    let items = runup_gap(
        r.analysis.as_ref().and_then(|a| a.runup()).unwrap(),
        &Default::default(),
    );
    show("run-up, the model", &items);
    // held against the model again (as the diagnosis does), the waterfall's branches come
    // with the model's whirl frequencies: on the model they sit within the 2 % a hump is held to
    let branches = branch_gap(&r);
    show("run-up, the model, waterfall branches", &branches);
    assert!(branches.len() >= 2, "{branches:?}");
    for b in &branches {
        assert!(b.error_pct.abs() < 2.0 && !b.significant, "{b:?}");
    }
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
    simulate_runup(&stiff, &["support_stiffness:scale=1.21"]);
    let r = analysed(&stiff);
    let items = runup_gap(
        r.analysis.as_ref().and_then(|a| a.runup()).unwrap(),
        &Default::default(),
    );
    show("run-up, O-rings 21 % stiffer than modelled", &items);
    // stiffer mounts raise the lowest branch (about 3.7 kHz) above the model's
    let stiff_branches = branch_gap(&r);
    show(
        "run-up, O-rings stiffer, waterfall branches",
        &stiff_branches,
    );
    assert!(stiff_branches[0].error_pct > 1.0, "{stiff_branches:?}");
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

/// The waterfall-branch observables of an analysed run-up held against its own config.
fn branch_gap(r: &spinrig::replay::ReplayReport) -> Vec<GapItem> {
    let config = r.analysis_config.as_deref().unwrap();
    let again = spinrig::analysis::RunupAnalysis::repredicted(
        &spinrig::rig::RigModel::build(config).unwrap(),
        r.analysis.as_ref().and_then(|a| a.runup()).unwrap(),
    )
    .unwrap();
    runup_gap(&again, &Default::default())
        .into_iter()
        .filter(|i| i.observable.starts_with("waterfall."))
        .collect()
}

/// `spinrig diagnose` on a hammer test and a run-up of one rotor.
fn diagnose_json(files: &[&Path]) -> serde_json::Value {
    let mut args: Vec<&OsStr> = vec![OsStr::new("diagnose"), OsStr::new("--json")];
    args.extend(files.iter().map(|p| p.as_os_str()));
    common::json_ok(&args)
}

/// A hammer test and a run-up (`hammer.mcap`, `runup.mcap`) simulated with these `--effect`s,
/// diagnosed together.
fn diagnose_simulated(hammer_effects: &[&str], runup_effects: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let (hammer, runup) = (
        dir.path().join("hammer.mcap"),
        dir.path().join("runup.mcap"),
    );
    simulate_hammer(&hammer, hammer_effects);
    simulate_runup(&runup, runup_effects);
    diagnose_json(&[&hammer, &runup])
}

#[test]
fn diagnose_names_stiffer_o_rings_fits_their_scale_and_finds_no_gap_on_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let (hammer, model, stiff) = (
        dir.path().join("hammer.mcap"),
        dir.path().join("runup.mcap"),
        dir.path().join("stiff.mcap"),
    );
    simulate_hammer(&hammer, &[]);
    simulate_runup(&model, &[]);
    simulate_runup(&stiff, &["support_stiffness:scale=1.21"]);

    let d = diagnose_json(&[&hammer, &model]);
    println!("model: {}", d["verdict"]);
    assert_eq!(d["verdict"]["effect"], "none", "{}", d["verdict"]);
    assert_eq!(d["gap_present"], false);

    let d = diagnose_json(&[&hammer, &stiff]);
    println!("stiffer O-rings: {}", d["verdict"]);
    assert_eq!(
        d["verdict"]["effect"], "support_stiffness",
        "{}",
        d["verdict"]
    );
    let best = &d["candidates"][0];
    let scale = best["parameters"]["scale"]["value"].as_f64().unwrap();
    println!(
        "  scale {scale:.4} +/- {:.4}, gap {:.2} -> {:.2} %, held-out (hammer) {:.2} -> {:.2} %",
        best["parameters"]["scale"]["std"].as_f64().unwrap(),
        best["gap_before_pct"].as_f64().unwrap(),
        best["gap_after_pct"].as_f64().unwrap(),
        best["heldout_gap_before_pct"].as_f64().unwrap(),
        best["heldout_gap_after_pct"].as_f64().unwrap(),
    );
    assert!((scale / 1.21 - 1.0).abs() < 0.05, "{scale}");
    // the gap is in rotation: the O-rings do nothing to the free-free rotor
    assert_eq!(d["location"]["in_rotation"], true);
    assert_eq!(d["location"]["at_standstill"], false);
    for key in ["observable", "measured", "predicted", "error_pct"] {
        assert!(d["gap"][0].get(key).is_some(), "gap lacks {key}");
    }
    for key in [
        "effect",
        "parameters",
        "gap_before_pct",
        "gap_after_pct",
        "heldout_gap_before_pct",
        "heldout_gap_after_pct",
        "evidence",
    ] {
        assert!(best.get(key).is_some(), "candidate lacks {key}");
    }
}

/// Chi-square of 11 degrees of freedom with an upper tail of 1e-3 (from tables).
const CHI2_11_P001: f64 = 31.264;

#[test]
fn diagnose_finds_o_rings_six_percent_stiffer_whose_chi_square_the_noise_allows() {
    // the nominal chi-square is one the noise allows (the omnibus test alone would pass the
    // model): the fit against the candidate (the likelihood-ratio test) sees the effect. At
    // 5 % it no longer does, since the accelerometer's position is a nuisance: the nominal
    // chi-square fell from 17.9 to 14.0 and no candidate gains 10
    let d = diagnose_simulated(&[], &["support_stiffness:scale=1.06"]);
    println!("O-rings 6 % stiffer: {}", d["verdict"]);
    let chi2 = d["nominal_chi2"].as_f64().unwrap();
    // two free-free frequencies, the critical and its amplification factor, seven 1X ranges
    // (the modes' damping is no observable: it is estimated from the data)
    assert_eq!(d["observables"], 11);
    assert!(chi2 < CHI2_11_P001, "{chi2}");
    assert_eq!(d["gap_present"], true);
    assert_eq!(
        d["verdict"]["effect"], "support_stiffness",
        "{}",
        d["verdict"]
    );
    let p = &d["candidates"][0]["parameters"]["scale"];
    let (scale, std) = (p["value"].as_f64().unwrap(), p["std"].as_f64().unwrap());
    println!("  scale {scale:.4} +/- {std:.4}, nominal chi2 {chi2:.1}");
    assert!((scale - 1.06).abs() < 3.0 * std, "{scale} +/- {std}");
}

#[test]
fn diagnose_finds_an_added_mass_and_declares_it_confounded_with_a_disk_at_that_end() {
    // 5 g at the shaft's end (93 mm): a point mass there and a thin disk there are one thing
    let effect = ["added_mass:mass_g=5,position_mm=93"];
    let d = diagnose_simulated(&effect, &effect);
    println!("5 g at 93 mm: {}", d["verdict"]);
    assert_eq!(d["verdict"]["best"], "added_mass", "{}", d["verdict"]);
    let confounded: Vec<&str> = d["verdict"]["confounded_with"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert!(
        d["verdict"]["effect"] == "added_mass"
            || (d["verdict"]["effect"] == "ambiguous" && confounded.contains(&"added_mass")),
        "{}",
        d["verdict"]
    );
    let best = &d["candidates"][0];
    let mass = best["parameters"]["mass_g"]["value"].as_f64().unwrap();
    let pos = best["parameters"]["position_mm"]["value"].as_f64().unwrap();
    println!("  {mass:.3} g at {pos:.1} mm");
    assert!((mass / 5.0 - 1.0).abs() < 0.05, "{mass}");
    assert!((pos - 93.0).abs() < 2.0, "{pos}");
}

/// A hammer test that no spinrig code made: `tests/fixtures/ross-hammer-end-disk.mcap`, written
/// by `tests/fixtures/independent_recording.py` from a ROSS model of the free-free rotor with
/// a 30 g disk (4e-6 kg m^2) lumped at the shaft's end, 1 % random spread on E and density,
/// its own damping (zeta 5.5e-4) and hits; made by
/// `independent_recording.py hammer --seed 107 --nuisance 0.01 --hits 3 --added-mass-g 30
/// --added-mass-mm 93 --added-inertia-kg-m2 4e-6`. The disk adds a low mode at 1683 Hz that
/// the nominal model has nothing near: it must stay an observable (before, it was dropped,
/// which left two frequencies for the disk's three parameters, and the verdict was `none`).
#[test]
fn diagnose_names_a_heavy_end_disk_in_an_independent_tools_recording() {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/ross-hammer-end-disk.mcap");
    let d = diagnose_json(&[&file]);
    println!("30 g end disk (ROSS): {}", d["verdict"]);
    let mode1 = d["gap"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["observable"] == "free_free.mode1.freq_hz")
        .expect("the disk's low mode is an observable");
    let measured_hz = mode1["measured"].as_f64().unwrap();
    assert!((measured_hz - 1683.0).abs() < 5.0, "{measured_hz}");
    assert_eq!(d["verdict"]["effect"], "overhung_disk", "{}", d["verdict"]);
    let best = &d["candidates"][0]["parameters"];
    let mass_g = best["mass_g"]["value"].as_f64().unwrap();
    let inertia = best["transverse_inertia_kg_m2"]["value"].as_f64().unwrap();
    println!("  {mass_g:.2} g, {inertia:.3e} kg m^2");
    // the 1 % spread of E and density is what the mass absorbs (26.2 g with it; 30.6 g from
    // the same tool without it)
    assert!((mass_g / 30.0 - 1.0).abs() < 0.2, "{mass_g}");
    assert!((inertia / 4e-6 - 1.0).abs() < 0.1, "{inertia}");
}

/// Two effects at once, one the hammer test sees and both the run-up: O-rings 30 % stiffer
/// and 8 g at 5 mm. No single candidate explains both sessions; the pair, fitted together,
/// does (named, or declared confounded with its double), and its parameters are the truth's.
#[test]
fn diagnose_fits_two_effects_together_when_no_single_one_explains() {
    let mass = "added_mass:mass_g=8,position_mm=5";
    let d = diagnose_simulated(&[mass], &[mass, "support_stiffness:scale=1.3"]);
    println!("8 g at 5 mm and O-rings x1.3: {}", d["verdict"]);
    // a disk at the far end with some inertia is a near double of the mass at this end on
    // both tests: the pair named, or declared confounded with it
    let truth = |name: &str| {
        name == "added_mass+support_stiffness" || name == "support_stiffness+added_mass"
    };
    let v = &d["verdict"];
    let named = v["effect"].as_str().is_some_and(truth);
    let declared = v["effect"] == "ambiguous"
        && v["confounded_with"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c.as_str().is_some_and(truth));
    assert!(named || declared, "{v}");
    let best = d["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c["effect"].as_str())
        .find(|e| truth(e))
        .unwrap();
    // no single candidate explains it
    for c in d["candidates"].as_array().unwrap() {
        if !c["effect"].as_str().unwrap().contains('+') {
            assert_eq!(c["explains"], false, "{}", c["effect"]);
        }
    }
    let fit = d["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["effect"] == best)
        .unwrap();
    let p = |name: &str| fit["parameters"][name]["value"].as_f64().unwrap();
    let (mass_g, pos_mm, scale) = (
        p("added_mass.mass_g"),
        p("added_mass.position_mm"),
        p("support_stiffness.scale"),
    );
    println!("  {mass_g:.3} g at {pos_mm:.2} mm, O-rings x{scale:.4}");
    assert!((mass_g / 8.0 - 1.0).abs() < 0.1, "{mass_g}");
    assert!((pos_mm - 5.0).abs() < 2.0, "{pos_mm}");
    assert!((scale / 1.3 - 1.0).abs() < 0.03, "{scale}");
    // validated as a single candidate is: both parts fitted on the run-up alone (the O-rings
    // do not act on the free rotor), held against the hammer test, whose gap the mass makes
    assert_eq!(fit["validation_fitted_on"], "runup.mcap");
    let held = |k: &str| fit[k].as_f64().unwrap();
    let (before, after) = (
        held("heldout_gap_before_pct"),
        held("heldout_gap_after_pct"),
    );
    println!("  held out: {before:.2} -> {after:.2} %");
    assert!(after < 0.3 * before, "{before} -> {after}");
}

/// The thesis' own measurements (`measurements/thesis.toml`): the free-free modes of Table
/// 3.6, to which the shaft's profile was tuned, hold; the first critical, seen between 45 and
/// 50 krpm in the waterfall of 4.6.2, lies 23 % above the model's (about 38.5 krpm with the
/// O-rings of Table 4.5). Stiffer O-rings, or colder ones, explain it, and one critical speed
/// cannot tell the two apart.
#[test]
fn the_thesis_measurements_put_the_gap_at_the_o_rings() {
    let table = Path::new(env!("CARGO_MANIFEST_DIR")).join("measurements/thesis.toml");
    let d = common::json_ok(&[
        OsStr::new("diagnose"),
        OsStr::new("--json"),
        OsStr::new("--measured"),
        table.as_os_str(),
    ]);
    println!("{}", d["verdict"]);
    let gap = d["gap"].as_array().unwrap();
    let of = |name: &str| gap.iter().find(|g| g["observable"] == name).unwrap();
    for mode in ["free_free.mode1.freq_hz", "free_free.mode2.freq_hz"] {
        assert_eq!(of(mode)["significant"], false, "{}", of(mode));
    }
    let critical = of("critical.run-up.1.speed_rpm");
    let error_pct = critical["error_pct"].as_f64().unwrap();
    assert!(
        critical["significant"] == true && error_pct > 15.0,
        "{critical}"
    );
    let v = &d["verdict"];
    assert_eq!(v["kind"], "ambiguous", "{v}");
    let set: Vec<&str> = v["confounded_with"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert!(
        set.contains(&"support_stiffness") && set.contains(&"support_temperature"),
        "{set:?}"
    );
}

/// `--blind` spreads its cases over threads; the report is the serial one, cases in order
/// (each case's time apart).
#[test]
fn blind_cases_on_two_threads_give_the_serial_report() {
    let strip = |r: &spinrig::blind::BlindReport| {
        let mut v = serde_json::to_value(r).unwrap();
        if let Some(o) = v.as_object_mut() {
            o.remove("wall_time_s");
        }
        for c in v["cases"].as_array_mut().unwrap() {
            c.as_object_mut().unwrap().remove("seconds");
        }
        v
    };
    let serial = spinrig::blind::run_on(4, 3, true, 1, &spinrig::progress::Unwatched).unwrap();
    let parallel = spinrig::blind::run_on(4, 3, true, 2, &spinrig::progress::Unwatched).unwrap();
    let cases: Vec<usize> = parallel.cases.iter().map(|c| c.case).collect();
    assert_eq!(cases, [0, 1, 2, 3]);
    assert_eq!(strip(&serial), strip(&parallel));
}
