//! Speed of the embedded model on the prototype rig: building it (assembly and reduction),
//! free-free modes, a 121-speed Campbell diagram (whole decompositions, and followed branches
//! with their critical speeds), and a 500-speed unbalance response. Run: `cargo bench --bench
//! model`.

use criterion::{Criterion, criterion_group, criterion_main};
use spinrig::config::RigConfig;
use spinrig::fem::campbell::Campbell;
use spinrig::fem::modes::FreeFreeModes;
use spinrig::fem::response::UnbalanceResponse;
use spinrig::fem::supported::Fidelity;
use spinrig::rig::{Arrangement, RPM, RigModel};
use std::hint::black_box;
use std::path::Path;

fn prototype() -> RigConfig {
    RigConfig::parse(
        spinrig::config::DEFAULT_CONFIG,
        Path::new("etc-prototype.toml"),
    )
    .expect("embedded config")
}

fn speeds(top_rpm: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| top_rpm * RPM * i as f64 / (n - 1) as f64)
        .collect()
}

fn model(c: &mut Criterion) {
    let cfg = prototype();
    let m = RigModel::build(&cfg).expect("prototype model");
    let sr = m.supported.as_ref().expect("supported");
    let free = m.free_rotor();
    // the grid of `spinrig predict`: 121 speeds to the Campbell top speed (300 krpm)
    let campbell_speeds = speeds(cfg.campbell_max_speed_rpm(), cfg.analysis.campbell_speeds);
    let max_freq_hz = cfg.analysis.campbell_max_freq_hz;
    let unbalance_speeds = speeds(150e3, 500);
    let (_, loads) = m.unbalance(Arrangement::Couple).expect("unbalance");

    let mut g = c.benchmark_group("prototype");
    g.sample_size(20);
    g.bench_function("build model (assembly, reduction)", |b| {
        b.iter(|| RigModel::build(black_box(&cfg)))
    });
    g.bench_function("free-free modes", |b| {
        b.iter(|| FreeFreeModes::of(black_box(&free)))
    });
    // the full decomposition at every speed (the reference) and the followed branches that
    // `predict` and the run-up analysis use; per speed: the time / 121
    g.bench_function("campbell 121 speeds, full decomposition", |b| {
        b.iter(|| Campbell::sweep(sr, Fidelity::Reduced, black_box(&campbell_speeds)))
    });
    g.bench_function("campbell 121 speeds, followed branches", |b| {
        b.iter(|| {
            Campbell::sweep_tracked(
                sr,
                Fidelity::Reduced,
                black_box(&campbell_speeds),
                max_freq_hz,
            )
        })
    });
    g.bench_function("campbell 121 speeds followed + critical speeds", |b| {
        b.iter(|| {
            let camp = Campbell::sweep_tracked(
                sr,
                Fidelity::Reduced,
                black_box(&campbell_speeds),
                max_freq_hz,
            )
            .expect("sweep");
            camp.critical_speeds(sr).expect("critical speeds")
        })
    });
    g.bench_function("unbalance response 500 speeds", |b| {
        b.iter(|| {
            UnbalanceResponse::compute(sr, Fidelity::Reduced, black_box(&loads), &unbalance_speeds)
        })
    });
    g.finish();
}

criterion_group!(benches, model);
criterion_main!(benches);
