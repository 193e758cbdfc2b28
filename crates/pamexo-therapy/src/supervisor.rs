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

mod leak;
mod stopping;

pub use stopping::{
    FINE_STEP, FINE_TIME, REST_ACCEL, REST_SPEED, SAME_START, SLACK, STOP_HORIZON, STOP_MIN,
    STOP_SPEED_GUARD, STOP_STEP,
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

/// Settings of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// Period, s, within [`PERIOD_RANGE`].
    pub period: f64,
    /// Length of a residual window, s.
    pub window: f64,
    /// Largest pressure deviation from the model over a window, Pa.
    pub pressure_residual: f64,
    /// Largest external torque the joint residuals may show, N·m: a DOF trips when the impulses
    /// of its rate residuals ([`external_impulse`]) summed over a window exceed this torque times
    /// the window. A torque, not a rate, so a light joint is not more sensitive than a heavy one.
    pub external_torque: f64,
    /// Largest deviation of the supply line from the regulator's setpoint, Pa.
    pub supply_tolerance: f64,
    /// Time the supply line may take to reach atmosphere after the shut-off command, s.
    pub shutoff_timeout: f64,
    /// Physically possible pressure readings, Pa abs.
    pub pressure_range: (f64, f64),
    /// Physically possible angle readings, rad (absolute).
    pub angle_range: f64,
    /// Share of the speed limit above which the staged vent brakes a joint.
    pub brake_speed_fraction: f64,
    /// Net muscle torque on a DOF above which the staged vent keeps the counterweight, N·m.
    pub balance_torque: f64,
    /// The staged vent also brakes a joint that would reach the end of its range within this
    /// time at its present rate, s.
    pub range_lookahead: f64,
    /// Step of the stopping check's RK4, s ([`STOP_STEP`]).
    pub stop_step: f64,
    /// Longest reaction the stopping check follows, s ([`STOP_HORIZON`]).
    pub stop_horizon: f64,
    /// Oldest a sensor value may be when it is used, s (its [`crate::sensors::Stamp`] against
    /// the sample's time); at least one period.
    pub max_sensor_age: f64,
    /// The muscles' dump valves that [`Reaction::VentNow`] opens: (effective area m², time
    /// from the command until they are open s), from the plant's `[safety]`; `None`: the plant
    /// has none, and the reaction vents through the directional valves alone.
    /// [`Supervisor::stopping_path`] follows that reaction with them; the stopping check does
    /// not follow the dump yet (docs/therapy.md).
    pub muscle_dump: Option<(f64, f64)>,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            period: 1e-3,
            window: 20e-3,
            pressure_residual: 1000.0,
            external_torque: EXTERNAL_TORQUE_N_M,
            supply_tolerance: 0.2e5,
            shutoff_timeout: 50e-3,
            pressure_range: (0.5e5, 12e5),
            angle_range: 90f64.to_radians(),
            brake_speed_fraction: 0.5,
            balance_torque: 0.05,
            range_lookahead: 0.25,
            max_sensor_age: 3e-3,
            stop_step: STOP_STEP,
            stop_horizon: STOP_HORIZON,
            muscle_dump: None,
        }
    }
}

impl SupervisorConfig {
    /// The defaults at another period: values may be [`MAX_SENSOR_AGE_PERIODS`] periods old
    /// (at least the default's 3 ms).
    pub fn for_period(period: f64) -> Self {
        let d = SupervisorConfig::default();
        SupervisorConfig {
            period,
            max_sensor_age: d.max_sensor_age.max(MAX_SENSOR_AGE_PERIODS * period),
            ..d
        }
    }

    /// These settings with the dump valves of a plant's `[safety]` (none when its area is 0).
    pub fn with_safety(self, safety: &pamexo_scenario::SafetyValves) -> Self {
        SupervisorConfig {
            muscle_dump: (safety.muscle_dump_area > 0.0)
                .then_some((safety.muscle_dump_area, safety.muscle_dump_response)),
            ..self
        }
    }

    /// Checks the settings; the message names the field, its value and the range.
    pub fn check(&self) -> Result<(), String> {
        let (lo, hi) = PERIOD_RANGE;
        if !(self.period >= lo && self.period <= hi) {
            return Err(format!(
                "supervisor period = {} ms: must lie in [{}, {}] ms",
                self.period * 1e3,
                lo * 1e3,
                hi * 1e3
            ));
        }
        for (name, v) in [
            ("window", self.window),
            ("pressure_residual", self.pressure_residual),
            ("external_torque", self.external_torque),
            ("supply_tolerance", self.supply_tolerance),
            ("shutoff_timeout", self.shutoff_timeout),
            ("balance_torque", self.balance_torque),
            ("max_sensor_age", self.max_sensor_age),
            ("stop_step", self.stop_step),
            ("stop_horizon", self.stop_horizon),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "supervisor {name} = {v}: must be finite and positive"
                ));
            }
        }
        if self.max_sensor_age < self.period {
            return Err(format!(
                "supervisor max_sensor_age = {} ms: must be at least the period ({} ms)",
                self.max_sensor_age * 1e3,
                self.period * 1e3
            ));
        }
        if let Some((area, response)) = self.muscle_dump {
            if !(area.is_finite() && area > 0.0 && response.is_finite() && response >= 0.0) {
                return Err(format!(
                    "supervisor muscle_dump = ({area} m², {response} s): the area must be finite and positive, the response finite and not negative"
                ));
            }
        }
        if self.window < self.period {
            return Err(format!(
                "supervisor window = {} ms: must be at least the period ({} ms)",
                self.window * 1e3,
                self.period * 1e3
            ));
        }
        Ok(())
    }

    /// The longest time from the onset of a fault whose residual grows at `rate` (Pa/s for a
    /// pressure, rad/s² for a rate) to its detection, s: the rest of the running window, one
    /// full window's growth to the threshold, and one period of sampling. `None` when the
    /// residual cannot reach the threshold within a window (below the detection floor).
    pub fn detection_bound(&self, threshold: f64, rate: f64) -> Option<f64> {
        let growth = threshold / rate.abs();
        (growth <= self.window).then_some(self.window + growth + self.period)
    }
}

