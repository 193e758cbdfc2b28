//! A plant driven step by step through the supervisor, for controller and learning research
//! (Python's `pamexo.Plant`, Gymnasium style): the caller proposes valve commands, the
//! supervisor checks every period exactly as in a session (the commands pass, or its reaction
//! replaces them), the plant advances, and the caller sees the sensors, the valves applied, the
//! supervisor's events and every breach of the patient's limits (from the plant's truth when it
//! has one). The plant is any [`Plant`]. On one whose time passes by itself (hardware,
//! [`Plant::realtime`]) every period is paced by a [`Scheduler`] from the first step on, so a
//! call of `dt` s takes `dt` s of wall time.

use crate::ledger::{Breach, Ledger};
use crate::link::{apply_output, command_after_link_failure};
use crate::plant::{truth_or_estimate, Latched, Plant, Sensors, SimulatedPlant};
use crate::realtime::{Scheduler, Timing};
use crate::supervisor::{Event, Reaction, Supervisor, SupervisorConfig};
use crate::{Profile, TherapyError};
use pamexo_model::{ValveState, MAX_MUSCLES, MAX_STATE};

/// What one call of [`Stepper::step`] saw.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutcome {
    /// The sensors after the step.
    pub sensors: Sensors,
    /// The valves applied in the last period (the command, or the supervisor's reaction).
    pub applied: [ValveState; MAX_MUSCLES],
    /// The supervisor's events during the step.
    pub events: Vec<Event>,
    /// Breaches that started during the step.
    pub breaches: Vec<Breach>,
    /// The reaction in force (None while nothing tripped).
    pub reaction: Option<Reaction>,
    /// Whether the supply is shut off.
    pub shut_off: bool,
}

/// A failed link to the plant: why, when, and whether the safe state got through after it.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkFailure {
    /// What failed (the link's error).
    pub cause: String,
    /// Plant time of the failure, s.
    pub time: f64,
    /// Whether the device acknowledged the safe state sent after the failure (when it did not,
    /// its own watchdog must vent).
    pub safe_state_confirmed: bool,
    /// The reaction in force (the supervisor tripped on `communication`).
    pub reaction: Option<Reaction>,
}

impl LinkFailure {
    /// The failure in words: the cause, the trip and what became of the safe state.
    pub fn message(&self) -> String {
        format!(
            "the link to the plant failed at t = {:.3} s: {}; the supervisor tripped (communication, reaction {}); {}",
            self.time,
            self.cause,
            self.reaction.map_or("none", Reaction::name),
            if self.safe_state_confirmed {
                "the device acknowledged the safe state"
            } else {
                "the safe state was not acknowledged: the device's watchdog must vent"
            }
        )
    }
}

/// A supervised plant.
pub struct Stepper {
    plant: Box<dyn Plant + Send>,
    supervisor: Supervisor,
    ledger: Ledger,
    applied: [ValveState; MAX_MUSCLES],
    latched: Latched,
    seen_events: usize,
    clock: Option<Scheduler>,
    failure: Option<LinkFailure>,
}

/// The longest step one call may take, s.
pub const MAX_STEP: f64 = 3600.0;

impl Stepper {
    /// A stepper over `plant` watched by `supervisor` against `profile`'s limits.
    pub fn new(plant: Box<dyn Plant + Send>, supervisor: Supervisor, profile: &Profile) -> Self {
        let m = plant.model();
        let names: Vec<String> = m.muscles().iter().map(|x| x.name.clone()).collect();
        let ledger = Ledger::new(profile, m.dof_names(), &names);
        Stepper {
            plant,
            supervisor,
            ledger,
            applied: [ValveState::Block; MAX_MUSCLES],
            latched: Latched::default(),
            seen_events: 0,
            clock: None,
            failure: None,
        }
    }

    /// The failed link, once one failed: every later step is refused with it.
    pub fn link_failure(&self) -> Option<&LinkFailure> {
        self.failure.as_ref()
    }

    /// The real-time loop's accounting so far (a plant paced by the clock), else `None`.
    pub fn timing(&self) -> Option<Timing> {
        self.clock.as_ref().map(Scheduler::timing)
    }

    /// The simulated plant of a scenario (its model, initial state and safety valves; RK4
    /// steps of 0.1 ms) with a supervisor of `period` s for `profile`.
    pub fn simulated(
        scenario: &pamexo_scenario::Scenario,
        profile: Profile,
        period: f64,
    ) -> Result<Stepper, TherapyError> {
        let model = scenario.simulation.model.clone();
        let mut y0 = [0.0; MAX_STATE];
        let init = &scenario.simulation.initial_state;
        y0[..init.len()].copy_from_slice(init);
        let plant = SimulatedPlant::new(model.clone(), y0, 1e-4, Vec::new(), scenario.safety);
        let config = SupervisorConfig::for_period(period).with_safety(&scenario.safety);
        let supervisor =
            Supervisor::new(model, profile.clone(), config).map_err(TherapyError::Run)?;
        Ok(Stepper::new(Box::new(plant), supervisor, &profile))
    }

    /// The supervisor's period, s.
    pub fn period(&self) -> f64 {
        self.supervisor.period()
    }

    /// The plant's muscle names, in command order.
    pub fn muscles(&self) -> Vec<String> {
        self.plant
            .model()
            .muscles()
            .iter()
            .map(|m| m.name.clone())
            .collect()
    }

