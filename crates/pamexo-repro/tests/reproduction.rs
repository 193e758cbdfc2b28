//! Tests of the reproduction: the row definitions of paper-results.toml version 2 on known
//! readings, every row computed on the shipped reproduction file, determinism, calibration
//! recovering a known set from its own simulated rows and from a simulated trace, and bad
//! reproduction files.

use pamexo_repro::calibrate::{
    calibrate_paper, calibrate_trace, check_box, paper_residuals, GlobalOptions, Parameter,
    RecordedTrace,
};
use pamexo_repro::experiments::{Eq11Run, Mode1Run, Mode2Run, PInitRun, PairReadings};
use pamexo_repro::report::Comparison;
use pamexo_repro::rows;
use pamexo_repro::{run_all, Measurements, Outcome, PaperResults, Setup};
use pamexo_scenario::{keys, parse, presets, set_value};
use pamexo_sim::simulate;
use std::sync::OnceLock;

fn outcome() -> &'static Outcome {
    static O: OnceLock<Outcome> = OnceLock::new();
    O.get_or_init(|| run_all(&Setup::shipped(), &PaperResults::shipped()).unwrap())
}

fn pair(p: [f64; 4], extreme: f64, df: f64, torque: f64) -> PairReadings {
    PairReadings {
        active_end_discharge: p[0],
        active_end_charge: p[1],
        blocked_end_discharge: p[2],
        blocked_end_charge: p[3],
        angle_extreme: extreme,
        angle_at_ta: 0.5 * extreme,
        max_force_difference: df,
        max_torque: torque,
        p0: 6.0,
    }
}

fn mode2(f: f64, amp: f64, pmax: f64, df: f64, plateau: f64, torque: f64) -> Mode2Run {
    Mode2Run {
        frequency: f,
        openings: (1.0, 1.0),
        amplitude: amp,
        max_pressure: pmax,
        max_force_difference: df,
        plateau_force_difference: plateau,
        max_torque: torque,
        run_max_torque: torque + 0.2,
        last_period: (0.0, 1.0 / f),
        columns: None,
    }
}

/// Readings made up so that every row's definition can be checked by hand.
fn made_up() -> Measurements {
    let p = |a: f64| [1.0 + a, 6.0 - 3.0 * a, 4.3 + a, 5.9 - a];
    Measurements {
        mode1: [1.5, 1.0, 0.5, 0.3]
            .iter()
            .enumerate()
            .map(|(k, &ta)| Mode1Run {
                ta,
                hold: 1.0,
                fe: pair(p(k as f64 * 0.1), -9.0 + k as f64, 3.0 + k as f64, 0.2),
                ru: pair(p(k as f64 * 0.1 + 0.02), -4.0, 2.0, 0.05 + 0.01 * k as f64),
                columns: None,
            })
            .collect(),
        p_init: (2..=8)
            .map(|p| PInitRun {
                p_init: p as f64,
                max_force_difference: p as f64,
                max_torque: 0.01 * p as f64,
                angle_range: if p == 5 { 1.0 } else { p as f64 },
                max_torque_any: 0.1,
            })
            .collect(),
        eq11: [1.5, 1.0, 0.5, 0.3]
            .iter()
            .map(|&ta| Eq11Run {
                ta,
                hold: 1.0,
                settled: true,
                eq8: (-9.0, 0.0),
                eq11: (-9.0 + 0.1 * ta, 0.05),
                max_torque: 0.4,
                trace: None,
            })
            .collect(),
        mode2: [
            Some(mode2(0.5, 12.0, 6.0, 50.0, 2.5, 3.1)),
            Some(mode2(5.0, 6.0, 5.0, 48.0, f64::NAN, 2.0)),
            Some(mode2(15.0, 3.0, 4.1, 40.0, f64::NAN, 1.0)),
        ],
        control: None,
    }
}

