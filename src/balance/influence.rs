//! The influence-coefficient method over a run-up band: each plane's coefficient measured at
//! every speed from a reference run and one trial run per plane, and the plane unbalances by
//! weighted least squares over those speeds, with their covariance. Needs no model.

use super::{BalanceError, C64, PlaneEstimate};

/// Points of a run's 1X either side of each point over which its noise is estimated.
const NOISE_HALF_WINDOW: usize = 10;
/// A change stands clear of the noise when it is this many standard deviations.
const CLEAR_SIGMAS: f64 = 3.0;
/// Speeds of the band with a clear trial change, below which a trial mass moved nothing.
const MIN_CLEAR_SPEEDS: usize = 5;
/// The usual calibration rule: a trial mass should change the 1X by this much in amplitude ...
pub const MIN_AMPLITUDE_CHANGE: f64 = 0.30;
/// ... or by this many degrees in phase.
pub const MIN_PHASE_CHANGE_DEG: f64 = 30.0;
/// Reweighting passes of the least squares (the equation noise depends on the unbalance).
const PASSES: usize = 3;

/// A run's 1X on its rising part: speeds (rpm, increasing), complex 1X, and the variance of
/// each point's noise.
#[derive(Clone, Debug)]
pub struct Rising {
    pub speed_rpm: Vec<f64>,
    pub one_x: Vec<C64>,
    pub noise_var: Vec<f64>,
}

impl Rising {
    /// The run-up's points `(speed rpm, complex 1X)` in time order, up to its top speed (a
    /// hold and a run-down after it are left out), with the noise of each point estimated
    /// from the scatter of its neighbours: the median of the squared third differences over
    /// a window, which a smooth response hardly reaches (for complex noise of variance `s2`,
    /// `|x[k+2] - 3 x[k+1] + 3 x[k] - x[k-1]|^2` is exponential with mean `20 s2`, median
    /// `20 s2 ln 2`).
    pub fn new(points: &[(f64, C64)]) -> Self {
        let top = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.0.is_finite())
            .max_by(|a, b| a.1.0.total_cmp(&b.1.0))
            .map_or(0, |(i, _)| i);
        // strictly increasing speeds: a point that does not rise is dropped
        let (mut speed_rpm, mut one_x) = (Vec::new(), Vec::new());
        for &(s, x) in &points[..(top + 1).min(points.len())] {
            if s.is_finite()
                && x.re.is_finite()
                && x.im.is_finite()
                && speed_rpm.last().is_none_or(|&l| s > l)
            {
                speed_rpm.push(s);
                one_x.push(x);
            }
        }
        // third differences: blind to a response that is locally quadratic in the point
        // index (the 1X grows as the speed squared)
        let d3: Vec<f64> = (0..one_x.len())
            .map(|k| match k {
                k if k == 0 || k + 2 >= one_x.len() => f64::NAN,
                k => (one_x[k + 2] - 3.0 * one_x[k + 1] + 3.0 * one_x[k] - one_x[k - 1]).norm_sqr(),
            })
            .collect();
        let mut window = Vec::with_capacity(2 * NOISE_HALF_WINDOW + 1);
        let noise_var = (0..one_x.len())
            .map(|k: usize| {
                window.clear();
                let lo = k.saturating_sub(NOISE_HALF_WINDOW);
                let hi = (k + NOISE_HALF_WINDOW + 1).min(d3.len());
                window.extend(d3[lo..hi].iter().copied().filter(|d| d.is_finite()));
                crate::dsp::median(&mut window)
                    .map_or(f64::NAN, |m| m / (20.0 * std::f64::consts::LN_2))
            })
            .collect();
        Self {
            speed_rpm,
            one_x,
            noise_var,
        }
    }

    pub fn top_rpm(&self) -> f64 {
        self.speed_rpm.last().copied().unwrap_or(0.0)
    }

    pub fn bottom_rpm(&self) -> f64 {
        self.speed_rpm.first().copied().unwrap_or(0.0)
    }

    /// The 1X at `rpm` and its noise variance, linear between the points around it; `None`
    /// outside the run's span.
    pub fn at(&self, rpm: f64) -> Option<(C64, f64)> {
        let i = self.speed_rpm.partition_point(|&s| s < rpm);
        if i == self.speed_rpm.len() {
            return None;
        }
        if self.speed_rpm[i] == rpm {
            return Some((self.one_x[i], self.noise_var[i]));
        }
        if i == 0 {
            return None;
        }
        let (a, b) = (self.speed_rpm[i - 1], self.speed_rpm[i]);
        let w = (rpm - a) / (b - a);
        Some((
            self.one_x[i - 1] * (1.0 - w) + self.one_x[i] * w,
            self.noise_var[i - 1] * (1.0 - w).powi(2) + self.noise_var[i] * w.powi(2),
        ))
    }
}

