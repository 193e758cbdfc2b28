//! The largest leak the supervisor holds: for each test profile and period, the largest
//! effective leak area (mm²) in any muscle, at any of five phases of a planned 5-degree move
//! (pre-charge, actuation, hold, return, rest), after which no limit of the profile breaks.
//! Each (muscle, phase) is bisected over [0.05, 10] mm² (the session's own breach ledger); the
//! table prints, per profile and period, the least of those and where it is reached.
//!
//!     cargo run --release -p pamexo-therapy --example leak_limits [-- STEPS]
//!
//! `-- grid` instead runs every size of a grid over the accepted range (0.02 to 0.7 mm²) in
//! every case and prints those that break a limit; `-- probe ...` runs one case (any size).
//!
//! The figures set `safety.max_leak_area_mm2` (the device's fault model) and its period rule in
//! docs/therapy.md, "Leaks".

use pamexo_therapy::planner::{plan, Answer, Direction, Request, Settings};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::record::MemoryRecorder;
use pamexo_therapy::session::{run, Exercise, Pacing, Protocol};
use pamexo_therapy::Profile;
use std::sync::atomic::AtomicUsize;

/// A wrist without stiffness, lightly damped, with a 1 N·m limit (the campaigns' `k0-1nm`).
const K0: &str = include_str!("../tests/data/k0-1nm.toml");

fn profiles() -> Vec<Profile> {
    let mut out: Vec<Profile> = pamexo_therapy::profile::BUILTIN
        .iter()
        .map(|n| Profile::parse(pamexo_therapy::profile::builtin(n).unwrap(), n).unwrap())
        .collect();
    out.push(Profile::parse(K0, "k0-1nm").unwrap());
    out
}

fn planned(profile: &Profile, direction: Direction) -> Option<Settings> {
    let text = format!(
        "[request]\ndirection = \"{}\"\nangle_deg = 5.0\ntolerance_deg = 1.0\n",
        direction.name()
    );
    match plan(profile, &Request::parse(&text, "r").ok()?, 1).ok()? {
        Answer::Plans(p) => Some(p[0].settings),
        Answer::Infeasible { .. } => None,
    }
}

/// The profile's moves: the top plan of 5 degrees of flexion and of ulnar deviation, each as one
/// repetition (a move the planner cannot reach is left out).
fn moves(p: &Profile) -> Vec<Exercise> {
    [Direction::Flexion, Direction::Ulnar]
        .into_iter()
        .filter_map(|direction| {
            Some(Exercise {
                name: "move".into(),
                direction,
                settings: planned(p, direction)?,
                repetitions: 1,
                rest: 0.3,
            })
        })
        .collect()
}

/// `f` over `cases` on two threads (the machine's two cores), in order.
fn in_two<C: Sync, O: Send>(cases: &[C], f: impl Fn(&C) -> O + Sync) -> Vec<O> {
    let f = &f;
    std::thread::scope(|s| {
        let hs: Vec<_> = cases
            .chunks(cases.len().div_ceil(2).max(1))
            .map(|chunk| s.spawn(move || chunk.iter().map(f).collect::<Vec<_>>()))
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    })
}

/// The one-repetition protocol of `ex` at `period` with a leak of `area` m² from muscle `m` at
/// `at` s.
fn leaking(p: &Profile, period: f64, ex: &Exercise, (m, at, area): (usize, f64, f64)) -> Protocol {
    Protocol {
        profile: p.clone(),
        period,
        pacing: Pacing::Fast,
        precharge: 1.0,
        settle: 1.0,
        exercises: vec![ex.clone()],
        faults: vec![Fault {
            at,
            kind: FaultKind::Leak(m, area),
        }],
    }
}

/// Whether a leak of `area` m² from muscle `m` at `at` s breaks no limit.
fn held(p: &Profile, period: f64, ex: &Exercise, m: usize, at: f64, area: f64) -> bool {
    let protocol = leaking(p, period, ex, (m, at, area));
    let mut rec = MemoryRecorder::default();
    match run(&protocol, &mut rec, &AtomicUsize::new(0)) {
        Ok(log) => log.breaches.is_empty(),
        Err(_) => false,
    }
}

