//! What every source gives the pipeline, and how a source is driven: `SourceEvent`s in
//! stream order, paced at a multiple of real time or as fast as possible, stopped after a
//! given length of data, each stream ending with the reason it stopped.

use crate::proto::{IngestEvent, SampleBlock};
use crate::session::Session;
use std::time::{Duration, Instant};

/// One event of a source, in stream order.
#[derive(Clone, Debug)]
pub enum SourceEvent {
    /// The source is open (READY=1 the first time, for the daemon).
    Opened(String),
    /// An acquisition starts: every block until the next `Session` belongs to it.
    Session(Box<Session>),
    /// The source holds no readable session (an external writer's recording): what is
    /// wrong; its blocks follow.
    NoSession(String),
    Block(SampleBlock),
    /// Lost, reordered or unknown frames and the like.
    Ingest(IngestEvent),
    /// A results message already in a recording (`/spinrig/...`), by topic.
    Recorded {
        topic: String,
    },
    /// The source failed; it is retried when `retrying`, otherwise it ends.
    Failed {
        message: String,
        retrying: bool,
    },
    /// The stream ends, and why (`StopReason`).
    End(StopReason),
}

/// Why a stream ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    EndOfRecording,
    EndOfLog,
    EndOfSimulation,
    EndOfSource,
    /// `--duration` of data passed.
    Duration,
    /// The source failed for good.
    Failed,
}

impl StopReason {
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::EndOfRecording => "end of the recording",
            StopReason::EndOfLog => "end of the candump log",
            StopReason::EndOfSimulation => "end of the simulated session",
            StopReason::EndOfSource => "end of the source",
            StopReason::Duration => "--duration",
            StopReason::Failed => "the source's failure",
        }
    }
}

/// A source of events: an iterator that says why it ended.
pub trait Source: Iterator<Item = SourceEvent> {
    /// Why the stream ended, once `next` gave `None` (a failure is an event before it).
    fn end_reason(&self) -> StopReason;
}

/// Sleeps so that data time `t_ns` is not delivered before its wall-clock moment, at
/// `speed` times real time. A stamp more than `MAX_STEP_NS` past the latest one (a clock that
/// jumped, a block stamped years ahead) is not waited for: the pacing goes on from it.
#[derive(Clone, Debug)]
pub struct Pacer {
    speed: f64,
    start_wall: Instant,
    start_data_ns: Option<u64>,
    latest_ns: u64,
    /// A stamp that jumped ahead, not yet followed by another.
    jumped_to: Option<u64>,
}

/// The largest step of data time a pacer waits for between two events.
pub const MAX_STEP_NS: u64 = 1_000_000_000;

impl Default for Pacer {
    fn default() -> Self {
        Self::new(1.0)
    }
}

