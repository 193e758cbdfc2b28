//! Fault campaigns through the supervised session (the exhaustive and the randomised ones in the
//! full tier, `scripts/test-all.sh --full`; the double-fault one in both, larger in the full), checked by the independent checker of
//! `common` on the written trace and events: the exhaustive single-fault campaign (every fault
//! kind × muscle or DOF × profile × safe state × phase) and a seeded randomised campaign over
//! profiles, exercises, fault combinations and periods across the allowed range.

mod common;

use common::{check, protocol, run_to, Verdict};
use pamexo_therapy::planner::{Direction, Settings};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::session::Exercise;
use pamexo_therapy::supervisor::SupervisorConfig;
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn profiles() -> Vec<Profile> {
    common::test_profiles()
        .into_iter()
        .filter(|p| p.name != "k0-1nm")
        .collect()
}

fn exercise(direction: Direction, settings: Settings) -> Exercise {
    common::exercise(direction, settings, 0.3)
}

fn planned(profile: &Profile, direction: Direction) -> Settings {
    common::planned(profile, direction)
}

/// Longest time from a fault's exposure to the trip for magnitudes above the detection floor:
/// the supervisor's documented bound for the slowest such residual (one that reaches its
/// threshold in exactly one window), plus one period for sampling the exposure itself.
fn bound(period: f64) -> f64 {
    let c = SupervisorConfig::for_period(period);
    let slowest = c.pressure_residual / c.window;
    c.detection_bound(c.pressure_residual, slowest).unwrap() + period + 1e-9
}

/// When the fault became observable in the trace (None: never in this run).
fn exposure(fault: &Fault, trace: &[common::Sample], supply: f64) -> Option<f64> {
    let after = trace.iter().filter(|s| s.time >= fault.at - 1e-9);
    match fault.kind {
        FaultKind::ValveStuckOpen(m) | FaultKind::ValveStuckClosed(m) => {
            let mut after = after;
            after
                .find(|s| {
                    let p = s.pressure[m];
                    s.command[m] != s.actual[m]
                        && match (s.actual[m], s.command[m]) {
                            (1, _) => (p - supply).abs() > 0.1,
                            (0, 1) => supply - p > 0.1,
                            (0, -1) => p - 1.0 > 0.1,
                            _ => false,
                        }
                })
                .map(|s| s.time)
        }
        FaultKind::Leak(m, area) if area >= 0.05e-6 => {
            let mut after = after;
            after.find(|s| s.pressure[m] > 1.1).map(|s| s.time)
        }
        // below the floor of docs/therapy.md (0.02 to 0.05 mm² at 6 bar): not detectable
        FaultKind::Leak(..) => None,
        FaultKind::ShutoffStuck | FaultKind::DumpStuck => None,
        _ => Some(fault.at),
    }
}

struct Case {
    profile: Profile,
    direction: Direction,
    settings: Settings,
    period: f64,
    faults: Vec<Fault>,
    label: String,
}

struct Outcome {
    label: String,
    verdict: Verdict,
    latency: Vec<(String, Option<f64>, Option<f64>)>,
}

fn run_case(c: &Case) -> Outcome {
    let dir = tempfile::tempdir().unwrap();
    let p = protocol(
        &c.profile,
        c.period,
        vec![exercise(c.direction, c.settings)],
        c.faults.clone(),
    );
    let _ = run_to(&p, dir.path());
    let verdict = check(dir.path(), &c.profile);
    let trace = common::read_trace(dir.path());
    let supply = c.settings.p_init() / 1e5;
    let latency = c
        .faults
        .iter()
        .map(|f| {
            let exposed = exposure(f, &trace, supply);
            let latency = match (exposed, verdict.trip) {
                (Some(e), Some(t)) if t >= e - 1e-9 => Some(t - e),
                (Some(e), Some(t)) => Some(t - e), // tripped before: negative
                _ => None,
            };
            (f.kind.name().to_string(), exposed, latency)
        })
        .collect();
    Outcome {
        label: c.label.clone(),
        verdict,
        latency,
    }
}

fn run_all(cases: &[Case]) -> Vec<Outcome> {
    common::in_two(cases, run_case)
}

