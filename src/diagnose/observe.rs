//! What a model predicts of measured sessions: each session's observables (`gap`) held against
//! a rig config with candidate effects added, and the nuisance the model is not sure of
//! (material and machining tolerances) as a covariance of those observables. Pure numerics.
//!
//! Nuisance (one standard deviation, the same rotor in every session): Young's modulus of
//! every material (the active part's semi-structural modulus with it) 1 %, every density 1 %,
//! every diameter of the shaft, the active part and the sleeves 1 % (the 1-2 % that material
//! certificates and drawings leave), and where a sensor's mass really sits, 0.5 mm (a point
//! mass at a measurement point: the accelerometer waxed to the rotor; on the thin stub of
//! this rotor a millimetre moves the first free-free mode by about 2 %). Its effect on the
//! observables is linearised: a column of sensitivities per nuisance parameter, from one
//! model evaluation each.

use super::DiagnoseError;
use super::gap::{GapItem, hammer_gap, runup_gap};
use crate::analysis::hammer::PredictedMode;
use crate::analysis::{HammerModel, HammerResults, RunupAnalysis, RunupResults};
use crate::config::RigConfig;
use crate::dsp::modal::ModeEstimate;
use crate::effects::Effect;
use crate::rig::{Models, RigModel};
use crate::session::TestKind;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// One nuisance parameter's standard deviation, relative.
pub const NUISANCE_STD: f64 = 0.01;
/// One standard deviation of a sensor mass' position, mm.
pub const SENSOR_POSITION_STD_MM: f64 = 0.5;

/// The nuisance parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Nuisance {
    YoungsModulus,
    Density,
    Diameters,
    /// The point masses at measurement points, moved towards the shaft's middle.
    SensorPosition,
}

pub const NUISANCES: [Nuisance; 4] = [
    Nuisance::YoungsModulus,
    Nuisance::Density,
    Nuisance::Diameters,
    Nuisance::SensorPosition,
];

impl Nuisance {
    /// `config` with this parameter scaled by `1 + rel` (a sensor moved by `rel /
    /// NUISANCE_STD` standard deviations).
    pub fn apply(self, config: &mut RigConfig, rel: f64) {
        let s = 1.0 + rel;
        match self {
            Nuisance::SensorPosition => {
                let shift_mm = rel / NUISANCE_STD * SENSOR_POSITION_STD_MM;
                let length_mm = config.shaft_length_mm();
                let points: Vec<f64> = config
                    .measurement_points
                    .iter()
                    .map(|p| p.position_mm)
                    .collect();
                for m in &mut config.point_masses {
                    if points.iter().any(|p| (p - m.position_mm).abs() < 1e-6) {
                        let inward = if m.position_mm < 0.5 * length_mm {
                            1.0
                        } else {
                            -1.0
                        };
                        m.position_mm = (m.position_mm + inward * shift_mm).clamp(0.0, length_mm);
                    }
                }
            }
            Nuisance::YoungsModulus => {
                for m in config.materials.values_mut() {
                    m.youngs_modulus_pa *= s;
                }
                if let Some(e) = config
                    .active_part
                    .as_mut()
                    .and_then(|a| a.semi_structural_youngs_modulus_pa.as_mut())
                {
                    *e *= s;
                }
            }
            Nuisance::Density => {
                for m in config.materials.values_mut() {
                    m.density_kg_m3 *= s;
                }
            }
            Nuisance::Diameters => {
                for g in &mut config.shaft.segments {
                    g.outer_diameter_mm *= s;
                    g.inner_diameter_mm *= s;
                }
                if let Some(a) = config.active_part.as_mut() {
                    a.outer_diameter_mm *= s;
                    a.inner_diameter_mm *= s;
                }
                for v in &mut config.sleeves {
                    v.outer_diameter_mm *= s;
                    v.inner_diameter_mm *= s;
                }
            }
        }
    }
}

