//! The balancing procedure's cost: `spinrig balance` of a reference run-up and two trial
//! runs (20.5 s each to 60 krpm, tacho and case accelerometer at 51.2 kHz), whole (each run
//! read and analysed as `replay` does, then both methods and the coefficients against the
//! model). Per run-up: a third of it.

use criterion::{Criterion, criterion_group, criterion_main};
use spinrig::balance::runs::{BalanceOptions, MassOnRotor, TrialMassArg, balance, masses_override};
use spinrig::config::RigConfig;
use spinrig::record::Recorder;
use spinrig::source::sim::{SimOptions, Simulation};
use std::hint::black_box;
use std::path::PathBuf;

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml");
    let base = std::fs::read_to_string(&path).expect("config");
    let ramp = "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]";
    let rotor = "simulator.runup.unbalance={grade_mm_s=40.0,angle_seed=7}";
    let mut runs = Vec::new();
    for (seed, trial) in [(1, None), (2, Some("1:25@0")), (3, Some("2:25@90"))] {
        let mut sets = vec![ramp.to_string(), rotor.to_string()];
        if let Some(t) = trial {
            let t: TrialMassArg = t.parse().expect("trial mass");
            sets.push(masses_override(&[MassOnRotor::trial(&t)]));
        }
        let text = spinrig::config::apply_overrides(&base, &path, &sets).expect("overrides");
        let cfg = RigConfig::parse(&text, &path).expect("config");
        let options = SimOptions {
            seed: Some(seed),
            ..Default::default()
        };
        let sim = Simulation::new(&cfg, &text, &options).expect("simulation");
        let out = dir.path().join(format!("run{seed}.mcap"));
        let mut rec = Recorder::create(&out, &sim.session()).expect("recorder");
        for b in sim {
            rec.write_block(&b).expect("write");
        }
        rec.finish().expect("finish");
        runs.push(out);
    }
    let options = BalanceOptions {
        runs: runs.clone(),
        ..Default::default()
    };
    let mut g = c.benchmark_group("balance");
    g.sample_size(10);
    g.bench_function("three 20.5 s run-ups, both methods", |b| {
        b.iter(|| black_box(balance(&options).expect("balance")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
