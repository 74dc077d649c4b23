//! Modal parameters from an averaged accelerance FRF: peaks picked in the band, then each mode
//! fitted by least squares to the complex FRF around it (a single-mode rational fraction with
//! a complex residual for the other modes), with standard deviations from the fit.
//!
//! A peak of `|H1|` is not yet a mode. Under a real DAQ's noise the dip of an antiresonance
//! is full of small local maxima that stand well above the dip's floor. A peak is taken for a
//! mode only where the data show one (`PeakEvidence`):
//! - the coherence meets the test's limit and the response stands 10 times above the noise
//!   floor measured before each hit (in a dip it sinks into that noise);
//! - the peak repeats: in at least half of the hits, that hit's own FRF peaks within two bins
//!   of it (noise puts its maxima anywhere);
//! - the fit finds a lightly damped resonance (`MAX_MODE_DAMPING_RATIO`), not the broad
//!   curvature of a notch.
//!
//! The fit is separable: for a trial pole the residue and the residual are linear and solved
//! exactly, so the nonlinear search is over frequency and damping only. With an exponential
//! window of time constant `tau` on both channels the measured pole is the true one moved left
//! by `1/tau` (the window factors out of the convolution), so the true pole is recovered
//! exactly: `sigma = sigma_measured - 1/tau`, `w_n = |pole|`, `zeta = sigma / w_n`.

use crate::fem::eigen::C64;
use crate::optim::{Bound, least_squares};
use nalgebra::DVector;
use std::f64::consts::PI;

/// One identified mode.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ModeEstimate {
    pub freq_hz: f64,
    pub damping_ratio: f64,
    pub freq_std_hz: f64,
    pub damping_ratio_std: f64,
    /// Damping ratio as measured, before the window correction.
    pub damping_ratio_windowed: f64,
}

/// Largest damping ratio (window's share removed) of what is taken for a structural mode:
/// bolted, glued and cabled rotors damp at 0.02-2 %, and a notch fitted as a mode comes out
/// near 50 %.
pub const MAX_MODE_DAMPING_RATIO: f64 = 0.05;
/// Bins either side of a peak searched for each hit's own peak, and how far from the average's
/// peak that may lie.
const REPEAT_SEARCH_BINS: usize = 6;
const REPEAT_TOLERANCE_BINS: usize = 2;

/// What the data say of each bin and each hit, for telling a mode from noise and from an
/// antiresonance.
pub struct PeakEvidence<'a> {
    /// Per bin: the coherence meets the limit and the response stands above its noise floor.
    pub usable: &'a [bool],
    /// The hits averaged.
    pub hits: usize,
    /// Per bin: the hits whose own FRF peaks there too (`own_peak_near`, summed over hits).
    pub repeats: &'a [u32],
}

impl PeakEvidence<'_> {
    /// Whether the peak at bin `k` is in usable data and repeats over the hits.
    fn supports(&self, k: usize) -> bool {
        if !self.usable.get(k).copied().unwrap_or(false) {
            return false;
        }
        let repeating = self.repeats.get(k).copied().unwrap_or(0) as usize;
        2 * repeating >= self.hits
    }
}

