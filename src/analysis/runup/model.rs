//! The model a run-up is held against, and the holding: the 1X case response per unit
//! unbalance in each plane on a speed grid, the design unbalance, the Campbell crossings and
//! the burst speed (`RunupModel`, computed once at set-up); the plane unbalances fitted to a
//! 1X cut, the critical speeds found and checked against the predicted ones, the predicted
//! curve (`RunupModel::held`, a pure function of the measurement and the model).

use super::super::AnalysisError;
use super::results::{
    BalanceReport, CriticalCheck, PlaneReport, RunupPrediction, RunupResults, SweepPeak,
};
use crate::config::AcceptanceSection;
use crate::dsp::critical::{CriticalSettings, MeasuredPeak, find_peaks};
use crate::dsp::orders::OrderPoint;
use crate::fem::eigen::C64;
use crate::fem::response::transmitted_forces;
use crate::fem::supported::Fidelity;
use crate::predict::CampbellReport;
use crate::rig::{Arrangement, RPM, RigModel};

pub(super) const GRID_STEP_RPM: f64 = 200.0;
/// The unit responses are solved every this many grid steps and interpolated between (cubic,
/// Catmull-Rom). Against a solve every 10 rpm to 70 krpm, the largest error as a share of the
/// peak on the prototype is 1.1e-4 (5.2e-4 with the O-rings 10 K colder, the sharpest peak
/// tried), where the linear interpolation of a solve every grid step was 3.0e-4 (7.9e-4).
const SOLVED_EVERY: usize = 3;

/// A measured critical is matched to a predicted one within this share of its speed.
const MATCH_SHARE: f64 = 0.15;
/// The two planes are told apart when the sum of their unbalances' standard deviations is at
/// most this share of their sum; otherwise one static unbalance is fitted.
const MAX_RELATIVE_STD: f64 = 0.1;

/// What the model predicts for the run-up, computed once at set-up.
#[derive(Default)]
pub struct RunupModel {
    pub(super) grid_rpm: Vec<f64>,
    /// Case acceleration (response units) per kg m of unbalance at angle 0, per plane, per
    /// speed of `grid_rpm`.
    pub(super) unit_response: Vec<Vec<C64>>,
    /// The same, per plane, solved every `SOLVED_EVERY` grid steps (what `unit_at`
    /// interpolates).
    solved_response: Vec<Vec<C64>>,
    pub(super) planes_mm: Vec<f64>,
    pub(super) rotor_mass_kg: f64,
    pub(super) rated_speed_rpm: f64,
    pub(super) burst_rpm: Option<f64>,
    /// The Campbell diagram's predictions (default until `pending` has given them).
    pub(super) criticals: Criticals,
    /// The same, being computed on a thread of their own (`RunupModel::beside`).
    pub(super) pending: Option<std::thread::JoinHandle<Result<Criticals, AnalysisError>>>,
    /// How the rig is balanced, for the corrections the balance messages carry.
    pub(super) balancing: Option<crate::config::BalancingSpec>,
    pub(super) design_unbalance: Vec<C64>,
    pub(super) design_grade_mm_s: f64,
    /// The natural frequencies (whirl modes, Hz) at the speeds asked for (`for_response`).
    pub(super) natural_hz: Vec<(f64, Vec<f64>)>,
}

/// What the Campbell diagram predicts of a run-up: the forward critical speeds, the first
/// flexural critical, and the diagram itself.
#[derive(Clone, Debug, Default)]
pub(super) struct Criticals {
    pub(super) forward_rpm: Vec<f64>,
    pub(super) first_flexural_rpm: Option<f64>,
    pub(super) campbell: CampbellReport,
}

impl Criticals {
    /// From the model built above: the Campbell sweep and its critical speeds, not the whole
    /// of `spinrig predict`.
    fn of(
        config: &crate::config::RigConfig,
        supported: &crate::fem::supported::SupportedRotor,
    ) -> Result<Self, AnalysisError> {
        let c = crate::predict::campbell(config, supported)?;
        Ok(Self {
            forward_rpm: c
                .critical_speeds
                .iter()
                .filter(|c| c.whirl == crate::fem::campbell::Whirl::Forward)
                .map(|c| c.rpm)
                .collect(),
            first_flexural_rpm: c.first_flexural_critical_rpm,
            campbell: c.campbell,
        })
    }
}

