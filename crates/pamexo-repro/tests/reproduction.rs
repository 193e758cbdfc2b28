//! Tests of the reproduction: every trend of paper-results.toml checked on simulated data,
//! the comparison, and calibration recovering known parameters from a simulated trace.

use pamexo_repro::calibrate::{calibrate, trace_residuals, Parameter, RecordedTrace, Scope};
use pamexo_repro::report::Comparison;
use pamexo_repro::{run_all, Outcome, PaperResults, Setup};
use pamexo_scenario::{parse, presets, set_value};
use pamexo_sim::simulate;
use std::sync::OnceLock;

fn outcome() -> &'static Outcome {
    static O: OnceLock<Outcome> = OnceLock::new();
    O.get_or_init(|| run_all(&Setup::shipped(), &mut |_| {}).unwrap())
}

/// Fig. 19: the pressure change while discharging exceeds the change while charging, for every
/// timing, checked here directly on the simulated pressures.
#[test]
fn trend_fig19_discharging_changes_the_pressure_more_than_charging() {
    let o = outcome();
    let dis = &o.values["mode1.active.p_end_discharge"];
    let chg = &o.values["mode1.active.p_end_charge"];
    for (k, (d, c)) in dis.iter().zip(chg).enumerate() {
        let p0 = 6.0;
        assert!(
            p0 - d > c - d,
            "timing {k}: discharge {} bar, charge {} bar",
            p0 - d,
            c - d
        );
    }
    assert!(o.trends["mode1.pressure_change_discharge_exceeds_charge"].0);
}

/// Fig. 21: the largest radial/ulnar force difference does not fall as P_init rises from 2 to 8
/// bar and rises strictly once the muscles pull (here from 5 bar); below that the calibrated
/// muscles are slack at their mount contraction and nothing moves, so the paper's strict rise
/// from 2 bar is not reproduced (the report says so: this trend's verdict is "no").
#[test]
fn trend_fig21_force_difference_against_p_init() {
    let s = Setup::shipped();
    let mut forces = Vec::new();
    for p in [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0] {
        let mut t = set_value(&s.base, "initial.pressure_bar_abs", p, None).unwrap();
        t = set_value(&t, "environment.supply_bar_abs", p, None).unwrap();
        let sc = parse(&t, "sweep").unwrap();
        let tr = simulate(&sc.simulation, &sc.solver).unwrap();
        let cols = tr.columns(&sc.simulation.model, &sc.simulation.schedule);
        let f = cols
            .iter()
            .find(|c| c.name == "force_difference_ru_n")
            .unwrap();
        forces.push(f.values.iter().fold(0.0f64, |m, v| m.max(v.abs())));
    }
    assert!(forces.windows(2).all(|w| w[1] >= w[0] - 1e-9), "{forces:?}");
    assert!(forces[3..].windows(2).all(|w| w[1] > w[0]), "{forces:?}");
    assert!(forces[0] < 1e-6, "slack at 2 bar: {forces:?}");
    let (holds, _) = &outcome().trends["mode1.ru.max_force_difference_rises_with_p_init"];
    assert!(
        !holds,
        "the strict trend from 2 bar is reported as not reproduced"
    );
}

/// Sect. 7.4: the applied torque stays inside 0..4 N m, the largest of the order of 3 N m.
#[test]
fn trend_torque_range_inside_the_permitted_4_n_m() {
    let o = outcome();
    let df = o.values["mode2.fe.max_force_difference"][0];
    let torque = df * 0.06;
    assert!(torque > 1.0 && torque < 4.0, "{torque} N m");
    assert!(o.trends["torque_range"].0);
}

#[test]
fn every_value_and_trend_of_the_paper_is_in_the_comparison() {
    let paper = PaperResults::shipped();
    let c = Comparison::new(&paper, outcome());
    let values: usize = paper
        .result
        .iter()
        .filter(|r| !r.is_trend())
        .map(|r| r.values.len())
        .sum();
    assert_eq!(c.rows.len(), values);
    assert_eq!(
        c.trends.len(),
        paper.result.iter().filter(|r| r.is_trend()).count()
    );
    assert!(
        c.rows.iter().all(|r| r.pamexo.is_finite()),
        "every value computed"
    );
    // the tolerance rules of issue 4
    let row = |id: &str| paper.result.iter().find(|r| r.id == id).unwrap().clone();
    assert!(row("mode1.active.p_end_discharge").within(4.2, 4.34));
    assert!(!row("mode1.active.p_end_discharge").within(4.2, 4.36));
    assert!(row("mode1.fe.angle_end_discharge").within(-3.0, -3.49));
    assert!(row("mode1.fe.angle_end_discharge").within(-9.45, -10.3));
    assert!(row("control.max_error_eq8").within(0.32, 0.47));
    assert!(!row("control.max_error_eq8").within(0.32, 0.49));
}

#[test]
fn the_pieces_are_deterministic() {
    let a = run_all(&Setup::shipped(), &mut |_| {}).unwrap();
    assert_eq!(&a, outcome());
}

/// Calibration recovers known parameters from a trace simulated with them.
#[test]
fn calibration_recovers_known_parameters_from_a_simulated_trace() {
    let base = presets::apply_variant(presets::base(), "wrist-paper-ta0.5").unwrap();
    let truth = [
        ("valves.discharge_effective_area_mm2", 0.6),
        ("joints.fe.bearing_damping_n_m_s_per_rad", 0.3),
        ("muscle.mount_contraction_percent", 11.0),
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
    let mut setup = Setup::shipped();
    setup.base = base; // starts from the preset's values, away from the truth
    let params: Vec<Parameter> = [
        ("valves.discharge_effective_area_mm2", 0.05, 3.0),
        ("joints.fe.bearing_damping_n_m_s_per_rad", 0.01, 3.0),
        ("muscle.mount_contraction_percent", 2.0, 17.0),
    ]
    .iter()
    .map(|(k, lo, hi)| Parameter {
        key: k.to_string(),
        lo: *lo,
        hi: *hi,
        scope: Scope::All,
    })
    .collect();
    let c = calibrate(&setup, &params, trace_residuals(&recorded), 60).unwrap();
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
