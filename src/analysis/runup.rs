//! Spin-up analysis: speed (tacho, or the response's 1X line when the tacho is missing), the
//! waterfall map and the 1X/2X order cuts of the response channel, the measured critical
//! speeds held against the same quantity predicted by the embedded model, the residual
//! unbalance fitted from the 1X cut, and the alarms; fed block by block, the same live and
//! offline, publishing results as it goes.
//!
//! The prediction of "the same quantity": the 1X case acceleration (mount force over the case
//! mass) per unit unbalance in each configured plane, from the supported model. The response is
//! linear in unbalance, so the measured 1X cut is fitted by complex least squares to these unit
//! responses (one static unbalance until the data tell the two planes apart), which gives the residual unbalance and balance grade, and the predicted
//! 1X curve whose peaks are the predicted critical speeds. The Campbell crossings are reported
//! beside them.

use super::ResultMessage;
use crate::config::{AcceptanceSection, RigConfig};
use crate::dsp::critical::{CriticalSettings, MeasuredPeak, find_peaks};
use crate::dsp::orders::{OrderPoint, OrderSettings, OrderTracker};
use crate::dsp::speed::SpeedMonitor;
use crate::dsp::tacho::{SpeedEstimate, SpeedSource, TachoEdge, TachoEvent};
use crate::dsp::waterfall::{
    Waterfall, WaterfallBranch, WaterfallRow, WaterfallSettings, WaterfallStep, row_peaks,
};
use crate::fem::eigen::C64;
use crate::fem::response::transmitted_forces;
use crate::fem::supported::Fidelity;
use crate::predict::{CampbellReport, PredictOptions};
use crate::proto as pb;
use crate::rig::{Arrangement, RPM, RigModel};
use crate::signal::ChannelRole;
use std::collections::BTreeMap;

const GRID_STEP_RPM: f64 = 200.0;
/// An alarm raised over its limit clears below this share of it.
const ALARM_CLEAR: f64 = 0.9;
/// Speed estimates published at most this often (data time).
const SPEED_PUBLISH_S: f64 = 0.01;
/// Speed trace kept for the report: one estimate per this much data time.
const TRACE_STEP_S: f64 = 0.1;
/// Waterfall rows kept for the report and the plots (the oldest are dropped beyond).
const MAX_ROWS: usize = 4000;
/// Order points kept per order and channel; past it every other point is dropped, so a
/// daemon left at speed for hours stays bounded (65 536 points are 18 min at 60 krpm in
/// 16-revolution blocks; the cut keeps its whole speed range at half the density).
const MAX_ORDER_POINTS: usize = 1 << 16;

/// Keeps every other element of `v` once it holds more than `cap`.
fn thin<T>(v: &mut Vec<T>, cap: usize) -> bool {
    if v.len() <= cap {
        return false;
    }
    let mut i = 0;
    v.retain(|_| {
        i += 1;
        i % 2 == 1
    });
    true
}

/// Which new points a bounded series keeps: all at first, every other one after the series
/// was thinned once, every fourth after twice..., so the kept points stay evenly spaced.
#[derive(Clone, Copy, Debug)]
struct Stride {
    every: u64,
    seen: u64,
}

impl Default for Stride {
    fn default() -> Self {
        Self { every: 1, seen: 0 }
    }
}

impl Stride {
    fn keep(&mut self) -> bool {
        let keep = self.seen.is_multiple_of(self.every);
        self.seen += 1;
        keep
    }

    /// Pushes `x` to `v` if it is kept, and thins `v` past `cap`; true when it thinned.
    fn push<T>(&mut self, v: &mut Vec<T>, x: T, cap: usize) -> bool {
        if !self.keep() {
            return false;
        }
        v.push(x);
        let thinned = thin(v, cap);
        if thinned {
            self.every *= 2;
        }
        thinned
    }
}
/// A measured critical is matched to a predicted one within this share of its speed.
const MATCH_SHARE: f64 = 0.15;
/// The two planes are told apart when the sum of their unbalances' standard deviations is at
/// most this share of their sum; otherwise one static unbalance is fitted.
const MAX_RELATIVE_STD: f64 = 0.1;

/// What the model predicts for the run-up, computed once at set-up.
pub struct RunupModel {
    grid_rpm: Vec<f64>,
    /// Case acceleration (response units) per kg m of unbalance at angle 0, per plane, per speed.
    unit_response: Vec<Vec<C64>>,
    planes_mm: Vec<f64>,
    rotor_mass_kg: f64,
    rated_speed_rpm: f64,
    forward_criticals_rpm: Vec<f64>,
    first_flexural_rpm: Option<f64>,
    burst_rpm: Option<f64>,
    campbell: CampbellReport,
    design_unbalance: Vec<C64>,
    design_grade_mm_s: f64,
    /// The natural frequencies (whirl modes, Hz) at the speeds asked for (`for_response`).
    natural_hz: Vec<(f64, Vec<f64>)>,
}

/// Damping ratio above which a pole is no whirl mode the waterfall could show (the O-rings'
/// relaxation poles are overdamped).
const MAX_WHIRL_DAMPING: f64 = 0.3;

impl RunupModel {
    pub fn new(config: &RigConfig) -> Result<Self, String> {
        Self::build(config, None, &[])
    }

    /// The model for holding a measured run-up against (`diagnose`): the unbalance response
    /// only, on a grid to `top_rpm` (a tenth above the measured top speed is enough); no
    /// Campbell diagram, burst or critical-speed prediction (half a second, and the diagnosis
    /// evaluates many models).
    pub fn for_response(config: &RigConfig, top_rpm: f64) -> Result<Self, String> {
        Self::build(config, Some(top_rpm), &[])
    }

    /// `for_response` with the natural frequencies of the whirl modes at `natural_at_rpm` (the
    /// speeds of the branches seen in a waterfall).
    pub fn for_response_and_branches(
        config: &RigConfig,
        top_rpm: f64,
        natural_at_rpm: &[f64],
    ) -> Result<Self, String> {
        Self::build(config, Some(top_rpm), natural_at_rpm)
    }