/// A trial run: its 1X and the trial unbalance it added (kg m at its angle), plane by plane
/// in the order of the planes.
#[derive(Clone, Debug)]
pub struct TrialRun {
    pub run: Rising,
    pub trial_kg_m: C64,
}

/// How a trial mass moved the 1X over the band.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrialEffect {
    /// 1-based.
    pub plane: usize,
    /// Speeds of the band where the change stood clear of the noise.
    pub clear_speeds: usize,
    /// Median over those speeds of the change in amplitude, relative to the reference's ...
    pub median_amplitude_change: f64,
    /// ... and of the change in phase, degrees.
    pub median_phase_change_deg: f64,
    /// Share of those speeds where the change meets the usual rule (30 % or 30 degrees).
    pub calibrating_share: f64,
    /// The trial mass moved the 1X enough to calibrate (the rule at half the speeds or more).
    pub enough: bool,
}

/// The measured influence coefficient of each plane at one speed, kg m -> 1X units.
#[derive(Clone, Debug)]
pub struct Coefficients {
    pub speed_rpm: f64,
    pub per_plane: Vec<C64>,
}

/// The influence-coefficient estimate.
#[derive(Clone, Debug)]
pub struct InfluenceFit {
    pub planes: Vec<PlaneEstimate>,
    pub effects: Vec<TrialEffect>,
    /// At each speed the fit used.
    pub coefficients: Vec<Coefficients>,
    /// `chi^2` per degree of freedom with the noise estimated from the runs (about 1 when the
    /// runs differ by the trial masses and noise alone).
    pub reduced_chi2: f64,
    /// The band the fit used, rpm.
    pub band_rpm: [f64; 2],
}

