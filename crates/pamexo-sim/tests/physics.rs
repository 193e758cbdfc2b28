//! Physical properties of the engine, checked through whole runs of hand-built models.

use pamexo_model::chamber::pressure_rate;
use pamexo_model::orifice::Restriction;
use pamexo_model::{
    Environment, FlowControlValve, FlowLaw, ForceLaw, Gas, Geometry, Joint, Model, MuscleSpec,
    Polytropic, Regularisation, SarosiCoefficients, ValveState, BAR, MAX_DOF, MAX_MUSCLES,
};
use pamexo_sim::integrate::dopri5::Dopri5;
use pamexo_sim::integrate::rk4::Rk4;
use pamexo_sim::integrate::rodas4::Rodas4;
use pamexo_sim::integrate::{SegmentEnd, Tolerances};
use pamexo_sim::schedule::Switch;
use pamexo_sim::{simulate, Method, OdeSystem, Schedule, Simulation, Sink, SolverOptions};

fn sarosi() -> ForceLaw {
    // the DMSP-10-250 fit (bar gauge, percent) shipped in the wrist-paper preset
    ForceLaw::Sarosi(SarosiCoefficients::from_units(
        [
            -2.421188,
            164.855085,
            -0.427791,
            -2.907061,
            91.406848,
            -200.652936,
        ],
        1e5,
        0.01,
    ))
}

fn muscle(name: &str, arms: [f64; MAX_DOF], count: f64) -> MuscleSpec {
    let area = FlowLaw::Orifice {
        effective_area: 0.4e-6,
    };
    MuscleSpec {
        name: name.into(),
        geometry: Geometry::from_rest_shape(0.25, 0.01, 20f64.to_radians()),
        force_law: sarosi(),
        force_scale: 1.0,
        mount_contraction: 0.12,
        arms,
        count,
        valve: FlowControlValve {
            charge: area,
            discharge: area,
        },
    }
}

fn joint(radius: f64) -> Joint {
    Joint {
        inertia: 3e-3,
        damping: 0.5,
        wrist_damping: 0.0,
        wrist_stiffness: 0.0,
        radius,
    }
}

fn model_with(polytropic: Polytropic, regularisation: Regularisation) -> Model {
    Model::new(
        Gas::default(),
        Environment::default(),
        polytropic,
        regularisation,
        vec![("fe".into(), joint(0.06))],
        vec![
            muscle("fe_ext", [0.06, 0.0], 1.0),
            muscle("fe_flex", [-0.06, 0.0], 1.0),
        ],
    )
    .unwrap()
}

fn pair_model() -> Model {
    model_with(Polytropic::paper(1.4), Regularisation::default())
}

fn tight() -> SolverOptions {
    SolverOptions {
        rtol: 1e-10,
        atol_angle: 1e-12,
        atol_rate: 1e-10,
        atol_pressure: 1e-6,
        ..SolverOptions::default()
    }
}

fn run(
    model: &Model,
    schedule: Schedule,
    p0: f64,
    end: f64,
    options: &SolverOptions,
) -> pamexo_sim::Trace {
    let n = model.muscle_count();
    let sim = Simulation {
        initial_state: model.state(&[0.0; 2], &vec![p0; n]),
        model: model.clone(),
        schedule,
        end_time: end,
        output_interval: 1e-3,
    };
    simulate(&sim, options).unwrap()
}

#[test]
fn equal_pressures_and_no_schedule_stay_at_rest() {
    let m = pair_model();
    let trace = run(
        &m,
        Schedule::all_blocked(),
        6e5,
        2.0,
        &SolverOptions::default(),
    );
    for r in 0..trace.len() {
        let y = trace.state(r);
        assert_eq!(y[0], 0.0);
        assert_eq!(y[1], 0.0);
        assert_eq!(y[2], 6e5);
        assert_eq!(y[3], 6e5);
    }
}