#[test]
fn value_rows_follow_their_definitions() {
    let m = made_up();
    let v = |id: &str| rows::value(id, &m).unwrap();
    let close = |a: Vec<f64>, b: &[f64]| {
        assert_eq!(a.len(), b.len());
        assert!(
            a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12),
            "{a:?} vs {b:?}"
        );
    };
    close(v("mode1.active.p_end_discharge"), &[1.0, 1.1, 1.2, 1.3]);
    close(v("mode1.active.p_end_charge"), &[6.0, 5.7, 5.4, 5.1]);
    close(v("mode1.blocked.p_min"), &[4.3, 4.4, 4.5, 4.6]);
    // the extreme between the start of discharge and the start of re-charge, not the value at t_a
    assert_eq!(
        v("mode1.fe.angle_end_discharge"),
        vec![-9.0, -8.0, -7.0, -6.0]
    );
    // the largest over the four timings
    assert_eq!(v("mode1.fe.max_force_difference"), vec![6.0]);
    assert_eq!(v("mode1.ru.max_torque"), vec![0.08]);
    // the largest of both settled differences: 0.15 after discharge at 1.5 s, 0.05 after charge
    assert!((v("mode1.fe.eq11_vs_eq8_max_steady_state_error")[0] - 0.15).abs() < 1e-12);
    // per frequency
    assert_eq!(v("mode2.fe.max_force_difference"), vec![50.0, 48.0, 40.0]);
    assert_eq!(v("mode2.max_pressure"), vec![6.0, 5.0, 4.1]);
    assert_eq!(
        v("mode2.fe.min_force_difference_at_limits_0p5hz"),
        vec![2.5]
    );
    // not run: no value
    assert!(rows::value("control.max_error_eq8", &m).is_none());
    assert!(rows::value("no.such.row", &m).is_none());
}

#[test]
fn trend_criteria_follow_their_definitions() {
    let mut m = made_up();
    let t = |m: &Measurements, id: &str| rows::trend(id, m).unwrap().0;
    // Fig. 19: discharge 5.0 vs charge 5.0 at 1.5 s is a tie (allowed); strictly larger elsewhere
    assert!(t(&m, "mode1.pressure_change_discharge_exceeds_charge"));
    let kept = m.mode1[1].fe.active_end_charge;
    m.mode1[1].fe.active_end_charge = m.mode1[1].fe.active_end_discharge + 4.9 - 0.1;
    assert!(
        !t(&m, "mode1.pressure_change_discharge_exceeds_charge"),
        "a tie at 1 s fails"
    );
    m.mode1[1].fe.active_end_charge = kept;
    // Fig. 18: radial/ulnar pressures at most 0.06 bar off: within 0.15
    assert!(t(&m, "mode1.ru.pressures_equal_fe"));
    m.mode1[2].ru.blocked_end_discharge += 0.2;
    assert!(!t(&m, "mode1.ru.pressures_equal_fe"));
    // Fig. 21: the angle range dips at 5 bar: not strictly rising
    assert!(!t(&m, "mode1.ru.max_force_difference_rises_with_p_init"));
    m.p_init[3].angle_range = 5.0;
    assert!(t(&m, "mode1.ru.max_force_difference_rises_with_p_init"));
    // Sect. 7.4: 3.1 N m in mode 2, nothing above 4
    assert!(t(&m, "torque_range"));
    m.p_init[0].max_torque_any = 4.2;
    assert!(!t(&m, "torque_range"), "any experiment above 4 N m fails");
    m.p_init[0].max_torque_any = 0.1;
    // the mode-2 start-up counts for the limit, not for the 2.7-3.3 N m of the last period
    m.mode2[1].as_mut().unwrap().run_max_torque = 4.1;
    assert!(!t(&m, "torque_range"), "a start-up above 4 N m fails");
    m.mode2[1].as_mut().unwrap().run_max_torque = 3.9;
    assert!(t(&m, "torque_range"));
    m.eq11[2].max_torque = 4.5;
    assert!(!t(&m, "torque_range"), "the Eq. (11) runs count");
    assert_eq!(m.largest_torques().len(), 4, "the controller has not run");
}

#[test]
fn every_value_and_trend_of_the_paper_is_computed() {
    let paper = PaperResults::shipped();
    assert_eq!(paper.version, 2);
    assert_eq!(paper.value_count(), 41);
    let c = Comparison::new(&paper, outcome());
    assert_eq!(c.rows.len(), 41);
    assert_eq!(c.trends.len(), 4);
    for r in &c.rows {
        assert!(r.pamexo.is_finite(), "{}[{}] not computed", r.id, r.index);
    }
    assert!(c.trends.iter().all(|t| !t.detail.is_empty()));
    // the tolerance rules
    let row = |id: &str| paper.result.iter().find(|r| r.id == id).unwrap().clone();
    assert!(row("mode1.active.p_end_discharge").within(4.2, 4.34));
    assert!(!row("mode1.active.p_end_discharge").within(4.2, 4.36));
    assert!(row("mode1.fe.angle_end_discharge").within(-3.0, -3.49));
    assert!(row("mode1.fe.angle_end_discharge").within(-9.45, -10.3));
    assert!(row("control.max_error_eq8").within(0.32, 0.47));
    assert!(!row("control.max_error_eq8").within(0.32, 0.49));
}

