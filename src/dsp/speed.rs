//! One speed stream from the tacho and the accelerometer's 1X line: tacho estimates whenever
//! the tacho gives them, the vibration estimate when it has given no edge for `stale_s` (a
//! dropout, a dead sensor, a drive without position feedback). The tacho's freshness is its
//! last edge, not its last estimate: an estimate is centred on 33 edges, a third of a second
//! and more behind the edges below 3000 rpm. Every estimate carries its source.

use super::tacho::{SpeedEstimate, TachoEdge, TachoEvent, TachoProcessor, TachoSettings};
use super::vibration_speed::{VibrationSpeed, VibrationSpeedSettings};
use crate::proto::SampleBlock;

pub struct SpeedMonitor {
    tacho_channel: Option<String>,
    accel_channel: Option<String>,
    tacho: TachoProcessor,
    vibration: VibrationSpeed,
    stale_s: f64,
    /// The tacho's last accepted edge, s.
    last_tacho_s: Option<f64>,
    last_tacho_rpm: Option<f64>,
    tacho_out: Vec<SpeedEstimate>,
    vibration_out: Vec<SpeedEstimate>,
}

impl SpeedMonitor {
    pub fn new(
        tacho_channel: Option<&str>,
        accel_channel: Option<&str>,
        sample_rate_hz: f64,
        pulses_per_rev: u32,
    ) -> Self {
        Self {
            tacho_channel: tacho_channel.map(str::to_string),
            accel_channel: accel_channel.map(str::to_string),
            tacho: TachoProcessor::new(
                TachoSettings {
                    pulses_per_rev,
                    ..Default::default()
                },
                sample_rate_hz,
            ),
            vibration: VibrationSpeed::new(VibrationSpeedSettings::default(), sample_rate_hz),
            stale_s: 0.2,
            last_tacho_s: None,
            last_tacho_rpm: None,
            tacho_out: Vec::new(),
            vibration_out: Vec::new(),
        }
    }

    /// The tacho edges accepted since the last call (the phase reference of order tracking).
    pub fn drain_edges(&mut self) -> std::vec::Drain<'_, TachoEdge> {
        self.tacho.drain_edges()
    }

    pub fn pulses_per_rev(&self) -> u32 {
        self.tacho.pulses_per_rev()
    }

    /// Feeds a block of either channel; estimates and tacho events go to the outputs.
    pub fn push(
        &mut self,
        block: &SampleBlock,
        out: &mut Vec<SpeedEstimate>,
        events: &mut Vec<TachoEvent>,
    ) {
        if self.tacho_channel.as_deref() == Some(block.channel.as_str()) {
            self.tacho.push(
                block.first_sample,
                &block.samples,
                &mut self.tacho_out,
                events,
            );
            self.last_tacho_s = self.tacho.last_edge_s();
            for e in self.tacho_out.drain(..) {
                self.last_tacho_rpm = Some(e.speed_rpm);
                out.push(e);
            }
        } else if self.accel_channel.as_deref() == Some(block.channel.as_str()) {
            let end_s = (block.first_sample + block.samples.len() as u64) as f64
                / block.sample_rate_hz.max(f64::MIN_POSITIVE);
            if self
                .last_tacho_s
                .is_some_and(|t| end_s - t < 0.5 * self.stale_s)
            {
                // the tacho is fresh: no spectra needed, only the buffer kept ready
                let hz = self.last_tacho_rpm.map(|v| v / 60.0);
                self.vibration
                    .push_idle(block.first_sample, &block.samples, hz);
                return;
            }
            self.vibration
                .push(block.first_sample, &block.samples, &mut self.vibration_out);
            for e in self.vibration_out.drain(..) {
                let tacho_fresh = self
                    .last_tacho_s
                    .is_some_and(|t| e.time_s - t < self.stale_s);
                if !tacho_fresh {
                    out.push(e);
                }
            }
        }
    }
}
