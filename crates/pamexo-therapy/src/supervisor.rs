//! The safety supervisor: runs at a fixed rate (0.1 to 10 ms, default 1 ms) between the schedule
//! or controller and the valves. Every period it
//!
//! 1. checks sensor health: non-finite readings, stale ones (an angle sensor that delivered no
//!    new sample for longer than `max_sensor_age`) and readings outside the physically possible
//!    range;
//! 2. checks the supply line against the regulator's setpoint;
//! 3. checks the plant against its model over a window of fixed length in time
//!    ([`SupervisorConfig::window`], 20 ms). Pressures: from the measurement at the window's
//!    start the chamber equations run open loop under the valves really commanded, the measured
//!    supply line and the measured joint motion; a pressure that departs from it by more than
//!    [`SupervisorConfig::pressure_residual`] (Pa) means a stuck valve, a leak or a supply
//!    fault. Where the plant reports when the valves switched ([`Sensors::switched`]), the
//!    prediction switches then, with an allowance for the interval's width. Joints: each period the joints are run from the previous measurement with the
//!    measured pressures (linear between the two samples, so a pressure fault does not look
//!    like a torque); each rate residual becomes the impulse of the constant external torque that
//!    would leave it on the damped joint ([`external_impulse`]), and a sum over the window beyond
//!    [`SupervisorConfig::external_torque`] times the window means an external torque (a
//!    spasm), about sum / elapsed time.
//!    Thresholds and window are physical, so detection does not depend on the period;
//! 4. before a trip, predicts the next period's state under the command and checks every limit
//!    of the profile on it (torque, range, speed, pressure, 300 N per muscle), and from there
//!    follows the reaction a trip would take until the wrist is at rest (the stopping check,
//!    `supervisor/stopping.rs`): a command is allowed only while that reaction keeps every limit.
//!
//! On a finding it trips: it commands the supply shut-off / dump valve and takes a safe
//! reaction chosen by the kind of fault ([`Reaction`]). It keeps checking after the trip and
//! escalates (hold → vent → vent now) when a later finding asks for more; it never resumes
//! until [`Supervisor::reset`]. Once a sensor has failed, the model comparison (step 3) leaves
//! out what depends on it for good (it would compare the plant with a broken sensor): a failed
//! angle sensor keeps its last good angle and its DOF and muscles are no longer compared; a
//! failed pressure sensor stops the comparison.
//!
//! The staged vent ([`Reaction::Vent`]) keeps the wrist slow and the device's torque balanced
//! while the muscles empty: a muscle stays blocked while it is the counterweight of the net
//! muscle torque on a DOF, or while it brakes a joint moving faster than
//! [`SupervisorConfig::brake_speed_fraction`] of the speed limit or heading for the end of its
//! range within [`SupervisorConfig::range_lookahead`]; every other muscle exhausts.
//! A muscle at or above the pressure limit always exhausts. [`Reaction::VentNow`] opens the
//! dump valves and sets the directional valves by the counterweight rule alone: the dump vents
//! every muscle, and until it is open a counterweight that exhausted while a spasm shortens it
//! would let the other muscle's torque grow (docs/therapy.md, "Venting against a spasm").

mod config;
mod events;
mod health;
mod leak;
mod limits;
mod residuals;
mod stopping;
mod valves;

pub use config::SupervisorConfig;
pub use events::{Event, EventKind, Output, Reaction};
use limits::*;
pub use residuals::external_impulse;
use residuals::*;

pub use stopping::{
    FINE_STEP, FINE_TIME, REST_ACCEL, REST_SPEED, SAME_START, SLACK, STOP_HORIZON, STOP_MIN,
    STOP_RANGE_GUARD, STOP_SPEED_GUARD, STOP_STEP,
};

use crate::profile::Profile;
use crate::sensors::Sensors;
use crate::DEVICE_FORCE_LIMIT_N;
use pamexo_model::{Model, ValveState, MAX_DOF, MAX_MUSCLES, MAX_STATE};

/// The allowed supervisor periods, s (0.1 to 10 ms).
pub const PERIOD_RANGE: (f64, f64) = (1e-4, 1e-2);

/// Largest step of the supervisor's model predictions, s.
pub const PREDICTION_STEP: f64 = 1e-4;

/// Largest step of the joints-only prediction, s: the joints' own frequencies are below
/// 100 rad/s, so 1 ms keeps RK4's error far below the rate threshold.
pub const JOINT_STEP: f64 = 1e-3;

/// The default external-torque threshold, N·m: about five times the largest estimate measured
/// without any fault (0.1 to 10 ms periods, every exercise kind; docs/therapy.md), and a quarter
/// of the weakest spasm the campaigns inject (0.2 N·m).
pub const EXTERNAL_TORQUE_N_M: f64 = 0.05;

/// How many periods old a sensor value may be with [`SupervisorConfig::for_period`].
pub const MAX_SENSOR_AGE_PERIODS: f64 = 3.0;

/// A finding of one check.
struct Finding {
    kind: EventKind,
    cause: String,
    values: Vec<(String, f64)>,
    reaction: Reaction,
}