#[test]
fn the_reproduction_is_deterministic() {
    let a = run_all(&Setup::shipped(), &PaperResults::shipped()).unwrap();
    assert_eq!(&a, outcome());
}

/// The Eq. (11) comparison reads settled angles: every reading it reports settled has
/// |omega| < 0.1 deg/s on both plants (checked again here from the runs).
#[test]
fn eq11_readings_are_settled() {
    let s = Setup::shipped();
    let m = Measurements::run(&s, false).unwrap();
    for r in &m.eq11 {
        assert!(r.settled, "t_a {}: not settled at hold {}", r.ta, r.hold);
        assert!(r.hold >= s.hold_time());
    }
}

/// A reproduction file's rows computed as targets; calibration from a perturbed start must
/// find a set that meets every one of them again, near the truth.
#[test]
fn calibration_recovers_a_known_set_from_its_own_rows() {
    let truth = Setup::shipped();
    let m = Measurements::run(&truth, false).unwrap();
    let mut paper = PaperResults::shipped();
    for r in paper.result.iter_mut().filter(|r| !r.is_trend()) {
        r.values = rows::value(&r.id, &m).unwrap();
    }
    let params: Vec<Parameter> = [
        ("muscle.force_scale", 0.1, 1.5),
        ("valves.discharge_effective_area_mm2", 0.02, 2.0),
        ("joints.fe.bearing_damping_n_m_s_per_rad", 0.01, 5.0),
    ]
    .iter()
    .map(|(k, lo, hi)| Parameter::parse(&format!("{k}:{lo}:{hi}")).unwrap())
    .collect();
    let true_values: Vec<f64> = params
        .iter()
        .map(|p| p.check(&truth.spec).unwrap())
        .collect();
    let mut start = truth.spec.clone();
    for (p, v) in params.iter().zip(&true_values) {
        start = keys::set_f64(&start, &p.key, (v * 1.4).min(p.hi * 0.99)).unwrap();
    }
    let options = GlobalOptions {
        samples: 6,
        generations: 2,
        polish: 1,
        max_iterations: 25,
        seed: 3,
        rtol: 1e-9,
    };
    let c = calibrate_paper(&start, &params, &paper, &options, &|_| {}).unwrap();
    let score = c.score.unwrap();
    assert_eq!(
        score.within,
        41,
        "{:?}",
        c.residuals
            .iter()
            .filter(|r| r.weighted.abs() > 1.0)
            .collect::<Vec<_>>()
    );
    // near the truth: on the shipped set the rows leave a shallow valley along which the force
    // scale and the flexion/extension damping trade (mode 1's B omega / r); this search ends
    // 1.6 % low on the scale and 7 % high on the damping, with every row met
    for (e, t) in c.estimates.iter().zip(&true_values) {
        assert!(
            (e.value - t).abs() < 0.1 * t,
            "{}: {} vs {t}",
            e.parameter.key,
            e.value
        );
    }
}

/// The search gives the same result on one thread as on two.
#[test]
fn calibration_does_not_depend_on_the_thread_count() {
    let paper = PaperResults::shipped();
    let spec = Setup::shipped().spec;
    let params: Vec<Parameter> = [
        "muscle.force_scale:0.1:1.5",
        "reproduction.mode2_5hz.charge_effective_area_mm2:0.05:20",
    ]
    .iter()
    .map(|p| Parameter::parse(p).unwrap())
    .collect();
    let options = GlobalOptions {
        samples: 4,
        generations: 1,
        polish: 1,
        max_iterations: 1,
        seed: 9,
        rtol: 1e-7,
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| calibrate_paper(&spec, &params, &paper, &options, &|_| {}).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.spec, b.spec);
    assert_eq!(a.score, b.score);
    assert_eq!(a.residuals, b.residuals);
}