    fn build(
        config: &RigConfig,
        response_only_to_rpm: Option<f64>,
        natural_at_rpm: &[f64],
    ) -> Result<Self, String> {
        let rig = &config.rig.name;
        let case_mass = config.rig.case_mass_kg.ok_or_else(|| {
            format!("rig '{rig}': rig.case_mass_kg is needed to predict the case response")
        })?;
        let rated = config
            .rig
            .max_speed_rpm
            .ok_or_else(|| format!("rig '{rig}': rig.max_speed_rpm is needed for a run-up"))?;
        let model = RigModel::build(config).map_err(|e| e.to_string())?;
        let supported = model
            .supported
            .as_ref()
            .ok_or_else(|| format!("rig '{rig}' has no supports: it cannot run up"))?;
        let (_, design) = model.unbalance(Arrangement::Static).ok_or_else(|| {
            format!("rig '{rig}': [unbalance] (planes and balance grade) is needed for a run-up")
        })?;
        let grid_top = response_only_to_rpm.map_or(rated, |t| t.clamp(GRID_STEP_RPM, rated));
        let n = (grid_top / GRID_STEP_RPM).ceil() as usize + 2;
        let grid_rpm: Vec<f64> = (0..n).map(|i| i as f64 * GRID_STEP_RPM).collect();
        let mut unit_response = vec![Vec::with_capacity(n); design.len()];
        let mut solver = supported.system(Fidelity::Reduced).harmonic_solver();
        for &rpm in &grid_rpm {
            let w = rpm * RPM;
            if w == 0.0 {
                for row in &mut unit_response {
                    row.push(C64::new(0.0, 0.0));
                }
                continue;
            }
            let loads: Vec<[(usize, C64); 1]> = design
                .iter()
                .map(|u| [(u.node, C64::new(w * w, 0.0))])
                .collect();
            let sets: Vec<&[(usize, C64)]> = loads.iter().map(|l| l.as_slice()).collect();
            let forces = transmitted_forces(&mut solver, supported, Fidelity::Reduced, &sets, w, w)
                .map_err(|e| e.to_string())?;
            for (row, f) in unit_response.iter_mut().zip(forces) {
                row.push(f / case_mass);
            }
        }
        let (forward_criticals_rpm, first_flexural_rpm, burst_rpm, campbell) =
            match response_only_to_rpm {
                Some(_) => (Vec::new(), None, None, CampbellReport::default()),
                None => {
                    let prediction = crate::predict::predict(config, PredictOptions::default())
                        .map_err(|e| e.to_string())?;
                    let rd = prediction
                        .rotordynamics
                        .ok_or_else(|| format!("rig '{rig}': no rotordynamic prediction"))?;
                    let forward = rd
                        .critical_speeds
                        .iter()
                        .filter(|c| c.whirl == crate::fem::campbell::Whirl::Forward)
                        .map(|c| c.rpm)
                        .collect();
                    (
                        forward,
                        rd.first_flexural_critical_rpm,
                        prediction.burst_speed_rpm,
                        rd.campbell,
                    )
                }
            };
        let planes_mm = config
            .unbalance
            .as_ref()
            .map(|u| u.planes_mm.clone())
            .unwrap_or_default();
        Ok(Self {
            grid_rpm,
            unit_response,
            planes_mm,
            rotor_mass_kg: model.rotor_mass_kg(),
            rated_speed_rpm: rated,
            forward_criticals_rpm,
            first_flexural_rpm,
            burst_rpm,
            campbell,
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
                    let modes = supported
                        .system(Fidelity::Reduced)
                        .eigenmodes(rpm * RPM)
                        .map_err(|e| e.to_string())?;
                    let mut hz: Vec<f64> = modes
                        .iter()
                        .filter(|m| m.eigenvalue.im.abs() > 0.0)
                        .filter(|m| m.damping_ratio() < MAX_WHIRL_DAMPING)
                        .map(|m| m.freq_hz().abs())
                        .collect();
                    hz.sort_by(f64::total_cmp);
                    Ok((rpm, hz))
                })
                .collect::<Result<_, String>>()?,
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

    /// The unit responses at `rpm` (linear between grid speeds).
    fn unit_at(&self, rpm: f64) -> Vec<C64> {
        let pos = (rpm / GRID_STEP_RPM).max(0.0);
        let i = (pos.floor() as usize).min(self.grid_rpm.len() - 2);
        let g = (pos - i as f64).clamp(0.0, 1.0);
        self.unit_response
            .iter()
            .map(|row| row[i] + (row[i + 1] - row[i]) * g)
            .collect()
    }

    /// The predicted 1X response at `rpm` for plane unbalances `u` (kg m).
    fn response(&self, u: &[C64], rpm: f64) -> C64 {
        self.unit_at(rpm).iter().zip(u).map(|(h, x)| h * x).sum()
    }

    /// The predicted 1X curve for `u` on the grid up to `max_rpm`.
    fn curve(&self, u: &[C64], max_rpm: f64) -> Vec<(f64, C64)> {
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
    fn grade_mm_s(&self, u: &[C64]) -> f64 {
        let total: f64 = u.iter().map(|x| x.norm()).sum();
        total / self.rotor_mass_kg * self.rated_speed_rpm * RPM * 1e3
    }

    /// The nearest forward Campbell crossing to `rpm`.
    fn campbell_near(&self, rpm: f64) -> Option<f64> {
        self.forward_criticals_rpm
            .iter()
            .copied()
            .min_by(|a, b| (a - rpm).abs().total_cmp(&(b - rpm).abs()))
    }
}

/// Humps a waterfall branch holds at least: a fifth of the rows, and 8.
fn branch_min_points(r: &RunupResults) -> usize {
    (r.waterfall_rows / 5).max(8)
}

/// Residual unbalance fitted from the 1X cut.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BalanceReport {
    /// Per plane: position mm, amount g mm, angle deg on the rotor from the tacho mark.
    pub planes: Vec<PlaneReport>,
    pub balance_grade_mm_s: f64,
    /// One sigma, from the fit's residuals (the sum over the planes).
    pub balance_grade_std_mm_s: f64,
    pub limit_mm_s: f64,
    /// The grade the model assumes ([unbalance]).
    pub design_grade_mm_s: f64,
    /// `"two planes"` or `"static"` (one unbalance, while the planes cannot be told apart).
    pub fit: &'static str,
    pub fit_error_pct: f64,
    pub points: usize,
    pub predicted_one_x_at_max_speed: f64,
    #[serde(skip)]
    unbalance: Vec<C64>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct PlaneReport {
    pub position_mm: f64,
    pub amount_g_mm: f64,
    pub angle_deg: f64,
}

/// A measured critical speed against the predicted one.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CriticalCheck {
    pub sweep: &'static str,
    pub predicted_rpm: f64,
    pub campbell_rpm: Option<f64>,
    pub measured: Option<MeasuredPeak>,
    pub error_pct: Option<f64>,
    pub tolerance_pct: f64,
    pub passed: bool,
    /// Data time at which it was decided, s.
    pub time_s: f64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct AlarmReport {
    pub kind: &'static str,
    pub time_s: f64,
    pub speed_rpm: f64,
    pub value: f64,
    pub limit: f64,
    pub message: String,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SpeedSummary {
    pub estimates: BTreeMap<&'static str, u64>,
    pub tacho_glitches: u64,
    pub tacho_dropouts: u64,
    pub max_speed_rpm: f64,
    /// One estimate per 0.1 s of data.
    pub trace: Vec<SpeedEstimate>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct RunupPrediction {
    pub rated_speed_rpm: f64,
    pub forward_critical_speeds_rpm: Vec<f64>,
    pub first_flexural_critical_rpm: Option<f64>,
    pub burst_speed_rpm: Option<f64>,
    /// Margin of the first flexural critical over the rated speed, %.
    pub separation_margin_pct: Option<f64>,
    /// Margin over the highest speed this run reached, %.
    pub run_separation_margin_pct: Option<f64>,
}

/// Everything a spin-up session gives.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunupResults {
    pub response_channel: String,
    /// What the 1X cut came from: `"tacho"` (amplitude and phase) or `"vibration"` (the 1X
    /// line's amplitude, no phase: no balance estimate, peaks not checked for a phase shift).
    pub one_x_source: &'static str,
    pub speed: SpeedSummary,
    pub order_1x: Vec<OrderPoint>,
    pub order_2x: Vec<OrderPoint>,
    /// The model's 1X for the fitted unbalance at each point of `order_1x`.
    pub predicted_1x: Vec<f64>,
    pub waterfall_rows: usize,
    pub waterfall_freq_step_hz: f64,
    /// Resonance humps seen in the waterfall rows off the shaft orders: `(speed rpm, Hz)`,
    /// the measured points of the Campbell diagram.
    pub waterfall_peaks: Vec<(f64, f64)>,
    pub peaks: Vec<SweepPeak>,
    pub critical_speeds: Vec<CriticalCheck>,
    /// The checks published while the run passed each predicted critical.
    pub online_critical_speeds: Vec<CriticalCheck>,
    pub balance: Option<BalanceReport>,
    pub max_one_x: f64,
    pub max_one_x_limit: f64,
    pub alarms: Vec<AlarmReport>,
    /// Orders of the further response channels, if the rig has more than one.
    pub other_channels: Vec<ChannelOrders>,
    pub prediction: RunupPrediction,
    /// The limits the checks and alarms used.
    pub acceptance: AcceptanceSection,
    #[serde(skip)]
    pub waterfall: Vec<WaterfallRow>,
    #[serde(skip)]
    pub campbell: CampbellReport,
    /// The predicted 1X curve (speed rpm, amplitude) for the fitted unbalance.
    #[serde(skip)]
    pub predicted_curve: Vec<(f64, f64)>,
    /// The waterfall's natural-frequency branches, each with the model's whirl frequencies
    /// (Hz) at its median speed (only when held against a measured run-up: `repredicted`).
    #[serde(skip)]
    pub waterfall_branches: Vec<(WaterfallBranch, Vec<f64>)>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepPeak {
    pub sweep: &'static str,
    #[serde(flatten)]
    pub peak: MeasuredPeak,
}

/// Orders and waterfall of a further response channel (a second accelerometer): published and
/// reported, while the critical speeds, unbalance and alarms come from the first one.
struct SecondaryChannel {
    name: String,
    orders: OrderTracker,
    waterfall: Waterfall,
    one_x: Vec<OrderPoint>,
    two_x: Vec<OrderPoint>,
    one_x_stride: Stride,
    two_x_stride: Stride,
    rows: usize,
}

/// The 1X and 2X cuts of a further response channel.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ChannelOrders {
    pub channel: String,
    pub order_1x: Vec<OrderPoint>,
    pub order_2x: Vec<OrderPoint>,
    pub waterfall_rows: usize,
    pub max_one_x: f64,
}

pub struct RunupAnalysis {
    model: RunupModel,
    secondary: Vec<SecondaryChannel>,
    acceptance: AcceptanceSection,
    burst_margin_pct: f64,
    critical: CriticalSettings,
    tacho_channel: Option<String>,
    response_channel: String,
    speed: SpeedMonitor,
    orders: OrderTracker,
    waterfall: Waterfall,
    one_x: Vec<OrderPoint>,
    two_x: Vec<OrderPoint>,
    rows: Vec<WaterfallRow>,
    summary: SpeedSummary,
    current: Option<SpeedEstimate>,
    max_point: Option<(f64, f64)>,
    alarm_active: BTreeMap<&'static str, bool>,
    alarms: Vec<AlarmReport>,
    /// Predicted peaks (design unbalance) that trigger the online checks, and whether done.
    triggers: Vec<(f64, f64, bool)>,
    online: Vec<CriticalCheck>,
    epoch_ns: Option<i128>,
    last_speed_pub_s: f64,
    last_trace_s: f64,
    max_one_x: f64,
    /// The 1X cut comes from the response's 1X line (no tacho): amplitude only.
    vibration_cut: bool,
    /// The model's unit unbalance responses at each point of `one_x`.
    one_x_units: Vec<Vec<C64>>,
    one_x_stride: Stride,
    two_x_stride: Stride,
    trace_stride: Stride,
    scratch_speeds: Vec<SpeedEstimate>,
    scratch_events: Vec<TachoEvent>,
    scratch_edges: Vec<TachoEdge>,
    scratch_orders: Vec<OrderPoint>,
}

impl RunupAnalysis {
    pub fn new(config: &RigConfig) -> Result<Self, String> {
        Self::with_model(config, RunupModel::new(config)?)
    }

    /// `measured` held against the unbalance response of the rig `config` describes (the
    /// diagnosis asks it of models with a candidate effect added): the balance refitted, the
    /// critical speeds and the predicted 1X recomputed from the measured 1X cut, everything
    /// measured kept. No Campbell or burst prediction (`RunupModel::for_response`).
    pub fn repredicted(
        config: &RigConfig,
        measured: &RunupResults,
    ) -> Result<RunupResults, String> {
        Self::repredicted_with(config, measured, true)
    }

    /// `repredicted` without the waterfall's branches (no whirl modes solved at their speeds):
    /// the 1X response and its critical speeds only, what the diagnosis' fit evaluates.
    pub fn repredicted_response(
        config: &RigConfig,
        measured: &RunupResults,
    ) -> Result<RunupResults, String> {
        Self::repredicted_with(config, measured, false)
    }

    fn repredicted_with(
        config: &RigConfig,
        measured: &RunupResults,
        with_branches: bool,
    ) -> Result<RunupResults, String> {
        let top = measured
            .order_1x
            .iter()
            .map(|p| p.speed_rpm)
            .fold(0.0, f64::max);
        let branches = match with_branches {
            true => crate::dsp::waterfall::branches(
                &measured.waterfall_peaks,
                branch_min_points(measured),
            ),
            false => Vec::new(),
        };
        let branch_rpm: Vec<f64> = branches.iter().map(|b| b.speed_rpm).collect();
        let mut model = RunupModel::for_response_and_branches(
            config,
            1.15 * top + 2.0 * GRID_STEP_RPM,
            &branch_rpm,
        )?;
        let natural = std::mem::take(&mut model.natural_hz);
        let mut a = Self::with_model(config, model)?;
        a.vibration_cut = measured.one_x_source == "vibration";
        a.one_x = measured.order_1x.clone();
        a.one_x_units = a
            .one_x
            .iter()
            .map(|p| a.model.unit_at(p.speed_rpm))
            .collect();
        a.max_point = a
            .one_x
            .iter()
            .max_by(|x, y| x.speed_rpm.total_cmp(&y.speed_rpm))
            .map(|p| (p.time_s, p.speed_rpm));
        a.summary = measured.speed.clone();
        let mut r = a.results();
        r.order_2x = measured.order_2x.clone();
        r.waterfall_rows = measured.waterfall_rows;
        r.waterfall_peaks = measured.waterfall_peaks.clone();
        r.waterfall_freq_step_hz = measured.waterfall_freq_step_hz;
        r.waterfall = measured.waterfall.clone();
        r.other_channels = measured.other_channels.clone();
        r.online_critical_speeds = measured.online_critical_speeds.clone();
        r.max_one_x = measured.max_one_x;
        r.alarms = measured.alarms.clone();
        r.response_channel = measured.response_channel.clone();
        r.waterfall_branches = branches
            .into_iter()
            .zip(natural.into_iter().map(|(_, hz)| hz))
            .collect();
        Ok(r)
    }

    fn with_model(config: &RigConfig, model: RunupModel) -> Result<Self, String> {
        let response = config
            .channel(ChannelRole::Response)
            .ok_or("the rig config has no channel with role = \"response\"")?;
        let tacho = config.channel(ChannelRole::Tacho);
        let ppr = tacho.map_or(1, |c| c.pulses_per_rev);
        let p = &config.processing.runup;
        let fs = config.daq.sample_rate_hz;
        let design = model.curve(&model.design_unbalance, model.rated_speed_rpm);
        let critical = CriticalSettings {
            min_phase_shift_deg: p.min_phase_shift_deg,
            ..Default::default()
        };
        let triggers = find_peaks(
            &design,
            &CriticalSettings {
                smooth: 0,
                ..critical.clone()
            },
        )
        .into_iter()
        .filter(|k| k.critical)
        .map(|k| {
            let lower = k.half_power_rpm[0].unwrap_or(0.9 * k.speed_rpm);
            (
                k.speed_rpm,
                k.speed_rpm + 1.5 * (k.speed_rpm - lower),
                false,
            )
        })
        .collect();
        let orders = || {
            OrderTracker::new(
                OrderSettings {
                    orders: vec![1, 2],
                    block_revs: p.order_block_revs,
                    max_block_s: p.order_max_block_s,
                    min_block_revs: 2,
                },
                fs,
                ppr,
            )
        };
        let waterfall = || {
            Waterfall::new(
                WaterfallSettings {
                    step: match p.waterfall_step_s {
                        Some(s) => WaterfallStep::TimeS(s),
                        None => WaterfallStep::SpeedRpm(p.waterfall_step_rpm),
                    },
                    frame: p.waterfall_frame,
                    max_freq_hz: p.waterfall_max_hz.min(0.5 * fs),
                },
                fs,
            )
        };
        let secondary = config
            .channels
            .iter()
            .filter(|c| c.role == ChannelRole::Response && c.name != response.name)
            .map(|c| SecondaryChannel {
                name: c.name.clone(),
                orders: orders(),
                waterfall: waterfall(),
                one_x: Vec::new(),
                two_x: Vec::new(),
                one_x_stride: Stride::default(),
                two_x_stride: Stride::default(),
                rows: 0,
            })
            .collect();
        Ok(Self {
            speed: SpeedMonitor::new(
                tacho.map(|c| c.name.as_str()),
                Some(&response.name),
                fs,
                ppr,
            ),
            orders: orders(),
            waterfall: waterfall(),
            secondary,
            model,
            acceptance: config.acceptance.clone(),
            burst_margin_pct: p.burst_margin_pct,
            critical,
            tacho_channel: tacho.map(|c| c.name.clone()),
            response_channel: response.name.clone(),
            one_x: Vec::new(),
            two_x: Vec::new(),
            rows: Vec::new(),
            summary: SpeedSummary::default(),
            current: None,
            max_point: None,
            alarm_active: BTreeMap::new(),
            alarms: Vec::new(),
            triggers,
            online: Vec::new(),
            epoch_ns: None,
            last_speed_pub_s: f64::NEG_INFINITY,
            last_trace_s: f64::NEG_INFINITY,
            max_one_x: 0.0,
            vibration_cut: false,
            one_x_units: Vec::new(),
            one_x_stride: Stride::default(),
            two_x_stride: Stride::default(),
            trace_stride: Stride::default(),
            scratch_speeds: Vec::new(),
            scratch_events: Vec::new(),
            scratch_edges: Vec::new(),
            scratch_orders: Vec::new(),
        })
    }

    fn t_ns(&self, time_s: f64) -> u64 {
        let e = self.epoch_ns.unwrap_or(0);
        (e + (time_s * 1e9) as i128).max(0) as u64
    }

    /// Feeds a block of any channel; the results it completed go to `out` as topic messages.
    pub fn push(
        &mut self,
        block: &crate::proto::SampleBlock,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        let is_tacho = self.tacho_channel.as_deref() == Some(block.channel.as_str());
        let is_response = block.channel == self.response_channel;
        if !is_tacho && !is_response {
            if let Some(i) = self.secondary.iter().position(|c| c.name == block.channel) {
                self.push_secondary(i, block, out);
            }
            return;
        }
        if self.epoch_ns.is_none() && block.sample_rate_hz > 0.0 {
            let offset = (block.first_sample as f64 / block.sample_rate_hz * 1e9) as i128;
            self.epoch_ns = Some(i128::from(block.t0_ns) - offset);
        }
        let mut speeds = std::mem::take(&mut self.scratch_speeds);
        let mut events = std::mem::take(&mut self.scratch_events);
        self.speed.push(block, &mut speeds, &mut events);
        for e in events.drain(..) {
            match e {
                TachoEvent::Glitch { .. } => self.summary.tacho_glitches += 1,
                TachoEvent::Dropout { .. } => self.summary.tacho_dropouts += 1,
            }
        }
        for s in speeds.drain(..) {
            self.on_speed(s, out);
        }
        self.scratch_speeds = speeds;
        self.scratch_events = events;
        let mut orders = std::mem::take(&mut self.scratch_orders);
        if is_tacho {
            let mut edges = std::mem::take(&mut self.scratch_edges);
            edges.extend(self.speed.drain_edges());
            self.orders.push_edges(&edges, &mut orders);
            for i in 0..self.secondary.len() {
                let mut points = Vec::new();
                self.secondary[i].orders.push_edges(&edges, &mut points);
                self.secondary_points(i, points, out);
            }
            edges.clear();
            self.scratch_edges = edges;
        } else {
            self.orders
                .push_samples(block.first_sample, &block.samples, &mut orders);
            let speed = self.current.map(|s| s.speed_rpm);
            if let Some(row) = self
                .waterfall
                .push(block.first_sample, &block.samples, speed)
            {
                self.on_row(row, out);
            }
        }
        for p in orders.drain(..) {
            self.on_order(p, out);
        }
        self.scratch_orders = orders;
    }

    fn push_secondary(
        &mut self,
        i: usize,
        block: &crate::proto::SampleBlock,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        let mut points = Vec::new();
        let speed = self.current.map(|s| s.speed_rpm);
        let c = &mut self.secondary[i];
        c.orders
            .push_samples(block.first_sample, &block.samples, &mut points);
        if let Some(row) = c.waterfall.push(block.first_sample, &block.samples, speed) {
            c.rows += 1;
            let t_ns = self.t_ns(row.time_s);
            out.push((
                "/spinrig/waterfall",
                ResultMessage::Waterfall(pb::WaterfallRow {
                    t_ns,
                    channel: self.secondary[i].name.clone(),
                    time_s: row.time_s,
                    speed_rpm: row.speed_rpm,
                    freq_step_hz: row.freq_step_hz,
                    amplitude: row.amplitude,
                }),
            ));
        }
        self.secondary_points(i, points, out);
    }

    fn secondary_points(
        &mut self,
        i: usize,
        points: Vec<OrderPoint>,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        for p in points {
            out.push((
                "/spinrig/orders",
                self.order_message(&self.secondary[i].name, &p),
            ));
            let c = &mut self.secondary[i];
            if p.order == 1 {
                c.one_x_stride.push(&mut c.one_x, p, MAX_ORDER_POINTS);
            } else {
                c.two_x_stride.push(&mut c.two_x, p, MAX_ORDER_POINTS);
            }
        }
    }

    fn order_message(&self, channel: &str, p: &OrderPoint) -> ResultMessage {
        ResultMessage::Order(pb::OrderPoint {
            t_ns: self.t_ns(p.time_s),
            channel: channel.to_string(),
            order: p.order,
            time_s: p.time_s,
            speed_rpm: p.speed_rpm,
            amplitude: p.amplitude,
            phase_deg: p.phase_deg,
            predicted_amplitude: 0.0,
        })
    }

    fn on_speed(&mut self, s: SpeedEstimate, out: &mut Vec<(&'static str, ResultMessage)>) {
        let source = match s.source {
            SpeedSource::Tacho => "tacho",
            SpeedSource::Vibration => "vibration",
        };
        *self.summary.estimates.entry(source).or_insert(0) += 1;
        self.summary.max_speed_rpm = self.summary.max_speed_rpm.max(s.speed_rpm);
        self.current = Some(s);
        if let Some(amplitude) = s.line_amplitude
            && (self.one_x.is_empty() || self.vibration_cut)
        {
            // no tacho cut: the 1X line's amplitude makes the cut (no phase)
            self.vibration_cut = true;
            let p = OrderPoint {
                order: 1,
                time_s: s.time_s,
                speed_rpm: s.speed_rpm,
                amplitude,
                phase_deg: f64::NAN,
            };
            out.push((
                "/spinrig/orders",
                self.order_message(&self.response_channel, &p),
            ));
            self.on_one_x(p, out);
        }
        if s.time_s - self.last_trace_s >= TRACE_STEP_S {
            self.last_trace_s = s.time_s;
            self.trace_stride
                .push(&mut self.summary.trace, s, MAX_ORDER_POINTS);
        }
        if s.time_s - self.last_speed_pub_s >= SPEED_PUBLISH_S {
            self.last_speed_pub_s = s.time_s;
            out.push((
                "/spinrig/speed",
                ResultMessage::Speed(pb::Speed {
                    t_ns: self.t_ns(s.time_s),
                    time_s: s.time_s,
                    speed_rpm: s.speed_rpm,
                    source: source.into(),
                    std_rpm: s.std_rpm.unwrap_or(0.0),
                }),
            ));
        }
        if let Some(burst) = self.model.burst_rpm {
            let margin = self.burst_margin_pct;
            let limit = burst * (1.0 - margin / 100.0);
            let msg = move || {
                format!(
                    "speed {:.0} rpm is within {margin} % of the burst speed {burst:.0} rpm",
                    s.speed_rpm
                )
            };
            self.alarm(
                "burst_limit",
                (s.time_s, s.speed_rpm),
                s.speed_rpm,
                limit,
                msg,
                out,
            );
        }
        if let Some(flex) = self.model.first_flexural_rpm {
            let margin = self.acceptance.min_separation_margin_pct;
            let limit = flex / (1.0 + margin / 100.0);
            let msg = move || {
                format!(
                    "speed {:.0} rpm is inside the {margin} % separation margin of the first \
                     flexural critical ({flex:.0} rpm)",
                    s.speed_rpm
                )
            };
            self.alarm(
                "separation_margin",
                (s.time_s, s.speed_rpm),
                s.speed_rpm,
                limit,
                msg,
                out,
            );
        }
    }

    fn alarm(
        &mut self,
        kind: &'static str,
        (time_s, speed_rpm): (f64, f64),
        value: f64,
        limit: f64,
        message: impl FnOnce() -> String,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        let active = self.alarm_active.entry(kind).or_insert(false);
        let on = value > limit;
        if on && !*active {
            // the message is written only when the alarm is raised
            let message = message();
            tracing::warn!(kind, speed_rpm, "alarm: {message}");
            out.push((
                "/spinrig/alarms",
                ResultMessage::Alarm(pb::Alarm {
                    t_ns: self.t_ns(time_s),
                    kind: kind.into(),
                    time_s,
                    speed_rpm,
                    value,
                    limit,
                    message: message.clone(),
                }),
            ));
            self.alarms.push(AlarmReport {
                kind,
                time_s,
                speed_rpm,
                value,
                limit,
                message,
            });
        }
        // raised above the limit, cleared only below ALARM_CLEAR of it (noise at the limit
        // raises an alarm once, not at every point)
        let active = self.alarm_active.entry(kind).or_insert(false);
        if on {
            *active = true;
        } else if value < ALARM_CLEAR * limit {
            *active = false;
        }
    }

    fn on_order(&mut self, p: OrderPoint, out: &mut Vec<(&'static str, ResultMessage)>) {
        out.push((
            "/spinrig/orders",
            self.order_message(&self.response_channel, &p),
        ));
        if p.order == 2 {
            self.two_x_stride.push(&mut self.two_x, p, MAX_ORDER_POINTS);
            return;
        }
        if self.vibration_cut {
            // the tacho has come: its cut, with phase, replaces the one from the 1X line
            self.vibration_cut = false;
            self.one_x.clear();
            self.one_x_units.clear();
            self.max_point = None;
            self.max_one_x = 0.0;
        }
        self.on_one_x(p, out);
    }

    /// A 1X point from the tacho's order tracking or, without a tacho, from the 1X line.
    fn on_one_x(&mut self, p: OrderPoint, out: &mut Vec<(&'static str, ResultMessage)>) {
        if self.one_x_stride.keep() {
            self.one_x.push(p);
            self.one_x_units.push(self.model.unit_at(p.speed_rpm));
            if thin(&mut self.one_x, MAX_ORDER_POINTS) {
                thin(&mut self.one_x_units, MAX_ORDER_POINTS);
                self.one_x_stride.every *= 2;
                tracing::info!(
                    kept = self.one_x.len(),
                    every = self.one_x_stride.every,
                    "1X cut thinned to keep memory bounded"
                );
            }
        }
        if self.max_point.is_none_or(|(_, v)| p.speed_rpm > v) {
            self.max_point = Some((p.time_s, p.speed_rpm));
        }
        self.max_one_x = self.max_one_x.max(p.amplitude);
        let s = (p.time_s, p.speed_rpm);
        let limit = self.acceptance.max_one_x;
        let channel = self.response_channel.clone();
        let msg = move || {
            format!(
                "1X of {channel} is {:.3} at {:.0} rpm, over the limit {limit}",
                p.amplitude, p.speed_rpm
            )
        };
        self.alarm("vibration", s, p.amplitude, limit, msg, out);
        // online: the run has passed a predicted critical
        for i in 0..self.triggers.len() {
            let (_, past, done) = self.triggers[i];
            if done || p.speed_rpm < past {
                continue;
            }
            self.triggers[i].2 = true;
            let balance = self.balance();
            let checks = self.checks("run-up", &self.one_x, balance.as_ref(), p.time_s);
            let trigger = self.triggers[i].0;
            if let Some(c) = checks.into_iter().min_by(|a, b| {
                (a.predicted_rpm - trigger)
                    .abs()
                    .total_cmp(&(b.predicted_rpm - trigger).abs())
            }) {
                out.push((
                    "/spinrig/critical_speeds",
                    ResultMessage::Critical(self.check_message(&c)),
                ));
                tracing::info!(
                    predicted_rpm = c.predicted_rpm,
                    measured_rpm = c.measured.as_ref().map(|m| m.speed_rpm),
                    passed = c.passed,
                    "critical speed passed"
                );
                self.online.push(c);
            }
            if let Some(b) = balance {
                self.publish_balance(&b, p, out);
            }
        }
    }

    fn on_row(&mut self, row: WaterfallRow, out: &mut Vec<(&'static str, ResultMessage)>) {
        out.push((
            "/spinrig/waterfall",
            ResultMessage::Waterfall(pb::WaterfallRow {
                t_ns: self.t_ns(row.time_s),
                channel: self.response_channel.clone(),
                time_s: row.time_s,
                speed_rpm: row.speed_rpm,
                freq_step_hz: row.freq_step_hz,
                amplitude: row.amplitude.clone(),
            }),
        ));
        if self.rows.len() == MAX_ROWS {
            self.rows.remove(0);
        }
        self.rows.push(row);
        // the balance estimate at every row, once the 1X is well above zero speed
        let first_trigger = self.triggers.first().map_or(f64::INFINITY, |t| t.0);
        if let Some(p) = self.one_x.last().copied()
            && p.speed_rpm > 0.3 * first_trigger
            && let Some(b) = self.balance()
        {
            self.publish_balance(&b, p, out);
        }
    }

    fn publish_balance(
        &mut self,
        b: &BalanceReport,
        p: OrderPoint,
        out: &mut Vec<(&'static str, ResultMessage)>,
    ) {
        out.push((
            "/spinrig/balance",
            ResultMessage::Balance(self.balance_message(b, p.time_s)),
        ));
        let s = (p.time_s, p.speed_rpm);
        let rated = self.model.rated_speed_rpm;
        let msg = || {
            format!(
                "residual unbalance G {:.1} mm/s is over the limit G {} ({} fit, misfit {:.0} %); \
                 the 1X would reach {:.2} at the rated {rated:.0} rpm: balance the rotor before \
                 going higher",
                b.balance_grade_mm_s,
                b.limit_mm_s,
                b.fit,
                b.fit_error_pct,
                b.predicted_one_x_at_max_speed,
            )
        };
        self.alarm(
            "balance_grade",
            s,
            b.balance_grade_mm_s,
            b.limit_mm_s,
            msg,
            out,
        );
    }

    fn balance_message(&self, b: &BalanceReport, time_s: f64) -> pb::BalanceEstimate {
        pb::BalanceEstimate {
            t_ns: self.t_ns(time_s),
            planes: b
                .planes
                .iter()
                .map(|q| pb::PlaneUnbalance {
                    position_mm: q.position_mm,
                    amount_g_mm: q.amount_g_mm,
                    angle_deg: q.angle_deg,
                })
                .collect(),
            balance_grade_mm_s: b.balance_grade_mm_s,
            limit_mm_s: b.limit_mm_s,
            predicted_one_x_at_max_speed: b.predicted_one_x_at_max_speed,
            fit_error_pct: b.fit_error_pct,
        }
    }

    /// Residual unbalance fitted to the 1X cut so far: two planes when the data tell them apart, else one
    /// static unbalance (the planes' design arrangement, scaled and turned).
    fn balance(&self) -> Option<BalanceReport> {
        if self.vibration_cut {
            // the fit needs the 1X phase, which only the tacho gives
            return None;
        }
        let m = &self.model;
        let top = self.one_x.iter().map(|p| p.speed_rpm).fold(0.0, f64::max);
        let grid_top = *m.grid_rpm.last()?;
        let planes = m.unit_response.len();
        // the unit responses were looked up as the points came
        let rows: Vec<(&[C64], C64)> = self
            .one_x
            .iter()
            .zip(&self.one_x_units)
            .filter(|(p, _)| p.speed_rpm >= 0.1 * top && p.speed_rpm <= grid_top)
            .map(|(p, h)| (h.as_slice(), p.complex()))
            .collect();
        if rows.len() < 4 || planes == 0 {
            return None;
        }
        // complex least squares; each parameter's standard deviation from the residual variance
        let solve =
            |basis: &dyn Fn(&[C64]) -> Vec<C64>, k: usize| -> Option<(Vec<C64>, Vec<f64>)> {
                let mut a = nalgebra::DMatrix::<C64>::zeros(k, k);
                let mut b = nalgebra::DVector::<C64>::zeros(k);
                for (h, x) in &rows {
                    let g = basis(h);
                    for i in 0..k {
                        for j in 0..k {
                            a[(i, j)] += g[i].conj() * g[j];
                        }
                        b[i] += g[i].conj() * x;
                    }
                }
                let inv = a.try_inverse()?;
                let u = &inv * b;
                let res: f64 = rows
                    .iter()
                    .map(|(h, x)| {
                        let g = basis(h);
                        (x - g.iter().zip(u.iter()).map(|(p, q)| p * q).sum::<C64>()).norm_sqr()
                    })
                    .sum();
                let sigma2 = res / (rows.len() as f64 - k as f64).max(1.0);
                let std = (0..k)
                    .map(|i| (sigma2 * inv[(i, i)].re.abs()).sqrt())
                    .collect();
                Some((u.iter().copied().collect(), std))
            };
        let two = solve(&|h: &[C64]| h.to_vec(), planes);
        let identified = |u: &[C64], std: &[f64]| {
            std.iter().sum::<f64>() <= MAX_RELATIVE_STD * u.iter().map(|x| x.norm()).sum::<f64>()
        };
        let (unbalance, std, fit) = match two {
            Some((u, std)) if planes > 1 && identified(&u, &std) => (u, std, "two planes"),
            _ => {
                // one complex scale on the design arrangement (equal amounts, in phase)
                let d = &m.design_unbalance;
                let total: f64 = d
                    .iter()
                    .map(|x| x.norm())
                    .sum::<f64>()
                    .max(f64::MIN_POSITIVE);
                let shape: Vec<C64> = d.iter().map(|x| x / total).collect();
                let (s, std) = solve(
                    &|h: &[C64]| vec![h.iter().zip(&shape).map(|(a, b)| a * b).sum()],
                    1,
                )?;
                let fit = if planes > 1 { "static" } else { "one plane" };
                (shape.iter().map(|x| x * s[0]).collect(), std, fit)
            }
        };
        let (mut res, mut tot) = (0.0, 0.0);
        for (h, x) in &rows {
            let p: C64 = h.iter().zip(&unbalance).map(|(a, b)| a * b).sum();
            res += (x - p).norm_sqr();
            tot += x.norm_sqr();
        }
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
            limit_mm_s: self.acceptance.max_balance_grade_mm_s,
            design_grade_mm_s: m.design_grade_mm_s,
            fit,
            fit_error_pct: 100.0 * (res / tot.max(f64::MIN_POSITIVE)).sqrt(),
            points: rows.len(),
            predicted_one_x_at_max_speed: m.response(&unbalance, m.rated_speed_rpm).norm(),
            unbalance,
        })
    }

    /// The predicted critical speeds of the fitted response, within the sweep's speeds, each
    /// with the measured critical nearest to it.
    fn checks(
        &self,
        sweep: &'static str,
        points: &[OrderPoint],
        balance: Option<&BalanceReport>,
        time_s: f64,
    ) -> Vec<CriticalCheck> {
        let m = &self.model;
        let u = balance.map_or(m.design_unbalance.clone(), |b| b.unbalance.clone());
        let top = points.iter().map(|p| p.speed_rpm).fold(0.0, f64::max);
        let bottom = points.iter().map(|p| p.speed_rpm).fold(top, f64::min);
        let predicted: Vec<MeasuredPeak> = find_peaks(
            &m.curve(&u, m.rated_speed_rpm),
            &CriticalSettings {
                smooth: 0,
                ..self.critical.clone()
            },
        )
        .into_iter()
        .filter(|k| k.critical && k.speed_rpm <= top && k.speed_rpm >= bottom)
        .collect();
        let measured = self.measured_peaks(points);
        let tol = self.acceptance.critical_speed_tolerance_pct;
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

    fn measured_peaks(&self, points: &[OrderPoint]) -> Vec<MeasuredPeak> {
        let phase_known = !self.vibration_cut;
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
                ..self.critical.clone()
            },
        )
    }

    fn check_message(&self, c: &CriticalCheck) -> pb::CriticalSpeedCheck {
        pb::CriticalSpeedCheck {
            t_ns: self.t_ns(c.time_s),
            sweep: c.sweep.into(),
            found: c.measured.is_some(),
            measured_rpm: c.measured.as_ref().map_or(0.0, |m| m.speed_rpm),
            predicted_rpm: c.predicted_rpm,
            campbell_rpm: c.campbell_rpm.unwrap_or(0.0),
            error_pct: c.error_pct.unwrap_or(0.0),
            amplification_factor: c
                .measured
                .as_ref()
                .and_then(|m| m.amplification_factor)
                .unwrap_or(0.0),
            phase_shift_deg: c
                .measured
                .as_ref()
                .and_then(|m| m.phase_shift_deg)
                .unwrap_or(0.0),
            tolerance_pct: c.tolerance_pct,
            passed: c.passed,
        }
    }

    /// The run-up and coast-down parts of the 1X cut: before and after the highest speed.
    fn sweeps(&self) -> Vec<(&'static str, Vec<OrderPoint>)> {
        let Some((t_max, _)) = self.max_point else {
            return Vec::new();
        };
        let up: Vec<OrderPoint> = self
            .one_x
            .iter()
            .filter(|p| p.time_s <= t_max)
            .copied()
            .collect();
        let down: Vec<OrderPoint> = self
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

    /// The final results, and the end-of-session messages (critical speed checks, balance).
    pub fn finish(&self, out: &mut Vec<(&'static str, ResultMessage)>) -> RunupResults {
        let r = self.results();
        let end_s = self.one_x.last().map_or(0.0, |p| p.time_s);
        for c in &r.critical_speeds {
            out.push((
                "/spinrig/critical_speeds",
                ResultMessage::Critical(self.check_message(c)),
            ));
        }
        if let Some(b) = &r.balance {
            out.push((
                "/spinrig/balance",
                ResultMessage::Balance(self.balance_message(b, end_s)),
            ));
        }
        r
    }

    pub fn results(&self) -> RunupResults {
        let m = &self.model;
        let balance = self.balance();
        let end_s = self.one_x.last().map_or(0.0, |p| p.time_s);
        let mut peaks = Vec::new();
        let mut critical_speeds = Vec::new();
        for (sweep, pts) in self.sweeps() {
            for k in self.measured_peaks(&pts) {
                peaks.push(SweepPeak { sweep, peak: k });
            }
            critical_speeds.extend(self.checks(sweep, &pts, balance.as_ref(), end_s));
        }
        let u = balance
            .as_ref()
            .map_or(m.design_unbalance.clone(), |b| b.unbalance.clone());
        let top = self.summary.max_speed_rpm.max(1.0);
        RunupResults {
            response_channel: self.response_channel.clone(),
            one_x_source: if self.vibration_cut {
                "vibration"
            } else {
                "tacho"
            },
            speed: self.summary.clone(),
            predicted_1x: self
                .one_x
                .iter()
                .map(|p| m.response(&u, p.speed_rpm).norm())
                .collect(),
            order_1x: self.one_x.clone(),
            order_2x: self.two_x.clone(),
            waterfall_rows: self.rows.len(),
            waterfall_peaks: self
                .rows
                .iter()
                .flat_map(|row| {
                    row_peaks(row, 60.0, 400.0, 10.0, 200.0)
                        .into_iter()
                        .map(|f| (row.speed_rpm, f))
                })
                .collect(),
            waterfall_freq_step_hz: self.waterfall.freq_step_hz(),
            peaks,
            critical_speeds,
            online_critical_speeds: self.online.clone(),
            balance,
            max_one_x: self.max_one_x,
            max_one_x_limit: self.acceptance.max_one_x,
            alarms: self.alarms.clone(),
            other_channels: self
                .secondary
                .iter()
                .map(|c| ChannelOrders {
                    channel: c.name.clone(),
                    order_1x: c.one_x.clone(),
                    order_2x: c.two_x.clone(),
                    waterfall_rows: c.rows,
                    max_one_x: c.one_x.iter().map(|p| p.amplitude).fold(0.0, f64::max),
                })
                .collect(),
            acceptance: self.acceptance.clone(),
            prediction: RunupPrediction {
                rated_speed_rpm: m.rated_speed_rpm,
                forward_critical_speeds_rpm: m.forward_criticals_rpm.clone(),
                first_flexural_critical_rpm: m.first_flexural_rpm,
                burst_speed_rpm: m.burst_rpm,
                separation_margin_pct: m
                    .first_flexural_rpm
                    .map(|f| 100.0 * f / m.rated_speed_rpm - 100.0),
                run_separation_margin_pct: m
                    .first_flexural_rpm
                    .filter(|_| self.summary.max_speed_rpm > 0.0)
                    .map(|f| 100.0 * f / top - 100.0),
            },
            waterfall: self.rows.clone(),
            campbell: m.campbell.clone(),
            predicted_curve: m
                .curve(&u, (1.1 * top).min(m.rated_speed_rpm))
                .iter()
                .map(|&(r, c)| (r, c.norm()))
                .collect(),
            waterfall_branches: Vec::new(),
        }
    }
}

#[cfg(test)]
mod thin_tests {
    #[test]
    fn a_bounded_series_stays_under_its_cap_evenly_spaced() {
        let (mut v, mut stride) = (Vec::new(), super::Stride::default());
        for x in 0..1000u32 {
            stride.push(&mut v, x, 64);
        }
        assert!(v.len() <= 64 + 1, "{}", v.len());
        // points 0, 16, 32... (the stride doubled four times: 1000 points into 64)
        let steps: Vec<u32> = v.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(steps.iter().all(|&d| d == steps[0]), "{steps:?}");
        assert_eq!(steps[0], 16);
    }
}