/// Where a model's Campbell predictions are made.
#[derive(Clone, Copy)]
pub(super) enum CriticalsAt<'a> {
    /// Nowhere: the unbalance response only, on a grid to this speed (rpm).
    Nowhere(f64),
    /// In the build.
    Here,
    /// On a thread of their own, beside whatever follows the build (the model is shared
    /// with it).
    Beside(&'a std::sync::Arc<RigModel>),
}

/// Damping ratio above which a pole is no whirl mode the waterfall could show (the O-rings'
/// relaxation poles are overdamped).
const MAX_WHIRL_DAMPING: f64 = 0.3;

impl RunupModel {
    pub fn new(rig: &RigModel) -> Result<Self, AnalysisError> {
        Self::build(rig, CriticalsAt::Here, &[])
    }

    /// `new`, with the Campbell sweep on a thread of its own: the model is ready for the
    /// analysis once its unbalance responses are, and `criticals_done` tells when the rest
    /// is (`settle_criticals` waits for it).
    pub fn beside(rig: &std::sync::Arc<RigModel>) -> Result<Self, AnalysisError> {
        Self::build(rig, CriticalsAt::Beside(rig), &[])
    }

    /// Whether the Campbell predictions are still to be taken in from their thread.
    pub(super) fn criticals_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Whether the Campbell predictions are in `criticals` or may be taken in without
    /// waiting.
    pub(super) fn criticals_done(&self) -> bool {
        self.pending.as_ref().is_none_or(|h| h.is_finished())
    }

