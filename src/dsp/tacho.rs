//! Shaft speed from the optical tacho, block by block: edges found with two thresholds
//! (hysteresis), timed to a fraction of a sample by interpolating the crossing of the middle
//! level, glitches rejected, dropouts detected, and the speed taken from a least-squares fit of
//! shaft phase over many edges (a quadratic in the edge count, so ramps are followed without
//! lag). One edge of a pulse much sharper than the sample period keeps about half a sample of
//! timing error however it is interpolated; the fit over `fit_edges` edges averages it out.

/// How to read the tacho.
#[derive(Clone, Debug, PartialEq)]
pub struct TachoSettings {
    /// A rising edge is armed below `low_v` and fires above `high_v`.
    pub low_v: f64,
    pub high_v: f64,
    pub pulses_per_rev: u32,
    /// Edges in one phase fit (odd numbers centre the estimate on an edge).
    pub fit_edges: usize,
    /// An edge sooner than this share of the running period is a glitch.
    pub min_period_share: f64,
    /// No edge for this many running periods is a dropout.
    pub dropout_periods: f64,
    /// A pulse must stay high this many samples to count (a one-sample spike is a glitch).
    pub min_high_samples: u32,
}

impl Default for TachoSettings {
    fn default() -> Self {
        Self {
            low_v: 1.5,
            high_v: 3.5,
            pulses_per_rev: 1,
            fit_edges: 33,
            min_period_share: 0.5,
            dropout_periods: 3.0,
            min_high_samples: 3,
        }
    }
}

/// Which measurement made a speed estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedSource {
    Tacho,
    /// The 1X line of the case accelerometer.
    Vibration,
}

/// A speed estimate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SpeedEstimate {
    pub source: SpeedSource,
    /// Time of the estimate from acquisition start, s (the centre of the fitted edges).
    pub time_s: f64,
    pub speed_rpm: f64,
    /// Standard deviation of the estimate from the fit's residuals, rpm (tacho only).
    pub std_rpm: Option<f64>,
    /// Peak amplitude of the 1X line, response units (vibration only).
    pub line_amplitude: Option<f64>,
}

/// Something the tacho stream did that its user should know.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum TachoEvent {
    Glitch { time_s: f64 },
    Dropout { from_s: f64, to_s: f64 },
}

pub struct TachoProcessor {
    settings: TachoSettings,
    sample_rate_hz: f64,
    armed: bool,
    /// Sample index and value of the previous sample.
    previous: Option<(u64, f64)>,
    /// Times of the accepted rising edges in the current fit window, s, with their pulse count.
    edges: FitWindow,
    pulse_count: f64,
    last_edge_s: Option<f64>,
    period_s: Option<f64>,
    /// A rising edge waiting for its pulse to stay high: its time and the samples seen high.
    pending: Option<(f64, u32)>,
    /// Accepted edges since the last `drain_edges`.
    new_edges: Vec<TachoEdge>,
    /// A sample index beyond this with no new edge is a dropout.
    dropout_index: Option<u64>,
}

/// An accepted tacho edge: the shaft's phase reference for order tracking.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TachoEdge {
    /// Pulses counted since the first edge; dropouts add the pulses they swallowed, so
    /// `pulse / pulses_per_rev` revolutions have passed (the count is continuous).
    pub pulse: f64,
    /// Time from acquisition start, s.
    pub time_s: f64,
    /// The first edge after a gap or dropout: the phase before it is not tied to it.
    pub after_gap: bool,
}

impl TachoProcessor {
    pub fn new(settings: TachoSettings, sample_rate_hz: f64) -> Self {
        Self {
            settings,
            sample_rate_hz,
            armed: false,
            previous: None,
            edges: FitWindow::default(),
            pulse_count: 0.0,
            last_edge_s: None,
            period_s: None,
            pending: None,
            new_edges: Vec::new(),
            dropout_index: None,
        }
    }

    /// Time of the last accepted edge, s: the tacho's last sign of life (its speed estimates
    /// are centred `fit_edges / 2` edges earlier).
    pub fn last_edge_s(&self) -> Option<f64> {
        self.last_edge_s
    }

    /// Pulses per revolution this processor was set up with.
    pub fn pulses_per_rev(&self) -> u32 {
        self.settings.pulses_per_rev
    }

