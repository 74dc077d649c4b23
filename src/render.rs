//! The text people read: each command's result rendered as a table or a summary line (the
//! same results `--json` prints as one document). `report` renders the model's predictions,
//! `diagnose::report` a diagnosis.

use crate::daemon::RunReport;
use crate::pipeline::SessionResults;
use crate::recover::RecoverReport;
use crate::replay::ReplayReport;
use crate::simulate::SimulateReport;
use std::fmt::Write;
use std::path::Path;

/// `spinrig replay`: the session, the channels, what the file held and what the analysis found.
pub fn replay_table(r: &ReplayReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} ({}){}",
        r.file,
        r.format,
        if r.complete { "" } else { ", INCOMPLETE" }
    );
    if !r.session.is_empty() {
        let get = |k: &str| r.session.get(k).map_or("-", String::as_str);
        let _ = writeln!(
            s,
            "session: test {}, rig {}, source {}",
            get("test"),
            get("rig"),
            get("source")
        );
        if let (Some(e), Some(p)) = (
            r.session.get("excitation_point_mm"),
            r.session.get("response_point_mm"),
        ) {
            let _ = writeln!(s, "         excitation at {e} mm, response at {p} mm");
        }
    }
    let _ = writeln!(
        s,
        "config attached: {}",
        if r.config_attached { "yes" } else { "no" }
    );
    let _ = writeln!(
        s,
        "{:<12} {:>8} {:>11} {:>10} {:>9} {:>6} {:>9} {:>8}  {:>12} {:>12}",
        "channel",
        "unit",
        "rate Hz",
        "samples",
        "seconds",
        "gaps",
        "missing",
        "non-fin",
        "min",
        "max"
    );
    let finite = |x: Option<f32>| x.map_or_else(|| "-".to_string(), |v| format!("{v:.4}"));
    for (name, t) in &r.channels {
        let _ = writeln!(
            s,
            "{name:<12} {:>8} {:>11} {:>10} {:>9.3} {:>6} {:>9} {:>8}  {:>12} {:>12}",
            t.unit,
            t.sample_rate_hz,
            t.samples,
            t.duration_s,
            t.gaps.len(),
            t.missing_samples,
            t.non_finite_samples,
            finite(t.min),
            finite(t.max)
        );
    }
    for (topic, n) in &r.results {
        let _ = writeln!(s, "results: {topic}: {n} messages");
    }
    for (kind, n) in &r.ingest_events {
        let _ = writeln!(s, "ingest: {kind}: {n}");
    }
    for e in &r.ingest_notes {
        let _ = writeln!(
            s,
            "  {} at {:.6} s: {}: {}",
            e.channel, e.time_s, e.kind, e.detail
        );
    }
    if r.ingest_notes_left_off > 0 {
        let _ = writeln!(s, "  ... and {} more", r.ingest_notes_left_off);
    }
    if let Some(d) = &r.damage {
        for c in &d.damaged_chunks {
            let _ = writeln!(s, "damaged: {c}");
        }
    }
    for (topic, n) in &r.skipped_topics {
        let _ = writeln!(s, "skipped unknown topic {topic}: {n} messages");
    }
    if let Some(d) = &r.decode {
        let _ = writeln!(
            s,
            "CAN: {} frames, {} decoded, {} lost ({} samples), {} out of order, {} unknown ID, {} wrong length",
            d.frames,
            d.decoded_frames,
            d.lost_frames,
            d.lost_samples,
            d.out_of_order,
            d.unknown_id,
            d.wrong_length
        );
    }
    if let Some(SessionResults::Hammer(h)) = &r.analysis {
        let accepted = h.hits.iter().filter(|x| x.accepted).count();
        let _ = writeln!(
            s,
            "hammer: {} hits, {accepted} accepted; {}",
            h.hits.len(),
            h.verdict
                .as_ref()
                .map_or("no verdict", |v| v.reason.as_str())
        );
    }
    if let Some(SessionResults::Runup(u)) = &r.analysis {
        let sources: Vec<String> = u
            .speed
            .estimates
            .iter()
            .map(|(k, n)| format!("{n} from the {k}"))
            .collect();
        let _ = writeln!(
            s,
            "speed: up to {:.0} rpm; {} estimates ({}); {} tacho dropouts, {} glitches",
            u.speed.max_speed_rpm,
            u.speed.estimates.values().sum::<u64>(),
            sources.join(", "),
            u.speed.tacho_dropouts,
            u.speed.tacho_glitches
        );
        let _ = writeln!(
            s,
            "orders: {} 1X points ({}), {} 2X; waterfall: {} rows",
            u.order_1x.len(),
            u.one_x_source,
            u.order_2x.len(),
            u.waterfall_rows
        );
        for c in &u.critical_speeds {
            let _ = writeln!(
                s,
                "critical speed ({}): measured {}, predicted {:.0} rpm (Campbell {}), {}",
                c.sweep,
                c.measured.as_ref().map_or("none".into(), |m| format!(
                    "{:.0} rpm, amplification factor {}",
                    m.speed_rpm,
                    m.amplification_factor
                        .map_or("-".into(), |x| format!("{x:.2}"))
                )),
                c.predicted_rpm,
                c.campbell_rpm.map_or("-".into(), |x| format!("{x:.0}")),
                if c.passed {
                    "within tolerance"
                } else {
                    "OUT OF TOLERANCE"
                }
            );
        }
        if let Some(b) = &u.balance {
            let _ = writeln!(
                s,
                "balance: G {:.2} +/- {:.2} mm/s ({} fit; limit G {})",
                b.balance_grade_mm_s, b.balance_grade_std_mm_s, b.fit, b.limit_mm_s
            );
        }
        for a in &u.alarms {
            let _ = writeln!(s, "ALARM {} at {:.2} s: {}", a.kind, a.time_s, a.message);
        }
    }
    if let Some(e) = &r.analysis_error {
        let _ = writeln!(s, "not analysed: {e}");
    }
    let _ = writeln!(s, "read in {:.3} s", r.wall_time_s);
    s
}

