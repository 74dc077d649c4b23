//! `spinrig diagnose --blind N --seed S`: the diagnosis checked on data whose effect it is not
//! told. Each case is a rotor drawn at random (nuisance: Young's modulus, density and
//! diameters each uniform within +/-2 %, sensor noise 0.5 to 2 times the config's) with a
//! hidden effect (a library effect of random kind and size, none, two of them, or one outside
//! the library: a shaft segment machined 4-8 % thin). Four sessions are simulated of it: a
//! hammer test and a spin-up that the diagnosis sees (analysed against the nominal embedded
//! configs, exactly as recordings would be), and a second hammer test (other hits) and a
//! second spin-up (other ramp) that it never sees, on which the fitted effect is validated.
//! Sessions are simulated and analysed in memory (the recording code path is the replay's;
//! here nothing is written).
//!
//! By default the cases are realistic (`Realism`): each draws what a real rig does not tell
//! the model, so that the simulator stops sharing the diagnosis' assumptions: every free-free
//! mode's damping over the range of real rotors, DAQ noise up to 30 times the config's, the
//! hit and the accelerometer placed a millimetre or so from where the session record says,
//! the response channel's sensitivity a few percent off, and hits that overload the force
//! channel. `--ideal` runs the earlier cases, whose truth damps, places and senses exactly as
//! the model assumes.

use crate::config::RigConfig;
use crate::diagnose::fit::{diagnose_with, gap_pct};
use crate::diagnose::observe::{
    Baseline, MeasuredSession, Measurement, NUISANCES, Scope, observe_with,
};
use crate::effects::{Effect, End, NAMES};
use crate::pipeline::{ChosenConfig, Processing, SessionResults};
use crate::rng::Rng;
use crate::session::TestKind;
use crate::source::sim::{SimOptions, Simulation};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

mod draw;
mod score;

use draw::*;
use score::score;

const HAMMER_TOML: &str = include_str!("../../rig-configs/free-free.toml");
const RUNUP_TOML: &str = include_str!("../../rig-configs/etc-prototype.toml");
/// Spin-ups of the cases: to 60 krpm (past the first critical near 38.5 krpm) at about
/// 3000 rpm/s, and the withheld one to 55 krpm at 2000 rpm/s.
const RAMPS: [&str; 2] = [
    "[{ramp_to_rpm = 60000.0, rate_rad_s2 = 314.16}, {hold_s = 0.5}]",
    "[{ramp_to_rpm = 55000.0, rate_rad_s2 = 209.44}, {hold_s = 0.5}]",
];
/// A case's effect must move the diagnosed observables by this chi-square (5 sigma) to count
/// as detectable.
const DETECTABLE_CHI2: f64 = 25.0;

/// What was hidden in a case.
#[derive(Clone, Debug, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Hidden {
    None,
    Single(Effect),
    Two(Effect, Effect),
    /// Outside the library: a shaft segment's outer diameter scaled by `1 - thinner`.
    ThinSegment {
        segment: usize,
        thinner: f64,
    },
}

impl Hidden {
    fn class(&self) -> String {
        match self {
            Hidden::None => "none".into(),
            Hidden::Single(e) => e.name().into(),
            Hidden::Two(..) => "two effects".into(),
            Hidden::ThinSegment { .. } => "outside library".into(),
        }
    }
}

/// What a real rig does not tell the model, drawn per realistic case.
#[derive(Clone, Debug, Serialize)]
pub struct Realism {
    /// Damping ratio of each elastic free-free mode in order (log-uniform, 0.1 to 0.6 %;
    /// the model's `eta / 2` is 0.05 %).
    pub modal_damping_ratios: Vec<f64>,
    /// On every channel's noise, on top of the nominal spread (log-uniform, 1 to 30).
    pub noise_scale: f64,
    /// Each measurement point's true position less the one recorded, mm (normal, 1 mm; kept
    /// on the shaft); a point mass at a point (the accelerometer) goes with it.
    pub placement_error_mm: Vec<f64>,
    /// Relative error of the response channel's sensitivity (uniform, +/- 5 %).
    pub gain_error: f64,
    /// Share of the hits that overload the force channel (the trigger must reject them).
    pub overload_rate: f64,
}

