//! The plant interface the supervisor and the session runner drive, and a simulated plant with
//! fault injection. A hardware backend implements [`Plant`] with real valves and sensors.
//!
//! The circuit: regulator → supply shut-off / dump valve → the four 5/3 directional valves →
//! the muscles, each with its relief valve (see `pamexo_model::relief`). The shut-off valve is
//! the 3/2 valve of ISO 4414 (5.4.6, isolation and dumping): commanded once by the supervisor,
//! it closes the supply and vents the supply line, so a directional valve stuck in `charge`
//! connects its muscle to atmosphere instead of to the supply. Each muscle port also has a dump
//! (quick-exhaust) valve, closed in normal work, that the supervisor opens when nothing may
//! keep air in a muscle (a spasm, an overpressure): it vents the muscle straight to
//! atmosphere, bypassing the directional and flow control valves.

use crate::error::TherapyError;
pub use crate::sensors::{Sensors, Stamp, Stamps};
use pamexo_model::orifice::Restriction;
use pamexo_model::{Model, ValveState, MAX_DOF, MAX_MUSCLES, MAX_STATE};
use pamexo_sim::integrate::rk4::Rk4;
use pamexo_sim::integrate::{OdeSystem, SegmentEnd, Sink};

/// The true state of a simulated plant, for logs and independent checks (a hardware plant has
/// only its sensors).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Angle per DOF, rad.
    pub angle: [f64; MAX_DOF],
    /// Rate per DOF, rad/s.
    pub rate: [f64; MAX_DOF],
    /// Muscle pressures, Pa abs.
    pub pressure: [f64; MAX_MUSCLES],
    /// Supply line pressure, Pa abs.
    pub supply: f64,
    /// Torque of the muscles per DOF (Eq. 8), N·m.
    pub torque: [f64; MAX_DOF],
    /// Tensile force per muscle, N.
    pub force: [f64; MAX_MUSCLES],
    /// External torque on each DOF (a spasm), N·m.
    pub external: [f64; MAX_DOF],
    /// The valves as they really are (stuck ones included).
    pub valves: [ValveState; MAX_MUSCLES],
}

/// The safety valves a plant has been commanded to (latched: each is commanded once).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Latched {
    /// The supply is shut off.
    pub shut_off: bool,
    /// The muscles' dump valves are open.
    pub dumped: bool,
}

/// The plant's true state when it has one (a simulation), else the estimate from its sensors:
/// the measured angles, rates and pressures, with the torques and forces of the model at them
/// (a hardware plant has only its sensors).
pub fn truth_or_estimate(
    plant: &dyn Plant,
    s: &Sensors,
    valves: &[ValveState; MAX_MUSCLES],
) -> Truth {
    if let Some(t) = plant.truth() {
        return t;
    }
    let m = plant.model();
    let mut y = m.state(&s.angle, &s.pressure);
    for k in 0..m.dofs() {
        y[m.rate_index(k)] = s.rate[k];
    }
    let obs = m.observe(&valves[..m.muscle_count()], &y[..m.state_len()]);
    Truth {
        angle: s.angle,
        rate: s.rate,
        pressure: s.pressure,
        supply: s.supply,
        torque: obs.torque,
        force: obs.force,
        external: [0.0; MAX_DOF],
        valves: *valves,
    }
}

