//! The acquisition part of a rig config: sample rate and block size, the channels with their
//! ranges and CAN frame layouts, the CAN interface, the test the rig runs, and the simulator's
//! settings; with their validation.
//!
//! CAN frame layout (one CAN ID per channel, classic CAN or CAN FD): byte 0 is a sequence
//! counter that increases by one per frame of that ID and wraps at 256; then
//! `samples_per_frame` samples in `format` (`i16`, `i24` or `f32`, little endian). A sample's
//! engineering value is `raw * scale + offset`. Frames of a channel carry consecutive samples,
//! so a jump of the counter means samples were lost.

use super::Validator;
use crate::signal::ChannelRole;
use serde::Deserialize;

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DaqSection {
    /// Sample rate of every channel.
    pub sample_rate_hz: f64,
    /// Samples per recorded block.
    #[serde(default = "default_block_size")]
    pub block_size: usize,
}

fn default_block_size() -> usize {
    1024
}

impl Default for DaqSection {
    fn default() -> Self {
        Self {
            sample_rate_hz: 51_200.0,
            block_size: default_block_size(),
        }
    }
}

/// Sample format of a CAN payload.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleFormat {
    I16,
    I24,
    F32,
}

impl SampleFormat {
    pub fn bytes(self) -> usize {
        match self {
            SampleFormat::I16 => 2,
            SampleFormat::I24 => 3,
            SampleFormat::F32 => 4,
        }
    }
}

/// Where a channel's samples sit in CAN frames.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CanLayout {
    /// CAN identifier (11-bit up to 0x7FF, 29-bit above).
    pub id: u32,
    pub format: SampleFormat,
    pub samples_per_frame: usize,
    /// Engineering units per raw count.
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
}

impl CanLayout {
    /// Payload bytes of one frame: the sequence counter and the samples.
    pub fn payload_len(&self) -> usize {
        1 + self.samples_per_frame * self.format.bytes()
    }
}

/// One acquired channel.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelSpec {
    /// Topic name: `/daq/<name>`.
    pub name: String,
    pub role: ChannelRole,
    /// Engineering unit written into every block (`N`, `m/s^2`, `V`).
    pub unit: String,
    /// Full scale of the channel, +/- in engineering units: the ADC clips beyond it.
    pub range: f64,
    /// Sensor noise, RMS in engineering units (the simulator adds it).
    #[serde(default)]
    pub noise_rms: f64,
    /// Tacho channels: pulses a revolution (marks on the shaft), default 1.
    #[serde(default = "default_pulses_per_rev")]
    pub pulses_per_rev: u32,
    pub can: Option<CanLayout>,
}

fn default_pulses_per_rev() -> u32 {
    1
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CanSection {
    /// Interface name, e.g. `can0`.
    pub interface: String,
    /// CAN FD (64-byte payloads) rather than classic CAN (8 bytes).
    #[serde(default)]
    pub fd: bool,
}

/// The test the rig runs.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TestSpec {
    pub kind: crate::session::TestKind,
    /// Measurement point (by name) that is hit, for hammer tests.
    pub excitation_point: Option<String>,
    /// Measurement point (by name) of the accelerometer, for hammer tests.
    pub response_point: Option<String>,
}

/// Impact hammer of the simulated hammer test.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimHammer {
    /// Contact duration of the tip (half-sine pulse), 0.1-0.5 ms for metal to rubber tips.
    pub pulse_ms: f64,
    pub hits: usize,
    /// Time between hits is drawn uniformly from this range.
    pub spacing_s: [f64; 2],
    /// Peak force is drawn uniformly from this range.
    pub peak_force_n: [f64; 2],
    /// Share of hits that bounce back for a second, smaller hit.
    #[serde(default)]
    pub double_hit_rate: f64,
    /// Share of hits struck too hard for the force channel's range.
    #[serde(default)]
    pub overload_rate: f64,
    /// Damping ratio of each elastic free-free mode in order (the last one also for the
    /// modes above), for a rotor that damps otherwise than its materials' loss factors say:
    /// joints, glue and cables. Default: each mode's `eta / 2`.
    #[serde(default)]
    pub modal_damping_ratios: Vec<f64>,
}

