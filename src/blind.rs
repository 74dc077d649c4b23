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

const HAMMER_TOML: &str = include_str!("../rig-configs/free-free.toml");
const RUNUP_TOML: &str = include_str!("../rig-configs/etc-prototype.toml");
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

fn parse(text: &str, name: &str) -> Result<RigConfig, String> {
    RigConfig::parse(text, std::path::Path::new(name)).map_err(|e| e.to_string())
}

fn log_uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    (rng.range(lo.ln(), hi.ln())).exp()
}

/// An index below `n`, uniform.
fn pick(rng: &mut Rng, n: usize) -> usize {
    (rng.uniform() * n as f64) as usize % n.max(1)
}

/// A size from `below` with probability `p_below`, else from `above`, drawn by `draw`: an
/// effect either way from the model, never next to none.
fn either_side(
    rng: &mut Rng,
    p_below: f64,
    below: (f64, f64),
    above: (f64, f64),
    draw: fn(&mut Rng, f64, f64) -> f64,
) -> f64 {
    let (lo, hi) = if rng.chance(p_below) { below } else { above };
    draw(rng, lo, hi)
}

/// A library effect of random kind (index `kind`) and size.
fn draw_effect(rng: &mut Rng, kind: usize, shaft_mm: f64) -> Effect {
    match kind {
        0 => Effect::ActivePartStiffness {
            scale: either_side(rng, 0.5, (0.4, 0.85), (1.2, 2.5), log_uniform),
        },
        1 => Effect::AddedMass {
            mass_kg: log_uniform(rng, 1.0, 20.0) * 1e-3,
            position_mm: rng.range(0.05, 0.95) * shaft_mm,
        },
        2 => Effect::SupportTemperature {
            delta_c: either_side(rng, 0.3, (-15.0, -3.0), (3.0, 40.0), Rng::range),
        },
        3 => Effect::SupportStiffness {
            scale: either_side(rng, 0.5, (0.6, 0.92), (1.08, 1.6), log_uniform),
        },
        4 => Effect::MagneticPull {
            stiffness_n_m: log_uniform(rng, 3e4, 4e5),
        },
        5 => Effect::BearingStiffness {
            stiffness_n_m: log_uniform(rng, 1e6, 3e7),
        },
        _ => {
            let mass_kg = log_uniform(rng, 5.0, 60.0) * 1e-3;
            let radius_m = rng.range(0.008, 0.02);
            Effect::OverhungDisk {
                mass_kg,
                transverse_inertia_kg_m2: 0.25 * mass_kg * radius_m * radius_m,
                polar_inertia_kg_m2: 0.5 * mass_kg * radius_m * radius_m,
                end: if rng.chance(0.5) {
                    End::Start
                } else {
                    End::End
                },
            }
        }
    }
}

/// The first parameter of an effect (the one the parameter error is taken on).
fn first_parameter(e: &Effect) -> f64 {
    match *e {
        Effect::ActivePartStiffness { scale } | Effect::SupportStiffness { scale } => scale,
        Effect::AddedMass { mass_kg, .. } | Effect::OverhungDisk { mass_kg, .. } => mass_kg,
        Effect::SupportTemperature { delta_c } => delta_c,
        Effect::MagneticPull { stiffness_n_m } | Effect::BearingStiffness { stiffness_n_m } => {
            stiffness_n_m
        }
    }
}

/// The true rig of a case for a test: nominal, nuisance, hidden effect.
fn true_config(
    nominal: &RigConfig,
    hidden: &Hidden,
    nuisance: &[f64; 4],
    test: TestKind,
) -> Result<RigConfig, String> {
    let mut c = nominal.clone();
    // the drawn spread of E, density and diameters (the sensors' placement is `Realism`'s)
    for (n, rel) in NUISANCES.iter().take(3).zip(nuisance) {
        n.apply(&mut c, *rel);
    }
    for ch in &mut c.channels {
        ch.noise_rms *= nuisance[3];
    }
    let effects: Vec<&Effect> = match hidden {
        Hidden::Single(e) => vec![e],
        Hidden::Two(a, b) => vec![a, b],
        Hidden::ThinSegment { segment, thinner } => {
            if let Some(s) = c.shaft.segments.get_mut(*segment) {
                s.outer_diameter_mm *= 1.0 - thinner;
                s.inner_diameter_mm = s.inner_diameter_mm.min(0.9 * s.outer_diameter_mm);
            }
            vec![]
        }
        Hidden::None => vec![],
    };
    for e in effects {
        e.apply(&mut c, test).map_err(|e| e.to_string())?;
    }
    Ok(c)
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
) -> Result<MeasuredSession, String> {
    let hammer = truth
        .test
        .as_ref()
        .is_some_and(|t| t.kind == TestKind::Hammer);
    let options = SimOptions {
        seed: Some(seed),
        hits: hammer.then_some(6),
        ..Default::default()
    };
    let sim = Simulation::new(truth, nominal_toml, &options).map_err(|e| e.to_string())?;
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
                .ok_or("the nominal config names no such test point")
        };
        let t = nominal
            .test
            .as_ref()
            .ok_or("the nominal config has no [test]")?;
        session.excitation_point_mm = Some(point(t.excitation_point.as_ref())?);
        session.response_point_mm = Some(point(t.response_point.as_ref())?);
    }
    let chosen = ChosenConfig {
        config: nominal.clone(),
        text: nominal_toml.to_string(),
        origin: "the nominal config".into(),
    };
    let mut processing = Processing::new(&chosen, &session, false).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for mut block in sim {
        if block.channel == response && gain != 1.0 {
            block
                .samples
                .iter_mut()
                .for_each(|x| *x = (f64::from(*x) * gain) as f32);
        }
        processing
            .push(&block, &mut out)
            .map_err(|e| e.to_string())?;
    }
    let measurement = match processing.finish(&mut out).map_err(|e| e.to_string())? {
        SessionResults::Hammer(results) => {
            let (excitation_mm, response_mm) = session
                .points()
                .ok()
                .flatten()
                .ok_or("the hammer session has no points")?;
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
        measurement,
    })
}

