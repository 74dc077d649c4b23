//! `spinrig predict`: every prediction of the embedded model for one rig config, as one
//! serialisable report (free-free modes, Campbell diagram, critical speeds, separation margin,
//! unbalance response, burst speed, O-ring identification).

use crate::config::RigConfig;
use crate::fem::FemError;
use crate::fem::burst::RotatingDisk;
use crate::fem::campbell::{Campbell, Whirl};
use crate::fem::modes::FreeFreeModes;
use crate::fem::oring::{self, FitError};
use crate::fem::response::UnbalanceResponse;
use crate::fem::support::MaxwellWiechert;
use crate::fem::supported::{Fidelity, SupportedRotor};
use crate::rig::{Arrangement, RPM, RigModel, configured_oring_element, oring_geometry};
use serde::Serialize;

/// Frequency points of the O-ring fit over its valid band.
const ORING_FIT_POINTS: usize = 100;

#[derive(Clone, Copy, Debug, Default)]
pub struct PredictOptions {
    /// Identify the O-ring parameters from the data-driven model and use them.
    pub fit_supports: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct CriticalSpeedReport {
    pub rpm: f64,
    pub whirl: Whirl,
    pub damping_ratio: f64,
    pub mode: String,
    pub stable: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct BranchReport {
    pub mode: String,
    pub whirl: Whirl,
    /// Damped natural frequency at each speed (negative for backward whirl).
    pub freq_hz: Vec<f64>,
    pub damping_ratio: Vec<f64>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct CampbellReport {
    pub speeds_rpm: Vec<f64>,
    pub branches: Vec<BranchReport>,
}

#[derive(Clone, Debug, Serialize)]
pub struct UnbalanceCase {
    pub arrangement: Arrangement,
    pub peak_um: f64,
    pub at_rpm: f64,
    pub at_mm: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct UnbalanceReport {
    pub balance_grade_mm_s: f64,
    /// Mass eccentricity `e = G / Omega_max`.
    pub eccentricity_um: f64,
    pub total_unbalance_kg_m: f64,
    pub planes_mm: Vec<f64>,
    /// Speed range of the response (standstill to the maximum operating speed).
    pub max_rpm: f64,
    pub cases: Vec<UnbalanceCase>,
}

#[derive(Clone, Debug, Serialize)]
pub struct BurstReport {
    pub tensile_strength_mpa: f64,
    pub safety_factor: f64,
    pub burst_speed_rpm: f64,
    /// Largest von Mises stress at the maximum operating speed, if the rig has one.
    pub stress_at_max_speed_mpa: Option<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ReducedModelReport {
    pub full_dofs: usize,
    pub reduced_dofs: usize,
    pub kept_standstill_modes: usize,
    pub internal_states: usize,
    pub full_states: usize,
    pub reduced_states: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct MaxwellWiechertReport {
    pub k0_n_m: f64,
    pub k1_n_m: f64,
    pub c1_ns_m: f64,
    pub k2_n_m: f64,
    pub c2_ns_m: f64,
}

impl MaxwellWiechertReport {
    fn of(mw: &MaxwellWiechert) -> Option<Self> {
        match mw.branches.as_slice() {
            [b1, b2] => Some(Self {
                k0_n_m: mw.k0_n_m,
                k1_n_m: b1.stiffness_n_m,
                c1_ns_m: b1.damping_ns_m,
                k2_n_m: b2.stiffness_n_m,
                c2_ns_m: b2.damping_ns_m,
            }),
            _ => None,
        }
    }
}

/// O-ring identification of one support, per O-ring.
#[derive(Clone, Debug, Serialize)]
pub struct SupportFitReport {
    pub support: String,
    pub band_hz: (f64, f64),
    pub squeeze_pct: f64,
    pub configured: Option<MaxwellWiechertReport>,
    pub configured_error: FitError,
    pub fitted: Option<MaxwellWiechertReport>,
    pub fitted_error: FitError,
}

/// Everything `spinrig predict` reports.
#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    pub rig: String,
    pub supported: bool,
    pub rotor_mass_kg: f64,
    /// Free-free bending frequencies in the accelerometer's band, ascending.
    pub free_free_hz: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub burst_speed_rpm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub burst: Option<BurstReport>,
    /// The rotordynamics of a supported rotor; its keys are all present (null where there is no
    /// value) for a supported rig and absent for a free-free one.
    #[serde(flatten)]
    pub rotordynamics: Option<Rotordynamics>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub support_fit: Option<Vec<SupportFitReport>>,
}

/// Predictions of the rotor on its supports.
#[derive(Clone, Debug, Serialize)]
pub struct Rotordynamics {
    pub max_speed_rpm: f64,
    pub critical_speeds: Vec<CriticalSpeedReport>,
    /// Lowest forward bending critical in the Campbell sweep.
    pub first_flexural_critical_rpm: Option<f64>,
    /// First flexural critical over the maximum operating speed, minus 100 %.
    pub separation_margin_pct: Option<f64>,
    /// Every whirl pole has a negative real part over the whole sweep.
    pub stable: bool,
    pub unbalance_peak_um: Option<f64>,
    pub unbalance: Option<UnbalanceReport>,
    pub campbell: CampbellReport,
    pub reduced_model: ReducedModelReport,
}

/// Runs every analysis the rig's config allows on its model (`fit_supports`: on a model of
/// its own, with the O-rings fitted to the data-driven law).
pub fn predict(rig: &RigModel, options: PredictOptions) -> Result<Prediction, FemError> {
    let config = &rig.config;
    let fitted;
    let (model, support_fit) = if options.fit_supports && config.is_supported() {
        let (elements, reports) = fit_supports(config)?;
        fitted = RigModel::build_with_orings(config, &elements)?;
        (&fitted, Some(reports))
    } else {
        (rig, None)
    };
    let free = FreeFreeModes::of(&model.free_rotor())?;
    let burst = burst(config);
    let rotordynamics = match &model.supported {
        Some(sr) => Some(rotordynamics(config, model, sr)?),
        None => None,
    };
    Ok(Prediction {
        rig: config.rig.name.clone(),
        supported: config.is_supported(),
        rotor_mass_kg: model.rotor_mass_kg(),
        free_free_hz: free.elastic_freqs_below(config.analysis.free_free_max_freq_hz),
        burst_speed_rpm: burst.as_ref().map(|b| b.burst_speed_rpm),
        burst,
        rotordynamics,
        support_fit,
    })
}

/// The Campbell diagram of the config's sweep (`analysis.campbell_*`), its critical speeds
/// and the first flexural forward one: what a run-up's analysis reports beside its own.
pub struct CampbellPrediction {
    pub campbell: CampbellReport,
    pub critical_speeds: Vec<CriticalSpeedReport>,
    pub first_flexural_critical_rpm: Option<f64>,
    /// Largest real part of any pole over the sweep (negative: stable).
    pub max_real_part: f64,
}

/// The Campbell sweep and its critical speeds, for the supported rotor `sr` of `config`.
pub fn campbell(config: &RigConfig, sr: &SupportedRotor) -> Result<CampbellPrediction, FemError> {
    let a = &config.analysis;
    let top = config.campbell_max_speed_rpm() * RPM;
    let n = a.campbell_speeds;
    let speeds: Vec<f64> = (0..n).map(|i| top * i as f64 / (n - 1) as f64).collect();
    let camp = Campbell::sweep_tracked(sr, Fidelity::Reduced, &speeds, a.campbell_max_freq_hz)?;
    let crit = camp.critical_speeds(sr)?;
    let first_flexural_critical_rpm = crit
        .iter()
        .find(|c| c.whirl == Whirl::Forward && c.kind.is_flexural())
        .map(|c| c.speed_rpm());
    Ok(CampbellPrediction {
        critical_speeds: crit
            .iter()
            .map(|c| CriticalSpeedReport {
                rpm: c.speed_rpm(),
                whirl: c.whirl,
                damping_ratio: c.damping_ratio,
                mode: c.kind.to_string(),
                stable: c.stable(),
            })
            .collect(),
        first_flexural_critical_rpm,
        max_real_part: camp.max_real_part(),
        campbell: CampbellReport {
            speeds_rpm: speeds.iter().map(|s| s / RPM).collect(),
            branches: camp
                .whirl_branches(a.campbell_max_freq_hz)
                .into_iter()
                .map(|(_, b)| BranchReport {
                    mode: b.kind.to_string(),
                    whirl: b.whirl,
                    freq_hz: b.freq_hz(),
                    damping_ratio: b.damping_ratios(),
                })
                .collect(),
        },
    })
}

fn rotordynamics(
    config: &RigConfig,
    model: &RigModel,
    sr: &SupportedRotor,
) -> Result<Rotordynamics, FemError> {
    let a = &config.analysis;
    let max_rpm = config.rig.max_speed_rpm.unwrap_or(0.0);
    let CampbellPrediction {
        campbell,
        critical_speeds,
        first_flexural_critical_rpm,
        max_real_part,
    } = self::campbell(config, sr)?;
    let unbalance = match &config.unbalance {
        Some(u) => Some(unbalance(
            model,
            sr,
            u.balance_grade_mm_s,
            &u.planes_mm,
            max_rpm,
            a.unbalance_speeds,
        )?),
        None => None,
    };
    Ok(Rotordynamics {
        max_speed_rpm: max_rpm,
        critical_speeds,
        first_flexural_critical_rpm,
        separation_margin_pct: first_flexural_critical_rpm.map(|f| 100.0 * f / max_rpm - 100.0),
        stable: max_real_part < 0.0,
        unbalance_peak_um: unbalance
            .as_ref()
            .and_then(|u| u.cases.iter().map(|c| c.peak_um).reduce(f64::max)),
        unbalance,
        campbell,
        reduced_model: ReducedModelReport {
            full_dofs: sr.full.dof_count(),
            reduced_dofs: sr.reduced.dof_count(),
            kept_standstill_modes: sr.kept_modes,
            internal_states: sr.full.internal_state_count(),
            full_states: sr.full.state_dim(),
            reduced_states: sr.reduced.state_dim(),
        },
    })
}

/// Unbalance response from standstill to `max_rpm` for both arrangements (only the static one
/// with a single plane).
fn unbalance(
    model: &RigModel,
    sr: &SupportedRotor,
    grade_mm_s: f64,
    planes_mm: &[f64],
    max_rpm: f64,
    points: usize,
) -> Result<UnbalanceReport, FemError> {
    let top = max_rpm * RPM;
    let speeds: Vec<f64> = (0..points)
        .map(|i| top * i as f64 / (points - 1) as f64)
        .collect();
    let arrangements: &[Arrangement] = if planes_mm.len() < 2 {
        &[Arrangement::Static]
    } else {
        &[Arrangement::Static, Arrangement::Couple]
    };
    let mut cases = Vec::new();
    let mut total = 0.0;
    for &arrangement in arrangements {
        let Some((t, loads)) = model.unbalance(arrangement) else {
            continue;
        };
        total = t;
        let r = UnbalanceResponse::compute(sr, Fidelity::Reduced, &loads, &speeds)?;
        let (peak, k, node) = r.peak();
        cases.push(UnbalanceCase {
            arrangement,
            peak_um: peak * 1e6,
            at_rpm: speeds[k] / RPM,
            at_mm: model.rotor.node_z_m[node] * 1e3,
        });
    }
    Ok(UnbalanceReport {
        balance_grade_mm_s: grade_mm_s,
        eccentricity_um: total / model.rotor_mass_kg() * 1e6,
        total_unbalance_kg_m: total,
        planes_mm: planes_mm.to_vec(),
        max_rpm,
        cases,
    })
}

/// The burst speed of the rig's rotor, if its config gives what it needs.
pub fn burst(config: &RigConfig) -> Option<BurstReport> {
    let a = config.active_part.as_ref()?;
    let m = config.materials.get(&a.material)?;
    let strength = m.tensile_strength_pa?;
    let disk = RotatingDisk {
        inner_radius_m: 0.5e-3 * a.inner_diameter_mm,
        outer_radius_m: 0.5e-3 * a.outer_diameter_mm,
        density_kg_m3: m.density_kg_m3,
        poisson_ratio: m.poisson_ratio,
    };
    Some(BurstReport {
        tensile_strength_mpa: strength / 1e6,
        safety_factor: a.burst_safety_factor,
        burst_speed_rpm: disk.burst_speed_rad_s(strength / a.burst_safety_factor) / RPM,
        stress_at_max_speed_mpa: config
            .rig
            .max_speed_rpm
            .map(|s| disk.max_equivalent_stress_pa(s * RPM).0 / 1e6),
    })
}

/// Identifies each support's O-ring from its geometry; supports without geometry keep their
/// configured element.
fn fit_supports(
    config: &RigConfig,
) -> Result<(Vec<MaxwellWiechert>, Vec<SupportFitReport>), FemError> {
    let freqs = oring::band_freqs_hz(ORING_FIT_POINTS);
    let mut elements = Vec::new();
    let mut reports = Vec::new();
    for (i, s) in config.supports.iter().enumerate() {
        let configured = configured_oring_element(config, i);
        let Some(geom) = oring_geometry(config, i) else {
            elements.push(configured);
            continue;
        };
        let fitted = oring::identify(&geom, configured.k0_n_m, &freqs)?;
        reports.push(SupportFitReport {
            support: s.name.clone(),
            band_hz: oring::VALID_BAND_HZ,
            squeeze_pct: geom.squeeze_pct(),
            configured: MaxwellWiechertReport::of(&configured),
            configured_error: oring::fit_error(&geom, &configured, &freqs),
            fitted: MaxwellWiechertReport::of(&fitted),
            fitted_error: oring::fit_error(&geom, &fitted, &freqs),
        });
        elements.push(fitted);
    }
    Ok((elements, reports))
}