impl Realism {
    fn draw(rng: &mut Rng, points: usize) -> Self {
        Self {
            modal_damping_ratios: (0..6).map(|_| log_uniform(rng, 1e-3, 6e-3)).collect(),
            noise_scale: log_uniform(rng, 1.0, 30.0),
            placement_error_mm: (0..points).map(|_| rng.normal()).collect(),
            gain_error: rng.range(-0.05, 0.05),
            overload_rate: 0.15,
        }
    }

    /// The true rig of a session: damping, noise, placement and overloads applied.
    fn apply(&self, c: &mut RigConfig) {
        for ch in &mut c.channels {
            ch.noise_rms *= self.noise_scale;
        }
        let length_mm = c.shaft_length_mm();
        let moved: Vec<(f64, f64)> = c
            .measurement_points
            .iter_mut()
            .zip(&self.placement_error_mm)
            .map(|(p, e)| {
                let was = p.position_mm;
                p.position_mm = (was + e).clamp(0.0, length_mm);
                (was, p.position_mm)
            })
            .collect();
        for m in &mut c.point_masses {
            if let Some(&(_, now)) = moved
                .iter()
                .find(|(was, _)| (*was - m.position_mm).abs() < 1e-9)
            {
                m.position_mm = now;
            }
        }
        if let Some(h) = c.simulator.as_mut().and_then(|s| s.hammer.as_mut()) {
            h.modal_damping_ratios = self.modal_damping_ratios.clone();
            h.overload_rate = self.overload_rate;
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct CaseReport {
    pub case: usize,
    pub hidden: Hidden,
    /// What the realistic case drew (none: an ideal case).
    pub realism: Option<Realism>,
    pub class: String,
    /// Nuisance drawn: E, density, diameters, relative; noise scale.
    pub nuisance: [f64; 4],
    /// Chi-square by which the hidden effect alone moves the diagnosed observables.
    pub effect_chi2: Option<f64>,
    pub detectable: bool,
    pub verdict: String,
    pub best: Option<String>,
    pub confounded_with: Vec<String>,
    /// Relative error of the best candidate's first parameter when it names the truth.
    pub parameter_error: Option<f64>,
    /// rms error % of the withheld sessions' gap before and after the best candidate's fit.
    pub withheld_gap_before_pct: Option<f64>,
    pub withheld_gap_after_pct: Option<f64>,
    pub seconds: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct BlindReport {
    pub seed: u64,
    pub cases: Vec<CaseReport>,
    /// Truth class -> verdict -> count.
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    pub identifiable_single: usize,
    /// The best-ranked candidate names the truth, on detectable single-effect cases.
    pub top1_accuracy: Option<f64>,
    /// Detectable single-effect cases whose best candidate is wrong and the truth is not in
    /// the confounded set the verdict declared.
    pub undeclared_confusions: usize,
    pub median_parameter_error: Option<f64>,
    /// Median of `1 - after / before` on the withheld sessions, detectable single-effect
    /// cases named right.
    pub median_withheld_shrink: Option<f64>,
    pub no_effect_cases: usize,
    pub none_rate: Option<f64>,
    /// Cases outside the library (a segment machined thin), and how many of them the verdict
    /// named as one library effect alone (`explained`: confidently wrong).
    pub outside_library_cases: usize,
    pub outside_library_named: usize,
    /// Whether the cases were realistic (`Realism`) or ideal.
    pub realistic: bool,
    /// Cases with two effects (no target): the verdict names the pair (either order), names
    /// another pair, names one of the two alone, or is `ambiguous` with the pair first.
    pub two_effect_cases: usize,
    pub two_effects_pair_named: usize,
    pub two_effects_other_pair: usize,
    pub two_effects_one_named: usize,
    pub two_effects_pair_first_ambiguous: usize,
    pub wall_time_s: f64,
}

/// Why a blind case, or the run, failed.
#[derive(Debug, thiserror::Error)]
pub enum BlindError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Effect(#[from] crate::effects::EffectError),
    #[error(transparent)]
    Sim(#[from] crate::source::sim::SimError),
    #[error(transparent)]
    Pipeline(#[from] crate::pipeline::PipelineError),
    #[error(transparent)]
    Diagnose(#[from] crate::diagnose::DiagnoseError),
    /// The embedded nominal configs do not describe the session a case needs.
    #[error("{0}")]
    Setup(&'static str),
    #[error("blind case {index}: {source}")]
    Case {
        index: usize,
        source: Box<BlindError>,
    },
    #[error("a blind worker panicked")]
    Worker,
}

fn parse(text: &str, name: &str) -> Result<RigConfig, BlindError> {
    Ok(RigConfig::parse(text, std::path::Path::new(name))?)
}

/// Simulates one session of the true rig and analyses it against the nominal config, at the
/// points the nominal config names (where the operator believes the hits and the sensor
/// are); the response channel's samples times `gain` (its sensitivity's error).
fn session(
    nominal: &RigConfig,
    nominal_toml: &str,
    truth: &RigConfig,
    seed: u64,
    label: &str,
    gain: f64,
) -> Result<MeasuredSession, BlindError> {
    let hammer = truth
        .test
        .as_ref()
        .is_some_and(|t| t.kind == TestKind::Hammer);
    let options = SimOptions {
        seed: Some(seed),
        hits: hammer.then_some(6),
        ..Default::default()
    };
    let sim = Simulation::new(truth, nominal_toml, &options)?;
    let response = nominal
        .channel(crate::signal::ChannelRole::Response)
        .map(|c| c.name.clone())
        .unwrap_or_default();
    // the operator's session: the points where the nominal config says the hits and the
    // sensor are
    let mut session = sim.session();
    if session.test == TestKind::Hammer {
        let point = |name: Option<&String>| {
            name.and_then(|n| nominal.point_mm(n))
                .ok_or(BlindError::Setup(
                    "the nominal config names no such test point",
                ))
        };
        let t = nominal
            .test
            .as_ref()
            .ok_or(BlindError::Setup("the nominal config has no [test]"))?;
        session.excitation_point_mm = Some(point(t.excitation_point.as_ref())?);
        session.response_point_mm = Some(point(t.response_point.as_ref())?);
    }
    let chosen = ChosenConfig::new(nominal.clone(), nominal_toml, "the nominal config");
    let mut processing = Processing::new(&chosen, &session, false)?;
    let mut out = Vec::new();
    for mut block in sim {
        if block.channel == response && gain != 1.0 {
            block
                .samples
                .iter_mut()
                .for_each(|x| *x = (f64::from(*x) * gain) as f32);
        }
        processing.push(&block, &mut out)?;
    }
    let measurement = match processing.finish(&mut out)? {
        SessionResults::Hammer(results) => {
            let (excitation_mm, response_mm) = session
                .points()
                .ok()
                .flatten()
                .ok_or(BlindError::Setup("the hammer session has no points"))?;
            Measurement::Hammer {
                results,
                excitation_mm,
                response_mm,
            }
        }
        SessionResults::Runup(r) => Measurement::Runup(r),
    };
    Ok(MeasuredSession {
        label: label.into(),
        config: nominal.clone(),
        nominal: Some(Arc::clone(processing.model())),
        measurement,
    })
}

fn with_ramp(toml_text: &str, ramp: &str) -> Result<(RigConfig, String), BlindError> {
    let origin = std::path::PathBuf::from("etc-prototype.toml");
    let text = crate::config::apply_overrides(
        toml_text,
        &origin,
        &[format!("simulator.runup.profile={ramp}")],
    )?;
    Ok((parse(&text, "etc-prototype.toml")?, text))
}

/// The embedded nominal rigs of the cases: the free-free rotor and the two spin-ups.
struct Rigs {
    hammer: RigConfig,
    /// (config, its TOML) per ramp of `RAMPS`.
    runups: [(RigConfig, String); 2],
}

impl Rigs {
    fn new() -> Result<Self, BlindError> {
        Ok(Self {
            hammer: parse(HAMMER_TOML, "free-free.toml")?,
            runups: [
                with_ramp(RUNUP_TOML, RAMPS[0])?,
                with_ramp(RUNUP_TOML, RAMPS[1])?,
            ],
        })
    }
}

/// One case, diagnosed, with the diagnosis itself.
fn run_case(
    index: usize,
    seed: u64,
    rigs: &Rigs,
    realistic: bool,
) -> Result<(CaseReport, crate::diagnose::fit::Diagnosis), BlindError> {
    let started = std::time::Instant::now();
    let mut rng = Rng::fork(seed, index as u64);
    let hammer = &rigs.hammer;
    let [(runup, runup_text), (runup_b, runup_b_text)] = &rigs.runups;
    let shaft_mm = hammer.shaft_length_mm();
    let roll = rng.uniform();
    let hidden = if roll < 0.6 {
        let kind = pick(&mut rng, NAMES.len());
        Hidden::Single(draw_effect(&mut rng, kind, shaft_mm))
    } else if roll < 0.75 {
        Hidden::None
    } else if roll < 0.875 {
        let a = pick(&mut rng, NAMES.len());
        let b = (a + 1 + pick(&mut rng, NAMES.len() - 1)) % NAMES.len();
        Hidden::Two(
            draw_effect(&mut rng, a, shaft_mm),
            draw_effect(&mut rng, b, shaft_mm),
        )
    } else {
        Hidden::ThinSegment {
            segment: pick(&mut rng, hammer.shaft.segments.len()),
            thinner: rng.range(0.04, 0.08),
        }
    };
    let nuisance = [
        rng.range(-0.02, 0.02),
        rng.range(-0.02, 0.02),
        rng.range(-0.02, 0.02),
        log_uniform(&mut rng, 0.5, 2.0),
    ];
    let s0 = seed.wrapping_mul(1000).wrapping_add(10 * index as u64);
    // drawn from a stream of its own, so that the ideal cases stay what they were
    let realism = realistic.then(|| {
        Realism::draw(
            &mut Rng::fork(seed ^ 0x7ea1, index as u64),
            hammer.measurement_points.len(),
        )
    });
    let truth = |nominal: &RigConfig, test| -> Result<RigConfig, BlindError> {
        let mut c = true_config(nominal, &hidden, &nuisance, test)?;
        if let Some(r) = &realism {
            r.apply(&mut c);
        }
        Ok(c)
    };
    let (th, tr, tr_b) = (
        truth(hammer, TestKind::Hammer)?,
        truth(runup, TestKind::Runup)?,
        truth(runup_b, TestKind::Runup)?,
    );
    let gain = 1.0 + realism.as_ref().map_or(0.0, |r| r.gain_error);
    let seen = vec![
        session(hammer, HAMMER_TOML, &th, s0 + 1, "hammer", gain)?,
        session(runup, runup_text, &tr, s0 + 2, "run-up", gain)?,
    ];
    let withheld = vec![
        session(hammer, HAMMER_TOML, &th, s0 + 3, "hammer (withheld)", gain)?,
        session(
            runup_b,
            runup_b_text,
            &tr_b,
            s0 + 4,
            "run-up (withheld)",
            gain,
        )?,
    ];
    let base = Baseline::new(&seen)?;
    let d = diagnose_with(&seen, &base)?;
    let truth_effect = match &hidden {
        Hidden::Single(e) => Some(e),
        _ => None,
    };
    // how far the hidden effect alone moves what the diagnosis sees (the truth is used only
    // here, for scoring)
    let effect_chi2 = truth_effect.and_then(|e| shift_chi2(&seen, &base, e));
    let detectable = effect_chi2.is_some_and(|c| c >= DETECTABLE_CHI2);
    let best = d
        .candidates
        .iter()
        .find(|c| Some(c.effect.as_str()) == d.verdict.best.as_deref());
    let fitted: &[Effect] = best.map_or(&[], |b| b.fitted_effects.as_slice());
    let parameter_error = match (truth_effect, fitted) {
        (Some(t), [f]) if t.name() == f.name() => {
            let (a, b) = (first_parameter(t), first_parameter(f));
            Some((b - a).abs() / a.abs().max(f64::MIN_POSITIVE))
        }
        _ => None,
    };
    let (wb, wa) = withheld_gap(&withheld, fitted)?;
    let report = CaseReport {
        case: index,
        class: hidden.class(),
        hidden,
        realism,
        nuisance,
        effect_chi2,
        detectable,
        verdict: d.verdict.effect.clone(),
        best: d.verdict.best.clone(),
        confounded_with: d.verdict.confounded_with.clone(),
        parameter_error,
        withheld_gap_before_pct: wb,
        withheld_gap_after_pct: wa,
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok((report, d))
}

/// Case `index` of the blind run of `seed`, with its whole diagnosis (what `--blind N
/// --seed S` scored it on).
pub fn case(
    index: usize,
    seed: u64,
    realistic: bool,
) -> Result<(CaseReport, crate::diagnose::fit::Diagnosis), BlindError> {
    let rigs = Rigs::new()?;
    quietly(|| run_case(index, seed, &rigs, realistic))
}

/// `work` without its logs: a blind case's own analysis (the alarms of its hidden rotor,
/// which its results hold) is not its reader's concern; only the outcome is logged.
fn quietly<T>(work: impl FnOnce() -> T) -> T {
    tracing::subscriber::with_default(tracing::subscriber::NoSubscriber::default(), work)
}

/// Chi-square of the change an effect makes to the predicted observables; infinite when the
/// model with it loses an observable the measurement holds (a mode or a peak gone is as
/// detectable as it gets). `None`: the model with it cannot be evaluated.
fn shift_chi2(sessions: &[MeasuredSession], base: &Baseline, e: &Effect) -> Option<f64> {
    let changed = observe_with(
        sessions,
        std::slice::from_ref(e),
        &vec![true; sessions.len()],
        Scope::Fitted,
    )
    .ok()?;
    let Some(predicted) = base.predicted_with(&changed) else {
        return Some(f64::INFINITY);
    };
    let delta = predicted - &base.predicted;
    Some(base.chol_l.solve_lower_triangular(&delta)?.norm_squared())
}

/// The withheld sessions' gap (rms error % of their significant observables) against the
/// nominal model and with `effects` added (none: the nominal model).
fn withheld_gap(
    withheld: &[MeasuredSession],
    effects: &[Effect],
) -> Result<(Option<f64>, Option<f64>), BlindError> {
    let base = Baseline::new(withheld)?;
    let significant = base.significant();
    let Some(before) = gap_pct(&base, &base.predicted, &significant) else {
        return Ok((None, None));
    };
    if effects.is_empty() {
        return Ok((Some(before), Some(before)));
    }
    let changed = observe_with(
        withheld,
        effects,
        &vec![true; withheld.len()],
        Scope::Fitted,
    )?;
    let after = base
        .predicted_with(&changed)
        .and_then(|p| gap_pct(&base, &p, &significant));
    Ok((Some(before), after))
}

/// Runs `n` cases from `seed`, realistic or ideal, on as many threads as the machine has
/// cores, and scores them.
pub fn run(
    n: usize,
    seed: u64,
    realistic: bool,
    progress: &dyn crate::progress::Progress,
) -> Result<BlindReport, BlindError> {
    let cores = std::thread::available_parallelism().map_or(1, |p| p.get());
    run_on(n, seed, realistic, cores, progress)
}

/// `run` on `threads` threads (at least one): each case is drawn from its own index and
/// seed, so the report is the same on any number of threads, cases in order. `progress` is
/// told of each case as it ends.
pub fn run_on(
    n: usize,
    seed: u64,
    realistic: bool,
    threads: usize,
    progress: &dyn crate::progress::Progress,
) -> Result<BlindReport, BlindError> {
    let started = std::time::Instant::now();
    progress.begin(Some(n as u64), "cases");
    let workers = threads.max(1).min(n.max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let rigs = Rigs::new()?;
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let r = quietly(|| run_case(i, seed, &rigs, realistic).map(|(c, _)| c));
                    match &r {
                        Ok(c) => tracing::info!(
                            case = i,
                            hidden = %c.class,
                            verdict = %c.verdict,
                            best = ?c.best,
                            seconds = c.seconds,
                            "blind case diagnosed"
                        ),
                        Err(e) => tracing::warn!(case = i, "blind case failed: {e}"),
                    }
                    if let Ok(mut v) = results.lock() {
                        v.push((i, r));
                    }
                    progress.advance(1);
                }
            });
        }
    });
    let mut results = results.into_inner().map_err(|_| BlindError::Worker)?;
    results.sort_by_key(|(i, _)| *i);
    let mut cases = Vec::new();
    for (i, r) in results {
        cases.push(r.map_err(|e| BlindError::Case {
            index: i,
            source: Box::new(e),
        })?);
    }
    Ok(score(seed, cases, started.elapsed().as_secs_f64()))
}
