//! Figures of a trace: any table that pamexo writes of a run (a simulation, a session, an FMU's
//! output), found by its column names: `time_s`, `theta_<dof>_deg`, `p_<muscle>_bar_abs`,
//! `supply_bar_abs`, `force_<muscle>_n`, `torque_<dof>_n_m`, `valve_<muscle>_state` (−1
//! exhaust, 0 block, 1 charge), and in a session's trace `exercise`, `repetition` and
//! `shut_off`. Each panel shares one time axis; the run's segments (a session's repetitions,
//! else the intervals of constant valve states) are shaded alike on every panel.

use crate::{Figure, Mark, Series, Span, Style};

/// A trace read from a file: named numeric columns of equal length (NaN where a cell is
/// empty or not a number).
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// What the trace is called in legends and titles (its file name).
    pub label: String,
    /// Column names, in the file's order.
    pub names: Vec<String>,
    /// The columns.
    pub columns: Vec<Vec<f64>>,
}

/// What a run adds to its trace's figures: a session's limits, plan and events.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decor {
    /// Permitted range of motion per DOF: (dof, low, high), degrees.
    pub ranges: Vec<(String, f64, f64)>,
    /// Torque limit, N·m (drawn at ±).
    pub torque_limit: Option<f64>,
    /// Pressure limit, bar abs.
    pub pressure_limit: Option<f64>,
    /// Supply pressure when the trace has no supply column, bar abs.
    pub supply: Option<f64>,
    /// Further trajectories drawn dashed on the angle panel (a plan's alternatives, a
    /// session's reference): (label, dof, (time s, angle deg)).
    pub planned: Vec<Trajectory>,
    /// Bands drawn across the angle panel beside the permitted ranges: (label, low, high,
    /// RGB), degrees (a request's target, the range a plan can reach).
    pub targets: Vec<Band>,
    /// Events: (time s, label); numbered on the figures in this order.
    pub events: Vec<(f64, String)>,
    /// Breach intervals: (from s, to s, what).
    pub breaches: Vec<(f64, f64, String)>,
}

/// A trajectory of one DOF drawn dashed over the angles.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Legend label.
    pub label: String,
    /// The DOF (`fe`, `ru`).
    pub dof: String,
    /// (time s, angle deg).
    pub points: Vec<(f64, f64)>,
    /// Colour index (the palette's 4 to 6 are no DOF's).
    pub color: usize,
}

/// A band of angles across the angle panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Legend label.
    pub label: String,
    /// Low and high end, degrees.
    pub range: (f64, f64),
    /// Colour, RGB.
    pub rgb: (u8, u8, u8),
}

/// The colour of a limit line: the palette's grey, which no muscle or DOF of a wrist takes.
const LIMIT_COLOUR: usize = 7;

/// DOFs and muscles a trace's figures draw at most: beyond, colours and legends stop telling
/// the series apart.
const MAX_DOFS: usize = 8;
const MAX_MUSCLES: usize = 16;

/// Points per series at most: longer columns are thinned to each bucket's minimum and
/// maximum, so that peaks survive.
const MAX_POINTS: usize = 4000;

impl Trace {
    /// The column `name`, if the trace has it.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        let i = self.names.iter().position(|n| n == name)?;
        Some(&self.columns[i])
    }

    /// The time column, s.
    pub fn time(&self) -> Result<&[f64], String> {
        self.column("time_s").ok_or_else(|| {
            format!(
                "{}: no column `time_s` (expected a pamexo trace)",
                self.label
            )
        })
    }

    /// The names `x` of the columns `<prefix>x<suffix>`, in order.
    pub fn names_between(&self, prefix: &str, suffix: &str) -> Vec<String> {
        self.names
            .iter()
            .filter_map(|n| n.strip_prefix(prefix)?.strip_suffix(suffix))
            .filter(|x| !x.is_empty())
            .map(str::to_string)
            .collect()
    }

    /// The DOFs (from `theta_<dof>_deg`).
    pub fn dofs(&self) -> Vec<String> {
        self.names_between("theta_", "_deg")
    }

    /// The muscles (from `p_<muscle>_bar_abs`).
    pub fn muscles(&self) -> Vec<String> {
        self.names_between("p_", "_bar_abs")
    }

    /// The value of column `name` at time `t`, interpolated linearly (NaN outside the trace).
    pub fn at(&self, name: &str, t: f64) -> f64 {
        let (Ok(time), Some(v)) = (self.time(), self.column(name)) else {
            return f64::NAN;
        };
        let k = time.partition_point(|&x| x < t);
        if k == 0 {
            return if time.first() == Some(&t) {
                v[0]
            } else {
                f64::NAN
            };
        }
        if k >= time.len() {
            return f64::NAN;
        }
        let (t0, t1) = (time[k - 1], time[k]);
        let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        v[k - 1] + f * (v[k] - v[k - 1])
    }
}

