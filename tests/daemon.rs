//! The daemon end to end on the simulated rig: systemd's notifications reach a real
//! NOTIFY_SOCKET datagram socket owned by the test (READY=1 once the source is open, WATCHDOG=1
//! from the loop, STOPPING=1), SIGHUP starts a second file whose sample indices join the
//! first's without a gap, SIGTERM drains and finishes, and both files replay whole with the
//! results topics.

mod common;

use prost::Message;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tungstenite::Message as Ws;

fn signal(pid: u32, name: &str) {
    let ok = Command::new("kill")
        .args([format!("-{name}"), pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{name} {pid}");
}

/// `spinrig run` (no live view) of a 3000 rad/s^2 run-up to 60 krpm held `hold_s`, recording
/// to `sessions`.
fn fast_runup(sessions: &std::path::Path, hold_s: f64) -> Command {
    let mut c = common::spinrig();
    c.args(["run", "--quiet", "--no-live", "--record-dir"])
        .arg(sessions)
        .arg("--set")
        .arg(format!(
            "simulator.runup.profile=[{{ramp_to_rpm=60000.0,rate_rad_s2=3000.0}},{{hold_s={hold_s:.1}}}]"
        ));
    c
}

#[test]
fn run_notifies_systemd_rotates_on_sighup_and_finishes_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let (sock, sock_path) = common::notify_socket(dir.path());
    let sessions = dir.path().join("sessions");
    let mut child = fast_runup(&sessions, 10.0)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "400000")
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut seen: Vec<String> = Vec::new();
    let mut buf = [0u8; 256];
    let mut receive_until = |seen: &mut Vec<String>, what: &str, limit_s: f64| {
        let start = Instant::now();
        while start.elapsed().as_secs_f64() < limit_s {
            if let Ok(n) = sock.recv(&mut buf) {
                let msg = String::from_utf8_lossy(&buf[..n]).to_string();
                seen.push(msg.clone());
                if msg.contains(what) {
                    return true;
                }
            }
        }
        false
    };
    assert!(receive_until(&mut seen, "READY=1", 30.0), "{seen:?}");
    assert!(receive_until(&mut seen, "WATCHDOG=1", 5.0), "{seen:?}");
    std::thread::sleep(Duration::from_millis(1500));
    signal(pid, "HUP");
    std::thread::sleep(Duration::from_millis(1500));
    signal(pid, "TERM");
    assert!(receive_until(&mut seen, "STOPPING=1", 10.0), "{seen:?}");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
    println!("notifications: {seen:?}");

    let mut files: Vec<_> = std::fs::read_dir(&sessions)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    let reports: Vec<serde_json::Value> = files.iter().map(|f| common::replay_json(f)).collect();
    for r in &reports {
        assert_eq!(r["complete"], true);
        assert_eq!(r["damage"], serde_json::Value::Null);
    }
    for ch in ["tacho", "accel"] {
        let (a, b) = (&reports[0]["channels"][ch], &reports[1]["channels"][ch]);
        println!(
            "{ch}: file 1 samples {}..{}, file 2 {}..{}",
            a["first_sample"], a["end_sample"], b["first_sample"], b["end_sample"]
        );
        assert_eq!(a["first_sample"], 0);
        assert_eq!(
            a["end_sample"], b["first_sample"],
            "{ch}: the files join without a gap"
        );
        assert!(
            a["gaps"].as_array().unwrap().is_empty() && b["gaps"].as_array().unwrap().is_empty()
        );
    }
    for topic in ["/spinrig/speed", "/spinrig/orders", "/spinrig/waterfall"] {
        assert!(
            reports[1]["results"][topic].as_u64().unwrap_or(0) > 0,
            "{topic}"
        );
    }
}

/// A Foxglove WebSocket client (protocol `foxglove.sdk.v1`): subscribes to `topics` as they
/// are advertised and returns the first message of each, decoded by the caller.
struct LiveClient {
    ws: tungstenite::WebSocket<std::net::TcpStream>,
    /// channel id -> topic, from the advertisements
    topics: std::collections::HashMap<u64, String>,
    /// subscription id -> topic
    subscriptions: std::collections::HashMap<u32, String>,
}

