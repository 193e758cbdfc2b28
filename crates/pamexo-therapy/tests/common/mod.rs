//! An independent limit checker for supervised sessions: it reads only the written
//! `trace.csv` and `events.jsonl` (and the limits of the profile the test chose), never the
//! program's own verdict or ledger.

#![allow(dead_code)]

use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::record::FileRecorder;
use pamexo_therapy::session::{run, Exercise, Pacing, Protocol, SessionLog};
use pamexo_therapy::Profile;
use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::AtomicUsize;

/// Muscle torque toward an excursion that still counts as none, N m.
pub const NO_TORQUE: f64 = 0.01;

pub fn protocol(
    profile: &Profile,
    period: f64,
    exercises: Vec<Exercise>,
    faults: Vec<Fault>,
) -> Protocol {
    Protocol {
        profile: profile.clone(),
        period,
        pacing: Pacing::Fast,
        precharge: 1.0,
        settle: 1.0,
        exercises,
        faults,
    }
}

/// One repetition of `settings` in `direction`, resting `rest` s.
pub fn exercise(
    direction: pamexo_therapy::planner::Direction,
    settings: pamexo_therapy::planner::Settings,
    rest: f64,
) -> Exercise {
    Exercise {
        name: "test".into(),
        direction,
        settings,
        repetitions: 1,
        rest,
    }
}

/// The test profiles: the three built-ins, a passive wrist without stiffness (`passive-k0`), a
/// passive wrist with a low torque limit (0.63 N m, `passive-low`), each with both safe states,
/// and a wrist without stiffness with a 1 N m limit (`k0-1nm`).
pub fn test_profiles() -> Vec<Profile> {
    let mut out = Vec::new();
    for name in ["passive", "stiff", "healthy", "passive-k0", "passive-low"] {
        let base = pamexo_therapy::profile::builtin(name.split('-').next().unwrap()).unwrap();
        let text = match name {
            "passive-k0" => base.replace(
                "wrist_stiffness_n_m_per_rad = 3.0",
                "wrist_stiffness_n_m_per_rad = 0.0",
            ),
            "passive-low" => base.replace("torque_limit_n_m = 4.0 ", "torque_limit_n_m = 0.63 "),
            _ => base.to_string(),
        }
        .replace("name = \"passive\"", &format!("name = \"{name}\""));
        for safe in ["exhaust", "block"] {
            let t = text
                .replace("safe_state = \"exhaust\"", "safe_state = \"SAFE\"")
                .replace("safe_state = \"block\"", "safe_state = \"SAFE\"")
                .replace("SAFE", safe);
            out.push(Profile::parse(&t, name).unwrap());
        }
    }
    out.push(Profile::parse(K0_1NM, "k0-1nm").unwrap());
    out
}

/// A wrist without stiffness, lightly damped, with a 1 N m limit and a narrow range.
const K0_1NM: &str = include_str!("../data/k0-1nm.toml");

/// The top plan of 5 degrees in `direction` for `profile`.
pub fn planned(
    profile: &Profile,
    direction: pamexo_therapy::planner::Direction,
) -> pamexo_therapy::planner::Settings {
    use pamexo_therapy::planner::{plan, Answer, Request};
    let text = format!(
        "[request]\ndirection = \"{}\"\nangle_deg = 5.0\ntolerance_deg = 1.0\n",
        direction.name()
    );
    match plan(profile, &Request::parse(&text, "r").unwrap(), 1).unwrap() {
        Answer::Plans(p) => p[0].settings,
        Answer::Infeasible { reason, .. } => panic!("{}: {reason}", profile.name),
    }
}

/// `f` over `cases` on two threads (the machine's two cores), in order.
pub fn in_two<C: Sync, O: Send>(cases: &[C], f: impl Fn(&C) -> O + Sync) -> Vec<O> {
    let chunks: Vec<&[C]> = cases.chunks(cases.len().div_ceil(2).max(1)).collect();
    let f = &f;
    std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .iter()
            .map(|chunk| s.spawn(move || chunk.iter().map(f).collect::<Vec<_>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    })
}

