//! Recordings end to end: simulate, record, replay (every sample identical, indices gapless),
//! a file written with plain mcap + prost, SIGKILL and `recover`, damaged and foreign files.

use spinrig::config::RigConfig;
use spinrig::proto::SampleBlock;
use spinrig::record::Recorder;
use spinrig::source::mcap::{Item, McapReader};
use spinrig::source::sim::{SimOptions, Simulation};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod common;
use common::{replay_json as replay_ok, spinrig};

fn config(name: &str) -> (RigConfig, String) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("rig-configs")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    (RigConfig::parse(&text, &path).unwrap(), text)
}

fn blocks_of(path: &Path) -> Vec<SampleBlock> {
    McapReader::open(path)
        .unwrap()
        .filter_map(|i| match i.unwrap() {
            Item::Block(b) => Some(b),
            _ => None,
        })
        .collect()
}

fn record(sim: &mut Simulation, path: &Path) {
    let mut rec = Recorder::create(path, &sim.session()).unwrap();
    for b in sim.by_ref() {
        rec.write_block(&b).unwrap();
    }
    rec.finish().unwrap();
}

fn short_runup() -> (RigConfig, String) {
    let (_, text) = config("etc-prototype.toml");
    let text = spinrig::config::apply_overrides(
        &text,
        Path::new("etc-prototype.toml"),
        &["simulator.runup.profile=[{ramp_to_rpm=30000.0,rate_rad_s2=1000.0}]".into()],
    )
    .unwrap();
    (
        RigConfig::parse(&text, Path::new("etc-prototype.toml")).unwrap(),
        text,
    )
}

#[test]
fn simulate_record_replay_is_bit_identical_and_gapless() {
    let dir = tempfile::tempdir().unwrap();
    for (name, (cfg, text)) in [
        ("hammer", config("free-free.toml")),
        ("runup", short_runup()),
    ] {
        let options = SimOptions {
            seed: Some(42),
            ..Default::default()
        };
        let path = dir.path().join(format!("{name}.mcap"));
        record(&mut Simulation::new(&cfg, &text, &options).unwrap(), &path);
        let replayed = blocks_of(&path);
        let fresh: Vec<SampleBlock> = Simulation::new(&cfg, &text, &options).unwrap().collect();
        assert_eq!(replayed.len(), fresh.len(), "{name}: block count");
        let mut next: BTreeMap<String, u64> = BTreeMap::new();
        let mut samples = 0usize;
        for (a, b) in replayed.iter().zip(&fresh) {
            assert_eq!(a, b, "{name}: block differs");
            let expected = next.entry(a.channel.clone()).or_insert(0);
            assert_eq!(a.first_sample, *expected, "{name}: gap in {}", a.channel);
            *expected += a.samples.len() as u64;
            samples += a.samples.len();
        }
        assert_eq!(next.len(), 2, "{name}: two channels");
        println!(
            "{name}: {} blocks, {samples} samples identical after the round trip",
            replayed.len()
        );
        // the session metadata and the config attachment are there
        let mut meta = None;
        let mut attached = None;
        for item in McapReader::open(&path).unwrap() {
            match item.unwrap() {
                Item::Metadata { name, metadata } if name == "spinrig.session" => {
                    meta = Some(metadata)
                }
                Item::Attachment { name, data, .. } if name == "rig-config.toml" => {
                    attached = Some(data)
                }
                _ => {}
            }
        }
        let meta = meta.expect("spinrig.session metadata");
        assert_eq!(meta["test"], name);
        assert_eq!(meta["rig"], cfg.rig.name);
        if name == "hammer" {
            assert_eq!(meta["excitation_point_mm"], "0");
            assert_eq!(meta["response_point_mm"], "0");
        }
        assert_eq!(attached.as_deref(), Some(text.as_bytes()));
    }
}