/// The largest area in [lo, hi] m² held, by `steps` bisections in log scale (lo when even lo
/// is not held, reported as 0).
fn largest(held: impl Fn(f64) -> bool, steps: usize) -> f64 {
    let (mut lo, mut hi) = (0.05e-6f64, 10e-6f64);
    if held(hi) {
        return hi;
    }
    if !held(lo) {
        return 0.0;
    }
    for _ in 0..steps {
        let mid = (lo * hi).sqrt();
        if held(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// `probe PROFILE DIRECTION PERIOD_MS MUSCLE PHASE AREA_MM2`: one case, its trip and breaches.
fn probe(a: &[String]) {
    let p = profiles()
        .into_iter()
        .find(|p| p.name == a[0])
        .expect("profile");
    let ex = moves(&p)
        .into_iter()
        .find(|e| e.direction.name() == a[1])
        .expect("a move of flexion or ulnar deviation that the planner reaches");
    let settings = ex.settings;
    let period: f64 = a[2].parse::<f64>().unwrap() * 1e-3;
    let m = pamexo_therapy::MUSCLES
        .iter()
        .position(|x| *x == a[3])
        .expect("muscle");
    let at = settings
        .phases(1.0)
        .iter()
        .find(|x| x.0 == a[4])
        .expect("phase")
        .1;
    let area: f64 = a[5].parse::<f64>().unwrap() * 1e-6;
    let protocol = leaking(&p, period, &ex, (m, at, area));
    let mut rec = MemoryRecorder::default();
    let log = run(&protocol, &mut rec, &AtomicUsize::new(0)).unwrap();
    println!("{settings:?} fault at {at}");
    for e in &log.events {
        println!("{e:?}");
    }
}

/// `grid`: every leak size of a grid over the accepted range, in every muscle, at every phase,
/// profile, move and period; prints each case that breaks a limit and the count.
fn grid() {
    let sizes = [
        0.02,
        0.05,
        0.1,
        0.2,
        0.35,
        0.5,
        0.6,
        pamexo_therapy::MAX_LEAK_MM2,
    ];
    let mut cases = Vec::new();
    for p in profiles() {
        for ex in moves(&p) {
            for period in [1e-4, 1e-3, 1e-2] {
                for m in 0..4 {
                    for (phase, at) in ex.settings.phases(1.0) {
                        for a in sizes {
                            cases.push((p.clone(), ex.clone(), period, m, phase, at, a));
                        }
                    }
                }
            }
        }
    }
    let n = cases.len();
    let failed: Vec<String> = in_two(&cases, |(p, ex, period, m, phase, at, a)| {
        (!held(p, *period, ex, *m, *at, a * 1e-6)).then(|| {
            format!(
                "{} {} {} ms {} at {phase}: {a} mm²",
                p.name,
                ex.direction.name(),
                period * 1e3,
                pamexo_therapy::MUSCLES[*m]
            )
        })
    })
    .into_iter()
    .flatten()
    .collect();
    for f in &failed {
        println!("breaks a limit: {f}");
    }
    println!("{} of {n} leaks break a limit", failed.len());
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("probe") {
        return probe(&args[1..]);
    }
    if args.first().map(String::as_str) == Some("grid") {
        return grid();
    }
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    println!("| profile | move | period | largest leak held (mm²) | where it is least |");
    println!("|---|---|---|---|---|");
    for p in profiles() {
        for ex in moves(&p) {
            for period in [1e-4, 1e-3, 1e-2] {
                let cases: Vec<(usize, &str, f64)> = (0..4)
                    .flat_map(|m| ex.settings.phases(1.0).map(|(n, at)| (m, n, at)))
                    .collect();
                let found = in_two(&cases, |&(m, n, at)| {
                    let a = largest(|a| held(&p, period, &ex, m, at, a), steps);
                    (a, format!("{} at {n}", pamexo_therapy::MUSCLES[m]))
                });
                let worst = found.iter().min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
                println!(
                    "| {} | {} | {} ms | {:.2} | {} |",
                    p.name,
                    ex.direction.name(),
                    period * 1e3,
                    worst.0 * 1e6,
                    worst.1
                );
            }
        }
    }
}
