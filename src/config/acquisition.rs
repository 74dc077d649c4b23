//! The acquisition part of a rig config: sample rate and block size, the channels with their
//! ranges and CAN frame layouts, the CAN interface, the test the rig runs, and the simulator's
//! settings (validated in `check_sessions`).
//!
//! CAN frame layout (one CAN ID per channel, classic CAN or CAN FD): byte 0 is a sequence
//! counter that increases by one per frame of that ID and wraps at 256; then
//! `samples_per_frame` samples in `format` (`i16`, `i24` or `f32`, little endian). A sample's
//! engineering value is `raw * scale + offset`. Frames of a channel carry consecutive samples,
//! so a jump of the counter means samples were lost.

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
    /// The rotor's own unbalance (default: the design grade of `[unbalance]`, equal in each
    /// plane, at angles drawn from the seed).
    pub unbalance: Option<SimUnbalance>,
    /// Masses on the correction planes: a trial mass, corrections made.
    #[serde(default)]
    pub masses: Vec<SimMass>,
}

/// The simulated rotor's unbalance, per plane of `unbalance.planes_mm`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimUnbalance {
    /// Equal amounts in the planes that make this balance grade, mm/s ...
    pub grade_mm_s: Option<f64>,
    /// ... or each plane's amount, g mm.
    pub amount_g_mm: Option<Vec<f64>>,
    /// Each plane's angle on the rotor from the tacho mark, degrees (default: drawn from
    /// `angle_seed`).
    pub angle_deg: Option<Vec<f64>>,
    /// The seed the angles are drawn from (default: the session's): one rotor, many runs.
    pub angle_seed: Option<u64>,
}

/// A mass on a correction plane of the simulated rotor.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimMass {
    /// 1-based, in the order of `unbalance.planes_mm`.
    pub plane: usize,
    pub mass_mg: f64,
    /// On the rotor from the tacho mark, degrees.
    pub angle_deg: f64,
    /// Default: the plane's `balancing.radius_mm`.
    pub radius_mm: Option<f64>,
    /// Removed (drilled away) rather than added.
    #[serde(default)]
    pub removed: bool,
    /// A trial mass: recorded in the session metadata (`trial_mass`) for `spinrig balance`.
    #[serde(default)]
    pub trial: bool,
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
