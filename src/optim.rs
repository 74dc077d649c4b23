//! Bounded nonlinear least squares (Levenberg-Marquardt) with parameter covariance.
//!
//! Parameters live in boxes `[lo, hi]`; the solver works on unbounded internal variables
//! `p = lo + (hi - lo) (1 + sin t) / 2`, or on `ln p` for boxes marked logarithmic (positive
//! parameters spanning decades), so every trial point is feasible. Jacobians are central
//! differences. The covariance of the parameters is `s^2 (J^T J)^-1` at the optimum, with `J`
//! taken in the parameters themselves and `s^2` the residual variance.

use nalgebra::{DMatrix, DVector};

/// Box of one parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    pub lo: f64,
    pub hi: f64,
    /// Search in `ln p` (requires `lo > 0`).
    pub log: bool,
}

/// Result of a fit.
#[derive(Clone, Debug)]
pub struct Fit {
    pub params: Vec<f64>,
    /// Sum of squared residuals at the optimum.
    pub cost: f64,
    /// Standard deviation of each parameter (NaN where not identifiable).
    pub std_dev: Vec<f64>,
    pub iterations: usize,
}

fn to_internal(p: f64, b: Bound) -> f64 {
    let (lo, hi, x) = if b.log {
        (b.lo.ln(), b.hi.ln(), p.ln())
    } else {
        (b.lo, b.hi, p)
    };
    let s = (2.0 * (x - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0);
    s.asin()
}

fn to_param(t: f64, b: Bound) -> f64 {
    let (lo, hi) = if b.log {
        (b.lo.ln(), b.hi.ln())
    } else {
        (b.lo, b.hi)
    };
    let x = lo + (hi - lo) * (1.0 + t.sin()) / 2.0;
    if b.log { x.exp() } else { x }
}

fn jacobian(
    f: &mut dyn FnMut(&[f64]) -> Option<DVector<f64>>,
    x: &[f64],
    r0: &DVector<f64>,
    map: &dyn Fn(&[f64]) -> Vec<f64>,
) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(r0.len(), x.len());
    for k in 0..x.len() {
        let h = 1e-6 * x[k].abs().max(1e-3);
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[k] += h;
        xm[k] -= h;
        let (rp, rm) = (f(&map(&xp))?, f(&map(&xm))?);
        j.set_column(k, &((rp - rm) / (2.0 * h)));
    }
    Some(j)
}

/// Minimises `|r(p)|^2` from `start` within `bounds`. `residuals` returns `None` where the model
/// cannot be evaluated; such steps are rejected.
pub fn least_squares(
    residuals: &mut dyn FnMut(&[f64]) -> Option<DVector<f64>>,
    start: &[f64],
    bounds: &[Bound],
    max_iterations: usize,
) -> Option<Fit> {
    let map = |t: &[f64]| -> Vec<f64> {
        t.iter()
            .zip(bounds)
            .map(|(&t, &b)| to_param(t, b))
            .collect()
    };
    let mut t: Vec<f64> = start
        .iter()
        .zip(bounds)
        .map(|(&p, &b)| to_internal(p, b))
        .collect();
    let mut r = residuals(&map(&t))?;
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..max_iterations {
        iterations = it + 1;
        let j = jacobian(residuals, &t, &r, &map)?;
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        // Marquardt scaling, floored so that a direction the residuals barely see (a parameter
        // at its bound) is still damped
        let floor = 1e-9 * jtj.diagonal().max().max(f64::MIN_POSITIVE);
        let mut improved = false;
        for _ in 0..40 {
            let mut a = jtj.clone();
            for d in 0..a.nrows() {
                a[(d, d)] += lambda * jtj[(d, d)].max(floor);
            }
            let Some(step) = a.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = t.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            if let Some(rt) = residuals(&map(&trial)) {
                let ct = rt.norm_squared();
                if ct < cost {
                    let rel = (cost - ct) / cost.max(f64::MIN_POSITIVE);
                    t = trial;
                    r = rt;
                    cost = ct;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = true;
                    if rel < 1e-12 {
                        return Some(finish(residuals, &t, r, cost, bounds, iterations));
                    }
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    Some(finish(residuals, &t, r, cost, bounds, iterations))
}

fn finish(
    residuals: &mut dyn FnMut(&[f64]) -> Option<DVector<f64>>,
    t: &[f64],
    r: DVector<f64>,
    cost: f64,
    bounds: &[Bound],
    iterations: usize,
) -> Fit {
    let params: Vec<f64> = t
        .iter()
        .zip(bounds)
        .map(|(&t, &b)| to_param(t, b))
        .collect();
    let identity = |p: &[f64]| p.to_vec();
    let n = params.len();
    let dof = r.len().saturating_sub(n).max(1) as f64;
    let std_dev = jacobian(residuals, &params, &r, &identity)
        .and_then(|j| (j.transpose() * &j).try_inverse())
        .map(|cov| {
            (0..n)
                .map(|k| (cov[(k, k)] * cost / dof).max(0.0).sqrt())
                .collect()
        })
        .unwrap_or_else(|| vec![f64::NAN; n]);
    Fit {
        params,
        cost,
        std_dev,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_an_exponential_decay_with_its_uncertainty() {
        // y = a exp(-b x) + small deterministic "noise"; the fit must find a, b and a std dev
        // consistent with the residual scatter.
        let xs: Vec<f64> = (0..50).map(|i| i as f64 * 0.1).collect();
        let noise = |i: usize| 1e-3 * ((i * 7919 % 13) as f64 - 6.0) / 6.0;
        let ys: Vec<f64> = xs
            .iter()
            .enumerate()
            .map(|(i, x)| 2.5 * (-1.3 * x).exp() + noise(i))
            .collect();
        let mut res = |p: &[f64]| {
            Some(DVector::from_iterator(
                xs.len(),
                xs.iter()
                    .zip(&ys)
                    .map(|(x, y)| p[0] * (-p[1] * x).exp() - y),
            ))
        };
        let bounds = [
            Bound {
                lo: 0.1,
                hi: 10.0,
                log: true,
            },
            Bound {
                lo: 0.0,
                hi: 5.0,
                log: false,
            },
        ];
        let fit = least_squares(&mut res, &[1.0, 0.5], &bounds, 200).unwrap();
        assert!((fit.params[0] - 2.5).abs() < 2e-3, "{:?}", fit.params);
        assert!((fit.params[1] - 1.3).abs() < 2e-3, "{:?}", fit.params);
        assert!(
            fit.std_dev
                .iter()
                .all(|s| s.is_finite() && *s > 0.0 && *s < 5e-3),
            "{:?}",
            fit.std_dev
        );
    }

    #[test]
    fn stays_inside_its_box() {
        // unconstrained optimum at p = -3, box [0, 1]: the fit ends on the bound
        let mut res = |p: &[f64]| Some(DVector::from_element(1, p[0] + 3.0));
        let fit = least_squares(
            &mut res,
            &[0.5],
            &[Bound {
                lo: 0.0,
                hi: 1.0,
                log: false,
            }],
            100,
        )
        .unwrap();
        assert!(
            fit.params[0] >= 0.0 && fit.params[0] < 1e-3,
            "{:?}",
            fit.params
        );
    }
}
