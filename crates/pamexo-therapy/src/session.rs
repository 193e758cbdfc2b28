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

mod log;
mod protocol;
mod stop;

pub use log::{Peaks, SessionLog, TrackingError};
pub use protocol::{Exercise, Pacing, Protocol};
pub use stop::{signal_name, Stop, StopSource};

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

/// One repetition: exercise `j`'s repetition `rep` (from 1), moved by the agonist `ia`
/// against the antagonist `ib` (muscle indices).
#[derive(Clone, Copy)]
struct Rep<'e> {
    j: usize,
    rep: u32,
    ex: &'e Exercise,
    ia: usize,
    ib: usize,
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

impl Runner<'_> {
    fn time(&self) -> f64 {
        self.periods as f64 * self.protocol.period
    }

    /// Records an event; a failed write is a fault ([`Runner::wrote`]), not an error.
    fn emit(&mut self, e: LogEvent) {
        // after a failed write, each event is still tried: a disk may have room again
        let written = self.rec.event(&e);
        self.log.events.push(e);
        self.wrote(written);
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
        self.sup.stop_by(
            self.time(),
            crate::supervisor::EventKind::WriteFailed,
            &cause,
        );
    }

    /// What happened this period: the plant's truth, or (on hardware) the sensors with the
    /// model's torque.
    fn truth(&self, s: &Sensors, valves: &[ValveState; MAX_MUSCLES]) -> Truth {
        crate::plant::truth_or_estimate(&*self.plant, s, valves)
    }

    /// Logs the supervisor's events not logged yet.
    fn emit_trips(&mut self) {
        while self.sup_events < self.sup.events.len() {
            let e = self.sup.events[self.sup_events].clone();
            self.sup_events += 1;
            self.emit(LogEvent::Trip(e));
        }
    }

    /// Asks the stop source; on the first stop trips the supervisor with its kind.
    fn check_stop(&mut self) {
        if self.log.interrupted.is_some() {
            return;
        }
        let Some(stop) = self.stop.stop() else {
            return;
        };
        let time = self.time();
        self.sup.stop_by(time, stop.kind, &stop.cause);
        self.log.interrupted = Some(stop.name.clone());
        self.emit(LogEvent::Interrupted {
            time,
            signal: stop.name,
        });
    }

    /// One supervisor period; returns whether the exercises must stop (a trip or a signal).
    fn step(
        &mut self,
        command: [ValveState; MAX_MUSCLES],
        exercise: i32,
        rep: u32,
    ) -> Result<bool, TherapyError> {
        self.check_stop();
        let time = self.time();
        let dt = self.protocol.period;
        let n_m = self.plant.model().muscle_count();
        let s = self.plant.sensors();
        let out = self.sup.step(&s, &command[..n_m]);
        self.emit_trips();
        self.last = Some(s);
        if let Err(e) = crate::link::apply_output(&mut *self.plant, &out, n_m, &mut self.latched) {
            return self.link_failed(e);
        }
        let x = self.truth(&s, &out.valves);
        let (started, ended) = self.ledger.sample(time, dt, &x);
        for b in started {
            self.emit(LogEvent::BreachStart(b));
        }
        for b in ended {
            self.emit(LogEvent::BreachEnd(b));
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
            self.emit(LogEvent::Fault { time, what });
        }
        // a write that failed this period has tripped the supervisor: its trip goes out now
        self.emit_trips();
        Ok(self.sup.reaction().is_some() || self.log.interrupted.is_some())
    }

    /// The end of a session on hardware: the supply shut off and every valve blocked, so the
    /// device is left without pressure to give (not to its watchdog).
    fn end_on_hardware(&mut self) {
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
        self.emit(LogEvent::Link { time, what });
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
        self.emit_trips();
        self.log.link_lost = Some(cause);
        self.emit(LogEvent::Link { time, what });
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
                });
                let (ia, ib) = pair(self.plant.model(), ex.direction)?;
                let stopped = match ex.settings {
                    Settings::Track { .. } => self.tracked(Rep { j, rep, ex, ia, ib })?,
                    _ => self.scheduled(Rep { j, rep, ex, ia, ib })?,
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
    fn scheduled(&mut self, r: Rep<'_>) -> Result<bool, TherapyError> {
        let Rep { j, rep, ex, ia, ib } = r;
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
    fn tracked(&mut self, r: Rep<'_>) -> Result<bool, TherapyError> {
        let Rep { j, rep, ex, ia, ib } = r;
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
            started_utc: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64()),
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
        r.end_on_hardware();
    }
    for b in r.ledger.finish() {
        r.emit(LogEvent::BreachEnd(b));
    }
    r.log.breaches = r.ledger.all().cloned().collect();
    r.log.duration = r.time();
    let (time, completed) = (r.time(), r.log.completed);
    r.emit(LogEvent::End { time, completed });
    let flushed = r.rec.flush();
    r.wrote(flushed);
    Ok(r.log)
}