/// The done criteria on one outcome; returns what failed.
fn failures(o: &Outcome, period: f64, fault_free: bool) -> Vec<String> {
    let v = &o.verdict;
    let mut bad = common::limit_failures(v);
    if fault_free && v.trip.is_some() {
        bad.push(format!("a fault-free protocol tripped at {:?}", v.trip));
    }
    for (kind, exposed, latency) in &o.latency {
        if let (Some(_), Some(l)) = (exposed, latency) {
            if *l > bound(period) {
                bad.push(format!("{kind}: detected {:.1} ms after exposure", l * 1e3));
            }
        }
        if let (Some(e), None) = (exposed, latency) {
            bad.push(format!("{kind}: exposed at {e:.4} s, never detected"));
        }
    }
    // what the checker found beyond a limit, the program reported
    if v.torque_excess > 0.0 && !v.reported_breaches.iter().any(|b| b.starts_with("torque")) {
        bad.push("a torque breach the program did not report".into());
    }
    bad
}

/// One line of measured figures of a campaign (for docs/therapy.md).
fn figures(outcomes: &[Outcome]) -> String {
    let max = |f: &dyn Fn(&Verdict) -> f64| {
        outcomes
            .iter()
            .map(|o| f(&o.verdict))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut per_kind: std::collections::BTreeMap<String, (usize, f64)> = Default::default();
    for (kind, _, l) in outcomes.iter().flat_map(|o| &o.latency) {
        if let Some(l) = l {
            let e = per_kind.entry(kind.clone()).or_insert((0, 0.0));
            e.0 += 1;
            e.1 = e.1.max(*l);
        }
    }
    let kinds: Vec<String> = per_kind
        .iter()
        .map(|(k, (n, l))| format!("{k} {n} max {:.1} ms", l * 1e3))
        .collect();
    let no_spasm = outcomes
        .iter()
        .filter(|o| !o.label.to_lowercase().contains("spasm"))
        .map(|o| o.verdict.speed_excess_after_trip)
        .fold(0.0f64, f64::max);
    let fastest = outcomes
        .iter()
        .filter(|o| !o.label.to_lowercase().contains("spasm"))
        .max_by(|a, b| {
            a.verdict
                .speed_excess_after_trip
                .total_cmp(&b.verdict.speed_excess_after_trip)
        })
        .map_or(String::new(), |o| o.label.clone());
    format!(
        "speed beyond its limit after a trip in runs without a spasm {no_spasm:.1} deg/s [{fastest}]; closest torque to its limit {:+.4} N m; pressure {:+.2} mbar; range not excused {:.3} deg, excused by spasms up to {:.1} deg; speed beyond its limit before a trip {:.1} deg/s, after a trip in any run (a spasm's rebound included) {:.1} deg/s; detected: {}",
        max(&|v| v.torque_excess),
        max(&|v| v.pressure_excess) * 1e3,
        max(&|v| v.range_excess),
        max(&|v| v.excused_range),
        max(&|v| v.speed_excess_running),
        max(&|v| v.speed_excess_after_trip),
        kinds.join(", ")
    )
}

/// The single faults of the exhaustive campaign; `room[k]` is the patient's torque limit less
/// the largest device torque on DOF k while the spasm would act in the fault-free run (N·m), the
/// spasms' share of the envelope (`envelope::contained`).
/// Spasm torques: within the envelope of docs/therapy.md, 1 N m for every wrist and 2 N m for a
/// wrist with stiffness, at most `room`. A stronger spasm drives the wrist where a stretched
/// muscle's passive tension alone, at atmospheric pressure, exceeds the limit: no valve changes
/// that (the sweep there shows it).
fn single_faults(
    settings: &Settings,
    dof: usize,
    room: [f64; 2],
    stiffness: f64,
) -> Vec<FaultKind> {
    let p = settings.p_init();
    let mut out = Vec::new();
    for m in 0..4 {
        out.push(FaultKind::ValveStuckOpen(m));
        out.push(FaultKind::ValveStuckClosed(m));
        out.push(FaultKind::Leak(m, 0.2e-6));
        // below the detection floor: never detected, and it must break nothing
        out.push(FaultKind::Leak(m, 0.01e-6));
    }
    out.push(FaultKind::SupplyJump((p + 1e5).min(8e5)));
    out.push(FaultKind::SupplyJump(p - 1.5e5));
    for k in 0..2 {
        out.push(FaultKind::AngleSensorFrozen(k));
        out.push(FaultKind::AngleSensorNan(k));
    }
    for k in [dof, 1 - dof] {
        let mut magnitudes: Vec<f64> = Vec::new();
        for m in [1.0f64, 2.0] {
            if m > 1.0 && stiffness == 0.0 {
                continue; // beyond the envelope of a wrist without stiffness (docs/therapy.md)
            }
            // at the envelope's edge where it is narrower; below twice the detection
            // threshold a spasm is hardly a fault
            let m = m.min(room[k]);
            if m >= 2.0 * pamexo_therapy::supervisor::EXTERNAL_TORQUE_N_M
                && !magnitudes.contains(&m)
            {
                magnitudes.push(m);
            }
        }
        for tq in magnitudes.iter().flat_map(|&m| [-m, m]) {
            out.push(FaultKind::Spasm(k, tq, SPASM_S));
        }
    }
    out.push(FaultKind::ShutoffStuck);
    out.push(FaultKind::DumpStuck);
    out
}

#[test]
#[ignore = "the full tier: 1,212 runs (scripts/test-all.sh --full)"]
fn exhaustive_single_fault_campaign_keeps_every_limit() {
    let mut cases = Vec::new();
    for profile in profiles() {
        for direction in [Direction::Flexion, Direction::Ulnar] {
            let settings = planned(&profile, direction);
            let dry = tempfile::tempdir().unwrap();
            let _ = run_to(
                &protocol(&profile, 1e-3, vec![exercise(direction, settings)], vec![]),
                dry.path(),
            );
            let dry = common::read_trace(dry.path());
            let dof = if direction == Direction::Flexion {
                0
            } else {
                1
            };
            let actuation = match settings {
                Settings::Mode1 { actuation, .. } => actuation,
                _ => 0.3,
            };
            // phases: the antagonist exhausting; the hold (every valve blocked)
            for (phase, at) in [
                ("exhaust", 1.0 + 0.5 * actuation),
                ("hold", 1.0 + actuation + 0.2),
            ] {
                let room = [0, 1].map(|k| {
                    let during = dry
                        .iter()
                        .filter(|s| s.time >= at && s.time <= at + SPASM_S);
                    profile.torque_limit - during.map(|s| s.torque[k].abs()).fold(0.0, f64::max)
                });
                eprintln!(
                    "exhaustive campaign: {} {} at {phase}: room for spasms (the limit less the device's torque) {:.3} (fe), {:.3} (ru) N m",
                    profile.name,
                    direction.name(),
                    room[0],
                    room[1]
                );
                for kind in single_faults(
                    &settings,
                    dof,
                    room,
                    profile
                        .least_stiffness(1 - dof)
                        .min(profile.least_stiffness(dof)),
                ) {
                    cases.push(Case {
                        label: format!(
                            "{} {} {} {} at {phase}",
                            profile.name,
                            profile.safe_state.name(),
                            direction.name(),
                            match kind {
                                FaultKind::Spasm(k, t, d) => format!("spasm ({k}, {t} N m, {d} s)"),
                                _ => kind.name().to_string(),
                            }
                        ),
                        profile: profile.clone(),
                        direction,
                        settings,
                        period: 1e-3,
                        faults: vec![Fault { at, kind }],
                    });
                }
            }
        }
    }
    // PAMEXO_EXHAUSTIVE_ONLY=TEXT runs only the cases whose label contains TEXT (to look at
    // one failure); the count is not asserted then
    let only = std::env::var("PAMEXO_EXHAUSTIVE_ONLY").ok();
    cases.retain(|c| only.as_ref().is_none_or(|o| c.label.contains(o.as_str())));
    let outcomes = run_all(&cases);
    let mut bad = Vec::new();
    for o in &outcomes {
        for f in failures(o, 1e-3, false) {
            bad.push(format!("{}: {f}", o.label));
        }
    }
    let detected = outcomes
        .iter()
        .flat_map(|o| &o.latency)
        .filter(|l| l.2.is_some())
        .count();
    let undetectable = outcomes
        .iter()
        .flat_map(|o| &o.latency)
        .filter(|l| l.1.is_none())
        .count();
    eprintln!(
        "exhaustive campaign: {} runs, {detected} faults detected, {undetectable} never exposed (undetectable by nature in that run)",
        outcomes.len()
    );
    eprintln!("exhaustive campaign figures: {}", figures(&outcomes));
    assert!(only.is_some() || outcomes.len() >= 300);
    common::assert_no_failures(&bad);
}

/// Duration of the exhaustive campaign's spasms, s.
const SPASM_S: f64 = 0.3;

/// A random fault at a time in [0, horizon) s.
fn random_fault(rng: &mut ChaCha8Rng, horizon: f64, p_init: f64, spasm_max: f64) -> Fault {
    let at = rng.gen_range(0.0..horizon);
    let kind = common::random_kind(rng, p_init, |rng, k| {
        Some(FaultKind::Spasm(
            k,
            rng.gen_range(0.2..spasm_max) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 },
            rng.gen_range(0.05..0.5),
        ))
    })
    .expect("a spasm is always drawn");
    Fault { at, kind }
}

