//! Recording throughput: decoding a recording on replay (samples per second) and the recorder
//! writing 64 channels of 51.2 kHz noise (the worst case for compression) to a real file.
//! Sustained channels at 51.2 kHz = recorder throughput / 51 200.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use spinrig::proto::SampleBlock;
use spinrig::record::Recorder;
use spinrig::rng::Rng;
use spinrig::session::{Session, TestKind};
use spinrig::source::mcap::{Item, McapReader};
use std::hint::black_box;

const FS: f64 = 51_200.0;
const BLOCK: usize = 1024;

fn session() -> Session {
    Session {
        test: TestKind::Runup,
        rig: "bench".into(),
        excitation_point_mm: None,
        response_point_mm: None,
        source: "bench".into(),
        start_ns: 0,
        config_toml: String::new(),
        extra: Default::default(),
    }
}

/// One second of `channels` channels of white noise, in blocks.
fn noise_blocks(channels: usize) -> Vec<SampleBlock> {
    let mut rng = Rng::new(1);
    let per_channel = (FS as usize).div_ceil(BLOCK);
    let mut v = Vec::new();
    for k in 0..per_channel {
        for c in 0..channels {
            v.push(SampleBlock {
                channel: format!("ch{c:02}"),
                unit: "m/s^2".into(),
                sample_rate_hz: FS,
                first_sample: (k * BLOCK) as u64,
                t0_ns: (k as f64 * BLOCK as f64 / FS * 1e9) as u64,
                samples: (0..BLOCK).map(|_| rng.normal() as f32).collect(),
            });
        }
    }
    v
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let channels = 64;
    let blocks = noise_blocks(channels);
    let samples: u64 = blocks.iter().map(|b| b.samples.len() as u64).sum();
    let path = dir.path().join("bench.mcap");
    let mut g = c.benchmark_group("recording");
    g.sample_size(10);
    g.throughput(Throughput::Elements(samples));
    g.bench_function("record 64 channels x 1 s at 51.2 kHz", |b| {
        b.iter(|| {
            let mut rec = Recorder::create(&path, &session()).expect("create");
            for block in &blocks {
                rec.write_block(block).expect("write");
            }
            black_box(rec.finish().expect("finish"));
        })
    });
    g.bench_function("replay decode of the same file", |b| {
        b.iter(|| {
            let mut n = 0usize;
            for item in McapReader::open(&path).expect("open") {
                if let Ok(Item::Block(block)) = item {
                    n += block.samples.len();
                }
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
