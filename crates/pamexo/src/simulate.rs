//! `pamexo simulate`: scenario or preset -> CSV trace and JSON summary.

use crate::output::Outputs;
use crate::Failure;
use pamexo_sim::{simulate, Column, Method};
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `pamexo simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scenario file (TOML), or the name of a built-in preset (see `pamexo presets`).
    pub scenario: String,
    /// Where to write the CSV trace.
    #[arg(long)]
    pub out: PathBuf,
    /// Where to write the JSON summary (extremes and final value of each column, integrator
    /// statistics).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Replace output files that already exist.
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: &Args) -> Result<(), Failure> {
    let mut targets = vec![("--out", args.out.as_path())];
    if let Some(s) = &args.summary {
        targets.push(("--summary", s.as_path()));
    }
    Outputs::check_targets(&targets, args.force)?;
    let (scenario, _) = pamexo_scenario::load(&args.scenario).map_err(Failure::input)?;
    let sim = &scenario.simulation;
    let started = Instant::now();
    let trace = simulate(sim, &scenario.solver)
        .map_err(|e| Failure::run(format!("{}: {e}", args.scenario)))?;
    let elapsed = started.elapsed();
    let columns = trace.columns(&sim.model, &sim.schedule);
    for col in &columns {
        if let Some(r) = col.values.iter().position(|v| !v.is_finite()) {
            return Err(Failure::run(format!(
                "{}: column {} is not finite at t = {} s (row {r}); please report this as a bug",
                args.scenario, col.name, trace.times[r]
            )));
        }
    }
    let mut warnings = Vec::new();
    if trace.volume_guard_active(&sim.model, &sim.schedule) {
        warnings.push(format!(
            "a muscle's chamber volume fell below {} of its rest volume (over-stretched beyond its thread length); the volume guard held it there",
            pamexo_model::model::MIN_VOLUME_FRACTION
        ));
    }
    let mut outputs = Outputs::default();
    outputs.stage(&args.out, |w| write_csv(w, &columns))?;
    if let Some(path) = &args.summary {
        let summary = summary_json(&scenario, &trace, &columns, &warnings);
        outputs.stage(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &summary)?;
            writeln!(w)
        })?;
    }
    outputs.commit()?;
    eprintln!(
        "{}: {} rows x {} columns to {} ({} steps, {} rejected, {} rhs evaluations, {:.2} ms)",
        scenario.name,
        trace.len(),
        columns.len(),
        args.out.display(),
        trace.stats.accepted_steps,
        trace.stats.rejected_steps,
        trace.stats.rhs_evaluations,
        elapsed.as_secs_f64() * 1e3
    );
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn write_csv(w: &mut dyn Write, columns: &[Column]) -> std::io::Result<()> {
    let header: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
    writeln!(w, "{}", header.join(","))?;
    let rows = columns.first().map_or(0, |c| c.values.len());
    let mut line = String::new();
    for r in 0..rows {
        line.clear();
        for (j, c) in columns.iter().enumerate() {
            if j > 0 {
                line.push(',');
            }
            let v = c.values[r];
            if c.name.starts_with("valve_") {
                line.push_str(&format!("{}", v as i64));
            } else {
                line.push_str(&format!("{v}"));
            }
        }
        writeln!(w, "{line}")?;
    }
    Ok(())
}

fn summary_json(
    scenario: &pamexo_scenario::Scenario,
    trace: &pamexo_sim::Trace,
    columns: &[Column],
    warnings: &[String],
) -> serde_json::Value {
    let cols: Vec<_> = columns
        .iter()
        .skip(1)
        .map(|c| {
            let (mut imin, mut imax) = (0, 0);
            for (i, v) in c.values.iter().enumerate() {
                if *v < c.values[imin] {
                    imin = i;
                }
                if *v > c.values[imax] {
                    imax = i;
                }
            }
            json!({
                "name": c.name,
                "min": c.values[imin],
                "min_time_s": trace.times[imin],
                "max": c.values[imax],
                "max_time_s": trace.times[imax],
                "final": c.values[c.values.len() - 1],
            })
        })
        .collect();
    let solver = &scenario.solver;
    let adaptive = |name: &str| json!({"name": name, "rtol": solver.rtol, "atol_angle_rad": solver.atol_angle, "atol_rate_rad_per_s": solver.atol_rate, "atol_pressure_pa": solver.atol_pressure});
    let method = match solver.method {
        Method::Dopri5 => adaptive("dopri5"),
        Method::Rodas4 => adaptive("rodas4"),
        Method::Auto => adaptive("auto"),
        Method::Rk4 { step } => json!({"name": "rk4", "fixed_step_s": step}),
    };
    json!({
        "scenario": scenario.name,
        "description": scenario.description,
        "end_time_s": scenario.simulation.end_time,
        "output_interval_s": scenario.simulation.output_interval,
        "rows": trace.len(),
        "columns": cols,
        "integrator": {
            "method": method,
            "accepted_steps": trace.stats.accepted_steps,
            "rejected_steps": trace.stats.rejected_steps,
            "rhs_evaluations": trace.stats.rhs_evaluations,
            "segments": trace.stats.segments,
        },
        "switches": scenario.simulation.schedule.switches().iter().map(|s| {
            json!({"time_s": s.time, "valves": scenario.simulation.model.muscles().iter().enumerate().map(|(i, m)| (m.name.clone(), json!(s.states[i].name()))).collect::<serde_json::Map<_, _>>()})
        }).collect::<Vec<_>>(),
        "warnings": warnings,
    })
}
