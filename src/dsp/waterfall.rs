//! Waterfall map: amplitude spectra of a response channel taken at speed steps (every
//! `step_rpm` of speed change, for run-ups and coast-downs alike) or at time steps, each row
//! stamped with the speed at its centre. Hann window, scaled so that a sinusoid of amplitude A
//! reads A at its bin; the FFT is planned once and its buffers reused.

use crate::fem::eigen::C64;
use realfft::{RealFftPlanner, RealToComplex};
use std::collections::VecDeque;
use std::sync::Arc;

/// When a row is taken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WaterfallStep {
    SpeedRpm(f64),
    TimeS(f64),
}

#[derive(Clone, Debug, PartialEq)]
pub struct WaterfallSettings {
    pub step: WaterfallStep,
    pub frame: usize,
    pub max_freq_hz: f64,
}

/// One row of the map.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct WaterfallRow {
    /// Centre of the frame from acquisition start, s.
    pub time_s: f64,
    pub speed_rpm: f64,
    pub freq_step_hz: f64,
    /// Peak amplitude per bin from 0 Hz, channel units.
    pub amplitude: Vec<f32>,
}

pub struct Waterfall {
    settings: WaterfallSettings,
    sample_rate_hz: f64,
    fft: Arc<dyn RealToComplex<f64>>,
    window: Vec<f64>,
    gain: f64,
    buffer: VecDeque<f32>,
    next_index: Option<u64>,
    last_row: Option<(f64, f64)>,
    input: Vec<f64>,
    output: Vec<C64>,
    bins: usize,
}

impl Waterfall {
    pub fn new(settings: WaterfallSettings, sample_rate_hz: f64) -> Self {
        let n = settings.frame.max(16);
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(n);
        let window: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let gain = 2.0 / window.iter().sum::<f64>();
        let df = sample_rate_hz / n as f64;
        let bins = ((settings.max_freq_hz / df).floor() as usize + 1).min(n / 2 + 1);
        Self {
            input: fft.make_input_vec(),
            output: fft.make_output_vec(),
            fft,
            window,
            gain,
            buffer: VecDeque::with_capacity(n + 1),
            next_index: None,
            last_row: None,
            bins,
            settings: WaterfallSettings {
                frame: n,
                ..settings
            },
            sample_rate_hz,
        }
    }

    pub fn freq_step_hz(&self) -> f64 {
        self.sample_rate_hz / self.settings.frame as f64
    }

    /// Feeds samples from index `first` with the current speed (`None` while unknown): a row,
    /// when one is due.
    pub fn push(
        &mut self,
        first: u64,
        samples: &[f32],
        speed_rpm: Option<f64>,
    ) -> Option<WaterfallRow> {
        if self.next_index.is_some_and(|i| i != first) {
            self.buffer.clear();
        }
        self.next_index = Some(first + samples.len() as u64);
        let n = self.settings.frame;
        self.buffer.extend(samples);
        if self.buffer.len() > n {
            let extra = self.buffer.len() - n;
            self.buffer.drain(..extra);
        }
        if self.buffer.len() < n {
            return None;
        }
        let end = first + samples.len() as u64;
        let time_s = (end as f64 - 0.5 * n as f64) / self.sample_rate_hz;
        let due = match (self.settings.step, self.last_row, speed_rpm) {
            (WaterfallStep::SpeedRpm(_), _, None) => false,
            (WaterfallStep::SpeedRpm(step), None, Some(v)) => v >= 0.5 * step,
            (WaterfallStep::SpeedRpm(step), Some((_, last)), Some(v)) => (v - last).abs() >= step,
            (WaterfallStep::TimeS(_), None, _) => true,
            (WaterfallStep::TimeS(step), Some((t, _)), _) => time_s - t >= step,
        };
        if !due {
            return None;
        }
        let speed = speed_rpm.unwrap_or(f64::NAN);
        self.last_row = Some((time_s, speed));
        for (i, (x, w)) in self.buffer.iter().zip(&self.window).enumerate() {
            self.input[i] = f64::from(*x) * w;
        }
        self.fft.process(&mut self.input, &mut self.output).ok()?;
        Some(WaterfallRow {
            time_s,
            speed_rpm: speed,
            freq_step_hz: self.freq_step_hz(),
            amplitude: self.output[..self.bins]
                .iter()
                // |c| without hypot's guard against overflow, which these magnitudes never
                // need (hypot is several times slower)
                .map(|c| (c.norm_sqr().sqrt() * self.gain) as f32)
                .collect(),
        })
    }
}