#[test]
fn a_blocked_muscle_keeps_p_v_to_the_k_along_a_moving_trajectory() {
    for k_block in [1.0, 1.4, 1.2] {
        let poly = Polytropic {
            blocked: k_block,
            ..Polytropic::paper(1.4)
        };
        let m = model_with(poly, Regularisation::default());
        let trace = run(
            &m,
            Schedule::mode1(&[0], 0.5, 0.2).unwrap(),
            6e5,
            1.5,
            &tight(),
        );
        let flex = &m.muscles()[1];
        let invariant = |r: usize| {
            let y = trace.state(r);
            let length = flex.geometry.length(flex.mount_contraction) - flex.arms[0] * y[0];
            y[3] * flex.geometry.volume(length).powf(k_block)
        };
        let c0 = invariant(0);
        let mut moved: f64 = 0.0;
        for r in 0..trace.len() {
            moved = moved.max(trace.state(r)[0].abs());
            let rel = (invariant(r) - c0).abs() / c0;
            assert!(rel < 1e-7, "k = {k_block}, t = {}: {rel:e}", trace.times[r]);
        }
        assert!(
            moved.to_degrees() > 2.0,
            "the joint must move for this test to mean anything"
        );
    }
}

#[test]
fn a_vented_muscle_ends_at_atmosphere_and_a_charged_one_at_supply() {
    let m = pair_model();
    let mut states = [ValveState::Block; MAX_MUSCLES];
    states[0] = ValveState::Exhaust;
    states[1] = ValveState::Charge;
    let schedule = Schedule::new(vec![Switch { time: 0.0, states }]).unwrap();
    let trace = run(&m, schedule, 3e5, 8.0, &SolverOptions::default());
    let last = trace.state(trace.len() - 1);
    assert!((last[2] - 1e5).abs() < 1.0, "vented: {} Pa", last[2]);
    assert!((last[3] - 6e5).abs() < 1.0, "charged: {} Pa", last[3]);
}

#[test]
fn no_pressure_leaves_atmosphere_to_supply_when_only_charging_and_venting() {
    let m = pair_model();
    for (f, p0) in [(0.5, 6e5), (5.0, 6e5), (15.0, 3.5e5), (2.0, 1e5)] {
        let schedule = Schedule::mode2(&[0], &[1], f, 3).unwrap();
        // within the local error tolerance rtol · P_supply (6e-5 Pa at the tight tolerances)
        for (options, slack) in [
            (tight(), 1e-10 * 6e5),
            (SolverOptions::default(), 1e-6 * 6e5),
        ] {
            let trace = run(&m, schedule.clone(), p0, 3.0 / f + 0.5, &options);
            for r in 0..trace.len() {
                for p in &trace.state(r)[2..4] {
                    assert!(
                        *p >= 1e5 - slack && *p <= 6e5 + slack,
                        "f = {f} Hz, t = {}: {p} Pa",
                        trace.times[r]
                    );
                }
            }
        }
    }
}

#[test]
fn swapping_the_two_muscles_schedules_negates_the_angle() {
    let m = pair_model();
    for schedule in [
        Schedule::mode1(&[0], 0.5, 0.3).unwrap(),
        Schedule::mode2(&[0], &[1], 5.0, 3).unwrap(),
    ] {
        let mut swapped = schedule.clone();
        swapped.swap_muscles(0, 1);
        let a = run(&m, schedule, 6e5, 1.8, &tight());
        let b = run(&m, swapped, 6e5, 1.8, &tight());
        let mut peak: f64 = 0.0;
        for r in 0..a.len() {
            let (ta, tb) = (a.state(r)[0], b.state(r)[0]);
            peak = peak.max(ta.abs());
            assert!((ta + tb).abs() < 1e-9, "t = {}: {ta} vs {tb}", a.times[r]);
        }
        assert!(peak.to_degrees() > 1.0);
    }
}

