//! Evidence for the rows a reproduction still misses: for each missed row, profiles of its
//! scaled residual along every calibrated parameter that moves it (the others held at the
//! calibrated set), with the count of the other rows within tolerance at each point. A row is
//! out of reach along a parameter when no point of its profile brings |r| <= 1 without losing
//! at least as many other rows; the figures show where it trades.

use crate::candidate::{paper_residuals, Candidate, Parameter};
use crate::experiments::{affected_groups, Group, Measurements, Setup};
use crate::paper::PaperResults;
use pamexo_report::{Figure, Series, Style};
use pamexo_scenario::keys;
use pamexo_scenario::spec::ScenarioSpec;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The report of the calibration that wrote the shipped `wrist-paper` file:
/// `pamexo calibrate --out wrist-paper.toml --report wrist-paper-calibration.json` writes both
/// (`scripts/check-calibration.sh` checks it).
pub const SHIPPED_CALIBRATION: &str = include_str!("../../../data/wrist-paper-calibration.json");

/// One point of a profile.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfilePoint {
    /// The parameter's value.
    pub value: f64,
    /// The scaled residual of every value row at this point (NaN: not computed).
    pub residuals: Vec<f64>,
}

/// The profile of every row along one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The parameter.
    pub parameter: Parameter,
    /// The points, in increasing value.
    pub points: Vec<ProfilePoint>,
}

/// Names of the value rows, in the order of [`paper_residuals`].
pub fn row_names(paper: &PaperResults) -> Vec<String> {
    paper.value_names()
}

/// The scaled residual of every value row at `base`, and its profiles along each parameter,
/// `n` points across its box, the others held at their values in `base`. A point only re-runs
/// the experiments its parameter moves.
pub fn profiles(
    base: &ScenarioSpec,
    params: &[Parameter],
    paper: &PaperResults,
    n: usize,
) -> Result<(Vec<f64>, Vec<Profile>), String> {
    let reference = Measurements::run(&Setup::unchecked(base.clone()), false)?;
    let at = paper_residuals(paper, &reference)
        .iter()
        .map(|t| t.weighted)
        .collect();
    let profiles = params
        .par_iter()
        .map(|p| {
            let points = (0..n)
                .map(|k| {
                    let value = p.lo + (p.hi - p.lo) * k as f64 / (n - 1).max(1) as f64;
                    let spec = keys::set_f64(base, &p.key, value)?;
                    let mut m = reference.clone();
                    // the P_init sweep feeds trends only, not the value rows profiled here
                    let groups: Vec<Group> = affected_groups(&p.key)
                        .into_iter()
                        .filter(|g| *g != Group::PInit)
                        .collect();
                    m.update(&Setup::unchecked(spec), &groups, false)?;
                    Ok(ProfilePoint {
                        value,
                        residuals: paper_residuals(paper, &m)
                            .iter()
                            .map(|t| t.weighted)
                            .collect(),
                    })
                })
                .collect::<Result<Vec<_>, String>>()?;
            Ok(Profile {
                parameter: p.clone(),
                points,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok((at, profiles))
}

/// What the profiles say about one missed row.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// The row (`id[index]`).
    pub row: String,
    /// Its residual at the calibrated set.
    pub residual: f64,
    /// The parameters that move it (|change of r| > 0.1 over the box), with the smallest |r|
    /// along each and the count within tolerance at that point.
    pub movers: Vec<(String, f64, usize)>,
    /// The count within tolerance at the calibrated set.
    pub within: usize,
    /// Whether some profile point meets the row and keeps at least `within` rows.
    pub reachable_along_one: bool,
}

/// The findings for every row missed at the calibrated set.
pub fn findings(paper: &PaperResults, calibrated: &[f64], profiles: &[Profile]) -> Vec<Finding> {
    let names = row_names(paper);
    let count = |r: &[f64]| r.iter().filter(|v| v.abs() <= 1.0).count();
    let within = count(calibrated);
    let mut out = Vec::new();
    for (i, name) in names.iter().enumerate() {
        if calibrated[i].abs() <= 1.0 {
            continue;
        }
        let mut movers = Vec::new();
        let mut reachable = false;
        for p in profiles {
            let rs: Vec<f64> = p.points.iter().map(|q| q.residuals[i]).collect();
            let lo = rs
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min);
            let hi = rs
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::NEG_INFINITY, f64::max);
            if hi - lo <= 0.1 || !(hi - lo).is_finite() {
                continue;
            }
            let best = p
                .points
                .iter()
                .min_by(|a, b| a.residuals[i].abs().total_cmp(&b.residuals[i].abs()))
                .expect("a profile has points");
            let c = count(&best.residuals);
            reachable |= p
                .points
                .iter()
                .any(|q| q.residuals[i].abs() <= 1.0 && count(&q.residuals) >= within);
            movers.push((p.parameter.key.clone(), best.residuals[i].abs(), c));
        }
        out.push(Finding {
            row: name.clone(),
            residual: calibrated[i],
            movers,
            within,
            reachable_along_one: reachable,
        });
    }
    out
}

/// One figure per missed row: its |r| along each parameter that moves it (x: the position in
/// the parameter's box, 0 = lower bound, 1 = upper), and the count of rows within tolerance.
pub fn figures(paper: &PaperResults, findings: &[Finding], profiles: &[Profile]) -> Vec<Figure> {
    let names = row_names(paper);
    findings
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let i = names.iter().position(|n| n == &f.row).expect("a known row");
            let mut series = Vec::new();
            for (c, (key, _, _)) in f.movers.iter().enumerate() {
                let p = profiles
                    .iter()
                    .find(|p| &p.parameter.key == key)
                    .expect("a profiled key");
                let span = p.parameter.hi - p.parameter.lo;
                series.push(Series {
                    label: short(key),
                    points: p
                        .points
                        .iter()
                        .map(|q| ((q.value - p.parameter.lo) / span, q.residuals[i].abs()))
                        .collect(),
                    style: Style::Line,
                    color: c,
                });
            }
            series.push(tolerance_line());
            Figure {
                name: format!("evidence-{k:02}"),
                title: format!(
                    "{}: |scaled residual| along each parameter that moves it",
                    f.row
                ),
                x_label: "position in the parameter's box (0 = lower bound, 1 = upper)".into(),
                y_label: "|r| (1 = edge of the tolerance)".into(),
                series,
                ..Default::default()
            }
        })
        .collect()
}

