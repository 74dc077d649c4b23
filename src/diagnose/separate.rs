//! Which test would tell confounded candidates apart: each fitted candidate's prediction of
//! tests not (or not only) in the data, compared in units of the model's accuracy; the test
//! whose predictions differ most for the worst-separated pair is suggested. Pure numerics.
//!
//! Tests considered: a hammer test on the free-free rotor (its elastic modes in the hammer
//! band), a spin-up with the machine energised (the critical speeds of the design unbalance
//! and their amplification factors), a coast-down with the machine not energised (the same,
//! without magnetic pull), and a spin-up with the O-rings 20 K warmer. A test of a kind the
//! sessions already hold (a hammer test, a spin-up) is not suggested: it is in the data that
//! could not tell the candidates apart.

use super::gap::floor_rel;
use super::observe::MeasuredSession;
use super::report::CandidateReport;
use crate::analysis::runup::RunupModel;
use crate::config::DiagnosisSection;
use crate::config::RigConfig;
use crate::effects::Effect;
use crate::fem::modes::FreeFreeModes;
use crate::rig::RigModel;
use crate::session::TestKind;

/// Separation (in the model's standard deviations) a test must reach to be suggested.
const MIN_SEPARATION_SIGMAS: f64 = 3.0;
/// Warming of the O-rings in the temperature test, K.
const WARMER_K: f64 = 20.0;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Test {
    FreeFree,
    Energised,
    NotEnergised,
    Warmer,
}

impl Test {
    fn describe(self) -> &'static str {
        match self {
            Test::FreeFree => "a hammer test on the free-free rotor",
            Test::Energised => "a spin-up with the machine energised",
            Test::NotEnergised => "a coast-down with the machine not energised",
            Test::Warmer => "a spin-up with the O-rings 20 K warmer",
        }
    }
}

/// Named predictions (observable, value) of `test` for the rig `config` with `effects`.
fn predict(config: &RigConfig, effects: &[Effect], test: Test) -> Option<Vec<(String, f64)>> {
    let mut c = config.clone();
    let apply = |c: &mut RigConfig, kind: TestKind| -> Option<()> {
        for e in effects {
            e.apply(c, kind).ok()?;
        }
        Some(())
    };
    match test {
        Test::FreeFree => {
            apply(&mut c, TestKind::Hammer)?;
            let rotor = RigModel::build(&c).ok()?.free_rotor();
            let band = c.processing.hammer.band_hz;
            let modes = FreeFreeModes::of(&rotor).ok()?;
            return Some(
                modes
                    .elastic_freqs_hz()
                    .iter()
                    .filter(|&&f| f >= band[0] && f <= band[1])
                    .enumerate()
                    .map(|(i, &f)| (format!("free_free.mode{}.freq_hz", i + 1), f))
                    .collect(),
            );
        }
        // a config that is not a run-up's still holds the magnetic pull off
        Test::NotEnergised => apply(&mut c, TestKind::Hammer)?,
        Test::Energised => apply(&mut c, TestKind::Runup)?,
        Test::Warmer => {
            // the O-rings warmer than the fit found them, or than nominal
            let warmer = |e: &Effect| match *e {
                Effect::SupportTemperature { delta_c } => Effect::SupportTemperature {
                    delta_c: delta_c + WARMER_K,
                },
                _ => e.clone(),
            };
            for e in effects {
                warmer(e).apply(&mut c, TestKind::Runup).ok()?;
            }
            if !effects
                .iter()
                .any(|e| matches!(e, Effect::SupportTemperature { .. }))
            {
                Effect::SupportTemperature { delta_c: WARMER_K }
                    .apply(&mut c, TestKind::Runup)
                    .ok()?;
            }
        }
    }
    if c.supports.is_empty() {
        return None;
    }
    let top = c.rig.max_speed_rpm?;
    let model = RunupModel::for_response(&RigModel::build(&c).ok()?, top).ok()?;
    let mut out = Vec::new();
    for (i, k) in model.design_criticals().iter().enumerate() {
        out.push((format!("critical.{}.speed_rpm", i + 1), k.speed_rpm));
        if let Some(af) = k.amplification_factor {
            out.push((format!("critical.{}.amplification_factor", i + 1), af));
        }
    }
    Some(out)
}

/// Largest difference between two predictions in the model-form floor's standard deviations
/// (an observable one of them lacks, a critical speed that appears or goes, counts as
/// separated).
fn separation(a: &[(String, f64)], b: &[(String, f64)], d: &DiagnosisSection) -> f64 {
    let mut best: f64 = 0.0;
    for (name, x) in a {
        match b.iter().find(|(n, _)| n == name) {
            Some((_, y)) => {
                let std = floor_rel(name, d) * 0.5 * (x.abs() + y.abs());
                best = best.max((x - y).abs() / std.max(f64::MIN_POSITIVE));
            }
            None if name.ends_with(".speed_rpm") => best = f64::INFINITY,
            None => {}
        }
    }
    best
}

/// The test to suggest for `confounded` candidates (two or more), as a sentence.
pub fn suggest(sessions: &[MeasuredSession], confounded: &[&CandidateReport]) -> String {
    // a supported rig's config predicts every test; a free rotor's only the hammer test
    let config = sessions
        .iter()
        .map(|s| &s.config)
        .find(|c| !c.supports.is_empty())
        .or_else(|| sessions.first().map(|s| &s.config));
    let Some(config) = config else {
        return "no test can be predicted without a session".into();
    };
    let effects: Vec<(&str, &[Effect])> = confounded
        .iter()
        .filter(|c| !c.fitted_effects.is_empty())
        .map(|c| (c.effect.as_str(), c.fitted_effects.as_slice()))
        .collect();
    // a test of a kind the sessions already hold is not suggested: its data are in the fit,
    // and they did not tell the candidates apart
    let held = |kind: TestKind| sessions.iter().any(|s| s.test() == kind);
    let mut scores = Vec::new();
    for test in [
        Test::FreeFree,
        Test::NotEnergised,
        Test::Warmer,
        Test::Energised,
    ]
    .into_iter()
    .filter(|t| match t {
        Test::FreeFree => !held(TestKind::Hammer),
        Test::Energised => !held(TestKind::Runup),
        Test::NotEnergised | Test::Warmer => true,
    }) {
        let predictions: Option<Vec<Vec<(String, f64)>>> = effects
            .iter()
            .map(|(_, e)| predict(config, e, test))
            .collect();
        let Some(p) = predictions else { continue };
        // the worst-separated pair decides
        let mut worst = f64::INFINITY;
        let mut pair = ("", "");
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let d = &config.diagnosis;
                let s = separation(&p[i], &p[j], d).max(separation(&p[j], &p[i], d));
                if s < worst {
                    worst = s;
                    pair = (effects[i].0, effects[j].0);
                }
            }
        }
        scores.push((test, worst, pair));
    }
    let Some(&(test, sigmas, pair)) = scores.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
        return "no test of the library can be predicted for this rig".into();
    };
    let how = |s: f64| {
        if s.is_infinite() {
            "a critical speed that one predicts and the other does not".to_string()
        } else {
            format!("{s:.1} sigma of the model's accuracy")
        }
    };
    if sigmas < MIN_SEPARATION_SIGMAS {
        return format!(
            "none of the tests considered separates them: the best, {}, leaves {} and {} {} apart",
            test.describe(),
            pair.0,
            pair.1,
            how(sigmas)
        );
    }
    format!(
        "{}: its predictions differ by at least {} between any two of them",
        test.describe(),
        how(sigmas)
    )
}
