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

use super::DiagnoseError;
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

mod diagnosis;
mod pairs;

pub use diagnosis::{diagnose, diagnose_watched, diagnose_with, gap_pct};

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
    /// Told of every evaluation as it is made.
    progress: &'a dyn crate::progress::Progress,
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
            self.count(evaluated);
            Some((self.base.predicted_with(&changed)?, evaluated > 0))
        })();
        self.memo.insert(key, predicted.clone());
        predicted
    }

    fn count(&mut self, evaluations: usize) {
        self.evaluations += evaluations;
        self.progress.advance(evaluations as u64);
    }

    /// Full item lists with `effects` on every session (for the report; the nominal lists
    /// where a model fails).
    fn items(&mut self, effects: &[Effect]) -> Vec<Vec<GapItem>> {
        let all = vec![true; self.sessions.len()];
        let changed = observe_with(self.sessions, effects, &all, Scope::All).unwrap_or_default();
        self.count(changed.iter().filter(|c| c.is_some()).count());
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
        ev.count(n);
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
