//! The statistics the diagnosis decides by: the chi-square upper tail and the AICc.

/// Upper tail of the chi-square distribution (Wilson-Hilferty, ample for a decision at 1e-3).
pub fn chi2_p_value(chi2: f64, dof: usize) -> f64 {
    // no degree of freedom left (as many parameters as observables): a fit that could meet
    // them all should; what it leaves is tested as one degree of freedom would be
    let k = dof.max(1) as f64;
    let z = ((chi2 / k).cbrt() - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// Complementary error function (Numerical Recipes' Chebyshev fit, 1.2e-7 relative).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    // Horner's rule from the highest coefficient (the nested form written out made rustfmt
    // take half a minute on this file)
    const COEFFICIENTS: [f64; 9] = [
        1.000_023_68,
        0.374_091_96,
        0.096_784_18,
        -0.186_288_06,
        0.278_868_07,
        -1.135_203_98,
        1.488_515_87,
        -0.822_152_23,
        0.170_872_77,
    ];
    let poly = COEFFICIENTS.iter().rev().fold(0.0, |acc, &c| c + t * acc);
    let r = t * (-z * z - 1.265_512_23 + t * poly).exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// AICc, `chi2 + 2k + 2k(k+1)/(n-k-1)`; where that correction is undefined (`n <= k + 1`: a
/// hammer test alone has two modes in its band) plain AIC, `chi2 + 2k`. The correction is
/// for a variance estimated from the residuals; here the covariance is known and AIC itself
/// is the likelihood's penalised form, so the two agree where few observables leave no
/// correction to make.
pub fn aicc(chi2: f64, n: usize, k: usize) -> f64 {
    let (nf, kf) = (n as f64, k as f64);
    let correction = if k > 0 && n > k + 1 {
        2.0 * kf * (kf + 1.0) / (nf - kf - 1.0)
    } else {
        0.0
    };
    chi2 + 2.0 * kf + correction
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_meets_its_tabulated_values_within_the_fits_accuracy() {
        // erfc to ten digits (Abramowitz and Stegun 7.1; scipy.special.erfc agrees)
        for (x, exact) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122_2),
            (1.0, 0.157_299_207_1),
            (2.0, 0.004_677_734_981),
            (-1.0, 1.842_700_792_9),
        ] {
            let rel = (erfc(x) / exact - 1.0).abs();
            assert!(
                rel < 1.2e-7,
                "erfc({x}) = {} vs {exact}: {rel:.1e}",
                erfc(x)
            );
        }
    }
}
