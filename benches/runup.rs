//! Run-up processing in multiples of real time: a 60 krpm run-up recording (314 rad/s^2 from
//! standstill, a 0.5 s hold: 20.5 s) of three 51.2 kHz channels (tacho and two case
//! accelerometers) read from its MCAP file and processed as `spinrig replay` does: decode,
//! speed, waterfall, 1X/2X orders of both accelerometers, critical speeds against the model,
//! unbalance fit, alarms. The model's set-up (Campbell diagram, unit unbalance responses, once
//! per session) is measured apart. Target: 1000x real time on one core.

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use spinrig::analysis::RunupAnalysis;
use spinrig::config::RigConfig;
use spinrig::record::Recorder;
use spinrig::rig::RigModel;
use spinrig::source::mcap::{Item, McapReader};
use spinrig::source::sim::{SimOptions, Simulation};
use std::hint::black_box;
use std::path::Path;

const SECOND_ACCEL: &str = r#"
[[channels]]
name = "accel_b"
role = "response"
unit = "m/s^2"
range = 490.0
noise_rms = 0.02
"#;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml");
    let text = std::fs::read_to_string(&path).expect("config");
    let overrides = [
        "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]"
            .to_string(),
    ];
    let text = spinrig::config::apply_overrides(&text, &path, &overrides).expect("overrides")
        + SECOND_ACCEL;
    let cfg = RigConfig::parse(&text, &path).expect("valid config");
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("runup.mcap");
    let sim = Simulation::new(&cfg, &text, &SimOptions::default()).expect("simulation");
    let duration_s = sim.duration_s();
    let mut rec = Recorder::create(&file, &sim.session()).expect("recorder");
    let mut samples = 0u64;
    let mut channels = std::collections::BTreeSet::new();
    for b in sim {
        samples += b.samples.len() as u64;
        channels.insert(b.channel.clone());
        rec.write_block(&b).expect("write");
    }
    rec.finish().expect("finish");
    let bytes = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
    println!(
        "recording: {duration_s:.2} s of {} channels ({channels:?}) at {} Hz, {samples} samples, {:.1} MB",
        channels.len(),
        cfg.daq.sample_rate_hz,
        bytes as f64 / 1e6
    );
    let mut g = c.benchmark_group("runup");
    g.sample_size(10);
    g.throughput(Throughput::Elements(samples));
    // the model's build and what the analysis computes of it, as a process pays them once
    let set_up = || RunupAnalysis::new(&RigModel::build(&cfg).expect("model")).expect("analysis");
    g.bench_function("set-up: model prediction for the analysis", |b| {
        b.iter(|| black_box(set_up()))
    });
    g.bench_function("decode + process 20.5 s of 3 channels at 51.2 kHz", |b| {
        b.iter_batched(
            set_up,
            |mut a| {
                let mut out = Vec::new();
                let reader = McapReader::open(&file).expect("open");
                for item in reader {
                    if let Ok(Item::Block(block)) = item {
                        a.push(&block, &mut out);
                        out.clear();
                    }
                }
                black_box(a.finish(&mut out))
            },
            BatchSize::PerIteration,
        )
    });
    g.bench_function("decode only", |b| {
        b.iter(|| {
            let mut n = 0usize;
            for item in McapReader::open(&file).expect("open") {
                if let Ok(Item::Block(block)) = item {
                    n += block.samples.len();
                }
            }
            black_box(n)
        })
    });
    g.finish();
    println!("real time: {duration_s:.2} s; divide it by the time per iteration for the multiple");
}

criterion_group!(benches, bench);
criterion_main!(benches);