impl Pacer {
    /// `speed` times real time (1: real time).
    pub fn new(speed: f64) -> Self {
        Self {
            speed: if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            },
            start_wall: Instant::now(),
            start_data_ns: None,
            latest_ns: 0,
            jumped_to: None,
        }
    }

    pub fn wait_until(&mut self, t_ns: u64) {
        let start = match self.start_data_ns {
            Some(s) => s,
            None => {
                // the first stamp starts both the pacing and the latest stamp seen
                self.start_data_ns = Some(t_ns);
                self.latest_ns = t_ns;
                t_ns
            }
        };
        if t_ns > self.latest_ns.saturating_add(MAX_STEP_NS) {
            // a jump: one stamp out of line is not waited for; a second one just after it
            // means the clock itself moved, and the pacing goes on from there
            match self.jumped_to {
                Some(j) if t_ns >= j && t_ns - j <= MAX_STEP_NS => {
                    tracing::debug!(
                        jump_s = (j - self.latest_ns) as f64 * 1e-9,
                        "time stamps jumped forward; pacing goes on from the new stamps"
                    );
                    self.start_data_ns = Some(start.saturating_add(j - self.latest_ns));
                    self.latest_ns = t_ns;
                    self.jumped_to = None;
                }
                _ => {
                    self.jumped_to = Some(t_ns);
                    return;
                }
            }
        } else {
            self.jumped_to = None;
            self.latest_ns = self.latest_ns.max(t_ns);
        }
        let start = self.start_data_ns.unwrap_or(start);
        let due = Duration::from_secs_f64(t_ns.saturating_sub(start) as f64 * 1e-9 / self.speed);
        let now = self.start_wall.elapsed();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// Ends a stream once `duration_s` of data has passed since its first block.
#[derive(Clone, Copy, Debug)]
pub struct DurationLimit {
    duration_s: f64,
    first_ns: Option<u64>,
}

impl DurationLimit {
    pub fn new(duration_s: f64) -> Self {
        Self {
            duration_s,
            first_ns: None,
        }
    }

    /// Whether a block stamped `t0_ns` is past the limit.
    pub fn reached(&mut self, t0_ns: u64) -> bool {
        let first = *self.first_ns.get_or_insert(t0_ns);
        t0_ns.saturating_sub(first) as f64 * 1e-9 >= self.duration_s
    }
}

/// A source driven: paced (`pace`), cut at a length of data (`limit`), ending with
/// `SourceEvent::End` and its reason.
pub struct Driven<S> {
    source: S,
    pace: Option<Pacer>,
    limit: Option<DurationLimit>,
    ended: bool,
}

impl<S: Source> Driven<S> {
    /// `speed`: times real time (`None`: as fast as possible); `duration_s`: data to pass.
    pub fn new(source: S, speed: Option<f64>, duration_s: Option<f64>) -> Self {
        Self {
            source,
            pace: speed.map(Pacer::new),
            limit: duration_s.map(DurationLimit::new),
            ended: false,
        }
    }

    pub fn source(&self) -> &S {
        &self.source
    }

    pub fn into_source(self) -> S {
        self.source
    }
}

impl<S: Source> Iterator for Driven<S> {
    type Item = SourceEvent;
    fn next(&mut self) -> Option<SourceEvent> {
        if self.ended {
            return None;
        }
        match self.source.next() {
            None => {
                self.ended = true;
                Some(SourceEvent::End(self.source.end_reason()))
            }
            Some(SourceEvent::Block(b)) => {
                if self.limit.as_mut().is_some_and(|l| l.reached(b.t0_ns)) {
                    self.ended = true;
                    return Some(SourceEvent::End(StopReason::Duration));
                }
                if let Some(p) = self.pace.as_mut() {
                    p.wait_until(b.t0_ns);
                }
                Some(SourceEvent::Block(b))
            }
            Some(e) => Some(e),
        }
    }
}

/// The samples an item carries, which bound what a reading thread holds ahead
/// (`read_ahead`).
pub trait Samples {
    fn samples(&self) -> usize;
}

impl Samples for SourceEvent {
    fn samples(&self) -> usize {
        match self {
            SourceEvent::Block(b) => b.samples.len(),
            _ => 0,
        }
    }
}

/// Events a reading thread hands on at once: at most this many (the first batch holds one
/// event and each next one twice as many, up to this, so that a session's first events, which
/// its consumer sets up from, do not wait for the blocks behind them) ...
const AHEAD_BATCH_EVENTS: usize = 64;
/// ... or as many as hold this many samples.
const AHEAD_BATCH_SAMPLES: usize = 1 << 16;
/// Batches read ahead of the consumer: with the batch bounds, at most 1 M samples (4 MB)
/// wait.
const AHEAD_BATCHES: usize = 16;

/// Reads `events` on a thread of its own, ahead of `consume`, which gets them in order on
/// this one: decoding a file overlaps its analysis. What is read ahead is bounded
/// (`AHEAD_BATCHES`); when `consume` returns early the reading stops at its next batch. The
/// source comes back with what `consume` gave. Meant for sources read as fast as possible: a
/// paced source would be handed on in batches.
pub fn read_ahead<S, I, T>(
    events: S,
    consume: impl FnOnce(&mut dyn Iterator<Item = I>) -> T,
) -> (S, T)
where
    S: Iterator<Item = I> + Send,
    I: Samples + Send,
{
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<I>>(AHEAD_BATCHES);
        let reader = scope.spawn(move || {
            let mut events = events;
            let mut batch = Vec::with_capacity(AHEAD_BATCH_EVENTS);
            let (mut samples, mut limit) = (0, 1);
            for e in events.by_ref() {
                samples += e.samples();
                batch.push(e);
                if batch.len() >= limit || samples >= AHEAD_BATCH_SAMPLES {
                    samples = 0;
                    limit = (2 * limit).min(AHEAD_BATCH_EVENTS);
                    let full =
                        std::mem::replace(&mut batch, Vec::with_capacity(AHEAD_BATCH_EVENTS));
                    if tx.send(full).is_err() {
                        return events;
                    }
                }
            }
            if !batch.is_empty() {
                // the consumer may be gone: then nobody wants the rest
                let _ = tx.send(batch);
            }
            events
        });
        let out = consume(&mut rx.iter().flatten());
        drop(rx);
        let events = match reader.join() {
            Ok(events) => events,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        (events, out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Blocks(std::vec::IntoIter<SampleBlock>);
    impl Iterator for Blocks {
        type Item = SourceEvent;
        fn next(&mut self) -> Option<SourceEvent> {
            self.0.next().map(SourceEvent::Block)
        }
    }
    impl Source for Blocks {
        fn end_reason(&self) -> StopReason {
            StopReason::EndOfRecording
        }
    }

    fn blocks(n: u64, step_ns: u64) -> Blocks {
        Blocks(
            (0..n)
                .map(|i| SampleBlock {
                    t0_ns: 1_000 + i * step_ns,
                    ..Default::default()
                })
                .collect::<Vec<_>>()
                .into_iter(),
        )
    }

    fn stamps(events: &mut dyn Iterator<Item = SourceEvent>) -> Vec<u64> {
        events
            .filter_map(|e| match e {
                SourceEvent::Block(b) => Some(b.t0_ns),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn events_read_ahead_come_in_order_and_the_reading_stops_with_the_consumer() {
        let direct = stamps(&mut Driven::new(blocks(5000, 10), None, None));
        let (_, ahead) = read_ahead(Driven::new(blocks(5000, 10), None, None), |e| stamps(e));
        assert_eq!(ahead, direct);
        // a consumer that stops after three events: the reader stops within its bound
        let (rest, taken) = read_ahead(blocks(100_000, 10), |e| e.take(3).count());
        assert_eq!(taken, 3);
        let left = rest.0.len();
        assert!(
            left > 100_000 - 3 - (AHEAD_BATCHES + 2) * AHEAD_BATCH_EVENTS,
            "{left}"
        );
    }

    #[test]
    fn the_first_event_read_ahead_is_handed_on_before_the_next_is_read() {
        // a source whose second event waits for the consumer to have the first: were the first
        // held back for a batch, the source would wait in vain
        let (got_first, first_seen) = std::sync::mpsc::channel::<()>();
        let waited_in_vain = std::sync::atomic::AtomicBool::new(false);
        let flag = &waited_in_vain;
        let mut left = blocks(200, 10);
        let mut read = 0;
        let source = std::iter::from_fn(move || {
            read += 1;
            if read == 2
                && first_seen
                    .recv_timeout(std::time::Duration::from_secs(10))
                    .is_err()
            {
                flag.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            left.next()
        });
        let (_, n) = read_ahead(source, |events| {
            let mut n = 0;
            for _ in events {
                if n == 0 {
                    let _ = got_first.send(());
                }
                n += 1;
            }
            n
        });
        assert_eq!(n, 200);
        assert!(!waited_in_vain.load(std::sync::atomic::Ordering::Relaxed));
    }

    #[test]
    fn a_block_stamped_years_ahead_is_not_waited_for() {
        let (t0, years) = (1_000_000_000_000, 3 * 365 * 86_400 * 1_000_000_000);
        // one stamp out of line: not waited for, the pacing goes on
        let mut p = Pacer::new(1.0);
        let started = Instant::now();
        p.wait_until(t0);
        p.wait_until(t0 + years);
        p.wait_until(t0 + 100_000_000);
        let waited = started.elapsed().as_secs_f64();
        assert!((0.09..0.4).contains(&waited), "waited {waited} s");
        // the clock itself jumped: the pacing goes on from the new stamps
        let mut p = Pacer::new(1.0);
        let started = Instant::now();
        p.wait_until(t0);
        p.wait_until(t0 + years);
        p.wait_until(t0 + years + 100_000_000);
        let waited = started.elapsed().as_secs_f64();
        assert!((0.09..0.4).contains(&waited), "waited {waited} s");
    }

    #[test]
    fn a_stream_cut_by_its_duration_says_so_and_one_that_ran_out_says_that() {
        // 10 blocks 0.2 s apart: 1 s of data admits the blocks at 0 to 0.8 s
        let cut: Vec<SourceEvent> = Driven::new(blocks(10, 200_000_000), None, Some(1.0)).collect();
        assert_eq!(cut.len(), 6);
        assert!(matches!(cut[5], SourceEvent::End(StopReason::Duration)));
        let all: Vec<SourceEvent> = Driven::new(blocks(3, 200_000_000), None, Some(1.0)).collect();
        assert_eq!(all.len(), 4);
        assert!(matches!(
            all[3],
            SourceEvent::End(StopReason::EndOfRecording)
        ));
    }
}