impl LiveClient {
    fn connect(port: u16) -> Self {
        Self::connect_as(port, "foxglove.sdk.v1").0
    }

    /// A client offering the subprotocols `offered`, and the one the server chose.
    fn connect_as(port: u16, offered: &str) -> (Self, String) {
        use tungstenite::client::IntoClientRequest;
        let mut request = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", offered.parse().unwrap());
        let stream = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        let (ws, response) = tungstenite::client(request, stream).unwrap();
        let chosen = response
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_string();
        ws.get_ref()
            .set_read_timeout(Some(Duration::from_millis(500)))
            .unwrap();
        let client = Self {
            ws,
            topics: Default::default(),
            subscriptions: Default::default(),
        };
        (client, chosen)
    }

    /// Reads until channels of the raw display (`/live/...`) are advertised, or `limit_s`
    /// passed, and subscribes to every channel advertised until then.
    fn subscribe_everything(&mut self, limit_s: f64) {
        let start = Instant::now();
        let mut next_sub = 1u32;
        while start.elapsed().as_secs_f64() < limit_s {
            let Ok(Ws::Text(text)) = self.ws.read() else {
                continue;
            };
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            if v["op"] != "advertise" {
                continue;
            }
            let mut subs = Vec::new();
            for c in v["channels"].as_array().unwrap() {
                let id = c["id"].as_u64().unwrap();
                self.topics
                    .insert(id, c["topic"].as_str().unwrap().to_string());
                subs.push(serde_json::json!({"id": next_sub, "channelId": id}));
                next_sub += 1;
            }
            let op = serde_json::json!({"op": "subscribe", "subscriptions": subs});
            self.ws.send(Ws::text(op.to_string())).unwrap();
            if self.topics.values().any(|t| t.starts_with("/live/")) {
                return;
            }
        }
    }

    /// Reads until a message of every topic in `wanted` came, or `limit_s` passed.
    fn receive(
        &mut self,
        wanted: &[&str],
        limit_s: f64,
    ) -> std::collections::HashMap<String, Vec<u8>> {
        let mut got = std::collections::HashMap::new();
        let start = Instant::now();
        let mut next_sub = 1u32;
        while start.elapsed().as_secs_f64() < limit_s && got.len() < wanted.len() {
            let msg = match self.ws.read() {
                Ok(m) => m,
                Err(tungstenite::Error::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    continue;
                }
                Err(e) => {
                    println!("live view connection ended: {e}");
                    break;
                }
            };
            match msg {
                Ws::Text(text) => {
                    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                    if v["op"] != "advertise" {
                        continue;
                    }
                    let mut subs = Vec::new();
                    for c in v["channels"].as_array().unwrap() {
                        let (id, topic) = (c["id"].as_u64().unwrap(), c["topic"].as_str().unwrap());
                        assert_eq!(c["encoding"], "protobuf", "{topic}");
                        self.topics.insert(id, topic.to_string());
                        if wanted.contains(&topic) {
                            subs.push(serde_json::json!({"id": next_sub, "channelId": id}));
                            self.subscriptions.insert(next_sub, topic.to_string());
                            next_sub += 1;
                        }
                    }
                    if !subs.is_empty() {
                        let op = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        self.ws.send(Ws::text(op.to_string())).unwrap();
                    }
                }
                Ws::Binary(data) => {
                    // opcode 1 (message data), subscription id u32, log time u64, payload
                    if data.first() != Some(&1) || data.len() < 13 {
                        continue;
                    }
                    let sub = u32::from_le_bytes(data[1..5].try_into().unwrap());
                    if let Some(topic) = self.subscriptions.get(&sub) {
                        got.entry(topic.clone())
                            .or_insert_with(|| data[13..].to_vec());
                    }
                }
                _ => {}
            }
        }
        got
    }
}

