//! A sweep's report: a histogram of each metric, a scatter of each metric against each varied
//! key, and the keys ranked by their influence on each metric: Spearman's rank correlation
//! (ties take their mean rank) over the runs that succeeded, and on a full grid the
//! first-order Sobol index S_i = Var(E[Y | X_i]) / Var(Y) (exact for a full factorial with
//! equal weights; Saltelli, "Global Sensitivity Analysis", 2008, Eq. 1.16), both as figures and
//! as a table (`influence.csv` and the page).

use crate::table::Table;
use pamexo_report::page::escape;
use pamexo_report::{Figure, Series, Span, Style};
use std::fmt::Write as _;
use std::path::Path;

/// The influence of one key on one metric.
#[derive(Debug, Clone, PartialEq)]
pub struct Influence {
    /// The varied key.
    pub key: String,
    /// The metric.
    pub metric: String,
    /// Spearman's rank correlation, −1 to 1 (NaN when either side is constant).
    pub spearman: f64,
    /// First-order Sobol index, 0 to 1, on a full grid (else None).
    pub sobol: Option<f64>,
    /// Runs it was computed from.
    pub runs: usize,
}

/// Ranks of `v` from 1, ties at their mean rank.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

/// Pearson's correlation of `a` and `b` (NaN when either is constant).
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa <= 0.0 || sbb <= 0.0 {
        return f64::NAN;
    }
    sab / (saa * sbb).sqrt()
}

/// Spearman's rank correlation of `x` and `y`.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    pearson(&ranks(x), &ranks(y))
}