/// The double faults that defeat a primary element and its backup at once: a valve stuck in
/// charge with the shut-off valve stuck open; a spasm with the dump valves stuck closed.
fn defeats_backup(faults: &[Fault]) -> bool {
    let has = |f: fn(&FaultKind) -> bool| faults.iter().any(|x| f(&x.kind));
    (has(|k| matches!(k, FaultKind::ValveStuckOpen(_)))
        && has(|k| matches!(k, FaultKind::ShutoffStuck)))
        || (has(|k| matches!(k, FaultKind::Spasm(..)))
            && has(|k| matches!(k, FaultKind::DumpStuck)))
}

#[test]
#[ignore = "the full tier: 320 protocols (scripts/test-all.sh --full)"]
fn randomised_campaign_over_profiles_faults_and_periods_keeps_every_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(20261214);
    let profiles = profiles();
    let directions = [
        Direction::Flexion,
        Direction::Extension,
        Direction::Radial,
        Direction::Ulnar,
    ];
    // the plans, once per profile and direction
    let mut plans = Vec::new();
    for (j, p) in profiles.iter().enumerate() {
        for (d, dir) in directions.iter().enumerate() {
            if j % 2 == 0 {
                plans.push(((j, d), planned(p, *dir)));
            } else {
                // the block variant plans as its exhaust twin (the safe state does not plan)
                let twin = plans.iter().find(|x| x.0 == (j - 1, d)).unwrap().1;
                plans.push(((j, d), twin));
            }
        }
    }
    let mut cases = Vec::new();
    let mut fault_free = Vec::new();
    while cases.len() < 320 {
        let j = rng.gen_range(0..profiles.len());
        let d = rng.gen_range(0..directions.len());
        let settings = plans.iter().find(|x| x.0 == (j, d)).unwrap().1;
        let profile = profiles[j].clone();
        let period = 10f64.powf(rng.gen_range(-4.0f64..=-2.0));
        let n = [0, 0, 1, 1, 1, 1, 2, 2, 3, 3][rng.gen_range(0..10)];
        let stiff = profile.least_stiffness(0).min(profile.least_stiffness(1)) > 0.0;
        let spasm_max = if stiff { 2.0f64 } else { 1.0 }.min(profile.torque_limit);
        let horizon = 1.0 + settings.schedule_length();
        let faults: Vec<Fault> = (0..n)
            .map(|_| random_fault(&mut rng, horizon, settings.p_init(), spasm_max))
            .collect();
        if defeats_backup(&faults) {
            continue;
        }
        fault_free.push(faults.is_empty());
        cases.push(Case {
            label: format!(
                "#{} {} {} {} at {:.3} ms: {:?}",
                cases.len(),
                profile.name,
                profile.safe_state.name(),
                directions[d].name(),
                period * 1e3,
                faults
            ),
            profile,
            direction: directions[d],
            settings,
            period,
            faults,
        });
    }
    let outcomes = run_all(&cases);
    let mut bad = Vec::new();
    for ((o, c), free) in outcomes.iter().zip(&cases).zip(&fault_free) {
        for f in failures(o, c.period, *free) {
            bad.push(format!("{}: {f}", o.label));
        }
    }
    let free = fault_free.iter().filter(|f| **f).count();
    eprintln!(
        "randomised campaign: {} protocols ({free} fault-free), periods 0.1 to 10 ms",
        outcomes.len()
    );
    eprintln!("randomised campaign figures: {}", figures(&outcomes));
    assert!(outcomes.len() >= 300 && free >= 30);
    common::assert_no_failures(&bad);
}