/// What a session measured.
#[derive(Clone, Debug)]
pub enum Measurement {
    Hammer {
        results: Box<HammerResults>,
        excitation_mm: f64,
        response_mm: f64,
    },
    Runup(Box<RunupResults>),
    /// Values measured elsewhere (a report, another tool): `table`.
    Table(super::table::Entry),
}

/// A measured session and the model it is held against.
#[derive(Clone, Debug)]
pub struct MeasuredSession {
    /// Where it came from (a file name).
    pub label: String,
    /// The nominal rig config (the recording's own, or the one given).
    pub config: RigConfig,
    /// Its model, when the session's analysis already built it (else the diagnosis does).
    pub nominal: Option<Arc<RigModel>>,
    pub measurement: Measurement,
}

impl MeasuredSession {
    pub fn test(&self) -> TestKind {
        match self.measurement {
            Measurement::Hammer { .. }
            | Measurement::Table(super::table::Entry::FreeFree { .. }) => TestKind::Hammer,
            Measurement::Runup(_) | Measurement::Table(super::table::Entry::Critical { .. }) => {
                TestKind::Runup
            }
        }
    }

    /// The observables held against the model `rig` (of this session's config, or of it with
    /// effects added).
    pub fn observe(&self, rig: &RigModel, scope: Scope) -> Result<Vec<GapItem>, DiagnoseError> {
        let config = &rig.config;
        match &self.measurement {
            Measurement::Hammer {
                results,
                excitation_mm,
                response_mm,
            } => {
                let a = HammerModel::new(rig, *excitation_mm, *response_mm)?;
                let band = config.processing.hammer.band_hz;
                // the model's modes a little past the band too: a measured mode near the
                // band's top stays paired while a model with an effect moves its own out
                let predicted = a.predicted_modes_to(crate::compare::PAIRING_REACH * band[1]);
                let (comparison, pairs) =
                    crate::compare::paired_in_order(&results.modes, &predicted, band);
                let damping =
                    DampingEstimate::new(&pairs, config.diagnosis.free_free_damping_ratio_prior);
                let mut r = a.hold(results, &|index| damping.of(index));
                r.comparison = comparison;
                Ok(hammer_gap(&r, band, &config.diagnosis))
            }
            Measurement::Runup(r) => Ok(runup_gap(
                &match scope {
                    Scope::All => RunupAnalysis::repredicted(rig, r)?,
                    Scope::Fitted => RunupAnalysis::repredicted_response(rig, r)?,
                },
                &config.diagnosis,
            )),
            Measurement::Table(entry) => super::table::observe(entry, rig),
        }
    }

    /// The nominal config with `effects` added (as this session's test sees them); `None`
    /// when no effect changes the model of this test (a support effect on a free rotor, the
    /// magnetic pull at standstill).
    pub fn model_with(&self, effects: &[Effect]) -> Result<Option<RigConfig>, DiagnoseError> {
        let mut c = self.config.clone();
        let mut changed = false;
        for e in effects {
            changed |= e.apply(&mut c, self.test())?;
        }
        Ok(changed.then_some(c))
    }

    /// Whether `effect` changes this session's model at all.
    pub fn acted_on_by(&self, effect: &Effect) -> bool {
        matches!(self.model_with(std::slice::from_ref(effect)), Ok(Some(_)))
    }
}

/// The observables of the sessions in `which` with `effects` added: `None` for a session
/// left out or whose model no effect changes (its nominal observables stand).
pub fn observe_with(
    sessions: &[MeasuredSession],
    effects: &[Effect],
    which: &[bool],
    scope: Scope,
) -> Result<Vec<Option<Vec<GapItem>>>, DiagnoseError> {
    let mut models = Models::default();
    sessions
        .iter()
        .zip(which)
        .map(|(s, &w)| match w {
            false => Ok(None),
            true => match s.model_with(effects)? {
                Some(config) => {
                    let rig = models.of(&config)?;
                    s.observe(&rig, scope).map(Some)
                }
                None => Ok(None),
            },
        })
        .collect()
}

