//! Damaged data as a real DAQ or another writer gives it, written into copies of the committed
//! recordings: non-finite samples, blocks that contradict their channel or repeat, a flipped
//! byte in one chunk. Each must be reported where it is and never reach a result, an export
//! or a check.

use spinrig::proto::SampleBlock;
use spinrig::record::Recorder;
use spinrig::session::{CONFIG_ATTACHMENT, SESSION_METADATA};
use spinrig::source::mcap::{Item, McapReader, prelude};
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{replay_json, spinrig};

fn recording(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
}

/// Copies `src` to `dst` with every block passed through `f` (block index, block), written
/// as it comes back, each on its channel's topic: the session record and the config as in
/// `src`.
fn rewrite(src: &Path, dst: &Path, mut f: impl FnMut(usize, SampleBlock) -> Vec<SampleBlock>) {
    rewrite_on(src, dst, |i, b| {
        f(i, b)
            .into_iter()
            .map(|b| (format!("/daq/{}", b.channel), b))
            .collect()
    })
}

/// `rewrite` with the topic of each block given by `f`.
fn rewrite_on(
    src: &Path,
    dst: &Path,
    mut f: impl FnMut(usize, SampleBlock) -> Vec<(String, SampleBlock)>,
) {
    let head = prelude(src);
    let meta = head.metadata[SESSION_METADATA].clone();
    let config = String::from_utf8(head.attachments[CONFIG_ATTACHMENT].clone()).unwrap();
    let start_ns = meta["start_ns"].parse().unwrap();
    let mut rec = Recorder::create_with(dst, meta, &config, start_ns).unwrap();
    let mut i = 0;
    for item in McapReader::open(src).unwrap() {
        if let Item::Block(b) = item.unwrap() {
            for (topic, out) in f(i, b) {
                // `write`, not `write_block`: the recorder refuses some of these blocks itself
                rec.write(&topic, &out, out.t0_ns).unwrap();
            }
            i += 1;
        }
    }
    rec.finish().unwrap();
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    spinrig().args(args).output().unwrap()
}

/// Every number in a JSON tree (NaN and infinity come out of serde_json as `null`).
fn nulls_in(v: &serde_json::Value) -> usize {
    match v {
        serde_json::Value::Null => 1,
        serde_json::Value::Array(a) => a.iter().map(nulls_in).sum(),
        serde_json::Value::Object(o) => o.values().map(nulls_in).sum(),
        _ => 0,
    }
}

