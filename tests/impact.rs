//! Hit checks on the committed hammer recordings against the simulator's truth: every double
//! hit and overload the simulator injected is rejected, every clean hit kept.

use spinrig::dsp::impact::{HitTrigger, Rejection, TriggerSettings};
use spinrig::source::mcap::{Item, McapReader};
use std::collections::BTreeMap;
use std::path::PathBuf;

fn settings() -> TriggerSettings {
    TriggerSettings {
        level_n: 1.0,
        pretrigger_samples: 128,
        record_samples: 8192,
        force_range_n: 440.0,
        response_range: 49_000.0,
        force_limits_n: [2.0, 400.0],
    }
}

/// Force and response samples of one block index, as they arrive.
type Pair = (Option<Vec<f32>>, Option<Vec<f32>>);

/// Runs the trigger over a stream of blocks (both channels, paired by first sample).
fn find_hits(
    blocks: impl Iterator<Item = spinrig::proto::SampleBlock>,
    fs: f64,
) -> Vec<spinrig::dsp::impact::HitRecord> {
    let mut trigger = HitTrigger::new(settings(), fs);
    let mut pending: BTreeMap<u64, Pair> = BTreeMap::new();
    let mut hits = Vec::new();
    for b in blocks {
        let e = pending.entry(b.first_sample).or_default();
        match b.channel.as_str() {
            "hammer" => e.0 = Some(b.samples),
            _ => e.1 = Some(b.samples),
        }
        if let Some((first, (Some(f), Some(x)))) =
            pending.first_key_value().map(|(k, v)| (*k, v.clone()))
        {
            trigger.push(first, &f, &x, &mut hits);
            pending.remove(&first);
        }
    }
    hits
}

/// Every hit found where the truth has one; rejected exactly when the truth says it is dirty.
fn check(
    name: &str,
    hits: &[spinrig::dsp::impact::HitRecord],
    truth: &serde_json::Value,
    fs: f64,
    verbose: bool,
) -> (usize, usize) {
    let want = truth["hits"].as_array().unwrap();
    assert_eq!(hits.len(), want.len(), "{name}: hits found");
    let (mut kept, mut rejected) = (0, 0);
    for (h, w) in hits.iter().zip(want) {
        let t = h.trigger_sample as f64 / fs;
        assert!(
            (t - w["time_s"].as_f64().unwrap()).abs() < 1e-3,
            "{name}: hit at {t}"
        );
        let dirty = w["overload"].as_bool().unwrap() || w["double_hit"].as_bool().unwrap();
        match &h.rejection {
            None => {
                assert!(!dirty, "{name}: a dirty hit at {t:.3} s was kept: {w}");
                kept += 1;
            }
            Some(r) => {
                assert!(
                    dirty,
                    "{name}: a clean hit at {t:.3} s was rejected: {}",
                    r.text()
                );
                if w["overload"].as_bool().unwrap() {
                    assert_eq!(*r, Rejection::ForceOverload);
                } else {
                    assert!(matches!(r, Rejection::DoubleHit { .. }));
                }
                rejected += 1;
            }
        }
        if verbose {
            println!(
                "{name}: hit at {t:.3} s, peak {:.1} N: {}",
                h.peak_force_n,
                h.rejection.as_ref().map_or("accepted".into(), |r| r.text())
            );
        }
    }
    (kept, rejected)
}

#[test]
fn injected_double_hits_and_overloads_are_rejected_and_clean_hits_kept() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings");
    for name in ["hammer-collocated", "hammer-noncollocated", "hammer-spacer"] {
        let truth: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{name}.truth.json"))).unwrap(),
        )
        .unwrap();
        let fs = truth["sample_rate_hz"].as_f64().unwrap();
        let blocks = McapReader::open(&dir.join(format!("{name}.mcap")))
            .unwrap()
            .filter_map(|i| match i {
                Ok(Item::Block(b)) => Some(b),
                _ => None,
            });
        let hits = find_hits(blocks, fs);
        check(name, &hits, &truth, fs, true);
    }
}

#[test]
fn four_hundred_hits_from_hard_and_soft_tips() {
    for pulse_ms in ["0.1", "0.5"] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/free-free.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let text = spinrig::config::apply_overrides(
            &text,
            &path,
            &[
                format!("simulator.hammer.pulse_ms={pulse_ms}"),
                "simulator.hammer.spacing_s=[0.2,0.25]".into(),
            ],
        )
        .unwrap();
        let cfg = spinrig::config::RigConfig::parse(&text, &path).unwrap();
        let options = spinrig::source::sim::SimOptions {
            hits: Some(200),
            double_hit_rate: Some(0.2),
            overload_rate: Some(0.1),
            seed: Some(99),
            ..Default::default()
        };
        let sim = spinrig::source::sim::Simulation::new(&cfg, &text, &options).unwrap();
        let truth = sim.truth().unwrap();
        let hits = find_hits(sim, cfg.daq.sample_rate_hz);
        let (kept, rejected) = check(
            &format!("{pulse_ms} ms tip"),
            &hits,
            &truth,
            cfg.daq.sample_rate_hz,
            false,
        );
        println!(
            "{pulse_ms} ms tip: {kept} clean hits kept, {rejected} double hits and overloads rejected, no error"
        );
    }
}
