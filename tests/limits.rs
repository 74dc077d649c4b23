//! Absurd but well-formed values are refused where they are loaded, naming the field, with
//! exit 2: none panics, allocates without bound or runs without end.

use std::path::Path;
use std::process::{Command, Output};

fn spinrig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run spinrig")
}

#[test]
fn absurd_config_values_are_exit_2_naming_the_field() {
    for (set, field) in [
        // these panicked (index out of bounds) or aborted on allocation before
        ("rig.max_speed_rpm=1e30", "rig.max_speed_rpm"),
        ("rig.max_speed_rpm=1e12", "rig.max_speed_rpm"),
        ("daq.sample_rate_hz=1e30", "daq.sample_rate_hz"),
        (
            "mesh.max_element_length_mm=1e30",
            "mesh.max_element_length_mm",
        ),
        (
            "materials.ss316l.youngs_modulus_pa=1e30",
            "materials.ss316l.youngs_modulus_pa",
        ),
        (
            "simulator.runup.profile=[{hold_s=1e30}]",
            "simulator.runup.profile[0].hold_s",
        ),
    ] {
        let o = spinrig(&["accept", "recordings/runup-60krpm.mcap", "--set", set]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(field), "{set}: {err}");
        assert!(!err.contains("panicked"), "{set}: {err}");
    }
}