/// Per bin `k` of `range` (of `bins`): whether one hit's own FRF magnitude (`frf_norm`, `None`
/// where it has none; any increasing function of the magnitude will do, such as its square) is
/// largest within `REPEAT_TOLERANCE_BINS` of `k` over `k +- REPEAT_SEARCH_BINS`: that hit
/// repeats a peak of the average at `k`. Summed over the hits as they come, this is all a
/// session keeps of each hit for the evidence; `frf_norm` is asked only of the bins the
/// windows of `range` reach.
pub fn own_peak_near(
    bins: usize,
    range: std::ops::Range<usize>,
    frf_norm: impl Fn(usize) -> Option<f64>,
) -> Vec<bool> {
    let range = range.start.min(bins)..range.end.min(bins);
    let from = range.start.saturating_sub(REPEAT_SEARCH_BINS);
    let to = (range.end + REPEAT_SEARCH_BINS).min(bins);
    let norms: Vec<Option<f64>> = (from..to).map(frf_norm).collect();
    // a sliding maximum: the window's candidates in falling order, the last of equals kept
    // (as `Iterator::max_by` keeps it), so each bin enters and leaves once
    let mut window = std::collections::VecDeque::with_capacity(2 * REPEAT_SEARCH_BINS + 1);
    let mut entered = from;
    range
        .map(|k| {
            let hi = (k + REPEAT_SEARCH_BINS).min(bins.saturating_sub(1));
            while entered <= hi {
                if let Some(h) = norms[entered - from] {
                    while window
                        .back()
                        .is_some_and(|&(_, b): &(usize, f64)| b.total_cmp(&h).is_le())
                    {
                        window.pop_back();
                    }
                    window.push_back((entered, h));
                }
                entered += 1;
            }
            let lo = k.saturating_sub(REPEAT_SEARCH_BINS);
            while window.front().is_some_and(|&(j, _)| j < lo) {
                window.pop_front();
            }
            window
                .front()
                .is_some_and(|&(j, _)| j.abs_diff(k) <= REPEAT_TOLERANCE_BINS)
        })
        .collect()
}

/// Bins either side of a peak used in its fit.
const HALF_WIDTH_BINS: usize = 12;

/// Single-mode accelerance with a complex residual: `-w^2 A / (wr^2 - w^2 + 2 j z wr w) + R`.
fn basis(w: f64, wr: f64, zeta: f64) -> C64 {
    C64::new(-w * w, 0.0) / C64::new(wr * wr - w * w, 2.0 * zeta * wr * w)
}

/// Residuals of the separable fit at `(f_r, zeta)`, real and imaginary parts bin by bin: the
/// linear part, `h ~ A g + R` with complex `A` and `R`, solved by its 2x2 normal equations
/// (`None` where `g` is the same in every bin and they are singular).
fn residuals(freqs_hz: &[f64], h: &[C64], fr: f64, zeta: f64) -> Option<DVector<f64>> {
    let wr = 2.0 * PI * fr;
    let n = freqs_hz.len().min(h.len());
    // the basis bin by bin, kept in the output until the residuals take its place
    let mut out = DVector::zeros(2 * n);
    let zero = C64::new(0.0, 0.0);
    // [sum |g|^2, sum conj(g); sum g, n] [A; R] = [sum conj(g) h; sum h]
    let (mut gg, mut sg, mut sgh, mut sh) = (0.0, zero, zero, zero);
    for (k, (&f, &hk)) in freqs_hz.iter().zip(h).enumerate() {
        let g = basis(2.0 * PI * f, wr, zeta);
        (out[2 * k], out[2 * k + 1]) = (g.re, g.im);
        gg += g.norm_sqr();
        sg += g;
        sgh += g.conj() * hk;
        sh += hk;
    }
    let nf = n as f64;
    // n sum |g|^2 - |sum g|^2 >= 0 (Cauchy-Schwarz), 0 only for a constant g
    let det = nf * gg - sg.norm_sqr();
    if det.is_nan() || det <= 1e-12 * nf * gg {
        return None;
    }
    let a = (sgh * nf - sg.conj() * sh) / det;
    let r = (sh * gg - sg * sgh) / det;
    for (k, &hk) in h[..n].iter().enumerate() {
        let e = a * C64::new(out[2 * k], out[2 * k + 1]) + r - hk;
        (out[2 * k], out[2 * k + 1]) = (e.re, e.im);
    }
    Some(out)
}

/// Indices of peaks of `|h|` inside `band_hz`: local maxima over +/- 4 bins standing at least
/// 3 times above the lowest value within 10 % of their frequency on each side.
pub fn pick_peaks(freqs_hz: &[f64], h: &[C64], band_hz: [f64; 2]) -> Vec<usize> {
    let mag: Vec<f64> = h.iter().map(|v| v.norm()).collect();
    let mut peaks = Vec::new();
    for k in 4..mag.len().saturating_sub(4) {
        let f = freqs_hz[k];
        if f < band_hz[0] || f > band_hz[1] {
            continue;
        }
        if (k - 4..=k + 4).any(|j| mag[j] > mag[k]) {
            continue;
        }
        let side_min = |range: &mut dyn Iterator<Item = usize>| {
            range.map(|j| mag[j]).fold(f64::INFINITY, f64::min)
        };
        let lo = freqs_hz.partition_point(|&x| x < 0.9 * f);
        let hi = freqs_hz.partition_point(|&x| x <= 1.1 * f).min(mag.len());
        let left = side_min(&mut (lo..k));
        let right = side_min(&mut (k + 1..hi));
        if mag[k] >= 3.0 * left && mag[k] >= 3.0 * right {
            peaks.push(k);
        }
    }
    peaks
}