/// What a supervisor or controller can do with a plant: set valves and the regulator, shut off
/// the supply, let time pass, read the sensors. Every command can fail (a hardware link):
/// the error is [`TherapyError::Device`] there, and the session then goes to the safe state.
pub trait Plant {
    /// The nominal model of the plant (the one the supervisor predicts with).
    fn model(&self) -> &Model;
    /// Commands the valves (one state per muscle).
    fn apply(&mut self, valves: &[ValveState]) -> Result<(), TherapyError>;
    /// Sets the supply regulator, Pa abs.
    fn set_supply(&mut self, supply: f64) -> Result<(), TherapyError>;
    /// Commands the supply shut-off / dump valve: the supply closes and the line vents. It stays
    /// so until the plant is restarted (an operator's decision).
    fn shut_off_supply(&mut self) -> Result<(), TherapyError>;
    /// Commands every muscle's dump valve open (latched like the shut-off).
    fn dump_muscles(&mut self) -> Result<(), TherapyError>;
    /// Lets `dt` seconds pass: a simulation integrates them; hardware, where time passes by
    /// itself, reads a new sample of its sensors.
    fn advance(&mut self, dt: f64) -> Result<(), TherapyError>;
    /// The latest sensor sample.
    fn sensors(&self) -> Sensors;
    /// True when time passes by itself (hardware): a session then paces every period by the
    /// wall clock, whatever the protocol's pacing.
    fn realtime(&self) -> bool {
        false
    }
    /// The true state, where the plant knows it (a simulation); `None` on hardware.
    fn truth(&self) -> Option<Truth> {
        None
    }
    /// Faults that became active since the last call, (time s, description): a simulated
    /// plant's injected faults; hardware knows none.
    fn take_injected(&mut self) -> Vec<(f64, String)> {
        Vec::new()
    }
}

/// A fault to inject into the simulated plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// The valve of a muscle sticks in `charge` (open to the supply line).
    ValveStuckOpen(usize),
    /// The valve of a muscle sticks in `block`.
    ValveStuckClosed(usize),
    /// The regulator's output jumps to this pressure, Pa abs.
    SupplyJump(f64),
    /// A leak from a muscle to atmosphere, effective area m².
    Leak(usize, f64),
    /// The angle sensor of a DOF freezes (no new samples).
    AngleSensorFrozen(usize),
    /// The angle sensor of a DOF reads NaN.
    AngleSensorNan(usize),
    /// An external torque on a DOF (a spasm), N·m, for a duration, s.
    Spasm(usize, f64, f64),
    /// The supply shut-off valve fails: it does not close when commanded.
    ShutoffStuck,
    /// The muscles' dump valves fail: they do not open when commanded.
    DumpStuck,
}

impl FaultKind {
    /// Snake-case name, as in protocol files.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::ValveStuckOpen(_) => "valve_stuck_open",
            FaultKind::ValveStuckClosed(_) => "valve_stuck_closed",
            FaultKind::SupplyJump(_) => "supply_jump",
            FaultKind::Leak(..) => "leak",
            FaultKind::AngleSensorFrozen(_) => "angle_sensor_frozen",
            FaultKind::AngleSensorNan(_) => "angle_sensor_nan",
            FaultKind::Spasm(..) => "spasm",
            FaultKind::ShutoffStuck => "shutoff_stuck",
            FaultKind::DumpStuck => "dump_stuck",
        }
    }

    /// In words, with the names of `model`'s muscles and DOFs.
    pub fn describe(&self, model: &Model) -> String {
        let muscle = |i: usize| model.muscles()[i].name.clone();
        let dof = |k: usize| model.dof_names()[k].clone();
        match *self {
            FaultKind::ValveStuckOpen(i) => format!("valve of {} stuck in charge", muscle(i)),
            FaultKind::ValveStuckClosed(i) => format!("valve of {} stuck in block", muscle(i)),
            FaultKind::SupplyJump(p) => format!("regulator output jumps to {:.3} bar abs", p / 1e5),
            FaultKind::Leak(i, a) => format!("leak of {:.3} mm² on {}", a * 1e6, muscle(i)),
            FaultKind::AngleSensorFrozen(k) => format!("{} angle sensor frozen", dof(k)),
            FaultKind::AngleSensorNan(k) => format!("{} angle sensor reads NaN", dof(k)),
            FaultKind::Spasm(k, t, d) => {
                format!("spasm: {t:.2} N m on {} for {d:.3} s", dof(k))
            }
            FaultKind::ShutoffStuck => "supply shut-off valve stuck open".into(),
            FaultKind::DumpStuck => "muscle dump valves stuck closed".into(),
        }
    }
}

/// A fault and when it starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Start, s (plant time).
    pub at: f64,
    /// What.
    pub kind: FaultKind,
}