#[test]
fn absurd_options_are_exit_2_before_anything_runs() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("h.mcap");
    let out = out.to_str().expect("path");
    for blind in ["100000000", "0"] {
        let o = spinrig(&["diagnose", "--blind", blind, "--json"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--blind {blind}: {err}");
        assert!(err.contains("--blind"), "{err}");
    }
    for hits in ["100000000", "0"] {
        let o = spinrig(&[
            "simulate",
            "--config",
            "rig-configs/free-free.toml",
            "--hits",
            hits,
            "-o",
            out,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--hits {hits}: {err}");
        assert!(err.contains("--hits"), "{err}");
        assert!(!Path::new(out).exists());
    }
    let o = spinrig(&["run", "--duration", "nan", "--no-live", "--record-dir", out]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--duration"), "{err}");
}

/// Every numeric leaf of a TOML tree, as a path of keys and indices, with the tree itself.
fn numeric_leaves(v: &toml::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        toml::Value::Integer(_) | toml::Value::Float(_) => out.push(path.clone()),
        toml::Value::Table(t) => {
            for (k, x) in t {
                path.push(k.clone());
                numeric_leaves(x, path, out);
                path.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                numeric_leaves(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn leaf<'a>(v: &'a mut toml::Value, path: &[String]) -> &'a mut toml::Value {
    path.iter().fold(v, |v, k| match v {
        toml::Value::Table(t) => t.get_mut(k).expect("key"),
        toml::Value::Array(a) => &mut a[k.parse::<usize>().expect("index")],
        _ => unreachable!("a path leads through tables and arrays"),
    })
}

/// Runs `spinrig ARGS` for at most `limit_s`; its exit code (`None`: killed at the limit)
/// and stderr.
fn bounded(args: &[&std::ffi::OsStr], limit_s: f64) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_spinrig"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run spinrig");
    let start = std::time::Instant::now();
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            return (status.code(), err);
        }
        if start.elapsed().as_secs_f64() > limit_s {
            let _ = child.kill();
            let _ = child.wait();
            return (None, String::new());
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// One absurd config: the config file, the leaf's path and the value, and the commands to run.
struct Case {
    what: String,
    field: Option<String>,
    runs: Vec<Vec<std::ffi::OsString>>,
}

/// Every numeric value of the committed configs set in turn to absurd values: each either
/// loads and runs its session to the end (a hammer test simulated and replayed, the
/// committed run-up replayed and checked, the model predicted), or is refused naming its
/// field with exit 2. None panics, aborts or runs without bound (`LIMIT_S` a command).
/// By default every fifth case (a different fifth on each of five `SPINRIG_ABSURD_PART`s
/// 0-4); `SPINRIG_ABSURD_PART=all` runs them all.
#[test]
fn every_numeric_config_value_set_absurd_is_refused_or_runs_bounded() {
    const LIMIT_S: f64 = 30.0;
    let dir = tempfile::tempdir().expect("temp dir");
    let part = std::env::var("SPINRIG_ABSURD_PART").unwrap_or_else(|_| "0".into());
    let absurd = [1e30, -1e30, 0.0, 1e-30, f64::NAN];
    let mut cases = Vec::new();
    for name in ["free-free.toml", "etc-prototype.toml"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("rig-configs")
            .join(name);
        let text = std::fs::read_to_string(&path).expect("config");
        let tree: toml::Value = toml::from_str(&text).expect("toml");
        let mut leaves = Vec::new();
        numeric_leaves(&tree, &mut Vec::new(), &mut leaves);
        for p in &leaves {
            for &value in &absurd {
                let mut t = tree.clone();
                let x = leaf(&mut t, p);
                // integers stay integers where the key wants one
                *x = match &*x {
                    toml::Value::Integer(_) if value.is_finite() => {
                        toml::Value::Integer(value.clamp(-9e18, 9e18) as i64)
                    }
                    toml::Value::Integer(_) => continue,
                    _ => toml::Value::Float(value),
                };
                let n = cases.len();
                let file = dir.path().join(format!("absurd-{n}.toml"));
                std::fs::write(&file, toml::to_string(&t).expect("serialise")).expect("write");
                let runs: Vec<Vec<std::ffi::OsString>> = if name == "free-free.toml" {
                    let out = dir.path().join(format!("absurd-{n}.mcap"));
                    vec![
                        vec![
                            "simulate".into(),
                            "--config".into(),
                            file.clone().into(),
                            "--hits".into(),
                            "2".into(),
                            "-o".into(),
                            out.into(),
                        ],
                        vec![
                            "replay".into(),
                            "recordings/hammer-collocated.mcap".into(),
                            "--config".into(),
                            file.clone().into(),
                        ],
                    ]
                } else {
                    vec![
                        vec!["predict".into(), "--config".into(), file.clone().into()],
                        vec![
                            "accept".into(),
                            "recordings/runup-60krpm.mcap".into(),
                            "--config".into(),
                            file.clone().into(),
                        ],
                    ]
                };
                cases.push(Case {
                    what: format!("{name} {} = {value}", p.join(".")),
                    field: p
                        .iter()
                        .rev()
                        .find(|k| k.parse::<usize>().is_err())
                        .cloned(),
                    runs,
                });
            }
        }
    }
    let total = cases.len();
    let cases: Vec<Case> = match part.as_str() {
        "all" => cases,
        k => {
            let k: usize = k.parse().expect("SPINRIG_ABSURD_PART: 0-4 or all");
            cases.into_iter().skip(k).step_by(5).collect()
        }
    };
    let tried = cases.len();
    let queue = std::sync::Mutex::new(cases.into_iter());
    let failures = std::sync::Mutex::new(Vec::new());
    let refused = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let Some(case) = queue.lock().expect("queue").next() else {
                        return;
                    };
                    for args in &case.runs {
                        let a: Vec<&std::ffi::OsStr> = args.iter().map(|s| s.as_os_str()).collect();
                        let (code, err) = bounded(&a, LIMIT_S);
                        let what = format!("{}: spinrig {}", case.what, args[0].to_string_lossy());
                        let failure = match code {
                            None => Some(format!("{what}: still running after {LIMIT_S} s")),
                            Some(_) if err.contains("panicked") => Some(format!("{what}: {err}")),
                            Some(2) => {
                                refused.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                // refused: the message names the field
                                let named =
                                    case.field.as_ref().is_none_or(|f| err.contains(f.as_str()));
                                let f = (!named)
                                    .then(|| format!("{what}: exit 2 without naming it: {err}"));
                                if let Some(f) = f {
                                    println!("FAIL {f}");
                                    failures.lock().expect("failures").push(f);
                                }
                                break;
                            }
                            Some(0 | 1) => None,
                            Some(c) => Some(format!("{what}: exit {c}: {err}")),
                        };
                        if let Some(f) = failure {
                            println!("FAIL {f}");
                            failures.lock().expect("failures").push(f);
                        }
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().expect("failures");
    println!(
        "{tried} of {total} absurd values tried (part {part}), {} refused at load, {} failures",
        refused.into_inner(),
        failures.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {tried} absurd values",
        failures.len()
    );
}

#[test]
fn replay_with_a_set_that_does_not_load_is_exit_2_naming_the_field() {
    // before, it logged "not analysed" and exited 0
    let o = spinrig(&[
        "replay",
        "recordings/hammer-collocated.mcap",
        "--set",
        "processing.hammer.min_coherence=7",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("processing.hammer.min_coherence"), "{err}");
}