/// Starts `spinrig run` with the live view on a port of the system's choice; the child, the
/// port it logged, and the rest of its stderr as it comes.
#[allow(clippy::zombie_processes)] // the caller waits for it
fn start_live(
    args: &[&str],
    sessions: &std::path::Path,
    notify_socket: Option<&std::path::Path>,
) -> (std::process::Child, u16, mpsc::Receiver<String>) {
    let mut command = common::spinrig();
    command
        .args([
            "run",
            "--quiet",
            "--set",
            "daemon.live.port=0",
            "--record-dir",
        ])
        .arg(sessions)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(path) = notify_socket {
        command
            .env("NOTIFY_SOCKET", path)
            .env("WATCHDOG_USEC", "400000");
    }
    let mut child = command.spawn().unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        let Ok(line) = rx.recv_timeout(Duration::from_secs(1)) else {
            continue;
        };
        if let Some(i) = line.find("url=ws://127.0.0.1:") {
            let port: u16 = line[i + 19..]
                .split_whitespace()
                .next()
                .unwrap()
                .parse()
                .unwrap();
            return (child, port, rx);
        }
    }
    panic!("no live view URL logged");
}

fn mcap_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    files
}

#[test]
fn live_view_serves_speed_and_raw_channels_of_a_run_up_and_the_frf_of_a_hammer_test() {
    let dir = tempfile::tempdir().unwrap();
    // a spin-up: speed and the decimated raw channels
    let sessions = dir.path().join("runup");
    // systemd's side too: a notify socket owned by the test
    let (sock, sock_path) = common::notify_socket(dir.path());
    sock.set_nonblocking(true).unwrap();
    let (mut child, port, _log) = start_live(
        &[
            "--set",
            "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=3000.0},{hold_s=30.0}]",
        ],
        &sessions,
        Some(&sock_path),
    );
    let mut client = LiveClient::connect(port);
    let got = client.receive(
        &["/spinrig/speed", "/live/accel", "/spinrig/waterfall"],
        20.0,
    );
    println!(
        "run-up topics advertised: {:?}",
        client.topics.values().collect::<Vec<_>>()
    );
    let speed = spinrig::proto::Speed::decode(got["/spinrig/speed"].as_slice()).unwrap();
    println!(
        "first /spinrig/speed: {:.0} rpm from {}",
        speed.speed_rpm, speed.source
    );
    assert!(
        speed.speed_rpm > 100.0 && speed.speed_rpm < 61_000.0,
        "{speed:?}"
    );
    assert_eq!(speed.source, "tacho");
    // a viewer of the ws-protocol generation, which knows the protocol by its older name
    let (mut old, chosen) = LiveClient::connect_as(port, "foxglove.websocket.v1");
    assert_eq!(chosen, "foxglove.websocket.v1");
    let speed_old = old.receive(&["/spinrig/speed"], 10.0);
    let speed_old = spinrig::proto::Speed::decode(speed_old["/spinrig/speed"].as_slice()).unwrap();
    println!(
        "a foxglove.websocket.v1 client: {:.0} rpm on /spinrig/speed",
        speed_old.speed_rpm
    );
    assert!(speed_old.speed_rpm > 100.0);
    drop(old);
    // the newest the server speaks is chosen as before; a client offering none is refused
    let (newest, chosen) = LiveClient::connect_as(port, "foxglove.websocket.v1, foxglove.sdk.v1.1");
    assert_eq!(chosen, "foxglove.sdk.v1.1");
    drop(newest);
    {
        use tungstenite::client::IntoClientRequest;
        let mut request = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "chat".parse().unwrap());
        let stream = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        match tungstenite::client(request, stream) {
            Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))) => {
                assert_eq!(r.status(), 400)
            }
            other => panic!(
                "a client offering no Foxglove subprotocol: {:?}",
                other.is_ok()
            ),
        }
    }
    let raw = spinrig::proto::SampleBlock::decode(got["/live/accel"].as_slice()).unwrap();
    println!(
        "first /live/accel: {} samples at {} Hz",
        raw.samples.len(),
        raw.sample_rate_hz
    );
    assert_eq!(raw.sample_rate_hz, 51_200.0 / 25.0);
    assert_eq!(raw.samples.len(), 205); // 0.1 s at 2048 Hz
    let mut notes = Vec::new();
    let mut buf = [0u8; 512];
    while let Ok(n) = sock.recv(&mut buf) {
        notes.push(String::from_utf8_lossy(&buf[..n]).to_string());
    }
    assert!(notes.iter().any(|m| m.contains("READY=1")), "{notes:?}");
    assert!(notes.iter().any(|m| m.contains("WATCHDOG=1")), "{notes:?}");
    println!(
        "notify socket: READY=1 and {} WATCHDOG=1 while the client listened",
        notes.iter().filter(|m| m.contains("WATCHDOG=1")).count()
    );
    let row = spinrig::proto::WaterfallRow::decode(got["/spinrig/waterfall"].as_slice()).unwrap();
    println!(
        "first /spinrig/waterfall: {} bins at {:.2} Hz, {:.0} rpm",
        row.amplitude.len(),
        row.freq_step_hz,
        row.speed_rpm
    );
    assert!(row.amplitude.len() > 1000);
    signal(child.id(), "TERM");
    assert_eq!(child.wait().unwrap().code(), Some(0));
    let files = mcap_files(&sessions);
    assert_eq!(files.len(), 1);
    let r = common::replay_json(&files[0]);
    assert_eq!(r["complete"], true);
    for topic in ["/spinrig/speed", "/spinrig/orders", "/spinrig/waterfall"] {
        assert!(r["results"][topic].as_u64().unwrap_or(0) > 0, "{topic}");
    }

    // a hammer test: the FRF with its coherence and the model's prediction
    let sessions = dir.path().join("hammer");
    let config = common::config_path("free-free.toml");
    let (mut child, port, _log) =
        start_live(&["--config", config.to_str().unwrap()], &sessions, None);
    let mut client = LiveClient::connect(port);
    let got = client.receive(
        &["/spinrig/frf", "/spinrig/hits", "/spinrig/comparison"],
        30.0,
    );
    let frf = spinrig::proto::Frf::decode(got["/spinrig/frf"].as_slice()).unwrap();
    println!(
        "first /spinrig/frf: {} hits averaged, {} lines to {:.0} Hz",
        frf.hits_averaged,
        frf.freq_hz.len(),
        frf.freq_hz.last().unwrap()
    );
    assert!(frf.hits_averaged >= 1);
    let n = frf.freq_hz.len();
    assert!(n > 100);
    for (name, len) in [
        ("coherence", frf.coherence.len()),
        ("h1_magnitude", frf.h1_magnitude.len()),
        ("predicted_magnitude", frf.predicted_magnitude.len()),
    ] {
        assert_eq!(len, n, "{name}");
    }
    let hit = spinrig::proto::HitVerdict::decode(got["/spinrig/hits"].as_slice()).unwrap();
    assert!(hit.peak_force_n > 5.0, "{hit:?}");
    assert_eq!(
        child.wait().unwrap().code(),
        Some(0),
        "the 8 hits end the session"
    );
    let files = mcap_files(&sessions);
    assert_eq!(files.len(), 1);
    let r = common::replay_json(&files[0]);
    assert_eq!(r["complete"], true);
    for topic in ["/spinrig/frf", "/spinrig/hits", "/spinrig/comparison"] {
        assert!(r["results"][topic].as_u64().unwrap_or(0) > 0, "{topic}");
    }
}

