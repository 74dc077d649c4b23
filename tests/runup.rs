//! Spin-up analysis against the simulator's truth (which the analysis never sees): measured
//! critical speeds within 1 % of the true 1X peak of the case acceleration, with a clean tacho
//! and with dropouts, on several unbalance draws and on the default profile's run-up and
//! coast-down; the residual unbalance fitted back; the online check published as the run
//! passes the critical. Then `spinrig accept` on recordings: passes on one simulated from the
//! model, fails naming the check on one whose supports are 21 % stiffer (critical +9.4 %).

mod common;

use common::{config_path, spinrig};
use spinrig::analysis::{RunupAnalysis, RunupResults};
use spinrig::config::RigConfig;
use spinrig::source::sim::{SimOptions, Simulation};
use std::ffi::OsStr;

const RAMP_314: &str =
    "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]";

/// Simulates the prototype's run-up with overrides, analyses it block by block as replay does:
/// the results and the truth.
fn analyse(seed: u64, overrides: &[&str]) -> (RunupResults, serde_json::Value) {
    analyse_channels(seed, overrides, |_| true)
}

/// As `analyse`, feeding only the channels `keep` accepts.
fn analyse_channels(
    seed: u64,
    overrides: &[&str],
    keep: impl Fn(&str) -> bool,
) -> (RunupResults, serde_json::Value) {
    let path = config_path("etc-prototype.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let text = spinrig::config::apply_overrides(&text, &path, &o).unwrap();
    let cfg = RigConfig::parse(&text, &path).unwrap();
    let options = SimOptions {
        seed: Some(seed),
        ..Default::default()
    };
    let sim = Simulation::new(&cfg, &text, &options).unwrap();
    let truth = sim.truth().unwrap();
    let mut a = RunupAnalysis::new(&spinrig::rig::RigModel::build(&cfg).unwrap()).unwrap();
    let mut messages = Vec::new();
    for b in sim.filter(|b| keep(&b.channel)) {
        a.push(&b, &mut messages);
    }
    (
        a.finish(&mut messages).expect("the analysis finishes"),
        truth,
    )
}

fn truth_peak_rpm(truth: &serde_json::Value) -> f64 {
    truth["one_x_case_accel_peaks"][0]["speed_rpm"]
        .as_f64()
        .unwrap()
}

fn truth_grade_mm_s(truth: &serde_json::Value, cfg_mass_kg: f64) -> f64 {
    let total_kg_m: f64 = truth["unbalance_planes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["amount_g_mm"].as_f64().unwrap() * 1e-6)
        .sum();
    total_kg_m / cfg_mass_kg * 150_000.0 * std::f64::consts::PI / 30.0 * 1e3
}

/// The measured critical of each sweep against the truth, %.
fn errors(r: &RunupResults, truth_rpm: f64) -> Vec<(&'static str, f64)> {
    r.critical_speeds
        .iter()
        .map(|c| {
            let m = c.measured.as_ref().expect("a measured critical").speed_rpm;
            (c.sweep, 100.0 * (m - truth_rpm) / truth_rpm)
        })
        .collect()
}

#[test]
fn critical_speeds_within_1_percent_of_truth_on_four_unbalance_draws() {
    let mut worst: f64 = 0.0;
    for seed in [1, 2, 3, 4] {
        let (r, truth) = analyse(seed, &[RAMP_314]);
        let t = truth_peak_rpm(&truth);
        let e = errors(&r, t);
        let c = &r.critical_speeds[0];
        let m = c.measured.as_ref().unwrap();
        println!(
            "seed {seed}: truth {t:.0} rpm, measured {:.0} ({:+.2} %), predicted {:.0}, \
             Campbell {:.0}, AF {:.2}, phase shift {:.0} deg",
            m.speed_rpm,
            e[0].1,
            c.predicted_rpm,
            c.campbell_rpm.unwrap_or(0.0),
            m.amplification_factor.unwrap_or(0.0),
            m.phase_shift_deg.unwrap_or(0.0)
        );
        assert_eq!(e.len(), 1, "one critical below 60 krpm: {e:?}");
        assert!(e[0].1.abs() < 1.0, "seed {seed}: {e:?}");
        assert!(c.passed, "seed {seed}: {c:?}");
        assert!(m.phase_shift_deg.unwrap() < -45.0, "{m:?}");
        worst = worst.max(e[0].1.abs());
        let g = r.balance.as_ref().unwrap();
        let g_true = truth_grade_mm_s(&truth, 0.2435);
        println!(
            "  balance: G {:.2} +/- {:.2} mm/s ({}) against {g_true:.2}",
            g.balance_grade_mm_s, g.balance_grade_std_mm_s, g.fit
        );
        assert!((g.balance_grade_mm_s / g_true - 1.0).abs() < 0.1, "{g:?}");
    }
    println!("worst critical speed error {worst:.2} %");
}

#[test]
fn critical_speed_with_tacho_dropouts_and_on_the_default_profile() {
    let (r, truth) = analyse(
        5,
        &[
            RAMP_314,
            "simulator.runup.tacho_dropouts_per_s=2.0",
            "simulator.runup.tacho_glitches_per_s=5.0",
        ],
    );
    let t = truth_peak_rpm(&truth);
    let e = errors(&r, t);
    println!(
        "dropouts: {} dropouts, {} glitches, critical {e:?} against {t:.0} rpm",
        r.speed.tacho_dropouts, r.speed.tacho_glitches
    );
    assert!(r.speed.tacho_dropouts >= 10, "{:?}", r.speed.tacho_dropouts);
    assert!(e.len() == 1 && e[0].1.abs() < 1.0, "{e:?}");

    // the default: 60 rad/s^2 up to 60 krpm, 2 s hold, coast-down at 100 rad/s^2
    let (r, truth) = analyse(6, &[]);
    let t = truth_peak_rpm(&truth);
    let e = errors(&r, t);
    println!("default profile: {e:?} against {t:.0} rpm");
    assert_eq!(e.len(), 2, "run-up and coast-down: {e:?}");
    for (sweep, err) in &e {
        assert!(err.abs() < 1.0, "{sweep}: {err:+.2} %");
    }
    // the online check came as the run-up passed the critical (past its upper half-power
    // speed, about 46 krpm, at 80 s), before 60 krpm (105 s) and the end (170 s)
    let online = &r.online_critical_speeds;
    println!("online check at {:.1} s: {online:?}", online[0].time_s);
    assert_eq!(online.len(), 1, "{online:?}");
    assert!(online[0].passed && online[0].time_s < 90.0, "{online:?}");
    assert!(r.alarms.is_empty(), "{:?}", r.alarms);
}

#[test]
fn two_marks_on_the_shaft_give_the_same_speed_and_critical() {
    let (r, truth) = analyse(1, &[RAMP_314, "channels[0].pulses_per_rev=2"]);
    let t = truth_peak_rpm(&truth);
    let e = errors(&r, t);
    println!(
        "2 pulses a revolution: top speed {:.1} rpm, critical {e:?} against {t:.0} rpm",
        r.speed.max_speed_rpm
    );
    assert!((r.speed.max_speed_rpm / 60_000.0 - 1.0).abs() < 1e-3);
    assert!(e.len() == 1 && e[0].1.abs() < 1.0, "{e:?}");
}

#[test]
fn critical_speed_without_the_tacho_from_the_1x_line() {
    // the tacho sends nothing (a dead sensor, a drive without position feedback)
    let (r, truth) = analyse_channels(7, &[RAMP_314], |c| c != "tacho");
    let t = truth_peak_rpm(&truth);
    let e = errors(&r, t);
    println!(
        "no tacho: {} 1X points from the 1X line, critical {e:?} against {t:.0} rpm",
        r.order_1x.len()
    );
    assert_eq!(r.one_x_source, "vibration");
    assert_eq!(r.speed.estimates.get("tacho"), None);
    assert!(e.len() == 1 && e[0].1.abs() < 1.0, "{e:?}");
    let m = r.critical_speeds[0].measured.as_ref().unwrap();
    assert!(!m.phase_checked && m.phase_shift_deg.is_none(), "{m:?}");
    assert!(r.balance.is_none());
}

#[test]
fn alarms_are_raised_once_each_when_their_limits_are_crossed() {
    // limits set so that this run crosses them: the burst alarm from 0.3 x 152.7 krpm, the
    // separation alarm from 256 krpm / 5, the vibration alarm at 1X over 1 m/s^2, the balance
    // alarm for a grade over G 5 (the rotor has G 9)
    let (r, _) = analyse(
        8,
        &[
            RAMP_314,
            "processing.runup.burst_margin_pct=70.0",
            "acceptance.min_separation_margin_pct=400.0",
            "acceptance.max_one_x=1.0",
            "acceptance.max_balance_grade_mm_s=5.0",
        ],
    );
    for a in &r.alarms {
        println!(
            "{:<18} at {:6.2} s, {:6.0} rpm: {}",
            a.kind, a.time_s, a.speed_rpm, a.message
        );
    }
    let kinds: Vec<&str> = r.alarms.iter().map(|a| a.kind).collect();
    let first = |kind: &str| r.alarms.iter().find(|a| a.kind == kind).unwrap();
    for kind in [
        "burst_limit",
        "separation_margin",
        "vibration",
        "balance_grade",
    ] {
        assert_eq!(
            kinds.iter().filter(|k| **k == kind).count(),
            1,
            "{kind}: {kinds:?}"
        );
    }
    assert!((first("burst_limit").speed_rpm / (0.3 * 152_683.0) - 1.0).abs() < 0.01);
    assert!((first("separation_margin").speed_rpm / (256_072.0 / 5.0) - 1.0).abs() < 0.01);
    // the balance alarm comes before the critical is reached: time to stop and balance
    assert!(first("balance_grade").speed_rpm < 38_000.0);
    assert!(first("vibration").value > 1.0);
}

fn simulate(out: &std::path::Path, effect: Option<&str>) {
    let mut args: Vec<&OsStr> = ["simulate", "--seed", "21", "--set", RAMP_314]
        .iter()
        .map(OsStr::new)
        .collect();
    if let Some(e) = effect {
        args.extend([OsStr::new("--effect"), OsStr::new(e)]);
    }
    args.extend([OsStr::new("-o"), out.as_os_str()]);
    common::run_ok(&args);
}

#[test]
fn accept_passes_on_the_model_and_fails_on_stiffer_supports_naming_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.mcap");
    let stiff = dir.path().join("stiff.mcap");
    simulate(&model, None);
    simulate(&stiff, Some("support_stiffness:scale=1.21"));
    let junit = dir.path().join("accept.xml");

    let out = spinrig()
        .args([
            OsStr::new("accept"),
            OsStr::new("--json"),
            model.as_os_str(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for c in v["checks"].as_array().unwrap() {
        println!("model: {c}");
        assert!(c["passed"].as_bool().unwrap());
        for key in ["name", "measured", "predicted", "limit"] {
            assert!(c.get(key).is_some(), "{key} in {c}");
        }
    }

    let out = spinrig()
        .args([
            OsStr::new("accept"),
            OsStr::new("--json"),
            OsStr::new("--junit"),
            junit.as_os_str(),
            model.as_os_str(),
            stiff.as_os_str(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let failed: Vec<&serde_json::Value> = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| !c["passed"].as_bool().unwrap())
        .collect();
    for c in &failed {
        println!("stiff: {c}");
    }
    let critical = failed
        .iter()
        .find(|c| c["name"] == "critical_speed.run-up.1")
        .expect("the critical speed check fails");
    assert!(critical["file"].as_str().unwrap().ends_with("stiff.mcap"));
    let (m, p) = (
        critical["measured"].as_f64().unwrap(),
        critical["predicted"].as_f64().unwrap(),
    );
    assert!(m / p - 1.0 > 0.05, "{critical}");
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("tests=\"8\""), "{xml}");
    assert!(
        xml.contains("name=\"critical_speed.run-up.1\">\n      <failure"),
        "{xml}"
    );

    // the run-up's plots and tables
    let plots = dir.path().join("plots");
    let csv = dir.path().join("csv");
    common::run_ok(&[
        OsStr::new("export"),
        model.as_os_str(),
        OsStr::new("--plots"),
        plots.as_os_str(),
        OsStr::new("--csv"),
        csv.as_os_str(),
    ]);
    for f in [
        "waterfall.png",
        "campbell.svg",
        "campbell.png",
        "bode.svg",
        "bode.png",
    ] {
        let n = std::fs::metadata(plots.join(f)).unwrap().len();
        assert!(n > 10_000, "{f}: {n} bytes");
    }
    let criticals = std::fs::read_to_string(csv.join("critical_speeds.csv")).unwrap();
    assert!(
        criticals.lines().nth(1).unwrap().starts_with("run-up,"),
        "{criticals}"
    );
    let orders = std::fs::read_to_string(csv.join("orders.csv")).unwrap();
    assert!(
        orders.lines().count() > 1000,
        "{} lines",
        orders.lines().count()
    );

    // bad input: exit 2 and the file named
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, b"not a recording").unwrap();
    let out = spinrig()
        .args([OsStr::new("accept"), bad.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.mcap"));
}

#[test]
fn accept_exits_2_on_a_run_up_with_neither_tacho_nor_1x_line() {
    // no tacho channel (its role changed) and a balanced rotor without broadband forcing: the
    // accelerometer holds noise only
    let dir = tempfile::tempdir().unwrap();
    let quiet = dir.path().join("quiet.mcap");
    let args = [
        "simulate",
        "--seed",
        "3",
        "--set",
        "simulator.runup.profile=[{ramp_to_rpm=20000.0,rate_rad_s2=1000.0}]",
        "--set",
        "channels[0].role=\"force\"",
        "--set",
        "unbalance.balance_grade_mm_s=1e-9",
        "--set",
        "simulator.runup.broadband_force_n=0.0",
        "--set",
        "simulator.runup.two_x_unbalance_ratio=0.0",
    ];
    let mut a: Vec<&OsStr> = args.iter().map(OsStr::new).collect();
    a.extend([OsStr::new("-o"), quiet.as_os_str()]);
    common::run_ok(&a);
    let out = spinrig()
        .args([OsStr::new("accept"), quiet.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("quiet.mcap") && err.contains("neither tacho edges nor a 1X line"),
        "{err}"
    );
    // the report says so too, and judges nothing
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("NOT ANALYSABLE"), "{table}");
    assert!(
        !table.contains("ACCEPTED") && !table.contains("REJECTED"),
        "{table}"
    );
}
