//! Figures shared by `pamexo identify` and `pamexo reproduce`, and the CSV behind a figure.

use pamexo_ident::{FitResult, ForceMap};
use pamexo_report::{Figure, Series, Style};
use std::fmt::Write as _;

/// The colour of pressure level `k` of `n`: the sequential map, low pressures dark.
fn level_colour(k: usize, n: usize) -> usize {
    pamexo_report::SEQUENTIAL + (k * 95) / n.saturating_sub(1).max(1)
}

/// Measured points and fitted curves over contraction, one colour per pressure on a sequential
/// map, low to high (paper Fig. 16).
pub fn fit_figure(map: &ForceMap, r: &FitResult, name: &str) -> Figure {
    let levels = map.pressure_levels();
    let n = levels.len();
    let eps_max = map.points.iter().map(|p| p.contraction).fold(0.0, f64::max);
    let mut series = Vec::new();
    for (k, &p) in levels.iter().enumerate() {
        let pts: Vec<(f64, f64)> = map
            .points
            .iter()
            .filter(|q| q.pressure == p)
            .map(|q| (100.0 * q.contraction, q.force))
            .collect();
        series.push(Series {
            label: format!("{:.0} kPa gauge", p / 1e3),
            points: pts,
            style: Style::Markers,
            color: level_colour(k, n),
        });
        let curve: Vec<(f64, f64)> = (0..=100)
            .map(|i| {
                let eps = eps_max * i as f64 / 100.0;
                (
                    100.0 * eps,
                    r.law.force(&r.values(), r.nominal_length, eps, p).max(0.0),
                )
            })
            .collect();
        series.push(Series {
            label: String::new(),
            points: curve,
            style: Style::Line,
            color: level_colour(k, n),
        });
    }
    Figure {
        name: name.to_string(),
        title: format!(
            "{}: measured (dots) and fitted (lines) force, R² = {:.5}",
            r.law.name(),
            r.r2
        ),
        x_label: "contraction (%)".into(),
        y_label: "force (N)".into(),
        series,
        ..Default::default()
    }
}

/// Residuals (fitted - measured) over contraction, one colour per pressure.
pub fn residual_figure(map: &ForceMap, r: &FitResult, name: &str) -> Figure {
    let levels = map.pressure_levels();
    let n = levels.len();
    let series = levels
        .iter()
        .enumerate()
        .map(|(k, &p)| Series {
            label: format!("{:.0} kPa gauge", p / 1e3),
            points: map
                .points
                .iter()
                .zip(&r.predicted)
                .filter(|(q, _)| q.pressure == p)
                .map(|(q, f)| (100.0 * q.contraction, f - q.force))
                .collect(),
            style: Style::Markers,
            color: level_colour(k, n),
        })
        .collect();
    Figure {
        name: name.to_string(),
        title: format!(
            "{}: residuals (fitted - measured), RMSE = {:.3} N",
            r.law.name(),
            r.rmse
        ),
        x_label: "contraction (%)".into(),
        y_label: "residual (N)".into(),
        series,
        ..Default::default()
    }
}

/// A column name for an axis label, with its unit: `pressure change (bar)` ->
/// `pressure_change_bar`, `angle (deg)` -> `angle_deg`, `torque (N·m)` -> `torque_n_m`.
pub fn column_name(label: &str) -> String {
    let text = label
        .replace('%', " percent ")
        .replace('²', "2")
        .replace('³', "3")
        .replace('°', " deg ")
        .to_lowercase();
    let mut out = String::new();
    for c in text.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c);
        } else if !out.ends_with('_') && !out.is_empty() {
            out.push('_');
        }
    }
    out.trim_end_matches('_').to_string()
}

/// The data behind a figure as CSV in long form: `series`, then the x and y axes as columns
/// named with their units (`series,actuation_time_t_a_s,pressure_change_bar`), the title and
/// the axis labels in the header comment.
pub fn figure_csv(f: &Figure) -> String {
    let mut s = String::new();
    writeln!(s, "# {}", f.title).unwrap();
    writeln!(s, "# x: {}; y: {}", f.x_label, f.y_label).unwrap();
    let (x, mut y) = (column_name(&f.x_label), column_name(&f.y_label));
    if y == x {
        y.push_str("_y");
    }
    writeln!(s, "series,{x},{y}").unwrap();
    for (k, series) in f.series.iter().enumerate() {
        let label = if series.label.is_empty() {
            format!("series {k}")
        } else {
            series.label.replace(',', ";")
        };
        for (x, y) in &series.points {
            writeln!(s, "{label},{x},{y}").unwrap();
        }
    }
    s
}
