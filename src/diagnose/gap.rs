//! Where the measurements leave the model: every observable a session's results hold, measured
//! against predicted with the measurement's uncertainty, and the gap located (which modes,
//! which band, which speed range; at standstill or only in rotation). Pure numerics on the
//! results structs: no I/O.
//!
//! Each observable carries two uncertainties: `std`, one standard deviation of the
//! measurement, and `floor`, the model-form floor of its kind (`[diagnosis]` in the rig
//! config): how far a model with the right physics but another mesh or lumping may differ.
//! `sigmas` is the difference over both together.
//!
//! What the model assumes rather than computes is no observable: the free-free modes' damping
//! (the materials' loss factors give `eta / 2`, while a real rotor with a shrink-fitted
//! bearing, a glued stack and a sensor cable damps at several times that) is estimated from
//! each hammer test and enters the FRF's prediction as measured (`observe`).
//!
//! Observables:
//! - `free_free.mode<n>.freq_hz`: the n-th measured free-free mode in the band (hammer tests)
//!   against the model's mode paired with it (in order, a model mode the test did not show
//!   skipped: `observe`), with the modal fit's standard deviation;
//! - `frf.<lo>-<hi>_hz.level_db`: the median |H1| level over an octave band against the
//!   model's with the measured damping, with the random error of |H1| from the coherence,
//!   `sqrt(1 - g^2) / (g sqrt(2 n))` for `n` hits averaged, carried to the median;
//! - `critical.<sweep>.<n>.speed_rpm` and `.amplification_factor` (run-ups): the n-th critical
//!   peak of the measured 1X cut against the highest point of the model's response to the
//!   fitted unbalance within 15 % of it. Its uncertainty has two parts: the cut's speed step
//!   at the peak over sqrt(12) (a resolution), and the scatter of the 1X amplitudes, carried
//!   to the speed by least squares (a parabola over the hump's top for the peak, a line
//!   through the half-power crossing for the lower half-power speed; the delta method for
//!   the vertex and the crossing). A broad hump under noise has its peak anywhere on a
//!   plateau, and the scatter says how wide. The amplification factor (from the lower
//!   half-power speed, on both sides alike) carries both speeds' errors (held to 5 %: its two
//!   estimators differ by about 3 % on the model itself). A peak under the amplification
//!   factor of `MIN_CRITICAL_AF` keeps its amplification factor only;
//! - `waterfall.branch<n>.freq_hz` (run-ups): the median frequency of a natural-frequency
//!   branch of the waterfall (resonance humps off the shaft orders at one frequency in a fifth
//!   of the rows or more, `dsp::waterfall::branches`) against the model's whirl frequency
//!   nearest it at the branch's median speed, with the humps' scatter over the root of their
//!   number and the waterfall's frequency step over sqrt(12) (held to 2 %: a hump is not the
//!   pole);
//! - `one_x.<lo>-<hi>_rpm.rms`: the 1X amplitude's rms over a speed range against the model's
//!   with the fitted unbalance plus the noise power in the order's bin (what a measured order
//!   holds besides the response), both taken from the differences of successive blocks, with
//!   the scatter of the measured points.

use crate::analysis::{HammerResults, RunupResults};
use crate::config::DiagnosisSection;
use crate::dsp::orders::OrderPoint;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Where an observable is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Regime {
    /// The free-free rotor, not spinning (hammer tests).
    Standstill,
    /// The machine in rotation, energised (spin-up tests).
    Rotation,
}

/// One observable, measured against predicted.
#[derive(Clone, Debug, Serialize)]
pub struct GapItem {
    pub observable: String,
    pub measured: f64,
    pub predicted: f64,
    /// One standard deviation of the measurement (the same unit).
    pub std: f64,
    /// The model-form floor: one standard deviation of what a model with the right physics
    /// may differ by (the same unit).
    pub floor: f64,
    pub unit: &'static str,
    /// `(measured - predicted) / predicted * 100`.
    pub error_pct: f64,
    /// `|measured - predicted| / hypot(std, floor)`.
    pub sigmas: f64,
    pub regime: Regime,
    /// Beyond 3 sigma.
    pub significant: bool,
}

/// Sigmas beyond which a difference is not the measurement's scatter nor the model's form.
pub const SIGNIFICANT_SIGMAS: f64 = 3.0;

