//! A whole reproduction: the experiments' readings turned into the paper's rows
//! ([`crate::rows`]) and the figures of Sect. 7, each with the paper's values marked (a cross
//! with its tolerance band) beside pamexo's curves.

use crate::experiments::{col, Measurements, Setup, TIMINGS};
use crate::paper::{PaperResult, PaperResults};
use crate::rows;
use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
use pamexo_ident::{fit, FitOptions, Law};
use pamexo_report::{Figure, Series, Style};
use std::collections::BTreeMap;

/// All results of one reproduction run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outcome {
    /// pamexo's value of each paper row, by id, in the order of the row's inputs.
    pub values: BTreeMap<String, Vec<f64>>,
    /// Trend verdicts: id -> (holds, what was measured).
    pub trends: BTreeMap<String, (bool, String)>,
    /// The figures, in paper order.
    pub figures: Vec<Figure>,
    /// Every setting that differs between experiments (device knobs), for the report.
    pub settings: Vec<String>,
    /// Further sections of the report: (title, lines).
    pub sections: Vec<(String, Vec<String>)>,
    /// The largest |torque| of each experiment over its whole run, N·m, by experiment.
    pub torques: Vec<(String, f64)>,
}

impl Outcome {
    /// The rows and trends of `paper` computed from `m` (no figures).
    pub fn rows(paper: &PaperResults, m: &Measurements) -> Self {
        let mut out = Outcome::default();
        for r in &paper.result {
            if r.is_trend() {
                if let Some(v) = rows::trend(&r.id, m) {
                    out.trends.insert(r.id.clone(), v);
                }
            } else if let Some(v) = rows::value(&r.id, m) {
                out.values.insert(r.id.clone(), v);
            }
        }
        out.torques = m
            .largest_torques()
            .into_iter()
            .map(|(e, t)| (e.to_string(), t))
            .collect();
        out
    }
}

/// Runs every experiment of `setup` and compares with `paper`, with every figure.
pub fn run_all(setup: &Setup, paper: &PaperResults) -> Result<Outcome, String> {
    run_measured(setup, paper).map(|(out, _)| out)
}

/// [`run_all`], and the measurements it read (with their traces), for further computations.
pub fn run_measured(
    setup: &Setup,
    paper: &PaperResults,
) -> Result<(Outcome, Measurements), String> {
    let m = Measurements::run(setup, true)?;
    let mut out = Outcome::rows(paper, &m);
    out.figures = figures(&m, paper)?;
    // Fig. 16 first, as in the paper
    out.figures
        .insert(0, identification_figure(&mut out.settings)?);
    out.settings.extend(settings(setup, &m));
    Ok((out, m))
}

fn settings(setup: &Setup, m: &Measurements) -> Vec<String> {
    let mut s = vec![format!(
        "mode 1: the file's [valves] openings and schedule.hold_time_s = {} s",
        setup.hold_time()
    )];
    for r in m.mode2.iter().flatten() {
        s.push(format!(
            "mode 2 at {} Hz: openings {:.4} mm² (charge), {:.4} mm² (discharge)",
            r.frequency, r.openings.0, r.openings.1
        ));
    }
    s.push(
        "Fig. 21 sweep: supply pressure = P_init = 2, 3, ..., 8 bar abs (the regulator is a knob)"
            .into(),
    );
    for r in &m.eq11 {
        s.push(format!(
            "Eq. (11) vs (8), t_a = {} s: hold {} s{}",
            r.ta,
            r.hold,
            if r.settled {
                " (both plants settled, |omega| < 0.1 deg/s)"
            } else {
                " (NOT settled at the longest hold)"
            }
        ));
    }
    s.push(format!(
        "controller: PD + acceleration feedforward, pole placement at -{} rad/s (double), {}",
        setup.control_bandwidth,
        crate::experiments::source_label(setup.control_source)
    ));
    for (label, a, b) in m.control.iter().flat_map(|c| &c.others) {
        s.push(format!(
            "for comparison, the same controller with {label}: largest error {a:.3} degree (Eq. 8), {b:.3} degree (Eq. 11)"
        ));
    }
    s
}