/// Which observables an evaluation of a model forms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Every one (the report, the baseline).
    All,
    /// What the fit and the evidence read (`fitted`): no whirl modes are solved for the
    /// waterfall's branches, which the fit leaves out.
    Fitted,
}

/// The free-free modes' damping as a nuisance estimated from the data: each model mode paired
/// with a measured one is damped as measured, the others at the median of the measured ones,
/// every ratio held within the config's prior (`diagnosis.free_free_damping_ratio_prior`).
/// The model's `eta / 2` is an assumed value, and never a gap.
struct DampingEstimate {
    measured: Vec<(usize, f64)>,
    others: Option<f64>,
}

impl DampingEstimate {
    fn new(pairs: &[(ModeEstimate, PredictedMode)], prior: [f64; 2]) -> Self {
        let clamp = |z: f64| z.clamp(prior[0], prior[1]);
        let measured: Vec<(usize, f64)> = pairs
            .iter()
            .filter(|(m, _)| m.damping_ratio.is_finite())
            .map(|(m, p)| (p.index, clamp(m.damping_ratio)))
            .collect();
        let mut zs: Vec<f64> = measured.iter().map(|m| m.1).collect();
        zs.sort_by(f64::total_cmp);
        Self {
            others: zs.get(zs.len() / 2).copied(),
            measured,
        }
    }

    fn of(&self, index: usize) -> Option<f64> {
        self.measured
            .iter()
            .find(|m| m.0 == index)
            .map(|m| m.1)
            .or(self.others)
    }
}

/// Whether an observable enters the fit (and the evidence). The FRF band levels do not (the
/// mode frequencies and damping carry what they hold, and their level depends on the
/// windowing and the hit's spectrum as much as on the model). Nor do the waterfall branches:
/// a hump is paired with the model's nearest pole, and that pairing jumps to another pole
/// once an effect moves the poles by more than their spacing, which leaves the fit's cost
/// discontinuous (with them fitted, a 50 g end disk in the blind run made every candidate fit
/// worse than none); they are located, as measured against the model.
pub fn fitted(observable: &str) -> bool {
    !observable.starts_with("frf.") && !observable.starts_with("waterfall.")
}

/// Whether an observable counts where the gap is located: the fitted ones and the waterfall
/// branches (their measurement is sound; their pairing is what keeps them out of the fit).
pub fn located(observable: &str) -> bool {
    fitted(observable) || observable.starts_with("waterfall.")
}

/// The observables of all sessions against the nominal model, the vector of the fitted ones
/// and their covariance (measurement, model accuracy and the linearised nuisance).
#[derive(Clone, Debug)]
pub struct Baseline {
    /// Per session, every observable against the nominal model.
    pub items: Vec<Vec<GapItem>>,
    /// The fitted observables, in order: (session index, observable name).
    pub keys: Vec<(usize, String)>,
    pub measured: DVector<f64>,
    pub predicted: DVector<f64>,
    /// Covariance of `measured - predicted`.
    pub cov: DMatrix<f64>,
    /// Per nuisance parameter, its one-standard-deviation change of the predictions.
    nuisance_cols: Vec<DVector<f64>>,
    /// Per fitted key, the measurement's variance.
    measurement_var: DVector<f64>,
    /// Per fitted key, its model-form floor relative to the prediction (one sigma).
    floor_rel: DVector<f64>,
    /// Its lower Cholesky factor.
    pub chol_l: DMatrix<f64>,
    /// Per-observable standard deviation (square root of the covariance's diagonal).
    pub std: DVector<f64>,
}

/// Whitens residuals over a subset of the fitted keys with their own covariance: set up once
/// per fit, applied at every evaluation.
pub struct Whitener {
    idx: Vec<usize>,
    measured: DVector<f64>,
    chol_l: DMatrix<f64>,
    /// `ln det` of the subset's covariance.
    pub log_det: f64,
}

