//! Mutation fuzzing on the stable toolchain, without coverage feedback: each target takes its
//! committed seeds (`tests/fuzz/<target>/`), mutates them (bit flips, byte runs, boundary
//! integers, splices of two seeds, cuts, insertions), and feeds every mutant to the code that
//! reads that kind of input in the product. A panic is a failure, as is one input that takes
//! longer than `HANG_S` (a watchdog aborts the run and leaves the input in
//! `target/fuzz-hang-<target>.bin`); a failing input is written to
//! `target/fuzz-crash-<target>.bin`.
//!
//! Each target runs `SPINRIG_FUZZ_S` seconds (default 5, what CI runs):
//! `SPINRIG_FUZZ_S=600 cargo test --release --test fuzz -- --nocapture --test-threads 1`.
//! Targets: the MCAP reader path (records, chunks, blocks and their checks, the prelude and
//! the summary, on a file), the fast `SampleBlock` decoder (equal to prost's), the candump
//! parser with the frame decoder, and the config loader with the model it builds.

use spinrig::config::RigConfig;
use spinrig::pipeline::checks::BlockChecks;
use spinrig::proto::SampleBlock;
use spinrig::source::mcap::{Item, McapReader};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One input that takes longer than this is a hang.
const HANG_S: u64 = 20;
/// Largest mutant (bigger inputs only cost time).
const MAX_LEN: usize = 4 << 20;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn seeds(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|d| d.map(|e| e.expect("entry").path()).collect())
        .unwrap_or_default();
    files.sort();
    let v: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(f).expect("seed"))
        .collect();
    assert!(!v.is_empty(), "no seeds in {}", dir.display());
    v
}

/// A mutant of one seed (or two spliced), with 1 to 8 mutations.
fn mutate(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    let mut v = seeds[rng.below(seeds.len())].clone();
    for _ in 0..1 + rng.below(8) {
        let n = v.len();
        match rng.below(9) {
            0 if n > 0 => {
                let i = rng.below(n);
                v[i] ^= 1 << rng.below(8);
            }
            1 if n > 0 => {
                let i = rng.below(n);
                v[i] = rng.next() as u8;
            }
            2 if n > 8 => {
                // a boundary integer over 1, 2, 4 or 8 bytes
                let w = [1, 2, 4, 8][rng.below(4)];
                let i = rng.below(n - w);
                let x: u64 = [0, 1, u64::MAX, 0x7f, 0x80, 0xff, 0x7fff_ffff, 1 << 40][rng.below(8)];
                v[i..i + w].copy_from_slice(&x.to_le_bytes()[..w]);
            }
            3 if n > 0 => {
                let i = rng.below(n);
                let k = 1 + rng.below((n - i).min(64));
                v.drain(i..i + k);
            }
            4 => {
                let i = rng.below(n + 1);
                let k = 1 + rng.below(64);
                let bytes: Vec<u8> = (0..k).map(|_| rng.next() as u8).collect();
                v.splice(i..i, bytes);
            }
            5 if n > 0 => {
                // a copy of a run elsewhere
                let (a, b) = (rng.below(n), rng.below(n));
                let k = 1 + rng.below((n - a).min(256));
                let run = v[a..a + k].to_vec();
                v.splice(b..b, run);
            }
            6 if n > 0 => v.truncate(rng.below(n)),
            7 => {
                // a splice with another seed
                let other = &seeds[rng.below(seeds.len())];
                if !other.is_empty() && n > 0 {
                    let (a, b) = (rng.below(n), rng.below(other.len()));
                    v.truncate(a);
                    v.extend_from_slice(&other[b..]);
                }
            }
            _ if n > 0 => {
                let i = rng.below(n);
                let k = 1 + rng.below((n - i).min(32));
                let b = [0u8, 0xff][rng.below(2)];
                v[i..i + k].fill(b);
            }
            _ => {}
        }
    }
    v.truncate(MAX_LEN);
    v
}

