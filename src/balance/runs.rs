//! `spinrig balance`: reads the run-ups of one rotor (a reference, and a trial run per plane
//! when the influence coefficients are to be measured), checks that they belong together,
//! and gives each method's plane unbalances and corrections, with the measured coefficients
//! held against the model's.

use super::influence::{self, Rising, TrialEffect, TrialRun};
use super::{BalanceError, C64, GradeBasis, MethodResult, PlaneEstimate, PlaneMass};
use crate::analysis::RunupResults;
use crate::analysis::runup::RunupModel;
use crate::config::{DEFAULT_BALANCING_FROM_RPM, RigConfig};
use crate::pipeline::GivenConfig;
use crate::replay::{ReplayReport, replay_analysed};
use std::path::{Path, PathBuf};

/// Metadata key of a recording's trial mass (`PLANE:MASS_MG@ANGLE_DEG[/RADIUS_MM]`).
pub const TRIAL_MASS_KEY: &str = "trial_mass";
/// Metadata key naming the rotor (a serial number): runs that both name one must agree.
pub const ROTOR_KEY: &str = "rotor_id";

/// A trial mass as given: plane (1-based), mass, angle, and the radius when not the config's.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TrialMassArg {
    pub plane: usize,
    pub mass_mg: f64,
    pub angle_deg: f64,
    pub radius_mm: Option<f64>,
}

impl std::str::FromStr for TrialMassArg {
    type Err = String;
    /// `PLANE:MASS_MG@ANGLE_DEG[/RADIUS_MM]`, e.g. `2:50@90` or `1:40@0/14`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = |why: &str| {
            format!(
                "trial mass '{s}': {why} (expected PLANE:MASS_MG@ANGLE_DEG[/RADIUS_MM], e.g. 2:50@90)"
            )
        };
        let (plane, rest) = s
            .split_once(':')
            .ok_or_else(|| bad("no ':' after the plane"))?;
        let (mass, rest) = rest
            .split_once('@')
            .ok_or_else(|| bad("no '@' before the angle"))?;
        let (angle, radius) = match rest.split_once('/') {
            Some((a, r)) => (a, Some(r)),
            None => (rest, None),
        };
        let number = |x: &str, what: &str| -> Result<f64, String> {
            x.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(&format!("{what} '{x}' is not a number")))
        };
        let plane: usize = plane
            .trim()
            .parse()
            .ok()
            .filter(|&p| p >= 1)
            .ok_or_else(|| bad("the plane is a number from 1"))?;
        let mass_mg = number(mass, "the mass")?;
        if mass_mg <= 0.0 {
            return Err(bad("the mass must be positive"));
        }
        let radius_mm = radius.map(|r| number(r, "the radius")).transpose()?;
        if radius_mm.is_some_and(|r| r <= 0.0) {
            return Err(bad("the radius must be positive"));
        }
        Ok(Self {
            plane,
            mass_mg,
            angle_deg: number(angle, "the angle")?,
            radius_mm,
        })
    }
}

impl std::fmt::Display for TrialMassArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}@{}", self.plane, self.mass_mg, self.angle_deg)?;
        if let Some(r) = self.radius_mm {
            write!(f, "/{r}")?;
        }
        Ok(())
    }
}

/// What to balance from.
#[derive(Clone, Debug, Default)]
pub struct BalanceOptions {
    /// The reference run-up first, then one trial run per plane.
    pub runs: Vec<PathBuf>,
    /// The trial masses of the trial runs, in their order (else each run's metadata).
    pub trial_masses: Vec<TrialMassArg>,
    pub config: GivenConfig,
}

/// A trial run as used.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrialInfo {
    pub file: String,
    pub plane: usize,
    pub mass_mg: f64,
    pub angle_deg: f64,
    pub radius_mm: f64,
    /// `"command line"` or `"session metadata"`.
    pub from: &'static str,
}

/// The influence-coefficient result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct InfluenceResult {
    #[serde(flatten)]
    pub result: MethodResult,
    pub band_rpm: [f64; 2],
    pub speeds: usize,
    pub reduced_chi2: f64,
    pub trial_effects: Vec<TrialEffect>,
}

