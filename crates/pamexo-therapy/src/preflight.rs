//! The check before a session starts: the protocol, without its injected faults, runs once on
//! the nominal simulated plant through the same supervisor. An exercise that would trip the
//! supervisor or break a limit there (its stopping check included: the reaction could no
//! longer stop the wrist inside the limits) cannot be run safely, and the session is refused
//! before anything moves, naming the exercise, the repetition, the limit and the margin,
//! rather than stopped half-way. The same check keeps the planner's plans inside the envelope.

use crate::error::TherapyError;
use crate::planner::{plan_with, Answer, Request, Settings};
use crate::profile::Profile;
use crate::record::{LogEvent, Recorder, Row};
use crate::session::{run, Exercise, Pacing, Protocol, SessionLog, StopSource};
use std::io;
use std::sync::atomic::AtomicUsize;

/// Keeps only the events (a dry run writes no trace).
#[derive(Default)]
struct Events(Vec<LogEvent>);

impl Recorder for Events {
    fn row(&mut self, _: &Row) -> io::Result<()> {
        Ok(())
    }
    fn event(&mut self, event: &LogEvent) -> io::Result<()> {
        self.0.push(event.clone());
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// The exercise, repetition and its start time in force at `time`.
fn where_at(protocol: &Protocol, events: &[LogEvent], time: f64) -> String {
    let start = events.iter().rev().find_map(|e| match e {
        LogEvent::RepetitionStart {
            time: t,
            exercise,
            repetition,
            ..
        } if *t <= time + 1e-12 => Some((*t, *exercise, *repetition)),
        _ => None,
    });
    match start {
        Some((t, j, rep)) => format!(
            "exercise {:?}, repetition {rep}, {:.3} s into it",
            protocol.exercises[j].name,
            time - t
        ),
        None => format!("{time:.3} s into the session"),
    }
}

/// Runs the fault-free protocol on the nominal simulated plant; an error names the first
/// trip or breach (module docs). On success, the dry run's log (its peaks are what the session
/// will do without a fault).
pub fn preflight(protocol: &Protocol) -> Result<SessionLog, TherapyError> {
    preflight_until(protocol, &AtomicUsize::new(0))
}

/// [`preflight`], asking `stop` every period as a session does: a stop (a signal) ends the dry
/// run within one period with [`TherapyError::Interrupted`].
pub fn preflight_until(
    protocol: &Protocol,
    stop: &dyn StopSource,
) -> Result<SessionLog, TherapyError> {
    let mut dry = protocol.clone();
    dry.faults.clear();
    // as fast as it computes: the plant is simulated, whatever the session's pacing
    dry.pacing = Pacing::Fast;
    let mut events = Events::default();
    let log = run(&dry, &mut events, stop)?;
    if let Some(signal) = log.interrupted {
        return Err(TherapyError::Interrupted(signal));
    }
    let refuse = |what: String| {
        Err(TherapyError::Unsafe(format!(
            "the protocol cannot be run safely for patient {:?}: {what}; change the exercise (a lower P_init, a longer actuation, a lower frequency) or the profile",
            protocol.profile.name
        )))
    };
    if let Some(trip) = log.trip() {
        return refuse(format!(
            "without any fault the supervisor would stop it at {} ({}: {})",
            where_at(protocol, &events.0, trip.time),
            trip.kind.name(),
            trip.cause
        ));
    }
    if let Some(b) = log.breaches.first() {
        return refuse(format!(
            "without any fault the wrist would break {} by {:.3} at {}",
            b.name,
            b.peak_excess,
            where_at(protocol, &events.0, b.start)
        ));
    }
    Ok(log)
}

/// The supervisor period, pre-charge and rest of the dry run of a plan: a session's defaults.
const PLAN_PERIOD: f64 = 1e-3;
const PLAN_PRECHARGE: f64 = 2.0;
const PLAN_REST: f64 = 1.0;

/// One repetition of `settings` for `profile` as a session would run it, through the
/// supervisor on the nominal simulated plant; an error names the trip or breach.
pub fn check_plan(
    profile: &Profile,
    request: &Request,
    settings: &Settings,
) -> Result<(), TherapyError> {
    let protocol = Protocol {
        profile: profile.clone(),
        period: PLAN_PERIOD,
        pacing: Pacing::Fast,
        precharge: PLAN_PRECHARGE,
        settle: PLAN_REST,
        exercises: vec![Exercise {
            name: "plan".into(),
            direction: request.direction,
            settings: *settings,
            repetitions: 1,
            rest: PLAN_REST,
        }],
        faults: Vec::new(),
    };
    preflight(&protocol).map(|_| ())
}

/// Plans a request (`planner::plan_with`): at most `keep` ranked plans, each of which also ran
/// through the supervisor on the simulated plant without a trip or a breach ([`check_plan`]).
pub fn plan(profile: &Profile, request: &Request, keep: usize) -> Result<Answer, TherapyError> {
    plan_with(profile, request, keep, &|s| {
        check_plan(profile, request, s).map_err(|e| e.to_string())
    })
}