fn with_ramp(toml_text: &str, ramp: &str) -> Result<(RigConfig, String), String> {
    let origin = std::path::PathBuf::from("etc-prototype.toml");
    let text = crate::config::apply_overrides(
        toml_text,
        &origin,
        &[format!("simulator.runup.profile={ramp}")],
    )
    .map_err(|e| e.to_string())?;
    Ok((parse(&text, "etc-prototype.toml")?, text))
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// The embedded nominal rigs of the cases: the free-free rotor and the two spin-ups.
struct Rigs {
    hammer: RigConfig,
    /// (config, its TOML) per ramp of `RAMPS`.
    runups: [(RigConfig, String); 2],
}

impl Rigs {
    fn new() -> Result<Self, String> {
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
) -> Result<(CaseReport, crate::diagnose::fit::Diagnosis), String> {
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
    let truth = |nominal: &RigConfig, test| -> Result<RigConfig, String> {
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
) -> Result<(CaseReport, crate::diagnose::fit::Diagnosis), String> {
    run_case(index, seed, &Rigs::new()?, realistic)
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
) -> Result<(Option<f64>, Option<f64>), String> {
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

/// Runs `n` cases from `seed` (two at a time), realistic or ideal, and scores them.
pub fn run(n: usize, seed: u64, realistic: bool) -> Result<BlindReport, String> {
    let started = std::time::Instant::now();
    let workers = std::thread::available_parallelism()
        .map_or(1, |p| p.get())
        .min(n.max(1));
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
                    let r = run_case(i, seed, &rigs, realistic).map(|(c, _)| c);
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
                }
            });
        }
    });
    let mut results = results
        .into_inner()
        .map_err(|_| "a blind worker panicked")?;
    results.sort_by_key(|(i, _)| *i);
    let mut cases = Vec::new();
    for (i, r) in results {
        cases.push(r.map_err(|e| format!("blind case {i}: {e}"))?);
    }
    Ok(score(seed, cases, started.elapsed().as_secs_f64()))
}

fn score(seed: u64, cases: Vec<CaseReport>, wall_time_s: f64) -> BlindReport {
    let outside: Vec<&CaseReport> = cases
        .iter()
        .filter(|c| matches!(c.hidden, Hidden::ThinSegment { .. }))
        .collect();
    let outside_named = outside
        .iter()
        .filter(|c| !matches!(c.verdict.as_str(), "none" | "ambiguous" | "unexplained"))
        .count();
    let realistic = cases.first().is_some_and(|c| c.realism.is_some());
    let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for c in &cases {
        let shown = if c.verdict == "ambiguous" {
            format!("ambiguous ({})", c.best.as_deref().unwrap_or("-"))
        } else {
            c.verdict.clone()
        };
        *confusion
            .entry(c.class.clone())
            .or_default()
            .entry(shown)
            .or_default() += 1;
    }
    let single: Vec<&CaseReport> = cases
        .iter()
        .filter(|c| matches!(c.hidden, Hidden::Single(_)) && c.detectable)
        .collect();
    // named: explained by the truth, or ambiguous with the truth ranked first
    let named = |c: &CaseReport| {
        c.best.as_deref() == Some(c.class.as_str())
            && (c.verdict == c.class || c.verdict == "ambiguous")
    };
    let hits = single.iter().filter(|c| named(c)).count();
    let undeclared = single
        .iter()
        .filter(|c| !named(c) && !c.confounded_with.contains(&c.class))
        .count();
    let named_right: Vec<&&CaseReport> = single.iter().filter(|c| named(c)).collect();
    let shrink: Vec<f64> = named_right
        .iter()
        .filter_map(
            |c| match (c.withheld_gap_before_pct, c.withheld_gap_after_pct) {
                (Some(b), Some(a)) if b > 0.0 => Some(1.0 - a / b),
                _ => None,
            },
        )
        .collect();
    let no_effect: Vec<&CaseReport> = cases
        .iter()
        .filter(|c| matches!(c.hidden, Hidden::None))
        .collect();
    let two: Vec<(&CaseReport, [&str; 2])> = cases
        .iter()
        .filter_map(|c| match &c.hidden {
            Hidden::Two(a, b) => Some((c, [a.name(), b.name()])),
            _ => None,
        })
        .collect();
    let is_pair = |name: &str, truth: &[&str; 2]| {
        name.split_once('+').is_some_and(|(a, b)| {
            (a == truth[0] && b == truth[1]) || (a == truth[1] && b == truth[0])
        })
    };
    let count =
        |f: &dyn Fn(&CaseReport, &[&str; 2]) -> bool| two.iter().filter(|(c, t)| f(c, t)).count();
    BlindReport {
        seed,
        two_effect_cases: two.len(),
        two_effects_pair_named: count(&|c, t| is_pair(&c.verdict, t)),
        two_effects_other_pair: count(&|c, t| c.verdict.contains('+') && !is_pair(&c.verdict, t)),
        two_effects_one_named: count(&|c, t| t.contains(&c.verdict.as_str())),
        two_effects_pair_first_ambiguous: count(&|c, t| {
            c.verdict == "ambiguous" && c.best.as_deref().is_some_and(|b| is_pair(b, t))
        }),
        identifiable_single: single.len(),
        top1_accuracy: (!single.is_empty()).then(|| hits as f64 / single.len() as f64),
        undeclared_confusions: undeclared,
        median_parameter_error: median(
            named_right
                .iter()
                .filter_map(|c| c.parameter_error)
                .collect(),
        ),
        median_withheld_shrink: median(shrink),
        no_effect_cases: no_effect.len(),
        none_rate: (!no_effect.is_empty()).then(|| {
            no_effect.iter().filter(|c| c.verdict == "none").count() as f64 / no_effect.len() as f64
        }),
        outside_library_cases: outside.len(),
        outside_library_named: outside_named,
        realistic,
        confusion,
        cases,
        wall_time_s,
    }
}

