//! `spinrig balance` end to end on the simulated rig: a rotor much worse than its grade,
//! balanced by the model and by influence coefficients, with the simulator making the trial
//! runs and the corrections; the thesis' correction; bad input.

mod common;
use common::spinrig;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The thesis' ramp (4.6) to 60 krpm, past the first critical.
const RAMP: &str =
    "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]";
const ROTOR_MASS_KG: f64 = 0.2435;
const MAX_SPEED_RAD_S: f64 = 150_000.0 * std::f64::consts::PI / 30.0;

struct Dir(PathBuf);
impl Dir {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("spinrig-balance-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Simulates a run-up into `out` (its truth beside it); returns the truth.
fn simulate(out: &Path, seed: u64, sets: &[&str], args: &[&str]) -> Value {
    let truth = out.with_extension("truth.json");
    let mut c = spinrig();
    c.arg("simulate")
        .arg("--seed")
        .arg(seed.to_string())
        .arg("--set")
        .arg(RAMP);
    for s in sets {
        c.arg("--set").arg(s);
    }
    c.args(args).arg("-o").arg(out).arg("--truth").arg(&truth);
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(truth).unwrap()).unwrap()
}

/// A reference run-up (seed 1) and a trial run per plane (seeds 2 and 3, with `trials`), each
/// with `sets` and `extra` arguments: their paths and the reference's truth.
fn three_runs(d: &Dir, sets: &[&str], extra: &[&str], trials: [&str; 2]) -> ([PathBuf; 3], Value) {
    let runs = [
        d.path("ref.mcap"),
        d.path("trial1.mcap"),
        d.path("trial2.mcap"),
    ];
    let truth = simulate(&runs[0], 1, sets, extra);
    for (i, t) in trials.iter().enumerate() {
        simulate(
            &runs[i + 1],
            2 + i as u64,
            sets,
            &[extra, &["--trial-mass", t]].concat(),
        );
    }
    (runs, truth)
}

/// `spinrig balance --json` of `runs`: exit code, JSON (if any), stderr.
fn balance(runs: &[&Path], args: &[&str]) -> (i32, Option<Value>, String) {
    let o = spinrig()
        .arg("balance")
        .arg("--json")
        .args(runs)
        .args(args)
        .output()
        .unwrap();
    let json = serde_json::from_slice(&o.stdout).ok();
    (
        o.status.code().unwrap_or(-1),
        json,
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// The true plane unbalances (g mm, deg) and their grade.
fn truth_planes(t: &Value) -> Vec<(f64, f64)> {
    t["unbalance_planes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["amount_g_mm"].as_f64().unwrap(),
                p["angle_deg"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn grade(planes: &[(f64, f64)]) -> f64 {
    planes.iter().map(|p| p.0 * 1e-6).sum::<f64>() / ROTOR_MASS_KG * MAX_SPEED_RAD_S * 1e3
}

fn found(method: &Value) -> Vec<(f64, f64)> {
    method["planes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["amount_g_mm"].as_f64().unwrap(),
                p["angle_deg"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    ((a - b + 540.0) % 360.0 - 180.0).abs()
}

/// Within 5 % in amount and 5 degrees in angle, plane by plane.
fn assert_recovered(what: &str, got: &[(f64, f64)], truth: &[(f64, f64)]) {
    for (i, (g, t)) in got.iter().zip(truth).enumerate() {
        let amount = (g.0 / t.0 - 1.0).abs();
        let angle = angle_diff_deg(g.1, t.1);
        println!(
            "{what} plane {}: {:.4} g mm at {:.1} deg against {:.4} at {:.1} ({:+.2} %, {:.2} deg)",
            i + 1,
            g.0,
            g.1,
            t.0,
            t.1,
            100.0 * (g.0 / t.0 - 1.0),
            angle
        );
        assert!(
            amount < 0.05 && angle < 5.0,
            "{what} plane {}: {g:?} against {t:?}",
            i + 1
        );
    }
}

/// A rotor at G 40 in the planes (angles drawn from `angle_seed`), with `effect` unmodelled:
/// the influence coefficients from a reference and two trial runs recover it and their
/// correction reaches G 2.5; the model's correction from one run-up, repeated once at most,
/// does too (when `model_must_reach`). Returns the balance JSON of the first three runs.
fn procedure(tag: &str, angle_seed: u64, effect: &[&str], model_must_reach: bool) -> Value {
    let d = Dir::new(tag);
    let rotor = format!("simulator.runup.unbalance={{grade_mm_s=40.0,angle_seed={angle_seed}}}");
    let sets = [rotor.as_str()];
    let ([r0, r1, r2], t0) = three_runs(&d, &sets, effect, ["1:25@0", "2:25@90"]);
    let truth = truth_planes(&t0);
    assert!((grade(&truth) - 40.0).abs() < 0.5, "{}", grade(&truth));
    let (code, b, err) = balance(&[&r0, &r1, &r2], &[]);
    assert_eq!(code, 0, "{err}");
    let b = b.unwrap();
    let ic = &b["influence_coefficients"];
    assert_recovered(&format!("{tag} influence coefficients"), &found(ic), &truth);
    let json = d.path("balance.json");
    std::fs::write(&json, b.to_string()).unwrap();
    // the influence coefficients' correction
    let corrected = simulate(
        &d.path("ic.mcap"),
        4,
        &sets,
        &[effect, &["--correct", json.to_str().unwrap()]].concat(),
    );
    let g_ic = grade(&truth_planes(&corrected));
    println!(
        "{tag}: G {:.2} -> {g_ic:.3} mm/s by the influence coefficients",
        grade(&truth)
    );
    // the check run tells what is left: its model-based grade against the truth's
    let (code, check, err) = balance(&[&d.path("ic.mcap")], &[]);
    assert_eq!(code, 0, "{err}");
    let check = check.unwrap();
    let g_check = check["model"]["grade_mm_s"].as_f64().unwrap();
    println!(
        "{tag}: the check run finds G {g_check:.3} (truth {g_ic:.3}), chi2 {:.2}",
        check["model_reduced_chi2"]
    );
    if effect.is_empty() {
        assert!((g_check - g_ic).abs() < 0.5, "{g_check} against {g_ic}");
    }
    assert!(
        g_ic < 2.5,
        "{tag}: G {g_ic} after the influence coefficients' correction"
    );
    // the model's, from one run-up, then once more from the corrected rotor's run-up
    let mut corrections = vec![json.clone()];
    let mut by_model = vec![grade(&truth)];
    for round in 1..=2usize {
        let mut args: Vec<String> = effect.iter().map(|s| s.to_string()).collect();
        args.extend(["--correct-by".into(), "model".into()]);
        for c in &corrections {
            args.extend(["--correct".into(), c.to_str().unwrap().into()]);
        }
        let run = d.path(&format!("model{round}.mcap"));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let t = simulate(&run, 10 + round as u64, &sets, &args);
        by_model.push(grade(&truth_planes(&t)));
        if by_model[round] < 2.5 || round == 2 {
            break;
        }
        let (code, b, err) = balance(&[&run], &[]);
        assert_eq!(code, 0, "{err}");
        let next = d.path(&format!("balance-model{round}.json"));
        std::fs::write(&next, b.unwrap().to_string()).unwrap();
        corrections.push(next);
    }
    println!("{tag}: G by the model's corrections {by_model:.3?}");
    if model_must_reach {
        assert!(by_model.last().unwrap() < &2.5, "{tag}: {by_model:?}");
    }
    b
}

#[test]
fn a_rotor_at_g40_is_balanced_below_g2_5_by_either_method() {
    for (tag, seed) in [("seed7", 7), ("seed12", 12)] {
        let b = procedure(tag, seed, &[], true);
        // the model holds: its coefficients and the measured ones agree
        for c in b["coefficients_against_model"].as_array().unwrap() {
            let ratio = c["median_magnitude_ratio"].as_f64().unwrap();
            let phase = c["median_phase_difference_deg"].as_f64().unwrap();
            let rms = c["rms_relative_difference"].as_f64().unwrap();
            println!(
                "{tag} plane {}: coefficients x{ratio:.3}, {phase:+.1} deg, {rms:.3} rms",
                c["plane"]
            );
            assert!(
                (ratio - 1.0).abs() < 0.05 && phase.abs() < 5.0 && rms < 0.15,
                "{c}"
            );
        }
    }
}

#[test]
fn with_the_o_rings_30_percent_stiffer_the_influence_coefficients_still_balance() {
    let b = procedure(
        "stiff",
        5,
        &["--effect", "support_stiffness:scale=1.3"],
        false,
    );
    // the model's coefficients are off: a sim-to-real gap the command shows
    for c in b["coefficients_against_model"].as_array().unwrap() {
        let rms = c["rms_relative_difference"].as_f64().unwrap();
        println!(
            "plane {}: |measured/model - 1| {rms:.3} rms, {:.3} at {} rpm",
            c["plane"], c["max_relative_difference"], c["max_relative_difference_rpm"]
        );
        assert!(rms > 0.3, "{c}");
    }
    // and the model-based correction is flagged as not to be trusted
    let m = &b["model"];
    println!(
        "the model-based estimate: G {:.1}, residual G {:.2}, meets the target: {}",
        m["grade_mm_s"], m["residual_grade_mm_s"], m["meets_target"]
    );
    assert_eq!(m["meets_target"], false);
    let warnings = b["warnings"].to_string();
    assert!(
        warnings.contains("the model does not hold") && warnings.contains("sim-to-real gap"),
        "{warnings}"
    );
}

#[test]
fn the_thesis_correction_is_recovered() {
    // 4.7.1: 142 mg at 37 deg and 160 mg at 240 deg removed at r = 14 mm on the disks; the
    // unbalance that asks for it is that mass times the radius at the same angles
    let d = Dir::new("thesis");
    let rotor = "simulator.runup.unbalance={amount_g_mm=[1.988,2.24],angle_deg=[37.0,240.0]}";
    let ([r0, r1, r2], _) = three_runs(&d, &[rotor], &[], ["1:100@0", "2:100@180"]);
    let (code, b, err) = balance(&[&r0, &r1, &r2], &[]);
    assert_eq!(code, 0, "{err}");
    let b = b.unwrap();
    for (method, tol_pct) in [("influence_coefficients", 5.0), ("model", 10.0)] {
        for (p, (mass, angle)) in b[method]["planes"]
            .as_array()
            .unwrap()
            .iter()
            .zip([(142.0, 37.0), (160.0, 240.0)])
        {
            let m = p["correction_mass_mg"].as_f64().unwrap();
            let a = p["correction_angle_deg"].as_f64().unwrap();
            println!("{method}: remove {m:.1} mg at {a:.1} deg (thesis {mass} mg at {angle} deg)");
            assert_eq!(p["correction"], "remove");
            assert!(
                (m / mass - 1.0).abs() * 100.0 < tol_pct && angle_diff_deg(a, angle) < 5.0,
                "{method}: {p}"
            );
        }
    }
}

#[test]
fn bad_runs_are_refused_naming_the_file_and_the_reason() {
    let d = Dir::new("bad");
    let rotor = "simulator.runup.unbalance={grade_mm_s=40.0,angle_seed=3}";
    let ([r0, r1, r2], _) = three_runs(&d, &[rotor], &[], ["1:25@0", "2:25@90"]);
    let refused = |runs: &[&Path], args: &[&str], file: &Path, why: &str| {
        let (code, json, err) = balance(runs, args);
        println!("{err}");
        assert_eq!(code, 2, "{err}");
        assert!(json.is_none());
        assert!(
            err.contains(file.to_str().unwrap()) && err.contains(why),
            "{err}"
        );
    };
    // a trial run simulated with `sets` and `extra` into `name`
    let run = |name: &str, seed: u64, sets: &[&str], extra: &[&str]| {
        let p = d.path(name);
        simulate(&p, seed, &[&[rotor], sets].concat(), extra);
        p
    };
    // a trial run without a trial mass
    let plain = run("plain.mcap", 4, &[], &[]);
    refused(&[&r0, &r1, &plain], &[], &plain, "without a trial mass");
    // a trial run of another rotor (a thinner active part)
    let other = run(
        "other.mcap",
        5,
        &["active_part.outer_diameter_mm=34.0"],
        &["--trial-mass", "2:25@90"],
    );
    refused(&[&r0, &r1, &other], &[], &other, "another rotor");
    // of another rig
    let rig = run(
        "rig.mcap",
        6,
        &["rig.name=\"bench-2\""],
        &["--trial-mass", "2:25@90"],
    );
    refused(&[&r0, &r1, &rig], &[], &rig, "of rig 'bench-2'");
    // a trial run that does not reach the band
    let slow = d.path("slow.mcap");
    let o = spinrig()
        .args(["simulate", "--seed", "7", "--set", rotor, "--set"])
        .arg("simulator.runup.profile=[{ramp_to_rpm=1500.0,rate_rad_s2=314.16},{hold_s=0.5}]")
        .args(["--trial-mass", "2:25@90", "-o"])
        .arg(&slow)
        .output()
        .unwrap();
    assert!(o.status.success());
    // as the reference too: the model-based method has nothing to fit below the band
    refused(&[&slow], &[], &slow, "does not reach the balancing band");
    refused(
        &[&r0, &r1, &slow],
        &[],
        &slow,
        "does not reach the balancing band",
    );
    // a trial mass that moved nothing
    let tiny = run("tiny.mcap", 8, &[], &["--trial-mass", "2:0.001@90"]);
    refused(&[&r0, &r1, &tiny], &[], &tiny, "moved nothing");
    // a trial mass that moved the 1X, but by less than the usual 30 % or 30 deg: a warning
    let small = run("small.mcap", 9, &[], &["--trial-mass", "2:3@90"]);
    let (code, b, err) = balance(&[&r0, &r1, &small], &[]);
    assert_eq!(code, 0, "{err}");
    let b = b.unwrap();
    let e = &b["influence_coefficients"]["trial_effects"][1];
    println!("a 3 mg trial: {e}");
    assert_eq!(e["enough"], false, "{e}");
    assert!(
        b["warnings"]
            .to_string()
            .contains("too little to calibrate"),
        "{}",
        b["warnings"]
    );
    // trial masses on the command line: one per trial run
    let (code, _, err) = balance(&[&r0, &r1, &r2], &["--trial-mass", "1:25@0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--trial-mass"), "{err}");
    // the command line's trial masses win over the metadata's
    let (code, b, err) = balance(
        &[&r0, &r1, &r2],
        &["--trial-mass", "1:25@0", "--trial-mass", "2:25@90"],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(b.unwrap()["trials"][1]["from"], "command line");
}

#[test]
fn the_live_balance_messages_carry_the_correction_as_it_converges() {
    use spinrig::analysis::{ResultMessage, RunupAnalysis};
    use spinrig::config::RigConfig;
    use spinrig::source::sim::{SimOptions, Simulation};
    let path = common::config_path("etc-prototype.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let sets: Vec<String> = [
        RAMP,
        "simulator.runup.unbalance={grade_mm_s=40.0,angle_seed=7}",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let text = spinrig::config::apply_overrides(&text, &path, &sets).unwrap();
    let cfg = RigConfig::parse(&text, &path).unwrap();
    let sim = Simulation::new(
        &cfg,
        &text,
        &SimOptions {
            seed: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    let truth = truth_planes(&sim.truth().unwrap());
    let mut a = RunupAnalysis::new(&spinrig::rig::RigModel::build(&cfg).unwrap()).unwrap();
    let mut out = Vec::new();
    let mut seen = Vec::new();
    for b in sim {
        a.push(&b, &mut out);
        for (topic, m) in out.drain(..) {
            if let (true, ResultMessage::Balance(e)) = (topic == "/spinrig/balance", m) {
                seen.push(e);
            }
        }
    }
    assert!(seen.len() >= 3, "{} balance messages", seen.len());
    let (first, last) = (&seen[0], &seen[seen.len() - 1]);
    for (i, p) in last.planes.iter().enumerate() {
        let (amount, angle) = truth[i];
        println!(
            "plane {}: first {:.1} +/- {:.1} mg, last {:.1} +/- {:.1} mg at {:.1} deg ({}; truth {:.1} mg at {:.1})",
            i + 1,
            first.planes[i].correction_mass_mg,
            first.planes[i].correction_mass_std_mg,
            p.correction_mass_mg,
            p.correction_mass_std_mg,
            p.correction_angle_deg,
            p.correction,
            amount / 14.0 * 1e3,
            angle
        );
        assert_eq!(p.correction, "remove");
        assert!(
            (p.correction_mass_mg / (amount / 14.0 * 1e3) - 1.0).abs() < 0.1,
            "{p:?}"
        );
        assert!(angle_diff_deg(p.correction_angle_deg, angle) < 5.0, "{p:?}");
        // each estimate states its spread, so the operator sees when the run has told enough
        assert!(
            seen.iter()
                .all(|e| e.planes[i].correction_mass_std_mg > 0.0)
        );
    }
    println!(
        "{} messages; residual G {:.2} -> {:.2} mm/s (target {}, met at the end: {})",
        seen.len(),
        first.residual_grade_mm_s,
        last.residual_grade_mm_s,
        last.target_grade_mm_s,
        last.meets_target
    );
    assert!(last.meets_target && last.target_grade_mm_s == 2.5);
}