#[test]
fn the_coupled_wrist_driven_pairwise_is_the_pair_model_with_two_muscles_per_side() {
    let coupled = Model::new(
        Gas::default(),
        Environment::default(),
        Polytropic::paper(1.4),
        Regularisation::default(),
        vec![("fe".into(), joint(0.06)), ("ru".into(), joint(0.029))],
        vec![
            muscle("upper_ulnar", [0.06, 0.029], 1.0),
            muscle("upper_radial", [0.06, -0.029], 1.0),
            muscle("lower_ulnar", [-0.06, 0.029], 1.0),
            muscle("lower_radial", [-0.06, -0.029], 1.0),
        ],
    )
    .unwrap();
    let pair = Model::new(
        Gas::default(),
        Environment::default(),
        Polytropic::paper(1.4),
        Regularisation::default(),
        vec![("fe".into(), joint(0.06))],
        vec![
            muscle("fe_ext", [0.06, 0.0], 2.0),
            muscle("fe_flex", [-0.06, 0.0], 2.0),
        ],
    )
    .unwrap();
    let c = run(
        &coupled,
        Schedule::mode1(&[0, 1], 0.5, 0.3).unwrap(),
        6e5,
        2.0,
        &tight(),
    );
    let p = run(
        &pair,
        Schedule::mode1(&[0], 0.5, 0.3).unwrap(),
        6e5,
        2.0,
        &tight(),
    );
    assert_eq!(c.len(), p.len());
    let mut peak: f64 = 0.0;
    for r in 0..c.len() {
        let (yc, yp) = (c.state(r), p.state(r));
        peak = peak.max(yp[0].abs());
        assert!(
            (yc[0] - yp[0]).abs() < 1e-9,
            "theta_fe at {}: {} vs {}",
            c.times[r],
            yc[0],
            yp[0]
        );
        assert!(yc[2].abs() < 1e-12, "theta_ru must stay 0: {}", yc[2]);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-8 * b;
        assert!(
            close(yc[4], yp[2]) && close(yc[5], yp[2]),
            "upper pressures at {}: {} {} vs {}",
            c.times[r],
            yc[4],
            yc[5],
            yp[2]
        );
        assert!(
            close(yc[6], yp[3]) && close(yc[7], yp[3]),
            "lower pressures at {}",
            c.times[r]
        );
    }
    assert!(peak.to_degrees() > 1.0);
}

#[test]
fn the_regularisation_changes_the_results_only_slightly() {
    let exact = model_with(Polytropic::paper(1.4), Regularisation::Off);
    let reg = pair_model();
    let schedule = Schedule::mode1(&[0], 1.0, 0.5).unwrap();
    let options = SolverOptions {
        rtol: 1e-8,
        atol_pressure: 1e-4,
        ..SolverOptions::default()
    };
    let a = run(&exact, schedule.clone(), 6e5, 3.5, &options);
    let b = run(&reg, schedule, 6e5, 3.5, &options);
    let (mut dtheta, mut dp): (f64, f64) = (0.0, 0.0);
    for r in 0..a.len() {
        dtheta = dtheta.max((a.state(r)[0] - b.state(r)[0]).abs());
        dp = dp.max(
            (a.state(r)[2] - b.state(r)[2])
                .abs()
                .max((a.state(r)[3] - b.state(r)[3]).abs()),
        );
    }
    // a coarse bound on a generic pair (the 1e-4-of-range bound on every preset is tested in
    // pamexo-repro, tests/integrability.rs)
    assert!(
        dtheta.to_degrees() < 0.01,
        "angle difference {} deg",
        dtheta.to_degrees()
    );
    assert!(dp < 0.01 * BAR, "pressure difference {} Pa", dp);
    // and the regularised run needs fewer steps near equilibrium
    assert!(b.stats.rhs_evaluations <= a.stats.rhs_evaluations);
}

/// A fixed volume discharging through a choked orifice, isothermal: P' = -lambda P.
struct ChokedDischarge {
    restriction: Restriction,
    rt: f64,
    volume: f64,
}

impl OdeSystem for ChokedDischarge {
    fn len(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let m = -self.restriction.mass_flow(y[0], 1e5);
        dy[0] = pressure_rate(1.0, self.rt, self.volume, m, y[0], 0.0);
    }
}

struct Grid {
    dt: f64,
    next: usize,
    count: usize,
    out: Vec<(f64, f64)>,
}

