//! Bounded nonlinear least squares (projected Levenberg-Marquardt) with parameter covariance.
//!
//! Parameters live in boxes `[lo, hi]`; a box marked logarithmic is searched in `ln p` (positive
//! parameters spanning decades). Trial points are projected into the box, and a parameter that
//! sits on a bound with the gradient pushing it outward is held there (an active set), so an
//! optimum on a bound is reached cleanly. Jacobians are finite differences (central inside the
//! box, one-sided at a bound). The covariance of the parameters is `s^2 (J^T J)^-1` at the
//! optimum, with `J` taken in the parameters themselves and `s^2` the residual variance.

use nalgebra::{DMatrix, DVector};

/// Box of one parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    pub lo: f64,
    pub hi: f64,
    /// Search in `ln p` (requires `lo > 0`).
    pub log: bool,
}

impl Bound {
    fn internal(self) -> (f64, f64) {
        if self.log {
            (self.lo.ln(), self.hi.ln())
        } else {
            (self.lo, self.hi)
        }
    }
    fn to_internal(self, p: f64) -> f64 {
        let (lo, hi) = self.internal();
        let x = if self.log {
            p.max(f64::MIN_POSITIVE).ln()
        } else {
            p
        };
        x.clamp(lo, hi)
    }
    fn to_param(self, x: f64) -> f64 {
        if self.log { x.exp() } else { x }
    }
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

type Residuals<'a> = dyn FnMut(&[f64]) -> Option<DVector<f64>> + 'a;

/// Finite-difference Jacobian of `f` at internal point `x` (parameters `map(x)`), staying in
/// the internal box `limits`.
fn jacobian(
    f: &mut Residuals<'_>,
    x: &[f64],
    r0: &DVector<f64>,
    limits: &[(f64, f64)],
    map: &dyn Fn(&[f64]) -> Vec<f64>,
    forward: bool,
    step_share: Option<f64>,
) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(r0.len(), x.len());
    for k in 0..x.len() {
        let (lo, hi) = limits[k];
        let h = match step_share {
            Some(s) if hi > lo => s * (hi - lo),
            _ => 1e-6 * x[k].abs().max(1e-3).min((hi - lo).max(f64::MIN_POSITIVE)),
        };
        let (up, down) = (
            x[k] + h <= hi,
            x[k] - h >= lo && !(forward && x[k] + h <= hi),
        );
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        let col = match (up, down) {
            (true, true) => {
                xp[k] += h;
                xm[k] -= h;
                (f(&map(&xp))? - f(&map(&xm))?) / (2.0 * h)
            }
            (true, false) => {
                xp[k] += h;
                (f(&map(&xp))? - r0) / h
            }
            (false, true) => {
                xm[k] -= h;
                (r0 - f(&map(&xm))?) / h
            }
            (false, false) => DVector::zeros(r0.len()),
        };
        j.set_column(k, &col);
    }
    Some(j)
}

/// Minimises `|r(p)|^2` from `start` within `bounds`. `residuals` returns `None` where the model
/// cannot be evaluated; such steps are rejected (and a start that cannot be evaluated gives
/// `None`).
pub fn least_squares(
    residuals: &mut Residuals<'_>,
    start: &[f64],
    bounds: &[Bound],
    max_iterations: usize,
) -> Option<Fit> {
    least_squares_with(
        residuals,
        start,
        bounds,
        &Settings {
            max_iterations,
            ..Settings::default()
        },
    )
}

/// Stopping rules of `least_squares_with`.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub max_iterations: usize,
    /// Stop once an accepted step lowers the cost by less than this share of it.
    pub rel_tolerance: f64,
    /// Trial steps (each an evaluation) an iteration may spend raising the damping.
    pub max_trials: usize,
    /// Forward differences in the Jacobian (one evaluation a parameter instead of two).
    pub forward_differences: bool,
    /// Difference step as a share of the (internal) box width, for residuals that are not
    /// smooth at the default 1e-6 relative step (peaks picked on a grid); `None`: default.
    pub step_share: Option<f64>,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            rel_tolerance: 1e-12,
            max_trials: 40,
            forward_differences: false,
            step_share: None,
        }
    }
}