/// The first-order index of `x` on `y`: the variance of the means of `y` over each distinct
/// value of `x`, over the variance of `y` (population variances).
pub fn first_order(x: &[f64], y: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    if var <= 0.0 {
        return f64::NAN;
    }
    let mut groups: Vec<(f64, f64, usize)> = Vec::new();
    for (&xi, &yi) in x.iter().zip(y) {
        match groups.iter_mut().find(|g| g.0 == xi) {
            Some(g) => {
                g.1 += yi;
                g.2 += 1;
            }
            None => groups.push((xi, yi, 1)),
        }
    }
    let between = groups
        .iter()
        .map(|&(_, s, c)| c as f64 * (s / c as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    between / var
}

/// Every (key, metric) influence over the runs whose status is `ok` and whose metric is
/// finite; `grid`: the design is a full grid, so the Sobol index is given.
pub fn influences(table: &Table, grid: bool) -> Vec<Influence> {
    let mut out = Vec::new();
    for (m, metric) in table.metrics.iter().enumerate() {
        for (k, key) in table.keys.iter().enumerate() {
            let (x, y): (Vec<f64>, Vec<f64>) = table
                .rows
                .iter()
                .filter(|r| r.status == "ok" && r.metrics[m].is_finite())
                .map(|r| (r.values[k], r.metrics[m]))
                .unzip();
            // a grid with failed runs is no longer a full factorial
            let full = grid && x.len() == table.rows.len();
            out.push(Influence {
                key: key.clone(),
                metric: metric.clone(),
                spearman: if x.len() >= 3 {
                    spearman(&x, &y)
                } else {
                    f64::NAN
                },
                sobol: full.then(|| first_order(&x, &y)),
                runs: x.len(),
            });
        }
    }
    out
}

/// A metric or key with its unit spelled out, read from its column's suffix
/// (`range:theta_fe_deg` -> `range:theta_fe_deg (deg)`).
fn with_unit(name: &str) -> String {
    let column = name.split('[').next().unwrap_or(name);
    let unit = [
        ("_deg_per_s", "deg/s"),
        ("_deg", "deg"),
        ("_bar_abs", "bar abs"),
        ("_n_m_s_per_rad", "N·m·s/rad"),
        ("_n_m_per_rad", "N·m/rad"),
        ("_n_m", "N·m"),
        ("_mm2", "mm²"),
        ("_n", "N"),
        ("_s", "s"),
        ("_percent", "%"),
    ]
    .iter()
    .find(|(suffix, _)| column.ends_with(suffix));
    match unit {
        Some((_, u)) => format!("{name} ({u})"),
        None => name.to_string(),
    }
}

/// A file-safe name for a metric or a key.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect::<String>()
        .trim_matches('-')
        .to_string()
}

/// The histogram of metric `m` over the runs that succeeded (Sturges' rule for the bins).
fn histogram(table: &Table, m: usize) -> Figure {
    let v: Vec<f64> = table
        .rows
        .iter()
        .filter(|r| r.status == "ok")
        .map(|r| r.metrics[m])
        .filter(|x| x.is_finite())
        .collect();
    let name = &table.metrics[m];
    let mut f = Figure {
        name: format!("hist-{}", slug(name)),
        title: format!("{name}: distribution over {} runs", v.len()),
        x_label: with_unit(name),
        y_label: "runs".into(),
        ..Default::default()
    };
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if v.is_empty() {
        return f;
    }
    let bins = ((v.len() as f64).log2().ceil() as usize + 1).clamp(1, 40);
    let width = if hi > lo {
        (hi - lo) / bins as f64
    } else {
        1.0
    };
    let mut counts = vec![0usize; bins];
    for x in &v {
        counts[(((x - lo) / width) as usize).min(bins - 1)] += 1;
    }
    for (i, c) in counts.iter().enumerate() {
        let a = lo + i as f64 * width;
        f.spans.push(Span {
            // a gap between the bars
            x: (a + 0.03 * width, a + 0.97 * width),
            y: Some((0.0, *c as f64)),
            rgb: (31, 119, 180),
            alpha: 0.75,
            label: String::new(),
            widens: true,
        });
    }
    f
}

/// The scatter of metric `m` against key `k`.
fn scatter(table: &Table, m: usize, k: usize) -> Figure {
    let (metric, key) = (&table.metrics[m], &table.keys[k]);
    let points: Vec<(f64, f64)> = table
        .rows
        .iter()
        .filter(|r| r.status == "ok")
        .map(|r| (r.values[k], r.metrics[m]))
        .collect();
    Figure {
        name: format!("scatter-{}-{}", slug(metric), slug(key)),
        title: format!("{metric} against {key}"),
        x_label: with_unit(key),
        y_label: with_unit(metric),
        series: vec![Series {
            label: String::new(),
            points,
            style: Style::Markers,
            color: 0,
        }],
        ..Default::default()
    }
}

/// The influence of every key on metric `m`: Spearman's ρ as bars (and the Sobol index,
/// when given, as a second bar), keys as rows.
fn ranking(table: &Table, inf: &[Influence], m: usize) -> Figure {
    let metric = &table.metrics[m];
    let mut rows: Vec<&Influence> = inf.iter().filter(|i| &i.metric == metric).collect();
    // the most influential on top: the band chart draws its first category at the bottom
    rows.sort_by(|a, b| a.spearman.abs().total_cmp(&b.spearman.abs()));
    let mut f = Figure {
        name: format!("influence-{}", slug(metric)),
        title: format!("what moves {metric}: influence of each key"),
        x_label: "Spearman's ρ (−1 to 1); first-order Sobol index (0 to 1)".into(),
        y_label: "key".into(),
        x_range: Some((-1.0, 1.0)),
        categories: rows.iter().map(|i| i.key.clone()).collect(),
        ..Default::default()
    };
    for (c, i) in rows.iter().enumerate() {
        let c = c as f64;
        if i.spearman.is_finite() {
            f.spans.push(Span {
                x: (i.spearman.min(0.0), i.spearman.max(0.0)),
                y: Some((c + 0.15, c + 0.5)),
                rgb: (31, 119, 180),
                alpha: 0.85,
                label: "Spearman's ρ".into(),
                widens: true,
            });
        }
        if let Some(s) = i.sobol.filter(|s| s.is_finite()) {
            f.spans.push(Span {
                x: (0.0, s),
                y: Some((c + 0.5, c + 0.85)),
                rgb: (255, 127, 14),
                alpha: 0.85,
                label: "first-order Sobol index".into(),
                widens: true,
            });
        }
    }
    f
}

/// Every figure of the report: per metric its histogram, its ranking and its scatters.
pub fn figures(table: &Table, inf: &[Influence]) -> Vec<Figure> {
    let mut out = Vec::new();
    for m in 0..table.metrics.len() {
        out.push(histogram(table, m));
        out.push(ranking(table, inf, m));
        for k in 0..table.keys.len() {
            out.push(scatter(table, m, k));
        }
    }
    out
}

/// The influence table as CSV.
fn influence_csv(inf: &[Influence]) -> String {
    let mut s = String::from("metric,key,spearman,sobol_first_order,runs\n");
    for i in inf {
        let sobol = i.sobol.map_or(String::new(), |v| format!("{v:.6}"));
        let _ = writeln!(
            s,
            "\"{}\",\"{}\",{:.6},{sobol},{}",
            i.metric, i.key, i.spearman, i.runs
        );
    }
    s
}

/// The page: the influence table, then every figure (its SVG inline, a link to its PNG).
fn page(title: &str, table: &Table, inf: &[Influence], figs: &[(Figure, String)]) -> String {
    let failed = table.rows.iter().filter(|r| r.status != "ok").count();
    let mut html = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;margin:1.5em;max-width:1100px}}svg{{width:100%;height:auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px}}</style></head><body>\n<h1>{t}</h1>\n<p>{} runs, {failed} failed; {} keys varied, {} metrics.</p>\n<h2>Influence</h2>\n<table><tr><th>metric</th><th>key</th><th>Spearman's ρ</th><th>first-order Sobol index</th><th>runs</th></tr>\n",
        table.rows.len(),
        table.keys.len(),
        table.metrics.len(),
        t = escape(title)
    );
    for i in inf {
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{:+.3}</td><td>{}</td><td>{}</td></tr>",
            escape(&i.metric),
            escape(&i.key),
            i.spearman,
            i.sobol
                .map_or("— (not a full grid)".into(), |s| format!("{s:.3}")),
            i.runs
        );
    }
    html.push_str("</table>\n<h2>Figures</h2>\n");
    for (f, svg) in figs {
        let body = svg.find("<svg").map_or(svg.as_str(), |i| &svg[i..]);
        let _ = writeln!(
            html,
            "<figure id=\"{n}\">{body}<figcaption>{} (<a href=\"{n}.svg\">SVG</a>, <a href=\"{n}.png\">PNG</a>)</figcaption></figure>",
            escape(&f.title),
            n = escape(&f.name)
        );
    }
    html.push_str("</body></html>\n");
    html
}