/// CAN frames of `n_blocks` blocks of the simulated hammer test, in time order.
/// Also the number of samples they hold.
fn can_frames(
    cfg: &spinrig::config::RigConfig,
    text: &str,
    n_blocks: usize,
) -> (Vec<Vec<u8>>, u64) {
    use spinrig::source::can::{Decoded, FrameDecoder, FrameEncoder};
    use spinrig::source::sim::{SimOptions, Simulation};
    let mut enc = FrameEncoder::new(cfg);
    let mut frames = Vec::new();
    for b in Simulation::new(cfg, text, &SimOptions::default())
        .unwrap()
        .take(n_blocks)
    {
        enc.encode(&b, &mut frames);
    }
    frames.sort_by_key(|f| f.t_ns);
    let mut decoder = FrameDecoder::new(cfg);
    let mut out = Vec::new();
    for f in &frames {
        decoder.push(f, &mut out);
    }
    decoder.finish(&mut out);
    let samples = out
        .iter()
        .map(|d| match d {
            Decoded::Block(b) => b.samples.len() as u64,
            Decoded::Event(_) => 0,
        })
        .sum();
    let raw = frames.iter().map(common::raw_can_frame).collect();
    (raw, samples)
}

#[test]
fn a_failing_can_interface_is_reported_retried_and_leaves_valid_recordings() {
    use spinrig::daemon::{RunOptions, SourceSpec};
    use spinrig::source::can::socket::{CanReader, SocketError};
    use std::os::fd::OwnedFd;
    use std::os::unix::net::UnixDatagram;
    use std::sync::Arc;
    let path = common::config_path("free-free.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let cfg = spinrig::config::RigConfig::parse(&text, &path).unwrap();
    // two stretches of the bus, each ended by a read error (a malformed frame stands for
    // the interface going down), then the interface does not come back
    let (frames, sent_samples) = can_frames(&cfg, &text, 120);
    let half = frames.len() / 2;
    let stretches = [frames[..half].to_vec(), frames[half..].to_vec()];
    let shutdown = Arc::new(tokio::sync::Notify::new());
    let mut opened = 0;
    let stop = shutdown.clone();
    let opener = Box::new(move || -> Result<CanReader, SocketError> {
        let Some(stretch) = stretches.get(opened).cloned() else {
            // stop the daemon a little later, once it has reported this failure
            let stop = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(300));
                stop.notify_one();
            });
            return Err(SocketError::NoCan {
                interface: "fake0".into(),
                source: std::io::Error::from_raw_os_error(19),
            });
        };
        opened += 1;
        let (tx, rx) = UnixDatagram::pair().unwrap();
        std::thread::spawn(move || {
            for f in &stretch {
                tx.send(f).unwrap();
            }
            tx.send(&[1, 2, 3]).unwrap();
            // keep the peer open: a datagram socket has no end of file
            std::thread::sleep(Duration::from_secs(5));
        });
        CanReader::from_socket(socketcan::CanFdSocket::from(OwnedFd::from(rx)), "fake0")
    });
    let dir = tempfile::tempdir().unwrap();
    let options = RunOptions {
        record_dir: dir.path().to_path_buf(),
        duration_s: None,
        status_line: false,
        live: false,
        shutdown: Some(shutdown),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let source = SourceSpec::Can {
        opener,
        retry: Duration::from_millis(100),
    };
    let report = rt
        .block_on(spinrig::daemon::run_with_source(
            &cfg, &text, &options, source,
        ))
        .unwrap();
    println!(
        "{} source failures, {} files, {} samples, stopped by {}",
        report.source_failures,
        report.files.len(),
        report.samples,
        report.stopped_by
    );
    assert_eq!(
        report.source_failures, 3,
        "two read errors and one failed reopening"
    );
    assert_eq!(report.files.len(), 2);
    assert_eq!(report.reports.len(), 2);
    assert_eq!(report.stopped_by, "shutdown");
    let mut total = 0;
    for f in &report.files {
        let r = common::replay_json(std::path::Path::new(f));
        assert_eq!(r["complete"], true, "{f}");
        assert_eq!(r["session"]["source"], "can");
        for ch in ["hammer", "accel"] {
            let c = &r["channels"][ch];
            assert_eq!(c["first_sample"], 0, "{f} {ch}: a new acquisition");
            assert!(c["gaps"].as_array().unwrap().is_empty(), "{f} {ch}");
            total += c["samples"].as_u64().unwrap();
        }
    }
    // every sample sent reached a file (the decoder flushes its partial blocks at a failure)
    assert_eq!(total, report.samples);
    assert_eq!(total, sent_samples);
}

