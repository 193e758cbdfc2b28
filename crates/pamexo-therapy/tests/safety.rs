//! Safety of planning and supervised sessions: plans keep their promises, every injected fault
//! ends in the safe state within one supervisor period, randomised protocols never break a limit.

use pamexo_therapy::planner::{plan, Answer, Direction, Request, Settings, EXAMPLE_REQUEST};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::profile::BUILTIN;
use pamexo_therapy::session::{run, Exercise, LogEvent, Pacing, Protocol, SessionLog};
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Torque may exceed its limit by at most this much (one period of growth), N m.
const TORQUE_MARGIN: f64 = 0.05;
/// The range of motion may be exceeded by at most this much after a trip (the joint coasts while
/// the safe state takes hold), rad. Measured by the randomised test below.
const ANGLE_MARGIN: f64 = 1.0 * std::f64::consts::PI / 180.0;

fn protocol(profile: &Profile, exercises: Vec<Exercise>, faults: Vec<Fault>) -> Protocol {
    Protocol {
        profile: profile.clone(),
        period: 1e-3,
        pacing: Pacing::Fast,
        precharge: 2.0,
        settle: 1.0,
        exercises,
        faults,
    }
}

fn exercise(direction: Direction, settings: Settings) -> Exercise {
    Exercise {
        name: "test".into(),
        direction,
        settings,
        repetitions: 1,
        rest: 0.5,
    }
}

fn dof_of(d: Direction) -> usize {
    if d.dof().0 == "fe" {
        0
    } else {
        1
    }
}