/// Thins `(t, y)` to at most about 4,000 points: each bucket's first, minimum and
/// maximum, in time order.
pub fn thin(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n <= MAX_POINTS {
        return (0..n).map(|i| (t[i], y[i])).collect();
    }
    let bucket = n.div_ceil(MAX_POINTS / 3);
    let mut out = Vec::with_capacity(MAX_POINTS + 3);
    for start in (0..n).step_by(bucket) {
        let end = (start + bucket).min(n);
        let (mut lo, mut hi) = (start, start);
        for i in start..end {
            if y[i] < y[lo] {
                lo = i;
            }
            if y[i] > y[hi] {
                hi = i;
            }
        }
        let mut idx = [start, lo, hi];
        idx.sort_unstable();
        for (j, &i) in idx.iter().enumerate() {
            if j == 0 || i != idx[j - 1] {
                out.push((t[i], y[i]));
            }
        }
    }
    out
}

/// The colour of a valve state, and its legend label.
fn valve_style(state: f64) -> ((u8, u8, u8), &'static str) {
    match state.round() as i64 {
        1 => ((44, 160, 44), "charge"),
        -1 => ((255, 127, 14), "exhaust"),
        _ => ((160, 160, 160), "block"),
    }
}

/// A run of equal values: from, to (s), value.
type Run = (f64, f64, f64);

/// Runs of equal values in `v` over `t`; the last run ends at the last time.
fn runs(t: &[f64], v: &[f64]) -> Vec<Run> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=t.len() {
        let same = i < t.len() && (v[i] == v[start] || (v[i].is_nan() && v[start].is_nan()));
        if !same {
            let end = if i < t.len() { t[i] } else { t[t.len() - 1] };
            out.push((t[start], end, v[start]));
            start = i;
        }
    }
    out
}

/// The run's segments: a session's repetitions (`exercise` and `repetition`), else the
/// intervals over which no valve changes. Every other segment is shaded.
fn segments(trace: &Trace, time: &[f64]) -> Vec<(f64, f64)> {
    let key: Vec<f64> = match (trace.column("exercise"), trace.column("repetition")) {
        (Some(e), Some(r)) => e.iter().zip(r).map(|(e, r)| e * 1e6 + r).collect(),
        _ => {
            let valves: Vec<&[f64]> = trace
                .muscles()
                .iter()
                .filter_map(|m| trace.column(&format!("valve_{m}_state")))
                .collect();
            (0..time.len())
                .map(|i| valves.iter().fold(0.0, |acc, v| acc * 3.0 + v[i] + 1.0))
                .collect()
        }
    };
    runs(time, &key)
        .into_iter()
        .map(|(a, b, _)| (a, b))
        .collect()
}

/// The shading of every other segment, for every panel.
fn segment_spans(segments: &[(f64, f64)]) -> Vec<Span> {
    segments
        .iter()
        .skip(1)
        .step_by(2)
        .map(|&(a, b)| Span {
            x: (a, b),
            y: None,
            rgb: (120, 120, 160),
            alpha: 0.07,
            label: String::new(),
            widens: true,
        })
        .collect()
}

/// One panel on the trace's time axis.
fn panel(name: &str, title: String, y_label: &str, range: (f64, f64)) -> Figure {
    Figure {
        name: name.into(),
        title,
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        x_range: Some(range),
        ..Default::default()
    }
}

/// Adds the series of the columns `column(x)` of the first trace (and of a second, compared,
/// dashed) to `fig`, colour by position.
fn add_columns(
    fig: &mut Figure,
    traces: &[&Trace],
    names: &[String],
    column: impl Fn(&str) -> String,
) {
    for (j, tr) in traces.iter().enumerate() {
        let Ok(time) = tr.time() else { continue };
        for (i, x) in names.iter().enumerate() {
            let Some(v) = tr.column(&column(x)) else {
                continue;
            };
            let label = if traces.len() > 1 {
                format!("{x} ({})", if j == 0 { "A" } else { "B" })
            } else {
                x.clone()
            };
            fig.series.push(Series {
                label,
                points: thin(time, v),
                style: if j == 0 { Style::Line } else { Style::Dashed },
                color: i,
            });
        }
    }
}

