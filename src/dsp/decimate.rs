//! Peak-preserving decimation of a sample stream for display: each group of `factor` samples
//! becomes the one among them farthest from the group's mean, so a 0.3 ms hammer pulse or a
//! tacho edge still shows at a tenth of the rate (a mean or a low-pass would flatten them).
//! For eyes, not for analysis: the output is not band-limited.

/// Decimates one channel; groups continue across the blocks pushed.
#[derive(Clone, Debug)]
pub struct PeakDecimator {
    factor: usize,
    group: Vec<f32>,
}

impl PeakDecimator {
    /// A decimator keeping one sample in `factor` (at least 1).
    pub fn new(factor: usize) -> Self {
        let factor = factor.max(1);
        Self {
            factor,
            group: Vec::with_capacity(factor),
        }
    }

    /// The factor for showing `sample_rate_hz` at about `display_rate_hz` (never below it).
    pub fn factor_for(sample_rate_hz: f64, display_rate_hz: f64) -> usize {
        if !(display_rate_hz > 0.0 && sample_rate_hz > display_rate_hz) {
            return 1;
        }
        (sample_rate_hz / display_rate_hz).floor().max(1.0) as usize
    }

    pub fn factor(&self) -> usize {
        self.factor
    }

    /// Appends the decimated samples of `samples` to `out`; a group left incomplete at the end
    /// waits for the next block.
    pub fn push(&mut self, samples: &[f32], out: &mut Vec<f32>) {
        let mut rest = samples;
        while !rest.is_empty() {
            let take = (self.factor - self.group.len()).min(rest.len());
            self.group.extend_from_slice(&rest[..take]);
            rest = &rest[take..];
            if self.group.len() == self.factor {
                out.push(peak_of(&self.group));
                self.group.clear();
            }
        }
    }
}

fn peak_of(group: &[f32]) -> f32 {
    let mean = group.iter().map(|&x| f64::from(x)).sum::<f64>() / group.len() as f64;
    let mut best = group[0];
    let mut best_dev = -1.0;
    for &x in group {
        let dev = (f64::from(x) - mean).abs();
        if dev > best_dev {
            best_dev = dev;
            best = x;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_a_pulse_narrower_than_a_group_and_joins_blocks() {
        // 0.1 s at 51.2 kHz, a 12-sample half-sine pulse of 150 N at 0.05 s
        let fs = 51_200.0;
        let mut x = vec![0.0f32; 5120];
        for (k, v) in x[2560..2572].iter_mut().enumerate() {
            *v = 150.0 * (std::f32::consts::PI * (k as f32 + 0.5) / 12.0).sin();
        }
        let factor = PeakDecimator::factor_for(fs, 2000.0);
        assert_eq!(factor, 25);
        let mut d = PeakDecimator::new(factor);
        let mut out = Vec::new();
        // blocks that do not divide by the factor
        for chunk in x.chunks(1000) {
            d.push(chunk, &mut out);
        }
        assert_eq!(out.len(), 5120 / 25);
        // the pulse's largest sample survives exactly
        let peak = out.iter().cloned().fold(0.0f32, f32::max);
        let true_peak = x.iter().cloned().fold(0.0f32, f32::max);
        assert_eq!(peak, true_peak);
        // a mean of the same groups would show at most 12/25 of the pulse's area
        let mean_peak = x
            .chunks(25)
            .map(|g| g.iter().sum::<f32>() / 25.0)
            .fold(0.0f32, f32::max);
        assert!(mean_peak < 80.0, "mean decimation {mean_peak}");
    }

    #[test]
    fn factor_is_one_when_the_display_rate_is_not_below_the_sample_rate() {
        assert_eq!(PeakDecimator::factor_for(1000.0, 2000.0), 1);
        assert_eq!(PeakDecimator::factor_for(1000.0, 0.0), 1);
        assert_eq!(PeakDecimator::factor_for(51_200.0, 1000.0), 51);
    }
}
