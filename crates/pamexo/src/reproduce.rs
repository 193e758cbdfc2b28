//! `pamexo reproduce` and `pamexo calibrate`.

use crate::output::{stage_dir, Outputs};
use crate::Failure;
use indicatif::{ProgressBar, ProgressStyle};
use pamexo_repro::calibrate::{
    calibrate_paper, calibrate_trace, check_box, default_parameters, generic_start, Calibration,
    GlobalOptions, Parameter, Progress, RecordedTrace,
};
use pamexo_repro::evidence;
use pamexo_repro::report::{write_all, Comparison};
use pamexo_repro::{run_measured, PaperResults, Setup};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `pamexo reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// A reproduction file (a scenario with a `[reproduction]` table, as `pamexo calibrate`
    /// writes) or a preset name; default: the shipped `wrist-paper` preset.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Output directory.
    #[arg(long, default_value = "pamexo-reproduction")]
    pub out: PathBuf,
    /// Leave out the evidence for the missed rows (profiles of their residuals; a few seconds).
    #[arg(long)]
    pub no_evidence: bool,
    /// The JSON report of the calibration that wrote the file (`pamexo calibrate --report`): its
    /// search (Pareto front, trade-offs) goes into the report. Default for the shipped file: the
    /// shipped calibration's report.
    #[arg(long)]
    pub search: Option<PathBuf>,
    /// Write into an existing, non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

/// Arguments of `pamexo calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Scenario file or preset to start from. Against the paper it must be a reproduction
    /// file; the generic start (docs/reproduction.md) replaces its values of the default
    /// parameters unless `--from-file` is given.
    #[arg(default_value = "wrist-paper")]
    pub scenario: String,
    /// Targets: `paper` (the shipped paper-results.toml), a results file (.toml) of that form,
    /// or a recorded trace (.csv with time_s and columns named as in pamexo's traces).
    #[arg(long, default_value = "paper")]
    pub targets: String,
    /// A parameter to calibrate, `key:lo:hi` (any numeric scenario key with its bounds).
    /// Repeat for more; the default for paper targets is the box of docs/reproduction.md.
    #[arg(long = "param")]
    pub params: Vec<String>,
    /// Start from the file's own values instead of the generic start.
    #[arg(long)]
    pub from_file: bool,
    /// Where to write the calibrated scenario.
    #[arg(long, default_value = "calibrated.toml")]
    pub out: PathBuf,
    /// Where to write the calibration report (JSON).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Latin-hypercube samples of the global search (paper targets).
    #[arg(long, default_value_t = GlobalOptions::default().samples)]
    pub samples: usize,
    /// Generations of differential evolution after the sampling.
    #[arg(long, default_value_t = GlobalOptions::default().generations)]
    pub generations: usize,
    /// How many of the best candidates are polished by Levenberg-Marquardt.
    #[arg(long, default_value_t = GlobalOptions::default().polish)]
    pub polish: usize,
    /// Iteration budget of each Levenberg-Marquardt polish.
    #[arg(long, default_value_t = GlobalOptions::default().max_iterations)]
    pub max_iterations: usize,
    /// Seed of the sampling (the result is the same for a seed on any thread count).
    #[arg(long, default_value_t = GlobalOptions::default().seed)]
    pub seed: u64,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Replace output files that exist.
    #[arg(long)]
    pub force: bool,
}

