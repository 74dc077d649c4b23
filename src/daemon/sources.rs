//! The daemon's sources in motion: a blocking source (the simulated rig, a replayed file)
//! driven in a thread, and the CAN interface in a task that reopens it after a failure; both
//! send `pipeline::SourceEvent`s down the loop's channel.

use super::{CanOpener, wall_ns};
use crate::config::RigConfig;
use crate::pipeline::{Driven, DurationLimit, Source, SourceEvent, StopReason};
use crate::session::Session;
use crate::source::can::{Decoded, FrameDecoder};
use std::time::{Duration, Instant};
use tokio::sync::mpsc::Sender;

/// What the loop receives: an event and when the source sent it (how long it waited in the
/// queue is how far the loop is behind the source).
pub(super) type Feed = (Instant, SourceEvent);

/// The sending end of the loop's queue: every event stamped with the instant it is sent.
#[derive(Clone)]
pub(super) struct FeedSender(pub(super) Sender<Feed>);

impl FeedSender {
    async fn send(&self, e: SourceEvent) -> Result<(), ()> {
        self.0.send((Instant::now(), e)).await.map_err(|_| ())
    }
    fn blocking_send(&self, e: SourceEvent) -> Result<(), ()> {
        self.0.blocking_send((Instant::now(), e)).map_err(|_| ())
    }
    async fn closed(&self) {
        self.0.closed().await
    }
}

/// A blocking source in a thread: `opened` announced, the events paced at `speed` times
/// real time, cut after `duration_s` of data, ending with the reason. A live source
/// (`restamp`, the simulated rig) is stamped with the wall clock from the moment its session
/// starts (not from when it was made).
pub(super) fn start_blocking<S: Source + Send + 'static>(
    source: S,
    opened: String,
    speed: f64,
    duration_s: Option<f64>,
    restamp: bool,
    tx: FeedSender,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        if tx.blocking_send(SourceEvent::Opened(opened)).is_err() {
            return;
        }
        let mut shift_ns = 0;
        for mut event in Driven::new(source, Some(speed), duration_s) {
            match &mut event {
                SourceEvent::Session(s) if restamp => {
                    shift_ns = wall_ns().saturating_sub(s.start_ns);
                    s.start_ns += shift_ns;
                }
                SourceEvent::Block(b) => b.t0_ns += shift_ns,
                _ => {}
            }
            if tx.blocking_send(event).is_err() {
                return; // the daemon is stopping
            }
        }
    })
}

/// The CAN source: opens the interface, decodes frames into blocks, and on a failure reports
/// it, flushes what was decoded and tries again every `retry`. Each opening is a new
/// acquisition (sample indices restart), announced by a `SourceEvent::Session` at its first frame. After `duration_s` of data
/// (from the first frame of the run) it ends with `StopReason::Duration`.
pub(super) async fn can_source(
    config: RigConfig,
    config_toml: String,
    mut opener: CanOpener,
    retry: Duration,
    duration_s: Option<f64>,
    tx: FeedSender,
) {
    let mut limit = duration_s.map(DurationLimit::new);
    let mut last_error = String::new();
    let mut out = Vec::new();
    loop {
        let mut reader = match opener() {
            Ok(r) => r,
            Err(e) => {
                let message = e.to_string();
                // the same failure again and again is reported once
                if message == last_error {
                    tracing::debug!("CAN interface still not available; retrying in {retry:?}");
                } else {
                    last_error = message.clone();
                    let failed = SourceEvent::Failed {
                        message,
                        retrying: true,
                    };
                    if tx.send(failed).await.is_err() {
                        return;
                    }
                }
                tokio::select! {
                    _ = tokio::time::sleep(retry) => continue,
                    _ = tx.closed() => return,
                }
            }
        };
        last_error.clear();
        let interface = config.can.as_ref().map_or("can", |c| c.interface.as_str());
        if tx
            .send(SourceEvent::Opened(interface.into()))
            .await
            .is_err()
        {
            return;
        }
        let mut decoder = FrameDecoder::new(&config);
        let mut announced = false;
        let failure = loop {
            let frame = tokio::select! {
                f = reader.next_frame() => f,
                _ = tx.closed() => return,
            };
            let frame = match frame {
                Ok(f) => f,
                Err(e) => break e.to_string(),
            };
            decoder.push(&frame, &mut out);
            if !announced && let Some(start_ns) = decoder.start_ns() {
                announced = true;
                let session = Session::from_config(&config, &config_toml, "can", start_ns);
                if tx
                    .send(SourceEvent::Session(Box::new(session)))
                    .await
                    .is_err()
                {
                    return;
                }
            }
            if let Some(l) = limit.as_mut()
                && l.reached(frame.t_ns)
            {
                let _ = tx.send(SourceEvent::End(StopReason::Duration)).await;
                return;
            }
            for d in out.drain(..) {
                let feed = match d {
                    Decoded::Block(b) => SourceEvent::Block(b),
                    Decoded::Event(e) => SourceEvent::Ingest(e),
                };
                if tx.send(feed).await.is_err() {
                    return;
                }
            }
        };
        decoder.finish(&mut out);
        for d in out.drain(..) {
            if let Decoded::Block(b) = d
                && tx.send(SourceEvent::Block(b)).await.is_err()
            {
                return;
            }
        }
        last_error = failure.clone();
        let failed = SourceEvent::Failed {
            message: failure,
            retrying: true,
        };
        if tx.send(failed).await.is_err() {
            return;
        }
        tokio::select! {
            _ = tokio::time::sleep(retry) => {}
            _ = tx.closed() => return,
        }
    }
}
