//! The plant interface the supervisor and the session runner drive, and a simulated plant with
//! fault injection. A hardware backend implements [`Plant`] with real valves and sensors.

use crate::error::TherapyError;
use pamexo_model::orifice::Restriction;
use pamexo_model::{FlowLaw, Model, ValveState, MAX_DOF, MAX_MUSCLES, MAX_STATE};
use pamexo_sim::integrate::rk4::Rk4;
use pamexo_sim::integrate::{OdeSystem, SegmentEnd, Sink};

/// One sample of the sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    /// Plant time of the sample, s.
    pub time: f64,
    /// Angle per DOF, rad.
    pub angle: [f64; MAX_DOF],
    /// Sample counter of each angle sensor: it advances with every new reading.
    pub angle_seq: [u64; MAX_DOF],
    /// Angular rate per DOF, rad/s.
    pub rate: [f64; MAX_DOF],
    /// Muscle pressures, Pa abs.
    pub pressure: [f64; MAX_MUSCLES],
}

/// What a supervisor or controller can do with a plant: set valves, let time pass one period,
/// read the sensors.
pub trait Plant {
    /// The nominal model of the plant (the one the supervisor predicts with).
    fn model(&self) -> &Model;
    /// Commands the valves (one state per muscle).
    fn apply(&mut self, valves: &[ValveState]);
    /// Sets the supply regulator, Pa abs.
    fn set_supply(&mut self, supply: f64) -> Result<(), TherapyError>;
    /// Lets `dt` seconds pass.
    fn advance(&mut self, dt: f64) -> Result<(), TherapyError>;
    /// The latest sensor sample.
    fn sensors(&self) -> Sensors;
}

/// A fault to inject into the simulated plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// The valve of a muscle sticks in `charge` (open to supply).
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
}

/// A fault and when it starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Start, s (plant time).
    pub at: f64,
    /// What.
    pub kind: FaultKind,
}

/// The simulated plant: the model integrated by fixed-step RK4, with faults.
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
    nan: [bool; MAX_DOF],
    seq: [u64; MAX_DOF],
    faults: Vec<Fault>,
    applied_faults: Vec<bool>,
    rk4: Rk4,
    /// Faults that have become active, with their time (for logs).
    pub fault_log: Vec<(f64, Fault)>,
}

struct PlantOde<'a> {
    model: &'a Model,
    valves: [ValveState; MAX_MUSCLES],
    leak: &'a [Option<Restriction>; MAX_MUSCLES],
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
        if self.leak.iter().any(Option::is_some) {
            let atm = m.environment().atmosphere;
            // only a leaking plant pays for the volumes (a second pass over the muscles)
            let obs = m.observe(&self.valves[..n], y);
            for (i, leak) in self.leak.iter().enumerate().take(n) {
                let Some(r) = leak else { continue };
                let p = y[m.pressure_index(i)];
                // isothermal outflow through the leak (Eq. 6 with the leak's flow)
                dy[m.pressure_index(i)] -= m.rt() * r.mass_flow(p, atm) / obs.volume[i];
            }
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

impl SimulatedPlant {
    /// A plant of `model` starting in state `y0`, integrated with RK4 steps of at most `step` s,
    /// with `faults`.
    pub fn new(model: Model, y0: [f64; MAX_STATE], step: f64, faults: Vec<Fault>) -> Self {
        let n = model.state_len();
        SimulatedPlant {
            nominal: model.clone(),
            model,
            y: y0,
            t: 0.0,
            command: [ValveState::Block; MAX_MUSCLES],
            stuck: [None; MAX_MUSCLES],
            leak: [None; MAX_MUSCLES],
            external: [(0.0, 0.0); MAX_DOF],
            frozen: [None; MAX_DOF],
            nan: [false; MAX_DOF],
            seq: [0; MAX_DOF],
            applied_faults: vec![false; faults.len()],
            faults,
            rk4: Rk4::new(n, step),
            fault_log: Vec::new(),
        }
    }

    /// The true state (for tests and logs; a controller only sees [`Plant::sensors`]).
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

    fn activate_faults(&mut self) -> Result<(), TherapyError> {
        for (j, f) in self.faults.clone().iter().enumerate() {
            if self.applied_faults[j] || f.at > self.t + 1e-12 {
                continue;
            }
            self.applied_faults[j] = true;
            self.fault_log.push((self.t, *f));
            match f.kind {
                FaultKind::ValveStuckOpen(i) => self.stuck[i] = Some(ValveState::Charge),
                FaultKind::ValveStuckClosed(i) => self.stuck[i] = Some(ValveState::Block),
                FaultKind::SupplyJump(p) => {
                    self.model = self
                        .model
                        .with_supply(p)
                        .map_err(|e| TherapyError::Run(e.to_string()))?;
                }
                FaultKind::Leak(i, area) => {
                    self.leak[i] = Some(Restriction::new(
                        &FlowLaw::Orifice {
                            effective_area: area,
                        },
                        self.model.gas(),
                        self.model.environment().temperature,
                        self.model.regularisation(),
                    ));
                }
                FaultKind::AngleSensorFrozen(k) => {
                    self.frozen[k] = Some(self.y[self.model.angle_index(k)])
                }
                FaultKind::AngleSensorNan(k) => self.nan[k] = true,
                FaultKind::Spasm(k, torque, duration) => {
                    self.external[k] = (torque, self.t + duration)
                }
            }
        }
        Ok(())
    }
}

impl Plant for SimulatedPlant {
    #[allow(clippy::misnamed_getters)] // the nominal model, not the faulted one, on purpose
    fn model(&self) -> &Model {
        &self.nominal
    }

    fn apply(&mut self, valves: &[ValveState]) {
        let n = valves.len().min(MAX_MUSCLES);
        self.command[..n].copy_from_slice(&valves[..n]);
    }

    fn set_supply(&mut self, supply: f64) -> Result<(), TherapyError> {
        self.model = self
            .model
            .with_supply(supply)
            .map_err(|e| TherapyError::Run(e.to_string()))?;
        self.nominal = self
            .nominal
            .with_supply(supply)
            .map_err(|e| TherapyError::Run(e.to_string()))?;
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), TherapyError> {
        self.activate_faults()?;
        let mut torque = [0.0; MAX_DOF];
        for (k, (tq, until)) in self.external.iter().enumerate() {
            if self.t < *until {
                torque[k] = *tq;
            }
        }
        let ode = PlantOde {
            model: &self.model,
            valves: self.effective_valves(),
            leak: &self.leak,
            torque,
        };
        let n = self.model.state_len();
        let t0 = self.t;
        self.rk4
            .integrate(
                &ode,
                t0,
                t0 + dt,
                &mut self.y[..n],
                &mut NoSink,
                SegmentEnd::Open,
            )
            .map_err(|f| {
                TherapyError::Run(format!("plant integration failed at t = {t0} s: {f:?}"))
            })?;
        self.t = ((t0 + dt) * 1e9).round() / 1e9;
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
        };
        for k in 0..m.dofs() {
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
}
