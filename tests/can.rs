//! CAN ingest: the candump log path and the socket path through one decoder; lost, reordered,
//! unknown and malformed frames counted and visible as sample-index gaps; vcan0 where the
//! kernel has CAN.

use spinrig::config::RigConfig;
use spinrig::proto::SampleBlock;
use spinrig::source::can::socket::CanReader;
use spinrig::source::can::{
    CanFrame, CandumpReader, Decoded, FrameDecoder, FrameEncoder, format_candump_line,
    parse_candump_line,
};
use spinrig::source::sim::{SimOptions, Simulation};

mod common;
use common::{config_path, spinrig};

fn config(name: &str) -> (RigConfig, String) {
    let path = config_path(name);
    let text = std::fs::read_to_string(&path).unwrap();
    (RigConfig::parse(&text, &path).unwrap(), text)
}

/// Simulated hammer blocks and the CAN frames that carry them.
fn session(n_blocks: usize) -> (RigConfig, Vec<SampleBlock>, Vec<CanFrame>) {
    let (cfg, text) = config("free-free.toml");
    let blocks: Vec<SampleBlock> = Simulation::new(&cfg, &text, &SimOptions::default())
        .unwrap()
        .take(n_blocks)
        .collect();
    let mut enc = FrameEncoder::new(&cfg);
    let mut frames = Vec::new();
    for b in &blocks {
        enc.encode(b, &mut frames);
    }
    frames.sort_by_key(|f| f.t_ns);
    (cfg, blocks, frames)
}

fn decode(cfg: &RigConfig, frames: &[CanFrame]) -> (Vec<SampleBlock>, Vec<Decoded>, FrameDecoder) {
    let mut dec = FrameDecoder::new(cfg);
    let mut out = Vec::new();
    for f in frames {
        dec.push(f, &mut out);
    }
    dec.finish(&mut out);
    let blocks = out
        .iter()
        .filter_map(|d| match d {
            Decoded::Block(b) => Some(b.clone()),
            _ => None,
        })
        .collect();
    (blocks, out, dec)
}

/// Samples of `channel` by index.
fn samples(blocks: &[SampleBlock], channel: &str) -> Vec<(u64, f32)> {
    blocks
        .iter()
        .filter(|b| b.channel == channel)
        .flat_map(|b| {
            b.samples
                .iter()
                .enumerate()
                .map(move |(i, &x)| (b.first_sample + i as u64, x))
        })
        .collect()
}

#[test]
fn frames_carry_the_samples_within_one_count() {
    let (cfg, blocks, frames) = session(40);
    let (decoded, _, dec) = decode(&cfg, &frames);
    assert_eq!(
        dec.stats().lost_frames + dec.stats().out_of_order + dec.stats().wrong_length,
        0
    );
    for c in &cfg.channels {
        let layout = c.can.as_ref().unwrap();
        let want = samples(&blocks, &c.name);
        let got = samples(&decoded, &c.name);
        // whole frames only: the tail that does not fill a frame waits for more samples
        let full = want.len() / layout.samples_per_frame * layout.samples_per_frame;
        assert_eq!(got.len(), full, "{}", c.name);
        for ((i, a), (j, b)) in want.iter().zip(&got) {
            assert_eq!(i, j);
            // half a count, plus the f32 rounding of the engineering value
            let tol = 0.5 * layout.scale + 2.0 * f64::from(f32::EPSILON) * f64::from(a.abs());
            assert!(f64::from((a - b).abs()) <= tol, "{}: {a} vs {b}", c.name);
        }
    }
}

