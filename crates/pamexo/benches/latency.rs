//! `cargo bench --bench latency`: the supervisor's detection latency per fault kind and
//! magnitude, in plant time (not wall time), at the periods 0.1, 1 and 10 ms; the detection
//! floor of a leak; and the spasm envelope (peak muscle torque against the spasm's torque).
//!
//! Each fault is injected at 24 seeded random instants of a phase where it is observable (a
//! stuck valve while its valve is commanded away from the stuck state, a leak or a spasm
//! during the hold), on the passive profile's top plan of 5 degrees of flexion. The latency is
//! the first trip's time minus the injection time; the bound printed beside it is
//! W + T + thr / r for the smallest magnitude, and the campaign tests check 2 W + 2 T.

use pamexo_therapy::planner::{plan, Answer, Direction, Request, Settings, EXAMPLE_REQUEST};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::record::MemoryRecorder;
use pamexo_therapy::session::{run, Exercise, Pacing, Protocol};
use pamexo_therapy::supervisor::SupervisorConfig;
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::AtomicUsize;

fn protocol(profile: &Profile, settings: Settings, period: f64, faults: Vec<Fault>) -> Protocol {
    Protocol {
        profile: profile.clone(),
        period,
        pacing: Pacing::Fast,
        precharge: 1.0,
        settle: 0.3,
        exercises: vec![Exercise {
            name: "bench".into(),
            direction: Direction::Flexion,
            settings,
            repetitions: 1,
            rest: 0.2,
        }],
        faults,
    }
}

fn trip_time(p: &Protocol) -> Option<f64> {
    let mut rec = MemoryRecorder::default();
    let log = run(p, &mut rec, &AtomicUsize::new(0)).unwrap();
    log.trip().map(|t| t.time)
}

fn quantiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.9), v[v.len() - 1])
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let draws = if quick { 6 } else { 24 };
    let profile = Profile::load("passive").unwrap();
    let request = Request::parse(EXAMPLE_REQUEST, "r").unwrap();
    let Answer::Plans(plans) = plan(&profile, &request, 1).unwrap() else {
        panic!("feasible")
    };
    let settings = plans[0].settings;
    let Settings::Mode1 {
        actuation,
        hold,
        p_init,
    } = settings
    else {
        panic!("the top plan is mode 1")
    };
    let exhaust = (1.0 + 0.1 * actuation, 1.0 + 0.9 * actuation);
    let holding = (1.0 + actuation + 0.05, 1.0 + actuation + 0.8 * hold);
    let c = SupervisorConfig::default();
    println!(
        "detection latency, plant time (ms): passive profile, {}",
        settings.describe()
    );
    println!("| fault | magnitude | period (ms) | n | median | p90 | max | bound 2W+2T |");
    println!("|---|---|---|---|---|---|---|---|");
    let kinds: Vec<(&str, String, FaultKind, (f64, f64))> = vec![
        (
            "valve_stuck_open",
            "fe_ext".into(),
            FaultKind::ValveStuckOpen(0),
            exhaust,
        ),
        (
            "valve_stuck_closed",
            "fe_ext".into(),
            FaultKind::ValveStuckClosed(0),
            exhaust,
        ),
        (
            "leak",
            "0.05 mm²".into(),
            FaultKind::Leak(1, 0.05e-6),
            holding,
        ),
        (
            "leak",
            "0.5 mm²".into(),
            FaultKind::Leak(1, 0.5e-6),
            holding,
        ),
        (
            "supply_jump",
            "+0.3 bar".into(),
            FaultKind::SupplyJump(p_init + 0.3e5),
            holding,
        ),
        (
            "angle_sensor_frozen",
            "fe".into(),
            FaultKind::AngleSensorFrozen(0),
            holding,
        ),
        (
            "angle_sensor_nan",
            "fe".into(),
            FaultKind::AngleSensorNan(0),
            holding,
        ),
        (
            "spasm",
            "0.2 N m".into(),
            FaultKind::Spasm(0, 0.2, 0.3),
            holding,
        ),
        (
            "spasm",
            "2 N m".into(),
            FaultKind::Spasm(0, 2.0, 0.3),
            holding,
        ),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (name, magnitude, kind, (a, b)) in &kinds {
        for period in [1e-4, 1e-3, 1e-2] {
            let mut lat = Vec::new();
            let mut missed = 0;
            for _ in 0..draws {
                let at = rng.gen_range(*a..*b);
                match trip_time(&protocol(
                    &profile,
                    settings,
                    period,
                    vec![Fault { at, kind: *kind }],
                )) {
                    Some(t) => lat.push((t - at) * 1e3),
                    None => missed += 1,
                }
            }
            let (m, p90, max) = quantiles(lat.clone());
            println!(
                "| {name} | {magnitude} | {} | {}{} | {m:.1} | {p90:.1} | {max:.1} | {:.0} |",
                period * 1e3,
                lat.len(),
                if missed > 0 {
                    format!(" ({missed} missed)")
                } else {
                    String::new()
                },
                (2.0 * c.window + 2.0 * period) * 1e3
            );
        }
    }

    // the detection floor of a leak: the smallest area caught during a 0.8 s hold
    println!("\nleak during the hold (1 ms period): area (mm²) -> detected after (ms)");
    for area in [0.001, 0.002, 0.005, 0.01, 0.02, 0.05] {
        let at = holding.0;
        let t = trip_time(&protocol(
            &profile,
            settings,
            1e-3,
            vec![Fault {
                at,
                kind: FaultKind::Leak(1, area * 1e-6),
            }],
        ));
        println!(
            "  {area:>6} -> {}",
            t.map_or(
                "not detected (below the floor; a leak only lowers a pressure)".into(),
                |t| format!("{:.1}", (t - at) * 1e3)
            )
        );
    }

    // the spasm envelope: the peak muscle torque when a spasm of each torque hits the hold
    println!("\nspasm envelope (1 ms period, 0.3 s step on fe during the hold): spasm torque (N m) -> peak muscle torque (N m) per profile");
    for name in ["passive", "stiff", "healthy"] {
        let p = Profile::load(name).unwrap();
        let Answer::Plans(pl) = plan(&p, &request, 1).unwrap() else {
            continue;
        };
        let s = pl[0].settings;
        let act = match s {
            Settings::Mode1 { actuation, .. } => actuation,
            _ => 0.3,
        };
        let mut line = format!("  {name:<8} (limit {:.1}):", p.torque_limit);
        for tq in [0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0] {
            let mut worst: f64 = 0.0;
            for sign in [-1.0, 1.0] {
                let proto = protocol(
                    &p,
                    s,
                    1e-3,
                    vec![Fault {
                        at: 1.0 + act + 0.2,
                        kind: FaultKind::Spasm(0, sign * tq, 0.3),
                    }],
                );
                let mut rec = MemoryRecorder::default();
                let log = run(&proto, &mut rec, &AtomicUsize::new(0)).unwrap();
                worst = worst.max(log.peaks.torque);
            }
            line += &format!(" {tq}->{worst:.2}");
        }
        println!("{line}");
    }
}