impl Sink for Grid {
    fn next_time(&self) -> Option<f64> {
        (self.next < self.count).then_some(self.next as f64 * self.dt)
    }
    fn emit(&mut self, t: f64, y: &[f64]) {
        self.out.push((t, y[0]));
        self.next += 1;
    }
}

#[test]
fn isothermal_choked_discharge_of_a_fixed_volume_is_exponential() {
    let gas = Gas::default();
    let t = 293.15;
    let area = 0.4e-6;
    let volume = 2e-5;
    let system = ChokedDischarge {
        restriction: Restriction::new(
            &FlowLaw::Orifice {
                effective_area: area,
            },
            &gas,
            t,
            Regularisation::default(),
        ),
        rt: gas.gas_constant * t,
        volume,
    };
    // lambda = R T / V · k_s · CA / sqrt(T); choked while P > 1 bar / b* = 1.893 bar
    let lambda = gas.gas_constant * t / volume * gas.sonic_constant() * area / t.sqrt();
    let t_end = (6.0f64 / 2.0).ln() / lambda; // ends at 2 bar, still choked
    let exact = |s: f64| 6e5 * (-lambda * s).exp();
    for method in [Method::Dopri5, Method::Rk4 { step: 1e-4 }, Method::Rodas4] {
        let mut grid = Grid {
            dt: t_end / 50.0,
            next: 0,
            count: 51,
            out: Vec::new(),
        };
        let mut y = [6e5];
        match method {
            Method::Dopri5 => {
                let mut d = Dopri5::new(
                    1,
                    Tolerances {
                        rtol: 1e-10,
                        atol: vec![1e-6],
                    },
                );
                d.integrate(&system, 0.0, t_end, &mut y, &mut grid, SegmentEnd::Closed)
                    .unwrap();
            }
            Method::Rk4 { step } => {
                let mut r = Rk4::new(1, step);
                r.integrate(&system, 0.0, t_end, &mut y, &mut grid, SegmentEnd::Closed)
                    .unwrap();
            }
            _ => {
                let mut r = Rodas4::new(
                    1,
                    Tolerances {
                        rtol: 1e-10,
                        atol: vec![1e-6],
                    },
                );
                r.integrate(&system, 0.0, t_end, &mut y, &mut grid, SegmentEnd::Closed)
                    .unwrap();
            }
        }
        assert_eq!(grid.out.len(), 51, "{method:?}");
        for (s, p) in &grid.out {
            let rel = (p - exact(*s)).abs() / exact(*s);
            assert!(rel < 1e-6, "{method:?} at t = {s}: {rel:e}");
        }
        assert!((y[0] - 2e5).abs() / 2e5 < 1e-6);
    }
}

/// A damped oscillator x'' + 2 zeta w x' + w² x = 0, exact solution known.
struct Oscillator {
    w: f64,
    zeta: f64,
}

impl OdeSystem for Oscillator {
    fn len(&self) -> usize {
        2
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = y[1];
        dy[1] = -2.0 * self.zeta * self.w * y[1] - self.w * self.w * y[0];
    }
}