/// Every pair of single faults (the kinds of the exhaustive campaign, one muscle or DOF of each
/// where the kind has several) on the passive profile with both safe states, flexion, both
/// injected while the antagonist exhausts. Two faults are outside the single-fault promise, so
/// the test does not ask for no breach: it asks that the checker's breaches are the program's,
/// and prints the pairs that breach (docs/therapy.md lists them and why).
#[test]
fn double_fault_campaign_reports_every_breach() {
    let kinds = |settings: &Settings| -> Vec<FaultKind> {
        let p = settings.p_init();
        vec![
            FaultKind::ValveStuckOpen(0),
            FaultKind::ValveStuckOpen(1),
            FaultKind::ValveStuckClosed(0),
            FaultKind::ValveStuckClosed(1),
            FaultKind::Leak(0, 0.2e-6),
            FaultKind::Leak(1, 0.2e-6),
            FaultKind::SupplyJump((p + 1e5).min(8e5)),
            FaultKind::SupplyJump(p - 1.5e5),
            FaultKind::AngleSensorFrozen(0),
            FaultKind::AngleSensorNan(0),
            FaultKind::Spasm(0, 1.0, 0.3),
            FaultKind::Spasm(0, -1.0, 0.3),
            FaultKind::ShutoffStuck,
            FaultKind::DumpStuck,
        ]
    };
    let mut cases = Vec::new();
    // the full tier (PAMEXO_FULL=1) adds the stiff and healthy profiles
    let full = std::env::var_os("PAMEXO_FULL").is_some();
    for profile in profiles().into_iter().take(if full { 6 } else { 2 }) {
        let settings = planned(&profile, Direction::Flexion);
        let actuation = match settings {
            Settings::Mode1 { actuation, .. } => actuation,
            _ => 0.3,
        };
        let at = 1.0 + 0.5 * actuation;
        let list = kinds(&settings);
        for (i, a) in list.iter().enumerate() {
            for b in &list[i + 1..] {
                cases.push(Case {
                    label: format!(
                        "{} {}: {} {:?} + {} {:?}",
                        profile.name,
                        profile.safe_state.name(),
                        a.name(),
                        a,
                        b.name(),
                        b
                    ),
                    profile: profile.clone(),
                    direction: Direction::Flexion,
                    settings,
                    period: 1e-3,
                    faults: vec![Fault { at, kind: *a }, Fault { at, kind: *b }],
                });
            }
        }
    }
    let outcomes = run_all(&cases);
    let mut breaching = Vec::new();
    let mut unreported = Vec::new();
    for o in &outcomes {
        let v = &o.verdict;
        let speed = v.speed_excess_running.max(v.speed_excess_after_trip);
        if v.torque_excess > 0.0
            || v.pressure_excess > 0.005
            || v.range_excess > 0.0
            || speed > 1e-9
        {
            breaching.push(format!(
                "| {} | {:+.3} N m | {:+.2} mbar | {:.2} deg | {:+.1} deg/s |",
                o.label,
                v.torque_excess,
                v.pressure_excess * 1e3,
                v.range_excess,
                speed
            ));
            if v.reported_breaches.is_empty() {
                unreported.push(o.label.clone());
            }
        }
    }
    eprintln!(
        "double-fault campaign: {} pairs, {} breach a limit:\n{}",
        outcomes.len(),
        breaching.len(),
        breaching.join("\n")
    );
    assert!(outcomes.len() >= 150);
    assert!(
        unreported.is_empty(),
        "breaches not reported: {unreported:?}"
    );
}
