//! The live view of `spinrig run`: a Foxglove WebSocket server (the `foxglove` crate) that
//! publishes the raw channels, decimated for display on `/live/<channel>`, and every results
//! message on the same `/spinrig/...` topic and schema as the recording, so one Foxglove
//! layout serves the live rig and recorded sessions' results alike. Messages are encoded only
//! for topics someone subscribed to; a slow client loses its oldest messages, never the
//! daemon's time. Viewers connect through `front`, which also lets in those that speak the
//! protocol under its older name.

use crate::analysis::ResultMessage;
use crate::config::LiveSection;
use crate::dsp::decimate::PeakDecimator;
use crate::proto::{FILE_DESCRIPTOR_SET, SampleBlock};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use std::collections::HashMap;
use std::sync::Arc;

mod front;
pub use front::WEBSOCKET_V1;

/// Topic prefix of the decimated raw channels.
pub const LIVE_PREFIX: &str = "/live/";

/// Bytes of messages the server may queue for one client (the oldest are dropped beyond it):
/// what bounds the daemon's memory whatever its clients do.
const CLIENT_QUEUE_BYTES: usize = 512 << 10;

/// How long a stopping daemon waits for its clients to take the close.
const STOP_WAIT: std::time::Duration = std::time::Duration::from_millis(300);

/// Messages a client's queue holds: `CLIENT_QUEUE_BYTES` of the largest message, a raw
/// display block (`display_rate_hz` x `display_block_s` float samples).
fn client_backlog(config: &LiveSection) -> usize {
    let samples = (config.display_rate_hz * config.display_block_s).clamp(1.0, 1e9);
    let bytes = 64.0 + 4.0 * samples;
    ((CLIENT_QUEUE_BYTES as f64 / bytes) as usize).clamp(8, 1024)
}

/// Whether `host` keeps the live view on this machine.
fn is_loopback(host: &str) -> bool {
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("live view: cannot listen on {host}:{port} (daemon.live.host/port): {message}")]
    Listen {
        host: String,
        port: u16,
        message: String,
    },
    #[error("live view: cannot make the channel for {topic}: {message}")]
    Channel { topic: String, message: String },
}

struct RawDisplay {
    channel: Arc<RawChannel>,
    decimator: PeakDecimator,
    pending: SampleBlock,
    samples_per_message: usize,
}

/// The running server and its channels.
pub struct LiveView {
    context: Arc<Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    /// The viewers' port (`front`), and the task that accepts on it.
    port: u16,
    front: tokio::task::JoinHandle<()>,
    channels: HashMap<String, Arc<RawChannel>>,
    raw: HashMap<String, RawDisplay>,
    display_rate_hz: f64,
    display_block_s: f64,
    buf: Vec<u8>,
    scratch: Vec<f32>,
    published: u64,
}

impl LiveView {
    /// Starts the server (on the current tokio runtime).
    pub async fn start(config: &LiveSection, rig: &str) -> Result<Self, LiveError> {
        let context = Context::new();
        if !is_loopback(&config.host) {
            tracing::warn!(
                host = %config.host,
                "the live view listens beyond this machine and has no authentication: anyone \
                 who reaches the port sees the rig's data (keep daemon.live.host = \"127.0.0.1\" \
                 and use an SSH tunnel)"
            );
        }
        let backlog = client_backlog(config);
        tracing::debug!(
            messages = backlog,
            "live view: each client's queue; a slow client loses its oldest messages"
        );
        let listen_error = |message: String| LiveError::Listen {
            host: config.host.clone(),
            port: config.port,
            message,
        };
        // viewers connect to `front`; the server listens on loopback behind it
        let listener = tokio::net::TcpListener::bind((config.host.as_str(), config.port))
            .await
            .map_err(|e| listen_error(e.to_string()))?;
        let port = listener
            .local_addr()
            .map_err(|e| listen_error(e.to_string()))?
            .port();
        let server = WebSocketServer::new()
            .name(format!("spinrig {rig}"))
            .message_backlog_size(backlog)
            .context(&context)
            .bind("127.0.0.1", 0)
            .start()
            .await
            .map_err(|e| listen_error(format!("the server behind the port: {e}")))?;
        let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let front = tokio::spawn(front::serve(listener, inner));
        Ok(Self {
            context,
            server: Some(server),
            port,
            front,
            channels: HashMap::new(),
            raw: HashMap::new(),
            display_rate_hz: config.display_rate_hz,
            display_block_s: config.display_block_s,
            buf: Vec::new(),
            scratch: Vec::new(),
            published: 0,
        })
    }

    /// The port listened on (the configured one, or the system's choice for 0).
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Messages sent to at least one subscriber.
    pub fn published(&self) -> u64 {
        self.published
    }

