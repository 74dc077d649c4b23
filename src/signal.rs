//! Sample blocks and their bookkeeping: channel roles, the time base of a block, and the gap
//! accounting that makes lost samples visible (a block's `first_sample` jumps; nothing is ever
//! filled in).

pub use crate::proto::SampleBlock;
use std::collections::BTreeMap;

/// What a channel measures, which decides how it is processed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChannelRole {
    /// Impact hammer force (N).
    Force,
    /// Accelerometer (m/s^2): on the rotor in hammer tests, on the case in spin-ups.
    Response,
    /// Optical tachometer (V), one pulse a revolution.
    Tacho,
}

/// Lanes of the scans below: wide enough for the compiler to vectorise them.
const LANES: usize = 16;

/// The index of the first of `samples` that meets `pred`: chunks of `LANES` tested whole
/// first, in the form the compiler vectorises, and only the chunk that holds it one by one.
pub fn first_where<T: Copy>(samples: &[T], pred: impl Fn(T) -> bool) -> Option<usize> {
    let mut chunks = samples.chunks_exact(LANES);
    let mut start = 0;
    for c in chunks.by_ref() {
        if c.iter().fold(false, |any, &v| any | pred(v)) {
            return c.iter().position(|&v| pred(v)).map(|k| start + k);
        }
        start += LANES;
    }
    let rest = chunks.remainder();
    rest.iter().position(|&v| pred(v)).map(|k| start + k)
}

/// Whether every sample is finite (no NaN, no infinity).
pub fn all_finite(samples: &[f32]) -> bool {
    let mut flags = [0u32; LANES];
    let mut chunks = samples.chunks_exact(LANES);
    for c in chunks.by_ref() {
        for j in 0..LANES {
            flags[j] |= non_finite_flag(c[j]);
        }
    }
    finite_flags(&flags, chunks.remainder())
}

/// Bit 31 set when `x` is an infinity or a NaN: only an exponent of all ones carries into it.
/// Integer AND, ADD and OR: the lanes of a scan stay in vector registers.
fn non_finite_flag(x: f32) -> u32 {
    const EXPONENT: u32 = 0x7f80_0000;
    (x.to_bits() & EXPONENT) + 0x0080_0000
}

/// Whether the lanes' flags and the samples left over say every sample was finite.
fn finite_flags(flags: &[u32], rest: &[f32]) -> bool {
    let any =
        rest.iter().fold(0, |a, &x| a | non_finite_flag(x)) | flags.iter().fold(0, |a, &f| a | f);
    any & 0x8000_0000 == 0
}

/// The least and the greatest sample, when every sample is finite (`None` otherwise, and for
/// no samples). One pass: the extremes and the finite check share it.
pub fn finite_range(samples: &[f32]) -> Option<(f32, f32)> {
    if samples.is_empty() {
        return None;
    }
    let (mut lo, mut hi) = ([f32::INFINITY; LANES], [f32::NEG_INFINITY; LANES]);
    let mut flags = [0u32; LANES];
    let mut chunks = samples.chunks_exact(LANES);
    for c in chunks.by_ref() {
        for j in 0..LANES {
            // compare-and-select: the form a vector min and max take
            lo[j] = if c[j] < lo[j] { c[j] } else { lo[j] };
            hi[j] = if c[j] > hi[j] { c[j] } else { hi[j] };
            flags[j] |= non_finite_flag(c[j]);
        }
    }
    let rest = chunks.remainder();
    if !finite_flags(&flags, rest) {
        return None;
    }
    let lo = rest.iter().chain(&lo).fold(f32::INFINITY, |a, &x| a.min(x));
    let hi = rest
        .iter()
        .chain(&hi)
        .fold(f32::NEG_INFINITY, |a, &x| a.max(x));
    Some((lo, hi))
}

/// Time of sample `index` of a channel that started at `start_ns`, ns since the Unix epoch.
pub fn sample_time_ns(start_ns: u64, index: u64, sample_rate_hz: f64) -> u64 {
    start_ns.saturating_add((index as f64 * 1e9 / sample_rate_hz).round() as u64)
}

/// A run of samples that never arrived.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Gap {
    pub first_missing_sample: u64,
    pub missing_samples: u64,
}

/// Running account of one channel's blocks.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ChannelTally {
    pub unit: String,
    pub sample_rate_hz: f64,
    pub blocks: u64,
    pub samples: u64,
    pub first_sample: Option<u64>,
    /// One past the last sample index seen.
    pub end_sample: u64,
    pub first_t0_ns: Option<u64>,
    pub last_t0_ns: u64,
    pub gaps: Vec<Gap>,
    /// Blocks that started before the end of the previous one (overlap or reordering);
    /// behind the pipeline's checks (`pipeline::checks`), which drop or trim them, none.
    pub overlaps: u64,
    /// Smallest and largest finite sample (`None`: none was finite).
    pub min: Option<f32>,
    pub max: Option<f32>,
    /// Samples that were NaN or infinite, kept out of every estimate.
    pub non_finite_samples: u64,
    /// Time of the first of them, ns since the Unix epoch.
    pub first_non_finite_ns: Option<u64>,
    /// Seconds from the first sample to the end of the last.
    pub duration_s: f64,
    /// Samples that never arrived (sum over `gaps`).
    pub missing_samples: u64,
}

