//! The operation part of a rig config: how its sessions are processed (hammer tests and
//! run-ups), accepted, diagnosed, and served by the daemon and its live view (validated in
//! `check_sessions`).

use serde::Deserialize;

/// Processing of hammer tests (online and offline alike).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HammerProcessing {
    /// Force that starts a record, N.
    #[serde(default = "default_trigger_n")]
    pub trigger_level_n: f64,
    #[serde(default = "default_pretrigger")]
    pub pretrigger_samples: usize,
    #[serde(default = "default_record")]
    pub record_samples: usize,
    /// Force window: unity up to this long after the trigger, then a 0.2 ms cosine taper.
    #[serde(default = "default_force_window_ms")]
    pub force_window_ms: f64,
    /// Time constant of the exponential window on both channels.
    #[serde(default = "default_tau")]
    pub exponential_tau_s: f64,
    /// Band of the coherence rule, the modal fit and the comparison.
    #[serde(default = "default_band")]
    pub band_hz: [f64; 2],
    #[serde(default = "default_min_coherence")]
    pub min_coherence: f64,
    /// Peak force accepted, N.
    #[serde(default = "default_force_limits")]
    pub force_limits_n: [f64; 2],
    /// Largest natural-frequency error (eq 3.16) of a passing comparison, %.
    #[serde(default = "default_tolerance")]
    pub tolerance_pct: f64,
    /// The accelerometer whose FRF the session gives, by channel name; needed when the rig
    /// has more than one response channel (one FRF a session: name one, or make one session
    /// a channel).
    #[serde(default)]
    pub response_channel: Option<String>,
}

fn default_trigger_n() -> f64 {
    2.0
}
fn default_pretrigger() -> usize {
    128
}
fn default_record() -> usize {
    8192
}
fn default_force_window_ms() -> f64 {
    1.0
}
fn default_tau() -> f64 {
    0.04
}
fn default_band() -> [f64; 2] {
    [200.0, 6500.0]
}
fn default_min_coherence() -> f64 {
    0.75
}
fn default_force_limits() -> [f64; 2] {
    [2.0, 400.0]
}
fn default_tolerance() -> f64 {
    3.0
}

impl Default for HammerProcessing {
    fn default() -> Self {
        Self {
            trigger_level_n: default_trigger_n(),
            pretrigger_samples: default_pretrigger(),
            record_samples: default_record(),
            force_window_ms: default_force_window_ms(),
            exponential_tau_s: default_tau(),
            band_hz: default_band(),
            min_coherence: default_min_coherence(),
            force_limits_n: default_force_limits(),
            tolerance_pct: default_tolerance(),
            response_channel: None,
        }
    }
}

/// Processing of spin-up tests (online and offline alike).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunupProcessing {
    /// A waterfall row every this much speed change, rpm ...
    pub waterfall_step_rpm: f64,
    /// ... or, when set, every this many seconds instead.
    pub waterfall_step_s: Option<f64>,
    /// Samples per waterfall spectrum (Hann window).
    pub waterfall_frame: usize,
    pub waterfall_max_hz: f64,
    /// An order block closes after this many revolutions, or after `order_max_block_s`.
    pub order_block_revs: u32,
    pub order_max_block_s: f64,
    /// A 1X peak is a critical speed only with at least this phase change across it.
    pub min_phase_shift_deg: f64,
    /// Alarm when the speed comes within this share of the burst speed, %.
    pub burst_margin_pct: f64,
}

impl Default for RunupProcessing {
    fn default() -> Self {
        Self {
            waterfall_step_rpm: 1000.0,
            waterfall_step_s: None,
            waterfall_frame: 8192,
            waterfall_max_hz: 10_000.0,
            order_block_revs: 16,
            order_max_block_s: 0.05,
            min_phase_shift_deg: 30.0,
            burst_margin_pct: 5.0,
        }
    }
}

#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProcessingSection {
    #[serde(default)]
    pub hammer: HammerProcessing,
    #[serde(default)]
    pub runup: RunupProcessing,
}

