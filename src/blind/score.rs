//! The scores of a blind run: how often the verdict names the hidden effect, by class, with
//! the confusion matrix, and their table.

use super::*;

pub(super) fn score(seed: u64, cases: Vec<CaseReport>, wall_time_s: f64) -> BlindReport {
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
    let mut shrink: Vec<f64> = named_right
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
        median_parameter_error: crate::dsp::median(
            &mut named_right
                .iter()
                .filter_map(|c| c.parameter_error)
                .collect::<Vec<_>>(),
        ),
        median_withheld_shrink: crate::dsp::median(&mut shrink),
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