/// The model-form floor of an observable, relative to its prediction (one sigma; FRF levels,
/// in dB, are absolute: `floor_db`).
pub fn floor_rel(observable: &str, d: &DiagnosisSection) -> f64 {
    let pct = if observable.starts_with("waterfall.") {
        d.branch_floor_pct
    } else if observable.ends_with(".freq_hz") || observable.ends_with(".speed_rpm") {
        d.frequency_floor_pct
    } else {
        d.level_floor_pct
    };
    1e-2 * pct
}

/// `|measured - predicted|` over the measurement's and the floor's deviations together.
fn sigmas_of(measured: f64, predicted: f64, std: f64, floor: f64) -> f64 {
    let total = if std.is_finite() {
        std.hypot(floor)
    } else {
        f64::INFINITY
    };
    (measured - predicted).abs() / total.max(f64::MIN_POSITIVE)
}

impl GapItem {
    /// An observable; its floor from `[diagnosis]` by its name.
    pub(crate) fn new(
        observable: String,
        [measured, predicted, std]: [f64; 3],
        unit: &'static str,
        regime: Regime,
        d: &DiagnosisSection,
    ) -> Self {
        let floor = if unit == "dB" {
            d.frf_floor_db
        } else {
            floor_rel(&observable, d) * predicted.abs()
        };
        let sigmas = sigmas_of(measured, predicted, std, floor);
        GapItem {
            observable,
            measured,
            predicted,
            std,
            floor,
            unit,
            error_pct: (measured - predicted) / predicted * 100.0,
            sigmas,
            regime,
            significant: sigmas > SIGNIFICANT_SIGMAS,
        }
    }
}

/// Bands of the FRF comparison: octaves from the lower band edge, the last one to the upper.
fn frf_bands(lo_hz: f64, hi_hz: f64) -> Vec<(f64, f64)> {
    let mut bands = Vec::new();
    let mut a = lo_hz;
    while a < hi_hz {
        let b = (2.0 * a).min(hi_hz);
        // a remnant narrower than half an octave joins the band before it
        if b < hi_hz && 2.0 * b > hi_hz && hi_hz / b < 1.41 {
            bands.push((a, hi_hz));
            break;
        }
        bands.push((a, b));
        a = b;
    }
    bands
}

/// The observables of a hammer session.
pub fn hammer_gap(r: &HammerResults, band_hz: [f64; 2], d: &DiagnosisSection) -> Vec<GapItem> {
    let mut out = Vec::new();
    for c in &r.comparison {
        let Some(measured) = c.measured_hz else {
            continue;
        };
        let estimate = r
            .modes
            .iter()
            .find(|m| (m.freq_hz - measured).abs() < 1e-9 * measured.max(1.0));
        out.push(GapItem::new(
            format!("free_free.mode{}.freq_hz", c.mode),
            [
                measured,
                c.predicted_hz,
                estimate.map_or(f64::NAN, |m| m.freq_std_hz),
            ],
            "Hz",
            Regime::Standstill,
            d,
        ));
    }
    if let Some(f) = &r.frf {
        let n_avg = f.hits_averaged.max(1) as f64;
        for (lo, hi) in frf_bands(band_hz[0], band_hz[1]) {
            // medians of the lines' levels: neither the resonance peaks (whose height is the
            // window's and the resolution's as much as the model's) nor the antiresonance dips
            // (where noise and leakage dominate |H1|) decide a band's level
            let (mut m_db, mut p_db, mut sd) = (Vec::new(), Vec::new(), Vec::new());
            for k in 0..f.freq_hz.len() {
                if !(f.freq_hz[k] >= lo && f.freq_hz[k] < hi) {
                    continue;
                }
                let h = f.h1_re[k].hypot(f.h1_im[k]);
                let p = f.predicted_re[k].hypot(f.predicted_im[k]);
                if !(h > 0.0 && p > 0.0) {
                    continue;
                }
                let g = f.coherence[k].clamp(1e-6, 1.0).sqrt();
                let rel = (1.0 - g * g).max(0.0).sqrt() / (g * (2.0 * n_avg).sqrt());
                m_db.push(20.0 * h.log10());
                p_db.push(20.0 * p.log10());
                sd.push(20.0 / std::f64::consts::LN_10 * rel);
            }
            let n = m_db.len();
            if n < 4 {
                continue;
            }
            // n >= 4: every median is there
            let median = |v: &mut Vec<f64>| crate::dsp::median(v).unwrap_or(f64::NAN);
            let (m, p) = (median(&mut m_db), median(&mut p_db));
            // a median's standard error is about 1.25 times the mean's
            let sd_db = 1.25 * median(&mut sd) / (n as f64).sqrt();
            // the error of the level in % of the linear magnitude, the uncertainty in dB
            let mut it = GapItem::new(
                format!("frf.{lo:.0}-{hi:.0}_hz.level_db"),
                [m, p, sd_db],
                "dB",
                Regime::Standstill,
                d,
            );
            it.error_pct = (10f64.powf((m - p) / 20.0) - 1.0) * 100.0;
            out.push(it);
        }
    }
    out
}