impl BlindReport {
    /// The scores and the confusion matrix as text.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "blind diagnosis: {} {} cases, seed {}, {:.0} s",
            self.cases.len(),
            if self.realistic { "realistic" } else { "ideal" },
            self.seed,
            self.wall_time_s
        );
        for c in &self.cases {
            let _ = writeln!(
                o,
                "  case {:>3} {:<22} chi2 {:>9} -> {:<10} best {:<22} param err {:>7} withheld gap {} -> {} %  {}",
                c.case,
                c.class,
                c.effect_chi2.map_or("-".into(), |x| format!("{x:.0}")),
                c.verdict,
                c.best.as_deref().unwrap_or("-"),
                c.parameter_error
                    .map_or("-".into(), |x| format!("{:.1}%", 100.0 * x)),
                c.withheld_gap_before_pct
                    .map_or("-".into(), |x| format!("{x:.2}")),
                c.withheld_gap_after_pct
                    .map_or("-".into(), |x| format!("{x:.2}")),
                if matches!(c.hidden, Hidden::Single(_)) && !c.detectable {
                    "(not detectable)"
                } else {
                    ""
                }
            );
        }
        let _ = writeln!(o, "confusion matrix (hidden -> verdict: count):");
        for (truth, row) in &self.confusion {
            let cells: Vec<String> = row.iter().map(|(v, n)| format!("{v}: {n}")).collect();
            let _ = writeln!(o, "  {truth:<22} {}", cells.join(", "));
        }
        let pct = |v: Option<f64>| v.map_or("-".into(), |x| format!("{:.1} %", 100.0 * x));
        let _ = writeln!(
            o,
            "top-1 on detectable single-effect cases: {} of {} ({}; target 90 %)",
            self.top1_accuracy
                .map_or(0, |a| (a * self.identifiable_single as f64).round()
                    as usize),
            self.identifiable_single,
            pct(self.top1_accuracy)
        );
        let _ = writeln!(
            o,
            "confusions outside the declared confounded sets: {}",
            self.undeclared_confusions
        );
        let _ = writeln!(
            o,
            "median parameter error: {} (target 10 %)",
            pct(self.median_parameter_error)
        );
        let _ = writeln!(
            o,
            "median gap shrink on the withheld sessions: {} (target 70 %)",
            pct(self.median_withheld_shrink)
        );
        let _ = writeln!(
            o,
            "none on no-effect cases: {} of {} ({}; target 90 %)",
            self.none_rate
                .map_or(0, |a| (a * self.no_effect_cases as f64).round() as usize),
            self.no_effect_cases,
            pct(self.none_rate)
        );
        let _ = writeln!(
            o,
            "outside the library named as one library effect: {} of {} (target 0)",
            self.outside_library_named, self.outside_library_cases
        );
        let _ = writeln!(
            o,
            "two effects (no target): {} cases, the pair named {}, another pair {}, one of the two {}, ambiguous with the pair first {}",
            self.two_effect_cases,
            self.two_effects_pair_named,
            self.two_effects_other_pair,
            self.two_effects_one_named,
            self.two_effects_pair_first_ambiguous
        );
        o
    }
}
