//! `pamexo reproduce` and `pamexo calibrate`.

use crate::output::{stage_dir, Outputs};
use crate::Failure;
use indicatif::{ProgressBar, ProgressStyle};
use pamexo_repro::calibrate::{
    calibrate, default_parameters, paper_residuals, trace_residuals, Calibration, Parameter,
    RecordedTrace, Scope, DEFAULT_EXCLUDED,
};
use pamexo_repro::report::{write_all, Comparison};
use pamexo_repro::{run_all, PaperResults, Setup};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `pamexo reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Output directory.
    #[arg(long, default_value = "pamexo-reproduction")]
    pub out: PathBuf,
    /// Redo the calibration of the wrist-paper parameters against the paper first.
    #[arg(long)]
    pub calibrate: bool,
    /// Write into an existing, non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

/// Arguments of `pamexo calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Scenario file or preset to start from.
    #[arg(default_value = "wrist-paper")]
    pub scenario: String,
    /// Targets: `paper` (the shipped paper-results.toml), a results file (.toml) of that form,
    /// or a recorded trace (.csv with time_s and columns named as in pamexo's traces).
    #[arg(long, default_value = "paper")]
    pub targets: String,
    /// A parameter to calibrate, `key:lo:hi` (a scenario key with its bounds) or
    /// `mode2:key:lo:hi` (paper targets: the mode-2 experiments only). Repeat for more; the
    /// default for paper targets is the set in docs/reproduction.md.
    #[arg(long = "param")]
    pub params: Vec<String>,
    /// Where to write the calibrated scenario.
    #[arg(long, default_value = "calibrated.toml")]
    pub out: PathBuf,
    /// Where to write the calibration report (JSON).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Paper rows (ids) to leave out of the calibration; default: the rows of
    /// docs/reproduction.md that no force-balance model can meet. `--exclude none` keeps all.
    #[arg(long, value_delimiter = ',')]
    pub exclude: Option<Vec<String>>,
    /// Iteration budget of the least-squares solver.
    #[arg(long, default_value_t = 60)]
    pub max_iterations: usize,
    /// Replace output files that exist.
    #[arg(long)]
    pub force: bool,
}