/// The supervisor.
pub struct Supervisor {
    model: Model,
    predict: Model,
    profile: Profile,
    config: SupervisorConfig,
    reaction: Option<Reaction>,
    shut_off_at: Option<f64>,
    window: Option<Window>,
    previous: Option<(Sensors, [ValveState; MAX_MUSCLES])>,
    /// The valves in force before those of `previous` took effect.
    earlier: [ValveState; MAX_MUSCLES],
    reported: Vec<(EventKind, String)>,
    sensor_failed: bool,
    angle_failed: [Option<f64>; MAX_DOF],
    last_angle: [f64; MAX_DOF],
    /// Every trip and escalation so far.
    pub events: Vec<Event>,
    /// The largest residuals seen so far: |pressure| (Pa) and the external-torque estimate per
    /// DOF (N·m, impulse over a window); the measured floor the thresholds stand above.
    peaks: Residuals,
    /// Steps the stopping check has taken so far, and how many checks.
    stopping_work: std::cell::Cell<(u64, u64)>,
    /// Per DOF, the angle sensor's last sample counter and the time it was first seen.
    seq_since: [(u64, f64); MAX_DOF],
    /// The last start the stopping check passed.
    stop_passed: std::cell::Cell<Option<[f64; MAX_STATE]>>,
    /// The reaction chosen for the first leak found (`supervisor/leak.rs`), kept for the
    /// findings after it.
    leak_choice: std::cell::Cell<Option<Reaction>>,
    /// The muscles' dump valves as an orifice (Eqs. 1-2), with their response time, s.
    dump: Option<(pamexo_model::orifice::Restriction, f64)>,
}

/// The largest residuals a supervisor has seen ([`Supervisor::residual_peaks`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Residuals {
    /// Largest |pressure residual| of any compared muscle, Pa.
    pub pressure: f64,
    /// Largest external-torque estimate per DOF, N·m.
    pub torque: [f64; MAX_DOF],
}

impl Supervisor {
    /// A supervisor for `model` (the nominal plant, with the patient's wrist) and `profile`;
    /// the configuration is checked.
    pub fn new(model: Model, profile: Profile, config: SupervisorConfig) -> Result<Self, String> {
        config.check()?;
        let dump = config
            .muscle_dump
            .map(|(area, response)| (crate::vent::orifice(&model, area), response));
        Ok(Supervisor {
            dump,
            predict: model.clone(),
            model,
            profile,
            config,
            reaction: None,
            shut_off_at: None,
            window: None,
            previous: None,
            earlier: [ValveState::Block; MAX_MUSCLES],
            reported: Vec::new(),
            sensor_failed: false,
            angle_failed: [None; MAX_DOF],
            last_angle: [0.0; MAX_DOF],
            events: Vec::new(),
            peaks: Residuals::default(),
            stopping_work: std::cell::Cell::new((0, 0)),
            stop_passed: std::cell::Cell::new(None),
            leak_choice: std::cell::Cell::new(None),
            seq_since: [(u64::MAX, f64::NAN); MAX_DOF],
        })
    }

    /// The nominal model, with the regulator's new setpoint as its supply.
    pub fn set_model(&mut self, model: Model) {
        self.model = model;
        self.window = None;
    }

    /// The first trip, if any.
    pub fn tripped(&self) -> Option<&Event> {
        self.events.first()
    }

    /// The reaction in force (`None` while running).
    pub fn reaction(&self) -> Option<Reaction> {
        self.reaction
    }

    /// Clears a trip (an operator's decision, with the plant restarted); the next period starts
    /// without a prediction.
    pub fn reset(&mut self) {
        self.reaction = None;
        self.shut_off_at = None;
        self.previous = None;
        self.window = None;
        self.reported.clear();
        self.sensor_failed = false;
        self.angle_failed = [None; MAX_DOF];
        self.seq_since = [(u64::MAX, f64::NAN); MAX_DOF];
        self.stop_passed.set(None);
        self.leak_choice.set(None);
    }

    /// Whether DOF `k`'s angle sensor has delivered no new sample for longer than
    /// `max_sensor_age`: a terminal whose tick a read missed once is not frozen.
    fn frozen(&self, s: &Sensors, k: usize) -> bool {
        s.time - self.seq_since[k].1 > self.config.max_sensor_age
    }

    /// The largest residuals seen while running (before a trip).
    pub fn residual_peaks(&self) -> Residuals {
        self.peaks
    }

    /// The stopping check's work so far: (model steps, checks).
    pub fn stopping_work(&self) -> (u64, u64) {
        self.stopping_work.get()
    }

    /// The period, s.
    pub fn period(&self) -> f64 {
        self.config.period
    }

    /// Trips (or escalates) on a stop from outside the loop (`kind`: a signal, the operator's
    /// emergency stop, a lost operator): the profile's reaction.
    pub fn stop_by(&mut self, time: f64, kind: EventKind, cause: &str) {
        self.record(
            time,
            Finding {
                kind,
                cause: cause.into(),
                values: vec![],
                reaction: self.profile_reaction(),
            },
        );
    }

