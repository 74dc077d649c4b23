//! Shaft speed without a tacho: the 1X line of the case accelerometer, tracked through the
//! run-up. Frames of `frame` samples (Hann window) every `hop` samples; the strongest line in
//! the search range (the whole `[min, max]` band until a line is found, then +/-10 % around the
//! last one) is taken when it stands `min_snr_db` above the median level of the range and 10 dB
//! above the spectrum 8 bins either side (a line, not a resonance hump), and its
//! frequency refined to a fraction of a bin by a parabola through the log magnitudes (the
//! Gaussian interpolation, a bias under 1 % of a bin for a Hann window).

use super::tacho::{SpeedEstimate, SpeedSource};
use realfft::{RealFftPlanner, RealToComplex};
use std::collections::VecDeque;
use std::sync::Arc;

#[derive(Clone, Debug, PartialEq)]
pub struct VibrationSpeedSettings {
    pub frame: usize,
    pub hop: usize,
    pub min_freq_hz: f64,
    pub max_freq_hz: f64,
    pub min_snr_db: f64,
    /// Half-width of the tracking window around the last line, as a share of its frequency.
    pub track_share: f64,
}

impl Default for VibrationSpeedSettings {
    fn default() -> Self {
        Self {
            frame: 8192,
            hop: 2048,
            min_freq_hz: 20.0,
            max_freq_hz: 2600.0,
            min_snr_db: 20.0,
            track_share: 0.1,
        }
    }
}

pub struct VibrationSpeed {
    settings: VibrationSpeedSettings,
    sample_rate_hz: f64,
    fft: Arc<dyn RealToComplex<f64>>,
    window: Vec<f64>,
    buffer: VecDeque<f64>,
    since_last: usize,
    next_index: Option<u64>,
    track_hz: Option<f64>,
    input: Vec<f64>,
    output: Vec<crate::fem::eigen::C64>,
    /// Spectrum magnitude to sinusoid amplitude: 2 / (sum of the window).
    amplitude_gain: f64,
}

impl VibrationSpeed {
    pub fn new(settings: VibrationSpeedSettings, sample_rate_hz: f64) -> Self {
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(settings.frame);
        let n = settings.frame;
        let window: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        Self {
            amplitude_gain: 2.0 / window.iter().sum::<f64>(),
            input: fft.make_input_vec(),
            output: fft.make_output_vec(),
            fft,
            window,
            buffer: VecDeque::with_capacity(n + 1),
            since_last: 0,
            next_index: None,
            track_hz: None,
            settings,
            sample_rate_hz,
        }
    }

    /// Keeps the frame buffer current without estimating (while another source gives the
    /// speed, `known_hz` the shaft frequency it gives), so that estimates can start at once,
    /// tracking from there, when they are needed.
    pub fn push_idle(&mut self, first: u64, samples: &[f32], known_hz: Option<f64>) {
        if self.next_index.is_some_and(|i| i != first) {
            self.buffer.clear();
        }
        self.next_index = Some(first + samples.len() as u64);
        self.track_hz = known_hz;
        let n = self.settings.frame;
        self.buffer.extend(samples.iter().map(|&x| f64::from(x)));
        if self.buffer.len() > n {
            let extra = self.buffer.len() - n;
            self.buffer.drain(..extra);
        }
        self.since_last = self.settings.hop;
    }

    /// Feeds accelerometer samples from index `first`; estimates go to `out`.
    pub fn push(&mut self, first: u64, samples: &[f32], out: &mut Vec<SpeedEstimate>) {
        if self.next_index.is_some_and(|i| i != first) {
            self.buffer.clear();
            self.track_hz = None;
        }
        self.next_index = Some(first + samples.len() as u64);
        let n = self.settings.frame;
        for (k, &x) in samples.iter().enumerate() {
            self.buffer.push_back(f64::from(x));
            if self.buffer.len() > n {
                self.buffer.pop_front();
            }
            self.since_last += 1;
            if self.buffer.len() == n && self.since_last >= self.settings.hop {
                self.since_last = 0;
                let centre = (first + k as u64) as f64 + 1.0 - n as f64 / 2.0;
                if let Some(e) = self.frame_estimate(centre / self.sample_rate_hz) {
                    out.push(e);
                }
            }
        }
    }

    fn frame_estimate(&mut self, time_s: f64) -> Option<SpeedEstimate> {
        let s = &self.settings;
        for (i, (x, w)) in self.buffer.iter().zip(&self.window).enumerate() {
            self.input[i] = x * w;
        }
        self.fft.process(&mut self.input, &mut self.output).ok()?;
        let df = self.sample_rate_hz / s.frame as f64;
        let (lo_hz, hi_hz) = match self.track_hz {
            Some(f) => (f * (1.0 - s.track_share), f * (1.0 + s.track_share)),
            None => (s.min_freq_hz, s.max_freq_hz),
        };
        let lo = ((lo_hz / df).floor() as usize).max(2);
        let hi = ((hi_hz / df).ceil() as usize).min(self.output.len() - 2);
        if hi <= lo + 4 {
            return None;
        }
        let power: Vec<f64> = self.output[lo..=hi].iter().map(|c| c.norm_sqr()).collect();
        let (peak, &p) = power.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        let mut scratch = power.clone();
        let mid = scratch.len() / 2;
        let (_, &mut median, _) = scratch.select_nth_unstable_by(mid, f64::total_cmp);
        let median = median.max(f64::MIN_POSITIVE);
        if 10.0 * (p / median).log10() < s.min_snr_db {
            self.track_hz = None;
            return None;
        }
        let k = lo + peak;
        // a line, not a resonance hump: 10 dB above the spectrum 8 bins either side
        let side = |j: usize| self.output.get(j).map_or(0.0, |c| c.norm_sqr());
        if p < 10.0 * side(k.saturating_sub(8)).max(side(k + 8)) {
            self.track_hz = None;
            return None;
        }
        let (a, b, c) = (
            self.output[k - 1].norm_sqr().max(f64::MIN_POSITIVE).ln(),
            p.max(f64::MIN_POSITIVE).ln(),
            self.output[k + 1].norm_sqr().max(f64::MIN_POSITIVE).ln(),
        );
        let d = (0.5 * (a - c) / (a - 2.0 * b + c)).clamp(-0.5, 0.5);
        let f = (k as f64 + d) * df;
        self.track_hz = Some(f);
        // the parabola's top in log power, i.e. the line's amplitude between bins
        let top_ln_power = b - 0.25 * (a - c) * d;
        Some(SpeedEstimate {
            source: SpeedSource::Vibration,
            time_s,
            speed_rpm: 60.0 * f,
            std_rpm: None,
            line_amplitude: Some((0.5 * top_ln_power).exp() * self.amplitude_gain),
        })
    }
}
