//! Every block checked against its channel before anything counts or analyses it: its rate
//! and unit against the channel's first block (a contradiction is a `BlockError`, bad input),
//! its sample indices against what the channel already gave (a duplicated, backward or
//! overlapping block is an ingest event and is never counted twice), its time stamp against
//! its sample clock, and its samples for non-finite values (an ingest event; the analyses
//! keep such samples out of every estimate).

use crate::config::LIMITS;
use crate::proto::{IngestEvent, SampleBlock};
use crate::signal::sample_time_ns;
use std::collections::BTreeMap;

/// Ingest event kinds found by the checks (the CAN decoder adds its own).
pub const NON_FINITE: &str = "non_finite_samples";
pub const DUPLICATE: &str = "duplicate_block";
pub const BACKWARD: &str = "backward_block";
pub const OVERLAP: &str = "overlapping_block";
pub const TIME_BACKWARD: &str = "time_backwards";
pub const TIME_JUMP: &str = "time_jump";

/// A block's time stamp may leave its sample clock by this much before it is reported.
const TIME_JUMP_NS: u64 = 1_000_000_000;

/// A block that contradicts its channel: bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "topic /daq/{channel}, block {block} of the channel (first_sample {first_sample}, t0_ns {t0_ns}): {message}"
)]
pub struct BlockError {
    pub channel: String,
    /// 1-based, in the channel's order.
    pub block: u64,
    pub first_sample: u64,
    pub t0_ns: u64,
    pub message: String,
}

/// What to do with a checked block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Use it as it is.
    Use,
    /// Use it from this sample on (the ones before were already given).
    From(usize),
    /// Every sample of it was already given: count it nowhere.
    Drop,
}

impl Verdict {
    /// The block as it is to be used (`None`: not at all).
    pub fn apply<'a>(self, b: &'a SampleBlock) -> Option<std::borrow::Cow<'a, SampleBlock>> {
        match self {
            Verdict::Use => Some(std::borrow::Cow::Borrowed(b)),
            Verdict::Drop => None,
            Verdict::From(k) => Some(std::borrow::Cow::Owned(SampleBlock {
                channel: b.channel.clone(),
                unit: b.unit.clone(),
                sample_rate_hz: b.sample_rate_hz,
                first_sample: b.first_sample + k as u64,
                t0_ns: sample_time_ns(b.t0_ns, k as u64, b.sample_rate_hz),
                samples: b.samples[k.min(b.samples.len())..].to_vec(),
            })),
        }
    }
}

/// A checked block: what to use of it, and whether every sample of that part is finite (so
/// that the analysis need not scan it again).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Checkup {
    pub verdict: Verdict,
    pub finite: bool,
}

impl Checkup {
    /// The block as it is to be used (`None`: not at all).
    pub fn apply<'a>(self, b: &'a SampleBlock) -> Option<std::borrow::Cow<'a, SampleBlock>> {
        self.verdict.apply(b)
    }
}

#[derive(Clone, Debug)]
struct ChannelState {
    unit: String,
    rate_hz: f64,
    first_sample: u64,
    first_t0_ns: u64,
    /// One past the last sample index given.
    end_sample: u64,
    last_first_sample: u64,
    last_len: usize,
    last_t0_ns: u64,
    blocks: u64,
}

/// The checks of one stream's channels.
#[derive(Clone, Debug, Default)]
pub struct BlockChecks {
    channels: BTreeMap<String, ChannelState>,
}

/// Number of non-finite samples in `samples`, and the index of the first.
pub fn non_finite(samples: &[f32]) -> Option<(u64, usize)> {
    if crate::signal::all_finite(samples) {
        return None;
    }
    let first = samples.iter().position(|x| !x.is_finite())?;
    let n = samples[first..].iter().filter(|x| !x.is_finite()).count();
    Some((n as u64, first))
}

