//! Each command: the library call its arguments ask for, its result rendered on stdout (a
//! table, or JSON with `--json`), and its outcome as a `Failure` (exit 1 for a rejected
//! acceptance, as a value).

use crate::args::{
    AcceptArgs, BalanceArgs, DiagnoseArgs, ExportArgs, PredictArgs, RecoverArgs, ReplayArgs,
    RunArgs, SimulateArgs,
};
use crate::{Failure, out, outln};
use spinrig::effects::Effect;
use spinrig::pipeline::GivenConfig;
use spinrig::predict::PredictOptions;
use spinrig::replay::{ReplayOptions, replay_analysed};
use spinrig::simulate::Output;
use spinrig::source::sim::SimOptions;

fn print_json<T: serde::Serialize>(value: &T) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure::BadInput(e.to_string()))?;
    outln!("{text}");
    Ok(())
}

pub fn predict(args: &PredictArgs) -> Result<(), Failure> {
    let chosen = GivenConfig::load(args.config.as_deref(), &[])?.chosen()?;
    let rig = &chosen.config().rig.name;
    tracing::info!(rig = %rig, "predicting");
    let in_rig = |e: spinrig::fem::FemError| Failure::BadInput(format!("rig '{rig}': {e}"));
    let p = spinrig::predict::predict(
        &*chosen.model().map_err(in_rig)?,
        PredictOptions {
            fit_supports: args.fit_supports,
        },
    )
    .map_err(in_rig)?;
    if args.json {
        return print_json(&p);
    }
    out!("{}", spinrig::report::predict_table(&p));
    Ok(())
}

pub fn simulate(args: &SimulateArgs) -> Result<(), Failure> {
    let mut masses = Vec::new();
    if let Some(t) = &args.trial_mass {
        masses.push(spinrig::balance::runs::MassOnRotor::trial(t));
    }
    for file in &args.correct {
        let text = std::fs::read_to_string(file)
            .map_err(|e| Failure::BadInput(format!("--correct {}: {e}", file.display())))?;
        let made = spinrig::balance::runs::correction_masses(&text, args.correct_by.as_deref())
            .map_err(|e| Failure::BadInput(format!("--correct {}: {e}", file.display())))?;
        masses.extend(made);
    }
    let mut config = args.config.given()?;
    if !masses.is_empty() {
        if args
            .config
            .set
            .iter()
            .any(|s| s.trim_start().starts_with("simulator.runup.masses"))
        {
            return Err(Failure::BadInput(
                "--trial-mass and --correct set simulator.runup.masses: do not --set it too".into(),
            ));
        }
        let mut set = args.config.set.clone();
        set.push(spinrig::balance::runs::masses_override(&masses));
        config = spinrig::pipeline::GivenConfig::load(args.config.config.as_deref(), &set)?;
    }
    let chosen = config.chosen()?;
    let effects = args
        .effects
        .iter()
        .map(|e| Effect::parse(e))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure::BadInput(format!("--effect: {e}")))?;
    for (name, rate) in [
        ("--double-hit-rate", args.double_hit_rate),
        ("--overload-rate", args.overload_rate),
    ] {
        if let Some(r) = rate
            && !(0.0..=1.0).contains(&r)
        {
            return Err(Failure::BadInput(format!("{name}: {r} is outside 0 to 1")));
        }
    }
    let options = SimOptions {
        seed: args.seed,
        start_ns: None,
        effects,
        excitation_point: args.excitation.clone(),
        response_point: args.response.clone(),
        hits: args.hits,
        double_hit_rate: args.double_hit_rate,
        overload_rate: args.overload_rate,
    };
    let output = match args.out.extension().is_some_and(|e| e == "log") {
        true => Output::Candump(args.out.clone()),
        false => Output::Mcap(args.out.clone()),
    };
    let report = spinrig::simulate::simulate(
        chosen.config(),
        chosen.text(),
        &options,
        &output,
        args.truth.as_deref(),
        args.realtime,
        &crate::progress::Bar::new("simulate", args.json),
    )?;
    if args.json {
        return print_json(&report);
    }
    out!("{}", spinrig::render::simulate_summary(&report));
    Ok(())
}

pub fn replay(args: &ReplayArgs) -> Result<(), Failure> {
    let options = ReplayOptions {
        realtime: args.realtime,
        record: args.record.clone(),
        analyse: true,
        config: args.config.given()?,
    };
    let report = spinrig::replay::replay(&args.file, &options)?;
    if args.json {
        print_json(&report)?;
    } else {
        out!("{}", spinrig::render::replay_table(&report));
    }
    match &report.damage {
        // the report of what was read came first
        Some(d) => Err(Failure::BadInput(format!(
            "{}\n  {}",
            d.error, d.explanation
        ))),
        None => Ok(()),
    }
}

pub fn export(args: &ExportArgs) -> Result<(), Failure> {
    let targets = spinrig::export::ExportTargets {
        uff: args.uff.clone(),
        csv: args.csv.clone(),
        plots: args.plots.clone(),
    };
    let written = spinrig::export::export(&args.file, &args.config.given()?, &targets)?;
    let written: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    if args.json {
        return print_json(&serde_json::json!({ "written": written }));
    }
    for w in written {
        outln!("wrote {w}");
    }
    Ok(())
}

