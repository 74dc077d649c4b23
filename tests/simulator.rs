//! The simulator against the model it takes its truth from: the hammer test's H1 against the
//! model's free-free accelerance, the run-up's 1X against the unbalance response, and each
//! injected effect against the change it must make.

use realfft::RealFftPlanner;
use spinrig::config::RigConfig;
use spinrig::effects::Effect;
use spinrig::fem::campbell::{Campbell, ModeKind, Whirl};
use spinrig::fem::eigen::C64;
use spinrig::fem::modes::FreeFreeModes;
use spinrig::fem::supported::Fidelity;
use spinrig::proto::SampleBlock;
use spinrig::rig::{RPM, RigModel};
use spinrig::session::TestKind;
use spinrig::source::sim::{SimOptions, Simulation};
use std::path::{Path, PathBuf};

fn config(name: &str, overrides: &[&str]) -> (RigConfig, String) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("rig-configs")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let text = spinrig::config::apply_overrides(&text, &path, &o).unwrap();
    (RigConfig::parse(&text, Path::new(name)).unwrap(), text)
}

fn channel(blocks: &[SampleBlock], name: &str) -> Vec<f64> {
    blocks
        .iter()
        .filter(|b| b.channel == name)
        .flat_map(|b| b.samples.iter().map(|&x| f64::from(x)))
        .collect()
}

#[test]
fn one_noiseless_hit_gives_the_models_accelerance() {
    for (exc, point_mm) in [("accelerometer", 0.0), ("far_end", 93.0)] {
        let (cfg, text) = config(
            "free-free.toml",
            &[
                "channels[0].noise_rms=0.0",
                "channels[1].noise_rms=0.0",
                "simulator.hammer.spacing_s=[3.0,3.0]",
            ],
        );
        let options = SimOptions {
            hits: Some(1),
            excitation_point: Some(exc.into()),
            ..Default::default()
        };
        let blocks: Vec<SampleBlock> = Simulation::new(&cfg, &text, &options).unwrap().collect();
        let mut force = channel(&blocks, "hammer");
        let mut accel = channel(&blocks, "accel");
        let n = force.len();
        let fs = cfg.daq.sample_rate_hz;
        let mut planner = RealFftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(n);
        let mut fspec = fft.make_output_vec();
        let mut aspec = fft.make_output_vec();
        fft.process(&mut force, &mut fspec).unwrap();
        fft.process(&mut accel, &mut aspec).unwrap();
        let model = RigModel::build(&cfg).unwrap();
        let rotor = model.free_rotor();
        let modes = FreeFreeModes::of(&rotor).unwrap();
        let (r, e) = (
            2 * rotor.node_at(0.0).unwrap(),
            2 * rotor.node_at(point_mm * 1e-3).unwrap(),
        );
        let mut worst: f64 = 0.0;
        // 1 kHz sits near an antiresonance (|H| small, set by damping, where the simulator's
        // viscous zeta = eta/2 differs from the model's hysteretic eta) and 8 kHz near the
        // pulse spectrum's first zero (1.5 / 0.2 ms = 7.5 kHz): reported, not held to 0.5 %
        for f_hz in [300.0, 1000.0, 2000.0, 4000.0, 5500.0, 6500.0, 8000.0] {
            let k = (f_hz * n as f64 / fs).round() as usize;
            let f_bin = k as f64 * fs / n as f64;
            let h = aspec[k] / fspec[k];
            let model_h: C64 = modes.accelerance(r, e, &[f_bin])[0];
            let err = (h - model_h).norm() / model_h.norm();
            println!(
                "{exc}: {f_bin:7.1} Hz |H| {:9.3} model {:9.3} m/s^2/N, error {err:.2e}",
                h.norm(),
                model_h.norm()
            );
            if f_hz != 1000.0 && f_hz != 8000.0 {
                worst = worst.max(err);
            }
        }
        assert!(worst < 5e-3, "{exc}: worst {worst:.3e}");
    }
}

#[test]
fn the_runup_1x_follows_the_speed_and_peaks_near_the_cylindrical_critical() {
    let (cfg, text) = config(
        "etc-prototype.toml",
        &[
            "simulator.runup.profile=[{ramp_to_rpm=50000.0,rate_rad_s2=300.0}]",
            "simulator.runup.broadband_force_n=0.0",
            "simulator.runup.two_x_unbalance_ratio=0.0",
            "channels[1].noise_rms=0.0",
        ],
    );
    let sim = Simulation::new(&cfg, &text, &SimOptions::default()).unwrap();
    let truth = sim.truth().unwrap();
    let blocks: Vec<SampleBlock> = sim.collect();
    let accel = channel(&blocks, "accel");
    let fs = cfg.daq.sample_rate_hz;
    // envelope of the 1X in 0.1 s windows: its peak speed against the truth's 1X peak
    let win = (0.1 * fs) as usize;
    let mut best = (0.0, 0.0);
    for (i, w) in accel.chunks(win).enumerate() {
        let amp = w.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
        let t = (i as f64 + 0.5) * 0.1;
        let speed_rpm = 300.0 * t / RPM;
        if amp > best.0 {
            best = (amp, speed_rpm);
        }
    }
    let peak = &truth["one_x_case_accel_peaks"][0];
    let (want_rpm, want_amp) = (
        peak["speed_rpm"].as_f64().unwrap(),
        peak["amplitude_m_s2"].as_f64().unwrap(),
    );
    println!(
        "1X envelope peak {:.3} m/s^2 at {:.0} rpm; truth {want_amp:.3} at {want_rpm:.0} rpm",
        best.0, best.1
    );
    assert!((best.1 - want_rpm).abs() < 1500.0);
    assert!((best.0 / want_amp - 1.0).abs() < 0.02);
    // and the forward cylindrical critical lies a few percent below the 1X peak (DESIGN.md)
    let crit = truth["critical_speeds"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["whirl"] == "forward" && c["kind"] == "Cylindrical")
        .unwrap()["speed_rpm"]
        .as_f64()
        .unwrap();
    assert!(
        crit < want_rpm && want_rpm < 1.1 * crit,
        "{crit} vs {want_rpm}"
    );
}