/// `spinrig simulate`: what was written.
pub fn simulate_summary(report: &SimulateReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} test of rig '{}', seed {}, {:.2} s at {} Hz: {} blocks, {} samples{}, {:.2} MB, in {:.2} s",
        report.output,
        report.test,
        report.rig,
        report.seed,
        report.duration_s,
        report.sample_rate_hz,
        report.blocks,
        report.samples,
        if report.can_frames > 0 {
            format!(", {} CAN frames", report.can_frames)
        } else {
            String::new()
        },
        report.bytes as f64 / 1e6,
        report.wall_time_s
    );
    if let Some(t) = &report.truth {
        let _ = writeln!(s, "truth: {t}");
    }
    s
}

/// `spinrig run`: what the daemon recorded and why it stopped.
pub fn run_summary(report: &RunReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} blocks ({} samples) recorded in {} (reports {}); {} results messages; {} blocks ({:.1} s of data) not analysed; {} source failures; stopped by {} after {:.1} s",
        report.blocks,
        report.samples,
        report.files.join(", "),
        report.reports.join(", "),
        report.results_messages,
        report.skipped_analysis,
        report.skipped_analysis_s,
        report.source_failures,
        report.stopped_by,
        report.wall_time_s
    );
    s
}

/// `spinrig recover`: what was kept, and what the input's damage lost.
pub fn recover_summary(output: &Path, report: &RecoverReport) -> String {
    let mut s = String::new();
    let span = match (report.first_log_time_ns, report.last_log_time_ns) {
        (Some(a), Some(b)) => format!(", {:.3} s of data", b.saturating_sub(a) as f64 * 1e-9),
        _ => String::new(),
    };
    let _ = writeln!(
        s,
        "{}: {} messages, {} metadata records, {} attachments kept{span}",
        output.display(),
        report.messages,
        report.metadata,
        report.attachments
    );
    for c in &report.damaged_chunks {
        let _ = writeln!(s, "input damage: {c}; the chunks after it were kept");
    }
    if report.orphan_messages > 0 {
        let _ = writeln!(
            s,
            "{} messages dropped: their channel was defined in a damaged chunk",
            report.orphan_messages
        );
    }
    match &report.damage {
        Some(d) => {
            let _ = writeln!(s, "input damage: {d}\neverything after it is lost");
        }
        None if report.input_complete => {
            let _ = writeln!(s, "the input was already complete");
        }
        None => {}
    }
    s
}