pub fn run(args: &RunArgs) -> Result<(), Failure> {
    let chosen = args.config.given()?.chosen()?;
    let options = spinrig::daemon::RunOptions {
        record_dir: args
            .record_dir
            .clone()
            .unwrap_or_else(spinrig::daemon::default_record_dir),
        duration_s: args.duration,
        status_line: !args.quiet && !spinrig::daemon::under_systemd(),
        live: !args.no_live,
        shutdown: None,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::Machine(format!("cannot start the runtime: {e}")))?;
    let report = runtime.block_on(spinrig::daemon::run(
        chosen.config(),
        chosen.text(),
        &options,
    ))?;
    let ended = report.source_error.clone().map(|e| {
        Failure::BadInput(format!(
            "the source failed: {e}; what it gave until then is recorded in {}",
            report.files.join(", ")
        ))
    });
    if args.json {
        print_json(&report)?;
    } else {
        out!("{}", spinrig::render::run_summary(&report));
    }
    ended.map_or(Ok(()), Err)
}

/// Most blind cases one run takes (each is a few seconds to a minute of work).
const MAX_BLIND_CASES: usize = 10_000;

pub fn diagnose(args: &DiagnoseArgs) -> Result<(), Failure> {
    if let Some(n) = args.blind
        && !(1..=MAX_BLIND_CASES).contains(&n)
    {
        return Err(Failure::BadInput(format!(
            "--blind: {n} is outside 1 to {MAX_BLIND_CASES} cases"
        )));
    }
    if let Some(k) = args.case {
        let (case, d) = spinrig::blind::case(k, args.seed, !args.ideal)?;
        if args.json {
            return print_json(&serde_json::json!({ "case": case, "diagnosis": d }));
        }
        out!(
            "{}",
            spinrig::render::blind_case(k, args.seed, &case, &spinrig::diagnose::fit::table(&d))
        );
        return Ok(());
    }
    if let Some(n) = args.blind {
        let bar = crate::progress::Bar::new("blind", args.json);
        let report = spinrig::blind::run(n, args.seed, !args.ideal, &bar)?;
        drop(bar);
        if args.json {
            return print_json(&report);
        }
        out!("{}", report.table());
        return Ok(());
    }
    let configs = GivenConfig::per_file(&args.config, &args.set, &args.files)?;
    let started = std::time::Instant::now();
    let mut sessions = Vec::new();
    for (path, config) in args.files.iter().zip(&configs) {
        let r = replay_analysed(path, config)?;
        let label = path.file_name().map_or(path.display().to_string(), |n| {
            n.to_string_lossy().into_owned()
        });
        sessions.push(
            spinrig::diagnose::MeasuredSession::from_replay(&r, &label)
                .map_err(|e| e.of(&path.display().to_string()))?,
        );
    }
    for table in &args.measured {
        sessions.extend(spinrig::measured::sessions(table)?);
    }
    let analysed_s = started.elapsed().as_secs_f64();
    let bar = crate::progress::Bar::new("diagnose", args.json);
    let d = spinrig::diagnose::diagnose_watched(&sessions, &bar)?;
    drop(bar);
    tracing::info!(
        analysed_s,
        diagnosed_s = started.elapsed().as_secs_f64() - analysed_s,
        evaluations = d.evaluations,
        "diagnosis done"
    );
    if let Some(dir) = &args.plots {
        spinrig::plots::gap_plot(dir, &d)?;
    }
    if args.json {
        return print_json(&d);
    }
    out!("{}", spinrig::diagnose::fit::table(&d));
    Ok(())
}

pub fn accept(args: &AcceptArgs) -> Result<(), Failure> {
    let mut report = spinrig::accept::accept(&args.files, &args.config.given()?);
    if let Some(out) = &args.junit {
        spinrig::output::write_staged(out, report.junit().as_bytes())
            .map_err(|e| Failure::write(out, &e))?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        out!("{}", report.table());
    }
    // a file that could not be judged is bad input (or the machine's fault), not a failed
    // check: the first such error gives the exit code, after the report of every file
    if !report.errors.is_empty() {
        return Err(report.errors.swap_remove(0).into());
    }
    match report.passed {
        true => Ok(()),
        false => Err(Failure::Rejected),
    }
}

pub fn balance(args: &BalanceArgs) -> Result<(), Failure> {
    let outcome = spinrig::balance::runs::balance(&spinrig::balance::runs::BalanceOptions {
        runs: args.runs.clone(),
        trial_masses: args.trial_mass.clone(),
        config: args.config.given()?,
    })?;
    for w in &outcome.warnings {
        tracing::warn!("{w}");
    }
    if args.json {
        return print_json(&outcome);
    }
    out!("{}", spinrig::render::balance_table(&outcome));
    Ok(())
}

pub fn recover(args: &RecoverArgs) -> Result<(), Failure> {
    let report = spinrig::recover::recover(&args.input, &args.output)?;
    if args.json {
        return print_json(&report);
    }
    out!(
        "{}",
        spinrig::render::recover_summary(&args.output, &report)
    );
    Ok(())
}
