//! Acceptance checks of analysed sessions against the rig config's limits, and their reports:
//! a table for people, JSON for scripts, JUnit XML for CI systems.
//!
//! Run-ups: each predicted critical speed (the 1X peak of the model's response to the fitted
//! unbalance, at the response sensor) against the measured one; the separation margin of the
//! first flexural critical; the largest 1X; the balance grade. Hammer tests: each free-free
//! mode in band against the model, and the coherence at the measured modes.

use crate::analysis::{HammerResults, RunupResults};
use crate::pipeline::{GivenConfig, SessionResults};
use crate::replay::{ReplayError, replay_analysed};
use std::fmt::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum AcceptError {
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// The session cannot be checked (not a hammer test or a run-up, no 1X cut).
    #[error("{file}: {message}")]
    Unfit { file: PathBuf, message: String },
}

/// Every check of every recording in `files`, analysed with the config the one rule gives
/// each (`given`, else its own). A file that cannot be judged (unreadable, damaged, or with
/// too little usable data) is listed in `not_analysable` and never passes or fails; the other
/// files are still checked.
pub fn accept(files: &[PathBuf], given: &GivenConfig) -> AcceptReport {
    let mut report = AcceptReport::default();
    for path in files {
        match file_checks(path, given) {
            Ok((test, checks)) => report.add(&path.display().to_string(), &test, checks),
            Err(e) => {
                report.not_analysable.push(NotAnalysable {
                    file: path.display().to_string(),
                    message: e.to_string(),
                });
                report.errors.push(e);
                report.passed = false;
            }
        }
    }
    report
}

/// The checks of one file: its test kind and checks, or why it cannot be judged.
fn file_checks(path: &Path, given: &GivenConfig) -> Result<(String, Vec<Check>), AcceptError> {
    let file = path.display().to_string();
    let unfit = |message: String| AcceptError::Unfit {
        file: path.to_path_buf(),
        message: format!("not analysable: {message}"),
    };
    let r = replay_analysed(path, given)?;
    let test = r.session.get("test").cloned().unwrap_or_default();
    let checks = match &r.analysis {
        Some(SessionResults::Hammer(h)) if !h.hits.iter().any(|x| x.accepted) => {
            let mut reasons = std::collections::BTreeMap::<&str, usize>::new();
            for x in &h.hits {
                *reasons
                    .entry(x.reason.as_deref().unwrap_or("rejected"))
                    .or_default() += 1;
            }
            let reasons: Vec<String> = reasons.iter().map(|(r, n)| format!("{n} x {r}")).collect();
            return Err(unfit(format!(
                "no accepted hit ({} hits{}{})",
                h.hits.len(),
                if reasons.is_empty() { "" } else { ": " },
                reasons.join("; ")
            )));
        }
        Some(SessionResults::Hammer(h)) => hammer_checks(&file, h),
        Some(SessionResults::Runup(u)) if u.order_1x.is_empty() => {
            return Err(unfit(format!(
                "no 1X cut: the recording has neither tacho edges nor a 1X line on '{}'",
                u.response_channel
            )));
        }
        Some(SessionResults::Runup(u)) => runup_checks(&file, u),
        None => {
            return Err(AcceptError::Unfit {
                file: path.to_path_buf(),
                message: format!(
                    "the session's test is '{}'; accept checks hammer tests and run-ups",
                    if test.is_empty() {
                        "not recorded"
                    } else {
                        test.as_str()
                    }
                ),
            });
        }
    };
    Ok((test, checks))
}

/// A file that could not be judged, and why.
#[derive(Clone, Debug, serde::Serialize)]
pub struct NotAnalysable {
    pub file: String,
    pub message: String,
}

/// One check.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Check {
    pub file: String,
    pub name: String,
    pub measured: Option<f64>,
    pub predicted: Option<f64>,
    pub limit: f64,
    pub unit: &'static str,
    pub passed: bool,
    /// What the limit means and what was found.
    pub detail: String,
}

/// Everything `spinrig accept` reports.
#[derive(Debug, Default, serde::Serialize)]
pub struct AcceptReport {
    pub files: Vec<FileResult>,
    pub checks: Vec<Check>,
    /// Files that could not be judged: the run is bad input (exit 2), never a pass.
    pub not_analysable: Vec<NotAnalysable>,
    pub passed: bool,
    /// The errors behind `not_analysable`, for the caller's exit code.
    #[serde(skip)]
    pub errors: Vec<AcceptError>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct FileResult {
    pub file: String,
    pub test: String,
    pub checks: usize,
    pub failed: usize,
}

impl AcceptReport {
    pub fn add(&mut self, file: &str, test: &str, checks: Vec<Check>) {
        self.files.push(FileResult {
            file: file.to_string(),
            test: test.to_string(),
            checks: checks.len(),
            failed: checks.iter().filter(|c| !c.passed).count(),
        });
        self.checks.extend(checks);
        self.passed = self.checks.iter().all(|c| c.passed)
            && !self.checks.is_empty()
            && self.not_analysable.is_empty();
    }