    /// The Campbell predictions taken in from their thread (waiting for it); once only, so
    /// that an error is given once.
    pub(super) fn settle_criticals(&mut self) -> Result<(), AnalysisError> {
        if let Some(h) = self.pending.take() {
            self.criticals = h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))?;
        }
        Ok(())
    }

    /// The model for holding a measured run-up against (`diagnose`): the unbalance response
    /// only, on a grid to `top_rpm` (a tenth above the measured top speed is enough); no
    /// Campbell diagram, burst or critical-speed prediction (half a second, and the diagnosis
    /// evaluates many models).
    pub fn for_response(rig: &RigModel, top_rpm: f64) -> Result<Self, AnalysisError> {
        Self::build(rig, CriticalsAt::Nowhere(top_rpm), &[])
    }

    /// `for_response` with the natural frequencies of the whirl modes at `natural_at_rpm` (the
    /// speeds of the branches seen in a waterfall).
    pub fn for_response_and_branches(
        rig: &RigModel,
        top_rpm: f64,
        natural_at_rpm: &[f64],
    ) -> Result<Self, AnalysisError> {
        Self::build(rig, CriticalsAt::Nowhere(top_rpm), natural_at_rpm)
    }

    pub(super) fn build(
        model: &RigModel,
        criticals_at: CriticalsAt<'_>,
        natural_at_rpm: &[f64],
    ) -> Result<Self, AnalysisError> {
        let config = &model.config;
        let rig = &config.rig.name;
        let case_mass = config.rig.case_mass_kg.ok_or_else(|| {
            AnalysisError::Config(format!(
                "rig '{rig}': rig.case_mass_kg is needed to predict the case response"
            ))
        })?;
        let rated = config.rig.max_speed_rpm.ok_or_else(|| {
            AnalysisError::Config(format!(
                "rig '{rig}': rig.max_speed_rpm is needed for a run-up"
            ))
        })?;
        let supported = model.supported.as_ref().ok_or_else(|| {
            AnalysisError::Config(format!("rig '{rig}' has no supports: it cannot run up"))
        })?;
        let (_, design) = model.unbalance(Arrangement::Static).ok_or_else(|| {
            AnalysisError::Config(format!(
                "rig '{rig}': [unbalance] (planes and balance grade) is needed for a run-up"
            ))
        })?;
        let grid_top = match criticals_at {
            CriticalsAt::Nowhere(top_rpm) => top_rpm.clamp(GRID_STEP_RPM, rated),
            _ => rated,
        };
        let solved_step_rpm = SOLVED_EVERY as f64 * GRID_STEP_RPM;
        let solved = (grid_top / solved_step_rpm).ceil() as usize + 2;
        let solve_units = || -> Result<Vec<Vec<C64>>, AnalysisError> {
            let mut solved_response = vec![Vec::with_capacity(solved); design.len()];
            let mut solver = supported.system(Fidelity::Reduced).harmonic_solver();
            for i in 0..solved {
                let w = i as f64 * solved_step_rpm * RPM;
                if w == 0.0 {
                    for row in &mut solved_response {
                        row.push(C64::new(0.0, 0.0));
                    }
                    continue;
                }
                let units = unit_responses(&mut solver, supported, &design, w, case_mass)?;
                for (row, h) in solved_response.iter_mut().zip(units) {
                    row.push(h);
                }
            }
            Ok(solved_response)
        };
        // the Campbell predictions and the unit responses need nothing of each other: the one on
        // a thread of its own while the other is solved (both here, in turn, where no thread
        // can be had)
        let here = || -> Result<(Vec<Vec<C64>>, Criticals), AnalysisError> {
            std::thread::scope(|scope| {
                let units = std::thread::Builder::new().spawn_scoped(scope, solve_units);
                let criticals = Criticals::of(config, supported);
                let units = match units {
                    Ok(h) => h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)),
                    Err(_) => solve_units(),
                };
                units.and_then(|u| Ok((u, criticals?)))
            })
        };
        let (solved_response, criticals, pending) = match criticals_at {
            CriticalsAt::Nowhere(_) => (solve_units()?, Criticals::default(), None),
            CriticalsAt::Here => {
                let (units, criticals) = here()?;
                (units, criticals, None)
            }
            CriticalsAt::Beside(rig) => {
                let rig = std::sync::Arc::clone(rig);
                let beside = std::thread::Builder::new().spawn(move || match &rig.supported {
                    Some(supported) => Criticals::of(&rig.config, supported),
                    None => Ok(Criticals::default()),
                });
                match beside {
                    Ok(h) => (solve_units()?, Criticals::default(), Some(h)),
                    Err(_) => {
                        let (units, criticals) = here()?;
                        (units, criticals, None)
                    }
                }
            }
        };
        let burst_rpm = match criticals_at {
            CriticalsAt::Nowhere(_) => None,
            _ => crate::predict::burst(config).map(|b| b.burst_speed_rpm),
        };
        let n = (solved - 1) * SOLVED_EVERY + 1;
        let grid_rpm: Vec<f64> = (0..n).map(|i| i as f64 * GRID_STEP_RPM).collect();
        let unit_response = solved_response
            .iter()
            .map(|row| {
                (0..n)
                    .map(|i| catmull_rom(row, i as f64 / SOLVED_EVERY as f64))
                    .collect()
            })
            .collect();
        let planes_mm = config
            .unbalance
            .as_ref()
            .map(|u| u.planes_mm.clone())
            .unwrap_or_default();
        Ok(Self {
            grid_rpm,
            unit_response,
            solved_response,
            planes_mm,
            rotor_mass_kg: model.rotor_mass_kg(),
            rated_speed_rpm: rated,
            burst_rpm,
            criticals,
            pending,
            balancing: config.balancing.clone(),
            design_unbalance: design
                .iter()
                .map(|u| C64::from_polar(u.amount_kg_m, u.phase_rad))
                .collect(),
            design_grade_mm_s: config
                .unbalance
                .as_ref()
                .map_or(0.0, |u| u.balance_grade_mm_s),
            natural_hz: natural_at_rpm
                .iter()
                .map(|&rpm| {
                    let modes = supported.system(Fidelity::Reduced).eigenmodes(rpm * RPM)?;
                    let mut hz: Vec<f64> = modes
                        .iter()
                        .filter(|m| m.eigenvalue.im.abs() > 0.0)
                        .filter(|m| m.damping_ratio() < MAX_WHIRL_DAMPING)
                        .map(|m| m.freq_hz().abs())
                        .collect();
                    hz.sort_by(f64::total_cmp);
                    Ok((rpm, hz))
                })
                .collect::<Result<_, AnalysisError>>()?,
        })
    }

    /// The critical speeds of the 1X response to the design unbalance on the model's grid:
    /// what a run-up of this rig would show (`diagnose` compares candidate models by it).
    pub fn design_criticals(&self) -> Vec<MeasuredPeak> {
        let top = self.grid_rpm.last().copied().unwrap_or(0.0);
        find_peaks(
            &self.curve(&self.design_unbalance, top),
            &CriticalSettings {
                smooth: 0,
                ..Default::default()
            },
        )
        .into_iter()
        .filter(|k| k.critical)
        .collect()
    }

    /// The case's 1X per kg m of unbalance at angle 0 in each plane at `rpm` (cubic between
    /// the solved speeds): the model's influence coefficients.
    pub fn unit_at(&self, rpm: f64) -> Vec<C64> {
        let pos = (rpm / (SOLVED_EVERY as f64 * GRID_STEP_RPM)).max(0.0);
        self.solved_response
            .iter()
            .map(|row| catmull_rom(row, pos))
            .collect()
    }

    /// The predicted 1X response at `rpm` for plane unbalances `u` (kg m).
    pub(super) fn response(&self, u: &[C64], rpm: f64) -> C64 {
        self.unit_at(rpm).iter().zip(u).map(|(h, x)| h * x).sum()
    }

    /// The predicted 1X curve for `u` on the grid up to `max_rpm`.
    pub(super) fn curve(&self, u: &[C64], max_rpm: f64) -> Vec<(f64, C64)> {
        self.grid_rpm
            .iter()
            .take_while(|&&r| r <= max_rpm)
            .enumerate()
            .map(|(i, &r)| {
                (
                    r,
                    self.unit_response
                        .iter()
                        .zip(u)
                        .map(|(h, x)| h[i] * x)
                        .sum(),
                )
            })
            .collect()
    }

    /// Balance grade of plane unbalances `u`: `e Omega_max`, `e = sum |U| / m`, mm/s.
    pub(super) fn grade_mm_s(&self, u: &[C64]) -> f64 {
        let total: f64 = u.iter().map(|x| x.norm()).sum();
        total / self.rotor_mass_kg * self.rated_speed_rpm * RPM * 1e3
    }

    /// The nearest forward Campbell crossing to `rpm`.
    pub(super) fn campbell_near(&self, rpm: f64) -> Option<f64> {
        self.criticals
            .forward_rpm
            .iter()
            .copied()
            .min_by(|a, b| (a - rpm).abs().total_cmp(&(b - rpm).abs()))
    }
}

