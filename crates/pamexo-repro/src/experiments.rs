//! The experiments of the paper's Sect. 7, each run from the `wrist-paper` preset (or a text
//! derived from it, e.g. calibrated), with one physical parameter set for all of them. Only the
//! knobs of the real device differ between experiments: the openings of the flow-control valves
//! (`Setup::mode2_overrides`), the supply pressure (the P_init sweep) and the hold time.

use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
use pamexo_ident::{fit, FitOptions, Law};
use pamexo_report::{Figure, Series, Style};
use pamexo_scenario::{parse, presets, set_value, Scenario};
use pamexo_sim::control::{track, Controller, MinimumJerk, PressureSource, TrackingSample};
use pamexo_sim::{simulate, Column};
use std::collections::BTreeMap;

/// What the experiments are run from.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Scenario text of the wrist-paper preset (possibly calibrated).
    pub base: String,
    /// Key overrides applied to the mode-2 experiments only (valve openings).
    pub mode2_overrides: Vec<(String, f64)>,
    /// Closed-loop bandwidth of the controller's pole placement, rad/s.
    pub control_bandwidth: f64,
    /// Pressure source of the controller.
    pub control_source: PressureSource,
}

impl Setup {
    /// The shipped settings: the preset as shipped, the mode-2 variants' valve openings (the
    /// same as the presets'), and the controller of docs/reproduction.md.
    pub fn shipped() -> Self {
        Setup {
            base: presets::base().to_string(),
            mode2_overrides: vec![
                (
                    "valves.charge_effective_area_mm2".into(),
                    presets::MODE2_CHARGE_MM2,
                ),
                (
                    "valves.discharge_effective_area_mm2".into(),
                    presets::MODE2_DISCHARGE_MM2,
                ),
            ],
            control_bandwidth: CONTROL_BANDWIDTH,
            control_source: PressureSource::Lag { tau: CONTROL_LAG },
        }
    }

    /// The scenario of preset variant `variant` under this setup.
    pub fn scenario(&self, variant: &str) -> Result<Scenario, String> {
        let mut text = presets::apply_variant(&self.base, variant)
            .ok_or_else(|| format!("no preset variant {variant}"))?;
        if variant.contains("mode2") {
            for (k, v) in &self.mode2_overrides {
                text = set_value(&text, k, *v, None)?;
            }
        }
        parse(&text, variant).map_err(|e| e.to_string())
    }

    /// The mode-1 scenario at actuation time `ta` (s), optionally with Eq. (11) on fe.
    fn mode1(&self, ta: f64, eq11: bool) -> Result<Scenario, String> {
        let mut text = self.base.clone();
        if eq11 {
            text = presets::apply_variant(&text, "wrist-paper-eq11").ok_or("no eq11 variant")?;
        }
        text = set_value(&text, "schedule.actuation_time_s", ta, None)?;
        parse(&text, &format!("mode 1, t_a = {ta} s")).map_err(|e| e.to_string())
    }
}

/// Time constant of the controller's first-order pressure source, s (chosen: the response of a
/// fast proportional pressure regulator, 10 ms).
pub const CONTROL_LAG: f64 = 0.01;
/// Closed-loop bandwidth of the controller (rad/s), by the rule w_c = 1 / (2.5 tau): the
/// pressure lag then costs 22 degrees of phase at w_c. A double pole at -40 rad/s.
pub const CONTROL_BANDWIDTH: f64 = 1.0 / (2.5 * CONTROL_LAG);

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
}

fn col<'a>(cols: &'a [Column], name: &str) -> Result<&'a [f64], String> {
    cols.iter()
        .find(|c| c.name == name)
        .map(|c| c.values.as_slice())
        .ok_or_else(|| format!("no column {name}"))
}

/// Row of the output grid at time `t`.
fn row(dt: f64, t: f64, len: usize) -> usize {
    ((t / dt).round() as usize).min(len - 1)
}

fn line(label: impl Into<String>, xs: &[f64], ys: &[f64], color: usize) -> Series {
    Series {
        label: label.into(),
        points: xs.iter().copied().zip(ys.iter().copied()).collect(),
        style: Style::Line,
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
    }
}

