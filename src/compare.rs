//! Measured against predicted: free-free natural frequencies paired mode by mode with the
//! error of the seed's eq 3.16, `(f_measured - f_predicted) / f_measured * 100`, an FRF
//! correlation over the band (FRAC, 1 for identical shapes), and the verdict against the
//! config's tolerance.

use crate::dsp::modal::ModeEstimate;
use crate::fem::eigen::C64;

/// One mode held against the model.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ModeComparison {
    /// 1-based order of the predicted mode in the band.
    pub mode: usize,
    pub measured_hz: Option<f64>,
    pub predicted_hz: f64,
    /// Eq 3.16; `None` when no measured mode lies within 15 % of the prediction.
    pub error_pct: Option<f64>,
    pub measured_damping_ratio: Option<f64>,
}

/// The comparison's verdict.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Verdict {
    pub passed: bool,
    pub tolerance_pct: f64,
    pub worst_error_pct: Option<f64>,
    /// FRF assurance criterion of measured against predicted H over the band.
    pub frac: f64,
    pub reason: String,
}

/// Pairs every predicted mode with the nearest measured one within 15 %.
pub fn compare_modes(measured: &[ModeEstimate], predicted_hz: &[f64]) -> Vec<ModeComparison> {
    predicted_hz
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let best = measured
                .iter()
                .filter(|m| (m.freq_hz / p - 1.0).abs() < 0.15)
                .min_by(|a, b| (a.freq_hz - p).abs().total_cmp(&(b.freq_hz - p).abs()));
            ModeComparison {
                mode: i + 1,
                measured_hz: best.map(|m| m.freq_hz),
                predicted_hz: p,
                error_pct: best.map(|m| (m.freq_hz - p) / m.freq_hz * 100.0),
                measured_damping_ratio: best.map(|m| m.damping_ratio),
            }
        })
        .collect()
}

/// FRAC = |sum Hm* Hp|^2 / (sum |Hm|^2 sum |Hp|^2).
pub fn frac(measured: &[C64], predicted: &[C64]) -> f64 {
    let cross: C64 = measured
        .iter()
        .zip(predicted)
        .map(|(m, p)| m.conj() * p)
        .sum();
    let mm: f64 = measured.iter().map(|m| m.norm_sqr()).sum();
    let pp: f64 = predicted.iter().map(|p| p.norm_sqr()).sum();
    if mm > 0.0 && pp > 0.0 {
        cross.norm_sqr() / (mm * pp)
    } else {
        0.0
    }
}

pub fn verdict(modes: &[ModeComparison], frac: f64, tolerance_pct: f64) -> Verdict {
    let missing: Vec<usize> = modes
        .iter()
        .filter(|m| m.error_pct.is_none())
        .map(|m| m.mode)
        .collect();
    let worst = modes
        .iter()
        .filter_map(|m| m.error_pct)
        .max_by(|a, b| a.abs().total_cmp(&b.abs()));
    let (passed, reason) = if modes.is_empty() {
        (false, "no predicted mode in the band".to_string())
    } else if !missing.is_empty() {
        (
            false,
            format!("predicted modes {missing:?} not found in the measurement"),
        )
    } else if let Some(w) = worst.filter(|w| w.abs() > tolerance_pct) {
        (
            false,
            format!("a natural frequency is {w:+.2} % off, beyond +/-{tolerance_pct} %"),
        )
    } else {
        (true, format!("every mode within +/-{tolerance_pct} %"))
    };
    Verdict {
        passed,
        tolerance_pct,
        worst_error_pct: worst,
        frac,
        reason,
    }
}