fn spinner(template: &str) -> ProgressBar {
    let pb = ProgressBar::new(1);
    pb.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// Runs `pamexo reproduce`.
pub fn reproduce(args: &ReproduceArgs) -> Result<(), Failure> {
    crate::output::check_dir_target(&args.out, args.force)?;
    let started = Instant::now();
    let paper = PaperResults::shipped();
    let setup = match &args.scenario {
        None => Setup::shipped(),
        Some(path) => {
            // a file, or a built-in preset by name
            let (_, text) = pamexo_scenario::load(path).map_err(Failure::input)?;
            Setup::from_text(&text, path).map_err(Failure::input)?
        }
    };
    // every input is read before the experiments run
    let summary = search_summary(args)?;
    let pb = spinner("{spinner} {msg}");
    pb.set_message("running the experiments of Sect. 7");
    let (mut outcome, measured) = run_measured(&setup, &paper).map_err(Failure::run)?;
    let comparison = Comparison::new(&paper, &outcome);
    // without the profiles, each missed row still gets its stated argument
    let mut notes: Vec<(String, String)> = pamexo_repro::report::ARGUMENTS
        .iter()
        .map(|(id, a)| (id.to_string(), a.to_string()))
        .collect();
    if !args.no_evidence {
        pb.set_message("profiling the missed rows (evidence)");
        let (figs, found) = evidence_of(&setup, &paper)?;
        notes = found;
        outcome.figures.extend(figs);
        pb.set_message("computing the demonstrations of the stated reasons");
        let shown =
            pamexo_repro::arguments::all(&setup, &measured, &paper).map_err(Failure::run)?;
        for d in shown {
            outcome.sections.push((d.title, d.lines));
            outcome.figures.extend(d.figures);
        }
    }
    if let Some(summary) = summary {
        outcome.figures.push(evidence::front_figure(&summary));
        outcome.sections.push((
            "What the global search shows".into(),
            evidence::search_lines(&summary),
        ));
    }
    pb.set_message("writing the report");
    stage_dir(&args.out, args.force, |dir| {
        write_all(dir, &comparison, &outcome, &notes, &mut |m| {
            pb.set_message(m.to_string())
        })
    })?;
    pb.finish_and_clear();
    let (ok, all) = comparison.passed();
    let trends = comparison.trends.iter().filter(|t| t.pass).count();
    crate::console::stdout(&format!(
        "{ok} of {all} values within tolerance, {trends} of {} trends hold; report in {} ({:.1} s)\n",
        comparison.trends.len(),
        args.out.join("report.html").display(),
        started.elapsed().as_secs_f64()
    ))
}

/// The search summary of `--search`, or of the shipped calibration for the shipped file.
fn search_summary(args: &ReproduceArgs) -> Result<Option<evidence::SearchSummary>, Failure> {
    let (text, origin) = match (&args.search, &args.scenario) {
        (Some(path), _) => (
            std::fs::read_to_string(path)
                .map_err(|e| Failure::input(format!("{}: cannot read: {e}", path.display())))?,
            path.display().to_string(),
        ),
        (None, None) => (
            pamexo_repro::evidence::SHIPPED_CALIBRATION.to_string(),
            "the shipped calibration report".to_string(),
        ),
        (None, Some(_)) => return Ok(None),
    };
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Failure::input(format!("{origin}: not a calibration report: {e}")))?;
    let search = v.get("search").cloned().ok_or_else(|| {
        Failure::input(format!(
            "{origin}: search: (missing) expected the report of `pamexo calibrate --report` against the paper"
        ))
    })?;
    serde_json::from_value(search)
        .map(Some)
        .map_err(|e| Failure::input(format!("{origin}: search: {e}")))
}

/// The evidence figures and, per missed row, its note.
type Evidence = (Vec<pamexo_report::Figure>, Vec<(String, String)>);

/// Profiles of the missed rows along every default parameter, as figures and notes.
fn evidence_of(setup: &Setup, paper: &PaperResults) -> Result<Evidence, Failure> {
    let params: Vec<Parameter> = default_parameters()
        .into_iter()
        .filter(|p| p.check(&setup.spec).is_ok())
        .collect();
    let (at, profiles) =
        evidence::profiles(&setup.spec, &params, paper, 9).map_err(Failure::run)?;
    let found = evidence::findings(paper, &at, &profiles);
    let figs = evidence::figures(paper, &found, &profiles);
    let notes = found
        .iter()
        .enumerate()
        .map(|(k, f)| {
            (
                f.row.clone(),
                evidence::describe(f, &format!("evidence-{k:02}")),
            )
        })
        .collect();
    Ok((figs, notes))
}

/// The calibration's output in Markdown: the outcome, the estimates, the correlations, the
/// search's evidence and every residual.
fn calibration_markdown(c: &Calibration, against: &str) -> String {
    let mut s = String::new();
    markdown_outcome(&mut s, c, against);
    markdown_estimates(&mut s, c);
    markdown_correlations(&mut s, c);
    markdown_search(&mut s, c);
    markdown_residuals(&mut s, c);
    s
}