/// The kind of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// A sensor gave a non-finite value.
    SensorNonFinite,
    /// A sensor delivered no new sample, or its value is older than allowed.
    SensorStale,
    /// A sensor's source reports its value unusable.
    SensorInvalid,
    /// The link to the plant failed (hardware: a lost connection, a timeout, a register
    /// error).
    Communication,
    /// A reading outside the possible range.
    SensorOutOfRange,
    /// The supply line departs from the regulator's setpoint, or does not vent when shut off.
    Supply,
    /// A pressure does not follow the model (stuck valve, leak, supply).
    PressureMismatch,
    /// A joint moves as under an external torque (spasm, contact).
    ExternalTorque,
    /// A limit is (or would be within one period) exceeded.
    Limit,
    /// The session was interrupted (a signal).
    Interrupted,
    /// The operator pressed the emergency stop (the console).
    OperatorStop,
    /// The operator's console fell silent: its heartbeat is late or its connection closed.
    OperatorLost,
    /// The session's log could not be written (a full disk, an I/O error, a vanished folder).
    WriteFailed,
}

impl EventKind {
    /// snake_case name for logs.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::SensorNonFinite => "sensor_non_finite",
            EventKind::SensorStale => "sensor_stale",
            EventKind::SensorInvalid => "sensor_invalid",
            EventKind::Communication => "communication",
            EventKind::SensorOutOfRange => "sensor_out_of_range",
            EventKind::Supply => "supply",
            EventKind::PressureMismatch => "pressure_mismatch",
            EventKind::ExternalTorque => "external_torque",
            EventKind::Limit => "limit",
            EventKind::Interrupted => "interrupted",
            EventKind::OperatorStop => "operator_stop",
            EventKind::OperatorLost => "operator_lost",
            EventKind::WriteFailed => "write_failed",
        }
    }
}

/// What the supervisor does once tripped, in increasing order of action. The supply is shut
/// off and dumped in every case; the muscles' dump valves open with [`Reaction::VentNow`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Reaction {
    /// Block every valve (a muscle at the pressure limit exhausts): the wrist holds where it
    /// is.
    Hold,
    /// The staged vent: exhaust every muscle except a counterweight or a brake (module docs).
    Vent,
    /// Open the dump valves, which vent every muscle: nothing may keep air in a muscle (a
    /// spasm, an overpressure). Until they are open, and beside them, the directional valves
    /// exhaust every muscle but the counterweights of the staged vent, without its brakes: a
    /// counterweight exhausting while a spasm shortens it would let the other muscle's torque
    /// grow (module docs).
    VentNow,
}

impl Reaction {
    /// snake_case name for logs.
    pub fn name(self) -> &'static str {
        match self {
            Reaction::Hold => "hold",
            Reaction::Vent => "vent",
            Reaction::VentNow => "vent_now",
        }
    }
}

/// A trip of the supervisor, or a later finding that escalated its reaction.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Time of the sample, s.
    pub time: f64,
    /// Kind.
    pub kind: EventKind,
    /// Cause in words.
    pub cause: String,
    /// The values involved (name, value).
    pub values: Vec<(String, f64)>,
    /// The reaction in force after this event.
    pub reaction: Reaction,
    /// True for the first trip, false for a finding after it.
    pub first: bool,
}

/// What the supervisor commands for the next period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// One state per muscle.
    pub valves: [ValveState; MAX_MUSCLES],
    /// Shut off and dump the supply (latched once true).
    pub shut_off: bool,
    /// Open every muscle's dump valve (latched once true; [`Reaction::VentNow`]).
    pub dump_muscles: bool,
}

/// A finding of one check.
struct Finding {
    kind: EventKind,
    cause: String,
    values: Vec<(String, f64)>,
    reaction: Reaction,
}

/// The open-loop model prediction of a residual window and the summed external impulses (N·m·s).
#[derive(Debug, Clone, Copy)]
struct Window {
    start: f64,
    time: f64,
    state: [f64; MAX_STATE],
    rate_sum: [f64; MAX_DOF],
    /// Per muscle, the part of the pressure residual that the unknown moment of the valves'
    /// switches within the window can explain, Pa (see [`Supervisor::predict_pressures`]).
    allowance: [f64; MAX_MUSCLES],
}

