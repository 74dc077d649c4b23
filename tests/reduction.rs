//! The reduced-order model against the full model on the prototype: every natural frequency
//! below 10 kHz at speeds up to 250 krpm, every critical speed below 250 krpm, and the
//! unbalance response, each within 0.1 %.

use spinrig::config::RigConfig;
use spinrig::fem::campbell::Campbell;
use spinrig::fem::eigen::C64;
use spinrig::fem::response::UnbalanceResponse;
use spinrig::fem::supported::Fidelity;
use spinrig::fem::system::LinearSystem;
use spinrig::rig::{Arrangement, RPM, RigModel};
use std::path::Path;

const TOLERANCE: f64 = 1e-3;
const BAND_HZ: f64 = 10_000.0;

fn prototype() -> RigModel {
    let cfg = RigConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml"),
    )
    .unwrap();
    RigModel::build(&cfg).unwrap()
}

/// Whirl poles (not mount relaxations) with |frequency| below the band.
fn band_poles(sys: &LinearSystem, speed_rad_s: f64) -> Vec<C64> {
    sys.eigenmodes(speed_rad_s)
        .unwrap()
        .into_iter()
        .map(|m| m.eigenvalue)
        .filter(|s| s.im.abs() <= 2.0 * std::f64::consts::PI * BAND_HZ && -s.re / s.norm() < 0.9)
        .collect()
}

#[test]
fn reduced_model_matches_the_full_one() {
    let model = prototype();
    let sr = model.supported.as_ref().unwrap();
    println!(
        "full: {} DOFs, {} states; reduced: {} DOFs, {} states",
        sr.full.dof_count(),
        sr.full.state_dim(),
        sr.reduced.dof_count(),
        sr.reduced.state_dim()
    );

    // natural frequencies in the band at speeds across the Campbell range
    let mut worst: f64 = 0.0;
    for rpm in [0.0, 50e3, 100e3, 150e3, 200e3, 250e3] {
        let w = rpm * RPM;
        let full = band_poles(&sr.full, w);
        let reduced = band_poles(&sr.reduced, w);
        assert_eq!(
            full.len(),
            reduced.len(),
            "same number of whirl poles below 10 kHz at {rpm} rpm"
        );
        for f in &full {
            let nearest = reduced
                .iter()
                .min_by(|a, b| (*a - f).norm().total_cmp(&(*b - f).norm()))
                .unwrap();
            let err = (nearest.im / f.im - 1.0).abs();
            worst = worst.max(err);
            assert!(err < TOLERANCE, "{rpm} rpm: reduced {nearest} vs full {f}");
        }
    }
    println!("natural frequencies below 10 kHz, 0-250 krpm: worst relative error {worst:.2e}");

    // critical speeds: each reduced one against the full model's root of Im(s) = +-Omega,
    // found by a secant step on full eigen-solves started from the reduced value
    let speeds: Vec<f64> = (0..=100).map(|i| 250e3 * RPM * i as f64 / 100.0).collect();
    let camp = Campbell::sweep(sr, Fidelity::Reduced, &speeds).unwrap();
    let crit = camp.critical_speeds(sr).unwrap();
    assert!(!crit.is_empty());
    for c in &crit {
        let sign = if c.whirl == spinrig::fem::campbell::Whirl::Forward {
            1.0
        } else {
            -1.0
        };
        let g = |w: f64| {
            let pole = sr
                .full
                .eigenmodes(w)
                .unwrap()
                .into_iter()
                .map(|m| m.eigenvalue_elastic)
                .min_by(|a, b| {
                    (a - c.eigenvalue)
                        .norm()
                        .total_cmp(&(b - c.eigenvalue).norm())
                })
                .unwrap();
            sign * pole.im - w
        };
        let (w0, w1) = (c.speed_rad_s, c.speed_rad_s * 1.001);
        let (g0, g1) = (g(w0), g(w1));
        let full = w0 - g0 * (w1 - w0) / (g1 - g0);
        let err = (c.speed_rad_s / full - 1.0).abs();
        println!(
            "critical {:>9.1} rpm {} {}: full model {:.1} rpm, relative difference {err:.2e}",
            c.speed_rpm(),
            c.whirl,
            c.kind,
            full / RPM
        );
        assert!(err < TOLERANCE);
    }

    // unbalance response
    let (_, loads) = model.unbalance(Arrangement::Couple).unwrap();
    let speeds: Vec<f64> = (1..=10).map(|i| 15e3 * RPM * i as f64).collect();
    let red = UnbalanceResponse::compute(sr, Fidelity::Reduced, &loads, &speeds).unwrap();
    let full = UnbalanceResponse::compute(sr, Fidelity::Full, &loads, &speeds).unwrap();
    for (k, (r, f)) in red
        .shaft_displacement_m
        .iter()
        .zip(&full.shaft_displacement_m)
        .enumerate()
    {
        let peak = f.iter().map(|u| u.norm()).fold(0.0, f64::max);
        let diff = r
            .iter()
            .zip(f)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(
            diff < TOLERANCE * peak,
            "unbalance response at {} rpm: {diff} vs peak {peak}",
            speeds[k] / RPM
        );
    }
}
