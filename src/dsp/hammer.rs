//! The hammer-test processor: paired force and response blocks in, per-hit verdicts and the
//! averaged FRF (H1, with H2 and Hv beside it, and coherence) out, the same code live and
//! offline.
//!
//! Per hit: the trigger's checks (overload, double hit, force limits), then the coherence
//! rule. The rule holds where the response stands above its noise: a bin counts when the
//! averaged response power is at least 10 times the power the pre-trigger noise would give
//! through the same window, so antiresonance dips (where the response sinks into the noise)
//! are left out. The hit joins the average; if some counted bin of the average then falls
//! under the limit where the average without it was above (with one hit before it: anywhere),
//! the hit is taken out again and rejected.
//! Windows: the force window (unity to `force_window_ms` after the trigger, a 0.2 ms taper)
//! times the exponential, and the same exponential on the response. FRFs are accelerance,
//! m/s^2 per N.

use super::impact::{HitRecord, HitTrigger, Rejection, TriggerSettings};
use super::modal::{ModeEstimate, PeakEvidence, identify_measured, own_peak_near};
use super::spectral::CrossSpectra;
use super::window;
use crate::config::HammerProcessing;
use crate::fem::eigen::C64;
use crate::proto::SampleBlock;
use std::collections::BTreeMap;

/// The form every FRF of spinrig is given in.
pub const FRF_FORM: &str = "accelerance, m/s^2 per N (H1 = G_fx / G_ff)";

/// Accepted hits a mode identification needs.
pub const MIN_HITS_FOR_MODES: usize = 2;

/// The verdict on one hit.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HitReport {
    /// 1-based, in trigger order.
    pub index: usize,
    /// Trigger time from the start of acquisition, s.
    pub time_s: f64,
    pub trigger_sample: u64,
    pub peak_force_n: f64,
    pub accepted: bool,
    pub reason: Option<String>,
    /// Worst in-band coherence of the average once this hit was in it (two hits or more).
    pub coherence_with: Option<f64>,
}

/// The averaged FRF.
#[derive(Clone, Debug)]
pub struct FrfEstimate {
    pub form: &'static str,
    pub hits_averaged: usize,
    pub freq_hz: Vec<f64>,
    pub h1: Vec<C64>,
    pub h2: Vec<C64>,
    pub hv: Vec<C64>,
    pub coherence: Vec<f64>,
}

/// Force and response samples of one block index, as they arrive.
type Pair = (Option<Vec<f32>>, Option<Vec<f32>>);

pub struct HammerProcessor {
    settings: HammerProcessing,
    sample_rate_hz: f64,
    force_channel: String,
    response_channel: String,
    trigger: HitTrigger,
    spectra: CrossSpectra,
    force_window: Vec<f64>,
    response_window: Vec<f64>,
    pending: BTreeMap<u64, Pair>,
    records: Vec<HitRecord>,
    /// Per bin: the accepted hits whose own FRF peaks there (`modal::own_peak_near`, in the
    /// band only: no mode is looked for outside it), and the last hit's share, from the band's
    /// first bin (to take it out again if it is rejected).
    repeats: Vec<u32>,
    last_repeats: Vec<bool>,
    hits: Vec<HitReport>,
    band: (usize, usize),
    /// Sum over accepted hits of the response noise power each would leave in a bin.
    noise_power: f64,
    /// The same for the hit being judged (to take it out again).
    window_energy: f64,
}

