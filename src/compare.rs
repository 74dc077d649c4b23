//! Measured against predicted: free-free natural frequencies paired mode by mode with the
//! error of the seed's eq 3.16, `(f_measured - f_predicted) / f_measured * 100`, an FRF
//! correlation over the band (FRAC, 1 for identical shapes), and the verdict against the
//! config's tolerance.

use crate::dsp::modal::ModeEstimate;
use crate::fem::eigen::C64;
use crate::fem::modes::FreeFreeModes;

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
pub struct HammerVerdict {
    pub passed: bool,
    pub tolerance_pct: f64,
    pub worst_error_pct: Option<f64>,
    /// FRF assurance criterion of measured against predicted H over the band.
    pub frac: f64,
    pub reason: String,
}

/// A measured mode farther than this from the prediction it is paired with is not that
/// mode (the acceptance check's "not found").
pub const FOUND_WITHIN: f64 = 0.15;

/// Every predicted mode with the measured one the pairing rule (`pair_in_order`) gives it,
/// if that lies within `FOUND_WITHIN` of it.
pub fn compare_modes(measured: &[ModeEstimate], predicted_hz: &[f64]) -> Vec<ModeComparison> {
    let mut m: Vec<&ModeEstimate> = measured.iter().filter(|e| e.freq_hz > 0.0).collect();
    m.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    let measured_hz: Vec<f64> = m.iter().map(|e| e.freq_hz).collect();
    let pairs = pair_in_order(&measured_hz, predicted_hz);
    predicted_hz
        .iter()
        .enumerate()
        .map(|(j, &p)| {
            let best = pairs
                .iter()
                .position(|&q| q == Some(j))
                .map(|i| m[i])
                .filter(|e| (e.freq_hz / p - 1.0).abs() < FOUND_WITHIN);
            ModeComparison {
                mode: j + 1,
                measured_hz: best.map(|m| m.freq_hz),
                predicted_hz: p,
                error_pct: best.map(|m| (m.freq_hz - p) / m.freq_hz * 100.0),
                measured_damping_ratio: best.map(|m| m.damping_ratio),
            }
        })
        .collect()
}

/// One of the model's free-free modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PredictedMode {
    /// Its index among the model's modes (rigid ones first).
    pub index: usize,
    pub freq_hz: f64,
    /// The model's own damping ratio: half the modal loss factor.
    pub damping_ratio: f64,
}

impl PredictedMode {
    /// The elastic modes of `modes` from `lo_hz` to `hi_hz`.
    pub fn of(modes: &FreeFreeModes, lo_hz: f64, hi_hz: f64) -> Vec<Self> {
        (modes.rigid_count..modes.freqs_hz.len())
            .filter(|&r| modes.freqs_hz[r] >= lo_hz && modes.freqs_hz[r] <= hi_hz)
            .map(|r| Self {
                index: r,
                freq_hz: modes.freqs_hz[r],
                damping_ratio: 0.5 * modes.modal_loss_factors[r],
            })
            .collect()
    }
}

/// How far past the hammer band's top the model's modes are paired with measured ones (the
/// hammer analysis keeps the model's modes to four times the top).
pub const PAIRING_REACH: f64 = 1.5;

/// The one rule that pairs measured with predicted modes: in order of frequency (a measured
/// mode never pairs with a predicted one below the prediction paired with a lower measured
/// mode), each predicted mode at most once, the pairs chosen to minimise the sum of squared
/// log frequency ratios, a measured mode left unpaired where no pair is worth its cost. Both
/// lists ascending; for each measured mode, the index of its predicted one.
pub fn pair_in_order(measured_hz: &[f64], predicted_hz: &[f64]) -> Vec<Option<usize>> {
    // the cost of a measured mode left unpaired: more than any pair worth making
    const LEFT_OUT: f64 = 1.0;
    let (nm, np) = (measured_hz.len(), predicted_hz.len());
    let pair = |i: usize, j: usize| (measured_hz[i] / predicted_hz[j]).ln().powi(2);
    // cost[i][j]: the first i measured modes placed among the first j predicted ones
    let mut cost = vec![vec![0.0; np + 1]; nm + 1];
    for i in 1..=nm {
        cost[i][0] = i as f64 * LEFT_OUT;
        for j in 1..=np {
            cost[i][j] = cost[i][j - 1]
                .min(cost[i - 1][j - 1] + pair(i - 1, j - 1))
                .min(cost[i - 1][j] + LEFT_OUT);
        }
    }
    // back through the table
    let mut pairs = vec![None; nm];
    let (mut i, mut j) = (nm, np);
    while i > 0 {
        if j > 0 && cost[i][j] == cost[i][j - 1] {
            j -= 1;
        } else if j > 0 && cost[i][j] == cost[i - 1][j - 1] + pair(i - 1, j - 1) {
            pairs[i - 1] = Some(j - 1);
            i -= 1;
            j -= 1;
        } else {
            i -= 1;
        }
    }
    pairs
}