/// Runs `target` on mutants of its seeds for the configured time; the number of executions.
fn fuzz(name: &str, target: impl Fn(&[u8])) -> u64 {
    let budget_s: f64 = std::env::var("SPINRIG_FUZZ_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let seeds = seeds(name);
    let out_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target");
    // the watchdog: an input that takes too long aborts the run, leaving it on disk
    let current: Arc<Mutex<Vec<u8>>> = Arc::default();
    let started_ms = Arc::new(AtomicU64::new(u64::MAX));
    let epoch = Instant::now();
    {
        let (current, started_ms) = (current.clone(), started_ms.clone());
        let hang_file = out_dir.join(format!("fuzz-hang-{name}.bin"));
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(500));
                let s = started_ms.load(Ordering::Relaxed);
                if s != u64::MAX
                    && epoch.elapsed().as_millis() as u64 > s + HANG_S * 1000
                    && let Ok(input) = current.lock()
                {
                    let _ = std::fs::write(&hang_file, &*input);
                    eprintln!("HANG: {} ({} bytes)", hang_file.display(), input.len());
                    std::process::abort();
                }
            }
        });
    }
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ name.len() as u64);
    let mut execs = 0u64;
    let mut slowest_s = 0f64;
    // the seeds themselves first
    let mut queue: Vec<Vec<u8>> = seeds.clone();
    while epoch.elapsed().as_secs_f64() < budget_s || !queue.is_empty() {
        let input = queue.pop().unwrap_or_else(|| mutate(&mut rng, &seeds));
        if let Ok(mut c) = current.lock() {
            c.clone_from(&input);
        }
        let t = Instant::now();
        started_ms.store(epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| target(&input)));
        started_ms.store(u64::MAX, Ordering::Relaxed);
        slowest_s = slowest_s.max(t.elapsed().as_secs_f64());
        execs += 1;
        if result.is_err() {
            let file = out_dir.join(format!("fuzz-crash-{name}.bin"));
            let _ = std::fs::write(&file, &input);
            panic!("{name}: a panic on input {} (exec {execs})", file.display());
        }
    }
    println!(
        "fuzz {name}: {execs} executions in {:.0} s, slowest {slowest_s:.3} s, 0 crashes, 0 hangs",
        epoch.elapsed().as_secs_f64()
    );
    execs
}

/// A temp file for the targets that read a path.
fn scratch(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("spinrig-fuzz-{}-{name}", std::process::id()))
}

#[test]
fn fuzz_mcap_reader() {
    let path = scratch("input.mcap");
    fuzz("mcap", |bytes| {
        std::fs::write(&path, bytes).expect("scratch file");
        // what `replay` reads before and after the stream
        let _ = spinrig::source::mcap::prelude(&path);
        let _ = spinrig::source::mcap::summary_stats(&path);
        let Ok(reader) = McapReader::open(&path) else {
            return;
        };
        let mut checks = BlockChecks::default();
        let mut events = Vec::new();
        let mut tallies = spinrig::signal::Tallies::default();
        for item in reader {
            match item {
                Ok(Item::Block(b)) => {
                    if let Ok(v) = checks.check(&b, &mut events)
                        && let Some(used) = v.apply(&b)
                    {
                        tallies.entry(used.channel.clone()).or_default().add(&used);
                    }
                    events.clear();
                }
                Ok(Item::Metadata { metadata, .. }) => {
                    let _ = spinrig::session::Session::from_metadata(&metadata, "");
                }
                Ok(_) => {}
                Err(e) => {
                    let _ = e.to_string();
                    break;
                }
            }
        }
    });
    let _ = std::fs::remove_file(&path);
}

#[test]
fn fuzz_sample_block_decoder_agrees_with_prost() {
    fuzz("sample_block", |bytes| {
        let fast = spinrig::proto::decode_sample_block(bytes);
        let prost = <SampleBlock as prost::Message>::decode(bytes);
        match (&fast, &prost) {
            (Ok(a), Ok(b)) => {
                let same = a.channel == b.channel
                    && a.unit == b.unit
                    && a.sample_rate_hz.to_bits() == b.sample_rate_hz.to_bits()
                    && a.first_sample == b.first_sample
                    && a.t0_ns == b.t0_ns
                    && a.samples.len() == b.samples.len()
                    && a.samples
                        .iter()
                        .zip(&b.samples)
                        .all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "the fast decoder gave {a:?}, prost {b:?}");
            }
            (Err(_), Err(_)) => {}
            _ => panic!("the fast decoder gave {fast:?}, prost {prost:?}"),
        }
    });
}

#[test]
fn fuzz_candump_parser_and_frame_decoder() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml"),
    )
    .expect("config");
    let config = RigConfig::parse(&text, Path::new("etc-prototype.toml")).expect("config");
    fuzz("candump", |bytes| {
        let reader =
            spinrig::source::can::CandumpReader::new(std::io::Cursor::new(bytes), Path::new("x"));
        let mut decoder = spinrig::source::can::FrameDecoder::new(&config);
        let mut out = Vec::new();
        let mut checks = BlockChecks::default();
        let mut events = Vec::new();
        for frame in reader {
            let Ok(frame) = frame else { break };
            decoder.push(&frame, &mut out);
            for d in out.drain(..) {
                if let spinrig::source::can::Decoded::Block(b) = d {
                    let _ = checks.check(&b, &mut events);
                }
            }
        }
        decoder.finish(&mut out);
    });
}

#[test]
fn fuzz_config_loader_and_model() {
    fuzz("config", |bytes| {
        let text = String::from_utf8_lossy(bytes);
        if let Ok(config) = RigConfig::parse(&text, Path::new("fuzz.toml")) {
            // the model a config that loads builds: where sizes become allocations
            let _ = spinrig::rig::RigModel::build(&config);
        }
    });
}