fn line(label: impl Into<String>, xs: &[f64], ys: &[f64], color: usize) -> Series {
    Series {
        label: label.into(),
        points: xs.iter().copied().zip(ys.iter().copied()).collect(),
        style: Style::Line,
        color,
    }
}

fn markers(label: &str, points: Vec<(f64, f64)>, color: usize) -> Series {
    Series {
        label: label.into(),
        points,
        style: Style::Markers,
        color,
    }
}

fn figure(name: &str, title: &str, x: &str, y: &str, series: Vec<Series>) -> Figure {
    Figure {
        name: name.into(),
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        series,
        ..Default::default()
    }
}

/// The paper's value `value` of `row` at `x`, as a cross with its tolerance band, in the
/// colour of the series it belongs to.
fn paper_mark(row: &PaperResult, x: f64, value: f64, label: bool, color: usize) -> Series {
    let (lo, hi) = match row.tolerance(value) {
        Some(t) => (value - t, value + t),
        None => (value / 1.5, value * 1.5),
    };
    Series {
        label: if label {
            "paper (bar: tolerance)".into()
        } else {
            String::new()
        },
        points: vec![(x, value)],
        style: Style::Band { lo, hi },
        color,
    }
}

/// A paper value of row `id` that has no x of its own (a largest over all runs): a dashed line
/// at the value across `x`, in the colour of its series, labelled with the value, over its
/// tolerance band.
fn paper_level(
    fig: &mut Figure,
    paper: &PaperResults,
    id: &str,
    x: (f64, f64),
    color: usize,
    what: &str,
) {
    let Some(row) = paper.result.iter().find(|r| r.id == id) else {
        return;
    };
    let Some(&value) = row.values.first() else {
        return;
    };
    let unit = row.unit.as_deref().unwrap_or("");
    fig.series.push(Series {
        label: format!("paper, {what}: {value} {unit}"),
        points: vec![(x.0, value), (x.1, value)],
        style: Style::Dashed,
        color,
    });
    if let Some(t) = row.tolerance(value) {
        fig.spans.push(pamexo_report::Span {
            x,
            y: Some((value - t, value + t)),
            rgb: pamexo_report::rgb(color),
            alpha: 0.12,
            label: String::new(),
            widens: true,
        });
    }
}

/// Marks of row `id` at the given x positions (one per paper value, value i in the colour of
/// series i), the first labelled.
fn marks(paper: &PaperResults, id: &str, xs: &[f64], first_label: bool) -> Vec<Series> {
    let Some(row) = paper.result.iter().find(|r| r.id == id) else {
        return Vec::new();
    };
    row.values
        .iter()
        .zip(xs)
        .enumerate()
        .map(|(i, (&v, &x))| paper_mark(row, x, v, first_label && i == 0, i))
        .collect()
}

fn figures(m: &Measurements, paper: &PaperResults) -> Result<Vec<Figure>, String> {
    let mut out = mode1_figures(m, paper)?;
    out.extend(p_init_figure(m));
    out.extend(eq11_figures(m, paper));
    out.extend(mode2_figures(m, paper)?);
    out.extend(control_figures(m, paper));
    Ok(out)
}