impl Whitener {
    /// `L^-1 (measured - predicted)` over the subset, for a prediction of every fitted key.
    pub fn whiten(&self, predicted: &DVector<f64>) -> Option<DVector<f64>> {
        let r = DVector::from_iterator(
            self.idx.len(),
            self.idx
                .iter()
                .zip(self.measured.iter())
                .map(|(&k, m)| m - predicted[k]),
        );
        self.chol_l.solve_lower_triangular(&r)
    }
}

/// `keys`' predicted values from per-session item lists; `None` if one is missing.
fn predicted_of<'a>(
    keys: &[(usize, String)],
    list_of: impl Fn(usize) -> Option<&'a [GapItem]>,
) -> Option<DVector<f64>> {
    let mut v = DVector::zeros(keys.len());
    for (k, (s, name)) in keys.iter().enumerate() {
        v[k] = list_of(*s)?
            .iter()
            .find(|i| &i.observable == name)?
            .predicted;
    }
    Some(v)
}

/// One nuisance parameter's column: the change of the fitted keys' predictions (about
/// `predicted`) when it moves by one standard deviation, on the sessions `on` selects (zero on
/// the others, and for an observable the perturbed model loses).
fn nuisance_column(
    sessions: &[MeasuredSession],
    configs: &[&RigConfig],
    keys: &[(usize, String)],
    predicted: &DVector<f64>,
    nuisance: Nuisance,
    on: impl Fn(usize) -> bool,
) -> Result<DVector<f64>, DiagnoseError> {
    let mut perturbed = Vec::with_capacity(sessions.len());
    let mut models = Models::default();
    for (i, (s, config)) in sessions.iter().zip(configs).enumerate() {
        if !on(i) {
            perturbed.push(Vec::new());
            continue;
        }
        let mut c = (*config).clone();
        nuisance.apply(&mut c, NUISANCE_STD);
        let observed = models
            .of(&c)
            .map_err(DiagnoseError::from)
            .and_then(|rig| s.observe(&rig, Scope::Fitted))
            .map_err(|e| e.of(&s.label))?;
        perturbed.push(observed);
    }
    Ok(DVector::from_iterator(
        keys.len(),
        keys.iter().enumerate().map(|(k, (s, name))| {
            perturbed[*s]
                .iter()
                .find(|i| &i.observable == name)
                .map_or(0.0, |i| i.predicted - predicted[k])
        }),
    ))
}