/// Fits the mode at peak bin `k`; `tau_s` is the exponential window's time constant (`None`:
/// no window).
pub fn fit_mode(freqs_hz: &[f64], h: &[C64], k: usize, tau_s: Option<f64>) -> Option<ModeEstimate> {
    let lo = k.saturating_sub(HALF_WIDTH_BINS).max(1);
    let hi = (k + HALF_WIDTH_BINS + 1).min(h.len());
    let (f, hh) = (&freqs_hz[lo..hi], &h[lo..hi]);
    let df = freqs_hz.get(1).copied().unwrap_or(1.0);
    // start: parabolic peak, damping from the half-power width (at least a bin)
    // magnitudes near the peak only: a fit looks at a few bins of the whole FRF
    let mag = |j: usize| h[j].norm();
    let (a, b, c) = (mag(k - 1), mag(k), mag(k + 1));
    let d = 0.5 * (a - c) / (a - 2.0 * b + c);
    let f0 = freqs_hz[k] + d.clamp(-0.5, 0.5) * df;
    let half = b / std::f64::consts::SQRT_2;
    let mut width = 0.0;
    for dir in [-1i64, 1] {
        let mut j = k as i64;
        while j > 0 && (j as usize) < h.len() - 1 && mag(j as usize) > half {
            j += dir;
        }
        width += (j - k as i64).unsigned_abs() as f64 * df;
    }
    let zeta0 = (0.5 * width.max(df) / f0).clamp(1e-5, 0.3);
    let mut r = |p: &[f64]| residuals(f, hh, p[0], p[1]);
    let bounds = [
        Bound {
            lo: f0 - 3.0 * df,
            hi: f0 + 3.0 * df,
            log: false,
        },
        Bound {
            lo: 1e-6,
            hi: 0.5,
            log: true,
        },
    ];
    let fit = least_squares(&mut r, &[f0, zeta0], &bounds, 200)?;
    let (fr, zm) = (fit.params[0], fit.params[1]);
    let wr = 2.0 * PI * fr;
    let (sigma_m, wd) = (zm * wr, wr * (1.0 - zm * zm).max(0.0).sqrt());
    let sigma = sigma_m - tau_s.map_or(0.0, |t| 1.0 / t);
    let wn = (wd * wd + sigma * sigma).sqrt();
    let lightly_damped = (sigma / wn).is_finite() && sigma / wn <= MAX_MODE_DAMPING_RATIO;
    if !lightly_damped || !fit.std_dev.iter().all(|s| s.is_finite()) {
        return None;
    }
    Some(ModeEstimate {
        freq_hz: wn / (2.0 * PI),
        damping_ratio: sigma / wn,
        freq_std_hz: fit.std_dev[0],
        damping_ratio_std: fit.std_dev[1],
        damping_ratio_windowed: zm,
    })
}

/// Every mode in the band of a noise-free FRF (closed forms, models): every peak that fits
/// as a lightly damped resonance.
pub fn identify(
    freqs_hz: &[f64],
    h: &[C64],
    band_hz: [f64; 2],
    tau_s: Option<f64>,
) -> Vec<ModeEstimate> {
    pick_peaks(freqs_hz, h, band_hz)
        .into_iter()
        .filter_map(|k| fit_mode(freqs_hz, h, k, tau_s))
        .collect()
}