impl RunupModel {
    /// A run-up's measurement (`measured`: its cuts, waterfall, alarms...) held against this
    /// model with `limits`: the balance fitted to the 1X `cut`, the critical speeds found and
    /// checked, the predicted 1X and curve, the model's predictions. A pure function of the
    /// measurement and the model, live and in every diagnosis evaluation alike.
    pub(super) fn held(
        &self,
        limits: &Limits<'_>,
        cut: &Cut<'_>,
        measured: RunupResults,
    ) -> RunupResults {
        let m = self;
        let balance = balance_of(m, cut, limits.acceptance);
        let end_s = cut.one_x.last().map_or(0.0, |p| p.time_s);
        let mut peaks = Vec::new();
        let mut critical_speeds = Vec::new();
        for (sweep, pts) in sweeps(cut) {
            let measured = measured_peaks(limits.critical, cut.vibration, &pts);
            critical_speeds.extend(checks(
                m,
                limits,
                sweep,
                (&pts, &measured),
                balance.as_ref(),
                end_s,
            ));
            peaks.extend(measured.into_iter().map(|k| SweepPeak { sweep, peak: k }));
        }
        let u = balance
            .as_ref()
            .map_or(m.design_unbalance.clone(), |b| b.unbalance.clone());
        let top = measured.speed.max_speed_rpm.max(1.0);
        RunupResults {
            predicted_1x: cut
                .one_x
                .iter()
                .map(|p| m.response(&u, p.speed_rpm).norm())
                .collect(),
            peaks,
            critical_speeds,
            balance,
            prediction: RunupPrediction {
                rated_speed_rpm: m.rated_speed_rpm,
                forward_critical_speeds_rpm: m.criticals.forward_rpm.clone(),
                first_flexural_critical_rpm: m.criticals.first_flexural_rpm,
                burst_speed_rpm: m.burst_rpm,
                separation_margin_pct: m
                    .criticals
                    .first_flexural_rpm
                    .map(|f| 100.0 * f / m.rated_speed_rpm - 100.0),
                run_separation_margin_pct: m
                    .criticals
                    .first_flexural_rpm
                    .filter(|_| measured.speed.max_speed_rpm > 0.0)
                    .map(|f| 100.0 * f / top - 100.0),
            },
            campbell: m.criticals.campbell.clone(),
            acceptance: limits.acceptance.clone(),
            max_one_x_limit: limits.acceptance.max_one_x,
            predicted_curve: m
                .curve(&u, (1.1 * top).min(m.rated_speed_rpm))
                .iter()
                .map(|&(r, c)| (r, c.norm()))
                .collect(),
            ..measured
        }
    }
}