    fn channel(&mut self, topic: &str, schema: &str) -> Result<Arc<RawChannel>, LiveError> {
        if let Some(c) = self.channels.get(topic) {
            return Ok(c.clone());
        }
        let channel = self
            .context
            .channel_builder(topic)
            .message_encoding("protobuf")
            .schema(Schema::new(schema, "protobuf", FILE_DESCRIPTOR_SET))
            .build_raw()
            .map_err(|e| LiveError::Channel {
                topic: topic.into(),
                message: e.to_string(),
            })?;
        self.channels.insert(topic.into(), channel.clone());
        Ok(channel)
    }

    /// Takes a raw block: decimated, and published once `display_block_s` of it has gathered.
    pub fn block(&mut self, block: &SampleBlock) -> Result<(), LiveError> {
        // the channel's display state is made once; later blocks find it without allocating
        if !self.raw.contains_key(&block.channel) {
            let channel = self.channel(
                &format!("{LIVE_PREFIX}{}", block.channel),
                "spinrig.v1.SampleBlock",
            )?;
            let factor = PeakDecimator::factor_for(block.sample_rate_hz, self.display_rate_hz);
            let out_rate = block.sample_rate_hz / factor as f64;
            let samples_per_message = ((self.display_block_s * out_rate).round() as usize).max(1);
            let display = RawDisplay {
                channel,
                decimator: PeakDecimator::new(factor),
                pending: SampleBlock {
                    channel: block.channel.clone(),
                    unit: block.unit.clone(),
                    sample_rate_hz: out_rate,
                    samples: Vec::with_capacity(samples_per_message),
                    ..Default::default()
                },
                samples_per_message,
            };
            self.raw.insert(block.channel.clone(), display);
        }
        let Some(display) = self.raw.get_mut(&block.channel) else {
            return Ok(());
        };
        let factor = display.decimator.factor() as u64;
        // decimated index of the next output sample, and the time of a decimated index
        // (the group completed first in this block began at or before its first sample)
        let mut next = block.first_sample / factor;
        let time_of = |j: u64| {
            let offset = (j * factor) as f64 - block.first_sample as f64;
            (block.t0_ns as f64 + offset * 1e9 / block.sample_rate_hz).max(0.0) as u64
        };
        self.scratch.clear();
        display.decimator.push(&block.samples, &mut self.scratch);
        let mut rest = self.scratch.as_slice();
        while !rest.is_empty() {
            if display.pending.samples.is_empty() {
                display.pending.first_sample = next;
                display.pending.t0_ns = time_of(next);
            }
            let take =
                (display.samples_per_message - display.pending.samples.len()).min(rest.len());
            display.pending.samples.extend_from_slice(&rest[..take]);
            rest = &rest[take..];
            next += take as u64;
            if display.pending.samples.len() == display.samples_per_message {
                if display.channel.has_sinks() {
                    self.buf.clear();
                    prost::Message::encode_raw(&display.pending, &mut self.buf);
                    send(&display.channel, &self.buf, display.pending.t0_ns);
                    self.published += 1;
                }
                display.pending.samples.clear();
            }
        }
        Ok(())
    }

    /// Publishes a results message on its topic.
    pub fn result(
        &mut self,
        topic: &str,
        message: &ResultMessage,
        log_time_ns: u64,
    ) -> Result<(), LiveError> {
        let channel = self.channel(topic, &message.schema_name())?;
        if channel.has_sinks() {
            self.buf.clear();
            message.encode_into(&mut self.buf);
            send(&channel, &self.buf, log_time_ns);
            self.published += 1;
        }
        Ok(())
    }

    /// Stops the server, closing the clients' connections; clients that do not take the close (they never read) are not
    /// waited for beyond `STOP_WAIT`.
    pub async fn stop(mut self) {
        self.front.abort();
        if let Some(s) = self.server.take()
            && tokio::time::timeout(STOP_WAIT, s.stop().wait())
                .await
                .is_err()
        {
            tracing::debug!("live view: clients did not close in time; not waited for");
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.front.abort();
    }
}

fn send(channel: &RawChannel, message: &[u8], log_time_ns: u64) {
    channel.log_with_meta(
        message,
        PartialMetadata {
            log_time: Some(log_time_ns),
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_queue_holds_about_half_a_megabyte_of_the_largest_message() {
        let mut c = LiveSection::default();
        assert_eq!(client_backlog(&c), 606); // 200-sample blocks of 864 bytes
        c.display_rate_hz = 51_200.0;
        assert_eq!(client_backlog(&c), 25); // 5120-sample blocks of 20.5 kB
        c.display_rate_hz = 1e7;
        assert_eq!(client_backlog(&c), 8);
        assert!(is_loopback("127.0.0.1") && is_loopback("::1") && is_loopback("localhost"));
        assert!(!is_loopback("0.0.0.0") && !is_loopback("192.168.1.20"));
    }
}