/// A plane's measured coefficient against the model's at one speed.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CoefficientPoint {
    pub speed_rpm: f64,
    pub magnitude_ratio: f64,
    pub phase_difference_deg: f64,
}

/// A plane's measured influence coefficients against the model's over the band.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CoefficientMismatch {
    pub plane: usize,
    /// Medians over the band of measured / model magnitude, and of the phase difference.
    pub median_magnitude_ratio: f64,
    pub median_phase_difference_deg: f64,
    /// Root mean square over the band of `|measured / model - 1|`: 0 where the model holds.
    pub rms_relative_difference: f64,
    /// The largest `|measured / model - 1|` over the band, and its speed.
    pub max_relative_difference: f64,
    pub max_relative_difference_rpm: f64,
    /// Every 2 000 rpm or so of the band.
    pub points: Vec<CoefficientPoint>,
}

/// What `spinrig balance` gives.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BalanceOutcome {
    pub rig: String,
    pub reference: String,
    pub trials: Vec<TrialInfo>,
    /// From the reference run alone, through the model's response per unit unbalance.
    pub model: Option<MethodResult>,
    /// Why the model-based method gave nothing, when it did not.
    pub model_error: Option<String>,
    /// The model-based fit's residuals over the reference's 1X noise variance, per degree of
    /// freedom (about 1 where the model holds the run to its noise).
    pub model_reduced_chi2: Option<f64>,
    pub influence_coefficients: Option<InfluenceResult>,
    /// The measured coefficients against the model's (a mismatch is a sim-to-real gap).
    pub coefficients_against_model: Vec<CoefficientMismatch>,
    pub warnings: Vec<String>,
}

/// A run read and analysed.
struct Run {
    file: String,
    report: ReplayReport,
    results: RunupResults,
    config: RigConfig,
}

fn read_run(path: &Path, given: &GivenConfig) -> Result<Run, BalanceError> {
    let file = path.display().to_string();
    let run_err = |message: String| BalanceError::Run {
        file: file.clone(),
        message,
    };
    let mut report = replay_analysed(path, given)?;
    let results = match report.analysis.take() {
        Some(crate::pipeline::SessionResults::Runup(r)) => *r,
        _ => {
            return Err(run_err(
                "is not a run-up: a hammer test cannot be balanced from".into(),
            ));
        }
    };
    if results.one_x_source != "tacho" {
        return Err(run_err(
            "has no tacho phase (its 1X came from the vibration alone): balancing needs the 1X phase".into(),
        ));
    }
    let config = report
        .analysis_config
        .as_deref()
        .cloned()
        .ok_or_else(|| run_err("was analysed without a config".into()))?;
    Ok(Run {
        file,
        report,
        results,
        config,
    })
}

/// Whether two configs define the same rotor: runs of one rotor agree on it.
fn same_rotor(a: &RigConfig, b: &RigConfig) -> bool {
    let planes = |c: &RigConfig| c.unbalance.as_ref().map(|u| u.planes_mm.clone());
    a.shaft == b.shaft
        && a.active_part == b.active_part
        && a.point_masses == b.point_masses
        && a.sleeves == b.sleeves
        && a.materials == b.materials
        && planes(a) == planes(b)
}

fn points(r: &RunupResults) -> Vec<(f64, C64)> {
    r.order_1x
        .iter()
        .map(|p| (p.speed_rpm, p.complex()))
        .collect()
}