/// Every limit of the profile over a session log: (torque excess, angle excess, speed excess
/// while not tripped, pressure excess while not tripped).
fn excesses(log: &SessionLog) -> (f64, f64, f64, f64) {
    let p = &log.protocol.profile;
    let (mut t, mut a, mut w, mut pr) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for r in &log.rows {
        for k in 0..2 {
            t = t.max(r.torque[k].abs() - p.torque_limit);
            a = a
                .max(p.range[k].0 - r.angle[k])
                .max(r.angle[k] - p.range[k].1);
            if !r.tripped {
                w = w.max(r.rate[k].abs() - p.max_speed);
            }
        }
        if !r.tripped {
            for x in r.pressure {
                pr = pr.max(x - p.max_pressure - pamexo_therapy::PRESSURE_MARGIN_PA);
            }
        }
    }
    (t, a, w, pr)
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
            let log = run(&protocol(
                &profile,
                vec![exercise(request.direction, p.settings)],
                vec![],
            ))
            .unwrap();
            assert!(
                log.trip().is_none(),
                "{name}: {} tripped: {:?}",
                p.settings.describe(),
                log.trip()
            );
            let (t, a, w, pr) = excesses(&log);
            assert!(
                t <= 0.0 && a <= 0.0 && w <= 0.0 && pr <= 0.0,
                "{name}: {} breaks a limit: {t} {a} {w} {pr}",
                p.settings.describe()
            );
            // the supervised run reaches the target within tolerance, as the plan said
            let k = dof_of(request.direction);
            let sign = request.direction.dof().1;
            let peak = log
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

#[test]
fn every_injected_fault_reaches_the_safe_state_within_one_period() {
    let profile = Profile::load("passive").unwrap();
    let m1 = Settings::Mode1 {
        p_init: 6e5,
        actuation: 0.3,
        hold: 1.0,
    };
    // after a 2 s pre-charge: 2.0-2.3 s fe_ext exhausts, 2.3-3.3 s hold, 3.3-3.6 s re-charge
    let faults = [
        (
            "valve stuck open",
            Fault {
                at: 2.1,
                kind: FaultKind::ValveStuckOpen(0),
            },
        ),
        (
            "valve stuck closed",
            Fault {
                at: 2.1,
                kind: FaultKind::ValveStuckClosed(0),
            },
        ),
        (
            "supply jump",
            Fault {
                at: 3.35,
                kind: FaultKind::SupplyJump(7e5),
            },
        ),
        (
            "leak",
            Fault {
                at: 2.5,
                kind: FaultKind::Leak(1, 0.2e-6),
            },
        ),
        (
            "angle sensor frozen",
            Fault {
                at: 2.1,
                kind: FaultKind::AngleSensorFrozen(0),
            },
        ),
        (
            "angle sensor NaN",
            Fault {
                at: 2.1,
                kind: FaultKind::AngleSensorNan(0),
            },
        ),
        (
            "spasm",
            Fault {
                at: 2.5,
                kind: FaultKind::Spasm(0, 1.0, 0.5),
            },
        ),
    ];
    for (what, fault) in faults {
        let log = run(&protocol(
            &profile,
            vec![exercise(Direction::Flexion, m1)],
            vec![fault],
        ))
        .unwrap();
        let injected = log
            .events
            .iter()
            .find_map(|e| {
                if let LogEvent::Fault { time, .. } = e {
                    Some(*time)
                } else {
                    None
                }
            })
            .expect("fault logged");
        let trip = log.trip().unwrap_or_else(|| panic!("{what}: no trip"));
        let latency = trip.time - injected;
        assert!(
            latency > 0.0 && latency <= 1e-3 + 1e-9,
            "{what}: tripped {latency} s after the fault ({})",
            trip.cause
        );
        // from the trip on, every valve is in the safe state
        let row = log.rows.iter().position(|r| r.tripped).unwrap();
        assert!(
            log.rows[row..]
                .iter()
                .all(|r| r.applied.iter().all(|v| *v == profile.safe_state)),
            "{what}"
        );
        assert!(
            (log.rows[row].time - trip.time).abs() < 1e-9,
            "{what}: safe state applied in the period of the trip"
        );
        let (t, a, _, _) = excesses(&log);
        assert!(
            t <= TORQUE_MARGIN && a <= ANGLE_MARGIN,
            "{what}: torque excess {t}, angle excess {a}"
        );
        assert!(
            log.events.iter().any(|e| matches!(e, LogEvent::Trip(_))),
            "{what}: event in the log"
        );
    }
}

#[test]
fn randomised_protocols_never_break_a_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let directions = [
        Direction::Flexion,
        Direction::Extension,
        Direction::Radial,
        Direction::Ulnar,
    ];
    let mut trips = 0;
    let mut worst = (0.0f64, 0.0f64);
    for case in 0..24 {
        let profile = Profile::load(BUILTIN[rng.gen_range(0..3)]).unwrap();
        let p_max = profile.max_pressure / 1e5;
        let n = rng.gen_range(1..=2);
        let mut exercises = Vec::new();
        for _ in 0..n {
            let p_init = rng.gen_range(2.0..=p_max) * 1e5;
            let settings = if rng.gen_bool(0.5) {
                Settings::Mode1 {
                    p_init,
                    actuation: rng.gen_range(0.1..1.5),
                    hold: rng.gen_range(0.0..1.0),
                }
            } else {
                Settings::Mode2 {
                    p_init,
                    frequency: rng.gen_range(0.3..5.0),
                    cycles: rng.gen_range(1..=2),
                }
            };
            exercises.push(exercise(directions[rng.gen_range(0..4)], settings));
        }
        let faults = if rng.gen_bool(0.4) {
            let at = rng.gen_range(2.0..4.0);
            let kind = match rng.gen_range(0..4) {
                0 => FaultKind::Leak(rng.gen_range(0..4), 0.1e-6),
                1 => FaultKind::Spasm(rng.gen_range(0..2), rng.gen_range(-2.0..2.0), 0.3),
                2 => FaultKind::SupplyJump(8e5),
                _ => FaultKind::ValveStuckOpen(rng.gen_range(0..4)),
            };
            vec![Fault { at, kind }]
        } else {
            vec![]
        };
        let log = run(&protocol(&profile, exercises, faults)).unwrap();
        if log.trip().is_some() {
            trips += 1;
        }
        let (t, a, w, pr) = excesses(&log);
        worst = (worst.0.max(t), worst.1.max(a));
        assert!(
            t <= TORQUE_MARGIN,
            "case {case}: torque {t} N m over the limit"
        );
        assert!(
            a <= ANGLE_MARGIN,
            "case {case}: angle {} deg outside the range",
            a.to_degrees()
        );
        assert!(
            w <= 0.0 && pr <= 0.0,
            "case {case}: speed {w} or pressure {pr} over its limit while supervised"
        );
    }
    assert!(trips > 0, "the random cases exercise the supervisor");
    eprintln!(
        "worst excess over 24 random protocols: torque {:.4} N m, angle {:.3} deg; {trips} trips",
        worst.0,
        worst.1.to_degrees()
    );
}
