//! O-ring identification: the data-driven complex stiffness of an NBR 70 O-ring (eqs 4.4-4.11
//! of the seed thesis) and a fit of Maxwell-Wiechert parameters to it.
//!
//! Readings checked in FACTS.md: the squeeze enters eq 4.9 in percent (9, not 0.09) and the
//! diameter ratio is `d / D = 1.78 / 19` (the thesis prints `D / d`). The model is valid from
//! 1.5 to 3.75 kHz. The fit minimises the thesis' objective (eq 4.15), a weighted mean square
//! error of storage and loss stiffness (weights 0.5 and 1), with `k0` fixed, by
//! Levenberg-Marquardt from several starts inside the thesis' search box (Table 4.4), instead
//! of a genetic algorithm.

use super::FemError;
use super::eigen::C64;
use super::support::{MaxwellBranch, MaxwellWiechert};
use crate::optim::{Bound, least_squares};
use nalgebra::DVector;
use serde::Serialize;

/// Poisson ratio of the compound in eq 4.8.
const POISSON: f64 = 0.47;
/// Constants of eq 4.8 (SI).
const R_M: f64 = 0.395e-3;
const C1_N: f64 = 0.549;
const C2_N: f64 = 0.07516;
const C3_M: f64 = 0.025e-3;
/// Frequency exponent of the storage modulus of NBR 70 (eq 4.7).
const FREQ_EXPONENT: f64 = 0.259;
/// Coefficients of the dimensionless stiffness (eq 4.9, Table 4.2).
const K_COEFF: [f64; 4] = [0.9198, 0.0624, 1.123, -1.328];
/// Coefficients of the loss factor (eq 4.11, Table 4.3), f in Hz.
const ETA_COEFF: [f64; 3] = [0.1811, 2.372e-4, -5.261e-8];
/// Band of validity of the data-driven model, Hz.
pub const VALID_BAND_HZ: (f64, f64) = (1500.0, 3750.0);
/// Weights of eq 4.15 on the storage and loss parts.
const WEIGHTS: (f64, f64) = (0.5, 1.0);
/// Search box of Table 4.4: `[k1, c1, k2, c2]`.
pub const TABLE_4_4: [(f64, f64); 4] = [(1e2, 5e6), (1e1, 1e2), (1e2, 1e6), (3e3, 4e3)];

/// Geometry and compound of one O-ring in its groove.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ORing {
    /// Inner diameter `D`, m.
    pub inner_diameter_m: f64,
    /// Cross-section diameter `d`, m.
    pub cross_section_m: f64,
    pub case_bore_m: f64,
    pub bearing_outer_diameter_m: f64,
    pub shore_a: f64,
}

impl ORing {
    /// Squeeze of eq 4.4, percent.
    pub fn squeeze_pct(&self) -> f64 {
        let d = self.cross_section_m;
        100.0 * (d - 0.5 * (self.case_bore_m - self.bearing_outer_diameter_m)) / d
    }

    /// `d / D`.
    pub fn diameter_ratio(&self) -> f64 {
        self.cross_section_m / self.inner_diameter_m
    }

    /// Static storage modulus `E'0` of eq 4.8, Pa.
    pub fn static_storage_modulus_pa(&self) -> f64 {
        (1.0 - POISSON * POISSON) / (2.0 * R_M * C3_M) * (C1_N + C2_N * self.shore_a)
            / (100.0 - self.shore_a)
    }

    /// Dimensionless stiffness of eq 4.9.
    pub fn dimensionless_stiffness(&self) -> f64 {
        let [a0, a1, a2, a3] = K_COEFF;
        a0 + a1 * self.squeeze_pct().powf(a2) + a3 * self.diameter_ratio()
    }

    /// Loss factor of eq 4.11.
    pub fn loss_factor(freq_hz: f64) -> f64 {
        let [a0, a1, a2] = ETA_COEFF;
        a0 + a1 * freq_hz + a2 * freq_hz * freq_hz
    }

    /// Data-driven complex stiffness `k' + j k''` at `freq_hz` (eqs 4.6-4.11).
    pub fn complex_stiffness(&self, freq_hz: f64) -> C64 {
        let storage_modulus = self.static_storage_modulus_pa() * freq_hz.powf(FREQ_EXPONENT);
        let k1 = storage_modulus * self.inner_diameter_m * self.dimensionless_stiffness();
        C64::new(k1, Self::loss_factor(freq_hz) * k1)
    }
}

/// How far a Maxwell-Wiechert element is from the data-driven model over the valid band.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FitError {
    /// RMS relative error of the storage stiffness, percent.
    pub storage_rms_pct: f64,
    /// RMS relative error of the loss stiffness, percent.
    pub loss_rms_pct: f64,
    /// The weighted mean square error of eq 4.15 (the reciprocal of its fitness), (N/m)^2.
    pub weighted_mse: f64,
}

/// Frequencies at which the fit is evaluated.
pub fn band_freqs_hz(points: usize) -> Vec<f64> {
    let (a, b) = VALID_BAND_HZ;
    (0..points)
        .map(|i| a + (b - a) * i as f64 / (points - 1).max(1) as f64)
        .collect()
}