    /// The edges accepted since the last call, oldest first.
    pub fn drain_edges(&mut self) -> std::vec::Drain<'_, TachoEdge> {
        self.new_edges.drain(..)
    }

    /// Feeds samples from index `first`; speed estimates and events go to the outputs.
    pub fn push(
        &mut self,
        first: u64,
        samples: &[f32],
        speeds: &mut Vec<SpeedEstimate>,
        events: &mut Vec<TachoEvent>,
    ) {
        let s = self.settings.clone();
        let mid = 0.5 * (s.low_v + s.high_v);
        let fs = self.sample_rate_hz;
        if self.previous.is_some_and(|(i, _)| i + 1 != first) {
            // a gap in the samples: the phase fit cannot span it
            self.edges.clear();
            self.previous = None;
            self.armed = false;
        }
        let n = samples.len();
        let mut k = 0;
        while k < n {
            if self.pending.is_none() {
                // Between edges only three things change the state: a sample below `low_v`
                // (unarmed), one above `high_v` (armed), and the first index past the dropout
                // limit; the samples before the next of them are passed over in one scan.
                let end = match self.dropout_index {
                    Some(d) if !self.edges.is_empty() => {
                        usize::try_from(d.saturating_add(1).saturating_sub(first))
                            .map_or(n, |e| e.min(n))
                            .max(k)
                    }
                    _ => n,
                };
                let rest = &samples[k..end];
                let found = match self.armed {
                    true => crate::signal::first_where(rest, |v: f32| f64::from(v) > s.high_v),
                    false => crate::signal::first_where(rest, |v: f32| f64::from(v) < s.low_v),
                };
                let next = found.map_or(end, |j| k + j);
                if next > k {
                    self.previous = Some((first + next as u64 - 1, f64::from(samples[next - 1])));
                    k = next;
                }
                if k == n {
                    break;
                }
            }
            let v = f64::from(samples[k]);
            let index = first + k as u64;
            if let Some((t, high)) = self.pending {
                if v < mid {
                    // fell back at once: a spike, not a pulse
                    self.pending = None;
                    events.push(TachoEvent::Glitch { time_s: t });
                } else if high + 1 >= s.min_high_samples {
                    self.pending = None;
                    self.edge(t, speeds, events);
                } else {
                    self.pending = Some((t, high + 1));
                }
            }
            if v < s.low_v {
                self.armed = true;
            }
            if self.armed && v > s.high_v {
                self.armed = false;
                if let Some((pi, pv)) = self.previous {
                    // the crossing of the middle level, between the previous sample and this one
                    let frac = if v > pv {
                        ((mid - pv) / (v - pv)).clamp(0.0, 1.0)
                    } else {
                        1.0
                    };
                    self.pending = Some(((pi as f64 + frac) / fs, 1));
                }
            }
            if self.dropout_index.is_some_and(|d| index > d) && !self.edges.is_empty() {
                events.push(TachoEvent::Dropout {
                    from_s: self.last_edge_s.unwrap_or(0.0),
                    to_s: index as f64 / fs,
                });
                self.edges.clear();
            }
            self.previous = Some((index, v));
            k += 1;
        }
    }

    fn edge(&mut self, t: f64, speeds: &mut Vec<SpeedEstimate>, events: &mut Vec<TachoEvent>) {
        let s = &self.settings;
        if let (Some(last), Some(period)) = (self.last_edge_s, self.period_s)
            && t - last < s.min_period_share * period
        {
            events.push(TachoEvent::Glitch { time_s: t });
            return;
        }
        if let Some(last) = self.last_edge_s {
            let dt = t - last;
            // count the pulses a dropout swallowed, so the phase stays continuous
            let pulses = match self.period_s {
                Some(p) if self.edges.is_empty() => (dt / p).round().max(1.0),
                _ => 1.0,
            };
            self.period_s = Some(match self.period_s {
                Some(p) if self.edges.len() > 2 => 0.8 * p + 0.2 * dt / pulses,
                _ => dt / pulses,
            });
            self.pulse_count += pulses;
        }
        self.last_edge_s = Some(t);
        if let Some(p) = self.period_s {
            self.dropout_index = Some(((t + s.dropout_periods * p) * self.sample_rate_hz) as u64);
        }
        self.new_edges.push(TachoEdge {
            pulse: self.pulse_count,
            time_s: t,
            after_gap: self.edges.is_empty(),
        });
        self.edges.push((self.pulse_count, t), s.fit_edges);
        if self.edges.len() == s.fit_edges
            && let Some(e) = fit_speed(self.edges.as_slice(), s.pulses_per_rev)
        {
            speeds.push(e);
        }
    }
}

