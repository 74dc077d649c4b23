//! One simulated run-up through every source of the session pipeline: the live simulator
//! (the daemon at real time), its MCAP recording and its candump log replayed offline, the
//! same two through the daemon's replay source, and its CAN frames through the CAN socket
//! source. Every one gives the same results: exactly, where the samples are the same; within
//! the CAN layout's quantisation, where they went through it.

mod common;

use spinrig::daemon::{RunOptions, RunReport, SourceSpec, run_with_source};
use spinrig::pipeline::GivenConfig;
use spinrig::replay::{ReplayOptions, replay};
use spinrig::simulate::{Output, simulate};
use spinrig::source::sim::SimOptions;
use std::path::Path;
use std::time::Duration;

/// A 3000 rad/s^2 ramp through the first critical speed to 45 krpm, held 0.2 s: 1.8 s of data.
fn config() -> (spinrig::config::RigConfig, String) {
    let path = common::config_path("etc-prototype.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = spinrig::config::apply_overrides(
        &text,
        &path,
        &[
            "simulator.runup.profile=[{ramp_to_rpm=45000.0,rate_rad_s2=3000.0},{hold_s=0.2}]"
                .into(),
            "simulator.seed=31".into(),
        ],
    )
    .unwrap();
    (
        spinrig::config::RigConfig::parse(&text, &path).unwrap(),
        text,
    )
}

/// What the sources are compared by.
#[derive(Debug)]
struct Figures {
    one_x_points: usize,
    critical_rpm: f64,
    amplification: f64,
    grade_mm_s: f64,
    max_one_x: f64,
}

fn figures(results: &serde_json::Value) -> Figures {
    let critical = &results["critical_speeds"][0]["measured"];
    Figures {
        one_x_points: results["order_1x"].as_array().map_or(0, Vec::len),
        critical_rpm: critical["speed_rpm"].as_f64().unwrap(),
        amplification: critical["amplification_factor"].as_f64().unwrap(),
        grade_mm_s: results["balance"]["balance_grade_mm_s"].as_f64().unwrap(),
        max_one_x: results["max_one_x"].as_f64().unwrap(),
    }
}

fn offline(path: &Path, given: GivenConfig) -> Figures {
    let options = ReplayOptions {
        analyse: true,
        config: given,
        ..Default::default()
    };
    let r = replay(path, &options).unwrap();
    assert_eq!(r.analysis_error, None, "{}", path.display());
    figures(&serde_json::to_value(&r).unwrap())
}

fn daemon(source: SourceSpec, dir: &Path) -> (RunReport, Figures) {
    let (cfg, text) = config();
    let options = RunOptions {
        record_dir: dir.to_path_buf(),
        duration_s: None,
        status_line: false,
        live: false,
        shutdown: None,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let report = rt
        .block_on(run_with_source(&cfg, &text, &options, source))
        .unwrap();
    assert_eq!(report.reports.len(), 1, "{report:?}");
    assert_eq!(report.skipped_analysis, 0, "every block analysed");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report.reports[0]).unwrap()).unwrap();
    let f = figures(&doc["results"]);
    (report, f)
}

/// The same samples: equal but for the last digit of a JSON round trip.
const EXACT: f64 = 1e-12;

fn same(a: &Figures, b: &Figures, rel: f64, what: &str) {
    let close = |x: f64, y: f64| (x - y).abs() <= rel * x.abs().max(y.abs());
    assert!(
        a.one_x_points.abs_diff(b.one_x_points) <= usize::from(rel > EXACT)
            && close(a.critical_rpm, b.critical_rpm)
            && close(a.amplification, b.amplification)
            && close(a.grade_mm_s, b.grade_mm_s)
            && close(a.max_one_x, b.max_one_x),
        "{what}: {a:?} against {b:?}"
    );
}