    /// The sensors now.
    pub fn sensors(&self) -> Sensors {
        self.plant.sensors()
    }

    /// Every breach so far (open ones included).
    pub fn breaches(&self) -> Vec<Breach> {
        self.ledger.all().cloned().collect()
    }

    /// Proposes `command` (one state per muscle) for `dt` s: a whole number of supervisor
    /// periods (at least one, at most [`MAX_STEP`]). Each period the supervisor checks the
    /// sensors and passes or replaces the command.
    pub fn step(&mut self, command: &[ValveState], dt: f64) -> Result<StepOutcome, TherapyError> {
        if let Some(f) = &self.failure {
            return Err(TherapyError::Device(format!(
                "{} (a failed link is not stepped again: start over)",
                f.message()
            )));
        }
        let n_m = self.plant.model().muscle_count();
        if command.len() != n_m {
            return Err(TherapyError::Run(format!(
                "command: {} valve states for {n_m} muscles ({})",
                command.len(),
                self.muscles().join(", ")
            )));
        }
        let period = self.period();
        let periods = (dt / period).round();
        if !(dt.is_finite() && dt > 0.0 && dt <= MAX_STEP)
            || periods < 1.0
            || (periods * period - dt).abs() > 1e-9 * dt.max(period)
        {
            return Err(TherapyError::Run(format!(
                "dt = {dt} s: expected a whole number of supervisor periods ({period} s), up to {MAX_STEP} s"
            )));
        }
        let mut breaches = Vec::new();
        for _ in 0..periods as u64 {
            breaches.extend(self.period_once(command, period)?);
        }
        let events = self.supervisor.events[self.seen_events..].to_vec();
        self.seen_events = self.supervisor.events.len();
        Ok(StepOutcome {
            sensors: self.plant.sensors(),
            applied: self.applied,
            events,
            breaches,
            reaction: self.supervisor.reaction(),
            shut_off: self.latched.shut_off,
        })
    }

    /// One supervisor period, as in a session: sensors, check, safety valves, valves, ledger,
    /// advance.
    fn period_once(
        &mut self,
        command: &[ValveState],
        period: f64,
    ) -> Result<Vec<Breach>, TherapyError> {
        let n_m = command.len();
        let s = self.plant.sensors();
        let out = self.supervisor.step(&s, command);
        let applied = apply_output(&mut *self.plant, &out, n_m, &mut self.latched);
        self.link(&s, applied)?;
        self.applied = out.valves;
        let x = truth_or_estimate(&*self.plant, &s, &out.valves);
        let (started, _) = self.ledger.sample(s.time, period, &x);
        if self.plant.realtime() {
            self.clock
                .get_or_insert_with(|| Scheduler::new(period))
                .wait();
        }
        let advanced = self.plant.advance(period);
        self.link(&s, advanced)?;
        Ok(started)
    }

    /// A failed link trips the supervisor and commands the safe state once more (every safety
    /// command again; it may not get through, and the device's watchdog then vents) before its
    /// error is returned.
    fn link(&mut self, s: &Sensors, r: Result<(), TherapyError>) -> Result<(), TherapyError> {
        let Err(TherapyError::Device(cause)) = &r else {
            return r;
        };
        let sent =
            command_after_link_failure(&mut *self.plant, &mut self.supervisor, s, s.time, cause);
        if let Ok((latched, valves)) = &sent {
            self.latched = *latched;
            self.applied = *valves;
        }
        let failure = LinkFailure {
            cause: cause.clone(),
            time: s.time,
            safe_state_confirmed: sent.is_ok(),
            reaction: self.supervisor.reaction(),
        };
        let message = failure.message();
        self.failure = Some(failure);
        Err(TherapyError::Device(message))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stepper() -> Stepper {
        let scenario = pamexo_scenario::parse(
            &pamexo_scenario::presets::text("wrist-paper").unwrap(),
            "wrist-paper",
        )
        .unwrap();
        let profile = Profile::load("passive").unwrap();
        Stepper::simulated(&scenario, profile, 1e-3).unwrap()
    }

    #[test]
    fn commands_pass_while_safe_and_the_joint_moves() {
        let mut s = stepper();
        let before = s.sensors().angle[0];
        // exhaust the extensor: the wrist flexes
        let cmd = [
            ValveState::Exhaust,
            ValveState::Block,
            ValveState::Block,
            ValveState::Block,
        ];
        let o = s.step(&cmd, 0.2).unwrap();
        assert_eq!(&o.applied[..4], &cmd);
        assert!(o.events.is_empty(), "{:?}", o.events);
        assert!((o.sensors.time - 0.2).abs() < 1e-9);
        assert!((o.sensors.angle[0] - before).abs() > 1e-3);
    }

    #[test]
    fn bad_steps_are_refused() {
        let mut s = stepper();
        let cmd = [ValveState::Block; 4];
        assert!(s.step(&cmd[..3], 0.01).is_err());
        assert!(s.step(&cmd, 0.0).is_err());
        assert!(s.step(&cmd, 1.5e-3).is_err());
        assert!(s.step(&cmd, f64::NAN).is_err());
        assert!(s.step(&cmd, 0.002).is_ok());
    }
}