/// The case acceleration per kg m of unbalance at angle 0 in each plane of `design`, spinning
/// synchronously at `w` rad/s (`w > 0`).
fn unit_responses(
    solver: &mut crate::fem::system::HarmonicSolver<'_>,
    supported: &crate::fem::supported::SupportedRotor,
    design: &[crate::fem::response::Unbalance],
    w: f64,
    case_mass_kg: f64,
) -> Result<Vec<C64>, crate::fem::FemError> {
    let loads: Vec<[(usize, C64); 1]> = design
        .iter()
        .map(|u| [(u.node, C64::new(w * w, 0.0))])
        .collect();
    let sets: Vec<&[(usize, C64)]> = loads.iter().map(|l| l.as_slice()).collect();
    let forces = transmitted_forces(solver, supported, Fidelity::Reduced, &sets, w, w)?;
    Ok(forces.into_iter().map(|f| f / case_mass_kg).collect())
}

/// The Catmull-Rom cubic through `points` (equally spaced, at least two) at `pos` in units of
/// their spacing, clamped to their span; the ends continued linearly.
fn catmull_rom(points: &[C64], pos: f64) -> C64 {
    let last = points.len().saturating_sub(1);
    if last == 0 {
        return points.first().copied().unwrap_or_default();
    }
    let pos = pos.clamp(0.0, last as f64);
    let i = (pos.floor() as usize).min(last - 1);
    let t = pos - i as f64;
    let (p1, p2) = (points[i], points[i + 1]);
    let p0 = if i == 0 { p1 * 2.0 - p2 } else { points[i - 1] };
    let p3 = if i + 2 <= last {
        points[i + 2]
    } else {
        p2 * 2.0 - p1
    };
    let (t2, t3) = (t * t, t * t * t);
    (p1 * 2.0
        + (p2 - p0) * t
        + (p0 * 2.0 - p1 * 5.0 + p2 * 4.0 - p3) * t2
        + (p1 * 3.0 - p0 - p2 * 3.0 + p3) * t3)
        * 0.5
}

/// How a run-up's critical speeds are told from its 1X cut.
pub(super) fn critical_settings(p: &crate::config::RunupProcessing) -> CriticalSettings {
    CriticalSettings {
        min_phase_shift_deg: p.min_phase_shift_deg,
        ..Default::default()
    }
}

/// The 1X cut the results are computed from, with the model's unit responses at each of its
/// points, whether it has no phase (`vibration`: from the 1X line, no tacho), and the time
/// and speed of its top.
pub(super) struct Cut<'a> {
    pub(super) one_x: &'a [OrderPoint],
    /// The model's unit responses at each point of `one_x`, and the point as a complex
    /// amplitude.
    pub(super) units: &'a [(Vec<C64>, C64)],
    pub(super) vibration: bool,
    pub(super) max_point: Option<(f64, f64)>,
}