/// The simulated plant: the model integrated by fixed-step RK4, with faults. Faults, the end of
/// a spasm and the shut-off valve's switching split a period, so nothing depends on the
/// period's length.
pub struct SimulatedPlant {
    nominal: Model,
    model: Model,
    y: [f64; MAX_STATE],
    t: f64,
    command: [ValveState; MAX_MUSCLES],
    stuck: [Option<ValveState>; MAX_MUSCLES],
    leak: [Option<Restriction>; MAX_MUSCLES],
    external: [(f64, f64); MAX_DOF],
    frozen: [Option<f64>; MAX_DOF],
    frozen_at: [Option<f64>; MAX_DOF],
    nan: [bool; MAX_DOF],
    seq: [u64; MAX_DOF],
    regulator: f64,
    jump: Option<f64>,
    shutoff_response: f64,
    shutoff_at: Option<f64>,
    shutoff_stuck: bool,
    dumped: bool,
    dump: Option<Restriction>,
    dump_response: f64,
    dump_at: Option<f64>,
    dump_stuck: bool,
    dump_open: bool,
    faults: Vec<Fault>,
    applied_faults: Vec<bool>,
    injected: Vec<(f64, String)>,
    rk4: Rk4,
}

struct PlantOde<'a> {
    model: &'a Model,
    valves: [ValveState; MAX_MUSCLES],
    leak: &'a [Option<Restriction>; MAX_MUSCLES],
    dump: Option<&'a Restriction>,
    torque: [f64; MAX_DOF],
}

impl OdeSystem for PlantOde<'_> {
    fn len(&self) -> usize {
        self.model.state_len()
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let m = self.model;
        let n = m.muscle_count();
        m.rhs(&self.valves[..n], y, dy);
        if self.leak.iter().any(Option::is_some) || self.dump.is_some() {
            // only a leaking or dumping plant pays for the volumes (a second pass)
            crate::vent::subtract_outflow(m, &self.valves[..n], y, dy, |i| {
                [self.leak[i].as_ref(), self.dump].into_iter().flatten()
            });
        }
        for k in 0..m.dofs() {
            dy[m.rate_index(k)] += self.torque[k] / m.joints()[k].inertia;
        }
    }
}

struct NoSink;
impl Sink for NoSink {
    fn next_time(&self) -> Option<f64> {
        None
    }
    fn emit(&mut self, _t: f64, _y: &[f64]) {}
}

/// Times closer than this count as equal, s.
const TIME_EPS: f64 = 1e-12;

impl SimulatedPlant {
    /// The plant of `scenario` at rest (every angle 0, every muscle at atmosphere), with its
    /// safety valves, stepped by RK4 at 0.1 ms.
    pub fn at_rest(scenario: &pamexo_scenario::Scenario, faults: Vec<Fault>) -> Self {
        let model = scenario.simulation.model.clone();
        let atm = model.environment().atmosphere;
        let y0 = model.state(
            &[0.0; MAX_DOF][..model.dofs()],
            &[atm; MAX_MUSCLES][..model.muscle_count()],
        );
        SimulatedPlant::new(model, y0, 1e-4, faults, scenario.safety)
    }

    /// A plant of `model` starting in state `y0`, integrated with RK4 steps of at most `step` s,
    /// with `faults`, and the safety valves of `safety` (the shut-off valve vents the supply line
    /// `shutoff_response` s after the command, the dump valves open `muscle_dump_response` s
    /// after theirs).
    pub fn new(
        model: Model,
        y0: [f64; MAX_STATE],
        step: f64,
        faults: Vec<Fault>,
        safety: pamexo_scenario::SafetyValves,
    ) -> Self {
        let n = model.state_len();
        let dump = (safety.muscle_dump_area > 0.0)
            .then(|| crate::vent::orifice(&model, safety.muscle_dump_area));
        SimulatedPlant {
            dump,
            dump_response: safety.muscle_dump_response,
            dump_at: None,
            dump_stuck: false,
            dump_open: false,
            regulator: model.environment().supply,
            nominal: model.clone(),
            model,
            y: y0,
            t: 0.0,
            command: [ValveState::Block; MAX_MUSCLES],
            stuck: [None; MAX_MUSCLES],
            leak: [None; MAX_MUSCLES],
            external: [(0.0, 0.0); MAX_DOF],
            frozen: [None; MAX_DOF],
            frozen_at: [None; MAX_DOF],
            nan: [false; MAX_DOF],
            seq: [0; MAX_DOF],
            jump: None,
            shutoff_response: safety.shutoff_response,
            shutoff_at: None,
            shutoff_stuck: false,
            dumped: false,
            applied_faults: vec![false; faults.len()],
            faults,
            injected: Vec::new(),
            rk4: Rk4::new(n, step),
        }
    }

