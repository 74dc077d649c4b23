//! Which effect explains the gap, and how far it shrinks: each candidate fitted to the
//! sessions (bounded least squares on the whitened residuals), ranked by AICc, checked for
//! being told apart from the others, and validated on the sessions it was not fitted on.
//! Pure numerics on sessions' results: no I/O.
//!
//! - Residuals are `measured - predicted` of the fitted observables, whitened by the
//!   covariance of `observe::Baseline` (measurement, model accuracy, nuisance), so that the
//!   cost is a chi-square and the fit is a maximum likelihood.
//! - Each candidate's start grid is evaluated and its two best local minima are refined by
//!   bounded Levenberg-Marquardt (the unbalance is fitted anew for every model, so the
//!   landscape is not convex). The nuisance is then linearised again about the fitted model
//!   (a large effect changes how E, density and diameters move the observables) and the fit
//!   refined once more with that covariance.
//! - Evidence is AICc, `D + 2k + 2k(k+1)/(n-k-1)` with `D = chi2 + ln det C - ln det C0` (-2 ln
//!   of the Gaussian likelihood, its covariance `C` the candidate's, `C0` the nominal one),
//!   against the nominal model's `chi2` (k = 0): `delta_aicc` is what a candidate gains; more
//!   than `EXPLAINS_DELTA_AICC` with a residual chi-square that the noise allows
//!   (`p > MIN_P`) explains the gap.
//! - A gap is there when a fitted observable is beyond 3 sigma, when the nominal chi-square
//!   has `p < MIN_P`, or when a candidate explains it: that gain is the likelihood-ratio test
//!   against the candidate, which sees a small effect spread over many observables that
//!   neither of the first two tests sees. The candidates are fitted unless the nominal
//!   chi-square is under the least gain that explains.
//! - Identifiability: explaining candidates within `CONFOUNDED_DELTA_AICC` of the best cannot
//!   be told apart from these data: the verdict is `ambiguous`, names them, and the test that
//!   would separate them (`separate::suggest`).
//! - Validation: with several sessions, each candidate is also fitted on the one session it
//!   acts on with the largest gap and held against the others (`heldout_*`).

use super::candidates::Candidate;
use super::gap::{GapItem, GapLocation, locate};
use super::observe::{Baseline, MeasuredSession, Scope, observe_with};
pub use super::report::{
    CandidateReport, Diagnosis, Evidence, GapEntry, ParameterValue, Verdict, VerdictKind, table,
};
use super::stats::{aicc, chi2_p_value};
use crate::effects::{Effect, End, magnetic_pull_limit_n_m};
use crate::optim::{Bound, Settings, least_squares_with};
use crate::session::TestKind;
use nalgebra::DVector;
use std::collections::BTreeMap;

/// AICc gain over the nominal model beyond which a candidate explains the gap ("very
/// strong" support in Burnham and Anderson's reading of AIC differences).
pub const EXPLAINS_DELTA_AICC: f64 = 10.0;
/// AICc difference under which two candidates are not told apart: Burnham and Anderson give
/// a model 4-7 behind the best "considerably less" support, not none (a 5 g mass 78 mm along
/// the shaft, fitted at chi2 8.1 for 13, stood 5.2 behind a softer laminated part at 4.9; the
/// two free-free modes cannot tell them apart, and 4 would have named the wrong one alone).
pub const CONFOUNDED_DELTA_AICC: f64 = 7.0;
/// Least p-value of a residual chi-square that the noise is taken to allow.
pub const MIN_P: f64 = 1e-3;
/// Stopping rules of a candidate's fit: a chi-square that moves by less than 1e-4 of itself
/// no longer changes a ranking decided by AICc differences of 2 and more.
const FIT_SETTINGS: Settings = Settings {
    max_iterations: 8,
    rel_tolerance: 1e-4,
    max_trials: 8,
    forward_differences: true,
    step_share: Some(1e-3),
};

/// Evaluates models on the sessions, counting evaluations.
struct Evaluator<'a> {
    sessions: &'a [MeasuredSession],
    base: &'a Baseline,
    evaluations: usize,
    /// Predictions already made, by effects and sessions (exact parameters: a fit ends where
    /// its last step was evaluated, and a start grid holds the nominal model).
    memo: std::collections::HashMap<String, Option<(DVector<f64>, bool)>>,
}

impl Evaluator<'_> {
    /// Predicted fitted observables with `effects` on the sessions in `which` (the others keep
    /// the nominal prediction), and whether any session's model changed; `None` if a model
    /// fails or loses an observable.
    fn predict(&mut self, effects: &[Effect], which: &[bool]) -> Option<(DVector<f64>, bool)> {
        // Debug formatting of an f64 round-trips: equal keys are equal parameters
        let key = format!("{effects:?}{which:?}");
        if let Some(known) = self.memo.get(&key) {
            return known.clone();
        }
        let predicted = (|| {
            let changed = observe_with(self.sessions, effects, which, Scope::Fitted).ok()?;
            let evaluated = changed.iter().filter(|c| c.is_some()).count();
            self.evaluations += evaluated;
            Some((self.base.predicted_with(&changed)?, evaluated > 0))
        })();
        self.memo.insert(key, predicted.clone());
        predicted
    }

    /// Full item lists with `effects` on every session (for the report; the nominal lists
    /// where a model fails).
    fn items(&mut self, effects: &[Effect]) -> Vec<Vec<GapItem>> {
        let all = vec![true; self.sessions.len()];
        let changed = observe_with(self.sessions, effects, &all, Scope::All).unwrap_or_default();
        self.evaluations += changed.iter().filter(|c| c.is_some()).count();
        self.base.items_with(changed)
    }
}