/// The plane unbalances from `reference` and one trial run per plane (`trials[p]` for plane
/// `p`), over the speeds of `band_rpm` that every run reaches, a speed every `step_rpm`.
/// `name(i)` names run `i` (0 the reference, then the trials) in errors.
pub fn fit(
    reference: &Rising,
    trials: &[TrialRun],
    band_rpm: [f64; 2],
    step_rpm: f64,
    name: &dyn Fn(usize) -> String,
) -> Result<InfluenceFit, BalanceError> {
    let planes = trials.len();
    if planes == 0 {
        return Err(BalanceError::Input("no trial runs".into()));
    }
    // the band every run reaches
    let mut lo = band_rpm[0];
    let mut hi = band_rpm[1];
    for (i, r) in std::iter::once(reference)
        .chain(trials.iter().map(|t| &t.run))
        .enumerate()
    {
        if r.speed_rpm.len() < 3 || r.top_rpm() <= band_rpm[0] {
            return Err(BalanceError::Run {
                file: name(i),
                message: format!(
                    "does not reach the balancing band: its top speed is {:.0} rpm, the band \
                     starts at {:.0} rpm (balancing.band_rpm)",
                    r.top_rpm(),
                    band_rpm[0]
                ),
            });
        }
        lo = lo.max(r.bottom_rpm());
        hi = hi.min(r.top_rpm());
    }
    let n = ((hi - lo) / step_rpm).floor() as usize + 1;
    let speeds: Vec<f64> = (0..n)
        .map(|i| lo + i as f64 * step_rpm)
        .filter(|&s| s <= hi)
        .collect();
    // per speed: the reference, each trial's change, and their noise
    struct Row {
        speed_rpm: f64,
        x0: C64,
        v0: f64,
        change: Vec<C64>,
        vt: Vec<f64>,
    }
    let mut rows = Vec::new();
    let mut clear = vec![0usize; planes];
    let mut amp_change: Vec<Vec<f64>> = vec![Vec::new(); planes];
    let mut phase_change: Vec<Vec<f64>> = vec![Vec::new(); planes];
    let mut calibrating = vec![0usize; planes];
    for &s in &speeds {
        let Some((x0, v0)) = reference.at(s) else {
            continue;
        };
        let mut change = Vec::with_capacity(planes);
        let mut vt = Vec::with_capacity(planes);
        let mut any_clear = false;
        for (p, t) in trials.iter().enumerate() {
            let Some((xt, v)) = t.run.at(s) else {
                break;
            };
            let d = xt - x0;
            if d.norm() >= CLEAR_SIGMAS * (v0 + v).sqrt() {
                any_clear = true;
                clear[p] += 1;
                let a = (xt.norm() - x0.norm()).abs() / x0.norm().max(f64::MIN_POSITIVE);
                let ph = (xt / x0).arg().to_degrees().abs();
                amp_change[p].push(a);
                phase_change[p].push(ph);
                if a >= MIN_AMPLITUDE_CHANGE || ph >= MIN_PHASE_CHANGE_DEG {
                    calibrating[p] += 1;
                }
            }
            change.push(d);
            vt.push(v);
        }
        if change.len() == planes && any_clear && v0.is_finite() && vt.iter().all(|v| v.is_finite())
        {
            rows.push(Row {
                speed_rpm: s,
                x0,
                v0,
                change,
                vt,
            });
        }
    }
    let effects: Vec<TrialEffect> = (0..planes)
        .map(|p| TrialEffect {
            plane: p + 1,
            clear_speeds: clear[p],
            median_amplitude_change: crate::dsp::median(&mut amp_change[p]).unwrap_or(0.0),
            median_phase_change_deg: crate::dsp::median(&mut phase_change[p]).unwrap_or(0.0),
            calibrating_share: calibrating[p] as f64 / clear[p].max(1) as f64,
            enough: 2 * calibrating[p] >= clear[p] && clear[p] > 0,
        })
        .collect();
    for e in &effects {
        if e.clear_speeds < MIN_CLEAR_SPEEDS {
            return Err(BalanceError::Run {
                file: name(e.plane),
                message: format!(
                    "the trial mass on plane {} moved the 1X by more than the noise at {} of the \
                     band's {} speeds ({:.0} to {:.0} rpm): it moved nothing that can calibrate",
                    e.plane,
                    e.clear_speeds,
                    speeds.len(),
                    lo,
                    hi
                ),
            });
        }
    }
    if rows.len() < planes + 2 {
        return Err(BalanceError::Input(format!(
            "{} speeds of the band {lo:.0} to {hi:.0} rpm have a measured coefficient; {} are needed",
            rows.len(),
            planes + 2
        )));
    }
    // x0 = sum_p H_p U_p with H_p = change_p / T_p; the equation's noise
    // n0 (1 + sum_p U_p / T_p) - sum_p n_p U_p / T_p depends on U: reweighted passes
    let t: Vec<C64> = trials.iter().map(|t| t.trial_kg_m).collect();
    let coefficients: Vec<Coefficients> = rows
        .iter()
        .map(|r| Coefficients {
            speed_rpm: r.speed_rpm,
            per_plane: r.change.iter().zip(&t).map(|(d, t)| d / t).collect(),
        })
        .collect();
    let mut u = vec![C64::new(0.0, 0.0); planes];
    let mut solution = None;
    for _ in 0..PASSES {
        let weights: Vec<f64> = rows
            .iter()
            .map(|r| {
                let ratio: Vec<C64> = u.iter().zip(&t).map(|(u, t)| u / t).collect();
                let sum: C64 = ratio.iter().sum();
                let v = r.v0 * (C64::new(1.0, 0.0) + sum).norm_sqr()
                    + ratio
                        .iter()
                        .zip(&r.vt)
                        .map(|(q, v)| q.norm_sqr() * v)
                        .sum::<f64>();
                1.0 / v.max(f64::MIN_POSITIVE)
            })
            .collect();
        let mut a = nalgebra::DMatrix::<C64>::zeros(planes, planes);
        let mut b = nalgebra::DVector::<C64>::zeros(planes);
        for ((r, h), w) in rows.iter().zip(&coefficients).zip(&weights) {
            for i in 0..planes {
                for j in 0..planes {
                    a[(i, j)] += h.per_plane[i].conj() * h.per_plane[j] * *w;
                }
                b[i] += h.per_plane[i].conj() * r.x0 * *w;
            }
        }
        let inv = a.try_inverse().ok_or_else(|| {
            BalanceError::Input(
                "the trial runs do not tell the planes apart: their coefficients are parallel \
                 at every speed"
                    .into(),
            )
        })?;
        let next = &inv * b;
        u = next.iter().copied().collect();
        let chi2: f64 = rows
            .iter()
            .zip(&coefficients)
            .zip(&weights)
            .map(|((r, h), w)| {
                let p: C64 = h.per_plane.iter().zip(&u).map(|(h, u)| h * u).sum();
                (r.x0 - p).norm_sqr() * w
            })
            .sum();
        solution = Some((inv, chi2));
    }
    let Some((inv, chi2)) = solution else {
        return Err(BalanceError::Input("no least-squares pass ran".into()));
    };
    let dof = (rows.len() - planes) as f64;
    let reduced_chi2 = chi2 / dof;
    // the covariance, widened when the runs scatter more than their noise
    let scale = reduced_chi2.max(1.0);
    let planes_out = u
        .iter()
        .enumerate()
        .map(|(p, &u)| PlaneEstimate::new(u, (scale * inv[(p, p)].re.abs()).sqrt()))
        .collect();
    Ok(InfluenceFit {
        planes: planes_out,
        effects,
        band_rpm: [
            rows.first().map_or(lo, |r| r.speed_rpm),
            rows.last().map_or(hi, |r| r.speed_rpm),
        ],
        coefficients,
        reduced_chi2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A two-plane rig's coefficients over speed: a resonance at 45 krpm seen differently
    /// from each plane (closed form, not the model).
    fn h(p: usize, rpm: f64) -> C64 {
        let r = rpm / 45_000.0;
        let w = rpm * std::f64::consts::PI / 30.0;
        let mode = w * w / C64::new(1.0 - r * r, 0.1 * r);
        match p {
            0 => mode * 2.0e3,
            _ => mode * C64::from_polar(1.5e3, 0.7) + C64::new(w * w * 300.0, 0.0),
        }
    }

    fn run(u: &[C64], noise: f64, rng: &mut Rng) -> Vec<(f64, C64)> {
        (0..800)
            .map(|k| {
                let rpm = 1000.0 + 75.0 * k as f64;
                let x: C64 = (0..2).map(|p| h(p, rpm) * u[p]).sum();
                (
                    rpm,
                    x + C64::new(rng.normal(), rng.normal()) * (noise / 2f64.sqrt()),
                )
            })
            .collect()
    }

    #[test]
    fn the_noise_of_a_run_is_estimated_from_its_scatter() {
        let mut rng = Rng::new(3);
        let u = [C64::from_polar(3e-7, 1.0), C64::from_polar(2e-7, 4.0)];
        for noise in [1e-2, 5e-2] {
            let r = Rising::new(&run(&u, noise, &mut rng));
            let mut v: Vec<f64> = r.noise_var.clone();
            let m = crate::dsp::median(&mut v).unwrap().sqrt();
            // the resonance's own curvature adds a little where the noise is smallest
            assert!((m / noise - 1.0).abs() < 0.25, "{m} against {noise}");
        }
    }

    #[test]
    fn the_plane_unbalances_and_their_spread_come_out_of_noisy_runs() {
        let u = [C64::from_polar(3e-7, 1.0), C64::from_polar(2e-7, 4.0)];
        let trials = [C64::from_polar(3.5e-7, 0.0), C64::from_polar(3.5e-7, 1.5)];
        let noise = 2e-2;
        let mut rng = Rng::new(11);
        let (mut z2, mut n) = (0.0, 0);
        for _ in 0..60 {
            let reference = Rising::new(&run(&u, noise, &mut rng));
            let runs: Vec<TrialRun> = (0..2)
                .map(|p| {
                    let mut with = u;
                    with[p] += trials[p];
                    TrialRun {
                        run: Rising::new(&run(&with, noise, &mut rng)),
                        trial_kg_m: trials[p],
                    }
                })
                .collect();
            let f = fit(&reference, &runs, [2000.0, 60000.0], 250.0, &|i| {
                i.to_string()
            })
            .unwrap();
            for (e, t) in f.planes.iter().zip(&u) {
                let err = (e.unbalance_kg_m - t).norm();
                assert!(err < 0.05 * t.norm(), "{e:?} against {t}");
                z2 += (err / e.std_kg_m).powi(2);
                n += 1;
            }
            assert!(f.effects.iter().all(|e| e.enough), "{:?}", f.effects);
        }
        // the errors match the stated spread: mean squared ratio about 1
        let z = (z2 / n as f64).sqrt();
        assert!((0.7..1.4).contains(&z), "rms error / std {z}");
    }
}
