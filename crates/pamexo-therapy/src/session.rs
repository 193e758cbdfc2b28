//! `pamexo session`: a therapy protocol (exercises: planned requests or explicit mode-1 / mode-2
//! settings, repetitions, rests; injected faults) run through the [`Supervisor`] against a
//! [`Plant`], faster than real time or paced in real time. Each repetition sets the regulator to
//! its P_init, pre-charges the pair of its DOF, runs the mode's schedule and rests with the
//! valves blocked. After a trip nothing resumes: the safe state holds until the end.

use crate::error::{parse_toml, read_arg, Check, TherapyError};
use crate::planner::{plan, scenario_text, Answer, Direction, Request, Settings};
use crate::plant::{Fault, FaultKind, Plant, SimulatedPlant};
use crate::profile::Profile;
use crate::supervisor::{Event, Supervisor, SupervisorConfig};
use pamexo_model::{ValveState, MAX_MUSCLES};
use pamexo_scenario::parse;
use pamexo_sim::Schedule;
use serde::Deserialize;
use std::time::{Duration, Instant};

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

const MUSCLES: [&str; 4] = ["fe_ext", "fe_flex", "ru_uln", "ru_rad"];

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
        let profile = match base_dir.map(|d| d.join(&s.profile)).filter(|p| p.exists()) {
            Some(p) => Profile::load(&p.to_string_lossy())?,
            None => Profile::load(&s.profile).map_err(|e| match e {
                TherapyError::Read { message, .. } => {
                    c.err("session.profile", format!("{:?}", s.profile), message)
                }
                other => other,
            })?,
        };
        let period = c.range("session.period_ms", s.period_ms, 0.0, false, 100.0, "ms")? * 1e-3;
        let precharge = c.range("session.precharge_s", s.precharge_s, 0.0, true, 60.0, "s")?;
        let settle = c.range("session.settle_s", s.settle_s, 0.0, true, 60.0, "s")?;
        if f.exercise.is_empty() {
            return Err(c.err(
                "exercise",
                "[]",
                "a protocol needs at least one [[exercise]]",
            ));
        }
        let mut exercises = Vec::new();
        for (j, e) in f.exercise.iter().enumerate() {
            let key = |k: &str| format!("exercise[{j}].{k}");
            let given = [e.request.is_some(), e.mode1.is_some(), e.mode2.is_some()]
                .iter()
                .filter(|b| **b)
                .count();
            if given != 1 {
                return Err(c.err(
                    &format!("exercise[{j}]"),
                    format!("{given} of request/mode1/mode2"),
                    "each exercise needs exactly one of `request`, `mode1` or `mode2`",
                ));
            }
            if e.repetitions == 0 || e.repetitions > 1000 {
                return Err(c.err(&key("repetitions"), e.repetitions, "must lie in [1, 1000]"));
            }
            let rest = c.range(&key("rest_s"), e.rest_s, 0.0, true, 600.0, "s")?;
            let p_max = profile.max_pressure / 1e5;
            let (direction, settings) = if let Some(r) = &e.request {
                let text = format!(
                    "[request]\n{}",
                    toml::to_string(r).map_err(|x| c.err(&key("request"), "-", x.to_string()))?
                );
                let request = Request::parse(&text, &format!("{origin}: {}", key("request")))?;
                match plan(&profile, &request, 1)? {
                    Answer::Plans(p) => (request.direction, p[0].settings),
                    Answer::Infeasible { reason, .. } => {
                        return Err(c.err(
                            &key("request"),
                            "-",
                            format!("cannot be planned for this patient: {reason}"),
                        ))
                    }
                }
            } else if let Some(m) = &e.mode1 {
                (
                    m.direction,
                    Settings::Mode1 {
                        p_init: c.range(
                            &key("mode1.p_init_bar_abs"),
                            m.p_init_bar_abs,
                            1.0,
                            false,
                            p_max,
                            "bar abs (up to the patient's maximum)",
                        )? * 1e5,
                        actuation: c.range(
                            &key("mode1.actuation_time_s"),
                            m.actuation_time_s,
                            0.0,
                            false,
                            60.0,
                            "s",
                        )?,
                        hold: c.range(
                            &key("mode1.hold_time_s"),
                            m.hold_time_s,
                            0.0,
                            true,
                            600.0,
                            "s",
                        )?,
                    },
                )
            } else {
                let m = e.mode2.as_ref().expect("one of three");
                if m.cycles == 0 || m.cycles > 10_000 {
                    return Err(c.err(&key("mode2.cycles"), m.cycles, "must lie in [1, 10000]"));
                }
                (
                    m.direction,
                    Settings::Mode2 {
                        p_init: c.range(
                            &key("mode2.p_init_bar_abs"),
                            m.p_init_bar_abs,
                            1.0,
                            false,
                            p_max,
                            "bar abs (up to the patient's maximum)",
                        )? * 1e5,
                        frequency: c.range(
                            &key("mode2.frequency_hz"),
                            m.frequency_hz,
                            0.0,
                            false,
                            20.0,
                            "Hz",
                        )?,
                        cycles: m.cycles,
                    },
                )
            };
            exercises.push(Exercise {
                name: if e.name.is_empty() {
                    format!("exercise {}", j + 1)
                } else {
                    e.name.clone()
                },
                direction,
                settings,
                repetitions: e.repetitions,
                rest,
            });
        }
        let mut faults = Vec::new();
        for (j, fs) in f.fault.iter().enumerate() {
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
                "leak" => FaultKind::Leak(muscle()?, c.range(&key("leak_area_mm2"), fs.leak_area_mm2.unwrap_or(f64::NAN), 0.0, false, 10.0, "mm²")? * 1e-6),
                "angle_sensor_frozen" => FaultKind::AngleSensorFrozen(dof()?),
                "angle_sensor_nan" => FaultKind::AngleSensorNan(dof()?),
                "spasm" => FaultKind::Spasm(dof()?, c.range(&key("torque_n_m"), fs.torque_n_m.unwrap_or(f64::NAN), -20.0, false, 20.0, "N m")?, c.range(&key("duration_s"), fs.duration_s.unwrap_or(f64::NAN), 0.0, false, 60.0, "s")?),
                other => return Err(c.err(&key("kind"), format!("{other:?}"), "must be one of valve_stuck_open, valve_stuck_closed, supply_jump, leak, angle_sensor_frozen, angle_sensor_nan, spasm")),
            };
            faults.push(Fault { at, kind });
        }
        Ok(Protocol {
            profile,
            period,
            pacing: s.pacing,
            precharge,
            settle,
            exercises,
            faults,
        })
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

