//! Safety of planning and supervised sessions: plans keep their promises; each fault class gets
//! its reaction within its bound at any period; the checker of the campaigns sees what a double
//! fault does; the period and the run time are bounded.

mod common;

use pamexo_therapy::planner::{plan, Answer, Direction, Request, Settings, EXAMPLE_REQUEST};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::profile::BUILTIN;
use pamexo_therapy::record::MemoryRecorder;
use pamexo_therapy::session::{run, Exercise, Protocol, SessionLog};
use pamexo_therapy::supervisor::{Reaction, SupervisorConfig};
use pamexo_therapy::Profile;
use std::sync::atomic::AtomicUsize;

fn protocol(profile: &Profile, exercises: Vec<Exercise>, faults: Vec<Fault>) -> Protocol {
    common::protocol(profile, 1e-3, exercises, faults)
}

fn run_mem(p: &Protocol) -> (SessionLog, MemoryRecorder) {
    let mut rec = MemoryRecorder::default();
    let log = run(p, &mut rec, &AtomicUsize::new(0)).unwrap();
    (log, rec)
}

fn exercise(direction: Direction, settings: Settings) -> Exercise {
    common::exercise(direction, settings, 0.5)
}

fn dof_of(d: Direction) -> usize {
    if d.dof().0 == "fe" {
        0
    } else {
        1
    }
}

#[test]
fn every_plan_for_every_example_profile_keeps_its_promise_under_supervision() {
    let request = Request::parse(EXAMPLE_REQUEST, "request").unwrap();
    for name in BUILTIN {
        let profile = Profile::load(name).unwrap();
        let Answer::Plans(plans) = plan(&profile, &request, 5).unwrap() else {
            panic!("{name}: the example request is feasible");
        };
        assert!(!plans.is_empty());
        for p in plans {
            assert!(
                (p.prediction.peak_angle - request.angle).abs() <= request.tolerance,
                "{name}: {}",
                p.settings.describe()
            );
            let (log, rec) = run_mem(&protocol(
                &profile,
                vec![exercise(request.direction, p.settings)],
                vec![],
            ));
            assert!(
                log.trip().is_none(),
                "{name}: {} tripped: {:?}",
                p.settings.describe(),
                log.trip()
            );
            assert!(
                log.breaches.is_empty(),
                "{name}: {} breaks a limit: {:?}",
                p.settings.describe(),
                log.breaches
            );
            // the supervised run reaches the target within tolerance, as the plan said
            let k = dof_of(request.direction);
            let sign = request.direction.dof().1;
            let peak = rec
                .rows
                .iter()
                .map(|r| sign * r.angle[k])
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (peak - request.angle).abs() <= request.tolerance,
                "{name}: {}: reached {} deg",
                p.settings.describe(),
                peak.to_degrees()
            );
        }
    }
}

#[test]
fn an_unreachable_request_is_infeasible_with_its_reason() {
    let profile = Profile::load("stiff").unwrap();
    let text = EXAMPLE_REQUEST.replace("angle_deg = 5.0", "angle_deg = 25.0");
    let request = Request::parse(&text, "r").unwrap();
    match plan(&profile, &request, 5).unwrap() {
        Answer::Infeasible { reason, closest } => {
            assert!(reason.contains("no setting reaches 25.0"), "{reason}");
            assert!(closest.is_some());
        }
        Answer::Plans(p) => panic!(
            "25 degrees on a stiff wrist should not be reachable: {:?}",
            p[0].settings
        ),
    }
    // beyond the permitted range: refused before planning
    let text = EXAMPLE_REQUEST.replace("angle_deg = 5.0", "angle_deg = 40.0");
    let err = plan(&profile, &Request::parse(&text, "r").unwrap(), 5)
        .unwrap_err()
        .to_string();
    assert!(err.contains("permitted flexion of 30.0"), "{err}");
}

/// The first trip of a one-fault mode-1 flexion session on `profile` at `period` s.
fn first_trip(profile: &Profile, period: f64, fault: Fault) -> (SessionLog, MemoryRecorder) {
    let m1 = Settings::Mode1 {
        p_init: 6e5,
        actuation: 0.3,
        hold: 1.0,
    };
    let mut p = protocol(profile, vec![exercise(Direction::Flexion, m1)], vec![fault]);
    p.period = period;
    run_mem(&p)
}

#[test]
fn each_fault_class_gets_its_reaction_within_its_bound_at_every_period() {
    let profile = Profile::load("passive").unwrap();
    // after a 1 s pre-charge: 1.0-1.3 s fe_ext exhausts, 1.3-2.3 s hold, 2.3-2.6 s re-charge
    let cases = [
        (
            "stuck open",
            1.1,
            FaultKind::ValveStuckOpen(0),
            Reaction::Vent,
        ),
        (
            "stuck closed",
            1.1,
            FaultKind::ValveStuckClosed(0),
            Reaction::Vent,
        ),
        (
            "supply jump",
            2.35,
            FaultKind::SupplyJump(7e5),
            Reaction::Vent,
        ),
        // a leak's reaction is chosen by prediction: here the dump (docs/therapy.md, "Leaks")
        ("leak", 1.5, FaultKind::Leak(1, 0.2e-6), Reaction::VentNow),
        (
            "angle frozen",
            1.1,
            FaultKind::AngleSensorFrozen(0),
            Reaction::Vent,
        ),
        (
            "angle NaN",
            1.1,
            FaultKind::AngleSensorNan(0),
            Reaction::Vent,
        ),
        (
            "spasm",
            1.5,
            FaultKind::Spasm(0, 1.0, 0.5),
            Reaction::VentNow,
        ),
    ];
    let c = SupervisorConfig::default();
    for period in [1e-4, 2e-4, 1e-3, 5e-3, 1e-2] {
        let bound = 2.0 * c.window + 2.0 * period + 1e-9;
        for (what, at, kind, reaction) in cases {
            let (log, rec) = first_trip(&profile, period, Fault { at, kind });
            let trip = log
                .trip()
                .unwrap_or_else(|| panic!("{what} at {period} s: no trip"));
            let latency = trip.time - at;
            assert!(
                latency > -1e-9 && latency <= bound,
                "{what} at {} ms: tripped {:.2} ms after the fault ({})",
                period * 1e3,
                latency * 1e3,
                trip.cause
            );
            assert_eq!(trip.reaction, reaction, "{what}: {}", trip.cause);
            // from the trip on: the supply is shut off and no valve charges
            let from = rec.rows.iter().position(|r| r.reaction.is_some()).unwrap();
            assert!(
                rec.rows[from..].iter().all(|r| r.shut_off
                    && r.applied
                        .iter()
                        .all(|v| *v != pamexo_model::ValveState::Charge)),
                "{what}"
            );
            assert!(
                log.unexcused().next().is_none(),
                "{what} at {} ms: {:?}",
                period * 1e3,
                log.breaches
            );
        }
    }
}

