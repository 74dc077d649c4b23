//! The daemon's load at real time: its per-block pipeline (`daemon::Acquisition`: record the
//! block, decimate it for the live view, analyse it, record and publish the results) timed on
//! one thread over simulated 51.2 kHz run-ups at 60 krpm with more and more response
//! channels, as a fraction of one core per second of data; then its memory over an hour of
//! data at speed. The signals are simulated before the timing starts (the simulator's cost is
//! not the daemon's); the model's set-up is not timed (it happens once, before the source
//! starts). Run with `cargo bench --bench daemon` (`-- --quick` skips the hour).

use spinrig::config::RigConfig;
use spinrig::daemon::{Acquisition, ProcessUsage, RunReport};
use spinrig::pipeline::ChosenConfig;
use spinrig::proto::SampleBlock;
use spinrig::source::sim::{SimOptions, Simulation};
use std::path::Path;
use std::time::Instant;

fn extra_accel(i: usize) -> String {
    format!(
        "\n[[channels]]\nname = \"accel_{i}\"\nrole = \"response\"\nunit = \"m/s^2\"\nrange = 490.0\nnoise_rms = 0.02\n"
    )
}

/// The embedded rig with a tacho and `accels` case accelerometers, on `profile`.
fn config(accels: usize, profile: &str) -> (RigConfig, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig-configs/etc-prototype.toml");
    let text = std::fs::read_to_string(&path).expect("config");
    let overrides = [format!("simulator.runup.profile={profile}")];
    let mut text = spinrig::config::apply_overrides(&text, &path, &overrides).expect("overrides");
    for i in 2..=accels {
        text += &extra_accel(i);
    }
    let cfg = RigConfig::parse(&text, &path).expect("valid config");
    (cfg, text)
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let dir = tempfile::tempdir().expect("temp dir");
    if !quick {
        real_time(dir.path());
        hour(dir.path());
    }
    sweep(dir.path());
}

/// `spinrig run` itself at real time on three channels: its CPU and memory.
fn real_time(dir: &Path) {
    let (_, text) = config(
        2,
        "[{ramp_to_rpm=60000.0,rate_rad_s2=1000.0},{hold_s=60.0}]",
    );
    let config_path = dir.join("three-channels.toml");
    std::fs::write(&config_path, text).expect("config");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .args(["run", "--quiet", "--json", "--duration", "60", "--config"])
        .arg(&config_path)
        .arg("--record-dir")
        .arg(dir.join("real-time"))
        .args(["--set", "daemon.live.port=0"])
        .stderr(std::process::Stdio::null())
        .output()
        .expect("spinrig run");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("run report");
    let wall = r["wall_time_s"].as_f64().unwrap_or(f64::NAN);
    println!(
        "spinrig run, 3 channels at 51.2 kHz, 60 s (to 60 krpm in 6.3 s, then at speed): \
         {:.1} s wall, CPU {:.1} % of a core (the daemon's loop {:.1} %, the rest the simulated \
         source), peak memory {:.1} MB, {} blocks not analysed",
        wall,
        100.0 * r["cpu_s"].as_f64().unwrap_or(f64::NAN) / wall,
        100.0 * r["loop_cpu_s"].as_f64().unwrap_or(f64::NAN) / wall,
        r["peak_rss_mb"].as_f64().unwrap_or(f64::NAN),
        r["skipped_analysis"]
    );
    std::fs::remove_dir_all(dir.join("real-time")).ok();
}

fn chosen(config: &spinrig::config::RigConfig, text: &str) -> ChosenConfig {
    ChosenConfig::new(config.clone(), text, "bench")
}