impl BlockChecks {
    /// Checks block `b`; what it found goes to `events`.
    pub fn check(
        &mut self,
        b: &SampleBlock,
        events: &mut Vec<IngestEvent>,
    ) -> Result<Checkup, BlockError> {
        let block = self.channels.get(&b.channel).map_or(1, |s| s.blocks + 1);
        let error = |message: String| BlockError {
            channel: b.channel.clone(),
            block,
            first_sample: b.first_sample,
            t0_ns: b.t0_ns,
            message,
        };
        if b.channel.is_empty() {
            return Err(error("the block names no channel (channel)".into()));
        }
        let (lo, hi, unit) = LIMITS.sample_rate_hz;
        if !(b.sample_rate_hz.is_finite() && b.sample_rate_hz >= lo && b.sample_rate_hz <= hi) {
            return Err(error(format!(
                "sample_rate_hz {} is outside {lo} to {hi} {unit}",
                b.sample_rate_hz
            )));
        }
        let n = b.samples.len();
        let Some(end) = b.first_sample.checked_add(n as u64) else {
            return Err(error(
                "first_sample plus the block's length overflows".into(),
            ));
        };
        let event = |kind: &str, count: u64, t_ns: u64, detail: String| IngestEvent {
            t_ns,
            channel: b.channel.clone(),
            kind: kind.into(),
            count,
            detail,
            ..Default::default()
        };
        let verdict = match self.channels.get_mut(&b.channel) {
            None => {
                self.channels.insert(
                    b.channel.clone(),
                    ChannelState {
                        unit: b.unit.clone(),
                        rate_hz: b.sample_rate_hz,
                        first_sample: b.first_sample,
                        first_t0_ns: b.t0_ns,
                        end_sample: end,
                        last_first_sample: b.first_sample,
                        last_len: n,
                        last_t0_ns: b.t0_ns,
                        blocks: 1,
                    },
                );
                Verdict::Use
            }
            Some(s) => {
                if b.sample_rate_hz != s.rate_hz {
                    return Err(error(format!(
                        "sample_rate_hz {} differs from the channel's first block's {}",
                        b.sample_rate_hz, s.rate_hz
                    )));
                }
                if b.unit != s.unit {
                    return Err(error(format!(
                        "unit '{}' differs from the channel's first block's '{}'",
                        b.unit, s.unit
                    )));
                }
                s.blocks += 1;
                let verdict = if b.first_sample >= s.end_sample {
                    Verdict::Use
                } else if end <= s.end_sample {
                    let (kind, what) = if b.first_sample == s.last_first_sample && n == s.last_len {
                        (DUPLICATE, "a copy of the block before")
                    } else {
                        (BACKWARD, "samples the channel already gave")
                    };
                    events.push(event(
                        kind,
                        1,
                        b.t0_ns,
                        format!("samples {}..{end}: {what}; not used", b.first_sample),
                    ));
                    Verdict::Drop
                } else {
                    let k = (s.end_sample - b.first_sample) as usize;
                    events.push(event(
                        OVERLAP,
                        1,
                        b.t0_ns,
                        format!(
                            "samples {}..{}: already given; used from sample {}",
                            b.first_sample, s.end_sample, s.end_sample
                        ),
                    ));
                    Verdict::From(k)
                };
                if verdict != Verdict::Drop {
                    // the time stamp against the sample clock of the channel's first block
                    if b.t0_ns < s.last_t0_ns {
                        events.push(event(
                            TIME_BACKWARD,
                            1,
                            b.t0_ns,
                            format!(
                                "t0_ns {} is {:.6} s before the block before's",
                                b.t0_ns,
                                (s.last_t0_ns - b.t0_ns) as f64 * 1e-9
                            ),
                        ));
                    } else if b.first_sample >= s.first_sample {
                        let expected = (s.first_t0_ns as f64
                            + (b.first_sample - s.first_sample) as f64 * 1e9 / s.rate_hz)
                            .min(u64::MAX as f64) as u64;
                        if b.t0_ns.abs_diff(expected) > TIME_JUMP_NS {
                            events.push(event(
                                TIME_JUMP,
                                1,
                                b.t0_ns,
                                format!(
                                    "t0_ns is {:+.3} s off the channel's sample clock",
                                    (b.t0_ns as f64 - expected as f64) * 1e-9
                                ),
                            ));
                        }
                    }
                    s.end_sample = s.end_sample.max(end);
                    s.last_t0_ns = b.t0_ns;
                }
                s.last_first_sample = b.first_sample;
                s.last_len = n;
                verdict
            }
        };
        let from = match verdict {
            Verdict::Use => 0,
            Verdict::From(k) => k,
            Verdict::Drop => {
                return Ok(Checkup {
                    verdict,
                    finite: true,
                });
            }
        };
        let non_finite = non_finite(&b.samples[from.min(n)..]);
        if let Some((count, first)) = non_finite {
            let at = first + from;
            events.push(event(
                NON_FINITE,
                count,
                sample_time_ns(b.t0_ns, at as u64, b.sample_rate_hz),
                format!(
                    "{count} of the block's {n} samples, the first at sample {}",
                    b.first_sample + at as u64
                ),
            ));
        }
        Ok(Checkup {
            verdict,
            finite: non_finite.is_none(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(first: u64, n: usize) -> SampleBlock {
        SampleBlock {
            channel: "accel".into(),
            unit: "m/s^2".into(),
            sample_rate_hz: 1000.0,
            first_sample: first,
            t0_ns: 5_000_000_000 + first * 1_000_000,
            samples: vec![0.5; n],
        }
    }

    fn run(blocks: &[SampleBlock]) -> (Vec<Result<Checkup, BlockError>>, Vec<IngestEvent>) {
        let mut c = BlockChecks::default();
        let mut ev = Vec::new();
        let v = blocks.iter().map(|b| c.check(b, &mut ev)).collect();
        (v, ev)
    }

    #[test]
    fn duplicated_backward_and_overlapping_blocks_are_events_and_counted_once() {
        let (v, ev) = run(&[
            block(0, 100),
            block(100, 100),
            block(100, 100), // duplicate
            block(50, 100),  // backward, inside what was given
            block(150, 100), // overlaps 150..200
            block(400, 100), // a gap: used
        ]);
        let v: Vec<Verdict> = v.into_iter().map(|x| x.unwrap().verdict).collect();
        assert_eq!(
            v,
            [
                Verdict::Use,
                Verdict::Use,
                Verdict::Drop,
                Verdict::Drop,
                Verdict::From(50),
                Verdict::Use
            ]
        );
        let kinds: Vec<&str> = ev.iter().map(|e| e.kind.as_str()).collect();
        assert_eq!(kinds, [DUPLICATE, BACKWARD, OVERLAP]);
        let overlapping = block(150, 100);
        let t = Verdict::From(50).apply(&overlapping).unwrap();
        assert_eq!((t.first_sample, t.samples.len()), (200, 50));
        assert_eq!(t.t0_ns, block(200, 1).t0_ns);
    }

    #[test]
    fn a_rate_or_unit_that_changes_or_a_rate_out_of_range_is_an_error_naming_the_block() {
        for rate in [0.0, -1.0, f64::NAN, 1e30] {
            let mut b = block(0, 10);
            b.sample_rate_hz = rate;
            let (v, _) = run(&[b]);
            let e = v[0].clone().unwrap_err();
            assert!(e.to_string().contains("sample_rate_hz"), "{e}");
            assert!(e.to_string().contains("topic /daq/accel, block 1"), "{e}");
        }
        let mut b = block(10, 10);
        b.sample_rate_hz = 2000.0;
        let (v, _) = run(&[block(0, 10), b]);
        assert!(v[1].clone().unwrap_err().to_string().contains("block 2"));
        let mut b = block(10, 10);
        b.unit = "g".into();
        let (v, _) = run(&[block(0, 10), b]);
        assert!(v[1].clone().unwrap_err().to_string().contains("unit 'g'"));
        let (v, _) = run(&[block(u64::MAX - 3, 10)]);
        assert!(v[0].is_err());
    }

    #[test]
    fn non_finite_samples_and_time_stamps_off_the_sample_clock_are_reported_with_their_time() {
        let mut b = block(100, 100);
        b.samples[7] = f32::NAN;
        b.samples[9] = f32::INFINITY;
        let mut late = block(200, 100);
        late.t0_ns += 3 * 365 * 86_400 * 1_000_000_000;
        let mut back = block(300, 100);
        back.t0_ns = 1;
        // a non-finite sample in the part of an overlapping block already given is no event
        let mut overlapping = block(350, 100);
        overlapping.samples[20] = f32::NAN;
        let (v, ev) = run(&[block(0, 100), b, late, back, overlapping]);
        let v: Vec<Checkup> = v.into_iter().map(|x| x.unwrap()).collect();
        let verdicts: Vec<Verdict> = v.iter().map(|c| c.verdict).collect();
        assert_eq!(verdicts[..4], [Verdict::Use; 4]);
        assert_eq!(verdicts[4], Verdict::From(50));
        let finite: Vec<bool> = v.iter().map(|c| c.finite).collect();
        assert_eq!(finite, [true, false, true, true, true]);
        assert_eq!(ev[0].kind, NON_FINITE);
        assert_eq!(ev[0].count, 2);
        assert_eq!(ev[0].t_ns, 5_000_000_000 + 107 * 1_000_000);
        assert_eq!(ev[1].kind, TIME_JUMP);
        assert_eq!(ev[2].kind, TIME_BACKWARD);
        assert_eq!(ev.iter().filter(|e| e.kind == NON_FINITE).count(), 1);
    }
}