#[test]
fn one_session_gives_the_same_results_through_every_source() {
    let dir = tempfile::tempdir().unwrap();
    let (cfg, text) = config();
    let mcap = dir.path().join("session.mcap");
    let log = dir.path().join("session.log");
    let options = SimOptions::default();
    simulate(
        &cfg,
        &text,
        &options,
        &Output::Mcap(mcap.clone()),
        None,
        false,
        &spinrig::progress::Unwatched,
    )
    .unwrap();
    simulate(
        &cfg,
        &text,
        &options,
        &Output::Candump(log.clone()),
        None,
        false,
        &spinrig::progress::Unwatched,
    )
    .unwrap();

    let recorded = offline(&mcap, GivenConfig::default());
    println!("MCAP replayed: {recorded:?}");
    assert!(
        (recorded.critical_rpm - 38_300.0).abs() < 800.0,
        "the first critical is where the model puts it (38.3 krpm): {recorded:?}"
    );
    let logged = offline(
        &log,
        GivenConfig::text(&common::config_path("x.toml"), &text),
    );
    println!("candump log replayed: {logged:?}");
    same(
        &recorded,
        &logged,
        5e-3,
        "the candump log against the MCAP recording",
    );

    let live_dir = dir.path().join("live");
    let (live_report, live) = daemon(SourceSpec::Simulator, &live_dir);
    println!("live simulator: {live:?}");
    assert_eq!(live_report.stopped_by, "end of the simulated session");
    same(
        &recorded,
        &live,
        EXACT,
        "the live simulator against its recording",
    );

    // the daemon's replay source, of the recording and of the log
    for (file, offline, stopped_by) in [
        (&mcap, &recorded, "end of the recording"),
        (&log, &logged, "end of the candump log"),
    ] {
        let source = SourceSpec::Replay {
            file: file.clone(),
            speed: 20.0,
        };
        let (report, replayed) = daemon(source, &dir.path().join(stopped_by.replace(' ', "-")));
        println!("daemon replaying {}: {replayed:?}", file.display());
        assert_eq!(report.stopped_by, stopped_by);
        same(offline, &replayed, EXACT, "the daemon's replay source");
    }

    // the log's frames through the CAN socket source (a datagram socket pair stands in for
    // the kernel's), at 5 times their pace: the same as the log
    let frames: Vec<(u64, Vec<u8>)> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .filter_map(|l| spinrig::source::can::parse_candump_line(l).ok().flatten())
        .map(|f| (f.t_ns, common::raw_can_frame(&f)))
        .collect();
    let shutdown = std::sync::Arc::new(tokio::sync::Notify::new());
    let stop = shutdown.clone();
    let mut frames = Some(frames);
    let opener = Box::new(move || {
        use std::os::fd::OwnedFd;
        let (tx, rx) = std::os::unix::net::UnixDatagram::pair().unwrap();
        let frames = frames.take().unwrap_or_default();
        let stop = stop.clone();
        std::thread::spawn(move || {
            let start = std::time::Instant::now();
            let t0 = frames.first().map_or(0, |f| f.0);
            for (t_ns, f) in &frames {
                let due = Duration::from_nanos((t_ns - t0) / 5);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
                tx.send(f).unwrap();
            }
            // the bus goes quiet; the operator stops the daemon
            std::thread::sleep(Duration::from_millis(500));
            stop.notify_one();
            std::thread::sleep(Duration::from_secs(2));
        });
        spinrig::source::can::socket::CanReader::from_socket(
            socketcan::CanFdSocket::from(OwnedFd::from(rx)),
            "fake0",
        )
    });
    let options = RunOptions {
        record_dir: dir.path().join("can"),
        duration_s: None,
        status_line: false,
        live: false,
        shutdown: Some(shutdown),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let report = rt
        .block_on(run_with_source(
            &cfg,
            &text,
            &options,
            SourceSpec::Can {
                opener,
                retry: Duration::from_millis(100),
            },
        ))
        .unwrap();
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report.reports[0]).unwrap()).unwrap();
    assert_eq!(report.skipped_analysis, 0, "every block analysed");
    let socket = figures(&doc["results"]);
    println!("CAN socket: {socket:?}");
    same(&logged, &socket, EXACT, "the CAN socket against the log");
}