/// The pipeline's memory over an hour of data at speed, in this (so far clean) process.
fn hour(dir: &Path) {
    let fs = 51_200.0;
    let (cfg, text) = config(
        2,
        "[{ramp_to_rpm=60000.0,rate_rad_s2=3141.6},{hold_s=3600.0}]",
    );
    let sim = Simulation::new(&cfg, &text, &SimOptions::default()).expect("simulation");
    let run_dir = dir.join("hour");
    std::fs::create_dir_all(&run_dir).expect("dir");
    let mut pipeline =
        Acquisition::new(&chosen(&cfg, &text), sim.session(), &run_dir).expect("pipeline");
    let mut live = None;
    let mut report = RunReport::default();
    println!("memory over an hour of data at 60 krpm, 3 channels");
    println!("{:>10} {:>10} {:>12}", "data min", "rss MB", "file MB");
    let mut next_print_s = 0.0;
    for b in sim {
        let t_s = b.first_sample as f64 / fs;
        pipeline
            .block(&b, true, &mut live, &mut report)
            .expect("block");
        if b.channel == "tacho" && t_s >= next_print_s {
            let file_mb: f64 = std::fs::read_dir(&run_dir)
                .map(|d| {
                    d.filter_map(Result::ok)
                        .filter_map(|e| e.metadata().ok())
                        .map(|m| m.len() as f64 / 1e6)
                        .sum()
                })
                .unwrap_or(0.0);
            println!(
                "{:>10.0} {:>10.1} {:>12.0}",
                t_s / 60.0,
                ProcessUsage::now().rss_mb,
                file_mb
            );
            next_print_s += 300.0;
        }
    }
    pipeline.finish(&mut live, &mut report).expect("finish");
    println!(
        "after the hour: rss {:.1} MB, peak {:.1} MB",
        ProcessUsage::now().rss_mb,
        ProcessUsage::now().peak_rss_mb
    );
    std::fs::remove_dir_all(&run_dir).ok();
}

/// The pipeline's load against the channel count.
fn sweep(dir: &Path) {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let fs = 51_200.0;
    // 2 s to 60 krpm, then at speed: the costliest part of a run (most revolutions a second)
    let profile = "[{ramp_to_rpm=60000.0,rate_rad_s2=3141.6},{hold_s=8.0}]";
    println!("load of the daemon's pipeline on one core, 10 s of data at 51.2 kHz");
    println!(
        "{:>9} {:>12} {:>14}",
        "channels", "load/core", "x real time"
    );
    let mut fit: Vec<(f64, f64)> = Vec::new();
    for accels in [2, 8, 32, 128, 256] {
        let (cfg, text) = config(accels, profile);
        let sim = Simulation::new(&cfg, &text, &SimOptions::default()).expect("simulation");
        let session = sim.session();
        let blocks: Vec<SampleBlock> = sim.collect();
        let data_s = blocks
            .iter()
            .filter(|b| b.channel == "tacho")
            .map(|b| b.samples.len())
            .sum::<usize>() as f64
            / fs;
        let run_dir = dir.join(format!("n{accels}"));
        std::fs::create_dir_all(&run_dir).expect("dir");
        let mut pipeline =
            Acquisition::new(&chosen(&cfg, &text), session, &run_dir).expect("pipeline");
        let mut live = Some(
            runtime
                .block_on(spinrig::live::LiveView::start(
                    &spinrig::config::LiveSection {
                        port: 0,
                        ..Default::default()
                    },
                    "bench",
                ))
                .expect("live view"),
        );
        let mut report = RunReport::default();
        let start = Instant::now();
        for b in &blocks {
            pipeline
                .block(b, true, &mut live, &mut report)
                .expect("block");
        }
        let proc_s = start.elapsed().as_secs_f64();
        pipeline.finish(&mut live, &mut report).expect("finish");
        let load = proc_s / data_s;
        let channels = accels + 1;
        fit.push((channels as f64, load));
        println!("{channels:>9} {:>11.1}% {:>14.1}", 100.0 * load, 1.0 / load);
        assert_eq!(report.skipped_analysis, 0);
        drop(blocks);
        std::fs::remove_dir_all(&run_dir).ok();
    }
    // load = a + b * channels: where it reaches one core
    let n = fit.len() as f64;
    let (sx, sy) = fit.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / n, sy / n);
    let sxy: f64 = fit.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = fit.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    println!(
        "load = {:.2}% + {:.3}% per channel: one core holds about {:.0} channels at real time",
        100.0 * intercept,
        100.0 * slope,
        ((1.0 - intercept) / slope).floor()
    );
}