#[test]
fn bad_boxes_and_targets_are_refused() {
    assert!(Parameter::parse("muscle.force_scale:NaN:1").is_err());
    assert!(Parameter::parse("muscle.force_scale:1:0.5").is_err());
    assert!(Parameter::parse("muscle.force_scale:0:inf").is_err());
    let spec = Setup::shipped().spec;
    let e = check_box(&spec, &[Parameter::parse("muscle.colour:0:1").unwrap()]).unwrap_err();
    assert!(e.contains("muscle.colour"), "{e}");
    let e = check_box(
        &spec,
        &[Parameter::parse("muscle.force_scale:5:6").unwrap()],
    )
    .unwrap_err();
    assert!(e.contains("outside the bounds"), "{e}");
    let text =
        pamexo_repro::paper::PAPER_RESULTS.replacen("values = [1.0, 1.6", "values = [nan, 1.6", 1);
    let e = PaperResults::parse(&text, "t.toml").unwrap_err();
    assert!(e.contains("not finite"), "{e}");
    let e = PaperResults::parse(
        &pamexo_repro::paper::PAPER_RESULTS.replace("version = 2", "version = 1"),
        "t.toml",
    )
    .unwrap_err();
    assert!(e.contains("version"), "{e}");
}

#[test]
fn bad_reproduction_files_name_the_key_and_line() {
    let base = presets::base();
    // missing experiments
    let cut = base.find("[reproduction.mode2_15hz]").unwrap();
    let end = base.find("# ---- schedule ----").unwrap();
    let text = format!("{}{}", &base[..cut], &base[end..]);
    let e = Setup::from_text(&text, "r.toml").unwrap_err();
    assert!(
        e.contains("reproduction") && e.contains("mode2_15hz"),
        "{e}"
    );
    // no [reproduction] at all
    let cut = base.find("[reproduction]").unwrap();
    let e = Setup::from_text(&format!("{}{}", &base[..cut], &base[end..]), "r.toml").unwrap_err();
    assert!(e.contains("[reproduction]"), "{e}");
    // an unknown key
    let text = base.replacen(
        "[reproduction.mode2_5hz]\n",
        "[reproduction.mode2_5hz]\nspeed = 3\n",
        1,
    );
    let e = Setup::from_text(&text, "r.toml").unwrap_err();
    assert!(
        e.contains("reproduction.mode2_5hz") && e.contains("speed"),
        "{e}"
    );
    // out of range, with its line
    let text = set_value(
        base,
        "reproduction.mode2_0p5hz.charge_effective_area_mm2",
        -1.0,
        None,
    )
    .unwrap();
    let e = Setup::from_text(&text, "r.toml").unwrap_err();
    let line = text
        .lines()
        .position(|l| l.starts_with("charge_effective_area_mm2 = -1"))
        .unwrap()
        + 1;
    assert!(
        e.contains(&format!("r.toml:{line}")) && e.contains("-1"),
        "{e}"
    );
}

/// Calibration recovers known parameters from a trace simulated with them.
#[test]
fn calibration_recovers_known_parameters_from_a_simulated_trace() {
    let base = presets::apply_variant(presets::base(), "wrist-paper-ta0.5").unwrap();
    let truth = [
        ("valves.discharge_effective_area_mm2", 0.13),
        ("joints.fe.bearing_damping_n_m_s_per_rad", 0.3),
        ("muscle.mount_contraction_percent", 7.0),
    ];
    let mut true_text = base.clone();
    for (k, v) in truth {
        true_text = set_value(&true_text, k, v, None).unwrap();
    }
    let s = parse(&true_text, "truth").unwrap();
    let tr = simulate(&s.simulation, &s.solver).unwrap();
    let cols = tr.columns(&s.simulation.model, &s.simulation.schedule);
    // a recorded trace every 20 ms with three measured columns
    let pick = ["theta_fe_deg", "p_fe_ext_bar_abs", "p_fe_flex_bar_abs"];
    let idx: Vec<usize> = (0..tr.len()).step_by(20).collect();
    let recorded = RecordedTrace {
        times: idx.iter().map(|&i| tr.times[i]).collect(),
        columns: pick
            .iter()
            .map(|n| {
                (
                    n.to_string(),
                    idx.iter()
                        .map(|&i| cols.iter().find(|c| c.name == *n).unwrap().values[i])
                        .collect(),
                )
            })
            .collect(),
    };
    // starts from the preset's values, away from the truth
    let start = parse(&base, "start").unwrap().spec;
    let params: Vec<Parameter> = [
        ("valves.discharge_effective_area_mm2", 0.02, 1.0),
        ("joints.fe.bearing_damping_n_m_s_per_rad", 0.01, 5.0),
        ("muscle.mount_contraction_percent", 1.0, 15.0),
    ]
    .iter()
    .map(|(k, lo, hi)| Parameter::parse(&format!("{k}:{lo}:{hi}")).unwrap())
    .collect();
    let c = calibrate_trace(&start, &params, &recorded, 60).unwrap();
    for (e, (_, t)) in c.estimates.iter().zip(truth) {
        assert!(
            (e.value - t).abs() < 2e-3 * t,
            "{}: {} vs {t} (from {})",
            e.parameter.key,
            e.value,
            e.initial
        );
        assert!(e.standard_error.is_some());
    }
    assert!(
        c.cost < 1e-3 * c.initial_cost.max(1.0),
        "cost {} from {}",
        c.cost,
        c.initial_cost
    );
}