/// Runs a protocol on the simulated plant, writing into `dir`.
pub fn run_to(protocol: &Protocol, dir: &Path) -> SessionLog {
    let mut rec = FileRecorder::create(dir).unwrap();
    run(protocol, &mut rec, &AtomicUsize::new(0)).unwrap()
}

/// One parsed trace row (degrees and bar as written).
pub struct Sample {
    pub time: f64,
    pub angle: [f64; 2],
    pub rate: [f64; 2],
    pub torque: [f64; 2],
    pub external: [f64; 2],
    pub pressure: [f64; 4],
    pub force: [f64; 4],
    pub command: [i8; 4],
    pub actual: [i8; 4],
}

pub fn read_trace(dir: &Path) -> Vec<Sample> {
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col: HashMap<&str, usize> = header.iter().enumerate().map(|(i, h)| (*h, i)).collect();
    let m = ["fe_ext", "fe_flex", "ru_uln", "ru_rad"];
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let x = |name: &str| -> f64 { f[col[name]].parse().unwrap() };
            let code = |name: String| -> i8 { f[col[name.as_str()]].parse().unwrap() };
            Sample {
                time: x("time_s"),
                angle: [x("theta_fe_deg"), x("theta_ru_deg")],
                rate: [x("omega_fe_deg_per_s"), x("omega_ru_deg_per_s")],
                torque: [x("torque_fe_n_m"), x("torque_ru_n_m")],
                external: [x("external_fe_n_m"), x("external_ru_n_m")],
                pressure: m.map(|n| x(&format!("p_{n}_bar_abs"))),
                force: m.map(|n| x(&format!("force_{n}_n"))),
                command: m.map(|n| code(format!("command_{n}_state"))),
                actual: m.map(|n| code(format!("actual_{n}_state"))),
            }
        })
        .collect()
}

pub fn read_events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// What the checker found in one run.
#[derive(Debug, Default, Clone)]
pub struct Verdict {
    /// Largest |torque| beyond min(4 N m, the patient's limit), N m (<= 0: inside).
    pub torque_excess: f64,
    /// Largest pressure beyond the patient's maximum, bar.
    pub pressure_excess: f64,
    /// Largest muscle force beyond the device's 300 N, N (<= 0: inside).
    pub force_excess: f64,
    /// Largest departure from the range not excused by a spasm, deg.
    pub range_excess: f64,
    /// Largest departure from the range excused by a spasm, deg.
    pub excused_range: f64,
    /// Largest speed beyond the limit, deg/s, before any trip / after the first trip.
    pub speed_excess_running: f64,
    pub speed_excess_after_trip: f64,
    /// Time of the first trip, s.
    pub trip: Option<f64>,
    /// Injection times of the faults (from the events).
    pub injected: Vec<f64>,
    /// Breaches the program reported (breach_start events).
    pub reported_breaches: Vec<String>,
    /// Whether the session completed.
    pub completed: bool,
}