/// Resonance humps of a row: frequencies of local maxima of the power spectrum smoothed over
/// `+/- smooth_hz` (one frame's periodogram scatters by its own size; the humps of these damped
/// modes are hundreds of Hz wide) that are the largest within `+/- half_width_hz`, stand
/// `min_ratio` above the row's median and lie off the shaft orders 1X to 4X (by 3 %, and by
/// more than the smoothing spreads a line) and above `min_hz`. The measured points of a Campbell diagram.
pub fn row_peaks(
    row: &WaterfallRow,
    smooth_hz: f64,
    half_width_hz: f64,
    min_ratio: f64,
    min_hz: f64,
) -> Vec<f64> {
    let a = &row.amplitude;
    let n = a.len();
    let bins = |hz: f64| (hz / row.freq_step_hz.max(f64::MIN_POSITIVE)).round() as usize;
    let (w, half_width) = (bins(smooth_hz), bins(half_width_hz).max(1));
    if n < 2 * half_width + 5 {
        return Vec::new();
    }
    // running sum of power for the smoothing
    let mut cumulative = Vec::with_capacity(n + 1);
    cumulative.push(0.0);
    for &x in a {
        let last = cumulative[cumulative.len() - 1];
        cumulative.push(last + f64::from(x) * f64::from(x));
    }
    let smooth: Vec<f64> = (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(w), (i + w + 1).min(n));
            (cumulative[hi] - cumulative[lo]) / (hi - lo) as f64
        })
        .collect();
    let mut scratch = smooth.clone();
    let (_, &mut median, _) = scratch.select_nth_unstable_by(n / 2, f64::total_cmp);
    let shaft_hz = row.speed_rpm / 60.0;
    let mut out = Vec::new();
    for i in 1..n - 1 {
        let f = i as f64 * row.freq_step_hz;
        if f < min_hz || smooth[i] < min_ratio * median {
            continue;
        }
        let (lo, hi) = (i.saturating_sub(half_width), (i + half_width + 1).min(n));
        if smooth[lo..hi].iter().any(|&x| x > smooth[i]) {
            continue;
        }
        // off the orders by 3 %, and by more than the smoothing spreads a line
        let guard_hz = smooth_hz + 4.0 * row.freq_step_hz;
        let on_order = shaft_hz.is_finite()
            && (1..=4).any(|k| {
                let fk = k as f64 * shaft_hz;
                (f - fk).abs() <= (0.03 * fk).max(guard_hz)
            });
        if !on_order {
            out.push(f);
        }
    }
    out
}

/// A natural-frequency branch of the waterfall: resonance humps (`row_peaks`) of many rows at
/// one frequency, the measured trace of a Campbell diagram's line.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct WaterfallBranch {
    /// Median speed and median frequency of its points.
    pub speed_rpm: f64,
    pub freq_hz: f64,
    /// Scatter of its points' frequencies (1.4826 times the median absolute deviation).
    pub scatter_hz: f64,
    pub points: usize,
}

/// Share of a frequency within which neighbouring humps belong to one branch.
const BRANCH_GAP_SHARE: f64 = 0.03;

/// The branches of the humps `peaks` (`(speed rpm, Hz)`): humps sorted by frequency fall into
/// one branch while each is within 3 % of the one before; a branch holds at least
/// `min_points` humps (a line seen in a few rows is noise, not a mode).
pub fn branches(peaks: &[(f64, f64)], min_points: usize) -> Vec<WaterfallBranch> {
    let mut sorted: Vec<(f64, f64)> = peaks
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    sorted.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=sorted.len() {
        let split =
            i == sorted.len() || sorted[i].1 - sorted[i - 1].1 > BRANCH_GAP_SHARE * sorted[i - 1].1;
        if !split {
            continue;
        }
        let group = &sorted[start..i];
        start = i;
        if group.len() < min_points.max(3) {
            continue;
        }
        let mut speeds: Vec<f64> = group.iter().map(|p| p.0).collect();
        let mut freqs: Vec<f64> = group.iter().map(|p| p.1).collect();
        let freq_hz = super::median(&mut freqs).unwrap_or(f64::NAN);
        let mut dev: Vec<f64> = freqs.iter().map(|f| (f - freq_hz).abs()).collect();
        out.push(WaterfallBranch {
            speed_rpm: super::median(&mut speeds).unwrap_or(f64::NAN),
            freq_hz,
            scatter_hz: 1.4826 * super::median(&mut dev).unwrap_or(f64::NAN),
            points: group.len(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn humps_at_two_frequencies_make_two_branches_and_a_stray_one_none() {
        let mut peaks = Vec::new();
        for i in 0..40 {
            let rpm = 1000.0 * i as f64;
            // a branch rising 1 Hz per krpm about 3600 Hz, one flat at 5450 Hz +/- 10 Hz
            peaks.push((rpm, 3600.0 + 0.001 * rpm));
            peaks.push((rpm, 5450.0 + if i % 2 == 0 { 10.0 } else { -10.0 }));
        }
        peaks.push((5000.0, 1200.0));
        let b = branches(&peaks, 8);
        assert_eq!(b.len(), 2, "{b:?}");
        assert!((b[0].freq_hz - 3619.5).abs() < 1e-9, "{b:?}");
        assert!((b[0].speed_rpm - 19_500.0).abs() < 1e-9);
        assert_eq!(b[0].points, 40);
        assert!((b[1].freq_hz - 5450.0).abs() < 1e-9);
        // MAD of +/-10 is 10
        assert!((b[1].scatter_hz - 14.826).abs() < 1e-9);
    }

    #[test]
    fn a_sinusoid_reads_its_amplitude_and_rows_follow_speed_steps() {
        let fs = 51_200.0;
        let mut w = Waterfall::new(
            WaterfallSettings {
                step: WaterfallStep::SpeedRpm(1000.0),
                frame: 8192,
                max_freq_hz: 10_000.0,
            },
            fs,
        );
        let f = 1000.0; // exactly on bin 160
        let mut rows = Vec::new();
        for b in 0..200u64 {
            let x: Vec<f32> = (0..1024)
                .map(|i| {
                    let t = (b * 1024 + i) as f64 / fs;
                    (3.0 * (2.0 * std::f64::consts::PI * f * t).sin()) as f32
                })
                .collect();
            let speed = 250.0 * b as f64; // rpm, rising
            if let Some(r) = w.push(b * 1024, &x, Some(speed)) {
                rows.push(r);
            }
        }
        assert!(rows.len() >= 45, "{} rows", rows.len());
        for pair in rows.windows(2) {
            assert!((pair[1].speed_rpm - pair[0].speed_rpm - 1000.0).abs() < 1.0);
        }
        let r = &rows[10];
        assert_eq!(r.amplitude.len(), 1601);
        assert!(
            (f64::from(r.amplitude[160]) - 3.0).abs() < 1e-3,
            "{}",
            r.amplitude[160]
        );
    }
}