/// Balances the rotor of `options.runs`.
pub fn balance(options: &BalanceOptions) -> Result<BalanceOutcome, BalanceError> {
    let Some((first, rest)) = options.runs.split_first() else {
        return Err(BalanceError::Input("no run-up to balance from".into()));
    };
    if !options.trial_masses.is_empty() && options.trial_masses.len() != rest.len() {
        return Err(BalanceError::Input(format!(
            "{} --trial-mass for {} trial run(s): give one per trial run, in their order",
            options.trial_masses.len(),
            rest.len()
        )));
    }
    let reference = read_run(first, &options.config)?;
    let trials: Vec<Run> = rest
        .iter()
        .map(|p| read_run(p, &options.config))
        .collect::<Result<_, _>>()?;
    let cfg = &reference.config;
    let spec = cfg.balancing.clone().ok_or_else(|| {
        BalanceError::Config(format!(
            "rig '{}': the config has no [balancing] section (correction, radius_mm, target_grade_mm_s)",
            cfg.rig.name
        ))
    })?;
    let positions_mm = cfg
        .unbalance
        .as_ref()
        .map(|u| u.planes_mm.clone())
        .unwrap_or_default();
    let planes = positions_mm.len();
    // every run reaches the band: below it a run-up's 1X is noise to either method
    let band_low = spec.band_rpm.map_or(DEFAULT_BALANCING_FROM_RPM, |b| b[0]);
    for r in std::iter::once(&reference).chain(&trials) {
        let top = r
            .results
            .order_1x
            .iter()
            .map(|p| p.speed_rpm)
            .fold(0.0, f64::max);
        if top <= band_low {
            return Err(BalanceError::Run {
                file: r.file.clone(),
                message: format!(
                    "does not reach the balancing band: its top speed is {top:.0} rpm, the band starts at {band_low:.0} rpm (balancing.band_rpm)"
                ),
            });
        }
    }
    // runs of one rotor: the same rig, the same rotor, the same rotor id where both give one
    let rotor_id = reference.report.session.get(ROTOR_KEY);
    for t in &trials {
        let err = |message: String| BalanceError::Run {
            file: t.file.clone(),
            message,
        };
        if t.config.rig.name != cfg.rig.name {
            return Err(err(format!(
                "is a run of rig '{}', the reference {} of rig '{}'",
                t.config.rig.name, reference.file, cfg.rig.name
            )));
        }
        if !same_rotor(&t.config, cfg) {
            return Err(err(format!(
                "its config's rotor (shaft, active part, masses, materials or planes) differs from the reference {}'s: another rotor",
                reference.file
            )));
        }
        if let (Some(a), Some(b)) = (rotor_id, t.report.session.get(ROTOR_KEY))
            && a != b
        {
            return Err(err(format!(
                "is of rotor '{b}' ({ROTOR_KEY}), the reference {} of rotor '{a}'",
                reference.file
            )));
        }
    }
    let rig = reference.report.analysis_model.clone().ok_or_else(|| {
        BalanceError::Config(format!("{}: analysed without a model", reference.file))
    })?;
    let basis = GradeBasis {
        rotor_mass_kg: rig.rotor_mass_kg(),
        max_speed_rad_s: cfg.rig.max_speed_rpm.ok_or_else(|| {
            BalanceError::Config(format!(
                "rig '{}': rig.max_speed_rpm is needed for the balance grade",
                cfg.rig.name
            ))
        })? * std::f64::consts::PI
            / 30.0,
    };
    let mut warnings = Vec::new();
    let rising = Rising::new(&points(&reference.results));
    // the model's response per unit unbalance, for the misfit and the coefficients
    let response = RunupModel::for_response(&rig, 1.1 * rising.top_rpm()).ok();
    // the model-based method, from the reference alone
    let mut model_reduced_chi2 = None;
    let (model, model_error) = match reference.results.balance.as_ref() {
        Some(b) if b.for_correction().0.len() == planes => {
            let (unbalance, std) = b.for_correction();
            let estimates: Vec<PlaneEstimate> = unbalance
                .iter()
                .zip(std)
                .map(|(&u, &s)| PlaneEstimate::new(u, s))
                .collect();
            // the misfit against the 1X's own noise: a small unbalance leaves a 1X that is
            // mostly noise, which the model need not explain
            let chi2 = response
                .as_ref()
                .and_then(|m| model_chi2(m, &rising, unbalance));
            model_reduced_chi2 = chi2;
            if let Some(c) = chi2
                && c > MAX_MODEL_CHI2
            {
                warnings.push(format!(
                    "the model does not hold the reference run-up: its two-plane fit misses the 1X by {:.0} % ({c:.0} times the 1X's noise variance): the model-based correction is not to be trusted; balance by influence coefficients (trial runs), and `spinrig diagnose` the gap",
                    b.correction_fit_error_pct()
                ));
            }
            if b.fit != "two planes" {
                warnings.push(
                    "the reference run-up hardly tells the two planes apart: the model-based corrections are uncertain (their spread says how much)".into(),
                );
            }
            (
                Some(super::corrections(
                    "model",
                    &estimates,
                    &positions_mm,
                    &spec,
                    basis,
                )?),
                None,
            )
        }
        _ => (
            None,
            Some(format!(
                "{}: the run-up gave no balance fit (too few 1X points with phase)",
                reference.file
            )),
        ),
    };
    // the influence coefficients, when trial runs are given
    let mut infos = Vec::new();
    let mut influence_result = None;
    let mut mismatch = Vec::new();
    if !trials.is_empty() {
        let mut by_plane: Vec<Option<TrialRun>> = vec![None; planes];
        for (i, t) in trials.iter().enumerate() {
            let err = |message: String| BalanceError::Run {
                file: t.file.clone(),
                message,
            };
            let (arg, from) = match options.trial_masses.get(i) {
                Some(a) => (*a, "command line"),
                None => match t.report.session.get(TRIAL_MASS_KEY) {
                    Some(text) => (
                        text.parse::<TrialMassArg>()
                            .map_err(|e| err(format!("session metadata {TRIAL_MASS_KEY}: {e}")))?,
                        "session metadata",
                    ),
                    None => {
                        return Err(err(format!(
                            "a trial run without a trial mass: give it with --trial-mass PLANE:MASS_MG@ANGLE_DEG, or record it in the session metadata ({TRIAL_MASS_KEY})"
                        )));
                    }
                },
            };
            if arg.plane > planes {
                return Err(err(format!(
                    "trial mass {arg}: plane {} of {planes}",
                    arg.plane
                )));
            }
            let p = arg.plane - 1;
            if by_plane[p].is_some() {
                return Err(err(format!(
                    "a second trial run for plane {}: give one trial run per plane",
                    arg.plane
                )));
            }
            let radius_mm = arg.radius_mm.unwrap_or(spec.radius_mm[p]);
            let mass = PlaneMass {
                plane: p,
                mass_kg: arg.mass_mg * 1e-6,
                radius_m: radius_mm * 1e-3,
                angle_rad: arg.angle_deg.to_radians(),
                removed: false,
            };
            by_plane[p] = Some(TrialRun {
                run: Rising::new(&points(&t.results)),
                trial_kg_m: mass.unbalance_kg_m(),
            });
            infos.push(TrialInfo {
                file: t.file.clone(),
                plane: arg.plane,
                mass_mg: arg.mass_mg,
                angle_deg: arg.angle_deg,
                radius_mm,
                from,
            });
        }
        let missing: Vec<String> = by_plane
            .iter()
            .enumerate()
            .filter(|(_, t)| t.is_none())
            .map(|(p, _)| (p + 1).to_string())
            .collect();
        if !missing.is_empty() {
            return Err(BalanceError::Input(format!(
                "no trial run for plane(s) {}: the influence coefficients need one trial run per plane",
                missing.join(", ")
            )));
        }
        let runs: Vec<TrialRun> = by_plane.into_iter().flatten().collect();
        let top = cfg.rig.max_speed_rpm.unwrap_or(f64::INFINITY);
        let band = spec.band_rpm.unwrap_or([DEFAULT_BALANCING_FROM_RPM, top]);
        // the trial runs sorted by plane: their names in that order
        let mut plane_names = vec![String::new(); planes];
        for i in &infos {
            plane_names[i.plane - 1] = i.file.clone();
        }
        let name = |i: usize| match i {
            0 => reference.file.clone(),
            i => plane_names[i - 1].clone(),
        };
        let fit = influence::fit(&rising, &runs, band, spec.step_rpm, &name)?;
        for e in &fit.effects {
            if !e.enough {
                warnings.push(format!(
                    "the trial mass on plane {} ({}) moved the 1X too little to calibrate well: by {:.0} % in amplitude and {:.0} deg in phase (medians; the usual rule asks 30 % or 30 deg)",
                    e.plane,
                    plane_names[e.plane - 1],
                    100.0 * e.median_amplitude_change,
                    e.median_phase_change_deg
                ));
            }
        }
        let result = super::corrections(
            "influence_coefficients",
            &fit.planes,
            &positions_mm,
            &spec,
            basis,
        )?;
        // the measured coefficients against the model's
        if let Some(m) = &response {
            mismatch = against_model(m, &fit.coefficients, planes);
        }
        for c in &mismatch {
            if c.rms_relative_difference > MAX_COEFFICIENT_MISMATCH {
                warnings.push(format!(
                    "plane {}: the model's influence coefficients differ from the measured ones by {:.0} % rms over the band ({:.0} % at {:.0} rpm): a sim-to-real gap; the influence coefficients' correction does not depend on the model",
                    c.plane,
                    100.0 * c.rms_relative_difference,
                    100.0 * c.max_relative_difference,
                    c.max_relative_difference_rpm
                ));
            }
        }
        influence_result = Some(InfluenceResult {
            result,
            band_rpm: fit.band_rpm,
            speeds: fit.coefficients.len(),
            reduced_chi2: fit.reduced_chi2,
            trial_effects: fit.effects,
        });
    }
    Ok(BalanceOutcome {
        rig: cfg.rig.name.clone(),
        reference: reference.file.clone(),
        trials: infos,
        model,
        model_error,
        model_reduced_chi2,
        influence_coefficients: influence_result,
        coefficients_against_model: mismatch,
        warnings,
    })
}