/// The last edges, at most a fit's worth, contiguous: a vector that drops its oldest edges in
/// batches, so that a window is a slice without a copy at every edge.
#[derive(Clone, Debug, Default)]
struct FitWindow {
    edges: Vec<(f64, f64)>,
    start: usize,
}

impl FitWindow {
    /// Edges dropped from the front at once.
    const BATCH: usize = 64;

    fn push(&mut self, edge: (f64, f64), cap: usize) {
        self.edges.push(edge);
        if self.len() > cap {
            self.start += 1;
        }
        if self.start >= Self::BATCH {
            self.edges.drain(..self.start);
            self.start = 0;
        }
    }

    fn len(&self) -> usize {
        self.edges.len() - self.start
    }

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn clear(&mut self) {
        self.edges.clear();
        self.start = 0;
    }

    fn as_slice(&self) -> &[(f64, f64)] {
        &self.edges[self.start..]
    }
}

/// Quadratic least-squares fit of shaft phase (pulse count) against edge time, exact for a
/// constant acceleration; the speed at the window's mean time.
fn fit_speed(edges: &[(f64, f64)], pulses_per_rev: u32) -> Option<SpeedEstimate> {
    let n = edges.len() as f64;
    let (c, t0) = edges
        .iter()
        .fold((-0.0, -0.0), |(c, t), e| (c + e.0, t + e.1));
    let (c, t0) = (c / n, t0 / n);
    // count - c = a + b x + q x^2 with x = t - t0 (s): the normal equations' sums of
    // (1, x, x^2) (1, x, x^2)^T and (1, x, x^2) (count - c), term by term
    let (mut s1, mut s2, mut s3, mut s4) = (0.0, 0.0, 0.0, 0.0);
    let (mut r0, mut r1, mut r2) = (0.0, 0.0, 0.0);
    for &(k, t) in edges {
        let x = t - t0;
        let xx = x * x;
        let y = k - c;
        s1 += x;
        s2 += xx;
        s3 += x * xx;
        s4 += xx * xx;
        r0 += y;
        r1 += x * y;
        r2 += xx * y;
    }
    let m = nalgebra::Matrix3::new(n, s1, s2, s1, s2, s3, s2, s3, s4);
    let r = nalgebra::Vector3::new(r0, r1, r2);
    let inv = m.try_inverse()?;
    let p = inv * r;
    let residual: f64 = edges
        .iter()
        .map(|&(k, t)| {
            let x = t - t0;
            let e = k - c - (p[0] + p[1] * x + p[2] * x * x);
            e * e
        })
        .sum();
    let sigma2 = residual / (n - 3.0).max(1.0);
    let pulses_per_s = p[1];
    if pulses_per_s <= 0.0 {
        return None;
    }
    let ppr = f64::from(pulses_per_rev);
    Some(SpeedEstimate {
        source: SpeedSource::Tacho,
        time_s: t0,
        speed_rpm: 60.0 * pulses_per_s / ppr,
        std_rpm: Some(60.0 * (sigma2 * inv[(1, 1)]).sqrt() / ppr),
        line_amplitude: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_window_is_the_last_edges_in_order() {
        let mut w = FitWindow::default();
        let all: Vec<(f64, f64)> = (0..1000).map(|i| (i as f64, 1e-3 * i as f64)).collect();
        for (i, &e) in all.iter().enumerate() {
            w.push(e, 33);
            let from = (i + 1).saturating_sub(33);
            assert_eq!(w.as_slice(), &all[from..=i], "after edge {i}");
        }
        // the dropped edges go in batches: what it holds stays bounded
        assert!(w.edges.len() <= 33 + FitWindow::BATCH);
        w.clear();
        assert!(w.is_empty());
    }
}
