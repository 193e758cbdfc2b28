//! A randomised campaign over random patients and raw exercises (mode 1, mode 2, tracking) at
//! random periods, as a hostile user would write them, with no fault or one fault of any kind
//! (spasms inside the documented envelope). Every protocol first goes through the preflight:
//! one it refuses must name a limit; one it accepts then runs with its fault and the
//! independent checker reads its trace and events. The claims: a fault-free protocol that runs
//! neither trips nor breaks a limit; with one fault no limit breaks outside the spasm rule.
//!
//! `PAMEXO_CAMPAIGN_PROTOCOLS` sets the number of protocols (default 80, and 300 in the full
//! tier, `PAMEXO_FULL=1`) and `PAMEXO_CAMPAIGN_SEED` the seed.

mod common;

use common::{check, run_to};
use pamexo_therapy::envelope;
use pamexo_therapy::planner::{Direction, Settings};
use pamexo_therapy::plant::{Fault, FaultKind};
use pamexo_therapy::preflight::preflight;
use pamexo_therapy::session::{self, Exercise, Pacing, Protocol};
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_profile(rng: &mut ChaCha8Rng, j: usize) -> Profile {
    let safe = if rng.gen_bool(0.5) {
        "exhaust"
    } else {
        "block"
    };
    let mut wrist = String::new();
    // a third of the patients have a passive wrist over both angles instead of Eq. (11)'s spring
    let passive = rng.gen_bool(1.0 / 3.0);
    for dof in ["fe", "ru"] {
        let k = if passive || rng.gen_bool(0.3) {
            0.0
        } else {
            rng.gen_range(0.5..6.0)
        };
        let b = 10f64.powf(rng.gen_range(-3.0..-0.3));
        wrist.push_str(&format!(
            "[patient.{dof}]\nwrist_stiffness_n_m_per_rad = {k}\nwrist_damping_n_m_s_per_rad = {b}\n"
        ));
    }
    if passive {
        wrist.push_str(&random_passive(rng));
    }
    let text = format!(
        "[patient]\nname = \"random{j}\"\ntorque_limit_n_m = {}\nmax_pressure_bar_abs = {}\nmax_speed_deg_per_s = {}\nsafe_state = \"{safe}\"\n{wrist}[patient.range_deg]\nflexion = {}\nextension = {}\nradial = {}\nulnar = {}\n",
        rng.gen_range(0.5..4.0),
        rng.gen_range(3.0..8.0),
        rng.gen_range(30.0..150.0),
        rng.gen_range(10.0..70.0),
        rng.gen_range(10.0..70.0),
        rng.gen_range(8.0..40.0),
        rng.gen_range(8.0..40.0),
    );
    Profile::parse(&text, "random").unwrap()
}

/// A random `[patient.passive]`: slopes 0.05 to 1.5 N m/rad per side, a coupling within the
/// quadrants' bound, and each end range fitted to a moment beyond its slope's at 60 to 100
/// degrees (flexion/extension) or 20 to 45 degrees (deviation).
fn random_passive(rng: &mut ChaCha8Rng) -> String {
    let mut slopes = [[0.0f64; 2]; 2];
    let mut sides = String::new();
    for (dof, names) in [["flexion", "extension"], ["radial", "ulnar"]]
        .iter()
        .enumerate()
    {
        for (i, name) in names.iter().enumerate() {
            let slope = rng.gen_range(0.05..1.5);
            slopes[dof][i] = slope;
            let angle: f64 = if dof == 0 {
                rng.gen_range(60.0..100.0)
            } else {
                rng.gen_range(20.0..45.0)
            };
            let onset = angle * rng.gen_range(0.3..0.8);
            let scale = rng.gen_range(4.0..20.0);
            let moment = slope * angle.to_radians() + rng.gen_range(0.1..2.0);
            sides.push_str(&format!(
                "[patient.passive.{name}]\nslope_n_m_per_rad = {slope}\nonset_deg = {onset}\nscale_deg = {scale}\nangle_deg = {angle}\nmoment_n_m = {moment}\n"
            ));
        }
    }
    let bound = slopes[0]
        .iter()
        .flat_map(|f| slopes[1].iter().map(move |r| (f * r).sqrt()))
        .fold(f64::INFINITY, f64::min);
    let coupling = bound * rng.gen_range(-0.9..0.9);
    format!("[patient.passive]\ncoupling_n_m_per_rad = {coupling}\n{sides}")
}