/// Forward cylindrical critical speed (rpm) of a supported config.
fn cylindrical_critical_rpm(cfg: &RigConfig) -> f64 {
    let model = RigModel::build(cfg).unwrap();
    let s = model.supported.as_ref().unwrap();
    let speeds: Vec<f64> = (0..=40).map(|i| i as f64 * 1500.0 * RPM).collect();
    let c = Campbell::sweep(s, Fidelity::Reduced, &speeds).unwrap();
    c.critical_speeds(s)
        .unwrap()
        .iter()
        .find(|c| c.whirl == Whirl::Forward && c.kind == ModeKind::Cylindrical)
        .unwrap()
        .speed_rpm()
}

fn first_free_free_hz(cfg: &RigConfig) -> f64 {
    let model = RigModel::build(cfg).unwrap();
    FreeFreeModes::of(&model.free_rotor())
        .unwrap()
        .elastic_freqs_hz()[0]
}

#[test]
fn each_effect_moves_the_model_the_way_its_physics_says() {
    let (proto, _) = config("etc-prototype.toml", &[]);
    let (free, _) = config("free-free.toml", &[]);
    let apply = |cfg: &RigConfig, e: &str, test| {
        let mut c = cfg.clone();
        assert!(
            Effect::parse(e).unwrap().apply(&mut c, test).unwrap(),
            "{e}"
        );
        c
    };
    let base = cylindrical_critical_rpm(&proto);
    // the cylindrical mode is the rotor's mass on the mounts: a stiffness scale s moves it by
    // about sqrt(s) (not exactly: the balls in series and the rotor's bending)
    let stiffer = cylindrical_critical_rpm(&apply(
        &proto,
        "support_stiffness:scale=1.21",
        TestKind::Runup,
    ));
    println!(
        "support_stiffness x1.21: {base:.0} -> {stiffer:.0} rpm ({:.4})",
        stiffer / base
    );
    assert!((stiffer / base - 1.1).abs() < 0.01);
    // a negative radial stiffness at the active part lowers it: k_eff = k - k_pull
    let pulled = cylindrical_critical_rpm(&apply(
        &proto,
        "magnetic_pull:stiffness_n_m=1e5",
        TestKind::Runup,
    ));
    println!("magnetic_pull 1e5 N/m: {base:.0} -> {pulled:.0} rpm");
    // 1e5 N/m against the four O-rings' roughly 4e6 N/m at 600 Hz: about -1.3 %
    assert!(pulled < 0.995 * base && pulled > 0.97 * base);
    // and it is absent at standstill: a hammer test is not energised
    let mut c = proto.clone();
    assert!(
        !Effect::parse("magnetic_pull:stiffness_n_m=1e5")
            .unwrap()
            .apply(&mut c, TestKind::Hammer)
            .unwrap()
    );
    assert_eq!(c, proto);
    // warmer O-rings relax faster: softer at the critical speed's frequency
    let warm = cylindrical_critical_rpm(&apply(
        &proto,
        "support_temperature:delta_c=20",
        TestKind::Runup,
    ));
    println!("support_temperature +20 C: {base:.0} -> {warm:.0} rpm");
    assert!(warm < base);
    // a soft ball contact in series lowers it
    let soft = cylindrical_critical_rpm(&apply(
        &proto,
        "bearing_stiffness:stiffness_n_m=3e6",
        TestKind::Runup,
    ));
    assert!(soft < 0.95 * base, "{soft}");
    // free-free: mass lowers the bending frequency, a stiffer active part raises it
    let f0 = first_free_free_hz(&free);
    let heavy = first_free_free_hz(&apply(
        &free,
        "added_mass:mass_g=5,position_mm=93",
        TestKind::Hammer,
    ));
    let stiff = first_free_free_hz(&apply(
        &free,
        "active_part_stiffness:scale=1.5",
        TestKind::Hammer,
    ));
    let disk = first_free_free_hz(&apply(
        &free,
        "overhung_disk:mass_g=5,transverse_inertia_kg_m2=2e-7,end=end",
        TestKind::Hammer,
    ));
    println!(
        "free-free first bending {f0:.1} Hz: +5 g at the end {heavy:.1}, active part x1.5 {stiff:.1}, disk {disk:.1}"
    );
    assert!(heavy < f0 && stiff > f0 && disk < heavy);
}
