//! Impact hits, block by block: pairing the force and response streams by sample index, the
//! trigger on the force (level, pretrigger, record length), and the per-hit checks that need no
//! average (overload, double hit, force limits). Coherence checks need the average and live
//! with the FRF estimator.
//!
//! Double-hit rule: the pulse is the run around the force peak down to 1 % of the peak; any
//! later sample of the record above 3 % of the peak (and above 8 noise sigmas, the noise taken
//! from the pretrigger) is a second hit. A smooth pulse, however long (soft tips), falls below
//! 1 % once and stays there, so it raises no alarm; a bounce of 5 % is caught.

use crate::signal::first_where;

/// What the trigger needs to know.
#[derive(Clone, Debug, PartialEq)]
pub struct TriggerSettings {
    /// Force that starts a record, N.
    pub level_n: f64,
    pub pretrigger_samples: usize,
    pub record_samples: usize,
    /// Full scale of the channels: a sample at 99 % of it is an overload.
    pub force_range_n: f64,
    pub response_range: f64,
    /// Peak force accepted, N.
    pub force_limits_n: [f64; 2],
}

/// Why a hit was rejected.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "reason", content = "detail")]
pub enum Rejection {
    ForceOverload,
    ResponseOverload,
    DoubleHit {
        second_peak_ratio: f64,
        after_ms: f64,
    },
    ForceOutOfLimits {
        peak_n: f64,
    },
    /// A gap in either stream inside the record.
    Gap,
    /// NaN or infinite samples inside the record (a sensor or DAQ fault).
    NonFinite {
        samples: usize,
    },
    LowCoherence {
        worst: f64,
        at_hz: f64,
    },
}

impl Rejection {
    pub fn text(&self) -> String {
        match self {
            Rejection::ForceOverload => "force overload (clipped at the channel's range)".into(),
            Rejection::ResponseOverload => {
                "response overload (clipped at the channel's range)".into()
            }
            Rejection::DoubleHit {
                second_peak_ratio,
                after_ms,
            } => format!(
                "double hit: a second peak of {:.0} % {after_ms:.2} ms after the first",
                100.0 * second_peak_ratio
            ),
            Rejection::ForceOutOfLimits { peak_n } => {
                format!("peak force {peak_n:.1} N outside the configured limits")
            }
            Rejection::Gap => "samples missing inside the record".into(),
            Rejection::NonFinite { samples } => {
                format!("{samples} NaN or infinite samples inside the record")
            }
            Rejection::LowCoherence { worst, at_hz } => {
                format!("coherence {worst:.3} at {at_hz:.0} Hz, under the limit")
            }
        }
    }
}

/// One triggered record.
#[derive(Clone, Debug, PartialEq)]
pub struct HitRecord {
    /// Sample index of the record's first sample (pretrigger included).
    pub first_sample: u64,
    /// Sample index where the force crossed the trigger level.
    pub trigger_sample: u64,
    pub force: Vec<f64>,
    pub response: Vec<f64>,
    pub peak_force_n: f64,
    /// Noise RMS of the force before the hit.
    pub force_noise_n: f64,
    /// RMS of the response before the hit (sensor noise and what still rings).
    pub response_noise: f64,
    /// The checks' verdict (coherence comes later).
    pub rejection: Option<Rejection>,
}

/// Finds hits in a stream of paired samples.
pub struct HitTrigger {
    settings: TriggerSettings,
    sample_rate_hz: f64,
    /// Last `pretrigger_samples` samples before the current one.
    pre_force: std::collections::VecDeque<f64>,
    pre_response: std::collections::VecDeque<f64>,
    recording: Option<HitRecord>,
    armed: bool,
    next_index: Option<u64>,
}

impl HitTrigger {
    pub fn new(settings: TriggerSettings, sample_rate_hz: f64) -> Self {
        Self {
            pre_force: std::collections::VecDeque::with_capacity(settings.pretrigger_samples + 1),
            pre_response: std::collections::VecDeque::with_capacity(
                settings.pretrigger_samples + 1,
            ),
            settings,
            sample_rate_hz,
            recording: None,
            armed: true,
            next_index: None,
        }
    }