fn bar(len: u64) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// Runs `pamexo reproduce`.
pub fn reproduce(args: &ReproduceArgs) -> Result<(), Failure> {
    crate::output::check_dir_target(&args.out, args.force)?;
    let started = Instant::now();
    let paper = PaperResults::shipped();
    let mut setup = Setup::shipped();
    let mut calibration = None;
    if args.calibrate {
        eprintln!(
            "calibrating the wrist-paper parameters against the paper (this takes a while)..."
        );
        let excluded: Vec<String> = DEFAULT_EXCLUDED.iter().map(|s| s.to_string()).collect();
        let c = calibrate(
            &setup,
            &default_parameters(),
            paper_residuals(&paper, &excluded),
            60,
        )
        .map_err(Failure::run)?;
        eprint!(
            "{}",
            calibration_markdown(&c, "the paper (paper-results.toml)")
        );
        setup = c.setup.clone();
        calibration = Some(c);
    }
    let pb = bar(60);
    let outcome = run_all(&setup, &mut |m| {
        pb.set_message(m.to_string());
        pb.inc(1);
    })
    .map_err(Failure::run)?;
    let comparison = Comparison::new(&paper, &outcome);
    let notes: Vec<(String, String)> = pamexo_repro::report::NOTES
        .iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect();
    pb.set_length(pb.position() + outcome.figures.len() as u64);
    stage_dir(&args.out, args.force, |dir| {
        write_all(dir, &comparison, &outcome, &notes, &mut |m| {
            pb.set_message(m.to_string());
            pb.inc(1);
        })?;
        if let Some(c) = &calibration {
            std::fs::write(
                dir.join("calibration.md"),
                calibration_markdown(c, "the paper (paper-results.toml)"),
            )?;
            std::fs::write(
                dir.join("calibrated-wrist-paper.toml"),
                calibrated_text(c, "the paper (paper-results.toml)"),
            )?;
        }
        Ok(())
    })?;
    pb.finish_and_clear();
    let (ok, all) = comparison.passed();
    let trends = comparison.trends.iter().filter(|t| t.pass).count();
    println!(
        "{ok} of {all} values within tolerance, {trends} of {} trends hold; report in {} ({:.1} s)",
        comparison.trends.len(),
        args.out.join("report.html").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn calibration_markdown(c: &Calibration, against: &str) -> String {
    let mut s = String::new();
    writeln!(s, "# Calibration against {against}\n").unwrap();
    writeln!(
        s,
        "cost 0.5·Σr² from {:.3} to {:.3} in {} iterations; condition number {:.2e}\n",
        c.initial_cost, c.cost, c.iterations, c.condition_number
    )
    .unwrap();
    writeln!(
        s,
        "| parameter | scope | start | calibrated | standard error | note |"
    )
    .unwrap();
    writeln!(s, "|---|---|---|---|---|---|").unwrap();
    for e in &c.estimates {
        writeln!(
            s,
            "| {} | {} | {:.6} | {:.6} | {} | {} |",
            e.parameter.key,
            if e.parameter.scope == Scope::Mode2 {
                "mode 2"
            } else {
                "all"
            },
            e.initial,
            e.value,
            e.standard_error.map_or("-".into(), |v| format!("{v:.3e}")),
            if e.at_bound { "AT BOUND" } else { "" }
        )
        .unwrap();
    }
    if let Some(corr) = &c.correlation {
        let n = c.estimates.len();
        let mut strong = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                if corr[a * n + b].abs() > 0.9 {
                    strong.push(format!(
                        "{} / {}: {:.3}",
                        c.estimates[a].parameter.key,
                        c.estimates[b].parameter.key,
                        corr[a * n + b]
                    ));
                }
            }
        }
        if !strong.is_empty() {
            writeln!(
                s,
                "\nStrong correlations (|rho| > 0.9): {}",
                strong.join("; ")
            )
            .unwrap();
        }
    } else {
        writeln!(
            s,
            "\nThe normal matrix is singular: some parameters are not determined by these targets."
        )
        .unwrap();
    }
    writeln!(s, "\n| target | target value | model | weighted residual |").unwrap();
    writeln!(s, "|---|---|---|---|").unwrap();
    for r in &c.residuals {
        writeln!(
            s,
            "| {} | {:.4} | {:.4} | {:+.3} |",
            r.name, r.target, r.model, r.weighted
        )
        .unwrap();
    }
    s
}

fn calibrated_text(c: &Calibration, against: &str) -> String {
    let mut text = c.setup.base.clone();
    let mut header = format!(
        "# Calibrated by pamexo calibrate against {against}; cost {:.4} (from {:.4}).\n",
        c.cost, c.initial_cost
    );
    for e in &c.estimates {
        let se = e
            .standard_error
            .map_or(String::new(), |v| format!(" ± {v:.3e}"));
        let note = format!(
            "calibrated against {against}: {:.6}{se} (was {}){}",
            e.value,
            e.initial,
            if e.at_bound { ", AT BOUND" } else { "" }
        );
        match e.parameter.scope {
            Scope::All => {
                if let Ok(t) =
                    pamexo_scenario::set_value(&text, &e.parameter.key, e.value, Some(&note))
                {
                    text = t;
                }
            }
            Scope::Mode2 => header.push_str(&format!(
                "# mode-2 experiments only: {} = {}\n",
                e.parameter.key, note
            )),
        }
    }
    header + &text
}

