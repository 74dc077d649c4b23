//! CAN ingest: the frame layout decoder shared by the socket and candump-log sources and the
//! encoder the simulator uses to make CAN sessions; `candump` the candump `-l` text log,
//! `socket` the SocketCAN socket (classic and FD) under tokio.
//!
//! Frame layout (from the rig config, see `config::CanLayout`): byte 0 is a per-ID sequence
//! counter, then `samples_per_frame` little-endian samples. Lost frames (a counter jump),
//! out-of-order or repeated frames (a counter step backwards), unknown IDs and wrong lengths
//! are counted, logged and published as `IngestEvent`s; lost samples show in the recording as
//! a jump of `first_sample`. Nothing is filled in.

use crate::config::{CanLayout, ChannelSpec, RigConfig, SampleFormat};
use crate::proto::{IngestEvent, SampleBlock};
use crate::signal::sample_time_ns;
use std::collections::{BTreeMap, HashMap};
use std::io::BufRead;
use std::path::{Path, PathBuf};

mod candump;
pub mod socket;

pub use candump::{CandumpError, CandumpReader, format_candump_line, parse_candump_line};

/// A received CAN frame, classic or FD.
#[derive(Clone, Debug, PartialEq)]
pub struct CanFrame {
    /// Reception time, ns since the Unix epoch.
    pub t_ns: u64,
    pub id: u32,
    pub extended: bool,
    pub fd: bool,
    pub data: Vec<u8>,
}

/// Counts of what the decoder could not use, over the session.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct DecodeStats {
    pub frames: u64,
    pub decoded_frames: u64,
    pub lost_frames: u64,
    pub lost_samples: u64,
    pub out_of_order: u64,
    pub unknown_id: u64,
    pub wrong_length: u64,
    /// Frames per unknown ID.
    pub unknown_ids: BTreeMap<String, u64>,
}

/// What decoding produced.
#[derive(Clone, Debug, PartialEq)]
pub enum Decoded {
    Block(SampleBlock),
    Event(IngestEvent),
}

struct ChannelState {
    spec: ChannelSpec,
    layout: CanLayout,
    expected_seq: Option<u8>,
    /// Index of the next sample this channel expects.
    next_sample: u64,
    buf: Vec<f32>,
    buf_first: u64,
}

/// Turns frames into sample blocks of `block_size` (shorter where a gap cuts one).
pub struct FrameDecoder {
    channels: Vec<ChannelState>,
    by_id: HashMap<u32, usize>,
    sample_rate_hz: f64,
    block_size: usize,
    start_ns: Option<u64>,
    stats: DecodeStats,
}

impl FrameDecoder {
    /// A decoder for the channels of `config` that have a CAN layout.
    pub fn new(config: &RigConfig) -> Self {
        let channels: Vec<ChannelState> = config
            .channels
            .iter()
            .filter_map(|c| {
                c.can.clone().map(|layout| ChannelState {
                    spec: c.clone(),
                    layout,
                    expected_seq: None,
                    next_sample: 0,
                    buf: Vec::with_capacity(config.daq.block_size),
                    buf_first: 0,
                })
            })
            .collect();
        let by_id = channels
            .iter()
            .enumerate()
            .map(|(i, c)| (c.layout.id, i))
            .collect();
        Self {
            channels,
            by_id,
            sample_rate_hz: config.daq.sample_rate_hz,
            block_size: config.daq.block_size,
            start_ns: None,
            stats: DecodeStats::default(),
        }
    }

    pub fn has_channels(&self) -> bool {
        !self.channels.is_empty()
    }

    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// Acquisition start: the first frame's time.
    pub fn start_ns(&self) -> Option<u64> {
        self.start_ns
    }