/// A horizontal reference line across the time range, in colour `color`.
fn level(label: String, y: f64, range: (f64, f64), color: usize) -> Series {
    Series {
        label,
        points: vec![(range.0, y), (range.1, y)],
        style: Style::ThinLine,
        color,
    }
}

/// The figures of `trace` (and `other` overlaid, with their differences): angles, pressures,
/// forces, torques and valve states, with what `decor` adds.
pub fn trace_figures(
    trace: &Trace,
    other: Option<&Trace>,
    decor: &Decor,
) -> Result<Vec<Figure>, String> {
    let time = trace.time()?;
    let (Some(&t0), Some(&t1)) = (time.first(), time.last()) else {
        return Err(format!("{}: the trace has no rows", trace.label));
    };
    let range = (t0, t1.max(t0 + 1e-9));
    let (dofs, muscles) = (trace.dofs().len(), trace.muscles().len());
    if dofs > MAX_DOFS || muscles > MAX_MUSCLES {
        return Err(format!(
            "{}: {dofs} DOFs (theta_<dof>_deg) and {muscles} muscles (p_<muscle>_bar_abs): expected at most {MAX_DOFS} and {MAX_MUSCLES}, the most a figure keeps apart",
            trace.label
        ));
    }
    let traces: Vec<&Trace> = std::iter::once(trace).chain(other).collect();
    let shade = segment_spans(&segments(trace, time));
    let marks = marks(&decor.events, range);
    let breaches: Vec<Span> = decor
        .breaches
        .iter()
        .map(|(a, b, _)| Span {
            x: (*a, b.max(a + 1e-3)),
            y: None,
            rgb: (214, 39, 40),
            alpha: 0.25,
            label: "limit breached".into(),
            widens: true,
        })
        .collect();
    let mut figs = vec![
        angles(trace, &traces, decor, range),
        pressures(trace, &traces, decor, range),
        forces(trace, &traces, range),
        torques(trace, &traces, decor, range),
    ];
    if let Some(o) = other {
        figs.extend(differences(trace, o, range));
    }
    figs.retain(|f| !f.series.is_empty());
    for f in &mut figs {
        f.spans.splice(0..0, shade.iter().cloned());
        f.spans.extend(breaches.iter().cloned());
        f.marks = marks.clone();
    }
    if let Some(v) = valves(trace, time, range) {
        let mut v = v;
        v.marks = marks;
        figs.push(v);
    }
    if figs.is_empty() {
        return Err(format!(
            "{}: no column to plot (expected theta_<dof>_deg, p_<muscle>_bar_abs, force_<muscle>_n, torque_<dof>_n_m or valve_<muscle>_state)",
            trace.label
        ));
    }
    Ok(figs)
}

/// The events' markers, numbered in order; events closer than 1 % of the time range share one
/// marker (labelled `first–last`), so that their numbers stay legible.
fn marks(events: &[(f64, String)], range: (f64, f64)) -> Vec<Mark> {
    let close = 0.01 * (range.1 - range.0);
    let mut out: Vec<(f64, usize, usize)> = Vec::new();
    for (i, (t, _)) in events.iter().enumerate() {
        match out.last_mut() {
            Some(last) if (t - last.0).abs() < close => last.2 = i + 1,
            _ => out.push((*t, i + 1, i + 1)),
        }
    }
    out.into_iter()
        .map(|(x, a, b)| Mark {
            x,
            label: if a == b {
                a.to_string()
            } else {
                format!("{a}–{b}")
            },
        })
        .collect()
}

/// Joint angles, with the permitted ranges as bands and the planned trajectory.
fn angles(trace: &Trace, traces: &[&Trace], decor: &Decor, range: (f64, f64)) -> Figure {
    let mut f = panel(
        "angles",
        format!("{}: joint angles", trace.label),
        "joint angle (deg)",
        range,
    );
    let dofs = trace.dofs();
    add_columns(&mut f, traces, &dofs, |d| format!("theta_{d}_deg"));
    for (dof, lo, hi) in &decor.ranges {
        let i = dofs.iter().position(|d| d == dof).unwrap_or(0);
        f.spans.push(Span {
            x: range,
            y: Some((*lo, *hi)),
            rgb: crate::rgb(i),
            alpha: 0.08,
            label: format!("{dof}: permitted range {lo:.0} to {hi:.0} deg"),
            widens: false,
        });
    }
    for p in &decor.planned {
        f.series.push(Series {
            label: p.label.clone(),
            points: p.points.clone(),
            style: Style::Dashed,
            color: p.color,
        });
    }
    for b in &decor.targets {
        f.spans.push(Span {
            x: range,
            y: Some(b.range),
            rgb: b.rgb,
            alpha: 0.22,
            label: b.label.clone(),
            widens: true,
        });
    }
    f
}

