//! The whole diagnosis of sessions: the gap and where it lies, the candidates fitted
//! (singly and in pairs) and ranked, their validation on the sessions they were not fitted
//! on, and the verdict.

use super::pairs::*;
use super::*;

/// rms `error_pct` over the keys in `mask` for a prediction (`None`: no key).
pub fn gap_pct(base: &Baseline, predicted: &DVector<f64>, mask: &[bool]) -> Option<f64> {
    let errs: Vec<f64> = (0..base.keys.len())
        .filter(|&k| mask[k])
        .map(|k| 100.0 * (base.measured[k] - predicted[k]) / predicted[k])
        .collect();
    (!errs.is_empty()).then(|| (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt())
}

pub(super) fn effect_spec(e: &Effect) -> String {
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
                item.significant = item.sigmas > crate::diagnose::gap::SIGNIFICANT_SIGMAS;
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
pub fn diagnose(sessions: &[MeasuredSession]) -> Result<Diagnosis, DiagnoseError> {
    diagnose_watched(sessions, &crate::progress::Unwatched)
}

/// `diagnose`, telling `progress` of every model evaluation (their number is not known in
/// advance).
pub fn diagnose_watched(
    sessions: &[MeasuredSession],
    progress: &dyn crate::progress::Progress,
) -> Result<Diagnosis, DiagnoseError> {
    let base = Baseline::new(sessions)?;
    progress.begin(None, "model evaluations");
    fit_all(sessions, &base, progress)
}

/// `diagnose` with the sessions' baseline already computed.
pub fn diagnose_with(
    sessions: &[MeasuredSession],
    base: &Baseline,
) -> Result<Diagnosis, DiagnoseError> {
    fit_all(sessions, base, &crate::progress::Unwatched)
}

fn fit_all(
    sessions: &[MeasuredSession],
    base: &Baseline,
    progress: &dyn crate::progress::Progress,
) -> Result<Diagnosis, DiagnoseError> {
    let first = sessions
        .first()
        .ok_or_else(|| DiagnoseError::Unfit("no session to diagnose".into()))?;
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
                significant: g.item.significant
                    && crate::diagnose::observe::located(&g.item.observable),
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
        progress,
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
            .filter(|g| g.item.significant && crate::diagnose::observe::located(&g.item.observable))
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
pub(super) fn validate(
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
        let suggested = crate::diagnose::separate::suggest(sessions, &confounded);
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
