//! `pamexo session`: a therapy protocol (exercises: planned requests or explicit mode-1 / mode-2
//! settings, repetitions, rests; injected faults) run through the [`Supervisor`] against any
//! [`Plant`], faster than real time or paced in real time. Each repetition sets the regulator to
//! its P_init, pre-charges the pair of its DOF, runs the mode's schedule and rests with the
//! valves blocked. After a trip nothing resumes: the safe state holds until the end.
//!
//! Every period also goes through the breach [`Ledger`] (what really happened, independent of
//! the supervisor) and into a [`Recorder`] as it happens. A stop from outside the loop (a
//! [`StopSource`], asked every period: a signal flag, or the console's emergency stop and
//! operator watch) trips the supervisor with its own kind, holds its safe state for up to
//! [`INTERRUPT_SETTLE_S`] and ends the session.

use crate::error::{parse_toml, read_arg, Check, TherapyError};
use crate::ledger::{Breach, Ledger};
use crate::planner::{plan, scenario_text, Answer, Direction, Request, Settings};
use crate::plant::{Fault, FaultKind, Plant, SimulatedPlant, Truth};
use crate::profile::Profile;
use crate::realtime::Scheduler;
use crate::record::{LogEvent, Recorder, Row};
use crate::sensors::Sensors;
use crate::supervisor::{Event, Supervisor, SupervisorConfig, PERIOD_RANGE};
use crate::MUSCLES;
use pamexo_model::{ValveState, MAX_MUSCLES};
use pamexo_scenario::parse;
use pamexo_sim::control::{on_off, pressure_command, Controller, MinimumJerk, PressureSource};
use pamexo_sim::Schedule;
use serde::Deserialize;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Most supervisor periods a session may run (bounds its run time and its trace: 2,000 s at
/// 0.1 ms, 20,000 s at 1 ms).
pub const MAX_PERIODS: f64 = 2e7;

/// Longest protocol, s of plant time (one hour): a therapy session on a wrist device lasts
/// 30 to 60 minutes, and a longer program is several sessions, each checked by its own dry run
/// (which simulates the whole protocol before anything moves).
pub const MAX_SESSION_S: f64 = 3600.0;

/// Plant time the safe state is held after an interruption before the session ends, s.
pub const INTERRUPT_SETTLE_S: f64 = 1.0;

/// The shipped example protocol.
pub const EXAMPLE_PROTOCOL: &str = include_str!("../profiles/protocol-example.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProtocolFile {
    session: SessionSpec,
    #[serde(default)]
    exercise: Vec<ExerciseSpec>,
    #[serde(default)]
    fault: Vec<FaultSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SessionSpec {
    profile: String,
    #[serde(default = "period")]
    period_ms: f64,
    #[serde(default = "fast")]
    pacing: Pacing,
    #[serde(default = "precharge")]
    precharge_s: f64,
    #[serde(default = "settle")]
    settle_s: f64,
}

fn period() -> f64 {
    1.0
}
fn fast() -> Pacing {
    Pacing::Fast
}
fn precharge() -> f64 {
    2.0
}
fn settle() -> f64 {
    1.0
}

/// How fast a session runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// As fast as the machine can.
    Fast,
    /// One period of plant time per period of wall time.
    Realtime,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExerciseSpec {
    #[serde(default)]
    name: String,
    request: Option<toml::Value>,
    mode1: Option<Mode1Spec>,
    mode2: Option<Mode2Spec>,
    track: Option<TrackSpec>,
    #[serde(default = "one_rep")]
    repetitions: u32,
    #[serde(default)]
    rest_s: f64,
}

fn one_rep() -> u32 {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Mode1Spec {
    direction: Direction,
    p_init_bar_abs: f64,
    actuation_time_s: f64,
    hold_time_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Mode2Spec {
    direction: Direction,
    p_init_bar_abs: f64,
    frequency_hz: f64,
    cycles: u32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrackSpec {
    direction: Direction,
    p_init_bar_abs: f64,
    amplitude_deg: f64,
    duration_s: f64,
    #[serde(default = "one_s")]
    hold_s: f64,
    #[serde(default = "bandwidth")]
    bandwidth_rad_s: f64,
    #[serde(default = "band")]
    band_bar: f64,
}

fn one_s() -> f64 {
    1.0
}
fn bandwidth() -> f64 {
    15.0
}
fn band() -> f64 {
    0.02
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultSpec {
    kind: String,
    at_s: f64,
    muscle: Option<String>,
    dof: Option<String>,
    supply_bar_abs: Option<f64>,
    leak_area_mm2: Option<f64>,
    torque_n_m: Option<f64>,
    duration_s: Option<f64>,
}

/// The checked settings of a tracking exercise.
fn track_settings(
    c: &Check,
    key: &dyn Fn(&str) -> String,
    t: &TrackSpec,
    p_max: f64,
) -> Result<Settings, TherapyError> {
    Ok(Settings::Track {
        p_init: p_init(c, &key("track.p_init_bar_abs"), t.p_init_bar_abs, p_max)?,
        amplitude: c
            .range(
                &key("track.amplitude_deg"),
                t.amplitude_deg,
                0.0,
                false,
                60.0,
                "degrees",
            )?
            .to_radians(),
        duration: c.range(
            &key("track.duration_s"),
            t.duration_s,
            0.05,
            true,
            60.0,
            "s",
        )?,
        hold: c.range(&key("track.hold_s"), t.hold_s, 0.0, true, 600.0, "s")?,
        bandwidth: c.range(
            &key("track.bandwidth_rad_s"),
            t.bandwidth_rad_s,
            0.0,
            false,
            200.0,
            "rad/s",
        )?,
        band: c.range(&key("track.band_bar"), t.band_bar, 0.0, true, 1.0, "bar")? * 1e5,
    })
}

/// One exercise, resolved to settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Exercise {
    /// Name.
    pub name: String,
    /// Direction.
    pub direction: Direction,
    /// Settings (planned or given).
    pub settings: Settings,
    /// Repetitions.
    pub repetitions: u32,
    /// Rest after each repetition, s.
    pub rest: f64,
}

/// A checked protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    /// The patient.
    pub profile: Profile,
    /// Supervisor period, s.
    pub period: f64,
    /// Pacing.
    pub pacing: Pacing,
    /// Pre-charge time per repetition, s.
    pub precharge: f64,
    /// Time simulated after the last exercise or a trip, s.
    pub settle: f64,
    /// Exercises in order.
    pub exercises: Vec<Exercise>,
    /// Faults to inject.
    pub faults: Vec<Fault>,
}

/// The protocol's patient profile: `session.profile` beside the protocol file, else a built-in
/// profile or a path.
fn session_profile(
    c: &Check,
    s: &SessionSpec,
    base_dir: Option<&std::path::Path>,
) -> Result<Profile, TherapyError> {
    match base_dir.map(|d| d.join(&s.profile)).filter(|p| p.exists()) {
        Some(p) => Profile::load(&p.to_string_lossy()),
        None => Profile::load(&s.profile).map_err(|e| match e {
            TherapyError::Input(crate::error::InputError::Read { message, .. }) => {
                c.err("session.profile", format!("{:?}", s.profile), message)
            }
            other => other,
        }),
    }
}

/// Checks `[[exercise]]` number `j` (0-based) for `profile`'s patient.
fn exercise(
    c: &Check,
    profile: &Profile,
    (j, e): (usize, &ExerciseSpec),
    origin: &str,
) -> Result<Exercise, TherapyError> {
    let key = |k: &str| format!("exercise[{j}].{k}");
    let given = [
        e.request.is_some(),
        e.mode1.is_some(),
        e.mode2.is_some(),
        e.track.is_some(),
    ]
    .iter()
    .filter(|b| **b)
    .count();
    if given != 1 {
        return Err(c.err(
            &format!("exercise[{j}]"),
            format!("{given} of request/mode1/mode2/track"),
            "each exercise needs exactly one of `request`, `mode1`, `mode2` or `track`",
        ));
    }
    if e.repetitions == 0 || e.repetitions > 1000 {
        return Err(c.err(&key("repetitions"), e.repetitions, "must lie in [1, 1000]"));
    }
    let rest = c.range(&key("rest_s"), e.rest_s, 0.0, true, 600.0, "s")?;
    let (direction, settings) = exercise_settings(c, profile, (j, e), origin)?;
    Ok(Exercise {
        name: if e.name.is_empty() {
            format!("exercise {}", j + 1)
        } else {
            e.name.clone()
        },
        direction,
        settings,
        repetitions: e.repetitions,
        rest,
    })
}

/// An exercise's direction and settings: planned from its `request`, or given as `mode1`,
/// `mode2` or `track` (each checked against the patient's maximum pressure).
fn exercise_settings(
    c: &Check,
    profile: &Profile,
    (j, e): (usize, &ExerciseSpec),
    origin: &str,
) -> Result<(Direction, Settings), TherapyError> {
    let key = |k: &str| format!("exercise[{j}].{k}");
    let p_max = profile.max_pressure / 1e5;
    let chosen = if let Some(r) = &e.request {
        let body = toml::to_string(r)
            .map_err(|x| c.err(&key("request"), "(the request table)", x.to_string()))?;
        let text = format!("[request]\n{body}");
        // the request as the file gave it, on one line
        let given = format!("{{ {} }}", body.trim().replace('\n', ", "));
        let request = Request::parse(&text, &format!("{origin}: {}", key("request")))?;
        match plan(profile, &request, 1)? {
            Answer::Plans(p) => (request.direction, p[0].settings),
            Answer::Infeasible { reason, .. } => {
                return Err(c.err(
                    &key("request"),
                    given,
                    format!("cannot be planned for this patient: {reason}"),
                ))
            }
        }
    } else if let Some(m) = &e.mode1 {
        (
            m.direction,
            Settings::Mode1 {
                p_init: p_init(c, &key("mode1.p_init_bar_abs"), m.p_init_bar_abs, p_max)?,
                actuation: mode1_time(
                    c,
                    &key("mode1.actuation_time_s"),
                    m.actuation_time_s,
                    false,
                    60.0,
                )?,
                hold: mode1_time(c, &key("mode1.hold_time_s"), m.hold_time_s, true, 600.0)?,
            },
        )
    } else if let Some(t) = &e.track {
        (t.direction, track_settings(c, &key, t, p_max)?)
    } else {
        let m = e.mode2.as_ref().expect("one of four");
        if m.cycles == 0 || m.cycles > 10_000 {
            return Err(c.err(&key("mode2.cycles"), m.cycles, "must lie in [1, 10000]"));
        }
        (
            m.direction,
            Settings::Mode2 {
                p_init: p_init(c, &key("mode2.p_init_bar_abs"), m.p_init_bar_abs, p_max)?,
                frequency: mode2_frequency(
                    c,
                    &key("mode2.frequency_hz"),
                    m.frequency_hz,
                    m.cycles,
                )?,
                cycles: m.cycles,
            },
        )
    };
    Ok(chosen)
}

/// The longest exercise repetition, s: an hour.
const MAX_REPETITION_S: f64 = 3600.0;

/// A mode-2 frequency at `key` (Hz, up to 20) whose `cycles` last at most an hour.
fn mode2_frequency(c: &Check, key: &str, hz: f64, cycles: u32) -> Result<f64, TherapyError> {
    let f = c.range(key, hz, 0.0, false, 20.0, "Hz")?;
    let lasts = f64::from(cycles) / f;
    if lasts > MAX_REPETITION_S {
        return Err(c.err(
            key,
            hz,
            format!(
                "gives {cycles} cycles lasting {lasts:.3e} s; a repetition lasts at most {MAX_REPETITION_S} s: at least {:.3e} Hz",
                f64::from(cycles) / MAX_REPETITION_S
            ),
        ));
    }
    Ok(f)
}

/// A mode-1 time at `key` (s): `zero` allows 0, else at least `pamexo_scenario`'s shortest
/// time (1 µs); at most `max`.
fn mode1_time(c: &Check, key: &str, v: f64, zero: bool, max: f64) -> Result<f64, TherapyError> {
    let t = c.range(key, v, 0.0, zero, max, "s")?;
    if t > 0.0 && t < pamexo_scenario::compile::MIN_TIME_S {
        return Err(c.err(
            key,
            v,
            format!(
                "must be {}at least {:e} s, at most {max} s",
                if zero { "0 or " } else { "" },
                pamexo_scenario::compile::MIN_TIME_S
            ),
        ));
    }
    Ok(t)
}

/// An initial pressure at `key`, bar abs, up to the patient's maximum `p_max`; in Pa abs.
fn p_init(c: &Check, key: &str, bar: f64, p_max: f64) -> Result<f64, TherapyError> {
    let p = c.range(
        key,
        bar,
        1.0,
        false,
        p_max,
        "bar abs (up to the patient's maximum)",
    )?;
    Ok(p * 1e5)
}

/// Checks `[[fault]]` number `j` (0-based): its time and its kind's keys.
fn fault(c: &Check, (j, fs): (usize, &FaultSpec)) -> Result<Fault, TherapyError> {
    let key = |k: &str| format!("fault[{j}].{k}");
    let at = c.range(&key("at_s"), fs.at_s, 0.0, true, 1e6, "s")?;
    let muscle = || -> Result<usize, TherapyError> {
        let m = fs.muscle.as_deref().ok_or_else(|| {
            c.err(
                &key("muscle"),
                "(missing)",
                format!(
                    "required for kind = {:?}: one of {}",
                    fs.kind,
                    MUSCLES.join(", ")
                ),
            )
        })?;
        MUSCLES.iter().position(|x| *x == m).ok_or_else(|| {
            c.err(
                &key("muscle"),
                format!("{m:?}"),
                format!("must be one of {}", MUSCLES.join(", ")),
            )
        })
    };
    let dof = || -> Result<usize, TherapyError> {
        match fs.dof.as_deref() {
            Some("fe") => Ok(0),
            Some("ru") => Ok(1),
            other => Err(c.err(
                &key("dof"),
                format!("{other:?}"),
                "must be \"fe\" or \"ru\"",
            )),
        }
    };
    let kind = match fs.kind.as_str() {
        "valve_stuck_open" => FaultKind::ValveStuckOpen(muscle()?),
        "valve_stuck_closed" => FaultKind::ValveStuckClosed(muscle()?),
        "supply_jump" => FaultKind::SupplyJump(c.range(&key("supply_bar_abs"), fs.supply_bar_abs.unwrap_or(f64::NAN), 1.0, false, 12.0, "bar abs")? * 1e5),
        "leak" => FaultKind::Leak(muscle()?, c.range(&key("leak_area_mm2"), fs.leak_area_mm2.unwrap_or(f64::NAN), 0.0, false, crate::MAX_LEAK_MM2, "mm²: the largest leak of the device's fault model, which the supervisor is shown to hold (docs/therapy.md, \"Leaks\")")? * 1e-6),
        "angle_sensor_frozen" => FaultKind::AngleSensorFrozen(dof()?),
        "angle_sensor_nan" => FaultKind::AngleSensorNan(dof()?),
        "shutoff_stuck" => FaultKind::ShutoffStuck,
        "dump_stuck" => FaultKind::DumpStuck,
        "spasm" => FaultKind::Spasm(dof()?, c.range(&key("torque_n_m"), fs.torque_n_m.unwrap_or(f64::NAN), -20.0, false, 20.0, "N m")?, c.range(&key("duration_s"), fs.duration_s.unwrap_or(f64::NAN), 0.0, false, 60.0, "s")?),
        other => return Err(c.err(&key("kind"), format!("{other:?}"), "must be one of valve_stuck_open, valve_stuck_closed, supply_jump, leak, angle_sensor_frozen, angle_sensor_nan, spasm, shutoff_stuck, dump_stuck")),
    };
    Ok(Fault { at, kind })
}

impl Protocol {
    /// Parses and checks a protocol; `origin` names it; `base_dir` resolves a profile path.
    pub fn parse(
        text: &str,
        origin: &str,
        base_dir: Option<&std::path::Path>,
    ) -> Result<Self, TherapyError> {
        let f: ProtocolFile = parse_toml(text, origin)?;
        let c = Check { origin };
        let s = &f.session;
        let profile = session_profile(&c, s, base_dir)?;
        let period = c.range(
            "session.period_ms",
            s.period_ms,
            PERIOD_RANGE.0 * 1e3,
            true,
            PERIOD_RANGE.1 * 1e3,
            "ms (the supervisor's allowed periods)",
        )? * 1e-3;
        let precharge = c.range("session.precharge_s", s.precharge_s, 0.0, true, 60.0, "s")?;
        let settle = c.range("session.settle_s", s.settle_s, 0.0, true, 60.0, "s")?;
        if f.exercise.is_empty() {
            return Err(c.err(
                "exercise",
                "[]",
                "a protocol needs at least one [[exercise]]",
            ));
        }
        let exercises = f
            .exercise
            .iter()
            .enumerate()
            .map(|je| exercise(&c, &profile, je, origin))
            .collect::<Result<Vec<_>, _>>()?;
        let faults = f
            .fault
            .iter()
            .enumerate()
            .map(|jf| fault(&c, jf))
            .collect::<Result<Vec<_>, _>>()?;
        let protocol = Protocol {
            profile,
            period,
            pacing: s.pacing,
            precharge,
            settle,
            exercises,
            faults,
        };
        if protocol.duration() > MAX_SESSION_S {
            return Err(c.err(
                "exercise",
                format!("{:.0} s of plant time", protocol.duration()),
                format!(
                    "a protocol of at most {MAX_SESSION_S:.0} s (one hour: a therapy session lasts 30 to 60 minutes; split a longer program into sessions): fewer repetitions, shorter rests or fewer exercises"
                ),
            ));
        }
        let periods = protocol.duration() / period;
        if periods > MAX_PERIODS {
            return Err(c.err(
                "session.period_ms",
                s.period_ms,
                format!(
                    "the protocol runs {:.0} s of plant time, {periods:.2e} periods at this period; at most {MAX_PERIODS:.0e} periods are allowed (shorten the protocol or lengthen the period)",
                    protocol.duration()
                ),
            ));
        }
        Ok(protocol)
    }

    /// Plant time of the whole protocol without a trip, s.
    pub fn duration(&self) -> f64 {
        let reps: f64 = self
            .exercises
            .iter()
            .map(|e| {
                e.repetitions as f64 * (self.precharge + e.settings.schedule_length() + e.rest)
            })
            .sum();
        reps + self.settle
    }

    /// Loads a protocol from a file or `example`.
    pub fn load(arg: &str) -> Result<Self, TherapyError> {
        let (text, origin, file) = read_arg(
            arg,
            |a| (a == "example").then_some(EXAMPLE_PROTOCOL),
            "`example` for the shipped protocol",
        )?;
        Protocol::parse(
            &text,
            &origin,
            if file {
                std::path::Path::new(arg).parent()
            } else {
                None
            },
        )
    }
}

/// The largest values a session reached (what really happened).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Peaks {
    /// Largest |muscle torque| on any DOF, N·m.
    pub torque: f64,
    /// Range reached per DOF (min, max), rad.
    pub range: [(f64, f64); 2],
    /// Largest |rate| per DOF, rad/s.
    pub speed: [f64; 2],
    /// Largest muscle pressure, Pa abs.
    pub pressure: f64,
}

impl Peaks {
    fn add(&mut self, x: &Truth) {
        for k in 0..2 {
            self.torque = self.torque.max(x.torque[k].abs());
            self.range[k].0 = self.range[k].0.min(x.angle[k]);
            self.range[k].1 = self.range[k].1.max(x.angle[k]);
            self.speed[k] = self.speed[k].max(x.rate[k].abs());
        }
        for p in x.pressure {
            self.pressure = self.pressure.max(p);
        }
    }
}

/// What a session did (the rows went to the [`Recorder`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionLog {
    /// The protocol.
    pub protocol: Protocol,
    /// Events in time order.
    pub events: Vec<LogEvent>,
    /// Repetitions done per exercise.
    pub repetitions_done: Vec<u32>,
    /// Every limit breach, closed or open at the end.
    pub breaches: Vec<Breach>,
    /// Peaks.
    pub peaks: Peaks,
    /// Plant time at the end, s.
    pub duration: f64,
    /// The signal that interrupted the session, if one did.
    pub interrupted: Option<String>,
    /// Whether every exercise ran without a trip.
    pub completed: bool,
    /// The failure of the link to a hardware plant that ended the session, if one did.
    pub link_lost: Option<String>,
    /// The real-time loop's deadline accounting, when the session was paced by the clock.
    pub timing: Option<crate::realtime::Timing>,
    /// Per exercise, the tracking error of a tracking exercise.
    pub tracking: Vec<Option<TrackingError>>,
    /// The largest model residuals the supervisor saw before a trip (the floor its thresholds
    /// must stand above).
    pub residuals: crate::supervisor::Residuals,
    /// The first failed write of the session's log (a full disk, an I/O error): the session
    /// tripped on it, held the safe state and recorded what it still could.
    pub write_failed: Option<String>,
}

impl SessionLog {
    /// The first trip, if any.
    pub fn trip(&self) -> Option<&Event> {
        self.events.iter().find_map(|e| match e {
            LogEvent::Trip(t) if t.first => Some(t),
            _ => None,
        })
    }

    /// Breaches not excused by a spasm.
    pub fn unexcused(&self) -> impl Iterator<Item = &Breach> {
        self.breaches.iter().filter(|b| !b.excused)
    }

    /// The last line a session prints: completed, stopped, interrupted, and any breach.
    pub fn verdict(&self) -> String {
        let outcome = match (&self.interrupted, self.trip()) {
            (Some(sig), _) => format!("interrupted by {sig}: safe state commanded"),
            (None, Some(t)) if t.kind == crate::supervisor::EventKind::Communication => format!(
                "stopped at {:.3} s: the link to the plant failed ({}); the safe state was commanded again, and the device's watchdog vents if the link cannot carry it",
                t.time,
                t.cause
            ),
            (None, Some(t)) => format!(
                "stopped by the supervisor at {:.3} s ({}, {}); not resumed",
                t.time,
                t.kind.name(),
                t.reaction.name()
            ),
            (None, None) => "completed".into(),
        };
        let outcome = match (&self.link_lost, self.trip()) {
            (Some(cause), Some(t)) if t.kind != crate::supervisor::EventKind::Communication => {
                format!("{outcome}; then the link failed ({cause})")
            }
            _ => outcome,
        };
        let bad: Vec<_> = self.unexcused().collect();
        let excused = self.breaches.len() - bad.len();
        let excused = if excused > 0 {
            format!("; {excused} excursion(s) by a spasm's own torque with no muscle torque toward them")
        } else {
            String::new()
        };
        if bad.is_empty() {
            format!("{outcome}; no limit breached{excused}")
        } else {
            let names: Vec<String> = bad
                .iter()
                .map(|b| format!("{} by {:.4} for {:.3} s", b.name, b.peak_excess, b.duration))
                .collect();
            format!("{outcome}; LIMIT BREACHED: {}{excused}", names.join(", "))
        }
    }
}

/// Model indices of (the muscle that pulls towards `direction`, its antagonist).
fn pair(model: &pamexo_model::Model, direction: Direction) -> Result<(usize, usize), TherapyError> {
    let (ag, an) = direction.muscles();
    let index = |name: &str| {
        model
            .muscle_index(name)
            .ok_or_else(|| TherapyError::Run(format!("no muscle {name}")))
    };
    Ok((index(ag)?, index(an)?))
}

/// The valve schedule of one repetition (agonist `ia`, antagonist `ib`).
fn schedule_for(ia: usize, ib: usize, settings: &Settings) -> Result<Schedule, TherapyError> {
    match *settings {
        Settings::Mode1 {
            actuation, hold, ..
        } => Schedule::mode1(&[ib], actuation, hold),
        Settings::Mode2 {
            frequency, cycles, ..
        } => Schedule::mode2(&[ia], &[ib], frequency, cycles),
        Settings::Track { .. } => {
            return Err(TherapyError::Run(
                "a tracking exercise has no valve schedule: its controller commands the valves"
                    .into(),
            ))
        }
    }
    .map_err(|e| TherapyError::Run(e.to_string()))
}

/// A stop from outside a session's loop: why, in the log's words.
#[derive(Debug, Clone, PartialEq)]
pub struct Stop {
    /// The supervisor event it trips with.
    pub kind: crate::supervisor::EventKind,
    /// A short name for the log (`SIGINT`, `operator_stop`, `operator_lost`).
    pub name: String,
    /// The cause in words.
    pub cause: String,
}

/// What can end a session from outside its loop; asked once per period, before the
/// supervisor's step, so a stop trips within one period.
pub trait StopSource {
    /// The stop to make now, if any.
    fn stop(&self) -> Option<Stop>;
}

/// A signal flag: 0 until a handler stores the signal's number.
impl StopSource for AtomicUsize {
    fn stop(&self) -> Option<Stop> {
        match self.load(Ordering::SeqCst) {
            0 => None,
            sig => {
                let name = signal_name(sig);
                Some(Stop {
                    kind: crate::supervisor::EventKind::Interrupted,
                    cause: format!("{name} received: safe state commanded"),
                    name,
                })
            }
        }
    }
}

/// The name of signal `n` (what a stop flag holds).
pub fn signal_name(n: usize) -> String {
    match n {
        1 => "SIGHUP".into(),
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// The plant scenario of a protocol: the calibrated wrist-paper plant with the patient's wrist
/// and relief valves at the patient's largest pressure.
pub fn plant_scenario(protocol: &Protocol) -> Result<pamexo_scenario::Scenario, TherapyError> {
    let first = protocol.exercises[0].settings;
    let text = scenario_text(&protocol.profile, protocol.exercises[0].direction, &first)
        .map_err(TherapyError::Run)?;
    parse(&text, "session plant").map_err(|e| TherapyError::Run(e.to_string()))
}

/// The supervisor of a protocol over the nominal model of its plant `scenario` (its dump
/// valves included).
pub fn supervisor(
    protocol: &Protocol,
    scenario: &pamexo_scenario::Scenario,
) -> Result<Supervisor, TherapyError> {
    Supervisor::new(
        scenario.simulation.model.clone(),
        protocol.profile.clone(),
        SupervisorConfig::for_period(protocol.period).with_safety(&scenario.safety),
    )
    .map_err(TherapyError::Run)
}

/// The simulated plant and its supervisor for a protocol ([`plant_scenario`]), at rest with
/// every muscle at atmosphere, with the protocol's faults.
pub fn simulated(protocol: &Protocol) -> Result<(SimulatedPlant, Supervisor), TherapyError> {
    let scenario = plant_scenario(protocol)?;
    let plant = SimulatedPlant::at_rest(&scenario, protocol.faults.clone());
    let sup = supervisor(protocol, &scenario)?;
    Ok((plant, sup))
}

/// Runs a protocol on the simulated plant ([`simulated`]).
pub fn run(
    protocol: &Protocol,
    recorder: &mut dyn Recorder,
    stop: &dyn StopSource,
) -> Result<SessionLog, TherapyError> {
    let (mut plant, mut sup) = simulated(protocol)?;
    run_on(protocol, &mut plant, &mut sup, recorder, stop)
}

/// One session in progress.
struct Runner<'a> {
    protocol: &'a Protocol,
    plant: &'a mut dyn Plant,
    sup: &'a mut Supervisor,
    rec: &'a mut dyn Recorder,
    stop: &'a dyn StopSource,
    ledger: Ledger,
    log: SessionLog,
    periods: u64,
    sup_events: usize,
    latched: crate::plant::Latched,
    clock: Option<Scheduler>,
    last: Option<Sensors>,
}

/// The event kind a failed write trips with.
const WRITE_FAILED: crate::supervisor::EventKind = crate::supervisor::EventKind::WriteFailed;

impl Runner<'_> {
    fn time(&self) -> f64 {
        self.periods as f64 * self.protocol.period
    }

    fn emit(&mut self, e: LogEvent) -> Result<(), TherapyError> {
        // after a failed write, each event is still tried: a disk may have room again
        let written = self.rec.event(&e);
        self.log.events.push(e);
        self.wrote(written);
        Ok(())
    }

    /// A write of the log failed: a fault like any other. The first failure trips the
    /// supervisor (the profile's reaction, supply shut off), so the session holds the safe
    /// state before anything else; the rows after it are not written.
    fn wrote(&mut self, result: std::io::Result<()>) {
        let Err(e) = result else {
            return;
        };
        if self.log.write_failed.is_some() {
            return;
        }
        let cause = format!("the session's log could not be written ({e}): safe state commanded");
        self.log.write_failed = Some(e.to_string());
        self.sup.stop_by(self.time(), WRITE_FAILED, &cause);
    }

    /// What happened this period: the plant's truth, or (on hardware) the sensors with the
    /// model's torque.
    fn truth(&self, s: &Sensors, valves: &[ValveState; MAX_MUSCLES]) -> Truth {
        crate::plant::truth_or_estimate(&*self.plant, s, valves)
    }

    /// Logs the supervisor's events not logged yet.
    fn emit_trips(&mut self) -> Result<(), TherapyError> {
        while self.sup_events < self.sup.events.len() {
            let e = self.sup.events[self.sup_events].clone();
            self.sup_events += 1;
            self.emit(LogEvent::Trip(e))?;
        }
        Ok(())
    }

    /// Asks the stop source; on the first stop trips the supervisor with its kind.
    fn check_stop(&mut self) -> Result<(), TherapyError> {
        if self.log.interrupted.is_some() {
            return Ok(());
        }
        let Some(stop) = self.stop.stop() else {
            return Ok(());
        };
        let time = self.time();
        self.sup.stop_by(time, stop.kind, &stop.cause);
        self.log.interrupted = Some(stop.name.clone());
        self.emit(LogEvent::Interrupted {
            time,
            signal: stop.name,
        })
    }

    /// One supervisor period; returns whether the exercises must stop (a trip or a signal).
    fn step(
        &mut self,
        command: [ValveState; MAX_MUSCLES],
        exercise: i32,
        rep: u32,
    ) -> Result<bool, TherapyError> {
        self.check_stop()?;
        let time = self.time();
        let dt = self.protocol.period;
        let n_m = self.plant.model().muscle_count();
        let s = self.plant.sensors();
        let out = self.sup.step(&s, &command[..n_m]);
        self.emit_trips()?;
        self.last = Some(s);
        if let Err(e) = crate::link::apply_output(&mut *self.plant, &out, n_m, &mut self.latched) {
            return self.link_failed(e);
        }
        let x = self.truth(&s, &out.valves);
        let (started, ended) = self.ledger.sample(time, dt, &x);
        for b in started {
            self.emit(LogEvent::BreachStart(b))?;
        }
        for b in ended {
            self.emit(LogEvent::BreachEnd(b))?;
        }
        self.log.peaks.add(&x);
        let row = Row {
            time,
            exercise,
            repetition: rep,
            angle: x.angle,
            rate: x.rate,
            pressure: x.pressure,
            supply: x.supply,
            torque: x.torque,
            force: x.force,
            external: x.external,
            command,
            applied: out.valves,
            actual: x.valves,
            shut_off: self.latched.shut_off,
            reaction: self.sup.reaction(),
            missed_deadlines: self.clock.as_ref().map_or(0, Scheduler::missed),
        };
        if self.log.write_failed.is_none() {
            let written = self.rec.row(&row);
            self.wrote(written);
        }
        if let Some(clock) = &mut self.clock {
            clock.wait();
        }
        if let Err(e) = self.plant.advance(dt) {
            return self.link_failed(e);
        }
        self.periods += 1;
        for (time, what) in self.plant.take_injected() {
            self.emit(LogEvent::Fault { time, what })?;
        }
        // a write that failed this period trips now: its events go out next period
        self.emit_trips()?;
        Ok(self.sup.reaction().is_some() || self.log.interrupted.is_some())
    }

    /// The end of a session on hardware: the supply shut off and every valve blocked, so the
    /// device is left without pressure to give (not to its watchdog).
    fn end_on_hardware(&mut self) -> Result<(), TherapyError> {
        let n_m = self.plant.model().muscle_count();
        let time = self.time();
        let done = self
            .plant
            .shut_off_supply()
            .and_then(|()| self.plant.apply(&[ValveState::Block; MAX_MUSCLES][..n_m]));
        let what = match done {
            Ok(()) => "session end: supply shut off, valves blocked".to_string(),
            Err(e) => format!("session end: the supply could not be shut off ({e}); the device's watchdog must vent"),
        };
        self.emit(LogEvent::Link { time, what })
    }

    /// A command to the plant failed: a link failure trips the supervisor, the safe state is
    /// commanded once more (it may not get through) and the session ends; any other error is
    /// returned.
    fn link_failed(&mut self, e: TherapyError) -> Result<bool, TherapyError> {
        let TherapyError::Device(cause) = e else {
            return Err(e);
        };
        let time = self.time();
        let what = match self.last {
            Some(s) => match crate::link::command_after_link_failure(
                &mut *self.plant,
                self.sup,
                &s,
                time,
                &cause,
            ) {
                Ok(_) => "safe state commanded over the link".to_string(),
                Err(e) => format!(
                    "the safe state could not be commanded ({e}); the device's watchdog must vent"
                ),
            },
            None => {
                self.sup.communication_lost(time, &cause);
                "no sample yet; the device's watchdog must vent".into()
            }
        };
        self.emit_trips()?;
        self.log.link_lost = Some(cause);
        self.emit(LogEvent::Link { time, what })?;
        Ok(true)
    }

    /// The exercises in order; stops at the first trip or signal.
    fn exercises(&mut self) -> Result<(), TherapyError> {
        for (j, ex) in self.protocol.exercises.iter().enumerate() {
            for rep in 1..=ex.repetitions {
                self.plant.set_supply(ex.settings.p_init())?;
                self.sup.set_model(self.plant.model().clone());
                self.emit(LogEvent::RepetitionStart {
                    time: self.time(),
                    exercise: j,
                    repetition: rep,
                    settings: ex.settings.describe(),
                })?;
                let (ia, ib) = pair(self.plant.model(), ex.direction)?;
                let stopped = match ex.settings {
                    Settings::Track { .. } => self.tracked(j, rep, ex, ia, ib)?,
                    _ => self.scheduled(j, rep, ex, ia, ib)?,
                };
                if stopped {
                    return Ok(());
                }
                self.log.repetitions_done[j] = rep;
            }
        }
        Ok(())
    }

    /// `n` periods of the same command; true when stopped.
    fn hold(
        &mut self,
        cmd: [ValveState; MAX_MUSCLES],
        n: usize,
        j: usize,
        rep: u32,
    ) -> Result<bool, TherapyError> {
        for _ in 0..n {
            if self.step(cmd, j as i32, rep)? {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// One repetition of mode 1 or 2: the pair pre-charged to P_init, then the schedule.
    fn scheduled(
        &mut self,
        j: usize,
        rep: u32,
        ex: &Exercise,
        ia: usize,
        ib: usize,
    ) -> Result<bool, TherapyError> {
        let dt = self.protocol.period;
        let mut pre = [ValveState::Block; MAX_MUSCLES];
        pre[ia] = ValveState::Charge;
        pre[ib] = ValveState::Charge;
        if self.hold(pre, (self.protocol.precharge / dt).round() as usize, j, rep)? {
            return Ok(true);
        }
        let schedule = schedule_for(ia, ib, &ex.settings)?;
        let n_run = ((schedule.last_switch_time() + ex.rest) / dt).round() as usize;
        for s in 0..n_run {
            let mut cmd = *schedule.states_at(s as f64 * dt + 1e-9);
            for (i, c) in cmd.iter_mut().enumerate() {
                if i != ia && i != ib {
                    *c = ValveState::Block;
                }
            }
            if self.step(cmd, j as i32, rep)? {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// One repetition of a tracking exercise: the pair vented for the pre-charge time, then the
    /// PD controller with acceleration feedforward (gains by pole placement at the bandwidth
    /// on the nominal joint) tracks a minimum-jerk move from where the joint is, every period
    /// from the sensors, through the supervisor; then the rest, vented.
    fn tracked(
        &mut self,
        j: usize,
        rep: u32,
        ex: &Exercise,
        ia: usize,
        ib: usize,
    ) -> Result<bool, TherapyError> {
        let Settings::Track {
            amplitude,
            duration,
            hold,
            bandwidth,
            band,
            ..
        } = ex.settings
        else {
            return Err(TherapyError::Run("not a tracking exercise".into()));
        };
        let dt = self.protocol.period;
        let mut vent = [ValveState::Block; MAX_MUSCLES];
        vent[ia] = ValveState::Exhaust;
        vent[ib] = ValveState::Exhaust;
        if self.hold(
            vent,
            (self.protocol.precharge / dt).round() as usize,
            j,
            rep,
        )? {
            return Ok(true);
        }
        let m = self.plant.model().clone();
        let (name, sign) = ex.direction.dof();
        let k = m
            .dof_names()
            .iter()
            .position(|d| d == name)
            .ok_or_else(|| TherapyError::Run(format!("the plant has no DOF {name}")))?;
        let joint = &m.joints()[k];
        let controller = Controller::pole_placement(
            joint.inertia,
            joint.damping + joint.wrist_damping,
            bandwidth,
            PressureSource::OnOff { band, period: dt },
        );
        let reference = MinimumJerk {
            amplitude: sign * amplitude,
            duration,
        };
        let start = self.plant.sensors().angle[k];
        let mut err = TrackingError::default();
        for s in 0..((duration + hold) / dt).round() as usize {
            let x = self.plant.sensors();
            let (td, wd, ad) = reference.at(s as f64 * dt);
            let mut y = m.state(&x.angle[..m.dofs()], &x.pressure[..m.muscle_count()]);
            for d in 0..m.dofs() {
                y[m.rate_index(d)] = x.rate[d];
            }
            let p_cmd = pressure_command(
                &m,
                k,
                ia,
                ib,
                &controller,
                (start + td, wd, ad),
                &y[..m.state_len()],
            );
            let mut cmd = [ValveState::Block; MAX_MUSCLES];
            cmd[ia] = on_off(x.pressure[ia], p_cmd, band);
            cmd[ib] = ValveState::Exhaust;
            err.add(x.angle[k] - (start + td));
            let stopped = self.step(cmd, j as i32, rep)?;
            self.log.tracking[j] = Some(err);
            if stopped {
                return Ok(true);
            }
        }
        self.hold(vent, (ex.rest / dt).round() as usize, j, rep)
    }
}

/// How closely a tracking exercise followed its reference (all repetitions), from the angle
/// sensor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingError {
    /// Samples.
    pub samples: u64,
    /// Sum of squared errors, rad².
    pub sum_sq: f64,
    /// Largest |error|, rad.
    pub max: f64,
}

impl TrackingError {
    fn add(&mut self, e: f64) {
        self.samples += 1;
        self.sum_sq += e * e;
        self.max = self.max.max(e.abs());
    }

    /// Root-mean-square error, rad.
    pub fn rms(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            (self.sum_sq / self.samples as f64).sqrt()
        }
    }
}

/// Runs a protocol on any plant with its supervisor, writing to `recorder` as it goes. `stop`
/// is asked every period (a signal flag, the console's operator watch).
pub fn run_on(
    protocol: &Protocol,
    plant: &mut dyn Plant,
    sup: &mut Supervisor,
    recorder: &mut dyn Recorder,
    stop: &dyn StopSource,
) -> Result<SessionLog, TherapyError> {
    let m = plant.model();
    let names: Vec<String> = m.muscles().iter().map(|x| x.name.clone()).collect();
    let ledger = Ledger::new(&protocol.profile, m.dof_names(), &names);
    let realtime = plant.realtime();
    let mut r = Runner {
        protocol,
        plant,
        sup,
        rec: recorder,
        stop,
        ledger,
        log: SessionLog {
            protocol: protocol.clone(),
            events: Vec::new(),
            repetitions_done: vec![0; protocol.exercises.len()],
            breaches: Vec::new(),
            peaks: Peaks::default(),
            duration: 0.0,
            interrupted: None,
            completed: false,
            link_lost: None,
            timing: None,
            tracking: vec![None; protocol.exercises.len()],
            residuals: Default::default(),
            write_failed: None,
        },
        periods: 0,
        sup_events: 0,
        latched: crate::plant::Latched::default(),
        clock: (protocol.pacing == Pacing::Realtime || realtime)
            .then(|| Scheduler::new(protocol.period)),
        last: None,
    };
    r.exercises()?;
    r.log.completed = r.sup.tripped().is_none() && r.log.interrupted.is_none();
    let settle = if r.log.interrupted.is_some() {
        INTERRUPT_SETTLE_S.min(protocol.settle.max(protocol.period))
    } else {
        protocol.settle
    };
    for _ in 0..(settle / protocol.period).round() as usize {
        if r.log.link_lost.is_some() {
            break;
        }
        r.step([ValveState::Block; MAX_MUSCLES], -1, 0)?;
    }
    r.log.timing = r.clock.as_ref().map(Scheduler::timing);
    r.log.residuals = r.sup.residual_peaks();
    if realtime && r.log.link_lost.is_none() {
        r.end_on_hardware()?;
    }
    for b in r.ledger.finish() {
        r.emit(LogEvent::BreachEnd(b))?;
    }
    r.log.breaches = r.ledger.all().cloned().collect();
    r.log.duration = r.time();
    let (time, completed) = (r.time(), r.log.completed);
    r.emit(LogEvent::End { time, completed })?;
    let flushed = r.rec.flush();
    r.wrote(flushed);
    Ok(r.log)
}