/// Error of `mw` against the data-driven model of `oring`.
pub fn fit_error(oring: &ORing, mw: &MaxwellWiechert, freqs_hz: &[f64]) -> FitError {
    let n = freqs_hz.len() as f64;
    let (mut sr, mut si, mut er, mut ei) = (0.0, 0.0, 0.0, 0.0);
    for &f in freqs_hz {
        let data = oring.complex_stiffness(f);
        let model = mw.complex_stiffness_at_hz(f);
        er += (model.re - data.re).powi(2);
        ei += (model.im - data.im).powi(2);
        sr += ((model.re - data.re) / data.re).powi(2);
        si += ((model.im - data.im) / data.im).powi(2);
    }
    FitError {
        storage_rms_pct: 100.0 * (sr / n).sqrt(),
        loss_rms_pct: 100.0 * (si / n).sqrt(),
        weighted_mse: WEIGHTS.0 * er / n + WEIGHTS.1 * ei / n,
    }
}

/// Fits a two-branch Maxwell-Wiechert element with static stiffness `k0_n_m` to the
/// data-driven model of `oring` within the box of Table 4.4.
pub fn identify(oring: &ORing, k0_n_m: f64, freqs_hz: &[f64]) -> Result<MaxwellWiechert, FemError> {
    let data: Vec<C64> = freqs_hz
        .iter()
        .map(|&f| oring.complex_stiffness(f))
        .collect();
    let n = freqs_hz.len() as f64;
    let (wr, wi) = ((WEIGHTS.0 / n).sqrt(), (WEIGHTS.1 / n).sqrt());
    let element = |p: &[f64]| MaxwellWiechert {
        k0_n_m,
        branches: vec![
            MaxwellBranch {
                stiffness_n_m: p[0],
                damping_ns_m: p[1],
            },
            MaxwellBranch {
                stiffness_n_m: p[2],
                damping_ns_m: p[3],
            },
        ],
    };
    let mut residuals = |p: &[f64]| {
        let mw = element(p);
        let mut r = DVector::zeros(2 * data.len());
        for (i, (&f, d)) in freqs_hz.iter().zip(&data).enumerate() {
            let k = mw.complex_stiffness_at_hz(f);
            // in MN/m for conditioning; the optimum is the same
            r[2 * i] = wr * (k.re - d.re) * 1e-6;
            r[2 * i + 1] = wi * (k.im - d.im) * 1e-6;
        }
        Some(r)
    };
    let bounds: Vec<Bound> = TABLE_4_4
        .iter()
        .map(|&(lo, hi)| Bound { lo, hi, log: true })
        .collect();
    // starts spread over the box (in log space): centre and the eight k-c combinations at
    // one quarter and three quarters of each range
    let at = |b: &Bound, x: f64| (b.lo.ln() + x * (b.hi.ln() - b.lo.ln())).exp();
    let mut starts = vec![bounds.iter().map(|b| at(b, 0.5)).collect::<Vec<_>>()];
    for mask in 0..16u32 {
        starts.push(
            bounds
                .iter()
                .enumerate()
                .map(|(k, b)| at(b, if mask >> k & 1 == 1 { 0.75 } else { 0.25 }))
                .collect(),
        );
    }
    starts
        .iter()
        .filter_map(|s| least_squares(&mut residuals, s, &bounds, 300))
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .map(|fit| element(&fit.params))
        .ok_or_else(|| FemError::Numerical("the O-ring fit found no solution".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn prototype_oring() -> ORing {
        ORing {
            inner_diameter_m: 19e-3,
            cross_section_m: 1.78e-3,
            case_bore_m: 22.24e-3,
            bearing_outer_diameter_m: 19e-3,
            shore_a: 70.0,
        }
    }

    #[test]
    fn facts_readings_of_the_data_driven_model() {
        let o = prototype_oring();
        assert!((o.squeeze_pct() - 8.99).abs() < 0.01, "{}", o.squeeze_pct());
        assert!((o.diameter_ratio() - 0.0937).abs() < 1e-4);
        assert!((o.static_storage_modulus_pa() / 1e6 - 7.64).abs() < 0.005);
        let k = o.complex_stiffness(2000.0);
        assert!((k.re / 1.59e6 - 1.0).abs() < 0.005, "k' {}", k.re);
        assert!((k.im / 0.71e6 - 1.0).abs() < 0.01, "k'' {}", k.im);
    }

    #[test]
    fn fit_is_at_least_as_good_as_table_4_5() {
        let o = prototype_oring();
        let f = band_freqs_hz(100);
        let fitted = identify(&o, 2.25e5, &f).unwrap();
        let table = crate::fem::support::tests::table_4_5();
        let (ef, et) = (fit_error(&o, &fitted, &f), fit_error(&o, &table, &f));
        assert!(
            ef.weighted_mse <= et.weighted_mse * 1.0001,
            "{ef:?} vs {et:?}"
        );
        // and it is a good fit in absolute terms
        assert!(ef.storage_rms_pct < 5.0 && ef.loss_rms_pct < 5.0, "{ef:?}");
        // converged, not merely stopped: a rounding-level change of the geometry gives the
        // same optimum
        let nudged = ORing {
            inner_diameter_m: 19.0 * 1e-3 * (1.0 + 1e-13),
            ..o
        };
        let again = identify(&nudged, 2.25e5, &f).unwrap();
        for (a, b) in fitted.branches.iter().zip(&again.branches) {
            assert!(
                (a.stiffness_n_m / b.stiffness_n_m - 1.0).abs() < 1e-6,
                "{fitted:?} vs {again:?}"
            );
            assert!(
                (a.damping_ns_m / b.damping_ns_m - 1.0).abs() < 1e-6,
                "{fitted:?} vs {again:?}"
            );
        }
        for (b, (lo, hi)) in fitted
            .branches
            .iter()
            .flat_map(|b| [b.stiffness_n_m, b.damping_ns_m])
            .zip(TABLE_4_4)
        {
            assert!(
                b >= lo * 0.999 && b <= hi * 1.001,
                "{b} outside [{lo}, {hi}]"
            );
        }
    }
}