impl HammerProcessor {
    pub fn new(
        settings: &HammerProcessing,
        sample_rate_hz: f64,
        force_channel: &str,
        response_channel: &str,
        force_range_n: f64,
        response_range: f64,
    ) -> Self {
        let n = settings.record_samples;
        let exp = window::exponential(n, settings.exponential_tau_s, sample_rate_hz);
        let width = settings.pretrigger_samples
            + (settings.force_window_ms * 1e-3 * sample_rate_hz).round() as usize;
        let taper = (2e-4 * sample_rate_hz).round().max(1.0) as usize;
        let force_window = window::force(n, width, taper)
            .iter()
            .zip(&exp)
            .map(|(a, b)| a * b)
            .collect();
        let window_energy: f64 = exp.iter().map(|w| w * w).sum();
        let spectra = CrossSpectra::new(n, sample_rate_hz);
        let bins = spectra.bins();
        let freqs = spectra.freqs_hz();
        let band = (
            freqs.partition_point(|&f| f < settings.band_hz[0]),
            freqs.partition_point(|&f| f <= settings.band_hz[1]),
        );
        Self {
            trigger: HitTrigger::new(
                TriggerSettings {
                    level_n: settings.trigger_level_n,
                    pretrigger_samples: settings.pretrigger_samples,
                    record_samples: n,
                    force_range_n,
                    response_range,
                    force_limits_n: settings.force_limits_n,
                },
                sample_rate_hz,
            ),
            settings: settings.clone(),
            sample_rate_hz,
            force_channel: force_channel.to_string(),
            response_channel: response_channel.to_string(),
            spectra,
            force_window,
            response_window: exp,
            pending: BTreeMap::new(),
            records: Vec::new(),
            repeats: vec![0; bins],
            last_repeats: Vec::new(),
            hits: Vec::new(),
            band,
            noise_power: 0.0,
            window_energy,
        }
    }

    pub fn hits(&self) -> &[HitReport] {
        &self.hits
    }

    pub fn accepted(&self) -> usize {
        self.spectra.count()
    }

    pub fn freqs_hz(&self) -> Vec<f64> {
        self.spectra.freqs_hz()
    }

    pub fn response_channel(&self) -> &str {
        &self.response_channel
    }

    /// Feeds one block (force or response; blocks of other channels are not the processor's);
    /// verdicts on finished hits go to `out`.
    pub fn push(&mut self, block: &SampleBlock, out: &mut Vec<HitReport>) {
        let is_force = block.channel == self.force_channel;
        if !is_force && block.channel != self.response_channel {
            return;
        }
        let e = self.pending.entry(block.first_sample).or_default();
        if is_force {
            e.0 = Some(block.samples.clone());
        } else {
            e.1 = Some(block.samples.clone());
        }
        // feed complete pairs in order; a pair that never completes (a gap) is dropped
        while let Some(entry) = self.pending.first_entry() {
            if entry.get().0.is_some() && entry.get().1.is_some() {
                let (first, (f, x)) = entry.remove_entry();
                if let (Some(f), Some(x)) = (f, x) {
                    self.trigger.push(first, &f, &x, &mut self.records);
                }
            } else if self.pending.len() > 4 {
                self.pending.pop_first();
            } else {
                break;
            }
        }
        let records = std::mem::take(&mut self.records);
        for r in records {
            let report = self.judge(r);
            out.push(report.clone());
            self.hits.push(report);
        }
    }

    /// Bins of the band where the averaged response stands 10 times above its noise power.
    fn signal_bins(&self) -> Vec<usize> {
        let Ok(g_xx) = self.spectra.response_power() else {
            return Vec::new();
        };
        let noise = self.noise_power / self.spectra.count().max(1) as f64;
        (self.band.0..self.band.1.min(g_xx.len()))
            .filter(|&k| g_xx[k] >= 10.0 * noise)
            .collect()
    }