/// The residuals the calibration sees are those of the comparison the report shows.
#[test]
fn calibration_residuals_agree_with_the_report() {
    let paper = PaperResults::shipped();
    let m = Measurements::run(&Setup::shipped(), false).unwrap();
    let res = paper_residuals(&paper, &m);
    let c = Comparison::new(&paper, outcome());
    assert_eq!(res.len(), c.rows.len());
    for (r, row) in res.iter().zip(&c.rows) {
        assert_eq!(r.weighted.abs() <= 1.0, row.pass, "{}", r.name);
        assert_eq!(r.model, row.pamexo);
    }
}

/// The controller's three pressure sources on the Eq. (8) plant: the ideal source inverts
/// Eq. (3) exactly, the lag and the on/off valves track within their stated errors, and the
/// on/off run's pressures stay between atmosphere and supply.
#[test]
fn the_controller_tracks_with_every_pressure_source() {
    use pamexo_sim::control::{track, Controller, MinimumJerk, PressureSource};
    let s = parse(presets::base(), "base").unwrap();
    let m = &s.simulation.model;
    let (ag, an) = (
        m.muscle_index("fe_ext").unwrap(),
        m.muscle_index("fe_flex").unwrap(),
    );
    let j = m.joints()[0];
    let reference = MinimumJerk {
        amplitude: 10f64.to_radians(),
        duration: 2.0,
    };
    let run = |source| {
        let c = Controller::pole_placement(j.inertia, j.damping, 40.0, source);
        track(m, 0, ag, an, c, reference, 3.0, 1e-3).unwrap()
    };
    let err = |v: &[pamexo_sim::control::TrackingSample]| {
        v.iter()
            .map(|s| (s.reference - s.angle).abs())
            .fold(0.0, f64::max)
            .to_degrees()
    };
    assert!(err(&run(PressureSource::Ideal)) < 1e-3);
    let lag = err(&run(PressureSource::Lag { tau: 0.01 }));
    assert!(lag > 0.05 && lag < 1.0, "lag error {lag}");
    let onoff = run(PressureSource::OnOff {
        band: 5e3,
        period: 1e-3,
    });
    assert!(err(&onoff) < 3.0, "on/off error {}", err(&onoff));
    assert!(onoff
        .iter()
        .all(|s| s.pressure >= 1e5 - 1.0 && s.pressure <= 6e5 + 5e3));
    assert_eq!(onoff.len(), 3001);
}

#[test]
fn no_legend_covers_data_in_any_figure_of_the_reproduction_or_the_identification() {
    use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
    use pamexo_ident::{fit, FitOptions, Law};
    let mut figures = outcome().figures.clone();
    let map = ForceMap::parse(BUILTIN_CSV, "dmsp", None).unwrap();
    for law in Law::ALL {
        let r = fit(&map, law, &FitOptions::default()).unwrap();
        figures.push(pamexo_repro::figures::fit_figure(&map, &r, "fit"));
        figures.push(pamexo_repro::figures::residual_figure(
            &map,
            &r,
            "residuals",
        ));
    }
    assert!(figures.len() > 20);
    for f in &figures {
        let svg = f.to_svg().unwrap();
        f.check_legend_clear(&svg).unwrap();
    }
}

#[test]
fn figure_csv_columns_carry_their_units() {
    use pamexo_repro::figures::column_name;
    assert_eq!(column_name("pressure change (bar)"), "pressure_change_bar");
    assert_eq!(column_name("torque (N·m)"), "torque_n_m");
    assert_eq!(column_name("contraction (%)"), "contraction_percent");
    assert_eq!(
        column_name("actuation time t_a (s)"),
        "actuation_time_t_a_s"
    );
    let f = &outcome().figures[0];
    let csv = pamexo_repro::figures::figure_csv(f);
    let header = csv.lines().find(|l| !l.starts_with('#')).unwrap();
    assert_eq!(
        header,
        format!(
            "series,{},{}",
            column_name(&f.x_label),
            column_name(&f.y_label)
        )
    );
}