    /// The true state vector (for tests; a controller only sees [`Plant::sensors`]).
    pub fn state(&self) -> &[f64] {
        &self.y[..self.model.state_len()]
    }

    /// The valves as they really are (stuck ones included).
    pub fn effective_valves(&self) -> [ValveState; MAX_MUSCLES] {
        let mut v = self.command;
        for (i, s) in self.stuck.iter().enumerate() {
            if let Some(s) = s {
                v[i] = *s;
            }
        }
        v
    }

    /// The supply line's pressure: atmosphere once dumped, else the regulator's output.
    fn supply_line(&self) -> f64 {
        if self.dumped {
            self.model.environment().atmosphere
        } else {
            self.jump.unwrap_or(self.regulator)
        }
    }

    fn update_supply(&mut self) -> Result<(), TherapyError> {
        self.model = self
            .model
            .with_supply(self.supply_line())
            .map_err(|e| TherapyError::Run(e.to_string()))?;
        Ok(())
    }

    fn external_torque(&self) -> [f64; MAX_DOF] {
        let mut torque = [0.0; MAX_DOF];
        for (k, (tq, until)) in self.external.iter().enumerate() {
            if self.t < *until - TIME_EPS {
                torque[k] = *tq;
            }
        }
        torque
    }

    fn activate(&mut self, f: Fault) -> Result<(), TherapyError> {
        self.injected.push((self.t, f.kind.describe(&self.nominal)));
        match f.kind {
            FaultKind::ValveStuckOpen(i) => self.stuck[i] = Some(ValveState::Charge),
            FaultKind::ValveStuckClosed(i) => self.stuck[i] = Some(ValveState::Block),
            FaultKind::SupplyJump(p) => {
                self.jump = Some(p);
                self.update_supply()?;
            }
            FaultKind::Leak(i, area) => {
                self.leak[i] = Some(crate::vent::orifice(&self.model, area));
            }
            FaultKind::AngleSensorFrozen(k) => {
                self.frozen[k] = Some(self.y[self.model.angle_index(k)]);
                self.frozen_at[k] = Some(self.t);
            }
            FaultKind::AngleSensorNan(k) => self.nan[k] = true,
            FaultKind::Spasm(k, torque, duration) => self.external[k] = (torque, self.t + duration),
            FaultKind::ShutoffStuck => self.shutoff_stuck = true,
            FaultKind::DumpStuck => self.dump_stuck = true,
        }
        Ok(())
    }

    /// Activates what is due at the current time: faults and the shut-off valve.
    fn due(&mut self) -> Result<(), TherapyError> {
        for j in 0..self.faults.len() {
            if !self.applied_faults[j] && self.faults[j].at <= self.t + TIME_EPS {
                self.applied_faults[j] = true;
                self.activate(self.faults[j])?;
            }
        }
        if let Some(at) = self.shutoff_at {
            if !self.dumped && !self.shutoff_stuck && at <= self.t + TIME_EPS {
                self.dumped = true;
                self.update_supply()?;
            }
        }
        if let Some(at) = self.dump_at {
            if !self.dump_stuck && at <= self.t + TIME_EPS {
                self.dump_open = true;
            }
        }
        Ok(())
    }

    /// The next time in (t, end) at which something switches.
    fn next_break(&self, end: f64) -> f64 {
        let mut next = end;
        let mut consider = |x: f64| {
            if x > self.t + TIME_EPS && x < next {
                next = x;
            }
        };
        for (j, f) in self.faults.iter().enumerate() {
            if !self.applied_faults[j] {
                consider(f.at);
            }
        }
        for (_, until) in &self.external {
            consider(*until);
        }
        if let (Some(at), false) = (self.shutoff_at, self.dumped) {
            consider(at);
        }
        if let (Some(at), false) = (self.dump_at, self.dump_open) {
            consider(at);
        }
        next
    }

