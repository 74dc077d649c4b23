//! When the live analysis skips blocks: the rule in data time (a block that waited more than
//! `daemon.max_analysis_lag_s` of data in the queue is recorded but not analysed, until the
//! waits are back under half of it), its episodes logged once each with their length, and the
//! data skipped counted for the status and the run report.

use crate::proto::SampleBlock;
use std::time::Instant;

/// The rule and what it has skipped.
pub(super) struct LagRule {
    max_lag_s: f64,
    episode: Option<Episode>,
    /// Episodes ended so far.
    pub episodes: u64,
    /// Data seconds skipped in the episodes ended so far (the span of their blocks' stamps).
    skipped_s: f64,
}

struct Episode {
    started: Instant,
    blocks: u64,
    first_ns: u64,
    end_ns: u64,
    worst_lag_s: f64,
}

impl Episode {
    /// The data its blocks span, s.
    fn data_s(&self) -> f64 {
        self.end_ns.saturating_sub(self.first_ns) as f64 * 1e-9
    }
}

impl LagRule {
    pub fn new(max_lag_s: f64) -> Self {
        Self {
            max_lag_s,
            episode: None,
            episodes: 0,
            skipped_s: 0.0,
        }
    }

    /// Whether the block `b`, which waited `lag_s` of data in the queue, is analysed.
    pub fn analyse(&mut self, lag_s: f64, b: &SampleBlock) -> bool {
        let skipping = match &self.episode {
            None => lag_s > self.max_lag_s,
            Some(_) => lag_s > 0.5 * self.max_lag_s,
        };
        if !skipping {
            self.end(true);
            return true;
        }
        let end_ns = b.t0_ns.saturating_add(block_ns(b));
        match &mut self.episode {
            Some(e) => {
                e.blocks += 1;
                e.first_ns = e.first_ns.min(b.t0_ns);
                e.end_ns = e.end_ns.max(end_ns);
                e.worst_lag_s = e.worst_lag_s.max(lag_s);
            }
            None => {
                tracing::warn!(
                    lag_s = format!("{lag_s:.2}"),
                    limit_s = self.max_lag_s,
                    "analysis behind the source: blocks are recorded but not analysed until it catches up"
                );
                self.episode = Some(Episode {
                    started: Instant::now(),
                    blocks: 1,
                    first_ns: b.t0_ns,
                    end_ns,
                    worst_lag_s: lag_s,
                });
            }
        }
        false
    }

    /// Ends an episode under way (`caught_up`, or the run ends behind): logged with its
    /// length, its data counted.
    pub fn end(&mut self, caught_up: bool) {
        let Some(e) = self.episode.take() else {
            return;
        };
        let data_s = e.data_s();
        self.skipped_s += data_s;
        self.episodes += 1;
        tracing::warn!(
            lasted_s = format!("{:.2}", e.started.elapsed().as_secs_f64()),
            data_s = format!("{data_s:.2}"),
            blocks = e.blocks,
            worst_lag_s = format!("{:.2}", e.worst_lag_s),
            "{}; the blocks in between are recorded, not analysed",
            if caught_up {
                "analysis caught up"
            } else {
                "the run ended with the analysis behind"
            }
        );
    }

    /// Data seconds skipped so far, the episode under way included.
    pub fn skipped_s(&self) -> f64 {
        self.skipped_s + self.episode.as_ref().map_or(0.0, Episode::data_s)
    }
}

/// The block's length in nanoseconds of its own clock.
fn block_ns(b: &SampleBlock) -> u64 {
    if b.sample_rate_hz > 0.0 && b.sample_rate_hz.is_finite() {
        (b.samples.len() as f64 / b.sample_rate_hz * 1e9) as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(t0_s: f64) -> SampleBlock {
        SampleBlock {
            channel: "accel".into(),
            t0_ns: (t0_s * 1e9) as u64,
            sample_rate_hz: 1000.0,
            samples: vec![0.0; 100],
            ..Default::default()
        }
    }

    #[test]
    fn blocks_are_skipped_past_the_limit_until_the_lag_is_half_of_it() {
        let mut r = LagRule::new(2.0);
        assert!(r.analyse(1.9, &block(0.0)));
        assert!(!r.analyse(2.1, &block(0.1)));
        // still behind: under the limit but over half of it
        assert!(!r.analyse(1.5, &block(0.2)));
        assert!(!r.analyse(1.1, &block(0.3)));
        assert_eq!(r.episodes, 0);
        assert!((r.skipped_s() - 0.3).abs() < 1e-9, "{}", r.skipped_s());
        assert!(r.analyse(0.9, &block(0.4)));
        assert_eq!(r.episodes, 1);
        // blocks 0.1 to 0.4 s were skipped: 0.3 s of data
        assert!((r.skipped_s() - 0.3).abs() < 1e-9);
        assert!(r.analyse(1.9, &block(0.5)));
        assert!(!r.analyse(3.0, &block(0.6)));
        r.end(false);
        assert_eq!(r.episodes, 2);
        assert!((r.skipped_s() - 0.4).abs() < 1e-9, "{}", r.skipped_s());
    }
}