/// One step of a speed profile: ramp to a speed at an acceleration, or hold.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, untagged)]
pub enum ProfileStep {
    Ramp {
        ramp_to_rpm: f64,
        /// Magnitude of the angular acceleration (up or down).
        rate_rad_s2: f64,
    },
    Hold {
        hold_s: f64,
    },
}

/// Spin-up settings of the simulator.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimRunup {
    pub profile: Vec<ProfileStep>,
    /// Speed at the start, before the first step.
    #[serde(default)]
    pub start_rpm: f64,
    /// 10-90 % rise time of the tacho edges.
    #[serde(default = "default_rise_us")]
    pub tacho_rise_time_us: f64,
    /// Share of a revolution the tacho is high.
    #[serde(default = "default_duty")]
    pub tacho_duty: f64,
    /// Tacho dropouts (the signal stays low for `tacho_dropout_s`), per second.
    #[serde(default)]
    pub tacho_dropouts_per_s: f64,
    #[serde(default = "default_dropout_s")]
    pub tacho_dropout_s: f64,
    /// Single-sample glitches on the tacho, per second.
    #[serde(default)]
    pub tacho_glitches_per_s: f64,
    /// 2X forcing as a rotating load `two_x_unbalance_ratio * U * (2 Omega)^2`, relative to the
    /// residual unbalance U: a stand-in for misalignment and the drive's 2X.
    #[serde(default = "default_two_x")]
    pub two_x_unbalance_ratio: f64,
    /// RMS of the broadband force on the active part (air, drive ripple) that makes the
    /// natural frequencies visible in a waterfall.
    #[serde(default = "default_broadband")]
    pub broadband_force_n: f64,
}

fn default_rise_us() -> f64 {
    2.0
}
fn default_duty() -> f64 {
    0.5
}
fn default_dropout_s() -> f64 {
    0.05
}
fn default_two_x() -> f64 {
    0.05
}
fn default_broadband() -> f64 {
    0.05
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimulatorSection {
    #[serde(default)]
    pub seed: u64,
    pub hammer: Option<SimHammer>,
    pub runup: Option<SimRunup>,
}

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
    pub live: LiveSection,
}