/// What a run-up is held to: how a critical speed is told, and the acceptance limits.
pub(super) struct Limits<'a> {
    pub(super) critical: &'a CriticalSettings,
    pub(super) acceptance: &'a AcceptanceSection,
}

/// The largest point-to-point correlation of the fit's residuals taken into its spread.
const MAX_RESIDUAL_CORRELATION: f64 = 0.99;

/// The plane unbalances fitted to the 1X cut through the model's unit responses (two planes
/// when they are told apart, else one static unbalance); `None` without phase.
pub(super) fn balance_of(
    m: &RunupModel,
    cut: &Cut<'_>,
    acceptance: &AcceptanceSection,
) -> Option<BalanceReport> {
    if cut.vibration {
        // the fit needs the 1X phase, which only the tacho gives
        return None;
    }
    let top = cut.one_x.iter().map(|p| p.speed_rpm).fold(0.0, f64::max);
    let grid_top = *m.grid_rpm.last()?;
    let planes = m.unit_response.len();
    // the unit responses were looked up as the points came
    let rows: Vec<(&[C64], C64)> = cut
        .one_x
        .iter()
        .zip(cut.units)
        .filter(|(p, _)| p.speed_rpm >= 0.1 * top && p.speed_rpm <= grid_top)
        .map(|(_, (h, x))| (h.as_slice(), *x))
        .collect();
    if rows.len() < 4 || planes == 0 {
        return None;
    }
    // complex least squares; each parameter's standard deviation from the residual variance
    // (the parameters, their standard deviations as if the residuals were independent, and
    // the factor that widens those for the residuals' correlation)
    let solve =
        |basis: &dyn Fn(&[C64], &mut [C64]), k: usize| -> Option<(Vec<C64>, Vec<f64>, f64)> {
            // one basis row, reused: this runs at every waterfall row over the whole cut
            let mut g = vec![C64::new(0.0, 0.0); k];
            let mut a = nalgebra::DMatrix::<C64>::zeros(k, k);
            let mut b = nalgebra::DVector::<C64>::zeros(k);
            for (h, x) in &rows {
                basis(h, &mut g);
                for i in 0..k {
                    for j in 0..k {
                        a[(i, j)] += g[i].conj() * g[j];
                    }
                    b[i] += g[i].conj() * x;
                }
            }
            let inv = a.try_inverse()?;
            let u = &inv * b;
            // the residuals' sum of squares and their lag-one sum, in one pass
            let (mut res, mut lag) = (0.0, 0.0);
            let mut previous: Option<C64> = None;
            for (h, x) in &rows {
                basis(h, &mut g);
                let e = x - g.iter().zip(u.iter()).map(|(p, q)| p * q).sum::<C64>();
                res += e.norm_sqr();
                if let Some(p) = previous {
                    lag += (p * e.conj()).re;
                }
                previous = Some(e);
            }
            let sigma2 = res / (rows.len() as f64 - k as f64).max(1.0);
            let std = (0..k)
                .map(|i| (sigma2 * inv[(i, i)].re.abs()).sqrt())
                .collect();
            // residuals that follow each other (the ramp's transient, the model's own error) tell
            // less than as many independent ones: the variance widened by (1 + r) / (1 - r), r the
            // residuals' correlation from one point to the next
            let r = (lag / res.max(f64::MIN_POSITIVE)).clamp(0.0, MAX_RESIDUAL_CORRELATION);
            Some((
                u.iter().copied().collect(),
                std,
                ((1.0 + r) / (1.0 - r)).sqrt(),
            ))
        };
    // (the fit, its independent-residual spread, that spread widened)
    let two =
        solve(&|h: &[C64], g: &mut [C64]| g.copy_from_slice(h), planes).map(|(u, std, widen)| {
            let wide: Vec<f64> = std.iter().map(|s| s * widen).collect();
            (u, std, wide)
        });
    // the two-plane fit whatever it tells, for a balancing: a couple needs both planes
    let (two_plane_unbalance, two_plane_std) = match (&two, planes > 1) {
        (Some((u, _, wide)), true) => (u.clone(), wide.clone()),
        _ => (Vec::new(), Vec::new()),
    };
    let identified = |u: &[C64], std: &[f64]| {
        std.iter().sum::<f64>() <= MAX_RELATIVE_STD * u.iter().map(|x| x.norm()).sum::<f64>()
    };
    // whether the planes are told apart is judged on the independent-residual spread, as tuned
    let (unbalance, std, fit) = match two {
        Some((u, std, wide)) if planes > 1 && identified(&u, &std) => (u, wide, "two planes"),
        _ => {
            // one complex scale on the design arrangement (equal amounts, in phase)
            let d = &m.design_unbalance;
            let total: f64 = d
                .iter()
                .map(|x| x.norm())
                .sum::<f64>()
                .max(f64::MIN_POSITIVE);
            let shape: Vec<C64> = d.iter().map(|x| x / total).collect();
            let (s, std, widen) = solve(
                &|h: &[C64], g: &mut [C64]| g[0] = h.iter().zip(&shape).map(|(a, b)| a * b).sum(),
                1,
            )?;
            let fit = if planes > 1 { "static" } else { "one plane" };
            // the scale's error shared in the design arrangement
            let std = shape.iter().map(|x| x.norm() * (std[0] * widen)).collect();
            (shape.iter().map(|x| x * s[0]).collect(), std, fit)
        }
    };
    let misfit_pct = |u: &[C64]| {
        let (mut res, mut tot) = (0.0, 0.0);
        for (h, x) in &rows {
            let p: C64 = h.iter().zip(u).map(|(a, b)| a * b).sum();
            res += (x - p).norm_sqr();
            tot += x.norm_sqr();
        }
        100.0 * (res / tot.max(f64::MIN_POSITIVE)).sqrt()
    };
    let fit_error_pct = misfit_pct(&unbalance);
    // the same fit when the planes were told apart: its misfit is not computed again
    let two_plane_fit_error_pct = match two_plane_unbalance == unbalance {
        true => fit_error_pct,
        false => misfit_pct(&two_plane_unbalance),
    };
    Some(BalanceReport {
        planes: unbalance
            .iter()
            .zip(&m.planes_mm)
            .map(|(u, &z)| PlaneReport {
                position_mm: z,
                amount_g_mm: u.norm() * 1e6,
                angle_deg: u.arg().to_degrees().rem_euclid(360.0),
            })
            .collect(),
        balance_grade_mm_s: m.grade_mm_s(&unbalance),
        balance_grade_std_mm_s: m
            .grade_mm_s(&std.iter().map(|&x| C64::new(x, 0.0)).collect::<Vec<_>>()),
        limit_mm_s: acceptance.max_balance_grade_mm_s,
        design_grade_mm_s: m.design_grade_mm_s,
        fit,
        fit_error_pct,
        two_plane_fit_error_pct,
        points: rows.len(),
        predicted_one_x_at_max_speed: m.response(&unbalance, m.rated_speed_rpm).norm(),
        unbalance_std: std,
        two_plane_unbalance,
        two_plane_std,
        unbalance,
    })
}