/// The speed step of the cut around `speed_rpm` (median spacing of the nearest points).
fn cut_step_rpm(r: &RunupResults, speed_rpm: f64) -> f64 {
    let mut speeds: Vec<f64> = r
        .order_1x
        .iter()
        .map(|p| p.speed_rpm)
        .filter(|s| (s - speed_rpm).abs() < 0.05 * speed_rpm)
        .collect();
    speeds.sort_by(f64::total_cmp);
    let mut steps: Vec<f64> = speeds
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if steps.is_empty() {
        return f64::NAN;
    }
    steps.sort_by(f64::total_cmp);
    steps[steps.len() / 2]
}

/// The 1X points (speed, amplitude) of one sweep of the cut: `run-up` up to the highest
/// speed, `coast-down` after it (as the analysis splits them).
fn sweep_points(r: &RunupResults, sweep: &str) -> Vec<(f64, f64)> {
    let Some(top) = r
        .order_1x
        .iter()
        .max_by(|a, b| a.speed_rpm.total_cmp(&b.speed_rpm))
    else {
        return Vec::new();
    };
    let up = sweep == "run-up";
    r.order_1x
        .iter()
        .filter(|p| (p.time_s <= top.time_s) == up)
        .map(|p| (p.speed_rpm, p.amplitude))
        .collect()
}

/// Standard deviations that the amplitudes' scatter gives a hump's peak speed and its lower
/// half-power speed, rpm: a parabola fitted by least squares to the points within half the
/// peak's distance to `n1_rpm` of it (its vertex' deviation by the delta method; a top
/// that does not curve down has its peak anywhere on it), and a line fitted to the points
/// within a quarter of that distance of `n1_rpm` (the deviation of its crossing of the
/// half-power level, that level's own error from the top's fit included). `None` with too
/// few points to fit.
fn hump_scatter(
    points: &[(f64, f64)],
    peak_rpm: f64,
    n1_rpm: f64,
    peak_amplitude: f64,
) -> Option<(f64, f64)> {
    let half = 0.5 * (peak_rpm - n1_rpm);
    if half <= 0.0 {
        return None;
    }
    // the top: A = c0 + c1 u + c2 u^2, u = (N - Nc) / half
    let top: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| (p.0 - peak_rpm).abs() <= half)
        .map(|p| ((p.0 - peak_rpm) / half, p.1))
        .collect();
    let (c, cov, var) = polyfit(&top, 3)?;
    let peak_std = if c[2] < 0.0 {
        // u0 = -c1 / (2 c2)
        let g = [0.0, -1.0 / (2.0 * c[2]), c[1] / (2.0 * c[2] * c[2])];
        let v: f64 = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| g[i] * cov[(i, j)] * g[j])
            .sum();
        (v.max(0.0).sqrt() * half).min(half)
    } else {
        half / 3f64.sqrt()
    };
    // the rise: A = d0 + d1 v, v = (N - N1) / half
    let rise: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| (p.0 - n1_rpm).abs() <= 0.5 * half)
        .map(|p| ((p.0 - n1_rpm) / half, p.1))
        .collect();
    let level_var = var / top.len() as f64 / 2.0;
    let n1_std = match polyfit(&rise, 2) {
        Some((d, dcov, _)) if d[1] > 0.0 => {
            let level = peak_amplitude / 2f64.sqrt();
            let v0 = (level - d[0]) / d[1];
            // v = (L - d0) / d1: its gradient in (d0, d1) and L
            let g = [-1.0 / d[1], -v0 / d[1]];
            let v = g[0] * g[0] * dcov[(0, 0)]
                + 2.0 * g[0] * g[1] * dcov[(0, 1)]
                + g[1] * g[1] * dcov[(1, 1)]
                + level_var / (d[1] * d[1]);
            (v.max(0.0).sqrt() * half).min(half)
        }
        _ => 0.5 * half / 3f64.sqrt(),
    };
    Some((peak_std, n1_std))
}