/// `least_squares` with its stopping rules given (costly residuals: stop when the cost no
/// longer moves at the precision that matters).
pub fn least_squares_with(
    residuals: &mut Residuals<'_>,
    start: &[f64],
    bounds: &[Bound],
    settings: &Settings,
) -> Option<Fit> {
    let max_iterations = settings.max_iterations;
    let map =
        |x: &[f64]| -> Vec<f64> { x.iter().zip(bounds).map(|(&x, b)| b.to_param(x)).collect() };
    let limits: Vec<(f64, f64)> = bounds.iter().map(|b| b.internal()).collect();
    let mut x: Vec<f64> = start
        .iter()
        .zip(bounds)
        .map(|(&p, b)| b.to_internal(p))
        .collect();
    let mut r = residuals(&map(&x))?;
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..max_iterations {
        iterations = it + 1;
        let j = jacobian(
            residuals,
            &x,
            &r,
            &limits,
            &map,
            settings.forward_differences,
            settings.step_share,
        )?;
        let g = j.transpose() * &r;
        // active set: on a bound with the descent direction (-g) pointing outside
        let free: Vec<usize> = (0..x.len())
            .filter(|&k| {
                let (lo, hi) = limits[k];
                !((x[k] <= lo && g[k] > 0.0) || (x[k] >= hi && g[k] < 0.0))
            })
            .collect();
        if free.is_empty() {
            break;
        }
        let jf = j.select_columns(&free);
        let gf = DVector::from_iterator(free.len(), free.iter().map(|&k| g[k]));
        let jtj = jf.transpose() * &jf;
        // Marquardt scaling, floored so that a direction the residuals barely see is damped
        let floor = 1e-9 * jtj.diagonal().max().max(f64::MIN_POSITIVE);
        let mut improved = false;
        let mut converged = false;
        for _ in 0..settings.max_trials {
            let mut a = jtj.clone();
            for d in 0..a.nrows() {
                a[(d, d)] += lambda * jtj[(d, d)].max(floor);
            }
            let Some(step) = a.lu().solve(&(-&gf)) else {
                lambda *= 10.0;
                continue;
            };
            let mut trial = x.clone();
            for (i, &k) in free.iter().enumerate() {
                trial[k] = (x[k] + step[i]).clamp(limits[k].0, limits[k].1);
            }
            if let Some(rt) = residuals(&map(&trial)) {
                let ct = rt.norm_squared();
                if ct < cost {
                    let decrease = (cost - ct) / cost.max(f64::MIN_POSITIVE);
                    let moved = trial
                        .iter()
                        .zip(&x)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    x = trial;
                    r = rt;
                    cost = ct;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = true;
                    converged = decrease < settings.rel_tolerance || moved < 1e-12;
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved || converged {
            break;
        }
    }
    Some(finish(
        residuals,
        &map(&x),
        r,
        cost,
        bounds,
        iterations,
        settings.step_share,
    ))
}

fn finish(
    residuals: &mut Residuals<'_>,
    params: &[f64],
    r: DVector<f64>,
    cost: f64,
    bounds: &[Bound],
    iterations: usize,
    step_share: Option<f64>,
) -> Fit {
    let n = params.len();
    let limits: Vec<(f64, f64)> = bounds.iter().map(|b| (b.lo, b.hi)).collect();
    let identity = |p: &[f64]| p.to_vec();
    let dof = r.len().saturating_sub(n).max(1) as f64;
    let std_dev = jacobian(residuals, params, &r, &limits, &identity, false, step_share)
        .and_then(|j| (j.transpose() * &j).try_inverse())
        .map(|cov| {
            (0..n)
                .map(|k| (cov[(k, k)] * cost / dof).max(0.0).sqrt())
                .collect()
        })
        .unwrap_or_else(|| vec![f64::NAN; n]);
    Fit {
        params: params.to_vec(),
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
    fn an_optimum_on_a_bound_is_reached_and_the_rest_still_converge() {
        // p0 wants -3 (box [0, 1]), p1 wants 2: p0 ends on its bound, p1 at 2
        let mut res = |p: &[f64]| {
            Some(DVector::from_vec(vec![
                p[0] + 3.0,
                10.0 * (p[1] - 2.0),
                p[0] * (p[1] - 2.0),
            ]))
        };
        let bounds = [
            Bound {
                lo: 0.0,
                hi: 1.0,
                log: false,
            },
            Bound {
                lo: 0.5,
                hi: 9.0,
                log: true,
            },
        ];
        let fit = least_squares(&mut res, &[0.5, 5.0], &bounds, 100).unwrap();
        assert_eq!(fit.params[0], 0.0, "{:?}", fit.params);
        assert!((fit.params[1] - 2.0).abs() < 1e-9, "{:?}", fit.params);
    }
}