/// The predicted critical speeds of the fitted response, within the sweep's speeds, each
/// with the measured critical nearest to it (`measured`: the peaks of `points`,
/// `measured_peaks`).
pub(super) fn checks(
    m: &RunupModel,
    limits: &Limits<'_>,
    sweep: &'static str,
    (points, measured): (&[OrderPoint], &[MeasuredPeak]),
    balance: Option<&BalanceReport>,
    time_s: f64,
) -> Vec<CriticalCheck> {
    let u = balance.map_or(m.design_unbalance.clone(), |b| b.unbalance.clone());
    let top = points.iter().map(|p| p.speed_rpm).fold(0.0, f64::max);
    let bottom = points.iter().map(|p| p.speed_rpm).fold(top, f64::min);
    let predicted: Vec<MeasuredPeak> = find_peaks(
        &m.curve(&u, m.rated_speed_rpm),
        &CriticalSettings {
            smooth: 0,
            ..limits.critical.clone()
        },
    )
    .into_iter()
    .filter(|k| k.critical && k.speed_rpm <= top && k.speed_rpm >= bottom)
    .collect();
    let tol = limits.acceptance.critical_speed_tolerance_pct;
    predicted
        .iter()
        .map(|k| {
            let found = measured
                .iter()
                .filter(|q| {
                    q.critical && (q.speed_rpm - k.speed_rpm).abs() <= MATCH_SHARE * k.speed_rpm
                })
                .min_by(|a, b| {
                    (a.speed_rpm - k.speed_rpm)
                        .abs()
                        .total_cmp(&(b.speed_rpm - k.speed_rpm).abs())
                })
                .cloned();
            let error_pct = found
                .as_ref()
                .map(|q| 100.0 * (q.speed_rpm - k.speed_rpm) / k.speed_rpm);
            CriticalCheck {
                sweep,
                predicted_rpm: k.speed_rpm,
                campbell_rpm: m.campbell_near(k.speed_rpm),
                measured: found,
                error_pct,
                tolerance_pct: tol,
                passed: error_pct.is_some_and(|e| e.abs() <= tol),
                time_s,
            }
        })
        .collect()
}