/// One blind case of `diagnose --blind N --case K`: what was hidden, then its diagnosis'
/// table.
pub fn blind_case(k: usize, seed: u64, case: &crate::blind::CaseReport, diagnosis: &str) -> String {
    format!(
        "case {k} of seed {seed}: hidden {} (nuisance E {:+.2} %, density {:+.2} %, diameters {:+.2} %, noise x{:.2})\n{diagnosis}",
        serde_json::to_string(&case.hidden).unwrap_or_default(),
        100.0 * case.nuisance[0],
        100.0 * case.nuisance[1],
        100.0 * case.nuisance[2],
        case.nuisance[3],
    )
}

/// `spinrig balance`: each method's planes and corrections, the trial runs' effect, the
/// measured coefficients against the model's, and the warnings.
pub fn balance_table(b: &crate::balance::runs::BalanceOutcome) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "balancing rig '{}' from {}", b.rig, b.reference);
    for t in &b.trials {
        let _ = writeln!(
            s,
            "  trial run {}: {} mg at {:.1} deg, r = {} mm on plane {} ({})",
            t.file, t.mass_mg, t.angle_deg, t.radius_mm, t.plane, t.from
        );
    }
    let method = |s: &mut String, title: &str, m: &crate::balance::MethodResult| {
        let _ = writeln!(s, "\n{title}");
        let _ = writeln!(
            s,
            "  plane  at mm   unbalance g mm       angle deg      correction"
        );
        for p in &m.planes {
            let _ = writeln!(
                s,
                "  {:>5}  {:>5.1}  {:>7.4} +/- {:<7.4}  {:>5.1} +/- {:<5.1}  {} {:.1} +/- {:.1} mg at {:.1} deg, r = {} mm",
                p.plane,
                p.position_mm,
                p.amount_g_mm,
                p.amount_std_g_mm,
                p.angle_deg,
                p.angle_std_deg,
                p.correction,
                p.correction_mass_mg,
                p.correction_mass_std_mg,
                p.correction_angle_deg,
                p.correction_radius_mm
            );
        }
        let _ = writeln!(
            s,
            "  grade G {:.2} mm/s now; after the correction G {:.2} mm/s (one sigma of the estimate): {} the target G {}",
            m.grade_mm_s,
            m.residual_grade_mm_s,
            if m.meets_target {
                "meets"
            } else {
                "does NOT meet"
            },
            m.target_grade_mm_s
        );
    };
    match (&b.model, &b.model_error) {
        (Some(m), _) => method(&mut s, "by the model (the reference run-up alone)", m),
        (None, Some(e)) => {
            let _ = writeln!(s, "\nby the model: none ({e})");
        }
        (None, None) => {}
    }
    if let Some(ic) = &b.influence_coefficients {
        method(
            &mut s,
            &format!(
                "by influence coefficients ({} speeds, {:.0} to {:.0} rpm; reduced chi2 {:.2})",
                ic.speeds, ic.band_rpm[0], ic.band_rpm[1], ic.reduced_chi2
            ),
            &ic.result,
        );
        for e in &ic.trial_effects {
            let _ = writeln!(
                s,
                "  trial on plane {}: 1X moved {:.0} % / {:.0} deg (medians over {} speeds), {}",
                e.plane,
                100.0 * e.median_amplitude_change,
                e.median_phase_change_deg,
                e.clear_speeds,
                if e.enough {
                    "enough to calibrate"
                } else {
                    "too little to calibrate well"
                }
            );
        }
    }
    if !b.coefficients_against_model.is_empty() {
        let _ = writeln!(s, "\nmeasured influence coefficients against the model's");
        for c in &b.coefficients_against_model {
            let _ = writeln!(
                s,
                "  plane {}: magnitude x{:.3}, phase {:+.1} deg (medians over the band); |measured/model - 1| {:.3} rms, {:.3} at most (at {:.0} rpm)",
                c.plane,
                c.median_magnitude_ratio,
                c.median_phase_difference_deg,
                c.rms_relative_difference,
                c.max_relative_difference,
                c.max_relative_difference_rpm
            );
        }
    }
    for w in &b.warnings {
        let _ = writeln!(s, "\nwarning: {w}");
    }
    s
}