fn random_exercise(rng: &mut ChaCha8Rng, profile: &Profile, i: usize) -> Exercise {
    let direction = [
        Direction::Flexion,
        Direction::Extension,
        Direction::Radial,
        Direction::Ulnar,
    ][rng.gen_range(0..4)];
    let p_max = profile.max_pressure / 1e5;
    let p_init = rng.gen_range(1.5..p_max.max(1.6)) * 1e5;
    let settings = match rng.gen_range(0..3) {
        0 => Settings::Mode1 {
            p_init,
            actuation: rng.gen_range(0.1..1.5),
            hold: rng.gen_range(0.2..1.5),
        },
        1 => Settings::Mode2 {
            p_init,
            frequency: rng.gen_range(0.5..2.0),
            cycles: rng.gen_range(1..3),
        },
        _ => Settings::Track {
            p_init,
            amplitude: rng.gen_range(2.0f64..8.0).to_radians(),
            duration: rng.gen_range(0.5..2.0),
            hold: 0.5,
            bandwidth: 15.0,
            band: 0.05e5,
        },
    };
    Exercise {
        name: format!("ex{i}"),
        direction,
        settings,
        repetitions: rng.gen_range(1..3),
        rest: rng.gen_range(0.2..0.8),
    }
}

/// One fault of any kind at a time inside the exercises; a spasm inside the envelope of
/// `pamexo_therapy::envelope`: its torque and duration drawn until the wrist's farthest angle
/// in the dry run plus the spasm's excursion bound stays inside the containment range, and its
/// torque plus the dry run's largest device torque within the torque limit.
fn random_fault(
    rng: &mut ChaCha8Rng,
    protocol: &Protocol,
    model: &pamexo_model::Model,
    peaks: &pamexo_therapy::session::Peaks,
) -> Option<Fault> {
    let horizon = protocol.duration().min(6.0);
    let p = protocol.exercises[0].settings.p_init();
    let at = rng.gen_range(0.3..horizon);
    let kind = common::random_kind(rng, p, |rng, k| {
        let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        let onset = if sign > 0.0 {
            peaks.range[k].1
        } else {
            peaks.range[k].0
        };
        // the spasm's torque plus the device's must stay within the limit
        let room = protocol.profile.torque_limit - peaks.torque;
        if room <= 0.0 {
            return None;
        }
        let spasm = (0..50).find_map(|_| {
            let t = sign * rng.gen_range(0.2f64.min(room)..=room.min(2.0));
            let d = rng.gen_range(0.05..0.5);
            envelope::contained(model, &protocol.profile, k, t, d, onset, peaks.torque)
                .then_some((t, d))
        })?;
        Some(FaultKind::Spasm(k, spasm.0, spasm.1))
    })?;
    Some(Fault { at, kind })
}

/// A random protocol of at most 10 s of plant time (a campaign of 300 must fit CI).
fn random_protocol(rng: &mut ChaCha8Rng, j: usize) -> (Protocol, bool) {
    loop {
        let (p, free) = draw_protocol(rng, j);
        if p.duration() <= 10.0 {
            return (p, free);
        }
    }
}

fn draw_protocol(rng: &mut ChaCha8Rng, j: usize) -> (Protocol, bool) {
    let profile = random_profile(rng, j);
    let exercises: Vec<Exercise> = (0..rng.gen_range(1..3))
        .map(|i| random_exercise(rng, &profile, i))
        .collect();
    let protocol = Protocol {
        profile: profile.clone(),
        period: 10f64.powf(rng.gen_range(-4.0f64..=-2.0)),
        pacing: Pacing::Fast,
        precharge: rng.gen_range(0.3..1.5),
        settle: rng.gen_range(0.3..1.0),
        exercises,
        faults: Vec::new(),
    };
    (protocol, !rng.gen_bool(0.7))
}

