//! The daemon end to end on the simulated rig: systemd's notifications reach a real
//! NOTIFY_SOCKET datagram socket owned by the test (READY=1 once the source is open, WATCHDOG=1
//! from the loop, STOPPING=1), SIGHUP starts a second file whose sample indices join the
//! first's without a gap, SIGTERM drains and finishes, and both files replay whole with the
//! results topics.

mod common;

use std::os::unix::net::UnixDatagram;
use std::process::Command;
use std::time::{Duration, Instant};

fn signal(pid: u32, name: &str) {
    let ok = Command::new("kill")
        .args([format!("-{name}"), pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{name} {pid}");
}

#[test]
fn run_notifies_systemd_rotates_on_sighup_and_finishes_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let sessions = dir.path().join("sessions");
    let mut child = common::spinrig()
        .args(["run", "--quiet", "--record-dir"])
        .arg(&sessions)
        .args([
            "--set",
            "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=3000.0},{hold_s=10.0}]",
        ])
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