#[test]
fn sigkill_loses_at_most_one_second() {
    let dir = tempfile::tempdir().unwrap();
    let sessions = dir.path().join("sessions");
    let mut child = fast_runup(&sessions, 60.0).spawn().unwrap();
    // wait for the file, then some seconds of recording
    let start = Instant::now();
    while mcap_files_if_any(&sessions).is_empty() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(4300));
    let killed_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as f64;
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let files = mcap_files(&sessions);
    assert_eq!(files.len(), 1);
    let repaired = dir.path().join("repaired.mcap");
    common::run_ok(&[
        "recover".as_ref(),
        files[0].as_os_str(),
        repaired.as_os_str(),
    ]);
    let r = common::replay_json(&repaired);
    let start_ns: f64 = r["session"]["start_ns"].as_str().unwrap().parse().unwrap();
    let mut worst_lost_s: f64 = 0.0;
    for ch in ["tacho", "accel"] {
        let c = &r["channels"][ch];
        let recorded_s = c["end_sample"].as_f64().unwrap() / 51_200.0;
        let lost_s = (killed_ns - start_ns) * 1e-9 - recorded_s;
        println!("{ch}: {recorded_s:.3} s recorded, {lost_s:.3} s lost to SIGKILL");
        assert!(c["gaps"].as_array().unwrap().is_empty());
        worst_lost_s = worst_lost_s.max(lost_s);
    }
    assert!(worst_lost_s <= 1.0, "lost {worst_lost_s:.3} s");
}