    fn flush(&mut self, i: usize, out: &mut Vec<Decoded>) {
        let start = self.start_ns.unwrap_or(0);
        let fs = self.sample_rate_hz;
        let c = &mut self.channels[i];
        if c.buf.is_empty() {
            return;
        }
        out.push(Decoded::Block(SampleBlock {
            channel: c.spec.name.clone(),
            unit: c.spec.unit.clone(),
            sample_rate_hz: fs,
            first_sample: c.buf_first,
            t0_ns: sample_time_ns(start, c.buf_first, fs),
            samples: std::mem::replace(&mut c.buf, Vec::with_capacity(self.block_size)),
        }));
    }

    fn event(&self, frame: &CanFrame, channel: &str, kind: &str, detail: String) -> IngestEvent {
        IngestEvent {
            t_ns: frame.t_ns,
            channel: channel.to_string(),
            kind: kind.to_string(),
            count: 1,
            first_missing_sample: 0,
            missing_samples: 0,
            detail,
        }
    }

    /// Decodes one frame, appending blocks that filled up and events.
    pub fn push(&mut self, frame: &CanFrame, out: &mut Vec<Decoded>) {
        self.stats.frames += 1;
        self.start_ns.get_or_insert(frame.t_ns);
        let Some(&i) = self.by_id.get(&frame.id) else {
            self.stats.unknown_id += 1;
            let key = format!("{:#x}", frame.id);
            let n = self.stats.unknown_ids.entry(key.clone()).or_insert(0);
            *n += 1;
            if *n == 1 {
                tracing::warn!(id = %key, "CAN frame with an ID no channel uses; counting them");
                out.push(Decoded::Event(self.event(
                    frame,
                    "",
                    "unknown_id",
                    format!("CAN ID {key} is not in the rig config"),
                )));
            }
            return;
        };
        let (name, expected_len) = {
            let c = &self.channels[i];
            (c.spec.name.clone(), c.layout.payload_len())
        };
        // CAN FD carries 0-8, 12, 16, 20, 24, 32, 48 or 64 bytes: a layout between those is
        // padded to the next by the sender's driver, and a reader gets the padding too
        let padded = frame.fd && frame.data.len() == fd_frame_len(expected_len);
        if frame.data.len() != expected_len && !padded {
            self.stats.wrong_length += 1;
            tracing::warn!(channel = %name, id = frame.id, len = frame.data.len(), expected = expected_len, "CAN frame of the wrong length dropped");
            out.push(Decoded::Event(self.event(
                frame,
                &name,
                "wrong_length",
                format!(
                    "{} bytes, the layout needs {expected_len}",
                    frame.data.len()
                ),
            )));
            return;
        }
        let seq = frame.data[0];
        let spf = self.channels[i].layout.samples_per_frame as u64;
        if let Some(expected) = self.channels[i].expected_seq {
            let jump = seq.wrapping_sub(expected);
            if jump >= 128 {
                self.stats.out_of_order += 1;
                tracing::warn!(channel = %name, seq, expected, "CAN frame out of order or repeated; dropped");
                out.push(Decoded::Event(self.event(
                    frame,
                    &name,
                    "out_of_order",
                    format!("sequence {seq}, expected {expected}"),
                )));
                return;
            }
            if jump > 0 {
                self.flush(i, out);
                let lost = u64::from(jump);
                let c = &mut self.channels[i];
                let first_missing = c.next_sample;
                c.next_sample += lost * spf;
                self.stats.lost_frames += lost;
                self.stats.lost_samples += lost * spf;
                tracing::warn!(channel = %name, lost_frames = lost, first_missing, "CAN frames lost");
                let mut e = self.event(
                    frame,
                    &name,
                    "lost_frames",
                    format!("sequence {seq}, expected {expected}"),
                );
                e.count = lost;
                e.first_missing_sample = first_missing;
                e.missing_samples = lost * spf;
                out.push(Decoded::Event(e));
            }
        }
        let block_size = self.block_size;
        {
            let c = &mut self.channels[i];
            c.expected_seq = Some(seq.wrapping_add(1));
        }
        let (format, spf_n, scale, offset) = {
            let l = &self.channels[i].layout;
            (l.format, l.samples_per_frame, l.scale, l.offset)
        };
        let bytes = format.bytes();
        for k in 0..spf_n {
            let raw = &frame.data[1 + k * bytes..1 + (k + 1) * bytes];
            let value = match format {
                SampleFormat::I16 => f64::from(i16::from_le_bytes([raw[0], raw[1]])),
                SampleFormat::I24 => {
                    f64::from(i32::from_le_bytes([0, raw[0], raw[1], raw[2]]) >> 8)
                }
                SampleFormat::F32 => {
                    f64::from(f32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]))
                }
            };
            let c = &mut self.channels[i];
            if c.buf.is_empty() {
                c.buf_first = c.next_sample;
            }
            c.buf.push((value * scale + offset) as f32);
            c.next_sample += 1;
            if c.buf.len() >= block_size {
                self.flush(i, out);
            }
        }
        self.stats.decoded_frames += 1;
    }

    /// Emits the partly filled blocks (end of session).
    pub fn finish(&mut self, out: &mut Vec<Decoded>) {
        for i in 0..self.channels.len() {
            self.flush(i, out);
        }
    }
}