/// Every mode in the band of a measured FRF: the peaks that `evidence` supports and that fit
/// as a lightly damped resonance.
pub fn identify_measured(
    freqs_hz: &[f64],
    h: &[C64],
    band_hz: [f64; 2],
    tau_s: Option<f64>,
    evidence: &PeakEvidence<'_>,
) -> Vec<ModeEstimate> {
    pick_peaks(freqs_hz, h, band_hz)
        .into_iter()
        .filter(|&k| evidence.supports(k))
        .filter_map(|k| fit_mode(freqs_hz, h, k, tau_s))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The separable fit's linear part as four real unknowns (Re A, Im A, Re R, Im R) solved
    /// by SVD: the reference for the 2x2 complex normal equations of `residuals`.
    fn residuals_by_svd(freqs_hz: &[f64], h: &[C64], fr: f64, zeta: f64) -> DVector<f64> {
        let n = freqs_hz.len();
        let mut a = nalgebra::DMatrix::zeros(2 * n, 4);
        let mut b = DVector::zeros(2 * n);
        for (i, (&f, &hv)) in freqs_hz.iter().zip(h).enumerate() {
            let g = basis(2.0 * PI * f, 2.0 * PI * fr, zeta);
            a[(2 * i, 0)] = g.re;
            a[(2 * i, 1)] = -g.im;
            a[(2 * i + 1, 0)] = g.im;
            a[(2 * i + 1, 1)] = g.re;
            a[(2 * i, 2)] = 1.0;
            a[(2 * i + 1, 3)] = 1.0;
            b[2 * i] = hv.re;
            b[2 * i + 1] = hv.im;
        }
        let x = a.clone().svd(true, true).solve(&b, 1e-12).unwrap();
        a * x - b
    }

    #[test]
    fn the_normal_equations_give_the_least_squares_residuals() {
        // a noisy mode near 2968 Hz, fitted at start values off the truth, and a constant g
        let df = 6.25;
        let freqs: Vec<f64> = (460..485).map(|k| k as f64 * df).collect();
        let mut rng = crate::rng::Rng::new(3);
        let h: Vec<C64> = freqs
            .iter()
            .map(|&f| {
                C64::new(1.3, -0.4) * basis(2.0 * PI * f, 2.0 * PI * 2968.0, 2e-3)
                    + C64::new(0.2 + 0.05 * rng.normal(), 0.05 * rng.normal())
            })
            .collect();
        let mut worst: f64 = 0.0;
        for (fr, zeta) in [
            (2968.0, 2e-3),
            (2960.0, 5e-3),
            (2990.0, 1e-4),
            (1000.0, 0.3),
        ] {
            let (ours, svd) = (
                residuals(&freqs, &h, fr, zeta).unwrap(),
                residuals_by_svd(&freqs, &h, fr, zeta),
            );
            worst = worst.max((&ours - &svd).norm() / svd.norm());
        }
        println!("normal equations against SVD: worst relative residual difference {worst:.1e}");
        assert!(worst < 1e-10, "{worst:e}");
        // one bin: g is the same everywhere, the normal equations are singular
        assert!(residuals(&freqs[..1], &h[..1], 2968.0, 2e-3).is_none());
    }

    /// The definition, bin by bin: the window's last largest magnitude within the tolerance.
    fn own_peak_near_by_definition(norms: &[Option<f64>]) -> Vec<bool> {
        let bins = norms.len();
        (0..bins)
            .map(|k| {
                let lo = k.saturating_sub(REPEAT_SEARCH_BINS);
                let hi = (k + REPEAT_SEARCH_BINS).min(bins - 1);
                (lo..=hi)
                    .filter_map(|j| norms[j].map(|h| (j, h)))
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .is_some_and(|(j, _)| j.abs_diff(k) <= REPEAT_TOLERANCE_BINS)
            })
            .collect()
    }

    #[test]
    fn the_sliding_peak_search_is_the_definition() {
        // coarse levels make ties, gaps make windows with few or no values
        let mut state = 12345u64;
        for bins in [0, 1, 2, 5, 13, 14, 40, 300] {
            for _ in 0..20 {
                let norms: Vec<Option<f64>> = (0..bins)
                    .map(|_| {
                        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                        let r = (state >> 33) % 8;
                        (r != 0).then_some(r as f64)
                    })
                    .collect();
                let all = own_peak_near_by_definition(&norms);
                assert_eq!(own_peak_near(bins, 0..bins, |k| norms[k]), all, "{norms:?}");
                // a part of the bins, as the hammer asks for its band: the same values, and
                // no bin asked for beyond the windows' reach
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                let a = (state >> 33) as usize % (bins + 1);
                let b = a + (state >> 40) as usize % (bins + 1 - a);
                let asked = std::cell::Cell::new((usize::MAX, 0));
                let part = own_peak_near(bins, a..b, |k| {
                    let (lo, hi) = asked.get();
                    asked.set((lo.min(k), hi.max(k)));
                    norms[k]
                });
                assert_eq!(part, all[a..b], "{a}..{b} of {norms:?}");
                let (lo, hi) = asked.get();
                assert!(a == b || (lo + REPEAT_SEARCH_BINS >= a && hi < b + REPEAT_SEARCH_BINS));
            }
        }
    }

    /// A peak is kept only where the data support it: a noise maximum in a dip (unusable
    /// bins) and a peak that no single hit repeats are dropped; a real mode stays.
    #[test]
    fn peaks_the_evidence_does_not_support_are_not_modes() {
        let df = 6.25;
        let freqs: Vec<f64> = (0..1600).map(|k| k as f64 * df).collect();
        let mode = |f: f64| basis(2.0 * PI * f, 2.0 * PI * 2968.0, 2e-3) + C64::new(0.3, 0.0);
        // a spurious bump at 1100 Hz on the average, standing 5x over its surroundings
        let bump = |k: usize| if k == 176 { 5.0 } else { 1.0 };
        let h: Vec<C64> = freqs
            .iter()
            .enumerate()
            .map(|(k, &f)| mode(f) * bump(k))
            .collect();
        let all = vec![true; h.len()];
        // each hit's own FRF: the mode everywhere; the bump in none of them
        let repeats: Vec<u32> = own_peak_near(freqs.len(), 0..freqs.len(), |k| {
            freqs.get(k).map(|&f| mode(f).norm())
        })
        .into_iter()
        .map(|near| 4 * u32::from(near))
        .collect();
        let evidence = PeakEvidence {
            usable: &all,
            hits: 4,
            repeats: &repeats,
        };
        let found = identify_measured(&freqs, &h, [200.0, 6000.0], None, &evidence);
        assert_eq!(found.len(), 1, "{found:?}");
        assert!((found[0].freq_hz - 2968.0).abs() < 1.0);
        // with no support test the bump is picked, and fails only if it is no resonance
        assert!(pick_peaks(&freqs, &h, [200.0, 6000.0]).contains(&176));
        // the mode's bins unusable (coherence or noise floor): nothing
        let none = vec![false; h.len()];
        let evidence = PeakEvidence {
            usable: &none,
            hits: 4,
            repeats: &repeats,
        };
        assert!(identify_measured(&freqs, &h, [200.0, 6000.0], None, &evidence).is_empty());
    }

    /// A two-mode accelerance sampled on a coarse grid: both modes recovered to 1e-6.
    #[test]
    fn two_closed_form_modes_are_recovered() {
        let modes = [(2968.0, 2e-3, 1.0), (5156.0, 1e-3, -0.6)];
        let df = 6.25;
        let freqs: Vec<f64> = (0..1600).map(|k| k as f64 * df).collect();
        let h: Vec<C64> = freqs
            .iter()
            .map(|&f| {
                let w = 2.0 * PI * f;
                modes
                    .iter()
                    .map(|&(fr, z, a)| basis(w, 2.0 * PI * fr, z) * a)
                    .sum::<C64>()
                    + C64::new(0.3, 0.0)
            })
            .collect();
        let found = identify(&freqs, &h, [200.0, 9000.0], None);
        assert_eq!(found.len(), 2, "{found:?}");
        for (m, &(fr, z, _)) in found.iter().zip(&modes) {
            assert!((m.freq_hz / fr - 1.0).abs() < 1e-6, "{m:?}");
            assert!((m.damping_ratio / z - 1.0).abs() < 1e-3, "{m:?}");
        }
    }
}