fn mode1_figures(m: &Measurements, paper: &PaperResults) -> Result<Vec<Figure>, String> {
    let (mut a, mut b, mut c, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (k, r) in m.mode1.iter().enumerate() {
        let cols = r.columns.as_ref().ok_or("mode-1 traces were not kept")?;
        let t = col(cols, "time_s")?;
        let label = format!("t_a = {} s", r.ta);
        a.push(line(&label, t, col(cols, "p_fe_ext_bar_abs")?, k));
        b.push(line(&label, t, col(cols, "p_fe_flex_bar_abs")?, k));
        c.push(line(&label, t, col(cols, "theta_fe_deg")?, k));
        d.push(line(&label, t, col(cols, "theta_ru_deg")?, k));
    }
    let hold = m.mode1.first().map_or(1.0, |r| r.hold);
    let t_dis: Vec<f64> = TIMINGS.to_vec();
    let t_chg: Vec<f64> = TIMINGS.iter().map(|ta| 2.0 * ta + hold).collect();
    a.extend(marks(paper, "mode1.active.p_end_discharge", &t_dis, true));
    a.extend(marks(paper, "mode1.active.p_end_charge", &t_chg, false));
    b.extend(marks(paper, "mode1.blocked.p_min", &t_dis, true));
    b.extend(marks(paper, "mode1.blocked.p_end_charge", &t_chg, false));
    c.extend(marks(paper, "mode1.fe.angle_end_discharge", &t_dis, true));
    d.extend(marks(paper, "mode1.ru.angle_end_discharge", &t_dis, true));
    let fig19 = fig19_series(m, paper);
    let fig20 = vec![
        markers(
            "flexion/extension",
            m.mode1
                .iter()
                .map(|r| (r.ta, r.fe.max_force_difference))
                .collect(),
            0,
        ),
        markers(
            "radial/ulnar",
            m.mode1
                .iter()
                .map(|r| (r.ta, r.ru.max_force_difference))
                .collect(),
            1,
        ),
    ];
    let t = "time (s)";
    let mut f20 = figure("fig20", "Fig. 20: largest force difference |F1 - F2| per actuation time (paper: largest over all t_a)", "actuation time t_a (s)", "force difference (N)", fig20);
    let span = (TIMINGS[TIMINGS.len() - 1], TIMINGS[0]);
    paper_level(
        &mut f20,
        paper,
        "mode1.fe.max_force_difference",
        span,
        0,
        "fe, largest over all t_a",
    );
    paper_level(
        &mut f20,
        paper,
        "mode1.ru.max_force_difference",
        span,
        1,
        "ru, largest over all t_a",
    );
    Ok(vec![
        figure("fig17a", "Fig. 17-a: active (upper) muscle pressure, mode 1", t, "pressure (bar abs)", a),
        figure("fig17b", "Fig. 17-b: blocked (lower) muscle pressure, mode 1", t, "pressure (bar abs)", b),
        figure("fig17c", "Fig. 17-c: flexion/extension angle, mode 1, Eq. (8)", t, "theta_fe (deg)", c),
        figure("fig18", "Fig. 18: radial/ulnar angle, mode 1, Eq. (8)", t, "theta_ru (deg)", d),
        figure("fig19", "Fig. 19: pressure change of the active and the blocked muscle while discharging and charging", "actuation time t_a (s)", "pressure change (bar)", fig19),
        f20,
    ])
}

/// Fig. 19's series: the pressure change of both muscles while discharging and while
/// charging, per actuation time, with the paper's changes from its Fig. 17 values.
fn fig19_series(m: &Measurements, paper: &PaperResults) -> Vec<Series> {
    let p0 = paper.common.p_init_bar_abs;
    type Change = fn(&crate::experiments::PairReadings, f64) -> f64;
    let kinds: [(&str, f64, Change); 4] = [
        ("active, discharging", -0.03, |f, p0| {
            p0 - f.active_end_discharge
        }),
        ("active, charging", -0.01, |f, _| {
            f.active_end_charge - f.active_end_discharge
        }),
        ("blocked, discharging", 0.01, |f, p0| {
            p0 - f.blocked_end_discharge
        }),
        ("blocked, charging", 0.03, |f, _| {
            f.blocked_end_charge - f.blocked_end_discharge
        }),
    ];
    let mut out: Vec<Series> = kinds
        .iter()
        .enumerate()
        .map(|(k, (label, dx, change))| {
            markers(
                label,
                m.mode1
                    .iter()
                    .map(|r| (r.ta + dx, change(&r.fe, p0)))
                    .collect(),
                k,
            )
        })
        .collect();
    let row = |id: &str| paper.result.iter().find(|r| r.id == id);
    let rows = (
        row("mode1.active.p_end_discharge"),
        row("mode1.active.p_end_charge"),
        row("mode1.blocked.p_min"),
        row("mode1.blocked.p_end_charge"),
    );
    let (Some(ad), Some(ac), Some(bd), Some(bc)) = rows else {
        return out;
    };
    for (i, ta) in TIMINGS.iter().enumerate() {
        let paper_changes = [
            p0 - ad.values[i],
            ac.values[i] - ad.values[i],
            p0 - bd.values[i],
            bc.values[i] - bd.values[i],
        ];
        for (k, v) in paper_changes.into_iter().enumerate() {
            out.push(Series {
                label: if i == 0 && k == 0 {
                    "paper (from Fig. 17-a, -b)".into()
                } else {
                    String::new()
                },
                points: vec![(ta + kinds[k].1, v)],
                style: Style::Band { lo: v, hi: v },
                color: k,
            });
        }
    }
    out
}

fn p_init_figure(m: &Measurements) -> Vec<Figure> {
    vec![figure(
        "fig21",
        "Fig. 21: largest radial/ulnar force difference against P_init, t_a = 1.5 s",
        "initial pressure P_init (bar abs)",
        "force difference (N)",
        {
            let points: Vec<(f64, f64)> = m
                .p_init
                .iter()
                .map(|r| (r.p_init, r.max_force_difference))
                .collect();
            vec![
                Series {
                    label: String::new(),
                    points: points.clone(),
                    style: Style::ThinLine,
                    color: 0,
                },
                markers("pamexo, one run per P_init", points, 0),
            ]
        },
    )]
}

fn eq11_figures(m: &Measurements, paper: &PaperResults) -> Vec<Figure> {
    let series = m
        .eq11
        .iter()
        .enumerate()
        .filter_map(|(k, r)| {
            let (t, th) = r.trace.as_ref()?;
            Some(line(
                format!("t_a = {} s (hold {} s)", r.ta, r.hold),
                t,
                th,
                k,
            ))
        })
        .collect();
    let diff = vec![markers(
        "|Eq. (11) - Eq. (8)|, after discharge and after charge",
        m.eq11
            .iter()
            .flat_map(|r| {
                [
                    (r.ta - 0.02, (r.eq11.0 - r.eq8.0).abs()),
                    (r.ta + 0.02, (r.eq11.1 - r.eq8.1).abs()),
                ]
            })
            .collect(),
        0,
    )];
    let mut f23 = figure(
        "fig23",
        "Fig. 23: difference of the settled angles, Eq. (11) against Eq. (8) (paper: the largest)",
        "actuation time t_a (s)",
        "|difference| (deg)",
        diff,
    );
    let span = m
        .eq11
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.ta), b.max(r.ta))
        });
    if span.0.is_finite() {
        paper_level(
            &mut f23,
            paper,
            "mode1.fe.eq11_vs_eq8_max_steady_state_error",
            span,
            0,
            "the largest",
        );
    }
    vec![
        figure(
            "fig22",
            "Fig. 22: flexion/extension angle with the wrist, Eq. (11)",
            "time (s)",
            "theta_fe (deg)",
            series,
        ),
        f23,
    ]
}