#[test]
fn candump_lines_round_trip_and_bad_lines_are_rejected() {
    let f = CanFrame {
        t_ns: 1_436_509_052_249_713_000,
        id: 0x123,
        extended: false,
        fd: false,
        data: vec![0xDE, 0xAD, 0xBE, 0xEF],
    };
    let line = format_candump_line(&f, "can0");
    assert_eq!(line, "(1436509052.249713) can0 123#DEADBEEF");
    assert_eq!(parse_candump_line(&line), Ok(Some(f)));
    let fd = parse_candump_line("(1.000001) can1 12345678##1AABB")
        .unwrap()
        .unwrap();
    assert!(fd.fd && fd.extended && fd.id == 0x1234_5678 && fd.data == [0xAA, 0xBB]);
    assert_eq!(parse_candump_line("(1.5) can0 123#R"), Ok(None));
    for bad in [
        "",
        "1.5 can0 123#00",
        "(1.5) can0 123-00",
        "(1.5) can0 123#0",
        "(1.5) can0 XYZ#00",
        "(1.5) can0 800#00",
        "(1.5) can0 123#001122334455667788",
        "(x.5) can0 123#00",
    ] {
        assert!(parse_candump_line(bad).is_err(), "accepted '{bad}'");
    }
}

#[test]
fn lost_reordered_unknown_and_short_frames_are_counted_and_never_filled_in() {
    let (cfg, _, frames) = session(40);
    let accel_id = cfg.channels[1].can.as_ref().unwrap().id;
    let spf = cfg.channels[1].can.as_ref().unwrap().samples_per_frame as u64;
    let accel: Vec<usize> = (0..frames.len())
        .filter(|&i| frames[i].id == accel_id)
        .collect();
    let mut damaged = frames.clone();
    // swap two accel frames (out of order), drop three in a row (lost), add junk
    damaged.swap(accel[10], accel[11]);
    for i in [accel[30], accel[31], accel[32]].iter().rev() {
        damaged.remove(*i);
    }
    let t = damaged[5].t_ns;
    damaged.insert(
        5,
        CanFrame {
            t_ns: t,
            id: 0x7AB,
            extended: false,
            fd: true,
            data: vec![0; 8],
        },
    );
    damaged.insert(
        6,
        CanFrame {
            t_ns: t,
            id: accel_id,
            extended: false,
            fd: true,
            data: vec![0; 7],
        },
    );
    let (blocks, events, dec) = decode(&cfg, &damaged);
    let s = dec.stats();
    println!("{s:?}");
    assert_eq!(s.unknown_id, 1);
    assert_eq!(s.wrong_length, 1);
    // the swap: frame 11 arrives first (one lost), then frame 10 (out of order, dropped)
    assert_eq!(s.out_of_order, 1);
    assert_eq!(s.lost_frames, 1 + 3);
    let got = samples(&blocks, "accel");
    let mut gaps = Vec::new();
    for w in got.windows(2) {
        if w[1].0 != w[0].0 + 1 {
            gaps.push((w[0].0 + 1, w[1].0 - w[0].0 - 1));
        }
    }
    assert_eq!(gaps, vec![(10 * spf, spf), (30 * spf, 3 * spf)]);
    let kinds: Vec<&str> = events
        .iter()
        .filter_map(|d| match d {
            Decoded::Event(e) => Some(e.kind.as_str()),
            _ => None,
        })
        .collect();
    for k in ["unknown_id", "wrong_length", "out_of_order", "lost_frames"] {
        assert!(kinds.contains(&k), "no {k} event in {kinds:?}");
    }
}