/// Checks every limit of `profile` on the written trace and events of `dir`.
pub fn check(dir: &Path, profile: &Profile) -> Verdict {
    let trace = read_trace(dir);
    let events = read_events(dir);
    let mut v = Verdict {
        torque_excess: f64::NEG_INFINITY,
        pressure_excess: f64::NEG_INFINITY,
        force_excess: f64::NEG_INFINITY,
        ..Verdict::default()
    };
    for e in &events {
        match e["event"].as_str().unwrap() {
            "trip" => v.trip = v.trip.or(e["time_s"].as_f64()),
            "fault_injected" => v.injected.push(e["time_s"].as_f64().unwrap()),
            "breach_start" => v
                .reported_breaches
                .push(e["limit"].as_str().unwrap().to_string()),
            "session_end" => v.completed = e["completed"].as_bool().unwrap(),
            _ => {}
        }
    }
    let torque_limit = profile.torque_limit.min(4.0);
    let p_max = profile.max_pressure / 1e5;
    let v_max = profile.max_speed.to_degrees();
    // an excursion is excused when an external torque toward it started it and the muscles
    // never push toward it
    let mut excusing = [false; 2];
    let mut outside = [false; 2];
    for s in &trace {
        v.torque_excess = v
            .torque_excess
            .max(s.torque[0].abs().max(s.torque[1].abs()) - torque_limit);
        for p in s.pressure {
            v.pressure_excess = v.pressure_excess.max(p - p_max);
        }
        for f in s.force {
            v.force_excess = v.force_excess.max(f - 300.0);
        }
        for k in 0..2 {
            let (lo, hi) = (
                profile.range[k].0.to_degrees(),
                profile.range[k].1.to_degrees(),
            );
            let a = s.angle[k];
            let (excess, dir) = if a < lo {
                (lo - a, -1.0)
            } else {
                (a - hi, 1.0)
            };
            if excess > 0.0 {
                let device_clear = s.torque[k] * dir <= NO_TORQUE;
                let pushed = s.external[k] * dir > 0.0;
                excusing[k] = if outside[k] {
                    excusing[k] && device_clear
                } else {
                    pushed && device_clear
                };
                outside[k] = true;
                if excusing[k] {
                    v.excused_range = v.excused_range.max(excess);
                } else {
                    v.range_excess = v.range_excess.max(excess);
                }
            } else {
                excusing[k] = false;
                outside[k] = false;
            }
            let w = s.rate[k].abs() - v_max;
            let spasm = s.external[k] != 0.0;
            if !spasm {
                match v.trip {
                    Some(t) if s.time >= t => {
                        v.speed_excess_after_trip = v.speed_excess_after_trip.max(w)
                    }
                    _ => v.speed_excess_running = v.speed_excess_running.max(w),
                }
            }
        }
    }
    v
}

/// What a verdict breaks of the torque, pressure (+5 mbar), 300 N and range limits (the range
/// outside the spasm rule), in words; empty when every limit held.
pub fn limit_failures(v: &Verdict) -> Vec<String> {
    let mut bad = Vec::new();
    if v.torque_excess > 0.0 {
        bad.push(format!(
            "torque beyond the limit by {:.4} N m",
            v.torque_excess
        ));
    }
    if v.pressure_excess > 0.005 {
        bad.push(format!(
            "pressure beyond the limit by {:.2} mbar",
            v.pressure_excess * 1e3
        ));
    }
    if v.force_excess > 0.0 {
        bad.push(format!(
            "a muscle force beyond 300 N by {:.1} N",
            v.force_excess
        ));
    }
    if v.range_excess > 0.0 {
        bad.push(format!(
            "range left by {:.3} deg (not by a spasm)",
            v.range_excess
        ));
    }
    bad
}

/// A random single fault's kind (the spasm's drawn by `spasm`, on DOF `k`; None when no spasm
/// fits): each kind the device's fault model accepts, leaks within
/// [`pamexo_therapy::MAX_LEAK_AREA`], supply jumps of 0.3-2 bar either way from `p_init`.
#[allow(dead_code)]
pub fn random_kind(
    rng: &mut rand_chacha::ChaCha8Rng,
    p_init: f64,
    spasm: impl FnOnce(&mut rand_chacha::ChaCha8Rng, usize) -> Option<FaultKind>,
) -> Option<FaultKind> {
    use rand::Rng;
    let m = rng.gen_range(0..4);
    let k = rng.gen_range(0..2);
    Some(match rng.gen_range(0..10) {
        0 => FaultKind::ValveStuckOpen(m),
        1 => FaultKind::ValveStuckClosed(m),
        2 => FaultKind::Leak(m, rng.gen_range(0.05..=1.0) * pamexo_therapy::MAX_LEAK_AREA),
        3 => {
            let dp = rng.gen_range(0.3..2.0) * 1e5 * if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
            FaultKind::SupplyJump((p_init + dp).clamp(1.05e5, 8e5))
        }
        4 => FaultKind::AngleSensorFrozen(k),
        5 => FaultKind::AngleSensorNan(k),
        6 | 7 => return spasm(rng, k),
        8 => FaultKind::ShutoffStuck,
        _ => FaultKind::DumpStuck,
    })
}

/// Fails with every one of `bad` (a campaign's failed runs, one line each) unless it is empty.
#[allow(dead_code)]
pub fn assert_no_failures(bad: &[String]) {
    assert!(
        bad.is_empty(),
        "{} failures:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