impl ChannelTally {
    pub fn add(&mut self, block: &SampleBlock) {
        let n = block.samples.len() as u64;
        if self.first_sample.is_none() {
            self.first_sample = Some(block.first_sample);
            self.first_t0_ns = Some(block.t0_ns);
            self.unit = block.unit.clone();
            self.sample_rate_hz = block.sample_rate_hz;
        } else if block.first_sample > self.end_sample {
            self.gaps.push(Gap {
                first_missing_sample: self.end_sample,
                missing_samples: block.first_sample - self.end_sample,
            });
        } else if block.first_sample < self.end_sample {
            self.overlaps += 1;
        }
        let (lo, hi, bad, first_bad) = match finite_range(&block.samples) {
            Some((lo, hi)) => (lo, hi, 0, None),
            None => {
                let (mut lo, mut hi, mut bad) = (f32::INFINITY, f32::NEG_INFINITY, 0u64);
                let mut first_bad = None;
                for (i, &x) in block.samples.iter().enumerate() {
                    if x.is_finite() {
                        lo = lo.min(x);
                        hi = hi.max(x);
                    } else {
                        first_bad.get_or_insert(i);
                        bad += 1;
                    }
                }
                (lo, hi, bad, first_bad)
            }
        };
        if lo <= hi {
            self.min = Some(self.min.map_or(lo, |m| m.min(lo)));
            self.max = Some(self.max.map_or(hi, |m| m.max(hi)));
        }
        if bad > 0 {
            self.non_finite_samples += bad;
            if self.first_non_finite_ns.is_none()
                && let Some(i) = first_bad
            {
                self.first_non_finite_ns =
                    Some(sample_time_ns(block.t0_ns, i as u64, block.sample_rate_hz));
            }
        }
        self.blocks += 1;
        self.samples += n;
        self.end_sample = self.end_sample.max(block.first_sample.saturating_add(n));
        self.last_t0_ns = block.t0_ns;
        self.missing_samples = self.gaps.iter().map(|g| g.missing_samples).sum();
        if let Some(first) = self.first_sample
            && self.sample_rate_hz > 0.0
        {
            self.duration_s = (self.end_sample - first) as f64 / self.sample_rate_hz;
        }
    }
}

/// Tallies of every channel, by name.
pub type Tallies = BTreeMap<String, ChannelTally>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chunked_search_finds_the_first_sample_as_a_plain_scan_does() {
        for len in [0, 1, 15, 16, 17, 40, 100] {
            for at in 0..len {
                for second in [None, Some(at + 1), Some(at + 17)] {
                    let mut xs = vec![0.5f32; len];
                    xs[at] = 2.0;
                    if let Some(b) = second.filter(|&b| b < len) {
                        xs[b] = 3.0;
                    }
                    let plain = xs.iter().position(|&v| f64::from(v) >= 1.0);
                    assert_eq!(
                        first_where(&xs, |v| f64::from(v) >= 1.0),
                        plain,
                        "{len} {at}"
                    );
                }
            }
            assert_eq!(first_where(&vec![f32::NAN; len], |v| v >= 1.0), None);
        }
    }

    #[test]
    fn a_non_finite_sample_is_found_wherever_it_is() {
        // the extremes of the finite: the largest exponent short of all ones, subnormals, signs
        let edge = [f32::MAX, -f32::MAX, f32::MIN_POSITIVE, 1e-45, -1e-45, -0.0];
        for len in 0..40 {
            let xs: Vec<f32> = (0..len).map(|i| edge[i % edge.len()]).collect();
            assert!(all_finite(&xs), "len {len}");
            assert_eq!(finite_range(&xs).is_some(), len > 0);
        }
        for len in 0..40 {
            let clean: Vec<f32> = (0..len).map(|i| (i as f32 * 0.7).sin() * 3.0).collect();
            assert!(all_finite(&clean), "len {len}");
            for at in 0..len {
                for bad in [
                    f32::NAN,
                    -f32::NAN,
                    f32::from_bits(0x7f80_0001),
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                ] {
                    let mut xs = clean.clone();
                    xs[at] = bad;
                    assert!(!all_finite(&xs), "len {len}, {bad} at {at}");
                    assert_eq!(finite_range(&xs), None);
                }
            }
        }
    }

    #[test]
    fn the_range_is_the_least_and_greatest_sample() {
        for len in 1..70 {
            // the extremes fall in the lanes and in the remainder in turn
            let xs: Vec<f32> = (0..len)
                .map(|i| ((i * 37 % 23) as f32 - 11.0) * 0.25)
                .collect();
            let lo = xs.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = xs.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(finite_range(&xs), Some((lo, hi)), "len {len}");
        }
        assert_eq!(finite_range(&[]), None);
        assert_eq!(
            finite_range(&[f32::MAX, -f32::MAX]),
            Some((-f32::MAX, f32::MAX))
        );
    }
}
