//! The JSON summary of one run: per column its extremes (with their times) and final value,
//! the integrator's settings and counters, the valve switches and any warnings.

use pamexo_model::Model;
use pamexo_scenario::Scenario;
use pamexo_sim::trace::state_column;
use pamexo_sim::{Column, Method, Trace};
use serde_json::json;

/// The warnings a finished run carries (today: the volume guard).
pub fn warnings(scenario: &Scenario, trace: &Trace) -> Vec<String> {
    let sim = &scenario.simulation;
    let mut warnings = Vec::new();
    if trace.volume_guard_active(&sim.model) {
        warnings.push(format!(
            "a muscle's chamber volume fell below {} of its rest volume (over-stretched beyond its thread length); the volume guard held it there",
            pamexo_model::model::MIN_VOLUME_FRACTION
        ));
    }
    warnings
}

/// The first non-finite state value (angle, rate or pressure), as an error naming its column:
/// the check of a run whose derived columns nobody reads.
pub fn check_state_finite(origin: &str, trace: &Trace, model: &Model) -> Result<(), String> {
    let Some((r, slot)) = trace.first_non_finite() else {
        return Ok(());
    };
    let name = state_column(model, slot).unwrap_or_else(|| format!("state slot {slot}"));
    Err(format!(
        "{origin}: column {name} is not finite at t = {} s (row {r}); please report this as a bug",
        trace.times[r]
    ))
}

/// The first non-finite value of any column, as an error naming it.
pub fn check_finite(origin: &str, trace: &Trace, columns: &[Column]) -> Result<(), String> {
    for col in columns {
        if let Some(r) = col.values.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "{origin}: column {} is not finite at t = {} s (row {r}); please report this as a bug",
                col.name, trace.times[r]
            ));
        }
    }
    Ok(())
}

fn column_summary(trace: &Trace, c: &Column) -> serde_json::Value {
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
}

fn method(scenario: &Scenario) -> serde_json::Value {
    let solver = &scenario.solver;
    let adaptive = |name: &str| json!({"name": name, "rtol": solver.rtol, "atol_angle_rad": solver.atol_angle, "atol_rate_rad_per_s": solver.atol_rate, "atol_pressure_pa": solver.atol_pressure});
    match solver.method {
        Method::Dopri5 => adaptive("dopri5"),
        Method::Rodas4 => adaptive("rodas4"),
        Method::Auto => adaptive("auto"),
        Method::Rk4 { step } => json!({"name": "rk4", "fixed_step_s": step}),
    }
}

/// The summary of a run of `scenario` (columns after the time column; a trace of at least
/// one row).
pub fn summary(
    scenario: &Scenario,
    trace: &Trace,
    columns: &[Column],
    warnings: &[String],
) -> serde_json::Value {
    let cols: Vec<_> = columns
        .iter()
        .filter(|c| c.name != "time_s" && !c.values.is_empty())
        .map(|c| column_summary(trace, c))
        .collect();
    let sim = &scenario.simulation;
    let switches: Vec<_> = sim
        .schedule
        .switches()
        .iter()
        .map(|s| {
            let valves: serde_json::Map<_, _> = sim
                .model
                .muscles()
                .iter()
                .enumerate()
                .map(|(i, m)| (m.name.clone(), json!(s.states[i].name())))
                .collect();
            json!({"time_s": s.time, "valves": valves})
        })
        .collect();
    json!({
        "scenario": scenario.name,
        "description": scenario.description,
        "end_time_s": sim.end_time,
        "output_interval_s": sim.output_interval,
        "rows": trace.len(),
        "columns": cols,
        "integrator": {
            "method": method(scenario),
            "accepted_steps": trace.stats.accepted_steps,
            "rejected_steps": trace.stats.rejected_steps,
            "rhs_evaluations": trace.stats.rhs_evaluations,
            "segments": trace.stats.segments,
        },
        "switches": switches,
        "warnings": warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_state_slot_names_the_column_that_holds_it() {
        let (s, _) = pamexo_scenario::load("wrist-paper-ta0.3").unwrap();
        let (model, schedule) = (&s.simulation.model, &s.simulation.schedule);
        let trace = pamexo_sim::simulate(&s.simulation, &s.solver).unwrap();
        let columns = trace.columns(model, schedule);
        for slot in 0..model.state_len() {
            let name = state_column(model, slot).unwrap();
            let col = columns.iter().find(|c| c.name == name).unwrap();
            // the column's unit: degrees for angles and rates, bar for pressures
            let scale = if name.starts_with("p_") {
                1.0 / pamexo_model::BAR
            } else {
                1f64.to_degrees()
            };
            for (r, v) in col.values.iter().enumerate() {
                assert!((trace.state(r)[slot] * scale - v).abs() <= 1e-9 * v.abs().max(1.0));
            }
        }
        assert_eq!(state_column(model, model.state_len()), None);
        assert!(check_state_finite("t", &trace, model).is_ok());
    }
}