#[test]
fn fault_free_sessions_do_not_trip_at_any_allowed_period() {
    let profile = Profile::load("passive").unwrap();
    let request = Request::parse(EXAMPLE_REQUEST, "request").unwrap();
    let Answer::Plans(plans) = plan(&profile, &request, 1).unwrap() else {
        panic!("feasible");
    };
    for period in [1e-4, 3e-4, 1e-3, 3e-3, 1e-2] {
        let mut p = protocol(
            &profile,
            vec![exercise(request.direction, plans[0].settings)],
            vec![],
        );
        p.period = period;
        let (log, _) = run_mem(&p);
        assert!(
            log.trip().is_none(),
            "{} ms: {:?}",
            period * 1e3,
            log.trip()
        );
        assert!(log.completed);
    }
}

#[test]
fn the_checker_sees_what_a_double_fault_does() {
    // a spasm beyond the envelope with the dump valves stuck closed: the muscles empty through
    // their directional valves alone, and the stretched muscle's force breaks the torque limit
    // before they have. The program and the independent checker must both see the breach.
    let profile = Profile::load("passive").unwrap();
    let m1 = Settings::Mode1 {
        p_init: 5e5,
        actuation: 0.3,
        hold: 1.0,
    };
    let faults = vec![
        Fault {
            at: 0.5,
            kind: FaultKind::DumpStuck,
        },
        Fault {
            at: 1.5,
            kind: FaultKind::Spasm(0, -4.0, 0.3),
        },
    ];
    let dir = tempfile::tempdir().unwrap();
    let log = common::run_to(
        &protocol(&profile, vec![exercise(Direction::Flexion, m1)], faults),
        dir.path(),
    );
    let v = common::check(dir.path(), &profile);
    assert!(v.trip.is_some());
    assert!(v.torque_excess > 0.1, "the checker sees the breach: {v:?}");
    assert!(
        v.reported_breaches.iter().any(|b| b == "torque_fe"),
        "the program reported it as it happened: {:?}",
        v.reported_breaches
    );
    assert!(
        log.unexcused().any(|b| b.name == "torque_fe"),
        "{:?}",
        log.breaches
    );
    assert!(
        log.verdict().contains("LIMIT BREACHED"),
        "{}",
        log.verdict()
    );
}

#[test]
fn a_leak_is_accepted_up_to_the_fault_models_largest_and_refused_beyond_it() {
    let base = pamexo_therapy::session::EXAMPLE_PROTOCOL;
    let with = |area: &str| base.replace("leak_area_mm2 = 0.2", &format!("leak_area_mm2 = {area}"));
    assert!(Protocol::parse(&with("0.7"), "p.toml", None).is_ok());
    assert!(Protocol::parse(&with("1e-9"), "p.toml", None).is_ok());
    for bad in ["0.7001", "5.0", "0", "-0.1"] {
        let e = Protocol::parse(&with(bad), "p.toml", None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fault[0].leak_area_mm2") && e.contains("(0, 0.7] mm²"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn periods_outside_the_allowed_range_and_endless_protocols_are_refused() {
    let base = pamexo_therapy::session::EXAMPLE_PROTOCOL;
    for bad in ["1e-308", "5e-324", "0.05", "10.5", "-1"] {
        let text = base.replace("period_ms = 1.0", &format!("period_ms = {bad}"));
        let e = Protocol::parse(&text, "p.toml", None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.toml: session.period_ms") && e.contains("[0.1, 10]"),
            "{bad}: {e}"
        );
    }
    // under an hour of plant time but beyond 2e7 periods of 0.1 ms
    let text = base
        .replace("period_ms = 1.0", "period_ms = 0.1")
        .replace("repetitions = 2", "repetitions = 550");
    let e = Protocol::parse(&text, "p.toml", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("periods are allowed"), "{e}");
    // beyond an hour at any period
    let text = base.replace("repetitions = 2", "repetitions = 1000");
    let e = Protocol::parse(&text, "p.toml", None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("p.toml: exercise = ") && e.contains("at most 3600 s"),
        "{e}"
    );
    // a vanishing mode-2 frequency is refused at its own key, not as the period
    let text = base.replace("frequency_hz = 0.5", "frequency_hz = 1e-308");
    let e = Protocol::parse(&text, "p.toml", None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("exercise[1].mode2.frequency_hz = 0.00") || e.contains("mode2.frequency_hz"),
        "{e}"
    );
    assert!(
        !e.contains("session.period_ms") && e.contains("at most 3600 s"),
        "{e}"
    );
}