/// Runs `pamexo calibrate`.
pub fn calibrate_command(args: &CalibrateArgs) -> Result<(), Failure> {
    Outputs::check_target(&args.out, args.force)?;
    if let Some(r) = &args.report {
        Outputs::check_target(r, args.force)?;
    }
    let (_, text) = pamexo_scenario::load(&args.scenario).map_err(Failure::input)?;
    let mut setup = Setup::shipped();
    setup.base = text;
    let mut params: Vec<Parameter> = args
        .params
        .iter()
        .map(|p| Parameter::parse(p))
        .collect::<Result<_, _>>()
        .map_err(Failure::input)?;
    for p in &params {
        if pamexo_scenario::locate(&setup.base, &p.key).is_none()
            || pamexo_scenario::set_value(&setup.base, &p.key, 0.5 * (p.lo + p.hi), None).is_err()
        {
            return Err(Failure::input(format!(
                "--param {}: no such key in {}",
                p.key, args.scenario
            )));
        }
    }
    let against;
    let result = if args.targets.ends_with(".csv") {
        let t = std::fs::read_to_string(&args.targets)
            .map_err(|e| Failure::input(format!("{}: cannot read: {e}", args.targets)))?;
        let trace = RecordedTrace::parse(&t, &args.targets).map_err(Failure::input)?;
        if params.is_empty() {
            return Err(Failure::input(
                "a trace calibration needs at least one --param key:lo:hi",
            ));
        }
        if params.iter().any(|p| p.scope == Scope::Mode2) {
            return Err(Failure::input(
                "mode2: parameters apply to paper targets only",
            ));
        }
        against = args.targets.clone();
        calibrate(
            &setup,
            &params,
            trace_residuals(&trace),
            args.max_iterations,
        )
    } else {
        let paper = if args.targets == "paper" {
            PaperResults::shipped()
        } else {
            let t = std::fs::read_to_string(&args.targets)
                .map_err(|e| Failure::input(format!("{}: cannot read: {e}", args.targets)))?;
            PaperResults::parse(&t, &args.targets).map_err(Failure::input)?
        };
        if params.is_empty() {
            params = default_parameters();
        }
        let excluded: Vec<String> = match &args.exclude {
            None => DEFAULT_EXCLUDED.iter().map(|s| s.to_string()).collect(),
            Some(v) if v.len() == 1 && v[0] == "none" => Vec::new(),
            Some(v) => v.clone(),
        };
        for id in &excluded {
            if !paper.result.iter().any(|r| &r.id == id) {
                return Err(Failure::input(format!(
                    "--exclude {id}: no such row in {}",
                    args.targets
                )));
            }
        }
        if !excluded.is_empty() {
            eprintln!(
                "left out of the fit (still reported): {}",
                excluded.join(", ")
            );
        }
        against = if args.targets == "paper" {
            "the paper (paper-results.toml)".into()
        } else {
            args.targets.clone()
        };
        calibrate(
            &setup,
            &params,
            paper_residuals(&paper, &excluded),
            args.max_iterations,
        )
    }
    .map_err(Failure::run)?;
    let md = calibration_markdown(&result, &against);
    let mut outputs = Outputs::default();
    let text = calibrated_text(&result, &against);
    outputs.stage(&args.out, |w| w.write_all(text.as_bytes()))?;
    if let Some(path) = &args.report {
        let report = json!({
            "against": against,
            "initial_cost": result.initial_cost,
            "cost": result.cost,
            "iterations": result.iterations,
            "condition_number": if result.condition_number.is_finite() { json!(result.condition_number) } else { serde_json::Value::Null },
            "parameters": result.estimates.iter().map(|e| json!({
                "key": e.parameter.key, "scope": if e.parameter.scope == Scope::Mode2 { "mode2" } else { "all" },
                "lo": e.parameter.lo, "hi": e.parameter.hi, "initial": e.initial, "value": e.value,
                "standard_error": e.standard_error, "at_bound": e.at_bound,
            })).collect::<Vec<_>>(),
            "correlation": result.correlation,
            "residuals": result.residuals.iter().map(|r| json!({"target": r.name, "value": r.target, "model": r.model, "weighted": r.weighted})).collect::<Vec<_>>(),
        });
        outputs.stage(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &report)?;
            writeln!(w)
        })?;
    }
    outputs.commit()?;
    print!("{md}");
    eprintln!("wrote {}", args.out.display());

    Ok(())
}