#[test]
fn one_nan_in_an_accepted_hit_rejects_that_hit_and_reaches_no_result_or_export() {
    let dir = tempfile::tempdir().unwrap();
    let src = recording("hammer-collocated.mcap");
    let before = replay_json(&src);
    let hit = before["hits"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["accepted"] == true)
        .unwrap()
        .clone();
    let at = hit["trigger_sample"].as_u64().unwrap() + 100;
    let bad = dir.path().join("nan-in-hit.mcap");
    rewrite(&src, &bad, |_, mut b| {
        let n = b.samples.len() as u64;
        if b.channel == "accel" && (b.first_sample..b.first_sample + n).contains(&at) {
            b.samples[(at - b.first_sample) as usize] = f32::NAN;
        }
        vec![b]
    });
    let r = replay_json(&bad);
    assert_eq!(r["channels"]["accel"]["non_finite_samples"], 1);
    assert_eq!(r["ingest_events"]["non_finite_samples"], 1);
    assert_eq!(r["ingest_notes"][0]["channel"], "accel");
    let rate = r["channels"]["accel"]["sample_rate_hz"].as_f64().unwrap();
    let t = r["ingest_notes"][0]["time_s"].as_f64().unwrap();
    assert!((t - at as f64 / rate).abs() < 1e-6, "noted at {t} s");
    let same = r["hits"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["trigger_sample"] == hit["trigger_sample"])
        .unwrap();
    assert_eq!(same["accepted"], false);
    assert!(same["reason"].as_str().unwrap().contains("NaN"), "{same}");
    assert_eq!(nulls_in(&r["frf"]), 0, "the FRF holds no NaN");
    assert_eq!(
        r["frf"]["hits_averaged"].as_u64().unwrap() + 1,
        before["frf"]["hits_averaged"].as_u64().unwrap()
    );

    let out = run(&["accept".as_ref(), bad.as_os_str()]);
    let table = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{table}");
    assert!(table.contains("ACCEPTED"), "{table}");

    let csv = dir.path().join("csv");
    let out = run(&[
        "export".as_ref(),
        bad.as_os_str(),
        "--csv".as_ref(),
        csv.as_os_str(),
        "--uff".as_ref(),
        dir.path().join("frf.uff").as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in std::fs::read_dir(&csv)
        .unwrap()
        .map(|e| e.unwrap().path())
        .chain([dir.path().join("frf.uff")])
    {
        // no value is NaN or infinite (a rejection's reason may say "NaN" in words)
        let not_finite = |v: &str| {
            ["nan", "inf", "-inf", "+inf", "infinity"].contains(&v.trim().to_lowercase().as_str())
        };
        let bad = match f.extension().is_some_and(|e| e == "csv") {
            true => {
                let mut r = csv::Reader::from_path(&f).unwrap();
                let reason = r.headers().unwrap().iter().position(|h| h == "reason");
                r.records()
                    .map(|rec| {
                        let rec = rec.unwrap();
                        rec.iter()
                            .enumerate()
                            .filter(|(i, v)| Some(*i) != reason && not_finite(v))
                            .count()
                    })
                    .sum::<usize>()
            }
            false => std::fs::read_to_string(&f)
                .unwrap()
                .split_whitespace()
                .filter(|v| not_finite(v))
                .count(),
        };
        assert_eq!(bad, 0, "{}", f.display());
    }
}

#[test]
fn an_all_nan_response_is_not_analysable_and_never_a_pass_or_a_fail() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("all-nan.mcap");
    rewrite(&recording("hammer-collocated.mcap"), &bad, |_, mut b| {
        if b.channel == "accel" {
            b.samples.iter_mut().for_each(|x| *x = f32::NAN);
        }
        vec![b]
    });
    let r = replay_json(&bad);
    assert_eq!(r["channels"]["accel"]["min"], serde_json::Value::Null);
    assert_eq!(r["channels"]["accel"]["max"], serde_json::Value::Null);
    assert!(r["channels"]["hammer"]["min"].is_number());
    // one good file beside it is still judged, and the run is bad input
    let out = run(&[
        "accept".as_ref(),
        recording("hammer-collocated.mcap").as_os_str(),
        bad.as_os_str(),
    ]);
    let (table, err) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(2), "{table}{err}");
    assert!(
        err.contains("all-nan.mcap") && err.contains("not analysable"),
        "{err}"
    );
    assert!(err.contains("NaN"), "{err}");
    assert!(table.contains("coherence_at_modes"), "{table}");
    assert!(
        !table.contains("ACCEPTED") && !table.contains("REJECTED"),
        "{table}"
    );
}