/// A model-based fit whose residuals are this many times the 1X's noise variance (on
/// average over the run) is not trusted.
const MAX_MODEL_CHI2: f64 = 25.0;
/// Measured coefficients further than this (rms of `|measured / model - 1|`) from the
/// model's are a gap worth a warning (noise alone gives about 0.07 on the simulated rig).
const MAX_COEFFICIENT_MISMATCH: f64 = 0.2;

/// The reduced chi-square of the model's 1X for plane unbalances `u` against the run's 1X
/// and its noise, over the run's rising part.
fn model_chi2(model: &RunupModel, run: &Rising, u: &[C64]) -> Option<f64> {
    let (mut chi2, mut n) = (0.0, 0usize);
    for ((&rpm, &x), &v) in run.speed_rpm.iter().zip(&run.one_x).zip(&run.noise_var) {
        if !(v.is_finite() && v > 0.0) {
            continue;
        }
        let p: C64 = model.unit_at(rpm).iter().zip(u).map(|(h, u)| h * u).sum();
        chi2 += (x - p).norm_sqr() / v;
        n += 1;
    }
    (n > u.len()).then(|| chi2 / (n - u.len()) as f64)
}

/// Spacing of the coefficient points reported.
const MISMATCH_STEP_RPM: f64 = 2000.0;