/// One window's comparison of the plant with its model, at a sample.
struct Compared<'a> {
    /// The measured state.
    measured: &'a [f64; MAX_STATE],
    /// The prediction (pressures open loop from the window's start).
    predicted: &'a [f64; MAX_STATE],
    /// Per muscle, the residual the valves' switch times can explain, Pa.
    allowance: &'a [f64; MAX_MUSCLES],
    /// Per DOF, the summed external impulses, N·m·s.
    rate_sum: [f64; MAX_DOF],
    /// Per muscle, the pressure residual at the previous sample, Pa.
    previous: [f64; MAX_MUSCLES],
    /// The time between the two samples, s.
    h: f64,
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

/// How a limit message names a state on the stopping check's path.
fn limits_label(r: Reaction, t: f64) -> String {
    format!(
        "{:.0} ms into a {} started after the next period",
        t * 1e3,
        r.name()
    )
}

/// The angular impulse (N·m·s) of a constant external torque that leaves `joint` with the rate
/// residual `residual` (rad/s) after `h` s from a state the prediction shared: from
/// J ω' = τ − B ω, ω(h) = (τ / B)(1 − e^(−B h / J)), so τ h = residual · J · x / (1 − e^(−x))
/// with x = B h / J (B the bearing and wrist damping). For x → 0 it is J · residual (the light
/// or briefly sampled joint); on a damped joint at a long period the rate settles at τ / B
/// within the period, and the factor keeps the estimate the same at every period.
pub fn external_impulse(joint: &pamexo_model::joint::Joint, residual: f64, h: f64) -> f64 {
    let x = (joint.damping + joint.wrist_damping) * h / joint.inertia;
    let factor = if x < 1e-6 {
        1.0
    } else {
        x / (1.0 - (-x).exp())
    };
    residual * joint.inertia * factor
}

/// A joint's angle (rad) and rate (rad/s) at `t` s into a period of `h` s between two
/// measurements `(angle, rate)`: the cubic Hermite curve through both angles with both rates as
/// slopes, and its derivative. The valves switch at samples, so within a period the joint's
/// acceleration is smooth and the cubic follows it; a straight line would not: a chamber near
/// its supply pressure, whose inflow is steep in the pressure, turns the line's volume-rate
/// error at a fast turn of the joint into a pressure residual above the threshold.
fn joint_between(y0: (f64, f64), y1: (f64, f64), h: f64, t: f64) -> (f64, f64) {
    let s = (t / h).clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    let angle = (2.0 * s3 - 3.0 * s2 + 1.0) * y0.0
        + (s3 - 2.0 * s2 + s) * h * y0.1
        + (3.0 * s2 - 2.0 * s3) * y1.0
        + (s3 - s2) * h * y1.1;
    let rate = (6.0 * s2 - 6.0 * s) * (y0.0 - y1.0) / h
        + (3.0 * s2 - 4.0 * s + 1.0) * y0.1
        + (3.0 * s2 - 2.0 * s) * y1.1;
    (angle, rate)
}

/// RK4 of the whole model under fixed valves over `h` s in steps of at most
/// [`PREDICTION_STEP`] (the plant's own step rule), no allocation.
fn predict(model: &Model, valves: &[ValveState], y: &[f64; MAX_STATE], h: f64) -> [f64; MAX_STATE] {
    predict_part(
        model,
        valves,
        y,
        y,
        y,
        h,
        PREDICTION_STEP,
        0..model.state_len(),
    )
}