/// Least-squares polynomial of `terms` coefficients (ascending powers) through `points`:
/// the coefficients, their covariance, and the residual variance; `None` with fewer than
/// `terms + 2` points or a singular fit.
fn polyfit(points: &[(f64, f64)], terms: usize) -> Option<(Vec<f64>, DMatrix<f64>, f64)> {
    let n = points.len();
    if n < terms + 2 {
        return None;
    }
    let x = DMatrix::from_fn(n, terms, |i, j| points[i].0.powi(j as i32));
    let y = DVector::from_iterator(n, points.iter().map(|p| p.1));
    let xtx_inv = (x.transpose() * &x).try_inverse()?;
    let c = &xtx_inv * x.transpose() * &y;
    let residual = &y - &x * &c;
    let var = residual.norm_squared() / (n - terms) as f64;
    Some((c.iter().copied().collect(), xtx_inv * var, var))
}

/// Amplification factor of an amplitude curve's peak near `near_rpm` from the lower
/// half-power speed alone, `N_c / (2 (N_c - N_1))`: above a rigid-body critical on soft
/// supports the response levels off near the half-power level, so whether it crosses it again
/// is the noise's choice, while the rise to the peak is always there. The peak's speed and
/// height are the parabola's through the highest point and its neighbours and the crossing is
/// interpolated, so that it is continuous in the model's parameters, as a fit needs (with the
/// highest grid point alone it jumped by 0.5 sigma as the peak moved by a step, and a fit of
/// O-rings 5 % stiffer stopped at the nominal model).
pub fn amplification_factor(curve: &[(f64, f64)], near_rpm: f64) -> Option<f64> {
    let (i, _) = curve
        .iter()
        .enumerate()
        .filter(|(_, p)| (p.0 - near_rpm).abs() < 0.1 * near_rpm)
        .max_by(|x, y| x.1.1.total_cmp(&y.1.1))?;
    let (nc, a) = refined_peak(curve, i);
    let half = a / std::f64::consts::SQRT_2;
    let n1 = (1..=i).rev().find(|&j| curve[j - 1].1 < half).map(|j| {
        let ((s0, a0), (s1, a1)) = (curve[j - 1], curve[j]);
        s0 + (half - a0) / (a1 - a0) * (s1 - s0)
    })?;
    lower_side_af(nc, n1)
}

/// Speed and height of the vertex of the parabola through curve point `i` and its neighbours
/// (the point itself at an end of the curve, on uneven steps or where the three do not bend
/// down); the vertex kept within one step of the point.
fn refined_peak(curve: &[(f64, f64)], i: usize) -> (f64, f64) {
    let here = curve[i];
    if i == 0 || i + 1 >= curve.len() {
        return here;
    }
    let ((s0, a0), (s1, a1), (s2, a2)) = (curve[i - 1], here, curve[i + 1]);
    let denom = a0 - 2.0 * a1 + a2;
    if denom >= 0.0 || (s2 - s1 - (s1 - s0)).abs() > 1e-6 * s1 {
        return here;
    }
    let shift = (0.5 * (a0 - a2) / denom).clamp(-1.0, 1.0);
    (s1 + shift * (s2 - s1), a1 - 0.25 * (a0 - a2) * shift)
}

/// `N_c / (2 (N_c - N_1))`.
fn lower_side_af(nc: f64, n1: f64) -> Option<f64> {
    (nc > n1).then(|| nc / (2.0 * (nc - n1)))
}