/// The edge of the tolerance in a figure of |r| over the position in a box (0 to 1).
pub fn tolerance_line() -> Series {
    Series {
        label: "|r| = 1: within tolerance below".into(),
        points: vec![(0.0, 1.0), (1.0, 1.0)],
        style: Style::ThinLine,
        color: 7,
    }
}

/// A finding in words, pointing at its figure.
pub fn describe(f: &Finding, figure: &str) -> String {
    let argument = crate::report::ARGUMENTS
        .iter()
        .find(|(id, _)| f.row.starts_with(&format!("{id}[")))
        .map(|(_, a)| format!("{a} "))
        .unwrap_or_default();
    let movers = f
        .movers
        .iter()
        .map(|(k, r, c)| format!("{} (smallest |r| {r:.2}, with {c} rows within)", short(k)))
        .collect::<Vec<_>>()
        .join("; ");
    format!(
        "{argument}Computed (figure {figure}): r = {:+.2} at the calibrated set ({} rows within). Along each parameter alone: {}. {}",
        f.residual,
        f.within,
        if movers.is_empty() { "no parameter of the box moves it".to_string() } else { movers },
        if f.reachable_along_one {
            "Some single move meets it without losing rows: the search did not find that point."
        } else {
            "No single move within the box meets it without losing other rows."
        }
    )
}

fn short(key: &str) -> String {
    key.replace("effective_area_mm2", "C·A")
        .replace("reproduction.", "")
        .replace("_n_m_s_per_rad", "")
}

/// What the global search's candidates say about a row missed by the best set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tradeoff {
    /// The row (`id[index]`).
    pub row: String,
    /// Candidates (of all evaluated) that meet it.
    pub meeting: usize,
    /// The most rows within tolerance of any candidate that meets it (0 when none does).
    pub best_total_with: usize,
    /// Rows the best set meets and that best candidate misses.
    pub lost: Vec<String>,
}

/// For every row the best candidate misses: how many evaluated candidates meet it and the most
/// rows any of them meets in all; the best set's count minus that is what meeting the row costs
/// everywhere the search has been (the slice of the Pareto front through that row).
pub fn tradeoffs(paper: &PaperResults, history: &[Candidate], best: &Candidate) -> Vec<Tradeoff> {
    let names = row_names(paper);
    let within = |r: &[f64], i: usize| r.get(i).is_some_and(|v| v.abs() <= 1.0);
    let count = |r: &[f64]| (0..names.len()).filter(|&i| within(r, i)).count();
    (0..names.len())
        .filter(|&i| !within(&best.rows, i))
        .map(|i| {
            let meeting: Vec<&Candidate> = history.iter().filter(|c| within(&c.rows, i)).collect();
            let top = meeting.iter().max_by_key(|c| count(&c.rows));
            Tradeoff {
                row: names[i].clone(),
                meeting: meeting.len(),
                best_total_with: top.map_or(0, |c| count(&c.rows)),
                lost: top.map_or_else(Vec::new, |c| {
                    (0..names.len())
                        .filter(|&j| within(&best.rows, j) && !within(&c.rows, j))
                        .map(|j| names[j].clone())
                        .collect()
                }),
            }
        })
        .collect()
}