fn mcap_files_if_any(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    if dir.exists() {
        mcap_files(dir)
    } else {
        Vec::new()
    }
}

/// The results topics and their messages (the README's table).
const TOPICS: &[(&str, &str)] = &[
    ("/spinrig/hits", "HitVerdict"),
    ("/spinrig/frf", "Frf"),
    ("/spinrig/modes", "Modes"),
    ("/spinrig/comparison", "Comparison"),
    ("/spinrig/speed", "Speed"),
    ("/spinrig/orders", "OrderPoint"),
    ("/spinrig/waterfall", "WaterfallRow"),
    ("/spinrig/critical_speeds", "CriticalSpeedCheck"),
    ("/spinrig/balance", "BalanceEstimate"),
    ("/spinrig/alarms", "Alarm"),
];

#[test]
fn foxglove_layouts_name_only_published_topics_and_existing_fields() {
    use prost_types as pd;
    let set = pd::FileDescriptorSet::decode(spinrig::proto::FILE_DESCRIPTOR_SET).unwrap();
    let messages: std::collections::HashMap<&str, &pd::DescriptorProto> = set
        .file
        .iter()
        .flat_map(|f| f.message_type.iter())
        .map(|m| (m.name(), m))
        .collect();
    let fields_of = |message: &str| -> Vec<String> {
        messages[message]
            .field
            .iter()
            .map(|f| f.name().to_string())
            .collect()
    };
    for (layout, channels) in [
        ("hammer.json", ["hammer", "accel"]),
        ("runup.json", ["tacho", "accel"]),
    ] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("foxglove")
            .join(layout);
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        // every panel in the layout tree has a config
        fn panels(node: &serde_json::Value, out: &mut Vec<String>) {
            match node {
                serde_json::Value::String(s) => out.push(s.clone()),
                serde_json::Value::Object(o) => {
                    panels(&o["first"], out);
                    panels(&o["second"], out);
                }
                _ => panic!("layout node {node}"),
            }
        }
        let mut ids = Vec::new();
        panels(&doc["layout"], &mut ids);
        let mut paths = Vec::new();
        for id in &ids {
            let c = &doc["configById"][id];
            assert!(c.is_object(), "{layout}: panel {id} has no config");
            for p in c["paths"].as_array().into_iter().flatten() {
                paths.push(p["value"].as_str().unwrap().to_string());
            }
            for key in ["xAxisPath"] {
                if let Some(v) = c[key]["value"].as_str() {
                    paths.push(v.to_string());
                }
            }
            if let Some(t) = c["topicPath"].as_str() {
                paths.push(t.to_string());
            }
        }
        assert!(paths.len() >= 8, "{layout}: {paths:?}");
        for p in &paths {
            // /topic{field==value}...(.field([:])?)?
            let topic_end = p[1..].find(['.', '{']).map_or(p.len(), |i| i + 1);
            let topic = &p[..topic_end];
            let message = if let Some(ch) = topic.strip_prefix("/live/") {
                assert!(channels.contains(&ch), "{layout}: {topic} is not a channel");
                "SampleBlock"
            } else {
                TOPICS
                    .iter()
                    .find(|(t, _)| *t == topic)
                    .unwrap_or_else(|| panic!("{layout}: {topic} is not published"))
                    .1
            };
            let fields = fields_of(message);
            let mut rest = &p[topic_end..];
            while let Some(r) = rest.strip_prefix('{') {
                let (filter, after) = r.split_once('}').unwrap();
                let field = filter.split("==").next().unwrap();
                assert!(
                    fields.iter().any(|f| f == field),
                    "{layout}: {p}: no field {field} in {message}"
                );
                rest = after;
            }
            if let Some(f) = rest.strip_prefix('.') {
                let field = f.trim_end_matches("[:]");
                assert!(
                    fields.iter().any(|x| x == field),
                    "{layout}: {p}: no field {field} in {message}"
                );
            }
        }
        println!(
            "{layout}: {} panels, {} message paths checked",
            ids.len(),
            paths.len()
        );
    }
}