fn against_model(
    model: &RunupModel,
    measured: &[influence::Coefficients],
    planes: usize,
) -> Vec<CoefficientMismatch> {
    (0..planes)
        .map(|p| {
            let mut ratios = Vec::new();
            let mut phases = Vec::new();
            let mut points = Vec::new();
            let mut next = 0.0;
            let (mut sum2, mut count, mut worst, mut worst_rpm) = (0.0, 0usize, 0.0f64, f64::NAN);
            for c in measured {
                let h = model.unit_at(c.speed_rpm);
                let Some(&hm) = h.get(p) else { continue };
                if hm.norm() == 0.0 {
                    continue;
                }
                let q = c.per_plane[p] / hm;
                let d = (q - 1.0).norm();
                sum2 += d * d;
                count += 1;
                if d > worst {
                    (worst, worst_rpm) = (d, c.speed_rpm);
                }
                ratios.push(q.norm());
                phases.push(q.arg().to_degrees());
                if c.speed_rpm >= next {
                    points.push(CoefficientPoint {
                        speed_rpm: c.speed_rpm,
                        magnitude_ratio: q.norm(),
                        phase_difference_deg: q.arg().to_degrees(),
                    });
                    next = c.speed_rpm + MISMATCH_STEP_RPM;
                }
            }
            CoefficientMismatch {
                plane: p + 1,
                median_magnitude_ratio: crate::dsp::median(&mut ratios).unwrap_or(f64::NAN),
                median_phase_difference_deg: crate::dsp::median(&mut phases).unwrap_or(f64::NAN),
                rms_relative_difference: (sum2 / count.max(1) as f64).sqrt(),
                max_relative_difference: worst,
                max_relative_difference_rpm: worst_rpm,
                points,
            }
        })
        .collect()
}