/// A candidate fitted on the sessions in `which`.
struct FitOutcome {
    effect: Effect,
    variant: Option<End>,
    x: Vec<f64>,
    std: Vec<f64>,
    chi2: f64,
    /// `ln det` of the covariance the chi-square was taken with, less the nominal one's: with
    /// the chi-square, -2 ln of the likelihood ratio to the nominal model.
    log_det_gain: f64,
    predicted: DVector<f64>,
    acts: bool,
}

impl FitOutcome {
    /// -2 ln of the likelihood ratio to the nominal model, plus the nominal chi-square.
    fn deviance(&self) -> f64 {
        self.chi2 + self.log_det_gain
    }
}

/// A candidate is fitted again about its own fit when its chi-square is within this share of
/// the best one's plus `RELINEARISE_MARGIN`: the nuisance's second-order terms it picks up
/// there are a few tens in chi-square.
const RELINEARISE_SHARE: f64 = 4.0;
const RELINEARISE_MARGIN: f64 = 50.0;
/// ... and when it lowers the nominal chi-square by more than this: an effect that moves the
/// observables by less is small, the nuisance linearised about it is the nominal one's to
/// within its own second order, and it stays far from explaining the gap.
const RELINEARISE_MIN_GAIN: f64 = 0.5 * EXPLAINS_DELTA_AICC;

/// Starts refined by least squares: a landscape with the unbalance fitted anew for every model
/// is not convex, so the two best local minima of the start grid are followed, whatever their
/// costs on the grid (a grid point on the flank of a narrow basin can cost many times what the
/// basin's bottom does: O-rings 39.8 K warmer cost 1108 at the grid's 45 K, against 295 for
/// a wrong minimum at -8 K).
const REFINED_STARTS: usize = 2;

/// A start: cost, parameters, variant.
type Start = (f64, Vec<f64>, Option<End>);

/// The starts to refine, per variant: the local minima of the costs along a one-parameter
/// grid (the lowest first), or the lowest costs of a grid of several parameters. Each variant
/// (the disk's end) is followed: the start grid does not tell the ends apart reliably.
fn starts_to_refine(costs: &[Start], one_parameter: bool) -> Vec<(Vec<f64>, Option<End>)> {
    let mut variants: Vec<Option<End>> = Vec::new();
    for c in costs {
        if !variants.contains(&c.2) {
            variants.push(c.2);
        }
    }
    variants
        .into_iter()
        .flat_map(|v| {
            let of: Vec<Start> = costs.iter().filter(|c| c.2 == v).cloned().collect();
            starts_of_variant(&of, one_parameter)
        })
        .collect()
}

fn starts_of_variant(costs: &[Start], one_parameter: bool) -> Vec<(Vec<f64>, Option<End>)> {
    let local_minimum = |i: usize| {
        (i == 0 || costs[i].0 <= costs[i - 1].0)
            && (i + 1 == costs.len() || costs[i].0 <= costs[i + 1].0)
    };
    let mut picked: Vec<&Start> = (0..costs.len())
        .filter(|&i| !one_parameter || local_minimum(i))
        .map(|i| &costs[i])
        .collect();
    picked.sort_by(|a, b| a.0.total_cmp(&b.0));
    picked
        .into_iter()
        .take(REFINED_STARTS)
        .map(|p| (p.1.clone(), p.2))
        .collect()
}

fn fit_candidate(
    ev: &mut Evaluator<'_>,
    c: &Candidate,
    which: &[bool],
    mask: &[bool],
    warm: Option<(&[f64], Option<End>)>,
) -> Option<FitOutcome> {
    let variants: Vec<Option<End>> = match warm {
        Some((_, v)) => vec![v],
        None => c.variants_or_none(),
    };
    let starts = match warm {
        Some((x, _)) => vec![x.to_vec()],
        None => c.start_points(),
    };
    let bounds: Vec<Bound> = c.params.iter().map(|p| p.bound).collect();
    let whitener = ev.base.whitener(mask)?;
    let mut acts = false;
    // every variant's grid, then each variant's best starts refined (a start that the model
    // cannot evaluate, losing an observable, is no start; its grid neighbours still are)
    let mut costs: Vec<Start> = Vec::with_capacity(starts.len() * variants.len());
    for &variant in &variants {
        for x in starts.iter().cloned() {
            let Some((pred, a)) = ev.predict(&[c.effect(&x, variant)], which) else {
                continue;
            };
            acts |= a;
            if let Some(w) = whitener.whiten(&pred) {
                costs.push((w.norm_squared(), x, variant));
            }
        }
    }
    tracing::debug!(
        candidate = c.name,
        evaluated = costs.len(),
        of = starts.len() * variants.len(),
        costs = ?costs.iter().map(|s| (s.1.clone(), s.0)).collect::<Vec<_>>(),
        "start grid"
    );
    if !acts {
        return None;
    }
    // the best least-squares fit and its variant
    let mut best: Option<(crate::optim::Fit, Option<End>)> = None;
    for (x0, variant) in starts_to_refine(&costs, c.params.len() == 1) {
        let mut residuals = |x: &[f64]| -> Option<DVector<f64>> {
            let (pred, _) = ev.predict(&[c.effect(x, variant)], which)?;
            whitener.whiten(&pred)
        };
        let Some(fit) = least_squares_with(&mut residuals, &x0, &bounds, &FIT_SETTINGS) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| fit.cost < b.0.cost) {
            best = Some((fit, variant));
        }
    }
    let (fit, variant) = best?;
    let effect = c.effect(&fit.params, variant);
    let (predicted, _) = ev.predict(std::slice::from_ref(&effect), which)?;
    Some(FitOutcome {
        effect,
        variant,
        x: fit.params,
        std: fit.std_dev,
        chi2: fit.cost,
        log_det_gain: 0.0,
        predicted,
        acts,
    })
}