/// A hammer rig with two accelerometers: a session gives the FRF of the one named by
/// `processing.hammer.response_channel`, never a mix of both; unnamed, the analysis says
/// which channels there are and how to choose.
#[test]
fn a_hammer_rig_with_two_accelerometers_gives_the_frf_of_the_one_named() {
    use spinrig::pipeline::sources::McapSource;
    use spinrig::pipeline::{SessionResults, SourceEvent};
    let dir = tempfile::tempdir().unwrap();
    let path = common::config_path("free-free.toml");
    let text = std::fs::read_to_string(&path).unwrap()
        + "\n[[channels]]\nname = \"accel2\"\nrole = \"response\"\nunit = \"m/s^2\"\nrange = 49000.0\n";
    let cfg = spinrig::config::RigConfig::parse(&text, &path).unwrap();
    let two = dir.path().join("two.mcap");
    let options = SimOptions {
        seed: Some(3),
        hits: Some(4),
        ..Default::default()
    };
    simulate(
        &cfg,
        &text,
        &options,
        &Output::Mcap(two.clone()),
        None,
        false,
        &spinrig::progress::Unwatched,
    )
    .unwrap();
    // the second accelerometer sees half the first one's signal
    let three = dir.path().join("three.mcap");
    let mut rec = None;
    for e in McapSource::open(&two).unwrap() {
        match e {
            SourceEvent::Session(s) => {
                rec = Some(spinrig::record::Recorder::create(&three, &s).unwrap());
            }
            SourceEvent::Block(b) => {
                let rec = rec.as_mut().unwrap();
                rec.write_block(&b).unwrap();
                if b.channel == "accel" {
                    let mut half = b.clone();
                    half.channel = "accel2".into();
                    half.samples.iter_mut().for_each(|x| *x *= 0.5);
                    rec.write_block(&half).unwrap();
                }
            }
            _ => {}
        }
    }
    rec.unwrap().finish().unwrap();

    let analysed = |overrides: &[&str]| {
        let options = ReplayOptions {
            analyse: true,
            config: GivenConfig {
                file: None,
                overrides: overrides.iter().map(|s| s.to_string()).collect(),
            },
            ..Default::default()
        };
        replay(&three, &options).unwrap()
    };
    let unnamed = analysed(&[]);
    let message = unnamed.analysis_error.unwrap_or_default();
    assert!(
        message.contains("2 response channels (accel, accel2)")
            && message.contains("processing.hammer.response_channel"),
        "{message}"
    );
    let frf = |overrides: &[&str]| match analysed(overrides).analysis {
        Some(SessionResults::Hammer(h)) => h.frf.unwrap(),
        other => panic!("{other:?}"),
    };
    let first = frf(&["processing.hammer.response_channel=\"accel\""]);
    let second = frf(&["processing.hammer.response_channel=\"accel2\""]);
    let alone = match replay(
        &two,
        &ReplayOptions {
            analyse: true,
            config: GivenConfig::text(&path, &std::fs::read_to_string(&path).unwrap()),
            ..Default::default()
        },
    )
    .unwrap()
    .analysis
    {
        Some(SessionResults::Hammer(h)) => h.frf.unwrap(),
        other => panic!("{other:?}"),
    };
    assert_eq!(first.hits_averaged, alone.hits_averaged);
    assert_eq!(
        first.h1_re, alone.h1_re,
        "accel's FRF is the two-channel session's"
    );
    // accel2's FRF is half accel's, bin by bin (f32 samples: to their precision)
    for k in 10..first.h1_re.len() {
        let (a, b) = (
            (first.h1_re[k], first.h1_im[k]),
            (second.h1_re[k], second.h1_im[k]),
        );
        let norm = a.0.hypot(a.1);
        assert!(
            (0.5 * a.0 - b.0).hypot(0.5 * a.1 - b.1) <= 1e-6 * norm + 1e-12,
            "bin {k}: {a:?} against {b:?}"
        );
    }
}

/// The commands a user runs on the shipped recordings: the config given with `--config`
/// analyses at the recording's own rate; a config that cannot be read is bad input naming it;
/// `--duration` stops the daemon's replay source; a candump log is accepted as its MCAP is.
#[test]
fn every_command_reads_its_session_files_by_the_one_rule() {
    use std::ffi::OsStr;
    let rec = |name: &str| {
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("recordings")
            .join(name)
    };
    let runup = rec("runup-60krpm.mcap");
    let config = common::config_path("etc-prototype.toml");
    // 25.6 kHz recording, 51.2 kHz config: the recording's rate wins
    let accepted = common::json_ok(&[
        OsStr::new("accept"),
        OsStr::new("--json"),
        runup.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
    ]);
    assert_eq!(accepted["passed"], true, "{accepted}");
    let out = common::spinrig()
        .args([OsStr::new("replay"), runup.as_os_str()])
        .args(["--config", "/nonexistent.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.toml"));

    let dir = tempfile::tempdir().unwrap();
    let run = common::json_ok(&[
        OsStr::new("run"),
        OsStr::new("--json"),
        OsStr::new("--no-live"),
        OsStr::new("--quiet"),
        OsStr::new("--duration"),
        OsStr::new("1"),
        OsStr::new("--record-dir"),
        dir.path().as_os_str(),
        OsStr::new("--set"),
        OsStr::new("daemon.source=\"replay\""),
        OsStr::new("--set"),
        std::ffi::OsString::from(format!("daemon.replay_file=\"{}\"", runup.display())).as_os_str(),
    ]);
    assert_eq!(run["stopped_by"], "--duration", "{run}");
    // two channels of 1024-sample blocks at 25.6 kHz: 1 s of data is 50 blocks
    assert_eq!(run["blocks"], 50, "{run}");

    let log = rec("can-session.log");
    // analysed and checked as a run-up; 6 krpm is far under the first critical, so the run
    // cannot show its separation margin: rejected (exit 1), not refused (exit 2)
    let out = common::spinrig()
        .args([OsStr::new("accept"), OsStr::new("--json"), log.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let accepted_log: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(accepted_log["files"][0]["test"], "runup", "{accepted_log}");
    assert_eq!(accepted_log["files"][0]["checks"], 3, "{accepted_log}");
    let diagnosed = common::json_ok(&[
        OsStr::new("diagnose"),
        OsStr::new("--json"),
        log.as_os_str(),
    ]);
    assert_eq!(diagnosed["sessions"][0], "can-session.log", "{diagnosed}");
    let csv = dir.path().join("csv");
    let exported = common::json_ok(&[
        OsStr::new("export"),
        OsStr::new("--json"),
        log.as_os_str(),
        OsStr::new("--csv"),
        csv.as_os_str(),
    ]);
    assert!(
        exported["written"]
            .as_array()
            .is_some_and(|w| !w.is_empty()),
        "{exported}"
    );
}
