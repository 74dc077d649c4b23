//! A full diagnosis of one hammer test and one run-up, from their MCAP files: replay and
//! analysis of both, then `diagnose` (gap, seven candidates fitted, evidence, validation,
//! verdict). The diagnosis runs on one thread. Target: under 10 s on one core. The effects are
//! sized to leave a gap (5 g at 60 mm or a 1.5e5 N/m pull stay within the tolerances, and a
//! diagnosis without a gap fits nothing: 0.8 s).

use spinrig::config::RigConfig;
use spinrig::effects::Effect;
use spinrig::replay::{ReplayOptions, replay};
use spinrig::simulate::{Output, simulate};
use spinrig::source::sim::SimOptions;
use std::path::Path;
use std::time::Instant;

fn config(name: &str, overrides: &[String]) -> (RigConfig, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("rig-configs")
        .join(name);
    let text = std::fs::read_to_string(&path).expect("config");
    let text = spinrig::config::apply_overrides(&text, &path, overrides).expect("overrides");
    (RigConfig::parse(&text, &path).expect("valid config"), text)
}

fn record(
    dir: &Path,
    name: &str,
    cfg: &(RigConfig, String),
    effect: Option<&str>,
    hits: Option<usize>,
) -> std::path::PathBuf {
    let out = dir.join(name);
    let options = SimOptions {
        seed: Some(21),
        hits,
        effects: effect
            .map(|e| vec![Effect::parse(e).expect("effect")])
            .unwrap_or_default(),
        ..Default::default()
    };
    simulate(
        &cfg.0,
        &cfg.1,
        &options,
        &Output::Mcap(out.clone()),
        None,
        false,
        &spinrig::progress::Unwatched,
    )
    .expect("simulate");
    out
}

fn main() {
    let dir = tempfile::tempdir().expect("temp dir");
    let hammer = config("free-free.toml", &[]);
    let runup = config(
        "etc-prototype.toml",
        &[
            "simulator.runup.profile=[{ramp_to_rpm=60000.0,rate_rad_s2=314.16},{hold_s=0.5}]"
                .into(),
        ],
    );
    let cases = [
        ("support_stiffness:scale=1.21", false),
        ("added_mass:mass_g=5,position_mm=93", true),
        ("magnetic_pull:stiffness_n_m=4e5", false),
    ];
    println!("full diagnosis of one hammer test and one run-up (one thread):");
    for (effect, on_hammer) in cases {
        let h = record(
            dir.path(),
            "h.mcap",
            &hammer,
            on_hammer.then_some(effect),
            Some(6),
        );
        let r = record(dir.path(), "r.mcap", &runup, Some(effect), None);
        let started = Instant::now();
        let options = ReplayOptions {
            analyse: true,
            ..Default::default()
        };
        let sessions: Vec<_> = [&h, &r]
            .iter()
            .map(|p| {
                let rep = replay(p, &options).expect("replay");
                spinrig::diagnose::MeasuredSession::from_replay(&rep, &p.display().to_string())
                    .expect("session")
            })
            .collect();
        let analysed = started.elapsed().as_secs_f64();
        let d = spinrig::diagnose::diagnose(&sessions).expect("diagnosis");
        let total = started.elapsed().as_secs_f64();
        println!(
            "  {effect:<40} {total:>6.2} s ({analysed:.2} s replay and analysis, {:.2} s diagnosis, {} model evaluations): verdict {} ({})",
            total - analysed,
            d.evaluations,
            d.verdict.effect,
            d.candidates
                .first()
                .map_or("-".into(), |c| c.effect_spec.clone())
        );
    }
}