#[test]
fn replay_of_a_candump_log_decodes_records_and_names_a_bad_line() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("session.log");
    let status = spinrig()
        .args(["simulate", "--hits", "2", "--config"])
        .arg(config_path("free-free.toml"))
        .arg("-o")
        .arg(&log)
        .status()
        .unwrap();
    assert!(status.success());
    let frames: Vec<CanFrame> = CandumpReader::open(&log)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert!(
        frames.windows(2).all(|w| w[0].t_ns <= w[1].t_ns),
        "log in time order"
    );
    let rec = dir.path().join("session.mcap");
    let out = spinrig()
        .args(["replay", "--json", "--config"])
        .arg(config_path("free-free.toml"))
        .arg(&log)
        .arg("--record")
        .arg(&rec)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["decode"]["lost_frames"], 0);
    let n = v["channels"]["accel"]["samples"].as_u64().unwrap();
    assert_eq!(
        n,
        21 * frames.iter().filter(|f| f.id == 0x102).count() as u64
    );
    // the re-recorded MCAP holds the same samples
    let out = spinrig()
        .args(["replay", "--json"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(out.status.success());
    let w: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(w["channels"]["accel"]["samples"].as_u64(), Some(n));
    assert_eq!(w["session"]["source"], "candump");

    // a malformed line: exit 2, the file and the line named
    let mut text = std::fs::read_to_string(&log).unwrap();
    let second_newline = text.match_indices('\n').nth(1).unwrap().0;
    text.insert_str(second_newline + 1, "(12.5) can0 1G2#00\n");
    let bad = dir.path().join("bad.log");
    std::fs::write(&bad, text).unwrap();
    let out = spinrig()
        .arg("replay")
        .arg("--config")
        .arg(config_path("free-free.toml"))
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.log:3:") && err.contains("1G2"), "{err}");
    assert!(!err.contains("panicked"));
}

/// Raw `struct canfd_frame` (72 bytes) or `struct can_frame` (16 bytes) as the kernel gives it.
#[test]
fn the_socket_path_decodes_like_the_log_path() {
    use std::os::fd::OwnedFd;
    use std::os::unix::net::UnixDatagram;
    let (cfg, _, frames) = session(20);
    let (tx, rx) = UnixDatagram::pair().unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let received: Vec<CanFrame> = rt.block_on(async {
        let sock = socketcan::CanFdSocket::from(OwnedFd::from(rx));
        let mut reader = CanReader::from_socket(sock, "fake0").unwrap();
        let sender = std::thread::spawn({
            let frames = frames.clone();
            move || {
                for f in &frames {
                    tx.send(&common::raw_can_frame(f)).unwrap();
                }
                // one classic frame with an unknown ID, to cover the 16-byte path
                let classic = CanFrame {
                    t_ns: 0,
                    id: 0x42,
                    extended: false,
                    fd: false,
                    data: vec![1, 2],
                };
                tx.send(&common::raw_can_frame(&classic)).unwrap();
            }
        });
        let mut got = Vec::new();
        for _ in 0..=frames.len() {
            got.push(reader.next_frame().await.unwrap());
        }
        sender.join().unwrap();
        got
    });
    assert_eq!(received.len(), frames.len() + 1);
    let last = received.last().unwrap();
    assert!(!last.fd && last.id == 0x42 && last.data == [1, 2]);
    for (a, b) in received.iter().zip(&frames) {
        assert_eq!((a.id, a.fd, &a.data), (b.id, b.fd, &b.data));
    }
    // same decoder, same samples as the log path (times differ: the socket stamps arrival)
    let (via_socket, _, dec) = decode(&cfg, &received);
    let (via_log, _, _) = decode(&cfg, &frames);
    assert_eq!(dec.stats().unknown_id, 1);
    for c in ["hammer", "accel"] {
        assert_eq!(samples(&via_socket, c), samples(&via_log, c));
    }
}

#[test]
fn vcan0_when_the_kernel_has_can() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        match CanReader::open("vcan0") {
            Err(e) if e.is_unsupported() => {
                println!("SKIPPED: {e}");
            }
            Err(e) => {
                println!("SKIPPED: vcan0 is not set up here ({e})");
            }
            Ok(mut reader) => {
                use socketcan::{EmbeddedFrame, Socket};
                let (cfg, _, frames) = session(4);
                let tx = socketcan::CanFdSocket::open("vcan0").unwrap();
                for f in &frames {
                    let id = socketcan::StandardId::new(f.id as u16).unwrap();
                    let frame = socketcan::CanFdFrame::new(id, &f.data).unwrap();
                    tx.write_frame(&frame).unwrap();
                }
                let mut got = Vec::new();
                for _ in 0..frames.len() {
                    got.push(reader.next_frame().await.unwrap());
                }
                let (a, _, _) = decode(&cfg, &got);
                let (b, _, _) = decode(&cfg, &frames);
                assert_eq!(samples(&a, "accel"), samples(&b, "accel"));
            }
        }
    });
}
