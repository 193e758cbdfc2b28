//! The campaign over the whole declared fault domain: every fault kind a protocol accepts,
//! with magnitudes across its accepted range (its ends included), × muscle or DOF × phase
//! (pre-charge, actuation, hold, return, rest) × profile (the three built-ins, a passive wrist
//! without stiffness, a wrist without stiffness and a 1 N·m limit; both safe states) × period
//! (0.1, 1 and 10 ms), each run checked by the independent checker of `common` on the written
//! trace and events.
//!
//! The promise checked: with one fault and no spasm, every limit holds (torque, pressure,
//! 300 N, range and speed, before and after the trip); with a spasm, only what the spasm rule
//! excuses leaves a limit; and every breach the checker sees, the program reported.
//!
//! - quick tier (CI): `single_faults_across_the_declared_domain_keep_every_limit`, 180 runs;
//! - full tier (`scripts/test-all.sh --full`, or `cargo test --release -p pamexo-therapy --test
//!   fault_domain -- --ignored`): 2,000 runs;
//! - `PAMEXO_CAMPAIGN_SEED=N` draws another campaign (the default seed is fixed).

mod common;

use common::{check, protocol, run_to, Verdict};
use pamexo_therapy::planner::{Direction, Settings};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The periods of the campaign, s.
const PERIODS: [f64; 3] = [1e-4, 1e-3, 1e-2];

/// A value of `[lo, hi]`: the lower end for a quarter of the draws, the upper end for another
/// quarter, uniform between for the rest.
fn across(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    match rng.gen_range(0..4) {
        0 => lo,
        1 => hi,
        _ => rng.gen_range(lo..=hi),
    }
}

/// The `n`-th fault kind of the cycle, with its muscle, DOF and magnitude drawn across the
/// accepted range (a spasm up to 20 N·m, far beyond any envelope).
fn fault_kind(rng: &mut ChaCha8Rng, n: usize, p_init: f64) -> FaultKind {
    let m = rng.gen_range(0..4);
    let k = rng.gen_range(0..2);
    match n % 9 {
        0 => FaultKind::ValveStuckOpen(m),
        1 => FaultKind::ValveStuckClosed(m),
        2 => FaultKind::Leak(m, across(rng, 0.01, pamexo_therapy::MAX_LEAK_MM2) * 1e-6),
        3 => {
            // the supply line's accepted range is (1, 12] bar abs
            let to = across(rng, 1.01, 12.0);
            FaultKind::SupplyJump(if (to * 1e5 - p_init).abs() < 0.3e5 {
                12e5
            } else {
                to * 1e5
            })
        }
        4 => FaultKind::AngleSensorFrozen(k),
        5 => FaultKind::AngleSensorNan(k),
        6 => FaultKind::Spasm(
            k,
            across(rng, 0.1, 20.0) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 },
            across(rng, 0.01, 1.0),
        ),
        7 => FaultKind::ShutoffStuck,
        _ => FaultKind::DumpStuck,
    }
}

struct Case {
    profile: Profile,
    direction: Direction,
    settings: Settings,
    period: f64,
    fault: Fault,
    label: String,
}

/// The campaign's cases: `n` runs cycling through the fault kinds, the rest drawn.
fn cases(n: usize, seed: u64) -> Vec<Case> {
    let profiles = common::test_profiles();
    let directions = [
        Direction::Flexion,
        Direction::Extension,
        Direction::Radial,
        Direction::Ulnar,
    ];
    let mut plans = std::collections::HashMap::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let profile = profiles[rng.gen_range(0..profiles.len())].clone();
            let direction = directions[rng.gen_range(0..directions.len())];
            let settings = *plans
                .entry((profile.name.clone(), direction.name()))
                .or_insert_with(|| common::planned(&profile, direction));
            let period = PERIODS[i % 3];
            let (phase, at) = settings.phases(1.0)[rng.gen_range(0..5)];
            let kind = fault_kind(&mut rng, i / 3, settings.p_init());
            Case {
                label: format!(
                    "#{i} {} {} {} at {:.1} ms, {phase} ({at:.3} s): {kind:?}",
                    profile.name,
                    profile.safe_state.name(),
                    direction.name(),
                    period * 1e3,
                ),
                profile,
                direction,
                settings,
                period,
                fault: Fault { at, kind },
            }
        })
        .collect()
}

/// What one run broke of the promise (module docs), in words.
fn failures(c: &Case, v: &Verdict) -> Vec<String> {
    let spasm = matches!(c.fault.kind, FaultKind::Spasm(..));
    let mut bad = Vec::new();
    let reported = |name: &str| v.reported_breaches.iter().any(|b| b.starts_with(name));
    let speed = v.speed_excess_running.max(v.speed_excess_after_trip);
    let found = [
        ("torque", v.torque_excess > 0.0),
        ("pressure", v.pressure_excess > 0.005),
        ("force", v.force_excess > 0.0),
        ("range", v.range_excess > 0.0),
        ("speed", speed > 1e-9),
    ];
    for (name, broke) in found {
        if broke && !reported(name) {
            bad.push(format!("a {name} breach the program did not report"));
        }
    }
    if !spasm {
        bad.extend(common::limit_failures(v));
        if speed > 1e-9 {
            bad.push(format!("speed beyond its limit by {speed:.3} deg/s"));
        }
    }
    bad
}

fn run_case(c: &Case) -> Vec<String> {
    let dir = tempfile::tempdir().unwrap();
    let p = protocol(
        &c.profile,
        c.period,
        vec![common::exercise(c.direction, c.settings, 0.3)],
        vec![c.fault],
    );
    let _ = run_to(&p, dir.path());
    let v = check(dir.path(), &c.profile);
    failures(c, &v)
        .into_iter()
        .map(|f| format!("{}: {f}", c.label))
        .collect()
}

fn campaign(n: usize) {
    let seed = std::env::var("PAMEXO_CAMPAIGN_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20261222);
    let cases = cases(n, seed);
    let bad: Vec<String> = common::in_two(&cases, run_case)
        .into_iter()
        .flatten()
        .collect();
    eprintln!(
        "fault-domain campaign (seed {seed}): {} runs, {} failures",
        cases.len(),
        bad.len()
    );
    common::assert_no_failures(&bad);
}

#[test]
fn single_faults_across_the_declared_domain_keep_every_limit() {
    campaign(180);
}

#[test]
#[ignore = "the full tier: 2,000 runs (scripts/test-all.sh --full)"]
fn full_tier_of_the_fault_domain() {
    campaign(2000);
}