/// t_hold of a mode-1 scenario, s.
fn hold_time(s: &Scenario) -> Result<f64, String> {
    match &s.spec.schedule {
        pamexo_scenario::spec::ScheduleSpec::Mode1 { hold_time_s, .. } => Ok(*hold_time_s),
        _ => Err(format!("{} must be a mode-1 schedule", s.name)),
    }
}

fn abs_max(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Runs every experiment.
pub fn run_all(setup: &Setup, progress: &mut dyn FnMut(&str)) -> Result<Outcome, String> {
    let mut out = Outcome::default();
    mode1(setup, &mut out, progress)?;
    p_init_sweep(setup, &mut out, progress)?;
    eq11(setup, &mut out, progress)?;
    mode2(setup, &mut out, progress)?;
    control(setup, &mut out, progress)?;
    identification(&mut out, progress)?;
    Ok(out)
}

const TIMINGS: [f64; 4] = [1.5, 1.0, 0.5, 0.3];

fn mode1(setup: &Setup, out: &mut Outcome, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let ids = [
        "mode1.active.p_end_discharge",
        "mode1.active.p_end_charge",
        "mode1.blocked.p_min",
        "mode1.blocked.p_end_charge",
        "mode1.fe.angle_end_discharge",
        "mode1.ru.angle_end_discharge",
    ];
    let mut vals: Vec<Vec<f64>> = vec![Vec::new(); ids.len()];
    let (mut dfe, mut dru, mut tfe, mut tru) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut fig_a = Vec::new();
    let mut fig_b = Vec::new();
    let mut fig_c = Vec::new();
    let mut fig_18 = Vec::new();
    let mut trend19 = Vec::new();
    for (k, &ta) in TIMINGS.iter().enumerate() {
        progress(&format!("mode 1, t_a = {ta} s"));
        let s = setup.mode1(ta, false)?;
        let sim = &s.simulation;
        let trace = simulate(sim, &s.solver).map_err(|e| e.to_string())?;
        let cols = trace.columns(&sim.model, &sim.schedule);
        let t = col(&cols, "time_s")?;
        let hold = hold_time(&s)?;
        let dt = sim.output_interval;
        let n = t.len();
        let i_dis = row(dt, ta, n);
        let i_chg = row(dt, 2.0 * ta + hold, n);
        let pa = col(&cols, "p_fe_ext_bar_abs")?;
        let pb = col(&cols, "p_fe_flex_bar_abs")?;
        let th_fe = col(&cols, "theta_fe_deg")?;
        let th_ru = col(&cols, "theta_ru_deg")?;
        let p0 = pa[0];
        vals[0].push(pa[i_dis]);
        vals[1].push(pa[i_chg]);
        vals[2].push(pb[i_dis]);
        vals[3].push(pb[i_chg]);
        vals[4].push(th_fe[i_dis]);
        vals[5].push(th_ru[i_dis]);
        dfe.push(abs_max(col(&cols, "force_difference_fe_n")?));
        dru.push(abs_max(col(&cols, "force_difference_ru_n")?));
        tfe.push(abs_max(col(&cols, "torque_fe_n_m")?));
        tru.push(abs_max(col(&cols, "torque_ru_n_m")?));
        let label = format!("t_a = {ta} s");
        fig_a.push(line(&label, t, pa, k));
        fig_b.push(line(&label, t, pb, k));
        fig_c.push(line(&label, t, th_fe, k));
        fig_18.push(line(&label, t, th_ru, k));
        trend19.push((ta, p0 - pa[i_dis], pa[i_chg] - pa[i_dis]));
    }
    for (id, v) in ids.iter().zip(vals) {
        out.values.insert((*id).to_string(), v);
    }
    let (mf, mr) = (
        dfe.iter().cloned().fold(0.0, f64::max),
        dru.iter().cloned().fold(0.0, f64::max),
    );
    out.values
        .insert("mode1.fe.max_force_difference".into(), vec![mf]);
    out.values.insert(
        "mode1.fe.max_torque".into(),
        vec![tfe.iter().cloned().fold(0.0, f64::max)],
    );
    out.values
        .insert("mode1.ru.max_force_difference".into(), vec![mr]);
    out.values.insert(
        "mode1.ru.max_torque".into(),
        vec![tru.iter().cloned().fold(0.0, f64::max)],
    );
    let holds = trend19.iter().all(|(_, d, c)| d > c);
    let detail = trend19
        .iter()
        .map(|(ta, d, c)| format!("t_a {ta} s: discharge {d:.2} bar, charge {c:.2} bar"))
        .collect::<Vec<_>>()
        .join("; ");
    out.trends.insert(
        "mode1.pressure_change_discharge_exceeds_charge".into(),
        (holds, detail),
    );
    out.figures.push(figure(
        "fig17a",
        "Fig. 17-a: active (upper) muscle pressure, mode 1",
        "time (s)",
        "pressure (bar abs)",
        fig_a,
    ));
    out.figures.push(figure(
        "fig17b",
        "Fig. 17-b: blocked (lower) muscle pressure, mode 1",
        "time (s)",
        "pressure (bar abs)",
        fig_b,
    ));
    out.figures.push(figure(
        "fig17c",
        "Fig. 17-c: flexion/extension angle, mode 1, Eq. (8)",
        "time (s)",
        "theta_fe (deg)",
        fig_c,
    ));
    out.figures.push(figure(
        "fig18",
        "Fig. 18: radial/ulnar angle, mode 1, Eq. (8)",
        "time (s)",
        "theta_ru (deg)",
        fig_18,
    ));
    let xs: Vec<f64> = TIMINGS.to_vec();
    out.figures.push(figure(
        "fig19",
        "Fig. 19: pressure change of the active muscle while discharging and charging",
        "actuation time t_a (s)",
        "pressure change (bar)",
        vec![
            Series {
                label: "discharging".into(),
                points: trend19.iter().map(|(t, d, _)| (*t, *d)).collect(),
                style: Style::Markers,
                color: 0,
            },
            Series {
                label: "charging".into(),
                points: trend19.iter().map(|(t, _, c)| (*t, *c)).collect(),
                style: Style::Markers,
                color: 1,
            },
        ],
    ));
    out.figures.push(figure(
        "fig20",
        "Fig. 20: largest force difference |F1 - F2| per actuation time",
        "actuation time t_a (s)",
        "force difference (N)",
        vec![
            Series {
                label: "flexion/extension".into(),
                points: xs.iter().copied().zip(dfe).collect(),
                style: Style::Markers,
                color: 0,
            },
            Series {
                label: "radial/ulnar".into(),
                points: xs.iter().copied().zip(dru).collect(),
                style: Style::Markers,
                color: 1,
            },
        ],
    ));
    Ok(())
}

fn p_init_sweep(
    setup: &Setup,
    out: &mut Outcome,
    progress: &mut dyn FnMut(&str),
) -> Result<(), String> {
    let mut pts = Vec::new();
    let mut angle = Vec::new();
    for p in [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0] {
        progress(&format!("P_init sweep, {p} bar"));
        let mut text = set_value(&setup.base, "initial.pressure_bar_abs", p, None)?;
        text = set_value(&text, "environment.supply_bar_abs", p, None)?;
        text = set_value(&text, "schedule.actuation_time_s", 1.5, None)?;
        let s = parse(&text, &format!("P_init = {p} bar")).map_err(|e| e.to_string())?;
        let trace = simulate(&s.simulation, &s.solver).map_err(|e| e.to_string())?;
        let cols = trace.columns(&s.simulation.model, &s.simulation.schedule);
        pts.push((p, abs_max(col(&cols, "force_difference_ru_n")?)));
        angle.push((p, abs_max(col(&cols, "theta_ru_deg")?)));
    }
    out.settings.push(
        "Fig. 21 sweep: supply pressure = P_init = 2, 3, ..., 8 bar abs (the regulator is a knob)"
            .into(),
    );
    let rising =
        pts.windows(2).all(|w| w[1].1 > w[0].1) && angle.windows(2).all(|w| w[1].1 > w[0].1);
    let detail = pts
        .iter()
        .zip(&angle)
        .map(|((p, f), (_, a))| format!("{p} bar: {f:.2} N, {a:.2} deg"))
        .collect::<Vec<_>>()
        .join("; ");
    out.trends.insert(
        "mode1.ru.max_force_difference_rises_with_p_init".into(),
        (rising, detail),
    );
    out.figures.push(figure(
        "fig21",
        "Fig. 21: largest radial/ulnar force difference against P_init, t_a = 1.5 s",
        "initial pressure P_init (bar abs)",
        "force difference (N)",
        vec![Series {
            label: "pamexo".into(),
            points: pts,
            style: Style::Line,
            color: 0,
        }],
    ));
    Ok(())
}

fn eq11(setup: &Setup, out: &mut Outcome, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let mut series = Vec::new();
    let mut steady = Vec::new();
    let mut worst: f64 = 0.0;
    for (k, &ta) in TIMINGS.iter().enumerate() {
        progress(&format!("Eq. (11), t_a = {ta} s"));
        let mut pair = Vec::new();
        for eq11 in [false, true] {
            let s = setup.mode1(ta, eq11)?;
            let sim = &s.simulation;
            let trace = simulate(sim, &s.solver).map_err(|e| e.to_string())?;
            let cols = trace.columns(&sim.model, &sim.schedule);
            let t = col(&cols, "time_s")?;
            let th = col(&cols, "theta_fe_deg")?;
            let hold = hold_time(&s)?;
            // steady states: at the end of the hold (after discharge) and at the end (after charge)
            let a = th[row(sim.output_interval, ta + hold, th.len())];
            let b = th[th.len() - 1];
            pair.push((a, b));
            if eq11 {
                series.push(line(format!("t_a = {ta} s"), t, th, k));
            }
        }
        let d = (pair[1].0 - pair[0].0)
            .abs()
            .max((pair[1].1 - pair[0].1).abs());
        worst = worst.max(d);
        steady.push((ta, pair));
    }
    out.values.insert(
        "mode1.fe.eq11_vs_eq8_max_steady_state_error".into(),
        vec![worst],
    );
    out.figures.push(figure(
        "fig22",
        "Fig. 22: flexion/extension angle with the wrist, Eq. (11)",
        "time (s)",
        "theta_fe (deg)",
        series,
    ));
    out.figures.push(figure(
        "fig23",
        "Fig. 23: steady-state angles, Eq. (8) and Eq. (11)",
        "actuation time t_a (s)",
        "steady-state theta_fe (deg)",
        vec![
            Series {
                label: "Eq. (8), after discharge".into(),
                points: steady.iter().map(|(t, p)| (*t, p[0].0)).collect(),
                style: Style::Markers,
                color: 0,
            },
            Series {
                label: "Eq. (11), after discharge".into(),
                points: steady.iter().map(|(t, p)| (*t, p[1].0)).collect(),
                style: Style::Markers,
                color: 1,
            },
            Series {
                label: "Eq. (8), after charge".into(),
                points: steady.iter().map(|(t, p)| (*t, p[0].1)).collect(),
                style: Style::Markers,
                color: 2,
            },
            Series {
                label: "Eq. (11), after charge".into(),
                points: steady.iter().map(|(t, p)| (*t, p[1].1)).collect(),
                style: Style::Markers,
                color: 3,
            },
        ],
    ));
    Ok(())
}

fn mode2(setup: &Setup, out: &mut Outcome, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let (mut amp, mut pmax, mut dmax) = (Vec::new(), Vec::new(), Vec::new());
    let mut max_torque: f64 = 0.0;
    let mut at_limits = f64::NAN;
    for (fig, variant, f) in [
        ("fig24", "wrist-paper-mode2-0.5hz", 0.5),
        ("fig25", "wrist-paper-mode2-5hz", 5.0),
        ("fig26", "wrist-paper-mode2-15hz", 15.0),
    ] {
        progress(&format!("mode 2, {f} Hz"));
        let s = setup.scenario(variant)?;
        let sim = &s.simulation;
        let trace = simulate(sim, &s.solver).map_err(|e| e.to_string())?;
        let cols = trace.columns(&sim.model, &sim.schedule);
        let t = col(&cols, "time_s")?;
        let th = col(&cols, "theta_fe_deg")?;
        let p1 = col(&cols, "p_fe_ext_bar_abs")?;
        let p2 = col(&cols, "p_fe_flex_bar_abs")?;
        let df = col(&cols, "force_difference_fe_n")?;
        let cycles = match &s.spec.schedule {
            pamexo_scenario::spec::ScheduleSpec::Mode2 { cycles, .. } => *cycles as f64,
            _ => return Err(format!("{variant} must be a mode-2 schedule")),
        };
        // "once oscillating": the last full period before the valves block
        let t_end = cycles / f;
        let (i0, i1) = (
            row(sim.output_interval, t_end - 1.0 / f, t.len()),
            row(sim.output_interval, t_end, t.len()),
        );
        let w = &th[i0..i1];
        let hi = w.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lo = w.iter().cloned().fold(f64::INFINITY, f64::min);
        amp.push(0.5 * (hi - lo));
        pmax.push(
            p1[i0..i1]
                .iter()
                .chain(&p2[i0..i1])
                .cloned()
                .fold(0.0, f64::max),
        );
        dmax.push(abs_max(&df[..i1]));
        max_torque = max_torque.max(abs_max(col(&cols, "torque_fe_n_m")?));
        if f == 0.5 {
            // both muscles at their limits: just before the last switch of the run
            at_limits = df[row(sim.output_interval, t_end - 0.002, t.len())].abs();
        }
        out.figures.push(figure(
            &format!("{fig}a"),
            &format!("Fig. {}-a: muscle pressures, mode 2, {f} Hz", &fig[3..]),
            "time (s)",
            "pressure (bar abs)",
            vec![
                line("upper (first charged)", t, p1, 0),
                line("lower", t, p2, 1),
            ],
        ));
        out.figures.push(figure(
            &format!("{fig}b"),
            &format!(
                "Fig. {}-b: flexion/extension angle, mode 2, {f} Hz",
                &fig[3..]
            ),
            "time (s)",
            "theta_fe (deg)",
            vec![line("", t, th, 0)],
        ));
        out.figures.push(figure(
            &format!("{fig}c"),
            &format!(
                "Fig. {}-c: force difference F1 - F2, mode 2, {f} Hz",
                &fig[3..]
            ),
            "time (s)",
            "force difference (N)",
            vec![line("", t, df, 0)],
        ));
    }
    out.values.insert("mode2.fe.angle_amplitude".into(), amp);
    out.values.insert("mode2.max_pressure".into(), pmax);
    out.values.insert(
        "mode2.fe.max_force_difference".into(),
        vec![dmax.iter().cloned().fold(0.0, f64::max)],
    );
    out.values.insert(
        "mode2.fe.min_force_difference_at_limits_0p5hz".into(),
        vec![at_limits],
    );
    for (k, v) in &setup.mode2_overrides {
        out.settings.push(format!("mode 2 experiments: {k} = {v}"));
    }
    // torque range: the largest torque (mode 2) inside the permitted 4 N m, of the order of 3
    out.trends.insert(
        "torque_range".into(),
        ((1.0..=4.0).contains(&max_torque), format!("largest torque over the mode-2 runs {max_torque:.2} N m (limit 4 N m; the paper: about 3)")),
    );
    Ok(())
}

fn control(setup: &Setup, out: &mut Outcome, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let reference = MinimumJerk {
        amplitude: 10f64.to_radians(),
        duration: 2.0,
    };
    let mut series = Vec::new();
    let mut errors = Vec::new();
    for (k, (id, eq11)) in [
        ("control.max_error_eq8", false),
        ("control.max_error_eq11", true),
    ]
    .into_iter()
    .enumerate()
    {
        progress(&format!(
            "controller, {}",
            if eq11 { "Eq. (11)" } else { "Eq. (8)" }
        ));
        let samples = tracking(setup, eq11, setup.control_source, reference)?;
        out.values.insert(id.into(), vec![largest_error(&samples)]);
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
        series.push(line(if eq11 { "Eq. (11)" } else { "Eq. (8)" }, &t, &th, k));
        errors.push(line(if eq11 { "Eq. (11)" } else { "Eq. (8)" }, &t, &e, k));
    }
    out.settings.push(format!(
        "controller: PD + acceleration feedforward, pole placement at -{} rad/s (double), {}",
        setup.control_bandwidth,
        source_label(setup.control_source)
    ));
    // the other pressure sources, for comparison (docs/reproduction.md)
    for source in [
        PressureSource::Ideal,
        PressureSource::OnOff {
            band: 5e3,
            period: 1e-3,
        },
    ] {
        let mut errs = Vec::new();
        for eq11 in [false, true] {
            errs.push(largest_error(&tracking(setup, eq11, source, reference)?));
        }
        out.settings.push(format!(
            "for comparison, the same controller with {}: largest error {:.3} degree (Eq. 8), {:.3} degree (Eq. 11)",
            source_label(source),
            errs[0],
            errs[1]
        ));
    }
    out.figures.push(figure(
        "fig27",
        "Fig. 27: tracking 10 degrees in 2 s, PD + acceleration feedforward",
        "time (s)",
        "theta_fe (deg)",
        series,
    ));
    out.figures.push(figure(
        "fig27-error",
        "Fig. 27: tracking error",
        "time (s)",
        "theta_d - theta (deg)",
        errors,
    ));
    Ok(())
}

/// The controller of Fig. 27 on the flexion/extension DOF of the Eq. (8) or Eq. (11) plant,
/// 3 s sampled every 1 ms.
fn tracking(
    setup: &Setup,
    eq11: bool,
    source: PressureSource,
    reference: MinimumJerk,
) -> Result<Vec<TrackingSample>, String> {
    let s = setup.mode1(1.5, eq11)?;
    let m = &s.simulation.model;
    let dof = m.dof_index("fe").ok_or("no fe DOF")?;
    let ag = m.muscle_index("fe_ext").ok_or("no fe_ext")?;
    let an = m.muscle_index("fe_flex").ok_or("no fe_flex")?;
    let j = &m.joints()[dof];
    let c = Controller::pole_placement(
        j.inertia,
        j.damping + j.wrist_damping,
        setup.control_bandwidth,
        source,
    );
    track(m, dof, ag, an, c, reference, 3.0, 1e-3).map_err(|e| e.to_string())
}

/// Largest |theta_d - theta| of a tracking run, degrees.
fn largest_error(samples: &[TrackingSample]) -> f64 {
    samples
        .iter()
        .map(|s| (s.reference - s.angle).abs())
        .fold(0.0, f64::max)
        .to_degrees()
}

fn source_label(source: PressureSource) -> String {
    match source {
        PressureSource::Ideal => "an ideal pressure source".to_string(),
        PressureSource::Lag { tau } => format!("a first-order pressure lag, tau = {} ms", tau * 1e3),
        PressureSource::OnOff { band, period } => format!(
            "the agonist's own on/off valve through the orifice model (hysteresis ±{} mbar, switched every {} ms, the mode-1 openings)",
            band / 100.0,
            period * 1e3
        ),
    }
}

fn identification(out: &mut Outcome, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    progress("identification (Fig. 16)");
    let map = ForceMap::parse(BUILTIN_CSV, "dmsp-10-250-force-map.csv", None)
        .map_err(|e| e.to_string())?;
    let r = fit(&map, Law::Sarosi, &FitOptions::default()).map_err(|e| e.to_string())?;
    out.figures
        .push(crate::figures::fit_figure(&map, &r, "fig16"));
    out.settings.push(format!(
        "Fig. 16 from the shipped DMSP-10-250 map (the paper's data are not published): R² = {:.5}",
        r.r2
    ));
    Ok(())
}