    fn integrate_to(&mut self, t1: f64) -> Result<(), TherapyError> {
        let ode = PlantOde {
            model: &self.model,
            valves: self.effective_valves(),
            leak: &self.leak,
            dump: self.dump.as_ref().filter(|_| self.dump_open),
            torque: self.external_torque(),
        };
        let n = self.model.state_len();
        let t0 = self.t;
        self.rk4
            .integrate(
                &ode,
                t0,
                t1,
                &mut self.y[..n],
                &mut NoSink,
                SegmentEnd::Open,
            )
            .map_err(|f| {
                TherapyError::Run(format!("plant integration failed at t = {t0} s: {f:?}"))
            })?;
        self.t = t1;
        Ok(())
    }
}

impl Plant for SimulatedPlant {
    #[allow(clippy::misnamed_getters)] // the nominal model, not the faulted one, on purpose
    fn model(&self) -> &Model {
        &self.nominal
    }

    fn apply(&mut self, valves: &[ValveState]) -> Result<(), TherapyError> {
        let n = valves.len().min(MAX_MUSCLES);
        self.command[..n].copy_from_slice(&valves[..n]);
        Ok(())
    }

    fn set_supply(&mut self, supply: f64) -> Result<(), TherapyError> {
        self.nominal = self
            .nominal
            .with_supply(supply)
            .map_err(|e| TherapyError::Run(e.to_string()))?;
        self.regulator = supply;
        self.update_supply()
    }

    fn shut_off_supply(&mut self) -> Result<(), TherapyError> {
        if self.shutoff_at.is_none() {
            self.shutoff_at = Some(self.t + self.shutoff_response);
        }
        Ok(())
    }

    fn dump_muscles(&mut self) -> Result<(), TherapyError> {
        if self.dump_at.is_none() {
            self.dump_at = Some(self.t + self.dump_response);
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), TherapyError> {
        let end = self.t + dt;
        loop {
            self.due()?;
            let next = self.next_break(end);
            self.integrate_to(next)?;
            if next >= end {
                break;
            }
        }
        self.due()?;
        self.t = (end * 1e9).round() / 1e9;
        for k in 0..self.model.dofs() {
            if self.frozen[k].is_none() {
                self.seq[k] += 1;
            }
        }
        Ok(())
    }

    fn sensors(&self) -> Sensors {
        let m = &self.model;
        let mut s = Sensors {
            time: self.t,
            angle: [0.0; MAX_DOF],
            angle_seq: self.seq,
            rate: [0.0; MAX_DOF],
            pressure: [0.0; MAX_MUSCLES],
            supply: self.supply_line(),
            stamps: Stamps::all(self.t),
            switched: None,
        };
        for k in 0..m.dofs() {
            if let Some(at) = self.frozen_at[k] {
                s.stamps.angle[k].time = at;
            }
            s.angle[k] = match (self.nan[k], self.frozen[k]) {
                (true, _) => f64::NAN,
                (false, Some(v)) => v,
                (false, None) => self.y[m.angle_index(k)],
            };
            s.rate[k] = self.y[m.rate_index(k)];
        }
        for i in 0..m.muscle_count() {
            s.pressure[i] = self.y[m.pressure_index(i)];
        }
        s
    }

    fn truth(&self) -> Option<Truth> {
        let m = &self.model;
        let valves = self.effective_valves();
        let obs = m.observe(&valves[..m.muscle_count()], self.state());
        let mut t = Truth {
            angle: [0.0; MAX_DOF],
            rate: [0.0; MAX_DOF],
            pressure: [0.0; MAX_MUSCLES],
            supply: self.supply_line(),
            torque: obs.torque,
            force: obs.force,
            external: self.external_torque(),
            valves,
        };
        for k in 0..m.dofs() {
            t.angle[k] = self.y[m.angle_index(k)];
            t.rate[k] = self.y[m.rate_index(k)];
        }
        for i in 0..m.muscle_count() {
            t.pressure[i] = self.y[m.pressure_index(i)];
        }
        Some(t)
    }

    fn take_injected(&mut self) -> Vec<(f64, String)> {
        std::mem::take(&mut self.injected)
    }
}