/// Writes the report of `table` into `dir`: each figure as SVG and PNG, `influence.csv` and
/// `index.html`. `grid`: the design is a full grid (the Sobol indices are given).
pub fn write_report(dir: &Path, title: &str, table: &Table, grid: bool) -> std::io::Result<()> {
    let inf = influences(table, grid);
    let mut rendered = Vec::new();
    for f in figures(table, &inf) {
        let svg = f.to_svg().map_err(std::io::Error::other)?;
        std::fs::write(dir.join(format!("{}.svg", f.name)), &svg)?;
        f.write_png(&dir.join(format!("{}.png", f.name)))
            .map_err(std::io::Error::other)?;
        rendered.push((f, svg));
    }
    std::fs::write(dir.join("influence.csv"), influence_csv(&inf))?;
    std::fs::write(dir.join("index.html"), page(title, table, &inf, &rendered))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::Row;

    #[test]
    fn ranks_and_correlations_are_the_textbook_ones() {
        assert_eq!(ranks(&[10.0, 20.0, 20.0, 5.0]), [2.0, 3.5, 3.5, 1.0]);
        // a monotone but nonlinear relation: rank correlation 1
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let y: Vec<f64> = x.iter().map(|v: &f64| v.powi(3)).collect();
        assert!((spearman(&x, &y) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert!(spearman(&x, &[1.0; 5]).is_nan());
    }

    #[test]
    fn first_order_indices_of_an_additive_grid_split_its_variance() {
        // y = 2 a + b on the full grid a, b in {0, 1, 2}: Var(2a) = 4 Var(b), no interaction
        let mut x = (Vec::new(), Vec::new());
        let mut y = Vec::new();
        for a in 0..3 {
            for b in 0..3 {
                x.0.push(a as f64);
                x.1.push(b as f64);
                y.push(2.0 * a as f64 + b as f64);
            }
        }
        assert!((first_order(&x.0, &y) - 0.8).abs() < 1e-12);
        assert!((first_order(&x.1, &y) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn the_report_ranks_the_key_that_moves_the_metric_first_and_its_figures_are_clear() {
        let rows = (0..12)
            .map(|i| Row {
                run: i,
                values: vec![i as f64, (i % 3) as f64],
                metrics: vec![(i as f64).sqrt() + 0.01 * (i % 3) as f64],
                status: "ok".into(),
                rhs_evaluations: 1,
            })
            .collect();
        let table = Table {
            keys: vec!["a.k".into(), "b.k".into()],
            metrics: vec!["range:theta_fe_deg".into()],
            rows,
        };
        let inf = influences(&table, false);
        assert!(
            inf[0].spearman > 0.95 && inf[1].spearman.abs() < 0.5,
            "{inf:?}"
        );
        assert!(inf.iter().all(|i| i.sobol.is_none()));
        let figs = figures(&table, &inf);
        assert_eq!(figs.len(), 4);
        let rank = figs
            .iter()
            .find(|f| f.name.starts_with("influence"))
            .unwrap();
        assert_eq!(
            rank.categories.last().unwrap(),
            "a.k",
            "the strongest on top"
        );
        for f in &figs {
            f.check_legend_clear(&f.to_svg().unwrap()).unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        write_report(dir.path(), "t", &table, false).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("influence.csv")).unwrap();
        let first: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
        assert_eq!(first[..2], ["\"range:theta_fe_deg\"", "\"a.k\""]);
        assert!(first[2].parse::<f64>().unwrap() > 0.95, "{csv}");
    }
}
