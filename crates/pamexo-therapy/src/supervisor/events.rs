//! What the supervisor reports and does: the kinds of findings ([`EventKind`]), its reactions in
//! increasing order of action ([`Reaction`]), a trip ([`Event`]) and the valves of one period
//! ([`Output`]).

use super::*;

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
