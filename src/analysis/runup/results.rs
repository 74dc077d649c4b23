//! What a run-up gives: the speed summary, the order cuts, the waterfall, the critical
//! speeds checked, the balance fit, the alarms and the model's predictions, as the JSON
//! report and the plots read them.

use crate::config::AcceptanceSection;
use crate::dsp::critical::MeasuredPeak;
use crate::dsp::orders::OrderPoint;
use crate::dsp::tacho::SpeedEstimate;
use crate::dsp::waterfall::{WaterfallBranch, WaterfallRow};
use crate::fem::eigen::C64;
use crate::predict::CampbellReport;
use std::collections::BTreeMap;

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
    /// The fitted plane unbalances, kg m at their angle.
    #[serde(skip)]
    pub unbalance: Vec<C64>,
    /// One sigma of each, kg m (of the complex value).
    #[serde(skip)]
    pub unbalance_std: Vec<f64>,
    /// The two-plane fit and its spread even when it does not tell the planes apart (empty for
    /// one plane): what a balancing corrects, since a couple needs both planes.
    #[serde(skip)]
    pub two_plane_unbalance: Vec<C64>,
    #[serde(skip)]
    pub two_plane_std: Vec<f64>,
    #[serde(skip)]
    pub two_plane_fit_error_pct: f64,
}

impl BalanceReport {
    /// The planes' estimates a balancing corrects: the two-plane fit when there is one, else
    /// the fit reported.
    pub fn for_correction(&self) -> (&[C64], &[f64]) {
        match self.two_plane_unbalance.is_empty() {
            true => (&self.unbalance, &self.unbalance_std),
            false => (&self.two_plane_unbalance, &self.two_plane_std),
        }
    }

    /// The misfit of `for_correction`'s fit, %.
    pub fn correction_fit_error_pct(&self) -> f64 {
        match self.two_plane_unbalance.is_empty() {
            true => self.fit_error_pct,
            false => self.two_plane_fit_error_pct,
        }
    }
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

#[derive(Clone, Debug, Default, serde::Serialize)]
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
#[derive(Clone, Debug, Default, serde::Serialize)]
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

/// The 1X and 2X cuts of a further response channel.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ChannelOrders {
    pub channel: String,
    pub order_1x: Vec<OrderPoint>,
    pub order_2x: Vec<OrderPoint>,
    pub waterfall_rows: usize,
    pub max_one_x: f64,
}
