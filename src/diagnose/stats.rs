//! The statistics the diagnosis decides by: the chi-square upper tail and the AICc.

/// Upper tail of the chi-square distribution with `dof` degrees of freedom at `chi2`.
pub fn chi2_p_value(chi2: f64, dof: usize) -> f64 {
    use statrs::distribution::ContinuousCDF;
    // no degree of freedom left (as many parameters as observables): a fit that could meet
    // them all should; what it leaves is tested as one degree of freedom would be
    let k = dof.max(1) as f64;
    // `new` refuses only a non-positive or NaN number of degrees of freedom
    statrs::distribution::ChiSquared::new(k).map_or(f64::NAN, |d| d.sf(chi2))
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
    fn p_values_are_scipys() {
        // scipy.stats.chi2.sf(x, k), scipy 1.17.1
        for (x, k, sf) in [
            (1.0, 1, 0.317_310_507_862_911_15),
            (3.84, 1, 0.050_043_521_248_705_19),
            (10.0, 3, 0.018_566_135_463_043_25),
            (25.0, 13, 0.023_083_728_033_730_17),
            (40.0, 13, 0.000_138_235_485_611_986_1),
            (8.1, 13, 0.837_024_933_318_099_5),
            (125.0, 20, 3.357_147_029_387_279e-17),
            (1000.0, 300, 3.729_320_485_567_897e-76),
        ] {
            let p = chi2_p_value(x, k);
            assert!(
                (p / sf - 1.0).abs() < 1e-9,
                "chi2 {x} on {k}: {p:e} vs {sf:e}"
            );
        }
        assert_eq!(chi2_p_value(2.0, 0), chi2_p_value(2.0, 1));
    }
}