/// What a global search found, kept with its result (`pamexo calibrate --report`) so that a
/// reproduction report can show it: the Pareto front between the rows the best set misses and
/// the rows it meets, and the trade-off of each missed row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchSummary {
    /// Sets kept by the search (sampled, evolved, polished results).
    pub evaluated: usize,
    /// Rows within tolerance of the best set.
    pub best_within: usize,
    /// The most rows any evaluated set meets.
    pub most_within: usize,
    /// The rows the best set misses.
    pub missed: Vec<String>,
    /// The Pareto front over every evaluated set: (rows met among `missed`, rows met among the
    /// others), non-dominated, by increasing first count.
    pub front: Vec<(usize, usize)>,
    /// Per missed row: what meeting it costs.
    pub tradeoffs: Vec<Tradeoff>,
}

/// The search summary of a calibration's history around its best candidate.
pub fn summarize(paper: &PaperResults, history: &[Candidate], best: &Candidate) -> SearchSummary {
    let names = row_names(paper);
    let within = |r: &[f64], i: usize| r.get(i).is_some_and(|v| v.abs() <= 1.0);
    let missed: Vec<usize> = (0..names.len())
        .filter(|&i| !within(&best.rows, i))
        .collect();
    let split = |r: &[f64]| {
        let a = missed.iter().filter(|&&i| within(r, i)).count();
        let b = (0..names.len()).filter(|&i| within(r, i)).count() - a;
        (a, b)
    };
    let mut points: Vec<(usize, usize)> = history.iter().map(|c| split(&c.rows)).collect();
    points.sort_unstable();
    points.dedup();
    let front: Vec<(usize, usize)> = points
        .iter()
        .copied()
        .filter(|&(a, b)| {
            !points
                .iter()
                .any(|&(c, d)| c >= a && d >= b && (c, d) != (a, b))
        })
        .collect();
    SearchSummary {
        evaluated: history.len(),
        best_within: best.rows.iter().filter(|r| r.abs() <= 1.0).count(),
        most_within: points.iter().map(|(a, b)| a + b).max().unwrap_or(0),
        missed: missed.iter().map(|&i| names[i].clone()).collect(),
        front,
        tradeoffs: tradeoffs(paper, history, best),
    }
}

/// The Pareto front as a figure: each front point, and the lines of 29 and 33 rows in all.
pub fn front_figure(s: &SearchSummary) -> Figure {
    let m = s.missed.len() as f64;
    let total = |t: f64| Series {
        label: format!("{t} rows in all"),
        points: vec![(0.0, t), (m.min(t), t - m.min(t))],
        style: Style::ThinLine,
        color: if t > s.best_within as f64 { 3 } else { 7 },
    };
    Figure {
        name: "search-front".into(),
        title: format!(
            "Pareto front of the calibration's search ({} sets)",
            s.evaluated
        ),
        x_label: format!(
            "rows met among the {} missed by the calibrated set",
            s.missed.len()
        ),
        y_label: "rows met among the others".into(),
        series: vec![
            Series {
                label: "front (no evaluated set meets more of both)".into(),
                points: s.front.iter().map(|&(a, b)| (a as f64, b as f64)).collect(),
                style: Style::Markers,
                color: 0,
            },
            total(s.best_within as f64),
            total(33.0),
        ],
        ..Default::default()
    }
}

/// The search summary in words, a line each.
pub fn search_lines(s: &SearchSummary) -> Vec<String> {
    let mut out = vec![
        format!(
            "{} parameter sets kept by the global calibration (every sampled and evolved set, and the polished results); the most rows any of them meets: {} (the calibrated set: {}).",
            s.evaluated, s.most_within, s.best_within
        ),
        format!(
            "Pareto front (figure search-front), as (rows met among the {} missed, rows met among the others): {}; the largest total on it is {}.",
            s.missed.len(),
            s.front
                .iter()
                .map(|(a, b)| format!("({a}, {b})"))
                .collect::<Vec<_>>()
                .join(", "),
            s.front.iter().map(|(a, b)| a + b).max().unwrap_or(0)
        ),
    ];
    for t in &s.tradeoffs {
        out.push(format!(
            "{}: met by {} sets; the best of them meets {} rows in all{}",
            t.row,
            t.meeting,
            t.best_total_with,
            if t.lost.is_empty() {
                String::new()
            } else {
                format!(" and misses {}", t.lost.join(", "))
            }
        ));
    }
    out
}