/// Turns sample blocks into frames by the config's layouts (the simulator's CAN output).
pub struct FrameEncoder {
    layouts: HashMap<String, (CanLayout, Vec<f32>, u8)>,
    fd: bool,
}

impl FrameEncoder {
    pub fn new(config: &RigConfig) -> Self {
        Self {
            layouts: config
                .channels
                .iter()
                .filter_map(|c| {
                    c.can
                        .clone()
                        .map(|l| (c.name.clone(), (l, Vec::new(), 0u8)))
                })
                .collect(),
            fd: config.can.as_ref().is_some_and(|c| c.fd),
        }
    }

    /// Frames for `block`, timed at the end of their last sample; a channel without a layout
    /// gives none. Samples that do not fill a frame wait for the next block.
    pub fn encode(&mut self, block: &SampleBlock, out: &mut Vec<CanFrame>) {
        let fd = self.fd;
        let Some((layout, pending, seq)) = self.layouts.get_mut(&block.channel) else {
            return;
        };
        let spf = layout.samples_per_frame;
        let first_pending = block.first_sample - pending.len() as u64;
        pending.extend_from_slice(&block.samples);
        let mut done = 0;
        while pending.len() - done >= spf {
            let mut data = Vec::with_capacity(layout.payload_len());
            data.push(*seq);
            *seq = seq.wrapping_add(1);
            for &x in &pending[done..done + spf] {
                let raw = (f64::from(x) - layout.offset) / layout.scale;
                match layout.format {
                    SampleFormat::I16 => data.extend_from_slice(
                        &(raw.round().clamp(-32768.0, 32767.0) as i16).to_le_bytes(),
                    ),
                    SampleFormat::I24 => {
                        let v = raw.round().clamp(-8_388_608.0, 8_388_607.0) as i32;
                        data.extend_from_slice(&v.to_le_bytes()[..3]);
                    }
                    SampleFormat::F32 => data.extend_from_slice(&(raw as f32).to_le_bytes()),
                }
            }
            done += spf;
            let last = first_pending + done as u64 - 1;
            let dt_ns =
                ((last - block.first_sample.min(last)) as f64 * 1e9 / block.sample_rate_hz) as u64;
            out.push(CanFrame {
                t_ns: block.t0_ns + dt_ns,
                id: layout.id,
                extended: layout.id > 0x7FF,
                fd,
                data,
            });
        }
        pending.drain(..done);
    }
}

/// The data length of the CAN FD frame that carries `payload` bytes: the next length a DLC
/// can code.
pub fn fd_frame_len(payload: usize) -> usize {
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]
        .into_iter()
        .find(|&n| n >= payload)
        .unwrap_or(payload)
}