impl Default for DaemonSection {
    fn default() -> Self {
        Self {
            source: DaemonSource::Simulator,
            can_retry_s: 1.0,
            replay_file: None,
            replay_speed: 1.0,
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

/// Validation of the acquisition sections, called from `RigConfig::check`.
pub(crate) fn check(config: &super::RigConfig, v: &mut Validator) {
    let daq = &config.daq;
    v.positive("daq.sample_rate_hz", daq.sample_rate_hz);
    if !(16..=1 << 20).contains(&daq.block_size) {
        v.add(
            "daq.block_size",
            format!("{} is outside 16 to 1048576 samples", daq.block_size),
        );
    }
    v.unique("channels", config.channels.iter().map(|c| c.name.as_str()));
    let fd = config.can.as_ref().is_some_and(|c| c.fd);
    let max_payload = if fd { 64 } else { 8 };
    let mut ids = std::collections::BTreeMap::new();
    for (i, c) in config.channels.iter().enumerate() {
        let f = format!("channels[{i}]");
        if !c
            .name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
        {
            v.add(
                &format!("{f}.name"),
                format!("'{}' may hold only letters, digits, '_' and '-'", c.name),
            );
        }
        v.positive(&format!("{f}.range"), c.range);
        v.non_negative(&format!("{f}.noise_rms"), c.noise_rms);
        if !(1..=360).contains(&c.pulses_per_rev) {
            v.add(
                &format!("{f}.pulses_per_rev"),
                format!("{} is outside 1 to 360", c.pulses_per_rev),
            );
        }
        if let Some(can) = &c.can {
            if can.id > 0x1FFF_FFFF {
                v.add(
                    &format!("{f}.can.id"),
                    format!("{:#x} is above the 29-bit maximum", can.id),
                );
            }
            if let Some(other) = ids.insert(can.id, i) {
                v.add(
                    &format!("{f}.can.id"),
                    format!("{:#x} is also used by channels[{other}]", can.id),
                );
            }
            if can.samples_per_frame == 0 {
                v.add(&format!("{f}.can.samples_per_frame"), "must be at least 1");
            } else if can.payload_len() > max_payload {
                v.add(
                    &format!("{f}.can.samples_per_frame"),
                    format!(
                        "{} {} samples and the counter byte need {} bytes; a {} frame holds {max_payload}",
                        can.samples_per_frame,
                        format!("{:?}", can.format).to_lowercase(),
                        can.payload_len(),
                        if fd { "CAN FD" } else { "classic CAN" }
                    ),
                );
            }
            if !(can.scale.is_finite() && can.scale != 0.0) {
                v.add(
                    &format!("{f}.can.scale"),
                    format!("must be finite and non-zero, got {}", can.scale),
                );
            }
            if !can.offset.is_finite() {
                v.add(&format!("{f}.can.offset"), "must be finite");
            }
        }
    }
    let d = &config.daemon;
    v.positive("daemon.can_retry_s", d.can_retry_s);
    v.positive("daemon.live.display_rate_hz", d.live.display_rate_hz);
    v.positive("daemon.live.display_block_s", d.live.display_block_s);
    if d.live.host.trim().is_empty() {
        v.add("daemon.live.host", "must not be empty");
    }
    v.positive("daemon.replay_speed", d.replay_speed);
    if d.source == DaemonSource::Replay && d.replay_file.is_none() {
        v.add(
            "daemon.replay_file",
            "required when daemon.source = \"replay\"",
        );
    }
    if d.source == DaemonSource::Can {
        if config.can.is_none() {
            v.add(
                "daemon.source",
                "'can' needs a [can] section naming the interface",
            );
        }
        if !config.channels.iter().any(|c| c.can.is_some()) {
            v.add(
                "daemon.source",
                "'can' needs at least one channel with a CAN layout (channels[].can)",
            );
        }
        if config.test.is_none() {
            v.add(
                "daemon.source",
                "'can' needs a [test] section saying which test runs",
            );
        }
    }
    if let Some(can) = &config.can
        && can.interface.trim().is_empty()
    {
        v.add("can.interface", "must not be empty");
    }
    let has_role = |r: ChannelRole| config.channels.iter().any(|c| c.role == r);
    if let Some(t) = &config.test {
        let point = |v: &mut Validator, field: &str, name: &Option<String>| match name {
            None => v.add(field, "required for a hammer test"),
            Some(n) if !config.measurement_points.iter().any(|p| &p.name == n) => {
                let known: Vec<&str> = config
                    .measurement_points
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect();
                v.add(
                    field,
                    format!(
                        "unknown measurement point '{n}' (defined: {})",
                        known.join(", ")
                    ),
                );
            }
            Some(_) => {}
        };
        match t.kind {
            crate::session::TestKind::Hammer => {
                point(v, "test.excitation_point", &t.excitation_point);
                point(v, "test.response_point", &t.response_point);
                for (role, what) in [
                    (ChannelRole::Force, "force"),
                    (ChannelRole::Response, "response"),
                ] {
                    if !has_role(role) {
                        v.add(
                            "channels",
                            format!("a hammer test needs a channel with role = \"{what}\""),
                        );
                    }
                }
            }
            crate::session::TestKind::Runup => {
                if !config.is_supported() {
                    v.add("test.kind", "a run-up needs a supported rotor (supports)");
                }
                if !has_role(ChannelRole::Tacho) && !has_role(ChannelRole::Response) {
                    v.add("channels", "a run-up needs a tacho or a response channel");
                }
                if !config.rig.case_mass_kg.is_some_and(|m| m > 0.0) {
                    v.add(
                        "rig.case_mass_kg",
                        "required (positive) for a run-up: the case accelerometer sits on it",
                    );
                }
            }
        }
    }
    let h = &config.processing.hammer;
    let f = "processing.hammer";
    v.positive(&format!("{f}.trigger_level_n"), h.trigger_level_n);
    if !(64..=1 << 20).contains(&h.record_samples) {
        v.add(
            &format!("{f}.record_samples"),
            format!("{} is outside 64 to 1048576", h.record_samples),
        );
    }
    if h.pretrigger_samples >= h.record_samples / 2 {
        v.add(
            &format!("{f}.pretrigger_samples"),
            "must be less than half the record",
        );
    }
    v.positive(&format!("{f}.force_window_ms"), h.force_window_ms);
    v.positive(&format!("{f}.exponential_tau_s"), h.exponential_tau_s);
    range(v, &format!("{f}.band_hz"), h.band_hz);
    if h.band_hz[1] >= 0.5 * daq.sample_rate_hz {
        v.add(
            &format!("{f}.band_hz"),
            format!("{} Hz is above the Nyquist frequency", h.band_hz[1]),
        );
    }
    share(v, &format!("{f}.min_coherence"), h.min_coherence);
    range(v, &format!("{f}.force_limits_n"), h.force_limits_n);
    v.positive(&format!("{f}.tolerance_pct"), h.tolerance_pct);
    let r = &config.processing.runup;
    let f = "processing.runup";
    v.positive(&format!("{f}.waterfall_step_rpm"), r.waterfall_step_rpm);
    if let Some(t) = r.waterfall_step_s {
        v.positive(&format!("{f}.waterfall_step_s"), t);
    }
    if !(256..=1 << 18).contains(&r.waterfall_frame) {
        v.add(
            &format!("{f}.waterfall_frame"),
            format!("{} is outside 256 to 262144", r.waterfall_frame),
        );
    }
    v.positive(&format!("{f}.waterfall_max_hz"), r.waterfall_max_hz);
    if r.order_block_revs < 2 {
        v.add(&format!("{f}.order_block_revs"), "must be at least 2");
    }
    v.positive(&format!("{f}.order_max_block_s"), r.order_max_block_s);
    v.non_negative(&format!("{f}.min_phase_shift_deg"), r.min_phase_shift_deg);
    v.non_negative(&format!("{f}.burst_margin_pct"), r.burst_margin_pct);
    let d = &config.diagnosis;
    let f = "diagnosis";
    v.positive(&format!("{f}.frequency_floor_pct"), d.frequency_floor_pct);
    v.positive(&format!("{f}.branch_floor_pct"), d.branch_floor_pct);
    v.positive(&format!("{f}.level_floor_pct"), d.level_floor_pct);
    v.positive(&format!("{f}.frf_floor_db"), d.frf_floor_db);
    let [lo, hi] = d.free_free_damping_ratio_prior;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi && hi < 1.0) {
        v.add(
            &format!("{f}.free_free_damping_ratio_prior"),
            format!("[{lo}, {hi}] is no range within (0, 1)"),
        );
    }
    let a = &config.acceptance;
    let f = "acceptance";
    v.positive(
        &format!("{f}.critical_speed_tolerance_pct"),
        a.critical_speed_tolerance_pct,
    );
    v.non_negative(
        &format!("{f}.min_separation_margin_pct"),
        a.min_separation_margin_pct,
    );
    v.positive(&format!("{f}.max_one_x"), a.max_one_x);
    v.positive(
        &format!("{f}.max_balance_grade_mm_s"),
        a.max_balance_grade_mm_s,
    );
    if let Some(sim) = &config.simulator {
        if let Some(h) = &sim.hammer {
            let f = "simulator.hammer";
            if !(0.05..=5.0).contains(&h.pulse_ms) {
                v.add(
                    &format!("{f}.pulse_ms"),
                    format!("{} ms is outside 0.05 to 5 ms", h.pulse_ms),
                );
            }
            for (i, &z) in h.modal_damping_ratios.iter().enumerate() {
                if !(z.is_finite() && z > 0.0 && z < 0.5) {
                    v.add(
                        &format!("{f}.modal_damping_ratios[{i}]"),
                        format!("{z} is outside (0, 0.5)"),
                    );
                }
            }
            if h.hits == 0 || h.hits > 10_000 {
                v.add(
                    &format!("{f}.hits"),
                    format!("{} is outside 1 to 10000", h.hits),
                );
            }
            range(v, &format!("{f}.spacing_s"), h.spacing_s);
            range(v, &format!("{f}.peak_force_n"), h.peak_force_n);
            if h.spacing_s[0] * 1e3 < 4.0 * h.pulse_ms {
                v.add(
                    &format!("{f}.spacing_s"),
                    "hits must be further apart than the pulse",
                );
            }
            share(v, &format!("{f}.double_hit_rate"), h.double_hit_rate);
            share(v, &format!("{f}.overload_rate"), h.overload_rate);
        }
        if let Some(r) = &sim.runup {
            let f = "simulator.runup";
            if r.profile.is_empty() {
                v.add(&format!("{f}.profile"), "needs at least one step");
            }
            let max_rpm = config.rig.max_speed_rpm.unwrap_or(f64::INFINITY);
            v.non_negative(&format!("{f}.start_rpm"), r.start_rpm);
            for (i, s) in r.profile.iter().enumerate() {
                let g = format!("{f}.profile[{i}]");
                match s {
                    ProfileStep::Ramp {
                        ramp_to_rpm,
                        rate_rad_s2,
                    } => {
                        v.non_negative(&format!("{g}.ramp_to_rpm"), *ramp_to_rpm);
                        if *ramp_to_rpm > max_rpm {
                            v.add(
                                &format!("{g}.ramp_to_rpm"),
                                format!("{ramp_to_rpm} rpm is above rig.max_speed_rpm ({max_rpm})"),
                            );
                        }
                        v.positive(&format!("{g}.rate_rad_s2"), *rate_rad_s2);
                    }
                    ProfileStep::Hold { hold_s } => v.non_negative(&format!("{g}.hold_s"), *hold_s),
                }
            }
            v.positive(&format!("{f}.tacho_rise_time_us"), r.tacho_rise_time_us);
            if !(r.tacho_duty > 0.0 && r.tacho_duty < 1.0) {
                v.add(
                    &format!("{f}.tacho_duty"),
                    format!("{} is outside (0, 1)", r.tacho_duty),
                );
            }
            v.non_negative(&format!("{f}.tacho_dropouts_per_s"), r.tacho_dropouts_per_s);
            v.positive(&format!("{f}.tacho_dropout_s"), r.tacho_dropout_s);
            v.non_negative(&format!("{f}.tacho_glitches_per_s"), r.tacho_glitches_per_s);
            v.non_negative(
                &format!("{f}.two_x_unbalance_ratio"),
                r.two_x_unbalance_ratio,
            );
            v.non_negative(&format!("{f}.broadband_force_n"), r.broadband_force_n);
        }
    }
}

fn range(v: &mut Validator, field: &str, r: [f64; 2]) {
    if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
        v.add(
            field,
            format!("[{}, {}] must be positive and ascending", r[0], r[1]),
        );
    }
}

fn share(v: &mut Validator, field: &str, x: f64) {
    if !(0.0..=1.0).contains(&x) {
        v.add(field, format!("{x} is outside 0 to 1"));
    }
}