struct Outcome {
    label: String,
    refused: Option<String>,
    bad: Vec<String>,
}

fn run_one(label: String, dry: &Protocol, fault_free: bool, seed: u64) -> Outcome {
    let peaks = match preflight(dry) {
        Ok(log) => log.peaks,
        Err(e) => {
            return Outcome {
                label,
                refused: Some(e.to_string()),
                bad: Vec::new(),
            }
        }
    };
    let mut protocol = dry.clone();
    if !fault_free {
        let model = session::plant_scenario(dry).unwrap().simulation.model;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        protocol
            .faults
            .extend(random_fault(&mut rng, dry, &model, &peaks));
    }
    let label = format!("{label}; faults {:?}", protocol.faults);
    let protocol = &protocol;
    let dir = tempfile::tempdir().unwrap();
    let _ = run_to(protocol, dir.path());
    let v = check(dir.path(), &protocol.profile);
    if std::env::var_os("PAMEXO_CAMPAIGN_ONLY").is_some() {
        let kept = dir.keep();
        eprintln!("kept {}", kept.display());
        return Outcome {
            label,
            refused: None,
            bad: vec![format!("{v:?}")],
        };
    }
    let spasm = protocol
        .faults
        .iter()
        .any(|f| matches!(f.kind, FaultKind::Spasm(..)));
    let mut bad = common::limit_failures(&v);
    if v.speed_excess_running > 0.0 {
        bad.push(format!(
            "speed beyond by {:.2} deg/s before a trip",
            v.speed_excess_running
        ));
    }
    if !spasm && v.speed_excess_after_trip > 0.0 {
        bad.push(format!(
            "speed beyond by {:.2} deg/s after the trip",
            v.speed_excess_after_trip
        ));
    }
    if fault_free && v.trip.is_some() {
        bad.push(format!("a fault-free protocol tripped at {:?}", v.trip));
    }
    Outcome {
        label,
        refused: None,
        bad,
    }
}

