//! The seed's numbers (FACTS.md) from the committed rig configs, each printed beside its target.

use spinrig::config::RigConfig;
use spinrig::fem::eigen::C64;
use spinrig::fem::support::MaxwellWiechert;
use spinrig::predict::{PredictOptions, Prediction, predict};
use spinrig::rig::{RPM, RigModel, configured_oring_element};
use std::path::Path;

fn load(name: &str) -> RigConfig {
    RigConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("rig-configs")
            .join(name),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn prediction(name: &str) -> Prediction {
    predict(
        &RigModel::build(&load(name)).unwrap(),
        PredictOptions::default(),
    )
    .unwrap()
}

fn check(what: &str, value: f64, target: f64, tolerance: f64) {
    let err = value / target - 1.0;
    println!(
        "{what:<40} {value:>10.1}  target {target:>8.1} +/- {:>4.1} %  ({:+.2} %)",
        tolerance * 100.0,
        err * 100.0
    );
    assert!(err.abs() <= tolerance, "{what}: {value} vs {target}");
}

fn forward_critical_rpm(p: &Prediction, mode: &str) -> f64 {
    p.rotordynamics
        .as_ref()
        .unwrap()
        .critical_speeds
        .iter()
        .find(|c| c.whirl == spinrig::fem::campbell::Whirl::Forward && c.mode == mode)
        .unwrap_or_else(|| panic!("no forward {mode} critical"))
        .rpm
}

#[test]
fn free_free_rotor_table_3_6() {
    let p = prediction("free-free.toml");
    check(
        "free-free f1 (Hz), Table 3.6",
        p.free_free_hz[0],
        2957.0,
        0.02,
    );
    check(
        "free-free f2 (Hz), Table 3.6",
        p.free_free_hz[1],
        5151.0,
        0.02,
    );
}

#[test]
fn free_free_rotor_with_spacer_table_3_7() {
    let p = prediction("free-free-spacer.toml");
    check(
        "free-free with spacer f1 (Hz), Table 3.7",
        p.free_free_hz[0],
        2800.0,
        0.05,
    );
    check(
        "free-free with spacer f2 (Hz), Table 3.7",
        p.free_free_hz[1],
        4350.0,
        0.05,
    );
}

#[test]
fn supported_prototype() {
    let p = prediction("etc-prototype.toml");
    check(
        "rotating mass (g), 4.7.1",
        p.rotor_mass_kg * 1e3,
        244.6,
        0.02,
    );
    check(
        "forward conical critical (rpm), 4.5.2",
        forward_critical_rpm(&p, "conical"),
        137_000.0,
        0.05,
    );
    let r = p.rotordynamics.as_ref().unwrap();
    check(
        "first flexural critical (rpm), 4.5.2",
        r.first_flexural_critical_rpm.unwrap(),
        250_000.0,
        0.10,
    );
    // separation margin over the 150 krpm maximum: the seed requires more than 20 %
    assert!(r.separation_margin_pct.unwrap() > 20.0);
    assert!(r.stable, "all poles stable over the sweep (4.5.2)");
    let b = p.burst.as_ref().unwrap();
    check(
        "burst speed (rpm), eqs 2.4-2.6",
        b.burst_speed_rpm,
        152_700.0,
        0.001,
    );
    check(
        "bore stress at 150 krpm (MPa), 2.2.1",
        b.stress_at_max_speed_mpa.unwrap(),
        483.0,
        0.002,
    );
    let u = r.unbalance.as_ref().unwrap();
    // G 9 at 150 krpm: e = G / Omega_max
    check(
        "eccentricity for G 9 (nm)",
        u.eccentricity_um * 1e3,
        9e-3 / (150e3 * RPM) * 1e9,
        1e-9,
    );
    println!(
        "unbalance response peak {:.2} um (seed: about 5 um at node 1)",
        r.unbalance_peak_um.unwrap()
    );
}

/// Frequency (Hz) of the oscillatory root of `m s^2 + n K(s) = 0` for a rigid mass on `n`
/// Maxwell-Wiechert mounts, by Newton from the undamped estimate.
fn rigid_mass_on_mounts_hz(mass_kg: f64, mount: &MaxwellWiechert, n: f64) -> f64 {
    let f = |s: C64| s * s * mass_kg + mount.complex_stiffness(s) * n;
    let mut s = C64::new(
        0.0,
        (n * mount.instantaneous_stiffness_n_m() / mass_kg).sqrt() * 0.7,
    );
    for _ in 0..100 {
        let h = s.norm() * 1e-7;
        let d = (f(s + h) - f(s)) / h;
        s -= f(s) / d;
    }
    s.im / (2.0 * std::f64::consts::PI)
}

#[test]
fn translational_critical_cannot_reach_the_seeds_45_krpm() {
    // The check: 244.6 g on four O-rings of Table 4.5, even as a rigid body on rigid
    // balls, whirls at about 40 krpm; the seed reports 45 krpm predicted and 45-50 measured.
    let cfg = load("etc-prototype.toml");
    let model = RigModel::build(&cfg).unwrap();
    let orings: f64 = cfg.supports.iter().map(|s| f64::from(s.orings)).sum();
    let bound_hz = rigid_mass_on_mounts_hz(0.2446, &configured_oring_element(&cfg, 0), orings);
    let bound_rpm = bound_hz * 60.0;
    println!(
        "rigid 244.6 g on {orings} O-rings: translational whirl at {:.1} krpm",
        bound_rpm / 1e3
    );
    assert!(bound_rpm > 38e3 && bound_rpm < 42e3, "{bound_rpm}");
    let p = predict(&RigModel::build(&cfg).unwrap(), PredictOptions::default()).unwrap();
    let cyl = forward_critical_rpm(&p, "cylindrical");
    println!(
        "model: forward cylindrical critical {:.1} krpm ({:+.1} % from the seed's 45 krpm)",
        cyl / 1e3,
        (cyl / 45e3 - 1.0) * 100.0
    );
    // the flexible shaft can only lower it
    assert!(
        cyl <= bound_rpm * 1.01,
        "{cyl} above the rigid-body bound {bound_rpm}"
    );
    assert!(model.supported.is_some());
}

#[test]
fn the_three_configs_share_one_rotor() {
    // the shaft and the active part are the same piece of steel in every config
    let [a, b, c] = [
        "etc-prototype.toml",
        "free-free.toml",
        "free-free-spacer.toml",
    ]
    .map(load);
    assert_eq!(a.shaft, b.shaft);
    assert_eq!(a.shaft, c.shaft);
    assert_eq!(a.active_part, b.active_part);
    assert_eq!(a.active_part, c.active_part);
    assert_eq!(a.sleeves, c.sleeves, "the spacer");
    assert_eq!(a.materials, c.materials);
}