/// One row of the session log (one supervisor period).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Time, s.
    pub time: f64,
    /// Exercise index (or -1 outside exercises).
    pub exercise: i32,
    /// Repetition (1-based, 0 outside).
    pub repetition: u32,
    /// True angles, rad.
    pub angle: [f64; 2],
    /// True rates, rad/s.
    pub rate: [f64; 2],
    /// True pressures, Pa abs.
    pub pressure: [f64; MAX_MUSCLES],
    /// Muscle torque per DOF, N·m.
    pub torque: [f64; 2],
    /// Commanded valves.
    pub command: [ValveState; MAX_MUSCLES],
    /// Applied valves (after the supervisor).
    pub applied: [ValveState; MAX_MUSCLES],
    /// Supervisor tripped.
    pub tripped: bool,
}

/// A log entry of the event stream.
#[derive(Debug, Clone, PartialEq)]
pub enum LogEvent {
    /// An exercise repetition started.
    RepetitionStart {
        /// Time, s.
        time: f64,
        /// Exercise.
        exercise: usize,
        /// Repetition.
        repetition: u32,
        /// Settings.
        settings: String,
    },
    /// A fault became active in the plant.
    Fault {
        /// Time, s.
        time: f64,
        /// What.
        what: String,
    },
    /// The supervisor tripped.
    Trip(Event),
    /// The session ended.
    End {
        /// Time, s.
        time: f64,
        /// Whether all exercises ran.
        completed: bool,
    },
}

/// What a session did.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionLog {
    /// The protocol.
    pub protocol: Protocol,
    /// Rows, one per period.
    pub rows: Vec<Row>,
    /// Events in time order.
    pub events: Vec<LogEvent>,
    /// Repetitions done per exercise.
    pub repetitions_done: Vec<u32>,
}

impl SessionLog {
    /// Largest |muscle torque| of the session, N·m.
    pub fn peak_torque(&self) -> f64 {
        self.rows
            .iter()
            .flat_map(|r| r.torque)
            .fold(0.0, |m, t: f64| m.max(t.abs()))
    }

    /// Range reached per DOF (min, max), rad.
    pub fn range(&self) -> [(f64, f64); 2] {
        let mut out = [(0.0f64, 0.0f64); 2];
        for r in &self.rows {
            for (k, o) in out.iter_mut().enumerate() {
                o.0 = o.0.min(r.angle[k]);
                o.1 = o.1.max(r.angle[k]);
            }
        }
        out
    }

    /// The first trip, if any.
    pub fn trip(&self) -> Option<&Event> {
        self.events.iter().find_map(|e| match e {
            LogEvent::Trip(t) => Some(t),
            _ => None,
        })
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
    }
    .map_err(|e| TherapyError::Run(e.to_string()))
}

/// Runs a protocol on the simulated plant (the calibrated wrist-paper plant with the patient's
/// wrist), starting at rest with every muscle at atmosphere.
pub fn run(protocol: &Protocol) -> Result<SessionLog, TherapyError> {
    let first = protocol.exercises[0].settings;
    let text = scenario_text(&protocol.profile, protocol.exercises[0].direction, &first)
        .map_err(TherapyError::Run)?;
    let scenario = parse(&text, "session plant").map_err(|e| TherapyError::Run(e.to_string()))?;
    let model = scenario.simulation.model.clone();
    let atm = model.environment().atmosphere;
    let y0 = model.state(&[0.0, 0.0], &[atm; MAX_MUSCLES]);
    let mut plant = SimulatedPlant::new(model.clone(), y0, 1e-4, protocol.faults.clone());
    let mut sup = Supervisor::new(
        model.clone(),
        protocol.profile.clone(),
        SupervisorConfig {
            period: protocol.period,
            ..SupervisorConfig::default()
        },
    );
    run_on(protocol, &mut plant, &mut sup)
}