#[test]
fn a_damaged_replay_file_ends_the_run_with_exit_2_and_everything_it_held_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let original =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/runup-60krpm.mcap");
    let bytes = std::fs::read(&original).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    // what the damaged file holds, as replay reads it (exit 2, with its report)
    let out = common::spinrig()
        .args(["replay", "--json"])
        .arg(&cut)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let held: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(held["complete"], false);
    let sessions = dir.path().join("sessions");
    let out = common::spinrig()
        .args(["run", "--quiet", "--no-live", "--json", "--record-dir"])
        .arg(&sessions)
        .args([
            "--set",
            "daemon.source=\"replay\"",
            "--set",
            "daemon.replay_speed=50",
        ])
        .arg("--set")
        .arg(format!("daemon.replay_file=\"{}\"", cut.display()))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("cut.mcap") && stderr.contains("damaged"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["source_failures"], 1);
    let files = mcap_files(&sessions);
    assert_eq!(files.len(), 1);
    let r = common::replay_json(&files[0]);
    assert_eq!(r["complete"], true, "the daemon's own recording is whole");
    for ch in ["tacho", "accel"] {
        println!(
            "{ch}: the damaged file holds {} samples, the daemon recorded {}",
            held["channels"][ch]["samples"], r["channels"][ch]["samples"]
        );
        assert_eq!(
            r["channels"][ch]["samples"],
            held["channels"][ch]["samples"]
        );
    }
    assert!(r["results"]["/spinrig/speed"].as_u64().unwrap_or(0) > 0);
}

