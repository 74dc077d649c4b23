//! Latency of the online hammer comparison: from the block that completes a hit's record to
//! the updated verdict (hit checks, windows, spectra, coherence rule, modal fit, comparison
//! with the model). Target: under 10 ms.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use spinrig::analysis::HammerAnalysis;
use spinrig::config::RigConfig;
use spinrig::proto::SampleBlock;
use spinrig::rig::RigModel;
use spinrig::source::sim::{SimOptions, Simulation};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/free-free.toml");
    let text = std::fs::read_to_string(&path).expect("config");
    let cfg = RigConfig::parse(&text, &path).expect("valid config");
    let options = SimOptions {
        hits: Some(6),
        ..Default::default()
    };
    let blocks: Vec<SampleBlock> = Simulation::new(&cfg, &text, &options)
        .expect("simulation")
        .collect();
    let rig = RigModel::build(&cfg).expect("model");
    let new = || HammerAnalysis::new(&rig, 0.0, 0.0).expect("analysis");
    // the block that completes the sixth hit's record
    let mut a = new();
    let mut done = 0;
    let mut last = 0;
    for (i, b) in blocks.iter().enumerate() {
        done += a.push(b).len();
        if done == 6 {
            last = i;
            break;
        }
    }
    let mut g = c.benchmark_group("hammer");
    g.bench_function("sixth hit: record complete -> updated comparison", |bch| {
        bch.iter_batched(
            || {
                let mut a = new();
                for b in &blocks[..last] {
                    a.push(b);
                }
                a
            },
            |mut a| {
                let reports = a.push(&blocks[last]);
                black_box((reports, a.results()))
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