#[test]
fn a_damped_oscillator_through_every_integrator_and_many_segments() {
    let (w, zeta) = (20.0, 0.1);
    let wd = w * (1.0f64 - zeta * zeta).sqrt();
    let exact = |t: f64| (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin());
    let sys = Oscillator { w, zeta };
    for method in [Method::Dopri5, Method::Rk4 { step: 1e-4 }, Method::Rodas4] {
        let mut grid = Grid {
            dt: 1e-3,
            next: 0,
            count: 1001,
            out: Vec::new(),
        };
        let mut y = [1.0, 0.0];
        // ten segments of unequal length, as schedule switches would cut them
        let cuts = [
            0.0, 0.013, 0.1, 0.2501, 0.3, 0.47, 0.5, 0.77, 0.8, 0.9999, 1.0,
        ];
        let mut d = Dopri5::new(
            2,
            Tolerances {
                rtol: 1e-10,
                atol: vec![1e-12, 1e-12],
            },
        );
        let mut r = Rk4::new(2, 1e-4);
        let mut ro = Rodas4::new(
            2,
            Tolerances {
                rtol: 1e-10,
                atol: vec![1e-12, 1e-12],
            },
        );
        for win in cuts.windows(2) {
            let end = if win[1] == 1.0 {
                SegmentEnd::Closed
            } else {
                SegmentEnd::Open
            };
            match method {
                Method::Dopri5 => d
                    .integrate(&sys, win[0], win[1], &mut y, &mut grid, end)
                    .unwrap(),
                Method::Rk4 { .. } => r
                    .integrate(&sys, win[0], win[1], &mut y, &mut grid, end)
                    .unwrap(),
                _ => ro
                    .integrate(&sys, win[0], win[1], &mut y, &mut grid, end)
                    .unwrap(),
            }
        }
        assert_eq!(grid.out.len(), 1001, "{method:?}: one output per grid time");
        for (t, x) in &grid.out {
            assert!(
                (x - exact(*t)).abs() < 1e-7,
                "{method:?} at {t}: {x} vs {}",
                exact(*t)
            );
        }
    }
}

#[test]
fn fixed_step_rk4_agrees_with_the_adaptive_run() {
    let m = pair_model();
    let schedule = Schedule::mode1(&[0], 0.5, 0.3).unwrap();
    let a = run(&m, schedule.clone(), 6e5, 2.0, &tight());
    let rk = SolverOptions {
        method: Method::Rk4 { step: 2e-4 },
        ..SolverOptions::default()
    };
    let b = run(&m, schedule, 6e5, 2.0, &rk);
    for r in 0..a.len() {
        assert!((a.state(r)[0] - b.state(r)[0]).abs().to_degrees() < 1e-3);
        assert!((a.state(r)[2] - b.state(r)[2]).abs() < 50.0);
    }
}

#[test]
fn torque_columns_alone_equal_the_full_observation() {
    let model = pair_model();
    let schedule = Schedule::mode1(&[0], 1.0, 0.5).unwrap();
    let trace = run(&model, schedule.clone(), 6e5, 3.0, &tight());
    let full = trace.columns(&model, &schedule);
    let alone = trace.columns_where(&model, &schedule, &|n| n.starts_with("torque_"));
    assert!(!alone.is_empty());
    for c in &alone {
        let f = full.iter().find(|f| f.name == c.name).unwrap();
        assert_eq!(f.values, c.values, "{}", c.name);
        assert!(c.values.iter().any(|v| v.abs() > 1e-3), "{}", c.name);
    }
}

#[test]
fn the_volume_guard_alone_agrees_with_the_full_observation() {
    let model = pair_model();
    let valves = [ValveState::Block; 2];
    let mut seen = [false; 2];
    // from well inside the muscles' reach to past the thread length of each side
    let states: Vec<Vec<f64>> = (-200..=200)
        .map(|step| {
            let mut y = vec![0.0; model.state_len()];
            y[model.angle_index(0)] = step as f64 * 0.01;
            y[model.pressure_index(0)] = 4e5;
            y[model.pressure_index(1)] = 4e5;
            y
        })
        .collect();
    for y in &states {
        let full = model.observe(&valves, y).volume_guarded[..2]
            .iter()
            .any(|g| *g);
        assert_eq!(model.volume_guarded(y), full, "angle {} rad", y[0]);
        seen[usize::from(full)] = true;
    }
    assert_eq!(seen, [true, true], "both outcomes occur over the sweep");
    // over any window of states (in order or not), the two extreme lengths decide as every
    // state does
    let mut outcomes = [0; 2];
    for a in (0..states.len()).step_by(13) {
        for b in (a..=states.len()).step_by(29) {
            let window = &states[a..b];
            let each = window.iter().any(|y| model.volume_guarded(y));
            let rev = window.iter().rev().map(Vec::as_slice);
            assert_eq!(model.volume_guarded_anywhere(rev), each, "states {a}..{b}");
            outcomes[usize::from(each)] += 1;
        }
    }
    assert!(outcomes[0] > 10 && outcomes[1] > 10, "{outcomes:?}");
}
