//! Fits as JSON: the document `pamexo identify` writes as fit.json and Python's `identify`
//! returns.

use crate::data::ForceMap;
use crate::fit::FitResult;
use crate::FitOptions;
use serde_json::json;

/// How zero forces are treated, for the report.
pub const ZERO_TREATMENT: &str = "clamped law F = max(law, 0): a zero force where the law is negative has zero residual and no gradient (slack in both); where the law is positive it counts like any point; points with a non-zero force use the law itself";

/// The index of the fit with the lowest AIC (0 when there is none).
pub fn best_by_aic(results: &[FitResult]) -> usize {
    (0..results.len())
        .min_by(|&a, &b| results[a].aic.total_cmp(&results[b].aic))
        .unwrap_or(0)
}

fn num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// The fits of `map` as one JSON document: per law the coefficients with standard errors and
/// 95 % intervals, the statistics, and the options.
pub fn fit_json(map: &ForceMap, results: &[FitResult], options: &FitOptions) -> serde_json::Value {
    let laws: Vec<_> = results
        .iter()
        .map(|r| {
            let coefficients: Vec<_> = r
                .estimates
                .iter()
                .map(|e| {
                    json!({
                        "name": e.name,
                        "unit": e.unit,
                        "value": e.value,
                        "standard_error": e.standard_error.map(num),
                        "ci95": e.ci95.map(|(a, b)| json!([a, b])),
                    })
                })
                .collect();
            json!({
                "law": r.law.name(),
                "coefficients": coefficients,
                "rmse": r.rmse,
                "max_error": r.max_error,
                "r": r.r,
                "r2": r.r2,
                "aic": r.aic,
                "points": r.points,
                "active_points": r.active_points,
                "zero_force_points": r.zero_force_points,
                "zero_force_points_predicted_slack": r.zero_force_predicted_slack,
                "starts": r.starts,
                "starts_at_best": r.starts_at_best,
                "cost": r.cost,
                "iterations": r.iterations,
                "termination": format!("{:?}", r.termination).to_lowercase(),
                "condition_number": num(r.condition_number),
                "ill_conditioned": r.ill_conditioned,
                "at_bounds": r.at_bounds,
                "intervals_outside_physical_range": r.intervals_outside_bounds(),
                "correlation": r.correlation.as_ref().map(|c| c.iter().map(|v| num(*v)).collect::<Vec<_>>()),
                "nominal_length_m": r.nominal_length,
            })
        })
        .collect();
    json!({
        "source": map.source,
        "points": map.points.len(),
        "pressure_levels_kpa": map.pressure_levels().iter().map(|p| p / 1e3).collect::<Vec<_>>(),
        "zero_force_points": map.zero_force_points(),
        "zero_force_treatment": ZERO_TREATMENT,
        "options": {"starts": options.starts, "seed": options.seed, "ftol": options.lm.ftol, "xtol": options.lm.xtol, "gtol": options.lm.gtol},
        "best_by_aic": results.get(best_by_aic(results)).map(|r| r.law.name()),
        "laws": laws,
    })
}