fn mode2_figures(m: &Measurements, paper: &PaperResults) -> Result<Vec<Figure>, String> {
    let mut out = Vec::new();
    let row = |id: &str| paper.result.iter().find(|r| r.id == id);
    for (k, r) in m.mode2.iter().enumerate() {
        let Some(r) = r else { continue };
        let cols = r.columns.as_ref().ok_or("mode-2 traces were not kept")?;
        let fig = 24 + k;
        let f = r.frequency;
        let t = col(cols, "time_s")?;
        let mid = 0.5 * (r.last_period.0 + r.last_period.1);
        let mut a = vec![
            line(
                "upper (first charged)",
                t,
                col(cols, "p_fe_ext_bar_abs")?,
                0,
            ),
            line("lower", t, col(cols, "p_fe_flex_bar_abs")?, 1),
        ];
        let mut b = vec![line("pamexo", t, col(cols, "theta_fe_deg")?, 0)];
        let mut c = vec![line("pamexo", t, col(cols, "force_difference_fe_n")?, 0)];
        if let Some(p) = row("mode2.max_pressure") {
            a.push(paper_mark(p, mid, p.values[k], true, 0));
        }
        if let Some(p) = row("mode2.fe.angle_amplitude") {
            b.push(paper_mark(p, mid, p.values[k], true, 0));
            b.push(paper_mark(p, mid, -p.values[k], false, 0));
        }
        if let Some(p) = row("mode2.fe.max_force_difference") {
            c.push(paper_mark(p, mid, p.values[k], true, 0));
        }
        if k == 0 {
            if let Some(p) = row("mode2.fe.min_force_difference_at_limits_0p5hz") {
                c.push(paper_mark(p, r.last_period.1 - 0.25, p.values[0], false, 0));
            }
        }
        let title =
            |what: &str| format!("Fig. {fig}-{what}, mode 2, {f} Hz (paper: the last full period)");
        out.push(figure(
            &format!("fig{fig}a"),
            &title("a: muscle pressures"),
            "time (s)",
            "pressure (bar abs)",
            a,
        ));
        out.push(figure(
            &format!("fig{fig}b"),
            &title("b: flexion/extension angle"),
            "time (s)",
            "theta_fe (deg)",
            b,
        ));
        out.push(figure(
            &format!("fig{fig}c"),
            &title("c: force difference F1 - F2"),
            "time (s)",
            "force difference (N)",
            c,
        ));
    }
    Ok(out)
}