/// `fit` (on every session) again with the nuisance linearised about the fitted model: a
/// large effect changes how E, density and diameters move the observables. The fit as it was
/// if that fails.
fn relinearised(ev: &mut Evaluator<'_>, c: &Candidate, fit: FitOutcome) -> FitOutcome {
    let everyone = vec![true; ev.sessions.len()];
    let all = vec![true; ev.base.keys.len()];
    let Some(nominal_log_det) = ev.base.whitener(&all).map(|w| w.log_det) else {
        return fit;
    };
    // the whitener linearised about a fit, and the fit's deviance with it
    let local = |ev: &mut Evaluator<'_>, f: &FitOutcome| {
        let (cov, n) =
            ev.base
                .covariance_with(ev.sessions, std::slice::from_ref(&f.effect), &f.predicted)?;
        ev.evaluations += n;
        let w = ev.base.whitener_of(&cov, &all)?;
        let chi2 = w.whiten(&f.predicted)?.norm_squared();
        Some((w, chi2))
    };
    let Some((w, chi2)) = local(ev, &fit) else {
        return fit;
    };
    let here = FitOutcome {
        chi2,
        log_det_gain: w.log_det - nominal_log_det,
        ..fit
    };
    let bounds: Vec<Bound> = c.params.iter().map(|p| p.bound).collect();
    let variant = here.variant;
    let mut residuals = |x: &[f64]| -> Option<DVector<f64>> {
        let (pred, _) = ev.predict(&[c.effect(x, variant)], &everyone)?;
        w.whiten(&pred)
    };
    let Some(refit) = least_squares_with(&mut residuals, &here.x, &bounds, &FIT_SETTINGS) else {
        return here;
    };
    let effect = c.effect(&refit.params, variant);
    let Some((predicted, _)) = ev.predict(std::slice::from_ref(&effect), &everyone) else {
        return here;
    };
    let moved = FitOutcome {
        effect,
        variant,
        x: refit.params,
        std: refit.std_dev,
        chi2: refit.cost,
        log_det_gain: 0.0,
        predicted,
        acts: here.acts,
    };
    // the refit's deviance with the covariance linearised about itself in turn: the better of
    // the two points stands
    match local(ev, &moved) {
        Some((w2, chi2)) if chi2 + w2.log_det - nominal_log_det < here.deviance() => FitOutcome {
            chi2,
            log_det_gain: w2.log_det - nominal_log_det,
            ..moved
        },
        _ => here,
    }
}

/// A single candidate's fit, as a pair fit starts from it.
#[derive(Clone)]
struct SingleFit<'a> {
    candidate: &'a Candidate,
    x: Vec<f64>,
    variant: Option<End>,
}

/// A pair's start: both parts' parameters, and each part's variant.
type PairStart = (Vec<f64>, Option<End>, Option<End>);

/// Two candidates fitted together on every session (against the nominal covariance): each
/// part at its own single fit with the other over its start grid (every variant of it: a
/// single fit's choice of a disk's end was made with the other effect absent), the cheapest
/// start of each kind refined by least squares over both parts' parameters, the better end
/// kept. A single fit absorbs what it can of both effects, so the other part's grid is
/// searched about it before the two move together.
fn fit_pair(ev: &mut Evaluator<'_>, a: &SingleFit<'_>, b: &SingleFit<'_>) -> Option<PairFit> {
    let everyone = vec![true; ev.sessions.len()];
    let all = vec![true; ev.base.keys.len()];
    let whitener = ev.base.whitener(&all)?;
    let mut starts: Vec<PairStart> = Vec::new();
    for a_fixed in [true, false] {
        let mut grid: Vec<PairStart> = Vec::new();
        if a_fixed {
            for vb in b.candidate.variants_or_none() {
                for g in b.candidate.start_points() {
                    grid.push((a.x.iter().chain(&g).copied().collect(), a.variant, vb));
                }
            }
        } else {
            for va in a.candidate.variants_or_none() {
                for g in a.candidate.start_points() {
                    grid.push((g.iter().chain(&b.x).copied().collect(), va, b.variant));
                }
            }
        }
        let mut best: Option<(f64, PairStart)> = None;
        for start in grid {
            let Some((pred, _)) =
                ev.predict(&pair_effects(a, b, &start.0, start.1, start.2), &everyone)
            else {
                continue;
            };
            let Some(w) = whitener.whiten(&pred) else {
                continue;
            };
            let cost = w.norm_squared();
            if best.as_ref().is_none_or(|b| cost < b.0) {
                best = Some((cost, start));
            }
        }
        starts.extend(best.map(|b| b.1));
    }
    let mut best: Option<(crate::optim::Fit, Option<End>, Option<End>)> = None;
    for (x0, va, vb) in starts {
        let Some(fit) = refine_pair(ev, (a, b), (&x0, va, vb), &everyone, &all) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| fit.cost < b.0.cost) {
            best = Some((fit, va, vb));
        }
    }
    let (fit, va, vb) = best?;
    let effects = pair_effects(a, b, &fit.params, va, vb);
    let (predicted, _) = ev.predict(&effects, &everyone)?;
    Some(PairFit {
        effects,
        fit,
        variants: (va, vb),
        predicted,
    })
}

/// A pair fitted on every session.
struct PairFit {
    effects: Vec<Effect>,
    fit: crate::optim::Fit,
    variants: (Option<End>, Option<End>),
    predicted: DVector<f64>,
}

/// The two effects of a pair at parameters `x` (`a`'s, then `b`'s).
fn pair_effects(
    a: &SingleFit<'_>,
    b: &SingleFit<'_>,
    x: &[f64],
    va: Option<End>,
    vb: Option<End>,
) -> Vec<Effect> {
    let ka = a.candidate.params.len();
    vec![
        a.candidate.effect(&x[..ka], va),
        b.candidate.effect(&x[ka..], vb),
    ]
}