/// Amplification factor under which a peak is critically damped (API 684): its speed is no
/// critical speed to hold against the model's (a flat hump's top moves with the noise), while
/// its amplification factor still is an observable.
pub const MIN_CRITICAL_AF: f64 = 2.5;
/// Share of a measured peak's speed within which the model curve's peak is sought.
const PEAK_WINDOW_SHARE: f64 = 0.15;

/// The model curve's highest point within `PEAK_WINDOW_SHARE` of `near_rpm`, refined by the
/// parabola through it and its neighbours (continuous in the model's parameters, as a fit
/// needs); `None` if the curve has no point there.
pub fn peak_near(curve: &[(f64, f64)], near_rpm: f64) -> Option<f64> {
    let (i, _) = curve
        .iter()
        .enumerate()
        .filter(|(_, p)| (p.0 - near_rpm).abs() <= PEAK_WINDOW_SHARE * near_rpm)
        .max_by(|x, y| x.1.1.total_cmp(&y.1.1))?;
    Some(refined_peak(curve, i).0)
}

/// Speed ranges of the 1X comparison, rpm.
const ONE_X_RANGE_RPM: f64 = 10_000.0;

/// The observables of a spin-up session.
pub fn runup_gap(r: &RunupResults, d: &DiagnosisSection) -> Vec<GapItem> {
    let mut out = Vec::new();
    // measured critical peaks, each held against the model curve's peak near it; of two
    // peaks on one hump (the curve not down to half power between them) the higher stands
    let mut humps: Vec<&crate::analysis::runup::SweepPeak> = Vec::new();
    for sp in r.peaks.iter().filter(|p| p.peak.critical) {
        match humps.last_mut() {
            Some(last)
                if last.sweep == sp.sweep
                    && sp.peak.half_power_rpm[0].is_some_and(|n1| n1 < last.peak.speed_rpm) =>
            {
                if sp.peak.amplitude > last.peak.amplitude {
                    *last = sp;
                }
            }
            _ => humps.push(sp),
        }
    }
    let mut n_by_sweep = std::collections::BTreeMap::<&str, usize>::new();
    for sp in humps {
        let m = &sp.peak;
        let n = n_by_sweep.entry(sp.sweep).or_insert(0);
        *n += 1;
        let name = format!("critical.{}.{}", sp.sweep, n);
        let (Some(predicted_rpm), Some(n1)) = (
            peak_near(&r.predicted_curve, m.speed_rpm),
            m.half_power_rpm[0],
        ) else {
            continue;
        };
        let Some(af) = lower_side_af(m.speed_rpm, n1) else {
            continue;
        };
        let step = cut_step_rpm(r, m.speed_rpm);
        let points = sweep_points(r, sp.sweep);
        let (peak_std, n1_std) =
            hump_scatter(&points, m.speed_rpm, n1, m.amplitude).unwrap_or((0.0, 0.0));
        let resolution = step / 12f64.sqrt();
        if af >= MIN_CRITICAL_AF {
            out.push(GapItem::new(
                format!("{name}.speed_rpm"),
                [m.speed_rpm, predicted_rpm, resolution.hypot(peak_std)],
                "rpm",
                Regime::Rotation,
                d,
            ));
        }
        if let Some(paf) = amplification_factor(&r.predicted_curve, predicted_rpm) {
            // the half-power width is known to about one step on each side, and the two
            // speeds to their scatter: AF = Nc / (2 (Nc - N1))
            let width: f64 = 2.0 * (m.speed_rpm - n1);
            let gap = (m.speed_rpm - n1).max(step);
            let from_n1 = af / gap * n1_std;
            let from_peak = af * n1 / (m.speed_rpm * gap) * peak_std;
            let std = (af * (2f64.sqrt() * resolution) / width.max(step))
                .hypot(from_n1)
                .hypot(from_peak);
            out.push(GapItem::new(
                format!("{name}.amplification_factor"),
                [af, paf, std],
                "",
                Regime::Rotation,
                d,
            ));
        }
    }
    // the waterfall's natural-frequency branches, each against the model's whirl frequency
    // nearest it at the branch's median speed
    for (i, (b, hz)) in r.waterfall_branches.iter().enumerate() {
        let Some(predicted) = hz
            .iter()
            .copied()
            .min_by(|x, y| (x - b.freq_hz).abs().total_cmp(&(y - b.freq_hz).abs()))
        else {
            continue;
        };
        let std = (b.scatter_hz.powi(2) / b.points as f64
            + r.waterfall_freq_step_hz.powi(2) / 12.0)
            .sqrt();
        out.push(GapItem::new(
            format!("waterfall.branch{}.freq_hz", i + 1),
            [b.freq_hz, predicted, std],
            "Hz",
            Regime::Rotation,
            d,
        ));
    }
    // the 1X curve, range by range
    if r.predicted_1x.len() == r.order_1x.len() && !r.order_1x.is_empty() {
        let phase_known = r.one_x_source == "tacho";
        let top = r.order_1x.iter().map(|p| p.speed_rpm).fold(0.0, f64::max);
        let mut lo = 0.0;
        while lo < top {
            let hi = lo + ONE_X_RANGE_RPM;
            let pts: Vec<(&OrderPoint, f64)> = r
                .order_1x
                .iter()
                .zip(&r.predicted_1x)
                .filter(|(p, _)| p.speed_rpm >= lo && p.speed_rpm < hi)
                .map(|(p, q)| (p, *q))
                .collect();
            lo = hi;
            if pts.len() < 8 {
                continue;
            }
            let nf = pts.len() as f64;
            let mean_sq = |f: &dyn Fn(&(&OrderPoint, f64)) -> f64| {
                pts.iter().map(|p| f(p).powi(2)).sum::<f64>() / nf
            };
            let m = mean_sq(&|p| p.0.amplitude).sqrt();
            let model_power = mean_sq(&|p| p.1);
            // successive blocks are independent: their differences hold the noise (a smooth
            // curve cancels), the amplitude's scatter and, with the phase, the noise power
            // in the order's bin, which adds to the model's power in what is measured
            let diff_sq = |f: &dyn Fn(&OrderPoint) -> f64| {
                pts.windows(2)
                    .map(|w| (f(w[1].0) - f(w[0].0)).powi(2))
                    .sum::<f64>()
                    / (nf - 1.0)
            };
            let scatter = (0.5 * diff_sq(&|p| p.amplitude)).sqrt();
            let noise_power = if phase_known {
                0.5 * (diff_sq(&|p| p.complex().re) + diff_sq(&|p| p.complex().im))
            } else {
                diff_sq(&|p| p.amplitude)
            };
            let p = (model_power + noise_power).sqrt();
            if p.is_nan() || p <= 0.0 || model_power <= 0.0 {
                continue;
            }
            // the noise power is estimated from nf - 1 differences
            let noise_std = noise_power * (2.0 / (nf - 1.0)).sqrt() / (2.0 * p);
            out.push(GapItem::new(
                format!("one_x.{:.0}-{:.0}_rpm.rms", hi - ONE_X_RANGE_RPM, hi),
                [m, p, (scatter.powi(2) / nf + noise_std.powi(2)).sqrt()],
                "m/s^2",
                Regime::Rotation,
                d,
            ));
        }
    }
    out
}