/// The count, the objective and each polished start.
fn markdown_outcome(s: &mut String, c: &Calibration, against: &str) {
    writeln!(s, "# Calibration against {against}\n").unwrap();
    if let Some(sc) = c.score {
        writeln!(
            s,
            "{} rows within tolerance, {} trends hold; objective {:.4} (generic start {:.4}); {} evaluations of every experiment; best start polished in {} iteration{}; condition number {:.2e}\n",
            sc.within, sc.trends, c.cost, c.initial_cost, c.evaluations, c.iterations,
            if c.iterations == 1 { "" } else { "s" }, c.condition_number
        )
        .unwrap();
        for (k, (a, b)) in c.starts.iter().enumerate() {
            writeln!(
                s,
                "- polished start {}: {} within / {} trends (objective {:.3}) -> {} within / {} trends ({:.3})",
                k + 1, a.within, a.trends, a.cost, b.within, b.trends, b.cost
            )
            .unwrap();
        }
        writeln!(s).unwrap();
    } else {
        writeln!(
            s,
            "cost 0.5·Σr² from {:.4} to {:.4} in {} iteration{}; condition number {:.2e}\n",
            c.initial_cost,
            c.cost,
            c.iterations,
            if c.iterations == 1 { "" } else { "s" },
            c.condition_number
        )
        .unwrap();
    }
}

/// The table of estimates.
fn markdown_estimates(s: &mut String, c: &Calibration) {
    writeln!(
        s,
        "| parameter | box | start | calibrated | standard error | note |"
    )
    .unwrap();
    writeln!(s, "|---|---|---|---|---|---|").unwrap();
    for e in &c.estimates {
        let p = &e.parameter;
        let wide = e.standard_error.is_some_and(|se| se > 0.5 * (p.hi - p.lo));
        writeln!(
            s,
            "| {} | [{}, {}] | {:.6} | {:.6} | {} | {} |",
            p.key,
            p.lo,
            p.hi,
            e.initial,
            e.value,
            e.standard_error.map_or("-".into(), |v| format!("{v:.3e}")),
            match (e.at_bound, wide) {
                (true, _) => "AT BOUND",
                (false, true) => "not determined (error wider than half its box)",
                _ => "",
            }
        )
        .unwrap();
    }
}