/// Least squares over both parts' parameters from `x0`, on the sessions in `which` against
/// the observables in `mask`.
fn refine_pair(
    ev: &mut Evaluator<'_>,
    (a, b): (&SingleFit<'_>, &SingleFit<'_>),
    (x0, va, vb): (&[f64], Option<End>, Option<End>),
    which: &[bool],
    mask: &[bool],
) -> Option<crate::optim::Fit> {
    let whitener = ev.base.whitener(mask)?;
    let bounds: Vec<Bound> = a
        .candidate
        .params
        .iter()
        .chain(&b.candidate.params)
        .map(|p| p.bound)
        .collect();
    let mut residuals = |x: &[f64]| -> Option<DVector<f64>> {
        let (pred, _) = ev.predict(&pair_effects(a, b, x, va, vb), which)?;
        whitener.whiten(&pred)
    };
    least_squares_with(&mut residuals, x0, &bounds, &FIT_SETTINGS)
}

/// The pairs worth fitting among the single fits (best first): the best and the second
/// each with every other. One of two effects is nearly always among the two best single
/// fits (a single fit absorbs what it can of both, and the one nearer the data ranks
/// first), and each pair costs about a hundred evaluations: all 21 pairs of the seven would
/// double the cost for the pairs of two poor fits.
fn pairs_to_fit(count: usize) -> Vec<(usize, usize)> {
    (0..count.min(2))
        .flat_map(|i| (i + 1..count).map(move |j| (i, j)))
        .collect()
}