#[test]
fn a_seed_repeats_and_another_seed_differs() {
    let (cfg, text) = config("free-free.toml");
    let run = |seed| -> Vec<SampleBlock> {
        Simulation::new(
            &cfg,
            &text,
            &SimOptions {
                seed: Some(seed),
                ..Default::default()
            },
        )
        .unwrap()
        .take(50)
        .collect()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

/// Message layout of `spinrig.v1.SampleBlock`, declared here so that this writer shares no code
/// with spinrig's recorder.
#[derive(Clone, PartialEq, prost::Message)]
struct ForeignBlock {
    #[prost(string, tag = "1")]
    channel: String,
    #[prost(string, tag = "2")]
    unit: String,
    #[prost(double, tag = "3")]
    sample_rate_hz: f64,
    #[prost(uint64, tag = "4")]
    first_sample: u64,
    #[prost(uint64, tag = "5")]
    t0_ns: u64,
    #[prost(float, repeated, tag = "6")]
    samples: Vec<f32>,
}

/// Writes a recording with the mcap crate and prost only, optionally with a foreign topic.
fn write_foreign(path: &Path, extra_topic: bool, daq_schema: &str) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(file)
        .unwrap();
    let schema = w
        .add_schema(daq_schema, "protobuf", spinrig::proto::FILE_DESCRIPTOR_SET)
        .unwrap();
    let ch = w
        .add_channel(schema, "/daq/accel", "protobuf", &BTreeMap::new())
        .unwrap();
    let cam = w
        .add_channel(0, "/camera/frames", "raw", &BTreeMap::new())
        .unwrap();
    for k in 0..10u64 {
        let block = ForeignBlock {
            channel: "accel".into(),
            unit: "m/s^2".into(),
            sample_rate_hz: 1000.0,
            first_sample: k * 100,
            t0_ns: 1_000_000_000 + k * 100_000_000,
            samples: (0..100).map(|i| (k * 100 + i) as f32).collect(),
        };
        let data = prost::Message::encode_to_vec(&block);
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: k as u32,
            log_time: block.t0_ns,
            publish_time: block.t0_ns,
        };
        w.write_to_known_channel(&header, &data).unwrap();
        if extra_topic {
            let header = mcap::records::MessageHeader {
                channel_id: cam,
                ..header
            };
            w.write_to_known_channel(&header, b"jpeg").unwrap();
        }
    }
    w.finish().unwrap();
}

#[test]
fn a_recording_written_with_plain_mcap_and_prost_replays() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("foreign.mcap");
    write_foreign(&path, true, "spinrig.v1.SampleBlock");
    let blocks = blocks_of(&path);
    assert_eq!(blocks.len(), 10);
    let all: Vec<f32> = blocks
        .iter()
        .flat_map(|b| b.samples.iter().copied())
        .collect();
    assert_eq!(all, (0..1000).map(|i| i as f32).collect::<Vec<_>>());
    let v = replay_ok(&path);
    assert_eq!(v["channels"]["accel"]["samples"], 1000);
    assert_eq!(v["channels"]["accel"]["gaps"].as_array().unwrap().len(), 0);
    // the camera topic is not ours: skipped and reported, not an error
    assert_eq!(v["skipped_topics"]["/camera/frames"], 10);
    assert_eq!(v["complete"], true);
}

#[test]
fn the_committed_python_fixture_replays() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/python-writer.mcap");
    let blocks = blocks_of(&path);
    assert_eq!(
        blocks.len(),
        4,
        "written by tests/fixtures/write_python_fixture.py"
    );
    for (k, b) in blocks.iter().enumerate() {
        assert_eq!(b.channel, "hammer");
        assert_eq!(b.first_sample, 256 * k as u64);
        assert_eq!(b.samples.len(), 256);
        // samples[i] = sin(2 pi 50 i / 51200) for the global index i, as float32
        for (i, &x) in b.samples.iter().enumerate() {
            let n = (256 * k + i) as f64;
            let want = (2.0 * std::f64::consts::PI * 50.0 * n / 51200.0).sin() as f32;
            assert!((x - want).abs() <= 1e-6, "{x} vs {want}");
        }
    }
}