/// Measured modes paired with predicted ones in order (the n-th measured mode never with a
/// lower predicted one than the (n-1)-th's), the predicted modes free to go unpaired: the
/// order-preserving assignment of least total `ln(f_measured / f_predicted)^2` (dynamic
/// programming). Order, not nearness, is what survives an effect that moves a mode by more
/// than the comparison's 15 % window; the skips let a mode the hammer test did not show (a
/// heavy disk adds a low mode, and one of the others may sit at a node of the excitation)
/// leave the next measured mode paired with its own prediction. Each comparison's `mode` is
/// the measured mode's order in the band. A measured mode the assignment leaves out (a model
/// with fewer modes about it: the nominal model of a rotor with a heavy disk, whose low mode
/// is new) is held against the model's nearest mode: it stays an observable, and the most
/// telling one, whatever the model (the fit's observables are the same for every model it
/// evaluates). Returns the comparisons and the pairs the assignment made.
pub fn paired_in_order(
    measured: &[ModeEstimate],
    predicted: &[PredictedMode],
    band_hz: [f64; 2],
) -> (Vec<ModeComparison>, Vec<(ModeEstimate, PredictedMode)>) {
    let mut m: Vec<&ModeEstimate> = measured
        .iter()
        .filter(|e| e.freq_hz >= band_hz[0] && e.freq_hz <= band_hz[1] && e.freq_hz > 0.0)
        .collect();
    m.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    let np = predicted.len();
    let measured_hz: Vec<f64> = m.iter().map(|e| e.freq_hz).collect();
    let predicted_hz: Vec<f64> = predicted.iter().map(|p| p.freq_hz).collect();
    let pair = |i: usize, j: usize| (measured_hz[i] / predicted_hz[j]).ln().powi(2);
    let pairs = pair_in_order(&measured_hz, &predicted_hz);
    let made: Vec<(ModeEstimate, PredictedMode)> = pairs
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.map(|j| (m[i].clone(), predicted[j])))
        .collect();
    let nearest = |i: usize| (0..np).min_by(|&a, &b| pair(i, a).total_cmp(&pair(i, b)));
    let comparisons = pairs
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.or_else(|| nearest(i)).map(|j| (i, j)))
        .map(|(i, j)| {
            let p = predicted[j].freq_hz;
            ModeComparison {
                mode: i + 1,
                measured_hz: Some(m[i].freq_hz),
                predicted_hz: p,
                error_pct: Some((m[i].freq_hz - p) / m[i].freq_hz * 100.0),
                measured_damping_ratio: Some(m[i].damping_ratio),
            }
        })
        .collect();
    (comparisons, made)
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

pub fn verdict(modes: &[ModeComparison], frac: f64, tolerance_pct: f64) -> HammerVerdict {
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
    HammerVerdict {
        passed,
        tolerance_pct,
        worst_error_pct: worst,
        frac,
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::{PredictedMode, paired_in_order};
    use crate::dsp::modal::ModeEstimate;

    fn measured(freqs_hz: &[f64]) -> Vec<ModeEstimate> {
        freqs_hz
            .iter()
            .map(|&freq_hz| ModeEstimate {
                freq_hz,
                damping_ratio: 5e-4,
                freq_std_hz: 1.0,
                damping_ratio_std: 1e-5,
                damping_ratio_windowed: 1e-3,
            })
            .collect()
    }

    fn pairs(measured_hz: &[f64], predicted_hz: &[f64]) -> Vec<(usize, f64)> {
        let predicted: Vec<PredictedMode> = predicted_hz
            .iter()
            .enumerate()
            .map(|(index, &freq_hz)| PredictedMode {
                index,
                freq_hz,
                damping_ratio: 5e-4,
            })
            .collect();
        let (c, _) = paired_in_order(&measured(measured_hz), &predicted, [200.0, 6500.0]);
        c.iter().map(|m| (m.mode, m.predicted_hz)).collect()
    }

    #[test]
    fn a_mode_the_test_did_not_show_is_skipped_and_one_the_model_lacks_is_kept() {
        // the model's 5155 Hz mode at a node of the excitation: 6400 Hz pairs with its own
        assert_eq!(
            pairs(&[2970.0, 6400.0], &[2967.0, 5155.0, 6390.0]),
            vec![(1, 2967.0), (2, 6390.0)]
        );
        // a heavy end disk: a new low mode (1683 Hz, from an independent tool's recording)
        // that the nominal model has nothing near; it stays an observable, held against the
        // nearest mode, while the other two pair with their own
        assert_eq!(
            pairs(&[1683.0, 2750.0, 4074.0], &[2967.0, 5155.0, 8988.0]),
            vec![(1, 2967.0), (2, 2967.0), (3, 5155.0)]
        );
        // out of the band: not an observable
        assert_eq!(pairs(&[150.0, 2970.0], &[2967.0]), vec![(1, 2967.0)]);
    }
}