/// The pairs of `pairs_to_fit` among the single fits (best first), each fitted together and
/// reported as a candidate named `a+b`, with its parameters named `a.param` and `b.param`.
fn pair_candidates(
    ev: &mut Evaluator<'_>,
    singles: &[SingleFit<'_>],
    gap_keys: &[bool],
    (aicc0, n): (f64, usize),
) -> Vec<CandidateReport> {
    let mut out = Vec::new();
    let gap_before_pct = gap_pct(ev.base, &ev.base.predicted, gap_keys);
    for (i, j) in pairs_to_fit(singles.len()) {
        let (a, b) = (&singles[i], &singles[j]);
        let Some(PairFit {
            effects,
            fit,
            variants: (va, vb),
            predicted,
        }) = fit_pair(ev, a, b)
        else {
            continue;
        };
        let k = a.candidate.counted_params + b.candidate.counted_params;
        let aicc_pair = aicc(fit.cost, n, k);
        let p_value = chi2_p_value(fit.cost, n.saturating_sub(k));
        let delta_aicc = aicc0 - aicc_pair;
        let names = a
            .candidate
            .params
            .iter()
            .map(|p| format!("{}.{}", a.candidate.name, p.name))
            .chain(
                b.candidate
                    .params
                    .iter()
                    .map(|p| format!("{}.{}", b.candidate.name, p.name)),
            );
        let mut report = CandidateReport {
            effect: format!("{}+{}", a.candidate.name, b.candidate.name),
            parameters: names
                .zip(fit.params.iter().zip(&fit.std_dev))
                .map(|(name, (&value, &std))| (name, ParameterValue { value, std }))
                .collect(),
            effect_spec: effects
                .iter()
                .map(effect_spec)
                .collect::<Vec<_>>()
                .join(" + "),
            gap_before_pct,
            gap_after_pct: gap_pct(ev.base, &predicted, gap_keys),
            heldout_gap_before_pct: None,
            heldout_gap_after_pct: None,
            fitted_on: ev.sessions.iter().map(|s| s.label.clone()).collect(),
            validation_fitted_on: None,
            heldout: Vec::new(),
            evidence: Evidence {
                method: "AICc",
                chi2: fit.cost,
                observables: n,
                parameters: k,
                aicc: aicc_pair,
                delta_aicc,
                p_value,
            },
            acts: true,
            explains: delta_aicc > EXPLAINS_DELTA_AICC && p_value > MIN_P,
            fitted_effects: effects,
        };
        // a pair that explains (one the verdict may name) is validated as a single candidate
        // is, both parts fitted on one session: one that both act on (a part that does not
        // act on a session cannot be fitted on it)
        if report.explains {
            let acts: Vec<(bool, bool)> = ev
                .sessions
                .iter()
                .map(|s| {
                    let [ea, eb] = &report.fitted_effects[..] else {
                        return (false, false);
                    };
                    (s.acted_on_by(ea), s.acted_on_by(eb))
                })
                .collect();
            let both: Vec<bool> = acts.iter().map(|&(x, y)| x && y).collect();
            let either: Vec<bool> = acts.iter().map(|&(x, y)| x || y).collect();
            let x = fit.params.clone();
            validate(
                ev,
                &mut report,
                gap_keys,
                (&both, &either),
                |ev, which, mask| {
                    let refit = refine_pair(ev, (a, b), (&x, va, vb), which, mask)?;
                    Some(pair_effects(a, b, &refit.params, va, vb))
                },
            );
        }
        out.push(report);
    }
    out
}

/// rms `error_pct` over the keys in `mask` for a prediction (`None`: no key).
pub fn gap_pct(base: &Baseline, predicted: &DVector<f64>, mask: &[bool]) -> Option<f64> {
    let errs: Vec<f64> = (0..base.keys.len())
        .filter(|&k| mask[k])
        .map(|k| 100.0 * (base.measured[k] - predicted[k]) / predicted[k])
        .collect();
    (!errs.is_empty()).then(|| (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt())
}

fn effect_spec(e: &Effect) -> String {
    match *e {
        Effect::ActivePartStiffness { scale } => format!("active_part_stiffness:scale={scale:.4}"),
        Effect::AddedMass {
            mass_kg,
            position_mm,
        } => format!(
            "added_mass:mass_g={:.3},position_mm={position_mm:.1}",
            mass_kg * 1e3
        ),
        Effect::SupportTemperature { delta_c } => {
            format!("support_temperature:delta_c={delta_c:.2}")
        }
        Effect::SupportStiffness { scale } => format!("support_stiffness:scale={scale:.4}"),
        Effect::MagneticPull { stiffness_n_m } => {
            format!("magnetic_pull:stiffness_n_m={stiffness_n_m:.4e}")
        }
        Effect::BearingStiffness { stiffness_n_m } => {
            format!("bearing_stiffness:stiffness_n_m={stiffness_n_m:.4e}")
        }
        Effect::OverhungDisk {
            mass_kg,
            transverse_inertia_kg_m2,
            polar_inertia_kg_m2,
            end,
        } => format!(
            "overhung_disk:mass_g={:.3},transverse_inertia_kg_m2={transverse_inertia_kg_m2:.4e},polar_inertia_kg_m2={polar_inertia_kg_m2:.4e},end={}",
            mass_kg * 1e3,
            match end {
                End::Start => "start",
                End::End => "end",
            }
        ),
    }
}

/// The gap list of per-session observables `items` (the nominal model's or another's) with
/// the diagnosis' total uncertainty.
fn gap_entries(
    sessions: &[MeasuredSession],
    items: &[Vec<GapItem>],
    base: &Baseline,
) -> Vec<GapEntry> {
    let mut out = Vec::new();
    for (s, list) in items.iter().enumerate() {
        for i in list {
            let k = base
                .keys
                .iter()
                .position(|(ks, name)| *ks == s && *name == i.observable);
            let mut item = i.clone();
            if let Some(k) = k {
                item.std = base.std[k];
                item.sigmas = (i.measured - i.predicted).abs() / item.std.max(f64::MIN_POSITIVE);
                item.significant = item.sigmas > super::gap::SIGNIFICANT_SIGMAS;
            }
            out.push(GapEntry {
                session: sessions[s].label.clone(),
                item,
                fitted: k.is_some(),
            });
        }
    }
    out
}

/// Diagnoses `sessions` against their nominal models.
pub fn diagnose(sessions: &[MeasuredSession]) -> Result<Diagnosis, String> {
    diagnose_with(sessions, &Baseline::new(sessions)?)
}

/// `diagnose` with the sessions' baseline already computed.
pub fn diagnose_with(sessions: &[MeasuredSession], base: &Baseline) -> Result<Diagnosis, String> {
    let first = sessions.first().ok_or("no session to diagnose")?;
    let n = base.keys.len();
    let all = vec![true; n];
    let nominal_chi2 = base
        .whitened(&base.predicted)
        .map_or(f64::NAN, |w| w.norm_squared());
    let gap = gap_entries(sessions, &base.items, base);
    // located on the fitted observables and the waterfall branches
    let location = locate(
        &gap.iter()
            .map(|g| GapItem {
                significant: g.item.significant && super::observe::located(&g.item.observable),
                ..g.item.clone()
            })
            .collect::<Vec<_>>(),
    );
    // the gap's keys: the fitted observables significant against the nominal model, or all of
    // them when none is alone (a gap shown only by the chi-square or by a candidate's gain)
    let significant = base.significant();
    let any_significant = significant.iter().any(|&b| b);
    let omnibus_p = chi2_p_value(nominal_chi2, n);
    let omnibus = any_significant || omnibus_p < MIN_P;
    let gap_keys = if any_significant {
        significant.clone()
    } else {
        all.clone()
    };
    let aicc0 = aicc(nominal_chi2, n, 0);
    // the bearing-stiffness fit starts from the model's own (a free rotor has none: the
    // candidate acts on no session there, and the start does not matter)
    let ball = sessions
        .iter()
        .flat_map(|s| &s.config.supports)
        .map(|s| s.ball_stiffness_n_m)
        .next()
        .unwrap_or(3e8);
    // the magnetic pull is bounded by the run-ups' rigs: the least static stability limit
    let pull_limit = sessions
        .iter()
        .filter(|s| s.test() == TestKind::Runup)
        .filter_map(|s| magnetic_pull_limit_n_m(&s.config).ok().flatten())
        .reduce(f64::min);
    let library = Candidate::library(first.config.shaft_length_mm(), ball, pull_limit);
    let mut ev = Evaluator {
        sessions,
        base,
        evaluations: 0,
        memo: Default::default(),
    };
    let everyone = vec![true; sessions.len()];
    let mut candidates = Vec::new();
    // the candidates are fitted also when no observable leaves the model alone and the
    // chi-square allows the nominal model: a fit's gain against the nominal model is the
    // likelihood-ratio test against that alternative, more powerful than the omnibus test
    // when a small effect spreads over many observables. Unless the nominal chi-square is
    // less than the least gain that explains: no fit can gain more than there is.
    let least_explaining_gain = aicc(0.0, n, 1) + EXPLAINS_DELTA_AICC;
    if omnibus || nominal_chi2 > least_explaining_gain {
        // sessions holding the gap (every session when no observable alone shows one): a
        // candidate acting on none of them cannot close it
        let gap_sessions: Vec<bool> = (0..sessions.len())
            .map(|s| {
                !any_significant
                    || base
                        .keys
                        .iter()
                        .zip(&significant)
                        .any(|((ks, _), &sig)| *ks == s && sig)
            })
            .collect();
        // every candidate fitted against the nominal covariance ...
        let mut joints: Vec<(&Candidate, FitOutcome)> = Vec::new();
        for c in &library {
            let probe = c.probe();
            let acts_on_gap = sessions
                .iter()
                .zip(&gap_sessions)
                .any(|(s, &g)| g && s.acted_on_by(&probe));
            if !acts_on_gap {
                candidates.push(idle_candidate(
                    c,
                    sessions,
                    base,
                    &gap_keys,
                    nominal_chi2,
                    n,
                ));
                continue;
            }
            if let Some(joint) = fit_candidate(&mut ev, c, &everyone, &all, None) {
                joints.push((c, joint));
            }
        }
        // ... and those that may still rank first or pass the residual test fitted again with
        // the nuisance linearised about their fit (one far behind stays behind)
        let best_chi2 = joints
            .iter()
            .map(|(_, j)| j.chi2)
            .fold(f64::INFINITY, f64::min);
        let mut singles: Vec<(f64, SingleFit<'_>)> = Vec::new();
        for (c, joint) in joints {
            let strong = nominal_chi2 - joint.chi2 > RELINEARISE_MIN_GAIN;
            let joint =
                if strong && joint.chi2 <= RELINEARISE_SHARE * best_chi2 + RELINEARISE_MARGIN {
                    relinearised(&mut ev, c, joint)
                } else {
                    joint
                };
            let k = c.counted_params;
            let a = aicc(joint.deviance(), n, k);
            let p_value = chi2_p_value(joint.chi2, n.saturating_sub(k));
            let delta_aicc = aicc0 - a;
            let mut report = CandidateReport {
                effect: c.name.to_string(),
                parameters: c
                    .params
                    .iter()
                    .zip(joint.x.iter().zip(&joint.std))
                    .map(|(p, (&value, &std))| (p.name.to_string(), ParameterValue { value, std }))
                    .collect(),
                effect_spec: effect_spec(&joint.effect),
                gap_before_pct: gap_pct(base, &base.predicted, &gap_keys),
                gap_after_pct: gap_pct(base, &joint.predicted, &gap_keys),
                heldout_gap_before_pct: None,
                heldout_gap_after_pct: None,
                fitted_on: sessions.iter().map(|s| s.label.clone()).collect(),
                validation_fitted_on: None,
                heldout: Vec::new(),
                evidence: Evidence {
                    method: "AICc",
                    chi2: joint.chi2,
                    observables: n,
                    parameters: k,
                    aicc: a,
                    delta_aicc,
                    p_value,
                },
                acts: joint.acts,
                explains: delta_aicc > EXPLAINS_DELTA_AICC && p_value > MIN_P,
                fitted_effects: vec![joint.effect.clone()],
            };
            let probe = c.probe();
            let acted_on: Vec<bool> = sessions.iter().map(|s| s.acted_on_by(&probe)).collect();
            validate(
                &mut ev,
                &mut report,
                &significant,
                (&acted_on, &acted_on),
                |ev, which, mask| {
                    let warm = Some((joint.x.as_slice(), joint.variant));
                    fit_candidate(ev, c, which, mask, warm).map(|f| vec![f.effect])
                },
            );
            singles.push((
                report.evidence.aicc,
                SingleFit {
                    candidate: c,
                    x: joint.x.clone(),
                    variant: joint.variant,
                },
            ));
            candidates.push(report);
        }
        // two effects at once: only when a gap stands that no single candidate explains
        if omnibus && !candidates.iter().any(|c| c.explains) {
            singles.sort_by(|a, b| a.0.total_cmp(&b.0));
            let singles: Vec<SingleFit<'_>> = singles.into_iter().map(|s| s.1).collect();
            // the pairs take about four times as long as the single candidates: say why
            tracing::info!(
                pairs = pairs_to_fit(singles.len()).len(),
                "no single candidate explains the gap: fitting two effects together"
            );
            candidates.extend(pair_candidates(&mut ev, &singles, &gap_keys, (aicc0, n)));
        }
    }
    candidates.sort_by(|a, b| a.evidence.aicc.total_cmp(&b.evidence.aicc));
    // a located observable beyond 3 sigma is a gap, fitted or not (a waterfall branch)
    let gap_present =
        omnibus || candidates.iter().any(|c| c.explains) || !location.observables.is_empty();
    let mut verdict = verdict(
        sessions,
        (nominal_chi2, omnibus_p),
        &candidates,
        gap_present,
        &location,
    );
    let gap_after = match candidates
        .iter()
        .find(|c| verdict.best.as_deref() == Some(c.effect.as_str()))
        .map(|c| c.fitted_effects.clone())
    {
        Some(e) if !e.is_empty() => gap_entries(sessions, &ev.items(&e), base),
        _ => Vec::new(),
    };
    if verdict.kind == VerdictKind::Explained {
        // what the effect leaves: located observables still beyond 3 sigma with it
        verdict.unexplained_observables = gap_after
            .iter()
            .filter(|g| g.item.significant && super::observe::located(&g.item.observable))
            .map(|g| format!("{}: {}", g.session, g.item.observable))
            .collect();
        if !verdict.unexplained_observables.is_empty() {
            verdict.explanation.push_str(&format!(
                "; with it, still beyond 3 sigma: {}",
                verdict.unexplained_observables.join(", ")
            ));
        }
    }
    Ok(Diagnosis {
        sessions: sessions.iter().map(|s| s.label.clone()).collect(),
        gap,
        location,
        nominal_chi2,
        observables: n,
        gap_present,
        candidates,
        verdict,
        gap_after,
        evaluations: ev.evaluations,
    })
}

/// A candidate that acts on none of the sessions holding the gap: not fitted (its best is no
/// effect at all), reported with the nominal chi-square and its parameters' penalty.
fn idle_candidate(
    c: &Candidate,
    sessions: &[MeasuredSession],
    base: &Baseline,
    significant: &[bool],
    nominal_chi2: f64,
    n: usize,
) -> CandidateReport {
    let k = c.counted_params;
    let a = aicc(nominal_chi2, n, k);
    let gap = gap_pct(base, &base.predicted, significant);
    CandidateReport {
        effect: c.name.to_string(),
        parameters: BTreeMap::new(),
        effect_spec: format!(
            "{} (acts on none of the sessions holding the gap: not fitted)",
            c.name
        ),
        gap_before_pct: gap,
        gap_after_pct: gap,
        heldout_gap_before_pct: None,
        heldout_gap_after_pct: None,
        fitted_on: Vec::new(),
        validation_fitted_on: None,
        heldout: sessions.iter().map(|s| s.label.clone()).collect(),
        evidence: Evidence {
            method: "AICc",
            chi2: nominal_chi2,
            observables: n,
            parameters: k,
            aicc: a,
            delta_aicc: aicc(nominal_chi2, n, 0) - a,
            p_value: chi2_p_value(nominal_chi2, n.saturating_sub(k)),
        },
        acts: false,
        explains: false,
        fitted_effects: Vec::new(),
    }
}

/// The validation fit: on the one session of those it can be fitted on alone (`fittable`)
/// with the largest nominal chi-square, held against the other sessions (their gap's
/// observables). `acted_on`: the sessions whose model the candidate changes. `refit` fits
/// the candidate on that session alone (`None`: it failed, and no validation is reported).
fn validate(
    ev: &mut Evaluator<'_>,
    report: &mut CandidateReport,
    significant: &[bool],
    (fittable, acted_on): (&[bool], &[bool]),
    refit: impl FnOnce(&mut Evaluator<'_>, &[bool], &[bool]) -> Option<Vec<Effect>>,
) {
    let sessions = ev.sessions;
    if sessions.len() < 2 {
        return;
    }
    let base = ev.base;
    let Some(fit_session) = (0..sessions.len())
        .filter(|&s| fittable[s])
        .map(|s| {
            let mask: Vec<bool> = base.keys.iter().map(|(ks, _)| *ks == s).collect();
            let chi2 = base
                .whitener(&mask)
                .and_then(|w| w.whiten(&base.predicted))
                .map_or(0.0, |w| w.norm_squared());
            (s, chi2)
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(s, _)| s)
    else {
        return;
    };
    let which: Vec<bool> = (0..sessions.len()).map(|s| s == fit_session).collect();
    let mask: Vec<bool> = base.keys.iter().map(|(s, _)| *s == fit_session).collect();
    let others: Vec<bool> = (0..sessions.len()).map(|s| s != fit_session).collect();
    let acts_elsewhere = (0..sessions.len()).any(|s| others[s] && acted_on[s]);
    // a candidate that acts on the fitting session only leaves the others at the nominal
    // prediction whatever its parameters: its joint fit is the validation fit
    let held = if acts_elsewhere {
        let Some(effects) = refit(ev, &which, &mask) else {
            return;
        };
        let Some((held, _)) = ev.predict(&effects, &others) else {
            return;
        };
        held
    } else {
        base.predicted.clone()
    };
    // the held-out sessions' gap; where they hold none, every fitted observable of theirs (the
    // fit must not open a gap there either)
    let mut held_mask: Vec<bool> = base
        .keys
        .iter()
        .enumerate()
        .map(|(k, (s, _))| *s != fit_session && significant[k])
        .collect();
    if !held_mask.iter().any(|&b| b) {
        held_mask = base.keys.iter().map(|(s, _)| *s != fit_session).collect();
    }
    report.validation_fitted_on = Some(sessions[fit_session].label.clone());
    report.heldout = (0..sessions.len())
        .filter(|&s| s != fit_session)
        .map(|s| sessions[s].label.clone())
        .collect();
    report.heldout_gap_before_pct = gap_pct(base, &base.predicted, &held_mask);
    report.heldout_gap_after_pct = gap_pct(base, &held, &held_mask);
}

/// The verdict from the ranked candidates; `nominal` is the nominal model's chi-square and
/// its p-value.
fn verdict(
    sessions: &[MeasuredSession],
    (nominal_chi2, nominal_p): (f64, f64),
    candidates: &[CandidateReport],
    gap_present: bool,
    location: &GapLocation,
) -> Verdict {
    let plain =
        |kind: VerdictKind, effect: &str, best: Option<String>, explanation: String| Verdict {
            kind,
            effect: effect.into(),
            best,
            confounded_with: Vec::new(),
            suggested_test: None,
            unexplained_observables: Vec::new(),
            explanation,
        };
    if !gap_present {
        return plain(
            VerdictKind::NoGap,
            "none",
            candidates.first().map(|b| b.effect.to_string()),
            format!(
                "no gap: every observable is within 3 sigma of the model (measurement, model-form floor and material and machining tolerances), chi2 {nominal_chi2:.1} (p = {nominal_p:.1e}), and no candidate gains more than {EXPLAINS_DELTA_AICC} in AICc"
            ),
        );
    }
    let fitted: Vec<&CandidateReport> = candidates.iter().filter(|c| c.acts).collect();
    let best = fitted.iter().copied().find(|c| c.explains);
    // the best explaining candidate stands only if no candidate ranks far ahead of it while
    // leaving a residual the noise does not allow (that one says the library misses something)
    let best = best.filter(|b| {
        fitted
            .first()
            .is_none_or(|top| b.evidence.aicc - top.evidence.aicc < CONFOUNDED_DELTA_AICC)
    });
    let Some(best) = best else {
        let top = fitted.first().copied().or(candidates.first());
        let mut v = plain(
            VerdictKind::Unexplained,
            "unexplained",
            top.map(|b| b.effect.to_string()),
            match top {
                Some(b) => format!(
                    "a gap that no candidate of the library explains ({}): the best, {}, leaves chi2 {:.1} for {} observables (p = {:.1e}), AICc gain {:.1}",
                    location.summary,
                    b.effect,
                    b.evidence.chi2,
                    b.evidence.observables,
                    b.evidence.p_value,
                    b.evidence.delta_aicc
                ),
                None => format!(
                    "a gap that no candidate of the library acts on ({})",
                    location.summary
                ),
            },
        );
        v.unexplained_observables = location.observables.clone();
        return v;
    };
    // every fitted candidate within the window of the best explaining one, whether or not it
    // passes the residual test itself: the data do not tell them apart
    let mut confounded: Vec<&CandidateReport> = vec![best];
    confounded.extend(fitted.iter().copied().filter(|c| {
        c.effect != best.effect
            && (c.evidence.aicc - best.evidence.aicc).abs() < CONFOUNDED_DELTA_AICC
    }));
    if confounded.len() > 1 {
        let names: Vec<String> = confounded.iter().map(|c| c.effect.to_string()).collect();
        let suggested = super::separate::suggest(sessions, &confounded);
        return Verdict {
            kind: VerdictKind::Ambiguous,
            effect: "ambiguous".into(),
            best: Some(best.effect.to_string()),
            explanation: format!(
                "{} explain the gap about equally well (AICc within {CONFOUNDED_DELTA_AICC} of {}): these data cannot tell them apart",
                names.join(", "),
                best.effect
            ),
            confounded_with: names,
            suggested_test: Some(suggested),
            unexplained_observables: Vec::new(),
        };
    }
    // a gap that no observable shows alone and the chi-square allows is shown by the fit
    let joint_only = if location.observables.is_empty() && nominal_p >= MIN_P {
        format!(
            " (no observable alone is beyond 3 sigma and the nominal chi2 has p = {nominal_p:.1e}: the gap shows only against this alternative)"
        )
    } else {
        String::new()
    };
    plain(
        VerdictKind::Explained,
        &best.effect,
        Some(best.effect.to_string()),
        format!(
            "{} ({}) explains the gap{joint_only}: chi2 {:.1} -> {:.1} for {} observables, AICc gain {:.1}, the next candidate {:.1} behind",
            best.effect,
            best.effect_spec,
            nominal_chi2,
            best.evidence.chi2,
            best.evidence.observables,
            best.evidence.delta_aicc,
            candidates
                .iter()
                .find(|c| c.effect != best.effect)
                .map_or(f64::INFINITY, |c| c.evidence.aicc - best.evidence.aicc)
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fitted candidate with this AICc (the nominal model's is 100) and residual p-value.
    fn fitted(effect: &str, aicc: f64, p_value: f64) -> CandidateReport {
        let delta_aicc = 100.0 - aicc;
        CandidateReport {
            effect: effect.into(),
            parameters: BTreeMap::new(),
            effect_spec: effect.into(),
            gap_before_pct: None,
            gap_after_pct: None,
            heldout_gap_before_pct: None,
            heldout_gap_after_pct: None,
            fitted_on: Vec::new(),
            validation_fitted_on: None,
            heldout: Vec::new(),
            evidence: Evidence {
                method: "AICc",
                chi2: aicc - 2.0,
                observables: 9,
                parameters: 1,
                aicc,
                delta_aicc,
                p_value,
            },
            acts: true,
            explains: delta_aicc > EXPLAINS_DELTA_AICC && p_value > MIN_P,
            fitted_effects: Vec::new(),
        }
    }

    fn located(observables: &[&str]) -> GapLocation {
        GapLocation {
            observables: observables.iter().map(|s| s.to_string()).collect(),
            in_rotation: !observables.is_empty(),
            summary: format!("in rotation only: {}", observables.join(", ")),
            ..Default::default()
        }
    }

    #[test]
    fn every_candidate_within_the_window_is_confounded_whether_or_not_it_explains_alone() {
        // an independent tool's case: the pull named alone while the truth (O-rings warmer)
        // ran 5.9 behind with a residual the threshold refused (p 9e-4)
        let c = [
            fitted("magnetic_pull", 20.0, 0.3),
            fitted("support_temperature", 25.9, 9e-4),
        ];
        let v = verdict(
            &[],
            (100.0, 1e-12),
            &c,
            true,
            &located(&["critical.run-up.1.speed_rpm"]),
        );
        assert_eq!(v.kind, VerdictKind::Ambiguous, "{v:?}");
        assert_eq!(v.confounded_with, ["magnetic_pull", "support_temperature"]);
        // 7.5 behind: told apart
        let c = [
            fitted("magnetic_pull", 20.0, 0.3),
            fitted("support_temperature", 27.5, 0.2),
        ];
        let v = verdict(&[], (100.0, 1e-12), &c, true, &located(&["x"]));
        assert_eq!(v.kind, VerdictKind::Explained);
        assert_eq!(v.effect, "magnetic_pull");
    }

    #[test]
    fn a_gap_no_candidate_explains_is_unexplained_not_none_and_names_where_it_lies() {
        let c = [fitted("support_stiffness", 60.0, 1e-9)];
        let v = verdict(
            &[],
            (100.0, 1e-12),
            &c,
            true,
            &located(&["waterfall.branch1.freq_hz"]),
        );
        assert_eq!(v.kind, VerdictKind::Unexplained, "{v:?}");
        assert_eq!(v.effect, "unexplained");
        assert_eq!(v.unexplained_observables, ["waterfall.branch1.freq_hz"]);
        assert!(
            v.explanation.contains("waterfall.branch1"),
            "{}",
            v.explanation
        );
        // a candidate far ahead of the only explaining one, with a residual the noise does
        // not allow: the library misses something
        let c = [
            fitted("support_stiffness", 30.0, 1e-6),
            fitted("added_mass", 45.0, 0.5),
        ];
        let v = verdict(&[], (100.0, 1e-12), &c, true, &located(&["x"]));
        assert_eq!(v.kind, VerdictKind::Unexplained, "{v:?}");
        // no gap at all
        let v = verdict(&[], (3.0, 0.9), &[], false, &located(&[]));
        assert_eq!((v.kind, v.effect.as_str()), (VerdictKind::NoGap, "none"));
    }
}