#[test]
fn a_nan_in_a_runup_leaves_its_block_out_and_keeps_every_check() {
    let dir = tempfile::tempdir().unwrap();
    let src = recording("runup-60krpm.mcap");
    let bad = dir.path().join("runup-nan.mcap");
    let mut accel_blocks = 0;
    rewrite(&src, &bad, |_, mut b| {
        if b.channel == "accel" {
            accel_blocks += 1;
            if accel_blocks % 200 == 100 {
                b.samples[17] = f32::NAN;
            }
        }
        vec![b]
    });
    let r = replay_json(&bad);
    let n = r["channels"]["accel"]["non_finite_samples"]
        .as_u64()
        .unwrap();
    assert!(n >= 3, "{n} NaN samples");
    let g = &r["balance"]["balance_grade_mm_s"];
    assert!(g.is_number(), "G {g}");
    assert_eq!(nulls_in(&r["order_1x"]), 0);
    let out = run(&[
        "accept".as_ref(),
        "--json".as_ref(),
        bad.as_os_str(),
        recording("runup-60krpm.mcap").as_os_str(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names = |file: &str| -> Vec<(String, bool)> {
        v["checks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|c| c["file"].as_str().unwrap().ends_with(file))
            .map(|c| {
                (
                    c["name"].as_str().unwrap().to_string(),
                    c["measured"].is_number(),
                )
            })
            .collect()
    };
    assert_eq!(names("runup-nan.mcap"), names("runup-60krpm.mcap"));
    assert!(names("runup-nan.mcap").iter().all(|(_, m)| *m), "{v}");
    assert_eq!(out.status.code(), Some(0), "{v}");
}

#[test]
fn blocks_that_contradict_their_channel_are_exit_2_naming_the_file_topic_and_block() {
    let dir = tempfile::tempdir().unwrap();
    let src = recording("hammer-collocated.mcap");
    type Damage = fn(&mut SampleBlock);
    let cases: [(&str, Damage, &str); 5] = [
        (
            "rate0",
            |b| b.sample_rate_hz = 0.0,
            "sample_rate_hz 0 is outside",
        ),
        (
            "ratenan",
            |b| b.sample_rate_hz = f64::NAN,
            "sample_rate_hz NaN is outside",
        ),
        ("rate1e30", |b| b.sample_rate_hz = 1e30, "is outside 100 to"),
        ("unit", |b| b.unit = "g".into(), "unit 'g' differs"),
        // a block of another channel on accel's topic
        (
            "channel",
            |b| b.channel = "force".into(),
            "is a block of channel 'force'",
        ),
    ];
    for (name, damage, says) in cases {
        let bad = dir.path().join(format!("{name}.mcap"));
        let mut accel = 0;
        rewrite_on(&src, &bad, |_, mut b| {
            let topic = format!("/daq/{}", b.channel);
            if b.channel == "accel" {
                accel += 1;
                if accel == 10 {
                    damage(&mut b);
                }
            }
            vec![(topic, b)]
        });
        let out = run(&["replay".as_ref(), bad.as_os_str()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(&format!("{name}.mcap")), "{name}: {err}");
        assert!(err.contains("/daq/accel"), "{name}: {err}");
        assert!(err.contains(says), "{name}: {err}");
        if name != "channel" {
            assert!(err.contains("block 10 of the channel"), "{name}: {err}");
        }
        assert!(!err.contains("panicked"), "{name}: {err}");
        let out = run(&["accept".as_ref(), bad.as_os_str()]);
        assert_eq!(out.status.code(), Some(2), "{name}");
    }
}

#[test]
fn duplicated_and_backward_blocks_are_events_and_counted_once() {
    let dir = tempfile::tempdir().unwrap();
    let src = recording("hammer-collocated.mcap");
    let before = replay_json(&src);
    let bad = dir.path().join("repeats.mcap");
    let mut last: Option<SampleBlock> = None;
    rewrite(&src, &bad, |i, b| {
        let mut out = vec![b.clone()];
        if i % 20 == 7 {
            out.push(b.clone()); // the same block twice
        }
        if i % 50 == 30
            && let Some(l) = &last
        {
            out.push(l.clone()); // one from two blocks of this channel before, again
        }
        if i % 2 == 0 {
            last = Some(b);
        }
        out
    });
    let r = replay_json(&bad);
    for ch in ["accel", "hammer"] {
        for key in ["samples", "blocks", "end_sample"] {
            assert_eq!(
                r["channels"][ch][key], before["channels"][ch][key],
                "{ch} {key}"
            );
        }
        assert_eq!(r["channels"][ch]["gaps"].as_array().unwrap().len(), 0);
    }
    let count = |k: &str| r["ingest_events"][k].as_u64().unwrap_or(0);
    let (dup, back) = (count("duplicate_block"), count("backward_block"));
    assert!(dup >= 20 && back >= 5, "{}", r["ingest_events"]);
    assert_eq!(r["verdict"], before["verdict"]);
    assert_eq!(r["frf"]["h1_re"], before["frf"]["h1_re"]);
}

/// Byte offsets and lengths of the top-level chunk records of an MCAP file.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut at = 8;
    let mut v = Vec::new();
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == 0x06 {
            v.push((at, 9 + len));
        }
        if bytes[at] == 0x02 {
            break;
        }
        at += 9 + len;
    }
    v
}

#[test]
fn a_flipped_byte_in_one_chunk_loses_that_chunk_and_no_other() {
    let dir = tempfile::tempdir().unwrap();
    let src = recording("runup-60krpm.mcap");
    let bytes = std::fs::read(&src).unwrap();
    let list = chunks(&bytes);
    assert!(list.len() >= 6, "{} chunks", list.len());
    let (at, len) = list[list.len() / 2];
    let mut damaged = bytes.clone();
    damaged[at + len / 2] ^= 0x5A;
    let bad = dir.path().join("flipped.mcap");
    std::fs::write(&bad, &damaged).unwrap();
    let whole = replay_json(&src);

    let out = run(&["replay".as_ref(), "--json".as_ref(), bad.as_os_str()]);
    assert_eq!(out.status.code(), Some(2));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let d = &r["damage"];
    assert_eq!(d["damaged_chunks"].as_array().unwrap().len(), 1, "{d}");
    assert_eq!(d["damaged_chunks"][0]["offset"], at as u64);
    // the chunks after the damaged one are read: the file's last block is there
    for ch in ["accel", "tacho"] {
        assert_eq!(
            r["channels"][ch]["last_t0_ns"],
            whole["channels"][ch]["last_t0_ns"]
        );
        let (got, all) = (
            r["channels"][ch]["samples"].as_u64().unwrap(),
            whole["channels"][ch]["samples"].as_u64().unwrap(),
        );
        assert!(
            got < all && got as f64 > 0.7 * all as f64,
            "{ch}: {got} of {all}"
        );
        assert_eq!(r["channels"][ch]["gaps"].as_array().unwrap().len(), 1);
    }
    let lost = d["messages_lost"].as_u64().unwrap();
    assert!(lost > 0, "{d}");

    let fixed = dir.path().join("fixed.mcap");
    let out = run(&[
        "recover".as_ref(),
        "--json".as_ref(),
        bad.as_os_str(),
        fixed.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rec: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(rec["damaged_chunks"].as_array().unwrap().len(), 1);
    let again = replay_json(&fixed);
    assert_eq!(again["complete"], true);
    assert_eq!(
        again["channels"]["accel"]["samples"],
        r["channels"]["accel"]["samples"]
    );
}

#[test]
fn a_block_stamped_years_ahead_hangs_neither_a_realtime_replay_nor_the_daemon() {
    let dir = tempfile::tempdir().unwrap();
    let ahead = dir.path().join("ahead.mcap");
    // the first second of a hammer test, one block stamped three years ahead
    rewrite(&recording("hammer-collocated.mcap"), &ahead, |i, mut b| {
        if i == 40 {
            b.t0_ns += 3 * 365 * 86_400 * 1_000_000_000;
        }
        if i < 100 { vec![b] } else { vec![] }
    });
    let started = std::time::Instant::now();
    let out = run(&[
        "replay".as_ref(),
        "--json".as_ref(),
        "--realtime".as_ref(),
        ahead.as_os_str(),
    ]);
    let took = started.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["ingest_events"]["time_jump"], 1, "{}", r["ingest_events"]);
    println!("--realtime replay of 1 s of data with a 3-year jump: {took:.2} s");
    assert!(took > 0.6 && took < 3.0, "paced at real time: {took} s");

    // the daemon replaying it 100 times slower than real time: every block is a long sleep
    // of its source thread, and SIGTERM still ends it at once
    let child = spinrig()
        .args(["run", "--quiet", "--no-live", "--record-dir"])
        .arg(dir.path().join("sessions"))
        .args(["--set", "daemon.source=\"replay\"", "--set"])
        .arg(format!("daemon.replay_file=\"{}\"", ahead.display()))
        .args(["--set", "daemon.replay_speed=0.01"])
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let term = std::time::Instant::now();
    let ok = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let out = child.wait_with_output().unwrap();
    let stop_s = term.elapsed().as_secs_f64();
    println!("daemon, replay source asleep: SIGTERM to exit {stop_s:.3} s");
    assert_eq!(out.status.code(), Some(0));
    assert!(stop_s < 1.0, "{stop_s} s");
}