/// The limits of `spinrig accept` and of the run-up alarms. Hammer recordings are checked
/// against `processing.hammer` (`tolerance_pct`, `min_coherence`, `band_hz`).
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AcceptanceSection {
    /// Largest error of a measured critical speed against the predicted one, %.
    pub critical_speed_tolerance_pct: f64,
    /// Least margin between the highest speed and the first flexural critical, %.
    pub min_separation_margin_pct: f64,
    /// Largest 1X amplitude of the response channel (also the vibration alarm), its unit.
    pub max_one_x: f64,
    /// Largest residual unbalance, as an ISO 21940 balance grade, mm/s.
    pub max_balance_grade_mm_s: f64,
}

impl Default for AcceptanceSection {
    fn default() -> Self {
        Self {
            critical_speed_tolerance_pct: 5.0,
            min_separation_margin_pct: 15.0,
            max_one_x: 20.0,
            max_balance_grade_mm_s: 16.0,
        }
    }
}

/// What the diagnosis (`spinrig diagnose`) takes the model to know and not to know. Each
/// model-form floor is one standard deviation that every observable of its kind carries on
/// top of the measurement's scatter and the material and machining tolerances: a model with
/// the right physics but another mesh, element formulation or lumping differs by about this
/// much, and that is no gap.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DiagnosisSection {
    /// Natural frequencies (free-free modes) and critical speeds, % (one sigma).
    pub frequency_floor_pct: f64,
    /// Waterfall branches: a hump of the response spectrum is not the pole, %.
    pub branch_floor_pct: f64,
    /// Amplification factors and 1X levels, % (their estimators differ by about 3 % on the
    /// model itself).
    pub level_floor_pct: f64,
    /// FRF band levels, dB.
    pub frf_floor_db: f64,
    /// Range of the free-free modes' damping ratios a real rotor may show (estimated from
    /// each hammer test, never held against the model's assumed `eta / 2`).
    pub free_free_damping_ratio_prior: [f64; 2],
}

impl Default for DiagnosisSection {
    fn default() -> Self {
        Self {
            frequency_floor_pct: 0.25,
            branch_floor_pct: 1.0,
            level_floor_pct: 2.5,
            frf_floor_db: 0.5,
            free_free_damping_ratio_prior: [2e-4, 2e-2],
        }
    }
}

/// Where `spinrig run` takes its samples from.
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum DaemonSource {
    /// The config's simulated rig (`[simulator]`, `[test]`), paced at real time.
    #[default]
    Simulator,
    /// The `[can]` interface, decoded with the channels' CAN layouts.
    Can,
    /// An MCAP recording (`daemon.replay_file`), paced at `daemon.replay_speed` times real time.
    Replay,
}

/// How `spinrig run` acquires and what it shows live.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonSection {
    pub source: DaemonSource,
    /// Seconds between attempts to open the CAN interface when it is down or fails.
    pub can_retry_s: f64,
    /// The recording a `replay` source plays.
    pub replay_file: Option<std::path::PathBuf>,
    /// Pace of a `replay` source: 1 is real time.
    pub replay_speed: f64,
    /// Seconds of data the live analysis may be behind the source (a block waiting that long
    /// in the queue) before blocks are recorded but not analysed until it has caught up.
    pub max_analysis_lag_s: f64,
    pub live: LiveSection,
}

impl Default for DaemonSection {
    fn default() -> Self {
        Self {
            source: DaemonSource::Simulator,
            can_retry_s: 1.0,
            replay_file: None,
            replay_speed: 1.0,
            max_analysis_lag_s: 2.0,
            live: LiveSection::default(),
        }
    }
}

/// The Foxglove WebSocket live view of `spinrig run`.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LiveSection {
    pub enabled: bool,
    /// Address to listen on; 127.0.0.1 keeps it on this machine (an SSH tunnel reaches it).
    pub host: String,
    /// TCP port; 0 lets the system choose (it is logged).
    pub port: u16,
    /// Raw channels are decimated (peak-preserving) to about this rate for display.
    pub display_rate_hz: f64,
    /// Seconds of raw signal in one displayed message.
    pub display_block_s: f64,
}

impl Default for LiveSection {
    fn default() -> Self {
        Self {
            enabled: true,
            host: "127.0.0.1".into(),
            port: 8765,
            display_rate_hz: 2000.0,
            display_block_s: 0.1,
        }
    }
}