/// The 1X cut's peaks (with their phase shift when the cut has phase).
pub(super) fn measured_peaks(
    critical: &CriticalSettings,
    vibration: bool,
    points: &[OrderPoint],
) -> Vec<MeasuredPeak> {
    let phase_known = !vibration;
    let pts: Vec<(f64, C64)> = points
        .iter()
        .map(|p| match phase_known {
            true => (p.speed_rpm, p.complex()),
            false => (p.speed_rpm, C64::new(p.amplitude, 0.0)),
        })
        .collect();
    find_peaks(
        &pts,
        &CriticalSettings {
            phase_known,
            ..critical.clone()
        },
    )
}

/// The run-up and coast-down parts of the 1X cut: before and after the highest speed.
pub(super) fn sweeps(cut: &Cut<'_>) -> Vec<(&'static str, Vec<OrderPoint>)> {
    let Some((t_max, _)) = cut.max_point else {
        return Vec::new();
    };
    let up: Vec<OrderPoint> = cut
        .one_x
        .iter()
        .filter(|p| p.time_s <= t_max)
        .copied()
        .collect();
    let down: Vec<OrderPoint> = cut
        .one_x
        .iter()
        .filter(|p| p.time_s > t_max)
        .copied()
        .collect();
    let mut v = vec![("run-up", up)];
    if down.len() > 10 {
        v.push(("coast-down", down));
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::embedded_named;

    /// The interpolated unit responses against solves at speeds between the solved ones, on
    /// the default rig to 70 krpm (its first two critical speeds): within 2e-4 of the peak
    /// (`SOLVED_EVERY`'s measurement gave 1.1e-4).
    #[test]
    fn interpolated_unit_responses_hold_direct_solves() {
        let (config, _) = embedded_named("etc-prototype").unwrap();
        let rig = RigModel::build(&config).unwrap();
        let model = RunupModel::for_response(&rig, 70_000.0).unwrap();
        let supported = rig.supported.as_ref().unwrap();
        let (_, design) = rig.unbalance(Arrangement::Static).unwrap();
        let case_mass = config.rig.case_mass_kg.unwrap();
        let mut solver = supported.system(Fidelity::Reduced).harmonic_solver();
        let mut worst = 0.0f64;
        let mut peak = 0.0f64;
        for i in 1..7000 {
            let rpm = 10.0 * i as f64 + 3.0;
            let direct =
                unit_responses(&mut solver, supported, &design, rpm * RPM, case_mass).unwrap();
            for (&d, h) in direct.iter().zip(model.unit_at(rpm)) {
                peak = peak.max(d.norm());
                worst = worst.max((d - h).norm());
            }
        }
        assert!(
            worst < 2e-4 * peak,
            "worst {:.2e} of the peak",
            worst / peak
        );
    }
}