    /// Feeds paired samples starting at sample index `first`; finished records go to `out`.
    pub fn push(&mut self, first: u64, force: &[f32], response: &[f32], out: &mut Vec<HitRecord>) {
        if let Some(expected) = self.next_index
            && first != expected
        {
            // a gap: a record in progress is incomplete, the pretrigger history is stale
            if let Some(mut r) = self.recording.take() {
                r.rejection = Some(Rejection::Gap);
                out.push(r);
            }
            self.pre_force.clear();
            self.pre_response.clear();
        }
        let n = force.len().min(response.len());
        self.next_index = Some(first + n as u64);
        let s = &self.settings;
        let p = s.pretrigger_samples;
        let mut i = 0;
        while i < n {
            if let Some(r) = self.recording.as_mut() {
                // the record takes what it still needs (at least one sample after its trigger)
                let take = s
                    .record_samples
                    .saturating_sub(r.force.len())
                    .max(1)
                    .min(n - i);
                r.force
                    .extend(force[i..i + take].iter().map(|&v| f64::from(v)));
                r.response
                    .extend(response[i..i + take].iter().map(|&v| f64::from(v)));
                i += take;
                if r.force.len() >= s.record_samples {
                    if let Some(mut r) = self.recording.take() {
                        judge(&mut r, s, self.sample_rate_hz);
                        out.push(r);
                    }
                    self.pre_force.clear();
                    self.pre_response.clear();
                }
                continue;
            }
            // the sample that triggers, if any: armed again once the force has fallen under
            // half the level, and a full pretrigger history behind it
            let held = self.pre_force.len();
            let mut from = i;
            if !self.armed {
                match first_where(&force[i..n], |v| f64::from(v).abs() < 0.5 * s.level_n) {
                    Some(k) => {
                        self.armed = true;
                        from += k;
                    }
                    None => from = n,
                }
            }
            // armed: the first sample at the level with a full pretrigger history behind it
            let from = from.max((i + p).saturating_sub(held)).min(n);
            let fired =
                first_where(&force[from..n], |v| f64::from(v) >= s.level_n).map(|k| from + k);
            let end = fired.unwrap_or(n);
            keep_last(&mut self.pre_force, &force[i..end], p);
            keep_last(&mut self.pre_response, &response[i..end], p);
            let Some(j) = fired else {
                break;
            };
            let mut rf: Vec<f64> = Vec::with_capacity(s.record_samples);
            let mut rx: Vec<f64> = Vec::with_capacity(s.record_samples);
            rf.extend(self.pre_force.iter());
            rx.extend(self.pre_response.iter());
            let rms =
                |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
            let (noise, response_noise) = (rms(&rf), rms(&rx));
            rf.push(f64::from(force[j]));
            rx.push(f64::from(response[j]));
            let index = first + j as u64;
            self.recording = Some(HitRecord {
                first_sample: index - p as u64,
                trigger_sample: index,
                force: rf,
                response: rx,
                peak_force_n: 0.0,
                force_noise_n: noise,
                response_noise,
                rejection: None,
            });
            self.armed = false;
            i = j + 1;
        }
    }
}

/// `history` followed by `samples`, of which only the last `keep` stay.
fn keep_last(history: &mut std::collections::VecDeque<f64>, samples: &[f32], keep: usize) {
    if samples.len() >= keep {
        history.clear();
        history.extend(
            samples[samples.len() - keep..]
                .iter()
                .map(|&v| f64::from(v)),
        );
    } else {
        history.extend(samples.iter().map(|&v| f64::from(v)));
        let excess = history.len().saturating_sub(keep);
        history.drain(..excess);
    }
}

/// The per-hit checks.
fn judge(r: &mut HitRecord, s: &TriggerSettings, fs: f64) {
    let (peak_at, peak) =
        r.force.iter().enumerate().fold(
            (0, f64::MIN),
            |best, (i, &v)| if v > best.1 { (i, v) } else { best },
        );
    r.peak_force_n = peak;
    let clip_f = 0.99 * s.force_range_n;
    let clip_x = 0.99 * s.response_range;
    let non_finite = r
        .force
        .iter()
        .chain(&r.response)
        .filter(|v| !v.is_finite())
        .count();
    r.rejection = if non_finite > 0 {
        Some(Rejection::NonFinite {
            samples: non_finite,
        })
    } else if r.force.iter().any(|v| v.abs() >= clip_f) {
        Some(Rejection::ForceOverload)
    } else if r.response.iter().any(|v| v.abs() >= clip_x) {
        Some(Rejection::ResponseOverload)
    } else if let Some(d) = double_hit(&r.force, peak_at, peak, r.force_noise_n, fs) {
        Some(d)
    } else if peak < s.force_limits_n[0] || peak > s.force_limits_n[1] {
        Some(Rejection::ForceOutOfLimits { peak_n: peak })
    } else {
        None
    };
}