#[test]
fn random_patients_and_exercises_keep_every_limit_or_are_refused() {
    let n: usize = std::env::var("PAMEXO_CAMPAIGN_PROTOCOLS")
        .ok()
        .and_then(|v| v.parse().ok())
        // the full tier (PAMEXO_FULL=1) runs 300; CI's tier 80
        .unwrap_or(if std::env::var_os("PAMEXO_FULL").is_some() {
            300
        } else {
            80
        });
    let seed: u64 = std::env::var("PAMEXO_CAMPAIGN_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(91_771);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cases: Vec<(String, Protocol, bool, u64)> = (0..n)
        .map(|j| {
            let (p, free) = random_protocol(&mut rng, j);
            let label = format!(
                "#{j} {} (limits {:.2} N m, {:.0} deg/s, {} safe state) at {:.3} ms: {:?}",
                p.profile.name,
                p.profile.torque_limit,
                p.profile.max_speed.to_degrees(),
                p.profile.safe_state.name(),
                p.period * 1e3,
                p.exercises
                    .iter()
                    .map(|e| format!("{} {}", e.direction.name(), e.settings.describe()))
                    .collect::<Vec<_>>(),
            );
            (label, p, free, rng.gen())
        })
        .collect();
    // PAMEXO_CAMPAIGN_ONLY=J runs protocol #J alone (to look at one failure)
    let only: Option<usize> = std::env::var("PAMEXO_CAMPAIGN_ONLY")
        .ok()
        .and_then(|v| v.parse().ok());
    let cases: Vec<_> = cases
        .into_iter()
        .enumerate()
        .filter(|(j, _)| only.is_none_or(|o| o == *j))
        .map(|(_, c)| c)
        .collect();
    let n = cases.len();
    let chunks: Vec<&[(String, Protocol, bool, u64)]> =
        cases.chunks(cases.len().div_ceil(2).max(1)).collect();
    let outcomes: Vec<Outcome> = std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .iter()
            .map(|chunk| {
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|(l, p, f, s)| run_one(l.clone(), p, *f, *s))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let refused = outcomes.iter().filter(|o| o.refused.is_some()).count();
    let ran_free = outcomes
        .iter()
        .zip(&cases)
        .filter(|(o, c)| o.refused.is_none() && c.2)
        .count();
    let mut failures = Vec::new();
    for o in &outcomes {
        if let Some(why) = &o.refused {
            // a refusal names the limit or the trip that made it
            if !(why.contains("above") || why.contains("outside") || why.contains("break")) {
                failures.push(format!(
                    "{}: refused without naming a limit: {why}",
                    o.label
                ));
            }
        }
        for b in &o.bad {
            failures.push(format!("{}: {b}", o.label));
        }
    }
    eprintln!(
        "random protocols (seed {seed}): {n}, {refused} refused by the preflight, {ran_free} fault-free ones ran, {} with one fault ran",
        n - refused - ran_free
    );
    if only.is_some() {
        eprintln!("{failures:#?}");
        return;
    }
    assert!(
        n - refused >= n / 3,
        "the preflight refused {refused} of {n}: the generator must still test sessions"
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

const LIGHT_WRIST: &str = r#"
[patient]
name = "random41"
torque_limit_n_m = 1.72
max_pressure_bar_abs = 5.02
max_speed_deg_per_s = 62.3
safe_state = "block"
[patient.fe]
wrist_stiffness_n_m_per_rad = 0.0
wrist_damping_n_m_s_per_rad = 0.465
[patient.ru]
wrist_stiffness_n_m_per_rad = 0.0
wrist_damping_n_m_s_per_rad = 0.001
[patient.range_deg]
flexion = 35.2
extension = 58.5
radial = 37.8
ulnar = 28.4
"#;

/// A 0.48 N m spasm of 2 s on the radial/ulnar DOF of a wrist with no stiffness and almost
/// no damping of its own (the joint's bearing damping only) drives it past its containment
/// range (the torque limit breaks by passive tension alone): outside the envelope. The same
/// wrist holds a spasm the envelope admits.
#[test]
fn the_spasm_envelope_separates_contained_spasms_from_the_rest() {
    let profile = Profile::parse(LIGHT_WRIST, "light").unwrap();
    let radial = Exercise {
        name: "ex0".into(),
        direction: Direction::Radial,
        settings: Settings::Mode1 {
            p_init: 4.8e5,
            actuation: 0.32,
            hold: 0.21,
        },
        repetitions: 2,
        rest: 0.42,
    };
    let protocol = |faults| Protocol {
        profile: profile.clone(),
        period: 1.1799e-3,
        pacing: Pacing::Fast,
        precharge: 0.33,
        settle: 0.44,
        exercises: vec![radial.clone()],
        faults,
    };
    let dry = preflight(&protocol(vec![])).expect("the exercise itself is safe");
    let model = session::plant_scenario(&protocol(vec![]))
        .unwrap()
        .simulation
        .model;
    let onset = dry.peaks.range[1].1;
    assert!(!envelope::contained(
        &model,
        &profile,
        1,
        0.48,
        2.0,
        onset,
        dry.peaks.torque
    ));
    let bound = envelope::excursion(&model, 1, 0.48, 2.0);
    assert!(bound > 1.0, "2 T d / B = {bound} rad");
    // a brief spasm the envelope admits: contained on the written trace
    let (t, d) = (0.3, 0.01);
    assert!(envelope::contained(
        &model,
        &profile,
        1,
        t,
        d,
        onset,
        dry.peaks.torque
    ));
    let run = protocol(vec![Fault {
        at: 0.639,
        kind: FaultKind::Spasm(1, t, d),
    }]);
    let dir = tempfile::tempdir().unwrap();
    let _ = run_to(&run, dir.path());
    let v = check(dir.path(), &profile);
    assert!(v.torque_excess <= 0.0, "torque excess {}", v.torque_excess);
    assert!(v.range_excess <= 0.0, "range excess {}", v.range_excess);
}