#[test]
fn behind_the_source_the_analysis_skips_blocks_and_the_recording_keeps_them_all() {
    // a replay with no pacing outruns the analysis: blocks wait, analysis is skipped
    let dir = tempfile::tempdir().unwrap();
    let original =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/runup-60krpm.mcap");
    let out = common::spinrig()
        .args(["run", "--quiet", "--no-live", "--json", "--record-dir"])
        .arg(dir.path())
        .args([
            "--set",
            "daemon.source=\"replay\"",
            "--set",
            "daemon.replay_speed=1e9",
        ])
        .arg("--set")
        .arg(format!("daemon.replay_file=\"{}\"", original.display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("analysis behind"), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (blocks, skipped) = (
        report["blocks"].as_u64().unwrap(),
        report["skipped_analysis"].as_u64().unwrap(),
    );
    let skipped_s = report["skipped_analysis_s"].as_f64().unwrap();
    println!("{blocks} blocks recorded, {skipped} ({skipped_s:.2} s of data) not analysed");
    assert!(skipped > 0);
    // the data skipped is within the recording's 20.5 s, in episodes each logged at its end
    assert!(skipped_s > 0.0 && skipped_s <= 20.6, "{skipped_s}");
    assert!(report["analysis_lag_episodes"].as_u64().unwrap() >= 1);
    assert!(
        stderr.contains("the run ended with the analysis behind"),
        "{stderr}"
    );
    let (a, b) = (
        common::replay_json(&original),
        common::replay_json(&mcap_files(dir.path())[0]),
    );
    assert_eq!(b["complete"], true);
    for ch in ["tacho", "accel"] {
        assert_eq!(
            a["channels"][ch]["samples"], b["channels"][ch]["samples"],
            "{ch}"
        );
        assert!(b["channels"][ch]["gaps"].as_array().unwrap().is_empty());
    }
}

#[test]
fn a_can_interface_missing_at_start_is_ready_waiting_and_retried() {
    let dir = tempfile::tempdir().unwrap();
    let (sock, sock_path) = common::notify_socket(dir.path());
    let child = common::spinrig()
        .args(["run", "--quiet", "--no-live", "--record-dir"])
        .arg(dir.path().join("sessions"))
        .args([
            "--set",
            "daemon.source=\"can\"",
            "--set",
            "can.interface=\"spinrig-test0\"",
            "--set",
            "daemon.can_retry_s=0.2",
        ])
        .env("NOTIFY_SOCKET", &sock_path)
        .env("SPINRIG_LOG", "debug")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut seen = Vec::new();
    let mut buf = [0u8; 512];
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        if let Ok(n) = sock.recv(&mut buf) {
            seen.push(String::from_utf8_lossy(&buf[..n]).to_string());
        }
    }
    let term = Instant::now();
    signal(child.id(), "TERM");
    let out = child.wait_with_output().unwrap();
    let stop_s = term.elapsed().as_secs_f64();
    assert_eq!(out.status.code(), Some(0));
    while let Ok(n) = sock.recv(&mut buf) {
        seen.push(String::from_utf8_lossy(&buf[..n]).to_string());
    }
    println!("notifications: {seen:?}; SIGTERM to exit {stop_s:.3} s");
    assert!(stop_s < 1.0, "SIGTERM took {stop_s} s");
    let attempts = String::from_utf8_lossy(&out.stderr)
        .matches("still not available")
        .count();
    println!("{attempts} further attempts to open it in 3 s");
    // retried, and more than once (how many fit in 3 s depends on the machine's load: 4 on
    // two loaded cores, at most 15 by the period; the period is not timed here)
    assert!(attempts >= 2, "retried every 0.2 s: {attempts}");
    assert!(
        seen.iter()
            .any(|m| m.starts_with("STATUS=waiting for the source: CAN interface 'spinrig-test0'")),
        "{seen:?}"
    );
    // up and waiting: a Type=notify start does not time out and loop
    assert!(
        seen.iter().any(|m| m.contains("READY=1")),
        "ready while it waits for its interface: {seen:?}"
    );
    assert!(seen.iter().any(|m| m.contains("STOPPING=1")));
    // nothing was acquired, so nothing was recorded
    assert!(mcap_files_if_any(&dir.path().join("sessions")).is_empty());
}

#[test]
fn a_hundred_live_clients_that_never_read_leave_the_daemon_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let (child, port, _log) = start_live(
        &[
            "--json",
            "--duration",
            "25",
            "--set",
            "daemon.live.display_rate_hz=51200",
            "--set",
            "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=3000.0},{hold_s=60.0}]",
        ],
        &dir.path().join("sessions"),
        None,
    );
    // each subscribes to every channel, the raw ones at the full 51.2 kHz, and never reads
    let mut clients: Vec<LiveClient> = (0..100).map(|_| LiveClient::connect(port)).collect();
    for c in &mut clients {
        c.subscribe_everything(10.0);
    }
    let subscribed = clients.iter().filter(|c| !c.topics.is_empty()).count();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rss = report["peak_rss_mb"].as_f64().unwrap();
    println!(
        "{subscribed} never-reading clients at 51.2 kHz for 25 s: peak RSS {rss:.1} MB, {} messages published",
        report["live_messages"]
    );
    assert_eq!(subscribed, 100);
    assert!(rss < 128.0, "peak RSS {rss} MB");
    drop(clients);
}
