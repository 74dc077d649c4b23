//! Pairs of candidates fitted together: each from its single fit, the other part over its
//! start grid, both refined by least squares; which pairs are fitted.

use super::diagnosis::{effect_spec, validate};
use super::*;

/// A single candidate's fit, as a pair fit starts from it.
#[derive(Clone)]
pub(super) struct SingleFit<'a> {
    pub(super) candidate: &'a Candidate,
    pub(super) x: Vec<f64>,
    pub(super) variant: Option<End>,
}

/// A pair's start: both parts' parameters, and each part's variant.
pub(super) type PairStart = (Vec<f64>, Option<End>, Option<End>);

/// Two candidates fitted together on every session (against the nominal covariance): each
/// part at its own single fit with the other over its start grid (every variant of it: a
/// single fit's choice of a disk's end was made with the other effect absent), the cheapest
/// start of each kind refined by least squares over both parts' parameters, the better end
/// kept. A single fit absorbs what it can of both effects, so the other part's grid is
/// searched about it before the two move together.
pub(super) fn fit_pair(
    ev: &mut Evaluator<'_>,
    a: &SingleFit<'_>,
    b: &SingleFit<'_>,
) -> Option<PairFit> {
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
pub(super) struct PairFit {
    pub(super) effects: Vec<Effect>,
    pub(super) fit: crate::optim::Fit,
    pub(super) variants: (Option<End>, Option<End>),
    pub(super) predicted: DVector<f64>,
}

/// The two effects of a pair at parameters `x` (`a`'s, then `b`'s).
pub(super) fn pair_effects(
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
pub(super) fn refine_pair(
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
pub(super) fn pairs_to_fit(count: usize) -> Vec<(usize, usize)> {
    (0..count.min(2))
        .flat_map(|i| (i + 1..count).map(move |j| (i, j)))
        .collect()
}

/// The pairs of `pairs_to_fit` among the single fits (best first), each fitted together and
/// reported as a candidate named `a+b`, with its parameters named `a.param` and `b.param`.
pub(super) fn pair_candidates(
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