/// Runs a protocol on any plant with any supervisor.
pub fn run_on(
    protocol: &Protocol,
    plant: &mut SimulatedPlant,
    sup: &mut Supervisor,
) -> Result<SessionLog, TherapyError> {
    let dt = protocol.period;
    let n_m = plant.model().muscle_count();
    let mut log = SessionLog {
        protocol: protocol.clone(),
        rows: Vec::new(),
        events: Vec::new(),
        repetitions_done: vec![0; protocol.exercises.len()],
    };
    let started = Instant::now();
    let mut t = 0.0;
    let mut fault_seen = 0;
    let mut step = |plant: &mut SimulatedPlant,
                    sup: &mut Supervisor,
                    log: &mut SessionLog,
                    command: [ValveState; MAX_MUSCLES],
                    exercise: i32,
                    rep: u32,
                    t: &mut f64|
     -> Result<bool, TherapyError> {
        let s = plant.sensors();
        let was = sup.tripped().is_some();
        let applied = sup.step(&s, &command[..n_m]);
        if !was {
            if let Some(e) = sup.tripped() {
                log.events.push(LogEvent::Trip(e.clone()));
            }
        }
        plant.apply(&applied[..n_m]);
        let m = plant.model().clone();
        let y = plant.state().to_vec();
        let obs = m.observe(&plant.effective_valves()[..n_m], &y);
        let mut row = Row {
            time: *t,
            exercise,
            repetition: rep,
            angle: [0.0; 2],
            rate: [0.0; 2],
            pressure: [0.0; MAX_MUSCLES],
            torque: [0.0; 2],
            command,
            applied,
            tripped: sup.tripped().is_some(),
        };
        for k in 0..m.dofs() {
            row.angle[k] = y[m.angle_index(k)];
            row.rate[k] = y[m.rate_index(k)];
            row.torque[k] = obs.torque[k];
        }
        for i in 0..n_m {
            row.pressure[i] = y[m.pressure_index(i)];
        }
        log.rows.push(row);
        plant.advance(dt)?;
        *t = ((*t + dt) / dt).round() * dt;
        while fault_seen < plant.fault_log.len() {
            let (ft, f) = plant.fault_log[fault_seen];
            log.events.push(LogEvent::Fault {
                time: ft,
                what: format!("{:?}", f.kind),
            });
            fault_seen += 1;
        }
        if protocol.pacing == Pacing::Realtime {
            let target = Duration::from_secs_f64(*t);
            if let Some(wait) = target.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        Ok(sup.tripped().is_some())
    };
    'exercises: for (j, ex) in protocol.exercises.iter().enumerate() {
        for rep in 1..=ex.repetitions {
            let supply = ex.settings.p_init();
            plant.set_supply(supply)?;
            sup.set_model(plant.model().clone());
            log.events.push(LogEvent::RepetitionStart {
                time: t,
                exercise: j,
                repetition: rep,
                settings: ex.settings.describe(),
            });
            let (ia, ib) = pair(plant.model(), ex.direction)?;
            // pre-charge the pair to P_init
            let mut pre = [ValveState::Block; MAX_MUSCLES];
            pre[ia] = ValveState::Charge;
            pre[ib] = ValveState::Charge;
            let n_pre = (protocol.precharge / dt).round() as usize;
            for _ in 0..n_pre {
                if step(plant, sup, &mut log, pre, j as i32, rep, &mut t)? {
                    break 'exercises;
                }
            }
            let schedule = schedule_for(ia, ib, &ex.settings)?;
            let n_run = ((schedule.last_switch_time() + ex.rest) / dt).round() as usize;
            for s in 0..n_run {
                let local = s as f64 * dt;
                let mut cmd = *schedule.states_at(local + 1e-9);
                for (i, c) in cmd.iter_mut().enumerate() {
                    if i != ia && i != ib {
                        *c = ValveState::Block;
                    }
                }
                if step(plant, sup, &mut log, cmd, j as i32, rep, &mut t)? {
                    break 'exercises;
                }
            }
            log.repetitions_done[j] = rep;
        }
    }
    let completed = sup.tripped().is_none();
    let n_settle = (protocol.settle / dt).round() as usize;
    for _ in 0..n_settle {
        step(
            plant,
            sup,
            &mut log,
            [ValveState::Block; MAX_MUSCLES],
            -1,
            0,
            &mut t,
        )?;
    }
    log.events.push(LogEvent::End { time: t, completed });
    Ok(log)
}
