//! The diagnosis on data it did not make: hammer tests written by
//! `tests/fixtures/independent_recording.py` (a ROSS model of the free-free rotor, its own
//! hits, its own DAQ, Python `mcap` + `protobuf`), damped at several times the model's
//! assumed `eta / 2`, with a real DAQ's noise and mains hum, one of them with the session
//! record and the rig config written after the messages. Each test failed before the change
//! that it names (what the previous code gave is in its comment).

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn diagnose_json(files: &[&Path]) -> serde_json::Value {
    let mut args: Vec<&OsStr> = vec![OsStr::new("diagnose"), OsStr::new("--json")];
    args.extend(files.iter().map(|p| p.as_os_str()));
    common::json_ok(&args)
}

fn modes_of(r: &serde_json::Value) -> Vec<(f64, f64)> {
    r["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["freq_hz"].as_f64().unwrap(),
                m["damping_ratio"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// `ross-hammer-noisy.mcap`: `independent_recording.py hammer --seed 23 --zeta-range 1.2e-3
/// 4.5e-3 --hum 2 --noise-scale 100 --metadata-last`. The true modes: 2966.6 Hz at 0.246 %
/// and 5146.7 Hz at 0.415 % (the model's eta / 2 is 0.05 %); the accelerometer's noise 30
/// m/s^2 rms. Written with the metadata after the messages, the earlier replay saw no session
/// record before the first block and analysed nothing; with the metadata first, it reported
/// the collocated antiresonance as a mode (1144.1 Hz, damping ratio 0.497).
#[test]
fn a_noisy_collocated_hammer_test_written_metadata_last_gives_its_two_modes_only() {
    let r = common::replay_json(&fixture("ross-hammer-noisy.mcap"));
    assert_eq!(r["config_attached"], true);
    assert_eq!(r["session"]["test"], "hammer");
    let accepted = r["hits"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|h| h["accepted"] == true)
        .count();
    assert_eq!(accepted, 5, "{}", r["hits"]);
    let modes = modes_of(&r);
    println!("modes: {modes:?}");
    assert_eq!(modes.len(), 2, "{modes:?}");
    for ((f, z), (tf, tz)) in modes.iter().zip([(2966.6, 2.46e-3), (5146.7, 4.15e-3)]) {
        assert!((f - tf).abs() < 1.0, "{f} Hz against {tf}");
        assert!((z / tz - 1.0).abs() < 0.1, "damping {z} against {tz}");
    }
}

/// `ross-hammer-one-hit.mcap`: `--seed 21 --zeta-range 1.2e-3 4.5e-3 --hum 2 --noise-scale
/// 100 --hits 1`. One hit's coherence is 1 everywhere: the earlier replay reported eleven
/// modes from 1127.6 to 6100.2 Hz, noise among them, and the diagnosis took them all.
#[test]
fn one_accepted_hit_is_a_stated_limit_not_a_list_of_noise_modes() {
    let file = fixture("ross-hammer-one-hit.mcap");
    let r = common::replay_json(&file);
    assert!(modes_of(&r).is_empty(), "{}", r["modes"]);
    let limit = r["modes_limit"].as_str().unwrap();
    assert!(limit.starts_with("1 accepted hit"), "{limit}");
    let out = common::spinrig()
        .args([OsStr::new("diagnose"), file.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ross-hammer-one-hit.mcap") && err.contains("1 accepted hit"),
        "{err}"
    );
}

/// The noisy recording of the nominal rotor (another FEM, its damping, its noise): no gap.
/// The earlier diagnosis held each mode's damping to the model's 0.05 % and read the real
/// rotor's 0.25-0.4 % as a gap of tens of sigma.
#[test]
fn damping_unlike_the_models_assumption_is_no_gap() {
    let d = diagnose_json(&[&fixture("ross-hammer-noisy.mcap")]);
    println!("{}", d["verdict"]);
    assert_eq!(d["verdict"]["kind"], "no_gap", "{}", d["verdict"]);
    assert!(
        !d["gap"]
            .as_array()
            .unwrap()
            .iter()
            .any(|g| g["observable"].as_str().unwrap().ends_with("damping_ratio")),
        "damping is a nuisance estimated from the data, not an observable"
    );
}

/// `ross-hammer-soft-core.mcap`: `--seed 4 --zeta-range 1.2e-3 4.5e-3 --hum 2 --noise-scale
/// 10 --nuisance 0.01 --active-part-modulus-scale 0.714`: the laminated part 29 % softer
/// than the model's semi-structural 350 GPa, and the rotor damped at 0.23-0.29 %. The earlier
/// verdict was `none` ("no candidate explains the gap"): every fit was vetoed by the damping
/// observables' chi-square. Two free-free frequencies alone cannot tell the softer part from
/// an 18.7 g mass near the active part (two parameters meet two frequencies exactly): the
/// verdict is ambiguous between them, with the truth ranked first at its size.
#[test]
fn a_softer_active_part_under_real_damping_is_found_and_its_double_declared() {
    let d = diagnose_json(&[&fixture("ross-hammer-soft-core.mcap")]);
    let v = &d["verdict"];
    println!("{v}");
    assert_eq!(d["gap_present"], true);
    assert_eq!(v["best"], "active_part_stiffness", "{v}");
    assert!(v["kind"] == "explained" || v["kind"] == "ambiguous", "{v}");
    let best = d["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["effect"] == "active_part_stiffness")
        .unwrap();
    let scale = best["parameters"]["scale"]["value"].as_f64().unwrap();
    println!("scale {scale:.4} (true 0.714 with a 1 % spread of E and density)");
    assert!((scale / 0.714 - 1.0).abs() < 0.05, "{scale}");
    assert_eq!(best["explains"], true);
}

/// `src`'s messages and session record written again with the mcap crate alone, the session's
/// `rig` set to `rig` and no rig config attached.
fn without_config(src: &Path, dst: &Path, rig: &str) {
    let bytes = std::fs::read(src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::WriteOptions::new().create(file).unwrap();
    let mut channels = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let id = *channels.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s = m.channel.schema.as_ref().unwrap();
            let schema = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
            w.add_channel(schema, &m.channel.topic, "protobuf", &Default::default())
                .unwrap()
        });
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    let mut session = spinrig::source::mcap::prelude(src).metadata["spinrig.session"].clone();
    session.insert("rig".into(), rig.into());
    w.write_metadata(&mcap::records::Metadata {
        name: "spinrig.session".into(),
        metadata: session,
    })
    .unwrap();
    w.finish().unwrap();
}

/// A recording with no rig config attached is analysed with the embedded config its session's
/// rig names; with an unknown rig, the message says what was tried, and `--config
/// RECORDING=CONFIG` gives it one. The earlier diagnose said "not analysed (no rig config)".
#[test]
fn a_recording_without_its_config_is_held_against_its_rigs_or_the_one_given_for_it() {
    let dir = tempfile::tempdir().unwrap();
    let (known, unknown) = (
        dir.path().join("known.mcap"),
        dir.path().join("unknown.mcap"),
    );
    let noisy = fixture("ross-hammer-noisy.mcap");
    without_config(&noisy, &known, "free-free");
    without_config(&noisy, &unknown, "bench-7");
    let r = common::replay_json(&known);
    assert_eq!(r["config_attached"], false);
    assert_eq!(modes_of(&r).len(), 2, "{}", r["modes"]);
    let out = common::spinrig()
        .args([OsStr::new("diagnose"), unknown.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{err}");
    assert!(
        err.contains("none attached")
            && err.contains("--config")
            && err.contains("no embedded rig config is named 'bench-7'")
            && err.contains("free-free"),
        "{err}"
    );
    let config = common::config_path("free-free.toml");
    let given = format!("unknown.mcap={}", config.display());
    let d = common::json_ok(&[
        OsStr::new("diagnose"),
        OsStr::new("--json"),
        OsStr::new("--config"),
        OsStr::new(&given),
        unknown.as_os_str(),
        known.as_os_str(),
    ]);
    assert_eq!(d["verdict"]["kind"], "no_gap", "{}", d["verdict"]);
    assert_eq!(d["sessions"].as_array().unwrap().len(), 2);
}