fn double_hit(force: &[f64], peak_at: usize, peak: f64, noise: f64, fs: f64) -> Option<Rejection> {
    let end = force[peak_at..]
        .iter()
        .position(|&v| v < 0.01 * peak)
        .map(|p| peak_at + p)?;
    let threshold = (0.03 * peak).max(8.0 * noise);
    let (i, &second) = force[end..]
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    (second > threshold).then(|| Rejection::DoubleHit {
        second_peak_ratio: second / peak,
        after_ms: (end + i - peak_at) as f64 / fs * 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> TriggerSettings {
        TriggerSettings {
            level_n: 2.0,
            pretrigger_samples: 64,
            record_samples: 2048,
            force_range_n: 440.0,
            response_range: 1e5,
            force_limits_n: [5.0, 400.0],
        }
    }

    /// Half-sine pulses of `dur_ms` with an optional bounce, sampled at 51.2 kHz.
    fn pulse(dur_ms: f64, peak: f64, bounce: Option<(f64, f64)>) -> Vec<f32> {
        let fs = 51_200.0;
        (0..4096)
            .map(|n| {
                let t = n as f64 / fs - 0.005;
                let half = |t0: f64, a: f64| {
                    let tau = t - t0;
                    if (0.0..dur_ms * 1e-3).contains(&tau) {
                        a * (std::f64::consts::PI * tau / (dur_ms * 1e-3)).sin()
                    } else {
                        0.0
                    }
                };
                let b = bounce.map_or(0.0, |(gap_ms, ratio)| {
                    half(dur_ms * 1e-3 + gap_ms * 1e-3, peak * ratio)
                });
                (half(0.0, peak) + b) as f32
            })
            .collect()
    }

    fn run(force: &[f32]) -> Vec<HitRecord> {
        let mut t = HitTrigger::new(settings(), 51_200.0);
        let zeros = vec![0.0f32; force.len()];
        let mut out = Vec::new();
        for (k, (f, x)) in force.chunks(1000).zip(zeros.chunks(1000)).enumerate() {
            t.push(k as u64 * 1000, f, x, &mut out);
        }
        out
    }

    /// Hits every 3000 samples from sample 60 with noise under the re-arm level between them,
    /// the response a ramp: the first triggers at 64, when its pretrigger history is full, the
    /// sixth runs past the end; the same records whatever the blocks, each holding the
    /// signal's own samples.
    #[test]
    fn the_records_do_not_depend_on_how_the_samples_are_blocked() {
        let one = pulse(0.2, 50.0, None);
        let start = one.iter().position(|&f| f >= 2.0).unwrap() - 60;
        let force: Vec<f32> = (0..16_000)
            .map(|n| {
                let hit = one.get((n + start) % 3000).copied().unwrap_or(0.0);
                hit + 0.3 * ((n as f32) * 0.7).sin()
            })
            .collect();
        let response: Vec<f32> = (0..force.len()).map(|n| n as f32).collect();
        let records = |sizes: &[usize]| {
            let mut t = HitTrigger::new(settings(), 51_200.0);
            let (mut out, mut at, mut k) = (Vec::new(), 0, 0);
            while at < force.len() {
                let end = (at + sizes[k % sizes.len()]).min(force.len());
                t.push(at as u64, &force[at..end], &response[at..end], &mut out);
                (at, k) = (end, k + 1);
            }
            out
        };
        let whole = records(&[force.len()]);
        let triggers: Vec<u64> = whole.iter().map(|r| r.trigger_sample).collect();
        assert_eq!(triggers, [64, 3060, 6060, 9060, 12060]);
        for r in &whole {
            assert_eq!(r.force.len(), 2048);
            assert_eq!(r.first_sample + 64, r.trigger_sample);
            assert_eq!(r.response[0], r.first_sample as f64);
            assert_eq!(r.response[2047], (r.first_sample + 2047) as f64);
        }
        for sizes in [&[1usize][..], &[7, 64, 1], &[63, 65, 2048, 3], &[1024]] {
            assert_eq!(records(sizes), whole, "blocks of {sizes:?}");
        }
    }

    #[test]
    fn clean_pulses_soft_or_hard_pass_and_a_five_percent_bounce_is_caught() {
        for dur in [0.1, 0.2, 0.5, 1.0] {
            let hits = run(&pulse(dur, 50.0, None));
            assert_eq!(hits.len(), 1, "{dur} ms");
            assert_eq!(hits[0].rejection, None, "{dur} ms pulse");
        }
        for (gap, ratio) in [(0.8, 0.05), (2.5, 0.3), (1.0, 0.05)] {
            let hits = run(&pulse(0.2, 50.0, Some((gap, ratio))));
            assert!(
                matches!(hits[0].rejection, Some(Rejection::DoubleHit { .. })),
                "bounce {ratio} after {gap} ms: {:?}",
                hits[0].rejection
            );
        }
        let hits = run(&pulse(0.2, 439.0, None));
        assert_eq!(hits[0].rejection, Some(Rejection::ForceOverload));
        let hits = run(&pulse(0.2, 3.0, None));
        assert!(matches!(
            hits[0].rejection,
            Some(Rejection::ForceOutOfLimits { .. })
        ));
    }
}