/// The strong correlations and the keys the targets do not determine.
fn markdown_correlations(s: &mut String, c: &Calibration) {
    if let Some(corr) = &c.correlation {
        let n = c.estimates.len();
        let mut strong: Vec<(usize, usize)> = (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .filter(|&(a, b)| corr[a * n + b].abs() > 0.9)
            .collect();
        strong.sort_by(|x, y| {
            corr[y.0 * n + y.1]
                .abs()
                .total_cmp(&corr[x.0 * n + x.1].abs())
        });
        if !strong.is_empty() {
            // the strongest few, one per line; the whole matrix is in the --report JSON
            const SHOWN: usize = 6;
            writeln!(s, "\nStrong correlations (|rho| > 0.9), strongest first:").unwrap();
            for &(a, b) in strong.iter().take(SHOWN) {
                writeln!(
                    s,
                    "- {} / {}: {:+.3}",
                    c.estimates[a].parameter.key,
                    c.estimates[b].parameter.key,
                    corr[a * n + b]
                )
                .unwrap();
            }
            if strong.len() > SHOWN {
                writeln!(
                    s,
                    "- and {} more pairs (the correlation matrix is in the --report JSON)",
                    strong.len() - SHOWN
                )
                .unwrap();
            }
        }
        let undetermined: Vec<&str> = c
            .estimates
            .iter()
            .filter(|e| {
                e.standard_error
                    .is_some_and(|se| se > 0.5 * (e.parameter.hi - e.parameter.lo))
            })
            .map(|e| e.parameter.key.as_str())
            .collect();
        if !undetermined.is_empty() {
            writeln!(
                s,
                "\nwarning: {} of {} parameters are not determined by these targets (standard error wider than half the box): {}. Their values are one of many that fit as well; fix them from other data or widen the targets.",
                undetermined.len(),
                c.estimates.len(),
                undetermined.join(", ")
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
}

/// What the global search shows about the missed rows.
fn markdown_search(s: &mut String, c: &Calibration) {
    if let Some(summary) = &c.summary {
        writeln!(
            s,
            "\n## What the search shows about the rows still missed\n\n{} sets kept; the most rows any of them meets: {}.\n",
            summary.evaluated, summary.most_within
        )
        .unwrap();
        writeln!(s, "| row missed | sets meeting it | most rows met by one of them | rows it loses against the calibrated set |").unwrap();
        writeln!(s, "|---|---|---|---|").unwrap();
        for t in &summary.tradeoffs {
            writeln!(
                s,
                "| {} | {} | {} | {} |",
                t.row,
                t.meeting,
                t.best_total_with,
                if t.lost.is_empty() {
                    "-".to_string()
                } else {
                    t.lost.join(", ")
                }
            )
            .unwrap();
        }
    }
}

/// Every residual (the largest alone when there are many).
fn markdown_residuals(s: &mut String, c: &Calibration) {
    if c.residuals.len() <= 200 {
        writeln!(s, "\n| target | target value | model | scaled residual |").unwrap();
        writeln!(s, "|---|---|---|---|").unwrap();
        for r in &c.residuals {
            writeln!(
                s,
                "| {} | {:.4} | {:.4} | {:+.3} |",
                r.name, r.target, r.model, r.weighted
            )
            .unwrap();
        }
    } else {
        let worst = c
            .residuals
            .iter()
            .max_by(|a, b| a.weighted.abs().total_cmp(&b.weighted.abs()));
        if let Some(w) = worst {
            writeln!(
                s,
                "\n{} residuals (in the --report JSON); the largest: {} ({:+.3})",
                c.residuals.len(),
                w.name,
                w.weighted
            )
            .unwrap();
        }
    }
}

/// The calibrated file: the start's text with every calibrated key set, each marked with its
/// origin, and a header that says how it was made.
fn calibrated_text(
    c: &Calibration,
    text: &str,
    against: &str,
    how: &str,
) -> Result<String, String> {
    let mut text = text.to_string();
    for e in &c.estimates {
        let p = &e.parameter;
        let note = format!(
            "calibrated against {against} in [{}, {}] (start {}){}",
            p.lo,
            p.hi,
            e.initial,
            if e.at_bound { ", AT BOUND" } else { "" }
        );
        text = pamexo_scenario::set_value(&text, &p.key, round(e.value), Some(&note))?;
    }
    let header = format!(
        "# Written by `{how}`: {}\n",
        match c.score {
            Some(s) => format!(
                "{} of the paper's values within tolerance, {} trends hold (objective {:.4}).",
                s.within, s.trends, c.cost
            ),
            None => format!("cost {:.4} (from {:.4}).", c.cost, c.initial_cost),
        }
    );
    Ok(header + provenance_stripped(&text))
}

/// `text` without an earlier calibration's provenance: the header this command writes, or
/// every comment line above a shipped preset's own description (`# pamexo scenario: ...`), so
/// a file calibrated again says how it was made once and carries no note of another set.
fn provenance_stripped(text: &str) -> &str {
    if let Some(i) = text.find("\n# pamexo scenario") {
        if text[..i].lines().all(|l| l.starts_with('#')) {
            return &text[i + 1..];
        }
    }
    text.strip_prefix("# Written by `")
        .and_then(|t| t.split_once('\n').map(|x| x.1))
        .unwrap_or(text)
}

/// Seven significant digits: what a file needs, without the float noise.
fn round(v: f64) -> f64 {
    format!("{v:.6e}").parse().unwrap_or(v)
}

/// Runs `pamexo calibrate`.
pub fn calibrate_command(args: &CalibrateArgs) -> Result<(), Failure> {
    let mut targets = vec![("--out", args.out.as_path())];
    if let Some(r) = &args.report {
        targets.push(("--report", r.as_path()));
    }
    Outputs::check_targets(&targets, args.force)?;
    let (scenario, text) = pamexo_scenario::load(&args.scenario).map_err(Failure::input)?;
    let mut params: Vec<Parameter> = args
        .params
        .iter()
        .map(|p| Parameter::parse(p))
        .collect::<Result<_, _>>()
        .map_err(Failure::input)?;
    let trace_targets = args.targets.ends_with(".csv");
    if params.is_empty() {
        if trace_targets {
            return Err(Failure::input(
                "a trace calibration needs at least one --param key:lo:hi",
            ));
        }
        params = default_parameters();
    }
    let mut spec = scenario.spec;
    let mut start_text = text;
    if !trace_targets && !args.from_file {
        for (key, value) in generic_start() {
            if params.iter().any(|p| p.key == key) {
                spec = pamexo_scenario::keys::set_f64(&spec, key, value).map_err(Failure::input)?;
                start_text = pamexo_scenario::set_value(&start_text, key, value, None)
                    .map_err(|e| Failure::input(format!("{}: {e}", args.scenario)))?;
            }
        }
    }
    check_box(&spec, &params).map_err(Failure::input)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| Failure::run(format!("cannot start the worker threads: {e}")))?;
    let how = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    let how = format!("pamexo {how}");
    let (result, against) = if trace_targets {
        let t = std::fs::read_to_string(&args.targets)
            .map_err(|e| Failure::input(format!("{}: cannot read: {e}", args.targets)))?;
        let trace = RecordedTrace::parse(&t, &args.targets).map_err(Failure::input)?;
        crate::console::note!(
            "calibrating {} parameters against {} ...",
            params.len(),
            args.targets
        );
        // the least-squares fit reports no steps: a spinner with the elapsed time (terminal only)
        let pb = spinner("{spinner} fitting the trace ({elapsed})");
        pb.enable_steady_tick(std::time::Duration::from_millis(200));
        let r = pool.install(|| calibrate_trace(&spec, &params, &trace, args.max_iterations));
        pb.finish_and_clear();
        let r = r.map_err(Failure::run)?;
        (r, args.targets.clone())
    } else {
        let paper = if args.targets == "paper" {
            PaperResults::shipped()
        } else {
            let t = std::fs::read_to_string(&args.targets)
                .map_err(|e| Failure::input(format!("{}: cannot read: {e}", args.targets)))?;
            PaperResults::parse(&t, &args.targets).map_err(Failure::input)?
        };
        Setup::from_spec(spec.clone(), &args.scenario).map_err(Failure::input)?;
        let options = GlobalOptions {
            samples: args.samples,
            generations: args.generations,
            polish: args.polish,
            max_iterations: args.max_iterations,
            seed: args.seed,
            ..GlobalOptions::default()
        };
        let pb = ProgressBar::new(1);
        pb.set_style(
            ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let show = |p: &Progress| {
            pb.set_prefix(p.phase);
            pb.set_length(p.total as u64);
            pb.set_position(p.done.min(p.total) as u64);
            if let Some(b) = p.best {
                pb.set_message(format!(
                    "best: {} rows within, {} trends, objective {:.3}",
                    b.within, b.trends, b.cost
                ));
            }
        };
        let r = pool
            .install(|| calibrate_paper(&spec, &params, &paper, &options, &show))
            .map_err(Failure::run)?;
        pb.finish_and_clear();
        let against = if args.targets == "paper" {
            "the paper".to_string()
        } else {
            args.targets.clone()
        };
        (r, against)
    };
    let md = calibration_markdown(&result, &against);
    let text = calibrated_text(&result, &start_text, &against, &how).map_err(Failure::run)?;
    // what is written must read back as the scenario that was calibrated
    pamexo_scenario::parse(&text, &args.out.display().to_string())
        .map_err(|e| Failure::run(format!("the calibrated file does not read back: {e}")))?;
    let mut outputs = Outputs::default();
    outputs.stage(&args.out, |w| w.write_all(text.as_bytes()))?;
    if let Some(path) = &args.report {
        let report = report_json(&result, &against);
        outputs.stage(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &report)?;
            writeln!(w)
        })?;
    }
    outputs.commit()?;
    crate::console::note!("wrote {}", args.out.display());
    crate::console::stdout(&md)?;
    Ok(())
}

fn report_json(result: &Calibration, against: &str) -> serde_json::Value {
    let search = result
        .summary
        .as_ref()
        .map_or(serde_json::Value::Null, |s| json!(s));
    let finite = |v: f64| {
        if v.is_finite() {
            json!(v)
        } else {
            serde_json::Value::Null
        }
    };
    json!({
        "against": against,
        "within": result.score.map(|s| s.within),
        "trends": result.score.map(|s| s.trends),
        "initial_cost": finite(result.initial_cost),
        "cost": finite(result.cost),
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "condition_number": finite(result.condition_number),
        "parameters": result.estimates.iter().map(|e| json!({
            "key": e.parameter.key, "lo": e.parameter.lo, "hi": e.parameter.hi,
            "initial": e.initial, "value": e.value,
            "standard_error": e.standard_error, "at_bound": e.at_bound,
        })).collect::<Vec<_>>(),
        "correlation": result.correlation,
        "residuals": result.residuals.iter().map(|r| json!({"target": r.name, "value": r.target, "model": finite(r.model), "scaled": finite(r.weighted)})).collect::<Vec<_>>(),
        "search": search,
    })
}

#[cfg(test)]
mod tests {
    use super::provenance_stripped;

    #[test]
    fn an_earlier_calibrations_provenance_is_not_copied() {
        let preset = "# Written by `pamexo calibrate`: 3 rows.\n# Calibrated with another law.\n# pamexo scenario: the wrist\n[scenario]\n";
        assert_eq!(
            provenance_stripped(preset),
            "# pamexo scenario: the wrist\n[scenario]\n"
        );
        let mine = "# Written by `pamexo calibrate`: 3 rows.\n# my own note\n[scenario]\n";
        assert_eq!(provenance_stripped(mine), "# my own note\n[scenario]\n");
        let plain = "# my own note\n[scenario]\n";
        assert_eq!(provenance_stripped(plain), plain);
    }
}