fn control_figures(m: &Measurements, paper: &PaperResults) -> Vec<Figure> {
    let Some([a, b]) = m.control.as_ref().and_then(|c| c.samples.as_ref()) else {
        return Vec::new();
    };
    let mut series = Vec::new();
    let mut errors = Vec::new();
    for (k, (samples, name)) in [(a, "Eq. (8)"), (b, "Eq. (11)")].into_iter().enumerate() {
        let t: Vec<f64> = samples.iter().map(|s| s.time).collect();
        let th: Vec<f64> = samples.iter().map(|s| s.angle.to_degrees()).collect();
        let e: Vec<f64> = samples
            .iter()
            .map(|s| (s.reference - s.angle).to_degrees())
            .collect();
        if k == 0 {
            let r: Vec<f64> = samples.iter().map(|s| s.reference.to_degrees()).collect();
            series.push(Series {
                label: "reference".into(),
                points: t.iter().copied().zip(r).collect(),
                style: Style::ThinLine,
                color: 7,
            });
        }
        series.push(line(name, &t, &th, k));
        errors.push(line(name, &t, &e, k));
    }
    let end = a.last().map_or(1.0, |s| s.time);
    let mut f27e = figure(
        "fig27-error",
        "Fig. 27: tracking error (paper: its largest, dashed)",
        "time (s)",
        "theta_d - theta (deg)",
        errors,
    );
    paper_level(
        &mut f27e,
        paper,
        "control.max_error_eq8",
        (0.0, end),
        0,
        "largest, Eq. (8)",
    );
    paper_level(
        &mut f27e,
        paper,
        "control.max_error_eq11",
        (0.0, end),
        1,
        "largest, Eq. (11)",
    );
    vec![
        figure(
            "fig27",
            "Fig. 27: tracking 10 degrees in 2 s, PD + acceleration feedforward",
            "time (s)",
            "theta_fe (deg)",
            series,
        ),
        f27e,
    ]
}

fn identification_figure(settings: &mut Vec<String>) -> Result<Figure, String> {
    let map = ForceMap::parse(BUILTIN_CSV, "dmsp-10-250-force-map.csv", None)
        .map_err(|e| e.to_string())?;
    let r = fit(&map, Law::Sarosi, &FitOptions::default()).map_err(|e| e.to_string())?;
    settings.push(format!(
        "Fig. 16 from the shipped DMSP-10-250 map (the paper's data are not published): R² = {:.5}",
        r.r2
    ));
    let mut f = crate::figures::fit_figure(&map, &r, "fig16");
    f.title = format!("Fig. 16: the force law, {}", f.title);
    Ok(f)
}