/// RK4 over `h` s of the slots in `advance` alone, from `start`, in steps of at most `step`;
/// every other slot moves from its value in `y0` to that in `y1` (the two measurements). The
/// joints run this way with the measured pressures (linear between the samples), the pressures
/// with the measured joints ([`joint_between`]), so each residual answers for its own element.
#[allow(clippy::too_many_arguments)]
fn predict_part(
    model: &Model,
    valves: &[ValveState],
    start: &[f64; MAX_STATE],
    y0: &[f64; MAX_STATE],
    y1: &[f64; MAX_STATE],
    h: f64,
    step: f64,
    advance: std::ops::Range<usize>,
) -> [f64; MAX_STATE] {
    let n = model.state_len();
    let steps = ((h / step) - 1e-9).ceil().max(1.0) as usize;
    let dt = h / steps as f64;
    let at = |x: &[f64; MAX_STATE], t: f64| {
        let mut y = *x;
        for j in (model.pressure_index(0)..n).filter(|j| !advance.contains(j)) {
            y[j] = y0[j] + (y1[j] - y0[j]) * (t / h);
        }
        for k in 0..model.dofs() {
            let (a, w) = (model.angle_index(k), model.rate_index(k));
            if !advance.contains(&a) && !advance.contains(&w) {
                (y[a], y[w]) = joint_between((y0[a], y0[w]), (y1[a], y1[w]), h, t);
            }
        }
        y
    };
    let mut out = *start;
    let mut t = 0.0;
    let (mut k1, mut k2, mut k3, mut k4) = (
        [0.0; MAX_STATE],
        [0.0; MAX_STATE],
        [0.0; MAX_STATE],
        [0.0; MAX_STATE],
    );
    for _ in 0..steps {
        model.rhs(valves, &at(&out, t)[..n], &mut k1[..n]);
        let mut ys = out;
        for j in advance.clone() {
            ys[j] = out[j] + 0.5 * dt * k1[j];
        }
        model.rhs(valves, &at(&ys, t + 0.5 * dt)[..n], &mut k2[..n]);
        for j in advance.clone() {
            ys[j] = out[j] + 0.5 * dt * k2[j];
        }
        model.rhs(valves, &at(&ys, t + 0.5 * dt)[..n], &mut k3[..n]);
        for j in advance.clone() {
            ys[j] = out[j] + dt * k3[j];
        }
        model.rhs(valves, &at(&ys, t + dt)[..n], &mut k4[..n]);
        for j in advance.clone() {
            out[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
        t += dt;
    }
    let mut done = at(&out, h);
    for j in advance {
        done[j] = out[j];
    }
    done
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

    /// Marks the angle sensors that failed this period (kept failed) and, when a failure is
    /// not an angle sensor's, the whole sensor set.
    fn note_failed_sensors(&mut self, s: &Sensors, failed: bool) {
        if !failed {
            self.last_angle = s.angle;
            return;
        }
        let mut any_angle = false;
        for k in 0..self.model.dofs() {
            let stale = self.frozen(s, k);
            let stamp = s.stamps.angle[k];
            let bad = !s.angle[k].is_finite()
                || !s.rate[k].is_finite()
                || !self.usable(s, stamp)
                || s.angle[k].abs() > self.config.angle_range
                || stale;
            if bad && self.angle_failed[k].is_none() {
                self.angle_failed[k] = Some(self.last_angle[k]);
            }
            any_angle |= bad;
        }
        self.sensor_failed |= !any_angle;
    }

    /// A value its source vouches for, no older than `max_sensor_age` (NaN times are not).
    fn usable(&self, s: &Sensors, stamp: crate::sensors::Stamp) -> bool {
        let age = s.time - stamp.time;
        stamp.valid && age <= self.config.max_sensor_age
    }

    /// Every value's validity and age: an invalid value, or one older than `max_sensor_age`,
    /// trips (the angles with the profile's reaction, a pressure or the supply with a vent).
    fn check_stamps(&self, s: &Sensors) -> Option<Finding> {
        let m = &self.model;
        let (n_d, n_m) = (m.dofs(), m.muscle_count());
        // channel j: the angles, then the pressures, then the supply; named only on a finding,
        // so a healthy period allocates nothing
        let stamp = |j: usize| match j {
            j if j < n_d => s.stamps.angle[j],
            j if j < n_d + n_m => s.stamps.pressure[j - n_d],
            _ => s.stamps.supply,
        };
        let bad = (0..=n_d + n_m).find(|&j| !self.usable(s, stamp(j)))?;
        let (what, reaction) = match bad {
            j if j < n_d => (
                format!("{} angle", m.dof_names()[j]),
                self.profile_reaction(),
            ),
            j if j < n_d + n_m => (
                format!("pressure of {}", m.muscles()[j - n_d].name),
                Reaction::Vent,
            ),
            _ => ("supply pressure".to_string(), Reaction::Vent),
        };
        let st = stamp(bad);
        let age = s.time - st.time;
        Some(if !st.valid {
            Finding {
                kind: EventKind::SensorInvalid,
                cause: format!("{what}: the source reports the value invalid"),
                values: vec![(what, f64::NAN)],
                reaction,
            }
        } else {
            Finding {
                kind: EventKind::SensorStale,
                cause: format!(
                    "{what}: the value is {:.1} ms old (at most {:.1} ms allowed)",
                    age * 1e3,
                    self.config.max_sensor_age * 1e3
                ),
                values: vec![(what, age * 1e3)],
                reaction,
            }
        })
    }

    #[allow(clippy::needless_range_loop)] // k indexes several per-DOF arrays
    fn check_health(&self, s: &Sensors) -> Option<Finding> {
        if let Some(f) = self.check_stamps(s) {
            return Some(f);
        }
        let m = &self.model;
        let names = m.dof_names();
        let reaction = self.profile_reaction();
        for k in 0..m.dofs() {
            if !s.angle[k].is_finite() || !s.rate[k].is_finite() {
                return Some(Finding {
                    kind: EventKind::SensorNonFinite,
                    cause: format!("{} angle or rate sensor reads a non-finite value", names[k]),
                    values: vec![
                        (format!("theta_{}_rad", names[k]), s.angle[k]),
                        (format!("omega_{}_rad_per_s", names[k]), s.rate[k]),
                    ],
                    reaction,
                });
            }
            if s.angle[k].abs() > self.config.angle_range {
                return Some(Finding {
                    kind: EventKind::SensorOutOfRange,
                    cause: format!(
                        "{} angle reading outside ±{:.0} degrees",
                        names[k],
                        self.config.angle_range.to_degrees()
                    ),
                    values: vec![(format!("theta_{}_deg", names[k]), s.angle[k].to_degrees())],
                    reaction,
                });
            }
            if self.previous.is_some() && self.frozen(s, k) {
                return Some(Finding {
                        kind: EventKind::SensorStale,
                        cause: format!(
                            "{} angle sensor delivered no new sample for {:.1} ms (frozen; at most {:.1} ms allowed)",
                            names[k],
                            (s.time - self.seq_since[k].1) * 1e3,
                            self.config.max_sensor_age * 1e3
                        ),
                        values: vec![
                            (format!("theta_{}_deg", names[k]), s.angle[k].to_degrees()),
                            ("sample".into(), s.angle_seq[k] as f64),
                        ],
                        reaction,
                    });
            }
        }
        for (i, mu) in m.muscles().iter().enumerate() {
            let p = s.pressure[i];
            if !p.is_finite()
                || p < self.config.pressure_range.0
                || p > self.config.pressure_range.1
            {
                return Some(Finding {
                    kind: if p.is_finite() {
                        EventKind::SensorOutOfRange
                    } else {
                        EventKind::SensorNonFinite
                    },
                    cause: format!("pressure sensor of {} reads an impossible value", mu.name),
                    values: vec![(format!("p_{}_bar_abs", mu.name), p / 1e5)],
                    reaction: Reaction::Vent,
                });
            }
        }
        None
    }

    /// The supply line against the setpoint (before the shut-off) or against atmosphere (once
    /// the shut-off valve should have vented it).
    /// A stale or invalid supply reading is not judged (its stamp check reports it).
    fn check_supply(&self, s: &Sensors) -> Option<Finding> {
        let st = s.stamps.supply;
        if !self.usable(s, st) {
            return None;
        }
        let tol = self.config.supply_tolerance;
        match self.shut_off_at {
            None => {
                let set = self.model.environment().supply;
                ((s.supply - set).abs() > tol || !s.supply.is_finite()).then(|| Finding {
                    kind: EventKind::Supply,
                    cause: format!(
                        "supply line at {:.3} bar abs, setpoint {:.3} (regulator fault)",
                        s.supply / 1e5,
                        set / 1e5
                    ),
                    values: vec![
                        ("supply_bar_abs".into(), s.supply / 1e5),
                        ("setpoint_bar_abs".into(), set / 1e5),
                    ],
                    reaction: Reaction::Vent,
                })
            }
            Some(at) => {
                let atm = self.model.environment().atmosphere;
                let late = s.time - at > self.config.shutoff_timeout;
                (late && s.supply - atm > tol).then(|| Finding {
                    kind: EventKind::Supply,
                    cause: format!(
                        "supply line still at {:.3} bar abs {:.0} ms after the shut-off command (shut-off valve failed); a directional valve stuck in charge would now feed its muscle, so the dump valves open",
                        s.supply / 1e5,
                        (s.time - at) * 1e3
                    ),
                    values: vec![("supply_after_shutoff_bar_abs".into(), s.supply / 1e5)],
                    // the second fault weakens the reaction: escalate to the strongest one
                    reaction: Reaction::VentNow,
                })
            }
        }
    }

    /// Step 3 of the module docs: moves the window's prediction to this sample and compares.
    fn check_residuals(&mut self, s: &Sensors) -> Vec<Finding> {
        let Some((prev, applied)) = self.previous else {
            return Vec::new();
        };
        let m = &self.model;
        let n_m = m.muscle_count();
        // between the samples' own times (on hardware the answers' delays jitter)
        let t0 = prev.sampled(m.dofs(), n_m);
        let h = s.sampled(m.dofs(), n_m) - t0;
        if h.is_nan() || h <= 0.0 {
            return Vec::new();
        }
        // an angle sensor without a new sample says nothing of this period's motion (a frozen
        // sensor, until it is old enough to fail): the model is not compared with it, and the
        // window starts again at the next new sample
        if (0..m.dofs()).any(|k| s.angle_seq[k] == prev.angle_seq[k]) {
            self.window = None;
            return Vec::new();
        }
        // the prediction runs on the measured supply line; a step in it starts a new window
        if (prev.supply - self.predict.environment().supply).abs() > 100.0 {
            let supply = prev.supply.max(m.environment().atmosphere);
            if let Ok(p) = m.with_supply(supply) {
                self.predict = p;
            }
            self.window = None;
        }
        let anchor = self.state_of(&prev);
        let w = match self.window {
            Some(w) if w.time == prev.time => w,
            _ => Window {
                start: prev.time,
                time: prev.time,
                state: anchor,
                rate_sum: [0.0; MAX_DOF],
                allowance: [0.0; MAX_MUSCLES],
            },
        };
        let y = self.state_of(s);
        let joints = 0..m.pressure_index(0);
        // the pressures over the period with the measured joints (Eqs. 5-7), open loop from the
        // window's start; the joints with the measured pressures (Eqs. 8, 11) from the previous
        // sample: a joint fault never reads as a pressure fault, nor the other way round
        let switched = s.switched.map(|(a, b)| (a - t0, b - t0));
        let (predicted, switch) =
            self.predict_pressures((h, switched), &applied, &w.state, &anchor, &y);
        let mut allowance = w.allowance;
        allowance.iter_mut().zip(switch).for_each(|(a, b)| *a += b);
        let p = &self.predict;
        let mechanical = predict_part(
            p,
            &applied[..n_m],
            &anchor,
            &anchor,
            &y,
            h,
            JOINT_STEP,
            joints,
        );
        let mut rate_sum = w.rate_sum;
        for (k, sum) in rate_sum.iter_mut().enumerate().take(m.dofs()) {
            let j = m.rate_index(k);
            *sum += external_impulse(&m.joints()[k], y[j] - mechanical[j], h);
        }
        let elapsed = s.time - w.start;
        self.note_peaks(&y, &predicted, &rate_sum);
        let mut previous = [0.0; MAX_MUSCLES];
        for (i, r) in previous.iter_mut().enumerate().take(n_m) {
            let j = self.model.pressure_index(i);
            *r = anchor[j] - w.state[j];
        }
        let compared = Compared {
            measured: &y,
            predicted: &predicted,
            allowance: &allowance,
            rate_sum,
            previous,
            h,
        };
        let findings = self.residual_findings(&compared, &applied, elapsed);
        self.window = Some(if elapsed >= self.config.window - 1e-12 {
            Window {
                start: s.time,
                time: s.time,
                state: y,
                rate_sum: [0.0; MAX_DOF],
                allowance: [0.0; MAX_MUSCLES],
            }
        } else {
            Window {
                start: w.start,
                time: s.time,
                state: predicted,
                rate_sum,
                allowance,
            }
        });
        findings
    }

    /// The pressures `h` s after the previous sample, open loop from the window's `start` under
    /// the valves (Eqs. 5-7) with the measured joints, linear from `anchor` (the previous
    /// sample) to `y`, and per muscle the residual that the unknown moment of the valves' switch
    /// can explain, Pa. Where a plant reports when this period's valves took effect
    /// (`switched`, s after the previous sample; [`Sensors::switched`], a terminal), the
    /// earlier valves hold until the middle of
    /// that interval; the switch may lie half the interval to either side, which moves a
    /// pressure by at most that time times the difference of its rates under the two valve
    /// states.
    fn predict_pressures(
        &self,
        (h, switched): (f64, Option<(f64, f64)>),
        applied: &[ValveState; MAX_MUSCLES],
        start: &[f64; MAX_STATE],
        anchor: &[f64; MAX_STATE],
        y: &[f64; MAX_STATE],
    ) -> ([f64; MAX_STATE], [f64; MAX_MUSCLES]) {
        let m = &self.predict;
        let (n, n_m) = (m.state_len(), m.muscle_count());
        let pressures = m.pressure_index(0)..n;
        let (earlier, applied) = (&self.earlier[..n_m], &applied[..n_m]);
        let mut allowance = [0.0; MAX_MUSCLES];
        let (a, b) = match switched {
            Some((a, b)) if earlier != applied => (a.clamp(0.0, h), b.clamp(0.0, h)),
            _ => (0.0, 0.0),
        };
        let mid = 0.5 * (a + b);
        if mid <= 0.0 {
            let p = predict_part(m, applied, start, anchor, y, h, PREDICTION_STEP, pressures);
            return (p, allowance);
        }
        let (mut before, mut after) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
        m.rhs(earlier, &anchor[..n], &mut before[..n]);
        m.rhs(applied, &anchor[..n], &mut after[..n]);
        for (i, slot) in allowance.iter_mut().enumerate().take(n_m) {
            let j = m.pressure_index(i);
            *slot = 0.5 * (b - a) * (after[j] - before[j]).abs();
        }
        let mut at_switch = *anchor;
        for k in 0..m.dofs() {
            let (a, w) = (m.angle_index(k), m.rate_index(k));
            (at_switch[a], at_switch[w]) =
                joint_between((anchor[a], anchor[w]), (y[a], y[w]), h, mid);
        }
        let step = PREDICTION_STEP;
        let first = predict_part(
            m,
            earlier,
            start,
            anchor,
            &at_switch,
            mid,
            step,
            pressures.clone(),
        );
        if h - mid <= 0.0 {
            return (first, allowance);
        }
        let rest = predict_part(m, applied, &first, &at_switch, y, h - mid, step, pressures);
        (rest, allowance)
    }

    /// Keeps the largest residuals (compared muscles and DOFs only).
    fn note_peaks(
        &mut self,
        y: &[f64; MAX_STATE],
        predicted: &[f64; MAX_STATE],
        rate_sum: &[f64; MAX_DOF],
    ) {
        if self.reaction.is_some() {
            return;
        }
        let m = &self.model;
        for (i, mu) in m.muscles().iter().enumerate() {
            let failed = (0..m.dofs()).any(|k| mu.arms[k] != 0.0 && self.angle_failed[k].is_some());
            let j = m.pressure_index(i);
            if !failed {
                self.peaks.pressure = self.peaks.pressure.max((y[j] - predicted[j]).abs());
            }
        }
        for (k, sum) in rate_sum.iter().enumerate().take(m.dofs()) {
            if self.angle_failed[k].is_none() {
                let t = (sum / self.config.window).abs();
                self.peaks.torque[k] = self.peaks.torque[k].max(t);
            }
        }
    }

    /// The findings of the residuals of one window (pressure first, then the joints).
    fn residual_findings(
        &self,
        compared: &Compared,
        applied: &[ValveState; MAX_MUSCLES],
        elapsed: f64,
    ) -> Vec<Finding> {
        let (y, predicted, rate_sum) = (compared.measured, compared.predicted, compared.rate_sum);
        let m = &self.model;
        let mut out = Vec::new();
        let failed = |k: usize| self.angle_failed[k].is_some();
        for (i, mu) in m.muscles().iter().enumerate() {
            if (0..m.dofs()).any(|k| mu.arms[k] != 0.0 && failed(k)) {
                continue;
            }
            let j = m.pressure_index(i);
            let r = y[j] - predicted[j];
            if r.abs() > self.config.pressure_residual + compared.allowance[i] {
                // air leaving where the valve cannot let it out: the leak's reaction
                let rate = (r - compared.previous[i]) / compared.h;
                let leak = self.leak_area(i, y, rate);
                let reaction = if r < 0.0 {
                    self.leak_reaction(i, leak, y)
                } else {
                    Reaction::Vent
                };
                out.push(Finding {
                    kind: EventKind::PressureMismatch,
                    cause: format!(
                        "pressure of {} {} than its valve ({}) allows over {:.1} ms: a stuck valve, a leak or a supply fault",
                        mu.name,
                        if r > 0.0 { "higher" } else { "lower" },
                        applied[i].name(),
                        elapsed * 1e3
                    ),
                    values: vec![
                        (format!("p_{}_bar_abs", mu.name), y[j] / 1e5),
                        ("predicted_bar_abs".into(), predicted[j] / 1e5),
                        ("residual_pa".into(), r),
                        ("allowed_pa".into(), self.config.pressure_residual + compared.allowance[i]),
                        ("leak_mm2".into(), leak * 1e6),
                    ],
                    reaction,
                });
                break;
            }
        }
        let names = m.dof_names();
        for (k, r) in rate_sum.iter().enumerate().take(m.dofs()) {
            if failed(k) {
                continue;
            }
            let impulse = *r;
            if impulse.abs() > self.config.external_torque * self.config.window {
                let torque = impulse / elapsed.max(1e-9);
                out.push(Finding {
                    kind: EventKind::ExternalTorque,
                    cause: format!(
                        "{} moves as under an external torque of about {torque:.2} N m (spasm or contact)",
                        names[k]
                    ),
                    values: vec![
                        ("impulse_n_m_s".into(), impulse),
                        ("torque_n_m".into(), torque),
                    ],
                    reaction: Reaction::VentNow,
                });
                break;
            }
        }
        out
    }

    /// Step 4 of the module docs: every limit now and one period ahead under `cmd`.
    fn check_limits(&self, s: &Sensors, cmd: &[ValveState; MAX_MUSCLES]) -> Option<Finding> {
        let m = &self.model;
        let n_m = m.muscle_count();
        let y = self.state_of(s);
        let next = predict(&self.predict, &cmd[..n_m], &y, self.config.period);
        let reaction = self.profile_reaction();
        for (label, state) in [("now", &y), ("predicted next period", &next)] {
            if let Some(f) = self.limits_at(label, cmd, state, reaction, true) {
                return Some(f);
            }
        }
        self.stopping(&next)
    }

    /// After the trip: would the held or vented state break the range or the torque within a
    /// period? Then escalate to the staged vent (from hold).
    fn check_hold(&self, s: &Sensors, r: Reaction) -> Option<Finding> {
        if r != Reaction::Hold {
            return None;
        }
        let m = &self.model;
        let y = self.state_of(s);
        let valves = [ValveState::Block; MAX_MUSCLES];
        let next = predict(
            &self.predict,
            &valves[..m.muscle_count()],
            &y,
            self.config.period,
        );
        // holding brakes the joint, so its speed is not a reason to vent
        self.limits_at(
            "predicted while holding",
            &valves,
            &next,
            Reaction::Vent,
            false,
        )
    }

    fn limits_at(
        &self,
        label: &str,
        valves: &[ValveState; MAX_MUSCLES],
        state: &[f64; MAX_STATE],
        reaction: Reaction,
        speed: bool,
    ) -> Option<Finding> {
        let m = &self.model;
        let obs = m.observe(&valves[..m.muscle_count()], &state[..m.state_len()]);
        self.limits_with(
            &|| label.to_string(),
            state,
            &obs.torque,
            &obs.force,
            reaction,
            if speed {
                self.profile.max_speed
            } else {
                f64::INFINITY
            },
        )
    }

    /// Every limit of the profile on `state`, whose muscle torques and forces are given.
    /// `label` names the state in a finding (made only then: a healthy period allocates
    /// nothing).
    fn limits_with(
        &self,
        label: &dyn Fn() -> String,
        state: &[f64; MAX_STATE],
        torque: &[f64; MAX_DOF],
        force: &[f64; MAX_MUSCLES],
        reaction: Reaction,
        speed: f64,
    ) -> Option<Finding> {
        let m = &self.model;
        let names = m.dof_names();
        let p = &self.profile;
        let limit = |cause: String, name: String, v: f64, reaction| Finding {
            kind: EventKind::Limit,
            cause,
            values: vec![(name, v)],
            reaction,
        };
        for k in 0..m.dofs() {
            let (lo, hi) = p.range[k];
            let a = state[m.angle_index(k)];
            if a < lo || a > hi {
                return Some(limit(
                    format!(
                        "{} angle {} {:.2} degrees outside the permitted [{:.1}, {:.1}]",
                        names[k],
                        label(),
                        a.to_degrees(),
                        lo.to_degrees(),
                        hi.to_degrees()
                    ),
                    format!("theta_{}_deg", names[k]),
                    a.to_degrees(),
                    reaction,
                ));
            }
            let w = state[m.rate_index(k)];
            if w.abs() > speed {
                return Some(limit(
                    format!(
                        "{} speed {} {:.1} deg/s above {:.1}{}",
                        names[k],
                        label(),
                        w.to_degrees(),
                        speed.to_degrees(),
                        if speed < p.max_speed {
                            format!(
                                " ({:.0} % of the limit {:.1})",
                                100.0 * speed / p.max_speed,
                                p.max_speed.to_degrees()
                            )
                        } else {
                            String::new()
                        }
                    ),
                    format!("omega_{}_deg_per_s", names[k]),
                    w.to_degrees(),
                    reaction,
                ));
            }
            let trip_torque = (1.0 - 0.5 * crate::TORQUE_GUARD) * p.torque_limit;
            if torque[k].abs() > trip_torque {
                return Some(limit(
                    format!(
                        "{} torque {} {:.3} N m above {:.3} ({:.0} % of the limit {:.2})",
                        names[k],
                        label(),
                        torque[k],
                        trip_torque,
                        100.0 * (1.0 - 0.5 * crate::TORQUE_GUARD),
                        p.torque_limit
                    ),
                    format!("torque_{}_n_m", names[k]),
                    torque[k],
                    reaction,
                ));
            }
        }
        for (i, mu) in m.muscles().iter().enumerate() {
            let pr = state[m.pressure_index(i)];
            if pr > p.max_pressure + crate::PRESSURE_MARGIN_PA {
                return Some(limit(
                    format!(
                        "pressure of {} {} {:.4} bar above {:.2} (+{} mbar)",
                        mu.name,
                        label(),
                        pr / 1e5,
                        p.max_pressure / 1e5,
                        crate::PRESSURE_MARGIN_PA / 100.0
                    ),
                    format!("p_{}_bar_abs", mu.name),
                    pr / 1e5,
                    Reaction::VentNow,
                ));
            }
            if force[i] > DEVICE_FORCE_LIMIT_N {
                return Some(limit(
                    format!(
                        "force of {} {} {:.0} N above the device's {DEVICE_FORCE_LIMIT_N} N",
                        mu.name,
                        label(),
                        force[i]
                    ),
                    format!("force_{}_n", mu.name),
                    force[i],
                    Reaction::Vent,
                ));
            }
        }
        None
    }

    /// The valves of the reaction in force for the measured sample.
    fn safe_valves(&self, s: &Sensors) -> [ValveState; MAX_MUSCLES] {
        match self.reaction {
            None => [ValveState::Block; MAX_MUSCLES],
            Some(r) => self.valves_for(r, &self.state_of(s)),
        }
    }

    /// The valves of reaction `r` in state `y` (module docs: the staged vent); the stopping
    /// check follows the reaction with the same rule.
    #[allow(clippy::needless_range_loop)] // k indexes several per-DOF arrays
    fn valves_for(&self, r: Reaction, y: &[f64; MAX_STATE]) -> [ValveState; MAX_MUSCLES] {
        let m = &self.model;
        let n_m = m.muscle_count();
        let p = &self.profile;
        let pressure = |i: usize| y[m.pressure_index(i)];
        // a muscle at the pressure limit never holds its air
        let at_limit = |i: usize| pressure(i) >= p.max_pressure || pressure(i).is_nan();
        let mut valves = [ValveState::Block; MAX_MUSCLES];
        match r {
            Reaction::Hold => {
                for (i, v) in valves.iter_mut().enumerate().take(n_m) {
                    if at_limit(i) {
                        *v = ValveState::Exhaust;
                    }
                }
                return valves;
            }
            Reaction::Vent | Reaction::VentNow => {}
        }
        let exhaust = [ValveState::Exhaust; MAX_MUSCLES];
        let torque = if y[..m.state_len()].iter().all(|v| v.is_finite()) {
            m.observe(&exhaust[..n_m], &y[..m.state_len()]).torque
        } else {
            [0.0; MAX_DOF]
        };
        self.staged_vent(y, &torque, r == Reaction::Vent)
    }

    /// The staged vent's valves in state `y` with muscle torques `torque` (module docs); with
    /// `brakes` false only the counterweights stay blocked (the directional valves under
    /// [`Reaction::VentNow`], while the dump valves open).
    #[allow(clippy::needless_range_loop)] // k indexes several per-DOF arrays
    fn staged_vent(
        &self,
        y: &[f64; MAX_STATE],
        torque: &[f64; MAX_DOF],
        brakes: bool,
    ) -> [ValveState; MAX_MUSCLES] {
        let m = &self.model;
        let p = &self.profile;
        let pressure = |i: usize| y[m.pressure_index(i)];
        let at_limit = |i: usize| pressure(i) >= p.max_pressure || pressure(i).is_nan();
        let mut valves = [ValveState::Block; MAX_MUSCLES];
        let brake = self.config.brake_speed_fraction * p.max_speed;
        for (i, mu) in m.muscles().iter().enumerate() {
            let mut hold = false;
            for k in 0..m.dofs() {
                let (angle, rate) = (y[m.angle_index(k)], y[m.rate_index(k)]);
                let a = mu.arms[k];
                let counterweight =
                    torque[k] * a < 0.0 && torque[k].abs() > self.config.balance_torque;
                let ahead = angle + rate * self.config.range_lookahead;
                let heading_out = ahead < p.range[k].0 || ahead > p.range[k].1;
                let braking = brakes
                    && rate * a < 0.0
                    && (rate.abs() > brake || heading_out)
                    && torque[k].abs() < 0.8 * p.torque_limit;
                hold |= counterweight || braking;
            }
            valves[i] = if hold && !at_limit(i) {
                ValveState::Block
            } else {
                ValveState::Exhaust
            };
        }
        valves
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