    pub fn table(&self) -> String {
        let mut s = String::new();
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.4}"));
        for f in &self.files {
            let _ = writeln!(
                s,
                "{} ({} test): {} checks, {} failed",
                f.file, f.test, f.checks, f.failed
            );
            let _ = writeln!(
                s,
                "  {:<28} {:>12} {:>12} {:>10} {:<8} result",
                "check", "measured", "predicted", "limit", "unit"
            );
            for c in self.checks.iter().filter(|c| c.file == f.file) {
                let _ = writeln!(
                    s,
                    "  {:<28} {:>12} {:>12} {:>10} {:<8} {}  {}",
                    c.name,
                    fmt(c.measured),
                    fmt(c.predicted),
                    format!("{:.4}", c.limit),
                    c.unit,
                    if c.passed { "PASS" } else { "FAIL" },
                    c.detail
                );
            }
        }
        for n in &self.not_analysable {
            let _ = writeln!(s, "{}: NOT ANALYSABLE: {}", n.file, n.message);
        }
        let verdict = match (self.passed, self.not_analysable.is_empty()) {
            (true, _) => "ACCEPTED",
            (false, true) => "REJECTED",
            (false, false) => "NOT JUDGED: some files could not be analysed",
        };
        let _ = writeln!(s, "{verdict}");
        s
    }

    /// The report as JUnit XML: a test suite per file, a test case per check, failed checks
    /// as failures, files that could not be judged as errors. Written here rather than by
    /// `quick-junit` 0.8, whose `skipped` attribute on `<testsuites>` the JUnit schema that
    /// Jenkins publishes does not allow; this output validates against it.
    pub fn junit(&self) -> String {
        let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        let failures = self.checks.iter().filter(|c| !c.passed).count();
        let _ = writeln!(
            s,
            "<testsuites name=\"spinrig accept\" tests=\"{}\" failures=\"{failures}\" errors=\"{}\">",
            self.checks.len() + self.not_analysable.len(),
            self.not_analysable.len()
        );
        for f in &self.files {
            let _ = writeln!(
                s,
                "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{}\">",
                xml_attribute(&f.file),
                f.checks,
                f.failed
            );
            for c in self.checks.iter().filter(|c| c.file == f.file) {
                let _ = write!(
                    s,
                    "    <testcase classname=\"spinrig.accept.{}\" name=\"{}\"",
                    xml_attribute(&f.test),
                    xml_attribute(&c.name)
                );
                if c.passed {
                    let _ = writeln!(s, "/>");
                } else {
                    let _ = writeln!(
                        s,
                        ">\n      <failure message=\"{}\"/>\n    </testcase>",
                        xml_attribute(&c.detail)
                    );
                }
            }
            let _ = writeln!(s, "  </testsuite>");
        }
        for n in &self.not_analysable {
            let _ = writeln!(
                s,
                "  <testsuite name=\"{}\" tests=\"1\" errors=\"1\">\n    <testcase classname=\"spinrig.accept\" name=\"analysable\">\n      <error message=\"{}\"/>\n    </testcase>\n  </testsuite>",
                xml_attribute(&n.file),
                xml_attribute(&n.message)
            );
        }
        s.push_str("</testsuites>\n");
        s
    }
}

/// `text` as the value of an XML attribute: markup escaped, line breaks and tabs as character
/// references (an XML parser turns them into spaces otherwise), and the control characters
/// XML 1.0 does not allow dropped.
fn xml_attribute(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c if c < ' ' || c == '\u{fffe}' || c == '\u{ffff}' => {}
            c => out.push(c),
        }
    }
    out
}

