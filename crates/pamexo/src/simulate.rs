//! `pamexo simulate`: scenario or preset (with `--set` keys) -> trace (CSV or Parquet) and JSON
//! summary.

use crate::output::Outputs;
use crate::Failure;
use pamexo_sim::simulate;
use pamexo_sweep::{summary, table, Format};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `pamexo simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scenario file (TOML), or the name of a built-in preset (see `pamexo presets`).
    pub scenario: String,
    /// Where to write the trace: `.csv`, or `.parquet` for Apache Parquet.
    #[arg(long, required_unless_present = "no_trace")]
    pub out: Option<PathBuf>,
    /// Where to write the JSON summary (extremes and final value of each column, integrator
    /// statistics).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Set a scenario key before the run, `key=value` with the value in TOML
    /// (`joints.fe.wrist_stiffness_n_m_per_rad=3`, `solver.method="auto"`). Repeatable; any
    /// documented key, including keys left at their default.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also draw the run into this directory: figures as SVG and PNG and a self-contained
    /// `index.html` with the moving wrist (as `pamexo plot`).
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Write no trace (with --summary, or only to check and time the run).
    #[arg(long)]
    pub no_trace: bool,
    /// Replace output files that already exist.
    #[arg(long)]
    pub force: bool,
}

/// The scenario `arg` with every `--set` applied to its text (comments kept) and compiled.
pub fn load_with_sets(arg: &str, sets: &[String]) -> Result<pamexo_scenario::Scenario, Failure> {
    load_text_with_sets(arg, sets).map(|(s, _)| s)
}

/// [`load_with_sets`], with the text it compiled.
pub fn load_text_with_sets(
    arg: &str,
    sets: &[String],
) -> Result<(pamexo_scenario::Scenario, String), Failure> {
    let (scenario, text) = pamexo_scenario::load(arg).map_err(Failure::input)?;
    if sets.is_empty() {
        return Ok((scenario, text));
    }
    let mut text = text;
    for s in sets {
        let (key, literal) = s.split_once('=').ok_or_else(|| {
            Failure::input(format!(
                "--set {s:?}: expected key=value, e.g. muscle.force_scale=0.8"
            ))
        })?;
        text = pamexo_scenario::set_raw(&text, key.trim(), literal.trim(), None)
            .map_err(|e| Failure::input(format!("--set {s:?}: {e}")))?;
    }
    let origin = format!("{arg} with --set {}", sets.join(" --set "));
    let scenario = pamexo_scenario::parse(&text, &origin).map_err(Failure::input)?;
    Ok((scenario, text))
}

/// Runs the command.
pub fn run(args: &Args) -> Result<(), Failure> {
    let out = if args.no_trace {
        None
    } else {
        args.out.as_deref()
    };
    if args.no_trace && args.out.is_some() {
        return Err(Failure::input("--out and --no-trace: give one of them"));
    }
    let format = out
        .map(|p| Format::from_path(p).map_err(Failure::input))
        .transpose()?;
    let mut targets = Vec::new();
    if let Some(o) = out {
        targets.push(("--out", o));
    }
    if let Some(s) = &args.summary {
        targets.push(("--summary", s.as_path()));
    }
    Outputs::check_targets(&targets, args.force)?;
    if let Some(dir) = &args.plot {
        crate::output::check_dir_target(dir, args.force)?;
    }
    let scenario = load_with_sets(&args.scenario, &args.sets)?;
    let sim = &scenario.simulation;
    let started = Instant::now();
    let trace = simulate(sim, &scenario.solver)
        .map_err(|e| Failure::run(format!("{}: {e}", args.scenario)))?;
    let elapsed = started.elapsed();
    summary::check_state_finite(&args.scenario, &trace, &sim.model).map_err(Failure::run)?;
    // The derived columns (the muscles' observations, about a tenth of a short run) only
    // for a file that holds them.
    let columns = if out.is_some() || args.summary.is_some() || args.plot.is_some() {
        trace.columns(&sim.model, &sim.schedule)
    } else {
        Vec::new()
    };
    summary::check_finite(&args.scenario, &trace, &columns).map_err(Failure::run)?;
    let mut warnings = summary::warnings(&scenario, &trace);
    warnings.extend(known_off(&args.scenario, &trace, &sim.model));
    let mut outputs = Outputs::default();
    if let (Some(path), Some(format)) = (out, format) {
        outputs.stage(path, |w| match format {
            Format::Csv => table::write_trace_csv(w, &columns),
            Format::Parquet => table::write_trace_parquet(w, &columns),
        })?;
    }
    if let Some(path) = &args.summary {
        let summary = summary::summary(&scenario, &trace, &columns, &warnings);
        outputs.stage(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &summary)?;
            writeln!(w)
        })?;
    }
    outputs.commit()?;
    if let Some(dir) = &args.plot {
        plot_run(dir, args, &scenario, &columns)?;
    }
    crate::console::note!(
        "{}: {} rows x {} columns {} ({} steps, {} rejected, {} rhs evaluations, {:.2} ms)",
        scenario.name,
        trace.len(),
        if columns.is_empty() {
            sim.model.state_len() + 1
        } else {
            columns.len()
        },
        out.map_or("computed, no trace written".to_string(), |p| format!(
            "to {}",
            p.display()
        )),
        trace.stats.accepted_steps,
        trace.stats.rejected_steps,
        trace.stats.rhs_evaluations,
        elapsed.as_secs_f64() * 1e3
    );
    for w in &warnings {
        crate::console::note!("warning: {w}");
    }
    Ok(())
}

/// Draws the run's columns into `dir`, with the supply pressure.
fn plot_run(
    dir: &std::path::Path,
    args: &Args,
    scenario: &pamexo_scenario::Scenario,
    columns: &[pamexo_sim::Column],
) -> Result<(), Failure> {
    let trace = pamexo_console::trace_of(scenario.name.clone(), columns.to_vec());
    let decor = pamexo_report::trace::Decor {
        supply: Some(scenario.simulation.model.environment().supply / 1e5),
        ..Default::default()
    };
    crate::output::stage_dir(dir, args.force, |tmp| {
        crate::plot::write_dir(tmp, &trace, None, &decor)
    })?;
    crate::console::note!("figures of the run in {} (open index.html)", dir.display());
    Ok(())
}

/// Where the run uses a part of the shipped plant that the reproduction misses: a `wrist-paper`
/// preset whose radial/ulnar joint moves (by more than 0.1 degree).
fn known_off(
    scenario: &str,
    trace: &pamexo_sim::Trace,
    model: &pamexo_model::Model,
) -> Option<String> {
    if !scenario.starts_with("wrist-paper") {
        return None;
    }
    let k = model.dof_names().iter().position(|d| d == "ru")?;
    let a = model.angle_index(k);
    let (lo, hi) = (0..trace.len()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
        let v = trace.state(r)[a].to_degrees();
        (lo.min(v), hi.max(v))
    });
    (hi - lo > 0.1)
        .then(pamexo_repro::known_off::radial_ulnar_warning)
        .flatten()
}
