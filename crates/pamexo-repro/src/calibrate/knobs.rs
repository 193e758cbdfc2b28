//! The knobs of the global stage: a grid over one or two parameters at a time, then halvings
//! around the best point, scored as the search ranks candidates.

use super::*;

/// Points per axis of the knob grids.
pub(super) const KNOB_GRID: usize = 9;

/// Grid search of the experiment knobs among `params`, the physical set held at `values`:
/// each mode-2 frequency's two openings on a 9 x 9 log-spaced grid over their boxes (each
/// point re-runs only that frequency), then the hold time on 9 points. A point is kept when
/// it scores better ([`Score`]). Returns the values and the count of evaluations.
pub(super) fn grid_knobs(
    objective: &PaperObjective,
    values: &[f64],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Result<(Vec<f64>, usize), String> {
    let params = objective.params;
    let mut best_values = values.to_vec();
    let mut base = objective.measure(values)?;
    let mut v = Vec::new();
    let mut best = objective.score(&base, &mut v);
    let mut evaluations = 1;
    for axis in knob_axes(params, false) {
        let points = grid_points(params, &axis, &best_values);
        let groups = &objective.groups[axis[0]];
        let scored = score_moved(objective, &base, groups, &points, report);
        evaluations += points.len();
        for (p, r) in points.into_iter().zip(scored) {
            if let Some((s, m)) = r {
                if s.better_than(&best) {
                    (best, best_values, base) = (s, p, m);
                }
            }
        }
    }
    Ok((best_values, evaluations))
}

/// The experiment knobs among `params`, as axes (one or two keys that move the same
/// experiments): each mode-2 frequency's two openings, the hold time, and with `mode1` the two
/// mode-1 openings (too costly for a grid: they move every mode-1 experiment).
pub(super) fn knob_axes(params: &[Parameter], mode1: bool) -> Vec<Vec<usize>> {
    let find = |key: String| params.iter().position(|p| p.key == key);
    let pair = |table: &str| -> Option<Vec<usize>> {
        let c = find(format!("{table}.charge_effective_area_mm2"))?;
        let d = find(format!("{table}.discharge_effective_area_mm2"))?;
        Some(vec![c, d])
    };
    let mut axes: Vec<Vec<usize>> = ["mode2_0p5hz", "mode2_5hz", "mode2_15hz"]
        .iter()
        .filter_map(|t| pair(&format!("reproduction.{t}")))
        .collect();
    if let Some(h) = find("schedule.hold_time_s".into()) {
        axes.push(vec![h]);
    }
    if mode1 {
        axes.extend(pair("valves"));
    }
    axes
}

/// The knobs' unit coordinate: log-scaled for openings (their boxes span decades), linear for
/// the hold; and back.
pub(super) fn knob_unit(p: &Parameter, x: f64) -> f64 {
    if p.lo > 0.0 && p.key.ends_with("_mm2") {
        (x / p.lo).ln() / (p.hi / p.lo).ln()
    } else {
        (x - p.lo) / (p.hi - p.lo)
    }
}

pub(super) fn knob_value(p: &Parameter, u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    if p.lo > 0.0 && p.key.ends_with("_mm2") {
        p.lo * (p.hi / p.lo).powf(u)
    } else {
        p.lo + u * (p.hi - p.lo)
    }
}

/// Halvings of the compass step in [`polish_knobs`]: from half a grid spacing down to 1/128 of
/// one (1/1024 of the box: 2.4 ms of hold, a factor 1.006 on a mode-2 opening).
pub(super) const KNOB_HALVINGS: usize = 6;

/// Bounded local polish of the experiment knobs ([`knob_axes`] with the mode-1 openings), the
/// physical set held at `values`: per axis, a compass search in the knob's unit coordinate
/// ([`knob_unit`]), clamped to the box. Each round evaluates the 2 x (axis keys) points one step
/// away (in parallel, each re-running only the axis's experiments) and moves to the best when it
/// scores better ([`Score`]; the first in order among equals); otherwise the step halves, from
/// half a grid spacing, [`KNOB_HALVINGS`] times. Deterministic for any thread count. Returns the
/// values and the count of evaluations.
pub(super) fn polish_knobs(
    objective: &PaperObjective,
    values: &[f64],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Result<(Vec<f64>, usize), String> {
    let params = objective.params;
    let mut current = values.to_vec();
    let mut base = objective.measure(values)?;
    let mut v = Vec::new();
    let mut best = objective.score(&base, &mut v);
    let mut evaluations = 1;
    for axis in knob_axes(params, true) {
        let groups = &objective.groups[axis[0]];
        let mut step = 0.5 / (KNOB_GRID - 1) as f64;
        let mut halvings = 0;
        while halvings <= KNOB_HALVINGS {
            let points: Vec<Vec<f64>> = axis
                .iter()
                .flat_map(|&j| [-step, step].map(|d| (j, d)))
                .filter_map(|(j, d)| {
                    let mut w = current.clone();
                    w[j] = knob_value(&params[j], knob_unit(&params[j], current[j]) + d);
                    (w[j] != current[j]).then_some(w)
                })
                .collect();
            let scored = score_moved(objective, &base, groups, &points, report);
            evaluations += points.len();
            let mut moved = false;
            for (p, r) in points.into_iter().zip(scored) {
                if let Some((s, m)) = r {
                    if s.better_than(&best) {
                        (best, current, base, moved) = (s, p, m, true);
                    }
                }
            }
            if !moved {
                step *= 0.5;
                halvings += 1;
            }
        }
    }
    Ok((current, evaluations))
}

/// The score of each of `points` (in order, in parallel), re-running only `groups` from the
/// measurement `base`; None where a point fails to simulate.
pub(super) fn score_moved(
    objective: &PaperObjective,
    base: &Measurements,
    groups: &[crate::experiments::Group],
    points: &[Vec<f64>],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Vec<Option<(Score, Measurements)>> {
    points
        .par_iter()
        .map(|p| {
            let setup = objective.setup(p).ok()?;
            let mut m = base.clone();
            m.update(&setup, groups, false).ok()?;
            let mut v = Vec::new();
            let s = objective.score(&m, &mut v);
            report(Some(s));
            Some((s, m))
        })
        .collect()
}

/// The experiment knobs on their grids ([`grid_knobs`]), then polished ([`polish_knobs`]).
pub(super) fn tune_knobs(
    objective: &PaperObjective,
    values: &[f64],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Result<(Vec<f64>, usize), String> {
    let (gridded, n1) = grid_knobs(objective, values, report)?;
    let (polished, n2) = polish_knobs(objective, &gridded, report)?;
    Ok((polished, n1 + n2))
}

/// The grid of one knob axis (one or two parameters), the others at `values`: log-spaced for
/// openings, linear for the hold.
pub(super) fn grid_points(params: &[Parameter], axis: &[usize], values: &[f64]) -> Vec<Vec<f64>> {
    let ticks = |p: &Parameter| -> Vec<f64> {
        (0..KNOB_GRID)
            .map(|i| knob_value(p, i as f64 / (KNOB_GRID - 1) as f64))
            .collect()
    };
    let mut out = vec![values.to_vec()];
    for &j in axis {
        out = out
            .iter()
            .flat_map(|v| {
                ticks(&params[j]).into_iter().map(move |t| {
                    let mut w = v.clone();
                    w[j] = t;
                    w
                })
            })
            .collect();
    }
    out
}