impl Baseline {
    /// Observes every session against its nominal model and perturbs each nuisance once.
    pub fn new(sessions: &[MeasuredSession]) -> Result<Self, DiagnoseError> {
        let mut models = Models::default();
        let items: Vec<Vec<GapItem>> = sessions
            .iter()
            .map(|s| {
                s.nominal
                    .clone()
                    .map_or_else(|| models.of(&s.config), Ok)
                    .map_err(DiagnoseError::from)
                    .and_then(|rig| s.observe(&rig, Scope::All))
                    .map_err(|e| e.of(&s.label))
            })
            .collect::<Result<_, _>>()?;
        let keys: Vec<(usize, String)> = items
            .iter()
            .enumerate()
            .flat_map(|(s, list)| {
                list.iter()
                    .filter(|i| fitted(&i.observable) && i.std.is_finite() && i.predicted != 0.0)
                    .map(move |i| (s, i.observable.clone()))
            })
            .collect();
        let find = |s: usize, name: &str| items[s].iter().find(|i| i.observable == name);
        let measured = DVector::from_iterator(
            keys.len(),
            keys.iter()
                .map(|(s, n)| find(*s, n).map_or(f64::NAN, |i| i.measured)),
        );
        let predicted = predicted_of(&keys, |s| items.get(s).map(Vec::as_slice))
            .ok_or(DiagnoseError::Internal("observables went missing"))?;
        let n = keys.len();
        let mut measurement_var = DVector::zeros(n);
        for (k, (s, name)) in keys.iter().enumerate() {
            measurement_var[k] = find(*s, name)
                .ok_or(DiagnoseError::Internal("observables went missing"))?
                .std
                .powi(2);
        }
        let floor_rel = DVector::from_iterator(
            n,
            keys.iter()
                .map(|(s, name)| super::gap::floor_rel(name, &sessions[*s].config.diagnosis)),
        );
        let configs: Vec<&RigConfig> = sessions.iter().map(|s| &s.config).collect();
        let nuisance_cols = NUISANCES
            .iter()
            .map(|&nuisance| {
                nuisance_column(sessions, &configs, &keys, &predicted, nuisance, |_| true)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut base = Self {
            items,
            keys,
            measured,
            predicted,
            cov: DMatrix::zeros(0, 0),
            nuisance_cols,
            measurement_var,
            floor_rel,
            chol_l: DMatrix::zeros(0, 0),
            std: DVector::zeros(0),
        };
        base.cov = base.covariance(&base.predicted, &base.nuisance_cols);
        base.chol_l = nalgebra::Cholesky::new(base.cov.clone())
            .ok_or_else(|| DiagnoseError::Unfit("the observables' covariance is singular".into()))?
            .l();
        base.std = DVector::from_iterator(n, (0..n).map(|k| base.chol_l.row(k).norm()));
        Ok(base)
    }

    /// The covariance of `measured - predicted` about a prediction: the measurement's
    /// variance, the model-form floor relative to the prediction, the nuisance columns.
    fn covariance(&self, predicted: &DVector<f64>, cols: &[DVector<f64>]) -> DMatrix<f64> {
        let n = self.keys.len();
        let mut cov = DMatrix::from_diagonal(&DVector::from_iterator(
            n,
            (0..n).map(|k| self.measurement_var[k] + (self.floor_rel[k] * predicted[k]).powi(2)),
        ));
        for col in cols {
            cov += col * col.transpose();
        }
        cov
    }

    /// The covariance linearised again about the model with `effects` (its prediction
    /// `predicted`): the nuisance columns of the sessions whose model the effects change are
    /// taken there, the others' kept. `None` if a perturbed model fails.
    pub fn covariance_with(
        &self,
        sessions: &[MeasuredSession],
        effects: &[Effect],
        predicted: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, usize)> {
        let models: Vec<Option<RigConfig>> = sessions
            .iter()
            .map(|s| s.model_with(effects).ok().flatten())
            .collect();
        let configs: Vec<&RigConfig> = sessions
            .iter()
            .zip(&models)
            .map(|(s, m)| m.as_ref().unwrap_or(&s.config))
            .collect();
        let changed = |s: usize| models[s].is_some();
        let mut cols = Vec::with_capacity(NUISANCES.len());
        for (&nuisance, nominal) in NUISANCES.iter().zip(&self.nuisance_cols) {
            let mut col =
                nuisance_column(sessions, &configs, &self.keys, predicted, nuisance, changed)
                    .ok()?;
            for (k, (s, _)) in self.keys.iter().enumerate() {
                if !changed(*s) {
                    col[k] = nominal[k];
                }
            }
            cols.push(col);
        }
        let evaluations = NUISANCES.len() * models.iter().filter(|m| m.is_some()).count();
        Some((self.covariance(predicted, &cols), evaluations))
    }

    /// Whitened residuals `L^-1 (measured - predicted)` of a prediction of the fitted keys.
    pub fn whitened(&self, predicted: &DVector<f64>) -> Option<DVector<f64>> {
        let r = &self.measured - predicted;
        self.chol_l.solve_lower_triangular(&r)
    }

    /// The whitener of the keys in `mask` (`None`: their covariance is singular).
    pub fn whitener(&self, mask: &[bool]) -> Option<Whitener> {
        self.whitener_of(&self.cov, mask)
    }

    /// The whitener of the keys in `mask` with covariance `cov` (of every fitted key).
    pub fn whitener_of(&self, cov: &DMatrix<f64>, mask: &[bool]) -> Option<Whitener> {
        let idx: Vec<usize> = (0..self.keys.len()).filter(|&k| mask[k]).collect();
        let n = idx.len();
        let sub = DMatrix::from_fn(n, n, |a, b| cov[(idx[a], idx[b])]);
        let chol_l = nalgebra::Cholesky::new(sub)?.l();
        let log_det = 2.0 * chol_l.diagonal().iter().map(|d| d.ln()).sum::<f64>();
        Some(Whitener {
            measured: DVector::from_iterator(n, idx.iter().map(|&k| self.measured[k])),
            idx,
            chol_l,
            log_det,
        })
    }

    /// The fitted keys beyond 3 sigma of the nominal model.
    pub fn significant(&self) -> Vec<bool> {
        (0..self.keys.len())
            .map(|k| {
                ((self.measured[k] - self.predicted[k]) / self.std[k]).abs()
                    > super::gap::SIGNIFICANT_SIGMAS
            })
            .collect()
    }

    /// The fitted keys' prediction with some sessions' observables changed (`observe_with`);
    /// `None` if a changed session lost one.
    pub fn predicted_with(&self, changed: &[Option<Vec<GapItem>>]) -> Option<DVector<f64>> {
        predicted_of(&self.keys, |s| match changed.get(s) {
            Some(Some(list)) => Some(list.as_slice()),
            _ => self.items.get(s).map(Vec::as_slice),
        })
    }

    /// Every session's observables with some changed (`observe_with`).
    pub fn items_with(&self, changed: Vec<Option<Vec<GapItem>>>) -> Vec<Vec<GapItem>> {
        self.items
            .iter()
            .zip(changed.into_iter().chain(std::iter::repeat(None)))
            .map(|(nominal, c)| c.unwrap_or_else(|| nominal.clone()))
            .collect()
    }
}

impl MeasuredSession {
    /// The session a replayed and analysed recording holds, against the config it was
    /// analysed with.
    pub fn from_replay(
        report: &crate::replay::ReplayReport,
        label: &str,
    ) -> Result<Self, DiagnoseError> {
        let unfit = DiagnoseError::Unfit;
        let config = report
            .analysis_config
            .as_deref()
            .cloned()
            .ok_or_else(|| unfit("not analysed (no rig config)".into()))?;
        use crate::pipeline::SessionResults;
        let measurement = match &report.analysis {
            Some(SessionResults::Hammer(h)) => {
                let (excitation_mm, response_mm) = report
                    .contract
                    .as_ref()
                    .and_then(|s| s.points().ok().flatten())
                    .ok_or_else(|| {
                        unfit("the hammer session names no excitation and response points".into())
                    })?;
                if h.modes.is_empty() {
                    return Err(unfit(match &h.modes_limit {
                        Some(limit) => format!("the hammer test identified no mode: {limit}"),
                        None => "the hammer test identified no mode in its band".into(),
                    }));
                }
                Measurement::Hammer {
                    results: h.clone(),
                    excitation_mm,
                    response_mm,
                }
            }
            Some(SessionResults::Runup(r)) => {
                if r.order_1x.len() < 8 {
                    return Err(unfit(format!(
                        "the run-up has no 1X cut to speak of ({} points)",
                        r.order_1x.len()
                    )));
                }
                Measurement::Runup(r.clone())
            }
            None => {
                return Err(unfit(format!(
                    "the session's test is '{}'; diagnose reads hammer tests and run-ups",
                    report
                        .session
                        .get("test")
                        .map_or("not recorded", |s| s.as_str())
                )));
            }
        };
        Ok(Self {
            label: label.to_string(),
            config,
            nominal: report.analysis_model.clone(),
            measurement,
        })
    }
}