    /// Trips (or escalates) on a failed link to the plant: the profile's reaction. The plant's
    /// own watchdog must then make it safe when the link cannot carry the safe state.
    pub fn communication_lost(&mut self, time: f64, cause: &str) {
        self.record(
            time,
            Finding {
                kind: EventKind::Communication,
                cause: cause.into(),
                values: vec![],
                reaction: self.profile_reaction(),
            },
        );
    }

    /// The measured state; a DOF whose angle sensor failed keeps its last good angle (and a
    /// zero rate where the rate is not finite), so the other DOF stays checkable.
    fn state_of(&self, s: &Sensors) -> [f64; MAX_STATE] {
        let m = &self.model;
        let mut y = [0.0; MAX_STATE];
        for k in 0..m.dofs() {
            y[m.angle_index(k)] = self.angle_failed[k].unwrap_or(s.angle[k]);
            y[m.rate_index(k)] = if s.rate[k].is_finite() {
                s.rate[k]
            } else {
                0.0
            };
        }
        for i in 0..m.muscle_count() {
            y[m.pressure_index(i)] = s.pressure[i];
        }
        y
    }

    /// The profile's reaction to a fault that does not ask for more.
    fn profile_reaction(&self) -> Reaction {
        match self.profile.safe_state {
            ValveState::Block => Reaction::Hold,
            _ => Reaction::Vent,
        }
    }

    /// Records a finding: the first trip, an escalation, or a new kind of finding after the
    /// trip (each subject once).
    fn record(&mut self, time: f64, f: Finding) {
        let first = self.reaction.is_none();
        let escalates = self.reaction.is_some_and(|r| f.reaction > r);
        let subject = (
            f.kind,
            f.values.first().map_or(String::new(), |v| v.0.clone()),
        );
        let new = !self.reported.contains(&subject);
        if !(first || escalates || new) {
            return;
        }
        self.reported.push(subject);
        let reaction = self.reaction.map_or(f.reaction, |r| r.max(f.reaction));
        self.reaction = Some(reaction);
        self.shut_off_at.get_or_insert(time);
        self.events.push(Event {
            time,
            kind: f.kind,
            cause: f.cause,
            values: f.values,
            reaction,
            first,
        });
    }

    /// One period: takes the sensors and the commanded valves, returns what to apply.
    pub fn step(&mut self, s: &Sensors, command: &[ValveState]) -> Output {
        let mut cmd = [ValveState::Block; MAX_MUSCLES];
        let n_m = self.model.muscle_count().min(command.len());
        cmd[..n_m].copy_from_slice(&command[..n_m]);
        for k in 0..self.model.dofs() {
            if s.angle_seq[k] != self.seq_since[k].0 {
                self.seq_since[k] = (s.angle_seq[k], s.time);
            }
        }
        let health = self.check_health(s);
        self.note_failed_sensors(s, health.is_some());
        let mut findings: Vec<Finding> = [health, self.check_supply(s)]
            .into_iter()
            .flatten()
            .collect();
        // nothing can escalate beyond venting now (and the dump valves are not modelled); after
        // a sensor fault the model would be compared with a broken sensor
        if self.reaction != Some(Reaction::VentNow) && !self.sensor_failed {
            findings.extend(self.check_residuals(s));
        }
        // the most demanding reaction first, so the trip itself takes it
        findings.sort_by_key(|f| std::cmp::Reverse(f.reaction));
        for f in findings {
            self.record(s.time, f);
        }
        if self.reaction.is_none() {
            if let Some(f) = self.check_limits(s, &cmd) {
                self.record(s.time, f);
            }
        }
        let valves = match self.reaction {
            None => cmd,
            Some(r) => {
                if let Some(f) = self.check_hold(s, r) {
                    self.record(s.time, f);
                }
                self.safe_valves(s)
            }
        };
        if let Some((_, before)) = self.previous {
            self.earlier = before;
        }
        self.previous = Some((*s, valves));
        Output {
            valves,
            shut_off: self.shut_off_at.is_some(),
            dump_muscles: self.reaction == Some(Reaction::VentNow),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::joint_between;

    #[test]
    fn the_joint_between_two_samples_follows_a_cubic_exactly() {
        // theta(t) = 0.1 + 2 t - 30 t^2 + 400 t^3 over a 6 ms period; a line would be off by
        // up to 0.03 rad/s in rate
        let f = |t: f64| {
            (
                0.1 + 2.0 * t - 30.0 * t * t + 400.0 * t.powi(3),
                2.0 - 60.0 * t + 1200.0 * t * t,
            )
        };
        let h = 6e-3;
        for i in 0..=12 {
            let t = h * i as f64 / 12.0;
            let (a, w) = joint_between(f(0.0), f(h), h, t);
            assert!((a - f(t).0).abs() < 1e-12, "angle at {t}");
            assert!((w - f(t).1).abs() < 1e-9, "rate at {t}");
        }
    }
}
