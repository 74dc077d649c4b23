//! Speed from the simulated tacho against the simulator's speed profile: at a 60 krpm hold
//! with 51.2 kHz sampling and the simulator's noise, clean and with dropouts and glitches,
//! and along a 314 rad/s^2 ramp.

use spinrig::config::RigConfig;
use spinrig::dsp::tacho::{SpeedEstimate, TachoEvent, TachoProcessor, TachoSettings};
use spinrig::source::sim::{SimOptions, Simulation};
use std::path::PathBuf;

/// The prototype's run-up simulation with config overrides.
fn simulation(overrides: &[String]) -> (RigConfig, Simulation) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = spinrig::config::apply_overrides(&text, &path, overrides).unwrap();
    let cfg = RigConfig::parse(&text, &path).unwrap();
    let sim = Simulation::new(&cfg, &text, &SimOptions::default()).unwrap();
    (cfg, sim)
}

const RAMP_314: &str = "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16}]";

fn run(profile: &str, extra: &[&str]) -> (Vec<SpeedEstimate>, Vec<TachoEvent>) {
    let mut o = vec![
        format!("simulator.runup.profile={profile}"),
        "simulator.runup.broadband_force_n=0.0".to_string(),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    let (cfg, sim) = simulation(&o);
    let mut p = TachoProcessor::new(TachoSettings::default(), cfg.daq.sample_rate_hz);
    let (mut speeds, mut events) = (Vec::new(), Vec::new());
    for b in sim.filter(|b| b.channel == "tacho") {
        p.push(b.first_sample, &b.samples, &mut speeds, &mut events);
    }
    (speeds, events)
}

/// Mean and standard deviation of the relative error against `truth(t)`.
fn stats(speeds: &[SpeedEstimate], truth: impl Fn(f64) -> Option<f64>) -> (f64, f64, usize) {
    let e: Vec<f64> = speeds
        .iter()
        .filter_map(|s| truth(s.time_s).map(|w| s.speed_rpm / w - 1.0))
        .collect();
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    (mean, sd, e.len())
}

const HOLD: &str = "[{ramp_to_rpm=60000.0,rate_rad_s2=3000.0},{hold_s=3.0}]";
/// Time to reach 60 krpm at 3000 rad/s^2.
const RAMP_S: f64 = 6283.185307179586 / 3000.0;

#[test]
fn speed_at_60_krpm_is_within_0_05_percent_clean_and_with_dropouts_and_glitches() {
    let hold = |t: f64| (t > RAMP_S + 0.05).then_some(60_000.0);
    let (speeds, events) = run(HOLD, &[]);
    let (mean, sd, n) = stats(&speeds, hold);
    println!(
        "60 krpm, clean: {n} estimates, mean {:+.5} %, sigma {:.5} %",
        100.0 * mean,
        100.0 * sd
    );
    assert!(events.is_empty(), "{events:?}");
    assert!(n > 2000 && sd < 5e-4 && mean.abs() < 5e-4);

    let (speeds, events) = run(
        HOLD,
        &[
            "simulator.runup.tacho_dropouts_per_s=2.0",
            "simulator.runup.tacho_glitches_per_s=20.0",
        ],
    );
    let (mean, sd, n) = stats(&speeds, hold);
    let glitches = events
        .iter()
        .filter(|e| matches!(e, TachoEvent::Glitch { .. }))
        .count();
    let dropouts = events
        .iter()
        .filter(|e| matches!(e, TachoEvent::Dropout { .. }))
        .count();
    println!(
        "60 krpm, 2 dropouts/s and 20 glitches/s: {n} estimates, mean {:+.5} %, sigma {:.5} %, {glitches} glitches and {dropouts} dropouts reported",
        100.0 * mean,
        100.0 * sd
    );
    assert!(n > 1000 && sd < 5e-4 && mean.abs() < 5e-4);
    assert!(
        glitches > 40 && dropouts >= 4,
        "{glitches} glitches, {dropouts} dropouts"
    );
}

#[test]
fn speed_follows_a_314_rad_s2_ramp() {
    let (speeds, _) = run("[{ramp_to_rpm=60000.0,rate_rad_s2=314.16}]", &[]);
    let rpm_per_s = 314.16 * 60.0 / (2.0 * std::f64::consts::PI);
    let (mean, sd, n) = stats(&speeds, |t| (t > 1.0).then_some(rpm_per_s * t));
    println!(
        "ramp: {n} estimates above 3 krpm, mean {:+.5} %, sigma {:.5} %",
        100.0 * mean,
        100.0 * sd
    );
    assert!(sd < 5e-4 && mean.abs() < 2e-4);
}

#[test]
fn without_the_tacho_the_1x_line_gives_the_speed_within_0_5_percent() {
    use spinrig::dsp::vibration_speed::{VibrationSpeed, VibrationSpeedSettings};
    let (cfg, sim) = simulation(&[RAMP_314.into()]);
    let mut v = VibrationSpeed::new(VibrationSpeedSettings::default(), cfg.daq.sample_rate_hz);
    let mut speeds = Vec::new();
    for b in sim.filter(|b| b.channel == "accel") {
        v.push(b.first_sample, &b.samples, &mut speeds);
    }
    let rpm_per_s = 314.16 * 60.0 / (2.0 * std::f64::consts::PI);
    let mut errors: Vec<f64> = speeds
        .iter()
        .map(|s| (s.speed_rpm / (rpm_per_s * s.time_s) - 1.0).abs())
        .collect();
    errors.sort_by(f64::total_cmp);
    let first_rpm = speeds.first().map_or(0.0, |s| s.speed_rpm);
    let p95 = errors[errors.len() * 95 / 100];
    println!(
        "1X tracking: {} estimates from {first_rpm:.0} rpm, median error {:.4} %, 95th percentile {:.4} %, worst {:.4} %",
        speeds.len(),
        100.0 * errors[errors.len() / 2],
        100.0 * p95,
        100.0 * errors.last().unwrap()
    );
    assert!(speeds.len() > 300);
    assert!(*errors.last().unwrap() < 5e-3, "worst {:?}", errors.last());
    assert!(
        speeds
            .iter()
            .all(|s| s.source == spinrig::dsp::tacho::SpeedSource::Vibration)
    );
}

#[test]
fn the_speed_falls_back_to_the_1x_line_while_the_tacho_is_out() {
    use spinrig::dsp::speed::SpeedMonitor;
    use spinrig::dsp::tacho::SpeedSource;
    let (cfg, sim) = simulation(&[
        RAMP_314.into(),
        "simulator.runup.tacho_dropouts_per_s=0.3".into(),
        "simulator.runup.tacho_dropout_s=1.5".into(),
    ]);
    let mut m = SpeedMonitor::new(Some("tacho"), Some("accel"), cfg.daq.sample_rate_hz, 1);
    let (mut out, mut events) = (Vec::new(), Vec::new());
    for b in sim {
        m.push(&b, &mut out, &mut events);
    }
    let rpm_per_s = 314.16 * 60.0 / (2.0 * std::f64::consts::PI);
    let (tacho, vib): (Vec<_>, Vec<_>) = out.iter().partition(|e| e.source == SpeedSource::Tacho);
    let worst = |v: &[&SpeedEstimate]| {
        v.iter()
            .filter(|e| e.time_s > 1.0)
            .map(|e| (e.speed_rpm / (rpm_per_s * e.time_s) - 1.0).abs())
            .fold(0.0f64, f64::max)
    };
    let dropouts = events
        .iter()
        .filter(|e| matches!(e, TachoEvent::Dropout { .. }))
        .count();
    println!(
        "{dropouts} tacho dropouts; {} tacho estimates (worst {:.4} %), {} from the 1X line in the gaps (worst {:.4} %)",
        tacho.len(),
        100.0 * worst(&tacho),
        vib.len(),
        100.0 * worst(&vib)
    );
    assert!(dropouts >= 2 && !vib.is_empty());
    assert!(worst(&tacho) < 5e-4 * 10.0 && worst(&vib) < 5e-3);
}

/// While the tacho gives edges the speed is the tacho's, even at low speed, where its
/// estimate (the centre of 33 edges) lags the edges by a third of a second and more: the
/// 1X-line fallback once took over there and read a natural frequency for the 1X (a false
/// burst-limit alarm at 146 686 rpm, 0.84 s into a 314 rad/s^2 run-up).
#[test]
fn a_live_tacho_is_not_overruled_by_the_1x_line_at_low_speed() {
    use spinrig::dsp::speed::SpeedMonitor;
    use spinrig::dsp::tacho::SpeedSource;
    // the session that showed it (seed 21, 8 g at 5 mm, O-rings x1.3), to 6000 rpm
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let profile = "simulator.runup.profile=[{ramp_to_rpm=6000.0,rate_rad_s2=314.16},{hold_s=0.5}]";
    let text = spinrig::config::apply_overrides(&text, &path, &[profile.into()]).unwrap();
    let cfg = RigConfig::parse(&text, &path).unwrap();
    let options = SimOptions {
        seed: Some(21),
        effects: [
            "added_mass:mass_g=8,position_mm=5",
            "support_stiffness:scale=1.3",
        ]
        .iter()
        .map(|e| spinrig::effects::Effect::parse(e).unwrap())
        .collect(),
        ..Default::default()
    };
    let sim = Simulation::new(&cfg, &text, &options).unwrap();
    let mut m = SpeedMonitor::new(Some("tacho"), Some("accel"), cfg.daq.sample_rate_hz, 1);
    let (mut out, mut events) = (Vec::new(), Vec::new());
    for b in sim {
        m.push(&b, &mut out, &mut events);
    }
    let vibration: Vec<(f64, f64)> = out
        .iter()
        .filter(|e| e.source == SpeedSource::Vibration)
        .map(|e| (e.time_s, e.speed_rpm))
        .collect();
    let tacho = out.len() - vibration.len();
    println!(
        "{tacho} tacho estimates, {} from the 1X line: {vibration:?}",
        vibration.len()
    );
    assert!(tacho > 100);
    // the first edges come within 0.2 s at this ramp (the shaft at 300 rpm after 0.1 s)
    assert!(vibration.iter().all(|&(t, _)| t < 0.3), "{vibration:?}");
}

#[test]
fn the_edges_do_not_depend_on_how_the_samples_are_split_into_blocks() {
    // glitches, dropouts and a non-finite sample: every branch of the edge detector
    let (cfg, sim) = simulation(&[
        format!("simulator.runup.profile={HOLD}"),
        "simulator.runup.tacho_dropouts_per_s=3.0".into(),
        "simulator.runup.tacho_glitches_per_s=40.0".into(),
    ]);
    let mut samples: Vec<f32> = sim
        .filter(|b| b.channel == "tacho")
        .flat_map(|b| b.samples)
        .collect();
    samples[10_000] = f32::NAN;
    let feed = |block: usize| {
        let mut p = TachoProcessor::new(TachoSettings::default(), cfg.daq.sample_rate_hz);
        let (mut speeds, mut events) = (Vec::new(), Vec::new());
        for (i, chunk) in samples.chunks(block).enumerate() {
            p.push((i * block) as u64, chunk, &mut speeds, &mut events);
        }
        (speeds, events)
    };
    let whole = feed(samples.len());
    let glitches = whole
        .1
        .iter()
        .filter(|e| matches!(e, TachoEvent::Glitch { .. }));
    let dropouts = whole
        .1
        .iter()
        .filter(|e| matches!(e, TachoEvent::Dropout { .. }));
    println!(
        "{} estimates, {} glitches, {} dropouts",
        whole.0.len(),
        glitches.count(),
        dropouts.count()
    );
    assert!(whole.1.len() > 20 && whole.0.len() > 100);
    for block in [1, 3, 7, 1024, 5000] {
        assert_eq!(feed(block), whole, "blocks of {block} samples");
    }
}