    /// Worst coherence over `bins`: `(coherence, frequency)`.
    fn worst_over(&self, coherence: &[f64], bins: &[usize]) -> Option<(f64, f64)> {
        let df = self.sample_rate_hz / self.settings.record_samples as f64;
        bins.iter()
            .map(|&k| (coherence[k], k as f64 * df))
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    fn judge(&mut self, r: HitRecord) -> HitReport {
        let mut report = HitReport {
            index: self.hits.len() + 1,
            time_s: r.trigger_sample as f64 / self.sample_rate_hz,
            trigger_sample: r.trigger_sample,
            peak_force_n: r.peak_force_n,
            accepted: false,
            reason: r.rejection.as_ref().map(Rejection::text),
            coherence_with: None,
        };
        if r.rejection.is_some() {
            return report;
        }
        let f: Vec<f64> = r
            .force
            .iter()
            .zip(&self.force_window)
            .map(|(a, b)| a * b)
            .collect();
        let x: Vec<f64> = r
            .response
            .iter()
            .zip(&self.response_window)
            .map(|(a, b)| a * b)
            .collect();
        if self.spectra.add(&f, &x).is_err() {
            report.reason = Some("record of the wrong length".into());
            return report;
        }
        // the squared magnitude: the same maxima without a division and a hypot per bin; in
        // the band, the only bins whose evidence a mode is asked for
        let (lo, hi) = self.band;
        self.last_repeats = own_peak_near(self.repeats.len(), lo..hi, |k| {
            self.spectra.last_frf_power(k)
        });
        self.count_last_repeats(true);
        let hit_noise = r.response_noise * r.response_noise * self.window_energy;
        self.noise_power += hit_noise;
        report.accepted = true;
        if self.spectra.count() < 2 {
            return report;
        }
        let Ok(coh) = self.spectra.coherence() else {
            return report;
        };
        let bins = self.signal_bins();
        let Some((worst, at_hz)) = self.worst_over(&coh, &bins) else {
            return report;
        };
        report.coherence_with = Some(worst);
        if worst >= self.settings.min_coherence {
            return report;
        }
        let min = self.settings.min_coherence;
        // bins that this hit pulled under the limit
        let blamed = match self.spectra.coherence_without_last() {
            None => true,
            Some(without) => bins.iter().any(|&k| coh[k] < min && without[k] >= min),
        };
        if blamed {
            self.spectra.remove_last();
            self.count_last_repeats(false);
            self.noise_power -= hit_noise;
            report.accepted = false;
            report.reason = Some(Rejection::LowCoherence { worst, at_hz }.text());
        }
        report
    }

    /// Adds the last hit's own peaks (`last_repeats`, from the band's first bin) to the
    /// evidence, or takes them out again.
    fn count_last_repeats(&mut self, add: bool) {
        let band = self.repeats.iter_mut().skip(self.band.0);
        for (r, &near) in band.zip(&self.last_repeats) {
            match add {
                true => *r += u32::from(near),
                false => *r -= u32::from(near),
            }
        }
    }

    /// The averaged FRF (`None` before the first accepted hit).
    pub fn frf(&self) -> Option<FrfEstimate> {
        Some(FrfEstimate {
            form: FRF_FORM,
            hits_averaged: self.spectra.count(),
            freq_hz: self.spectra.freqs_hz(),
            h1: self.spectra.h1().ok()?,
            h2: self.spectra.h2().ok()?,
            hv: self.spectra.hv().ok()?,
            coherence: self.spectra.coherence().ok()?,
        })
    }

    /// Why no mode is identified yet, if so: a mode is told from noise by its coherence and
    /// its repetition over hits, which need `MIN_HITS_FOR_MODES` accepted hits.
    pub fn modes_limit(&self) -> Option<String> {
        let n = self.spectra.count();
        (n < MIN_HITS_FOR_MODES).then(|| {
            format!(
                "{n} accepted hit{}: modes are identified from {MIN_HITS_FOR_MODES} or more (one hit's coherence is 1 by construction, so noise cannot be told from a mode)",
                if n == 1 { "" } else { "s" }
            )
        })
    }

    /// Modes in the band from the averaged H1, the window's damping removed: the peaks where
    /// the coherence meets the limit, the response stands above its noise floor and each hit
    /// peaks too (`modal::PeakEvidence`); none under `MIN_HITS_FOR_MODES` hits.
    pub fn modes(&self) -> Vec<ModeEstimate> {
        if self.modes_limit().is_some() {
            return Vec::new();
        }
        let (Ok(h1), Ok(coherence)) = (self.spectra.h1(), self.spectra.coherence()) else {
            return Vec::new();
        };
        let mut usable = vec![false; h1.len()];
        for k in self.signal_bins() {
            usable[k] = coherence[k] >= self.settings.min_coherence;
        }
        identify_measured(
            &self.spectra.freqs_hz(),
            &h1,
            self.settings.band_hz,
            Some(self.settings.exponential_tau_s),
            &PeakEvidence {
                usable: &usable,
                hits: self.spectra.count(),
                repeats: &self.repeats,
            },
        )
    }
}
