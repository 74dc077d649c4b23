//! What a diagnosis reports: the gap observable by observable, every candidate with its
//! parameters, evidence and validation, the verdict of one of four kinds, and the table a
//! person reads. Plain data and its rendering; the fit that fills it is `fit`.

use super::gap::{GapItem, GapLocation};
use crate::effects::Effect;
use serde::Serialize;
use std::collections::BTreeMap;

/// One observable of the gap, with the total uncertainty the diagnosis uses.
#[derive(Clone, Debug, Serialize)]
pub struct GapEntry {
    pub session: String,
    /// Its `std` is one standard deviation of `measured - predicted`: the measurement's, the
    /// model's accuracy and the nuisance (`observe`), the measurement's only for FRF levels;
    /// `sigmas` and `significant` (beyond 3 sigma for a fitted observable) are against it.
    #[serde(flatten)]
    pub item: GapItem,
    /// In the fit and the evidence.
    pub fitted: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct ParameterValue {
    pub value: f64,
    /// One standard deviation from the fit's covariance (NaN: not identified).
    pub std: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Evidence {
    pub method: &'static str,
    pub chi2: f64,
    pub observables: usize,
    pub parameters: usize,
    pub aicc: f64,
    /// Nominal model's AICc minus this candidate's: positive is better than no effect.
    pub delta_aicc: f64,
    /// Probability of a chi-square this large or larger from noise alone.
    pub p_value: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct CandidateReport {
    /// A library candidate's name, or two joined by `+` (a pair fitted together).
    pub effect: String,
    pub parameters: BTreeMap<String, ParameterValue>,
    /// The fitted effect in `spinrig simulate --effect` form.
    pub effect_spec: String,
    /// rms `error_pct` of the gap's observables before and after, on the data fitted.
    pub gap_before_pct: Option<f64>,
    pub gap_after_pct: Option<f64>,
    /// The same on the sessions held out of the validation fit (none: one session).
    pub heldout_gap_before_pct: Option<f64>,
    pub heldout_gap_after_pct: Option<f64>,
    /// The sessions of the joint fit (parameters, evidence, `gap_*`).
    pub fitted_on: Vec<String>,
    /// The validation fit: on this session alone ...
    pub validation_fitted_on: Option<String>,
    /// ... held against these (`heldout_*`).
    pub heldout: Vec<String>,
    pub evidence: Evidence,
    /// Acts on the model of at least one session.
    pub acts: bool,
    pub explains: bool,
    /// The fitted effects (one, two for a pair, none when not fitted).
    #[serde(skip)]
    pub fitted_effects: Vec<Effect>,
}

/// What the diagnosis concludes: one of four things.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VerdictKind {
    /// No observable leaves the model beyond its uncertainty, the chi-square allows the
    /// nominal model and no candidate gains enough to show a gap.
    NoGap,
    /// One candidate (or pair) explains the gap, and none other comes within the window.
    Explained,
    /// Several candidates explain it within `CONFOUNDED_DELTA_AICC` of the best.
    Ambiguous,
    /// A gap stands that no candidate of the library explains.
    Unexplained,
}

#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    pub kind: VerdictKind,
    /// The explaining candidate's name (`explained`), or `none` (no gap), `ambiguous`,
    /// `unexplained`.
    pub effect: String,
    /// The best-ranked candidate, also when ambiguous or unexplained.
    pub best: Option<String>,
    /// Ambiguous: every fitted candidate within `CONFOUNDED_DELTA_AICC` of the best
    /// explaining one, that one first.
    pub confounded_with: Vec<String>,
    pub suggested_test: Option<String>,
    /// Observables that leave the model and that the verdict does not account for: with an
    /// explaining effect, those still beyond 3 sigma once it is added; unexplained, every
    /// one beyond 3 sigma.
    pub unexplained_observables: Vec<String>,
    pub explanation: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct Diagnosis {
    pub sessions: Vec<String>,
    pub gap: Vec<GapEntry>,
    pub location: GapLocation,
    /// Chi-square of the nominal model over the fitted observables, and their number.
    pub nominal_chi2: f64,
    pub observables: usize,
    pub gap_present: bool,
    pub candidates: Vec<CandidateReport>,
    pub verdict: Verdict,
    /// The gap again with the best candidate's fitted effect added (empty: no candidate).
    pub gap_after: Vec<GapEntry>,
    /// Model evaluations spent.
    pub evaluations: usize,
}

impl Diagnosis {
    /// `g`'s observable in `gap_after` (with the best candidate added).
    pub fn after_of(&self, g: &GapEntry) -> Option<&GapEntry> {
        self.gap_after
            .iter()
            .find(|a| a.session == g.session && a.item.observable == g.item.observable)
    }
}

/// The diagnosis as text: the gap, the candidates ranked, the verdict.
pub fn table(d: &Diagnosis) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(o, "sessions: {}", d.sessions.join(", "));
    let _ = writeln!(
        o,
        "gap: {} (nominal chi2 {:.1} for {} fitted observables)",
        d.location.summary, d.nominal_chi2, d.observables
    );
    let _ = writeln!(
        o,
        "  {:<24} {:<38} {:>12} {:>12} {:>8} {:>7}{}",
        "session",
        "observable",
        "measured",
        "predicted",
        "error %",
        "sigma",
        if d.gap_after.is_empty() {
            ""
        } else {
            "  after %"
        }
    );
    for g in &d.gap {
        let after = d
            .after_of(g)
            .map_or(String::new(), |a| format!("  {:>+7.2}", a.item.error_pct));
        let _ = writeln!(
            o,
            "  {:<24} {:<38} {:>12.5} {:>12.5} {:>+8.2} {:>7.1}{}{}",
            g.session,
            g.item.observable,
            g.item.measured,
            g.item.predicted,
            g.item.error_pct,
            g.item.sigmas,
            after,
            match (
                g.item.significant,
                g.fitted,
                super::observe::located(&g.item.observable),
            ) {
                (true, true, _) => "  GAP",
                (true, false, true) => "  GAP (not fitted)",
                (true, false, false) => "  (not fitted)",
                _ => "",
            }
        );
    }
    if !d.candidates.is_empty() {
        let _ = writeln!(o, "candidates (ranked by AICc):");
        for c in &d.candidates {
            let pct = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
            let _ = writeln!(
                o,
                "  {:<22} dAICc {:>+9.1} chi2 {:>9.1} p {:>8.1e}  gap {} -> {} %  held-out {} -> {} %  {}{}",
                c.effect,
                c.evidence.delta_aicc,
                c.evidence.chi2,
                c.evidence.p_value,
                pct(c.gap_before_pct),
                pct(c.gap_after_pct),
                pct(c.heldout_gap_before_pct),
                pct(c.heldout_gap_after_pct),
                c.effect_spec,
                if c.explains { "  explains" } else { "" }
            );
        }
    }
    let v = &d.verdict;
    let _ = writeln!(o, "verdict: {}: {}", v.effect, v.explanation);
    if let Some(t) = &v.suggested_test {
        let _ = writeln!(o, "suggested test: {t}");
    }
    o
}