/// Muscle pressures and the supply, with the pressure limit.
fn pressures(trace: &Trace, traces: &[&Trace], decor: &Decor, range: (f64, f64)) -> Figure {
    let mut f = panel(
        "pressures",
        format!("{}: muscle pressures", trace.label),
        "pressure (bar abs)",
        range,
    );
    let muscles = trace.muscles();
    add_columns(&mut f, traces, &muscles, |m| format!("p_{m}_bar_abs"));
    let n = muscles.len();
    if let (Ok(time), Some(s)) = (trace.time(), trace.column("supply_bar_abs")) {
        f.series.push(Series {
            label: "supply".into(),
            points: thin(time, s),
            style: Style::ThinLine,
            color: n,
        });
    } else if let Some(s) = decor.supply {
        f.series
            .push(level(format!("supply {s:.2} bar abs"), s, range, n));
    }
    if let Some(p) = decor.pressure_limit {
        f.series.push(level(
            format!("limit {p:.2} bar abs"),
            p,
            range,
            LIMIT_COLOUR,
        ));
    }
    f
}

/// Muscle forces.
fn forces(trace: &Trace, traces: &[&Trace], range: (f64, f64)) -> Figure {
    let mut f = panel(
        "forces",
        format!("{}: muscle forces", trace.label),
        "force (N)",
        range,
    );
    add_columns(&mut f, traces, &trace.muscles(), |m| format!("force_{m}_n"));
    f
}

/// Joint torques, with the torque limit at ±.
fn torques(trace: &Trace, traces: &[&Trace], decor: &Decor, range: (f64, f64)) -> Figure {
    let mut f = panel(
        "torques",
        format!("{}: joint torques", trace.label),
        "torque (N·m)",
        range,
    );
    let dofs = trace.dofs();
    add_columns(&mut f, traces, &dofs, |d| format!("torque_{d}_n_m"));
    if let (Some(l), false) = (decor.torque_limit, f.series.is_empty()) {
        f.series
            .push(level(format!("limit ±{l:.2} N·m"), l, range, LIMIT_COLOUR));
        f.series.push(level(String::new(), -l, range, LIMIT_COLOUR));
    }
    f
}

/// The differences A − B of the angles and the pressures, on A's times.
fn differences(a: &Trace, b: &Trace, range: (f64, f64)) -> Vec<Figure> {
    let Ok(time) = a.time() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (name, title, unit, names, col) in [
        (
            "angle-difference",
            "joint angle, A − B",
            "angle difference (deg)",
            a.dofs(),
            "theta_{}_deg",
        ),
        (
            "pressure-difference",
            "muscle pressure, A − B",
            "pressure difference (bar)",
            a.muscles(),
            "p_{}_bar_abs",
        ),
    ] {
        let mut f = panel(
            name,
            format!("{} against {}: {title}", a.label, b.label),
            unit,
            range,
        );
        for (i, x) in names.iter().enumerate() {
            let column = col.replace("{}", x);
            let (Some(va), Some(_)) = (a.column(&column), b.column(&column)) else {
                continue;
            };
            let d: Vec<f64> = time
                .iter()
                .zip(va)
                .map(|(&t, &v)| v - b.at(&column, t))
                .collect();
            f.series.push(Series {
                label: x.clone(),
                points: thin(time, &d),
                style: Style::Line,
                color: i,
            });
        }
        out.push(f);
    }
    out
}

/// The valve states as a band chart (one row per muscle, the supply's state below when the
/// trace has it).
fn valves(trace: &Trace, time: &[f64], range: (f64, f64)) -> Option<Figure> {
    let mut rows: Vec<(String, Vec<Run>)> = trace
        .muscles()
        .into_iter()
        .filter_map(|m| {
            let v = trace.column(&format!("valve_{m}_state"))?;
            Some((m, runs(time, v)))
        })
        .collect();
    if rows.is_empty() {
        return None;
    }
    let mut f = panel(
        "valves",
        format!("{}: valve states", trace.label),
        "valve",
        range,
    );
    let shut = trace.column("shut_off").map(|v| runs(time, v));
    // the first row is drawn at the top
    rows.reverse();
    if let Some(s) = &shut {
        f.categories.push("supply".into());
        for &(a, b, v) in s {
            let (rgb, label) = if v > 0.5 {
                ((214, 39, 40), "supply shut off")
            } else {
                ((23, 190, 207), "supply open")
            };
            f.spans.push(span_row(a, b, 0, rgb, label));
        }
    }
    let base = f.categories.len();
    for (k, (name, r)) in rows.iter().enumerate() {
        f.categories.push(name.clone());
        for &(a, b, v) in r {
            let (rgb, label) = valve_style(v);
            f.spans.push(span_row(a, b, base + k, rgb, label));
        }
    }
    Some(f)
}