/// A mass to put on the simulated rotor (`simulator.runup.masses`): a trial mass, or a
/// correction taken from `spinrig balance --json`.
#[derive(Clone, Debug, PartialEq)]
pub struct MassOnRotor {
    pub plane: usize,
    pub mass_mg: f64,
    pub angle_deg: f64,
    pub radius_mm: Option<f64>,
    pub removed: bool,
    pub trial: bool,
}

impl MassOnRotor {
    pub fn trial(t: &TrialMassArg) -> Self {
        Self {
            plane: t.plane,
            mass_mg: t.mass_mg,
            angle_deg: t.angle_deg,
            radius_mm: t.radius_mm,
            removed: false,
            trial: true,
        }
    }
}

/// The corrections of a `spinrig balance --json` output: by `method` (`model` or
/// `influence_coefficients`; default the latter when there, else the former).
pub fn correction_masses(json: &str, method: Option<&str>) -> Result<Vec<MassOnRotor>, String> {
    let v: serde_json::Value =
        serde_json::from_str(json).map_err(|e| format!("not a balance JSON output: {e}"))?;
    let key = match method {
        Some(m @ ("model" | "influence_coefficients")) => m,
        Some(other) => {
            return Err(format!(
                "--correct-by {other}: expected model or influence_coefficients"
            ));
        }
        None if v["influence_coefficients"].is_object() => "influence_coefficients",
        None => "model",
    };
    let planes = v[key]["planes"]
        .as_array()
        .ok_or_else(|| format!("it has no {key}.planes: that method gave no result"))?;
    planes
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let number = |field: &str| {
                p[field]
                    .as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("{key}.planes[{i}].{field} is not a number"))
            };
            Ok(MassOnRotor {
                plane: p["plane"]
                    .as_u64()
                    .and_then(|x| usize::try_from(x).ok())
                    .ok_or_else(|| format!("{key}.planes[{i}].plane is not a plane number"))?,
                mass_mg: number("correction_mass_mg")?,
                angle_deg: number("correction_angle_deg")?,
                radius_mm: Some(number("correction_radius_mm")?),
                removed: match p["correction"].as_str() {
                    Some("remove") => true,
                    Some("add") => false,
                    _ => {
                        return Err(format!(
                            "{key}.planes[{i}].correction is neither remove nor add"
                        ));
                    }
                },
                trial: false,
            })
        })
        .collect()
}

/// The `--set` override that puts `masses` on the simulated rotor.
pub fn masses_override(masses: &[MassOnRotor]) -> String {
    let items: Vec<String> = masses
        .iter()
        .map(|m| {
            let mut s = format!(
                "{{plane={},mass_mg={:?},angle_deg={:?},removed={},trial={}",
                m.plane, m.mass_mg, m.angle_deg, m.removed, m.trial
            );
            if let Some(r) = m.radius_mm {
                s += &format!(",radius_mm={r:?}");
            }
            s + "}"
        })
        .collect();
    format!("simulator.runup.masses=[{}]", items.join(","))
}