/// The checks of a spin-up session.
pub fn runup_checks(file: &str, r: &RunupResults) -> Vec<Check> {
    let a = &r.acceptance;
    let mut v = Vec::new();
    let check = |name: String,
                 measured: Option<f64>,
                 predicted: Option<f64>,
                 limit: f64,
                 unit: &'static str,
                 passed: bool,
                 detail: String| Check {
        file: file.to_string(),
        name,
        measured,
        predicted,
        limit,
        unit,
        passed,
        detail,
    };
    let mut index: std::collections::BTreeMap<&str, usize> = Default::default();
    for c in &r.critical_speeds {
        let i = index.entry(c.sweep).or_insert(0);
        *i += 1;
        let detail = match (&c.measured, c.error_pct) {
            (Some(m), Some(e)) => format!(
                "{e:+.2} % (limit +/-{} %), amplification factor {}, {}",
                c.tolerance_pct,
                m.amplification_factor
                    .map_or("-".into(), |x| format!("{x:.2}")),
                match (m.phase_checked, m.phase_shift_deg) {
                    (true, Some(x)) => format!("phase shift {x:.0} deg"),
                    _ => "phase not checked (no tacho: amplitude of the 1X line only)".into(),
                }
            ),
            _ => format!(
                "no 1X peak with a phase shift within 15 % of the predicted {:.0} rpm",
                c.predicted_rpm
            ),
        };
        v.push(check(
            format!("critical_speed.{}.{}", c.sweep, i),
            c.measured.as_ref().map(|m| m.speed_rpm),
            Some(c.predicted_rpm),
            c.tolerance_pct,
            "rpm, %",
            c.passed,
            detail,
        ));
    }
    let p = &r.prediction;
    let min = a.min_separation_margin_pct;
    let (run, rated) = (p.run_separation_margin_pct, p.separation_margin_pct);
    v.push(check(
        "separation_margin".into(),
        run,
        rated,
        min,
        "%",
        run.is_some_and(|x| x >= min) && rated.is_some_and(|x| x >= min),
        match p.first_flexural_critical_rpm {
            Some(f) => format!(
                "first flexural critical {f:.0} rpm over the highest speed of the run (measured) and the rated {:.0} rpm (predicted); at least {min} %",
                p.rated_speed_rpm
            ),
            None => "no flexural critical in the Campbell sweep: raise analysis.campbell_max_speed_rpm".into(),
        },
    ));
    let predicted_max = r.predicted_1x.iter().copied().fold(0.0, f64::max);
    v.push(check(
        "one_x_amplitude".into(),
        (!r.order_1x.is_empty()).then_some(r.max_one_x),
        (!r.predicted_1x.is_empty()).then_some(predicted_max),
        r.max_one_x_limit,
        "channel",
        !r.order_1x.is_empty() && r.max_one_x <= r.max_one_x_limit,
        format!(
            "largest 1X of {} over the run (predicted: the model's response to the fitted unbalance)",
            r.response_channel
        ),
    ));
    let b = r.balance.as_ref();
    v.push(check(
        "balance_grade".into(),
        b.map(|b| b.balance_grade_mm_s),
        b.map(|b| b.design_grade_mm_s),
        a.max_balance_grade_mm_s,
        "mm/s",
        b.is_some_and(|b| b.balance_grade_mm_s <= a.max_balance_grade_mm_s),
        match b {
            Some(b) => format!(
                "G {:.2} +/- {:.2} mm/s ({} fit, misfit {:.1} %); predicted: the design grade",
                b.balance_grade_mm_s, b.balance_grade_std_mm_s, b.fit, b.fit_error_pct
            ),
            None if r.one_x_source == "vibration" => {
                "the unbalance fit needs the 1X phase, which only the tacho gives".into()
            }
            None => "too few 1X points to fit the unbalance".into(),
        },
    ));
    v
}

/// The checks of a hammer session: `tolerance_pct` on each mode, `min_coherence` at the modes.
pub fn hammer_checks(file: &str, h: &HammerResults) -> Vec<Check> {
    let (tolerance_pct, min_coherence) = (h.tolerance_pct, h.min_coherence);
    let mut v = Vec::new();
    for c in &h.comparison {
        let passed = c.error_pct.is_some_and(|e| e.abs() <= tolerance_pct);
        v.push(Check {
            file: file.to_string(),
            name: format!("free_free_mode.{}", c.mode),
            measured: c.measured_hz,
            predicted: Some(c.predicted_hz),
            limit: tolerance_pct,
            unit: "Hz, %",
            passed,
            detail: match c.error_pct {
                Some(e) => format!("{e:+.2} % (eq 3.16; limit +/-{tolerance_pct} %)"),
                None => "no measured mode within 15 % of the prediction".into(),
            },
        });
    }
    let coherence = h.frf.as_ref().and_then(|f| {
        h.modes
            .iter()
            .filter_map(|m| {
                let i = f.freq_hz.partition_point(|&x| x < m.freq_hz);
                f.coherence.get(i).copied()
            })
            .reduce(f64::min)
    });
    v.push(Check {
        file: file.to_string(),
        name: "coherence_at_modes".into(),
        measured: coherence,
        predicted: None,
        limit: min_coherence,
        unit: "",
        passed: coherence.is_some_and(|c| c >= min_coherence),
        detail: match (&h.frf, coherence) {
            (None, _) => "no accepted hit, so no FRF".into(),
            (Some(f), Some(_)) => format!(
                "lowest H1 coherence at the {} measured modes, {} hits averaged",
                h.modes.len(),
                f.hits_averaged
            ),
            (Some(_), None) => "no mode identified in band".into(),
        },
    });
    v
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_attribute_keeps_its_line_breaks_and_loses_what_xml_forbids() {
        assert_eq!(
            super::xml_attribute("a <b> & \"c\"\n\td\u{1}e"),
            "a &lt;b&gt; &amp; &quot;c&quot;&#10;&#9;de"
        );
    }
}