#[test]
fn a_daq_topic_with_another_schema_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wrong.mcap");
    write_foreign(&path, false, "other.v1.Thing");
    let out = spinrig().arg("replay").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/daq/accel") && err.contains("spinrig.v1.SampleBlock"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn truncated_corrupted_and_foreign_files_fail_clearly_without_panics() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    let status = spinrig()
        .args(["simulate", "--config"])
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/free-free.toml"))
        .arg("-o")
        .arg(&good)
        .status()
        .unwrap();
    assert!(status.success());
    let bytes = std::fs::read(&good).unwrap();
    let whole: u64 = McapReader::open(&good)
        .unwrap()
        .filter(|i| matches!(i, Ok(Item::Block(_))))
        .count() as u64;

    // truncated in the middle: every complete chunk is read, then the loss is reported
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = spinrig()
        .args(["replay", "--json"])
        .arg(&cut)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cut.mcap") && err.contains("damaged"), "{err}");
    assert!(err.contains("recover"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let read = v["channels"]["accel"]["blocks"].as_u64().unwrap() * 2;
    assert!(read > 0 && read < whole, "read {read} of {whole} blocks");
    println!("truncated at half: {read} of {whole} blocks read");

    // a flipped byte inside a chunk: that chunk fails its CRC; the ones before it are read
    let flipped = dir.path().join("flipped.mcap");
    let mut b2 = bytes.clone();
    let at = b2.len() * 2 / 3;
    b2[at] ^= 0xFF;
    std::fs::write(&flipped, &b2).unwrap();
    let out = spinrig()
        .args(["replay", "--json"])
        .arg(&flipped)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let d = &v["damage"];
    assert!(d["messages_lost"].as_u64().unwrap() > 0, "{d}");
    println!("flipped byte: {}", d["explanation"]);

    // not an MCAP file at all, and a missing file
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"this is not a recording\n").unwrap();
    for f in [junk, dir.path().join("missing.mcap")] {
        let out = spinrig().arg("replay").arg(&f).output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&*f.file_name().unwrap().to_string_lossy()),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn sigkill_loses_at_most_the_last_second_and_recover_reads_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let started = std::time::Instant::now();
    let mut child = spinrig()
        .args(["simulate", "--realtime", "--hits", "40", "--config"])
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/free-free.toml"))
        .arg("-o")
        .arg(&path)
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(3500));
    child.kill().unwrap(); // SIGKILL
    let elapsed_s = started.elapsed().as_secs_f64();
    child.wait().unwrap();
    // the recording under way streams into its partial file, renamed into place only once
    // whole: the killed one is there, and nothing took the destination's place
    assert!(!path.exists());
    let path = dir.path().join("killed.mcap.partial");

    let out = spinrig().arg("replay").arg(&path).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "a killed recording is incomplete"
    );

    let fixed = dir.path().join("fixed.mcap");
    common::run_ok(&[
        "recover".as_ref(),
        "--json".as_ref(),
        path.as_os_str(),
        fixed.as_os_str(),
    ]);
    let v = replay_ok(&fixed);
    assert_eq!(v["complete"], true);
    assert_eq!(v["config_attached"], true);
    assert_eq!(v["session"]["test"], "hammer");
    let kept_s = v["channels"]["accel"]["duration_s"].as_f64().unwrap();
    assert_eq!(v["channels"]["accel"]["gaps"].as_array().unwrap().len(), 0);
    // the process ran `elapsed_s` (start-up included, so this overstates the loss)
    let lost_s = elapsed_s - kept_s;
    println!("killed after {elapsed_s:.3} s; {kept_s:.3} s recovered; at most {lost_s:.3} s lost");
    assert!(lost_s <= 1.25, "lost up to {lost_s:.3} s");
}

#[test]
fn the_committed_recordings_replay_whole_and_gapless() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let mut total = 0u64;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        total += std::fs::metadata(&path).unwrap().len();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext != "mcap" && ext != "log" {
            continue;
        }
        let v = replay_ok(&path);
        assert_eq!(v["complete"], true, "{}", path.display());
        let channels = v["channels"].as_object().unwrap();
        assert_eq!(channels.len(), 2, "{}", path.display());
        for (name, t) in channels {
            assert!(t["samples"].as_u64().unwrap() > 10_000, "{name}");
            assert_eq!(
                t["gaps"].as_array().unwrap().len(),
                0,
                "{}: {name}",
                path.display()
            );
        }
        if ext == "mcap" {
            assert_eq!(v["config_attached"], true);
            assert!(["hammer", "runup"].contains(&v["session"]["test"].as_str().unwrap()));
        }
    }
    assert!(total < 10_000_000, "recordings/ holds {total} bytes");
}

#[test]
fn chunks_are_written_at_the_fast_level() {
    // the recorder's level goes through mcap's u32 to zstd's i32: this holds that it arrives
    // negative, where zstd stores the literals of noise-like samples as they are
    let dir = tempfile::tempdir().unwrap();
    let (cfg, text) = short_runup();
    let options = SimOptions {
        seed: Some(7),
        ..Default::default()
    };
    let path = dir.path().join("runup.mcap");
    record(&mut Simulation::new(&cfg, &text, &options).unwrap(), &path);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let (compressed, plain) = summary
        .chunk_indexes
        .iter()
        .fold((0u64, 0u64), |(c, p), i| {
            (c + i.compressed_size, p + i.uncompressed_size)
        });
    let file_ratio = compressed as f64 / plain as f64;
    // the same samples at the fast level and at zstd's default level 3
    let words: Vec<u8> = Simulation::new(&cfg, &text, &options)
        .unwrap()
        .flat_map(|b| b.samples)
        .flat_map(f32::to_le_bytes)
        .collect();
    let ratio =
        |level| zstd::bulk::compress(&words, level).unwrap().len() as f64 / words.len() as f64;
    let (fast, default) = (ratio(spinrig::record::ZSTD_LEVEL), ratio(3));
    println!(
        "chunks {file_ratio:.3} of their data; the samples alone: {fast:.3} fast, {default:.3} at level 3"
    );
    assert!(default < fast - 0.03, "the samples tell the levels apart");
    assert!(
        file_ratio > fast - 0.02,
        "chunks at {file_ratio:.3}, fast level {fast:.3}"
    );
}