/// Where the gap lies.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GapLocation {
    /// The significant observables.
    pub observables: Vec<String>,
    /// Seen at standstill (hammer tests), in rotation (spin-ups), or both.
    pub at_standstill: bool,
    pub in_rotation: bool,
    /// The free-free modes concerned (1-based).
    pub modes: Vec<usize>,
    /// FRF bands concerned, Hz.
    pub bands_hz: Vec<(f64, f64)>,
    /// Speed ranges concerned, rpm.
    pub speed_ranges_rpm: Vec<(f64, f64)>,
    /// One sentence for people.
    pub summary: String,
}

fn parse_range(s: &str, suffix: &str) -> Option<(f64, f64)> {
    let (a, b) = s.strip_suffix(suffix)?.split_once('-')?;
    Some((a.parse().ok()?, b.parse().ok()?))
}

/// Locates the gap among `items`.
pub fn locate(items: &[GapItem]) -> GapLocation {
    let mut loc = GapLocation::default();
    for it in items.iter().filter(|i| i.significant) {
        loc.observables.push(it.observable.clone());
        match it.regime {
            Regime::Standstill => loc.at_standstill = true,
            Regime::Rotation => loc.in_rotation = true,
        }
        let parts: Vec<&str> = it.observable.split('.').collect();
        match parts.as_slice() {
            ["free_free", mode, _] => {
                if let Some(n) = mode.strip_prefix("mode").and_then(|n| n.parse().ok()) {
                    loc.modes.push(n);
                }
            }
            ["frf", band, _] => loc.bands_hz.extend(parse_range(band, "_hz")),
            ["one_x", range, _] => loc.speed_ranges_rpm.extend(parse_range(range, "_rpm")),
            ["critical", _, _, _] => {
                // a critical speed places the gap at its speed, measured and predicted
                let lo = it.measured.min(it.predicted);
                let hi = it.measured.max(it.predicted);
                if it.unit == "rpm" {
                    loc.speed_ranges_rpm.push((lo, hi));
                }
            }
            _ => {}
        }
    }
    loc.summary = match (loc.at_standstill, loc.in_rotation) {
        (false, false) => "no observable leaves the model beyond its uncertainty".into(),
        (true, false) => format!("at standstill only: {}", loc.observables.join(", ")),
        (false, true) => format!("in rotation only: {}", loc.observables.join(", ")),
        (true, true) => format!(
            "at standstill and in rotation: {}",
            loc.observables.join(", ")
        ),
    };
    loc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hump_peaks_scatter_is_what_its_points_noise_gives() {
        // a hump A = 1 - k u^2 (u = (N - Nc) / 2000 rpm, k such that A(N1) = 1/sqrt 2) under
        // white noise of 0.02, sampled every 50 rpm: the deviation hump_scatter gives the peak
        // speed is the spread of least-squares vertices over many draws, and the one it gives
        // the lower half-power speed is the line's error at the crossing over its slope
        let mut rng = crate::rng::Rng::new(5);
        let (nc, n1, sigma) = (40_000.0, 36_000.0, 0.02);
        let half = 0.5 * (nc - n1);
        let k = (1.0 - 0.5f64.sqrt()) / 4.0;
        let curve = |n: f64| 1.0 - k * ((n - nc) / half).powi(2);
        let mut said = Vec::new();
        let mut vertices = Vec::new();
        for _ in 0..400 {
            let points: Vec<(f64, f64)> = (0..400)
                .map(|i| 30_000.0 + 50.0 * i as f64)
                .map(|n| (n, curve(n) + sigma * rng.normal()))
                .collect();
            let (peak_std, n1_std) = hump_scatter(&points, nc, n1, curve(nc)).unwrap();
            said.push((peak_std, n1_std));
            let top: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| (p.0 - nc).abs() <= half)
                .map(|p| ((p.0 - nc) / half, p.1))
                .collect();
            let (c, _, _) = polyfit(&top, 3).unwrap();
            vertices.push(nc - c[1] / (2.0 * c[2]) * half);
        }
        let mean = vertices.iter().sum::<f64>() / vertices.len() as f64;
        let spread = (vertices.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
            / (vertices.len() - 1) as f64)
            .sqrt();
        let mean_said = said.iter().map(|s| s.0).sum::<f64>() / said.len() as f64;
        assert!(
            (mean_said / spread - 1.0).abs() < 0.15,
            "peak: said {mean_said:.1} rpm, spread {spread:.1} rpm"
        );
        // 41 points within 1000 rpm of N1 give the line's level to sigma / sqrt(41); the
        // half-power level (from the 81 points of the top) adds sigma^2 / 81 / 2; the slope
        // there is 2 k (2 half) / half^2
        let slope = 2.0 * k * (nc - n1) / half.powi(2);
        let by_hand = sigma * (1.0 / 41.0 + 1.0 / 162.0f64).sqrt() / slope;
        let mean_n1 = said.iter().map(|s| s.1).sum::<f64>() / said.len() as f64;
        println!(
            "peak {mean_said:.1} vs spread {spread:.1} rpm; half-power {mean_n1:.1} vs {by_hand:.1} rpm"
        );
        assert!(
            (mean_n1 / by_hand - 1.0).abs() < 0.1,
            "half-power speed: said {mean_n1:.1} rpm, by hand {by_hand:.1} rpm"
        );
    }

    #[test]
    fn octave_bands_cover_the_band_once() {
        let b = frf_bands(200.0, 6500.0);
        assert_eq!(b.first().unwrap().0, 200.0);
        assert_eq!(b.last().unwrap().1, 6500.0);
        for w in b.windows(2) {
            assert_eq!(w[0].1, w[1].0);
        }
        // 200-400-800-1600-3200-6500 (the 6400-6500 remnant joins the last octave)
        assert_eq!(b.len(), 5, "{b:?}");
    }

    /// The unbalance-like response `r^2 / |1 - r^2 + 2 j zeta r|` (`r` the speed over `nc_rpm`)
    /// every 40 rpm to 80 krpm.
    fn sdof_curve(nc_rpm: f64, zeta: f64) -> Vec<(f64, f64)> {
        (1..2000)
            .map(|i| {
                let s = i as f64 * 40.0;
                let r = s / nc_rpm;
                (
                    s,
                    r * r / ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt(),
                )
            })
            .collect()
    }

    #[test]
    fn amplification_factor_of_an_sdof_curve_is_its_closed_form_lower_side_value() {
        for zeta in [0.05, 0.1] {
            let nc = 40_000.0;
            let curve = sdof_curve(nc, zeta);
            // closed form: peak at r_p = 1 / sqrt(1 - 2 zeta^2), height 1 / (2 zeta sqrt(1 -
            // zeta^2)); the lower half-power point solves r^4 = h^2 ((1 - r^2)^2 + 4 zeta^2 r^2),
            // a quadratic in r^2
            let rp = 1.0 / (1.0 - 2.0 * zeta * zeta).sqrt();
            let h2 = 0.5 / (4.0 * zeta * zeta * (1.0 - zeta * zeta));
            let (qa, qb, qc) = (1.0 - h2, h2 * (2.0 - 4.0 * zeta * zeta), -h2);
            let s1 = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
            let expected = rp / (2.0 * (rp - s1.sqrt()));
            let af = amplification_factor(&curve, nc).unwrap();
            assert!(
                (af - expected).abs() / expected < 0.01,
                "{zeta}: {af} {expected}"
            );
            // the lower side reads a little above 1 / (2 zeta): the rise is the steeper side
            assert!(af > 1.0 / (2.0 * zeta) && af < 1.2 / (2.0 * zeta), "{af}");
        }
    }

    #[test]
    fn amplification_factor_stays_put_as_a_peak_moves_between_curve_points() {
        // an SDOF curve's AF depends on its damping only: as its peak slides across one step
        // of the curve the estimate must not jump (the highest grid point alone spread it over
        // 1 % here; on the rig it jumped by 0.5 sigma and stalled a fit)
        let zeta: f64 = 0.1;
        let rp = 1.0 / (1.0 - 2.0 * zeta * zeta).sqrt();
        let afs: Vec<f64> = (0..20)
            .map(|k| {
                let nc = 40_000.0 + 2.0 * k as f64;
                amplification_factor(&sdof_curve(nc, zeta), nc * rp).unwrap()
            })
            .collect();
        let (lo, hi) = afs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        println!("AF over one step: {lo:.5} to {hi:.5}");
        assert!((hi - lo) / lo < 2e-4, "{lo} {hi}");
    }

    #[test]
    fn a_difference_is_significant_only_beyond_the_scatter_and_the_model_form_floor() {
        let d = DiagnosisSection::default();
        // 1 Hz off 100 Hz, measured to 0.1 Hz, floor 0.25 Hz: 1 / hypot(0.1, 0.25) sigmas
        let a = GapItem::new(
            "x.freq_hz".into(),
            [101.0, 100.0, 0.1],
            "Hz",
            Regime::Standstill,
            &d,
        );
        assert!((a.floor - 0.25).abs() < 1e-12);
        assert!(a.significant && (a.sigmas - 1.0 / 0.1f64.hypot(0.25)).abs() < 1e-9);
        // a measurement far better than the model's form: the floor decides
        let b = GapItem::new(
            "x.freq_hz".into(),
            [100.6, 100.0, 0.01],
            "Hz",
            Regime::Standstill,
            &d,
        );
        assert!(!b.significant, "within the floor: {}", b.sigmas);
        let c = GapItem::new(
            "x.freq_hz".into(),
            [102.0, 100.0, 1.0],
            "Hz",
            Regime::Standstill,
            &d,
        );
        assert!(!c.significant, "within 3 sigma");
    }
}