/// A span over category row `row` of a band chart.
fn span_row(a: f64, b: f64, row: usize, rgb: (u8, u8, u8), label: &str) -> Span {
    Span {
        x: (a, b),
        y: Some((row as f64 + 0.12, row as f64 + 0.88)),
        rgb,
        alpha: 0.85,
        label: label.into(),
        widens: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace() -> Trace {
        let t: Vec<f64> = (0..101).map(|i| i as f64 * 0.01).collect();
        let th: Vec<f64> = t.iter().map(|t| -10.0 * t).collect();
        let p: Vec<f64> = t.iter().map(|t| 6.0 - 3.0 * t).collect();
        let v: Vec<f64> = t
            .iter()
            .map(|&t| if t < 0.5 { 0.0 } else { -1.0 })
            .collect();
        Trace {
            label: "t.csv".into(),
            names: [
                "time_s",
                "theta_fe_deg",
                "p_fe_ext_bar_abs",
                "valve_fe_ext_state",
            ]
            .map(String::from)
            .to_vec(),
            columns: vec![t, th, p, v],
        }
    }

    #[test]
    fn the_panels_follow_the_columns_and_the_valve_runs_are_the_states() {
        let figs = trace_figures(&trace(), None, &Decor::default()).unwrap();
        let names: Vec<&str> = figs.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["angles", "pressures", "valves"]);
        let v = &figs[2];
        let states: Vec<&str> = v
            .spans
            .iter()
            .filter(|s| s.y.is_some())
            .map(|s| s.label.as_str())
            .collect();
        assert_eq!(states, ["block", "exhaust"]);
        let exhaust = v.spans.iter().find(|s| s.label == "exhaust").unwrap();
        assert!((exhaust.x.0 - 0.5).abs() < 1e-12 && (exhaust.x.1 - 1.0).abs() < 1e-12);
        // the two valve segments: the second is shaded on the angle panel
        let shaded: Vec<_> = figs[0].spans.iter().map(|s| s.x).collect();
        assert_eq!(shaded, [(0.5, 1.0)]);
        for f in &figs {
            let svg = f.to_svg().unwrap();
            f.check_legend_clear(&svg).unwrap();
        }
    }

    #[test]
    fn a_compared_trace_gives_its_difference() {
        let a = trace();
        let mut b = trace();
        b.label = "b.csv".into();
        b.columns[1].iter_mut().for_each(|v| *v += 1.0);
        let figs = trace_figures(&a, Some(&b), &Decor::default()).unwrap();
        let d = figs.iter().find(|f| f.name == "angle-difference").unwrap();
        assert!(d.series[0].points.iter().all(|p| (p.1 + 1.0).abs() < 1e-9));
        let angles = figs.iter().find(|f| f.name == "angles").unwrap();
        assert_eq!(angles.series.len(), 2);
        assert_eq!(angles.series[1].label, "fe (B)");
    }

    #[test]
    fn a_trace_with_more_muscles_than_a_figure_keeps_apart_is_refused() {
        let mut t = trace();
        for i in 0..MAX_MUSCLES {
            t.names.push(format!("p_m{i}_bar_abs"));
            t.columns.push(vec![1.0; 101]);
        }
        let e = trace_figures(&t, None, &Decor::default()).unwrap_err();
        assert!(e.contains("17 muscles") && e.contains("at most"), "{e}");
    }

    #[test]
    fn thinning_keeps_the_peaks() {
        let t: Vec<f64> = (0..100_000).map(|i| i as f64).collect();
        let mut y = vec![0.0; t.len()];
        y[54_321] = 7.0;
        y[12_345] = -3.0;
        let p = thin(&t, &y);
        assert!(p.len() <= MAX_POINTS + 3, "{}", p.len());
        assert!(p.contains(&(54_321.0, 7.0)) && p.contains(&(12_345.0, -3.0)));
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0));
    }
}
