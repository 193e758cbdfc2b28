//! One simulation run: a model, a schedule, an initial state, tolerances -> a [`Trace`].

use crate::error::SimError;
use crate::integrate::dopri5::{Dopri5, StepFailure};
use crate::integrate::rk4::Rk4;
use crate::integrate::rodas4::Rodas4;
use crate::integrate::{Method, OdeSystem, SegmentEnd, Sink, Stats, Tolerances};
use crate::schedule::Schedule;
use crate::trace::Trace;
use pamexo_model::{Model, ValveState, BAR, MAX_MUSCLES, MAX_STATE};

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Integration method.
    pub method: Method,
    /// Relative tolerance (adaptive methods).
    pub rtol: f64,
    /// Absolute tolerance of angles, rad.
    pub atol_angle: f64,
    /// Absolute tolerance of angular rates, rad/s.
    pub atol_rate: f64,
    /// Absolute tolerance of pressures, Pa.
    pub atol_pressure: f64,
    /// Largest step, s.
    pub max_step: f64,
    /// Step budget per schedule segment.
    pub max_steps: usize,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            method: Method::Dopri5,
            rtol: 1e-6,
            atol_angle: 1e-8,
            atol_rate: 1e-6,
            atol_pressure: 1e-3,
            max_step: f64::INFINITY,
            max_steps: 1_000_000,
        }
    }
}

/// Everything a run needs besides the solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// The compiled model.
    pub model: Model,
    /// The valve timeline.
    pub schedule: Schedule,
    /// Initial state (layout of [`Model`]): angles rad, rates rad/s, pressures Pa abs.
    pub initial_state: [f64; MAX_STATE],
    /// End of the run, s (> 0).
    pub end_time: f64,
    /// Spacing of the uniform output grid, s (> 0).
    pub output_interval: f64,
}

/// The model with one valve configuration: the system of one schedule segment.
struct Segment<'a> {
    model: &'a Model,
    valves: &'a [ValveState],
}

impl OdeSystem for Segment<'_> {
    fn len(&self) -> usize {
        self.model.state_len()
    }
    #[inline]
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        self.model.rhs(self.valves, y, dy);
    }
}

/// Records the solution on the uniform grid `j · dt`, j = 0..=N.
struct GridSink<'a> {
    dt: f64,
    next: usize,
    count: usize,
    segment: usize,
    trace: &'a mut Trace,
}

impl Sink for GridSink<'_> {
    fn next_time(&self) -> Option<f64> {
        (self.next < self.count).then_some(self.next as f64 * self.dt)
    }
    fn emit(&mut self, t: f64, y: &[f64]) {
        self.trace.push(t, y, self.segment);
        self.next += 1;
    }
}

/// Names each state slot with its value and unit, for error messages.
pub fn describe_state(model: &Model, y: &[f64]) -> String {
    let mut parts = Vec::new();
    for (k, name) in model.dof_names().iter().enumerate() {
        parts.push(format!(
            "theta_{name} = {:.6} deg",
            y[model.angle_index(k)].to_degrees()
        ));
        parts.push(format!(
            "omega_{name} = {:.6} deg/s",
            y[model.rate_index(k)].to_degrees()
        ));
    }
    for (i, m) in model.muscles().iter().enumerate() {
        parts.push(format!(
            "p_{} = {:.6} bar abs",
            m.name,
            y[model.pressure_index(i)] / BAR
        ));
    }
    parts.join(", ")
}

fn slot_name(model: &Model, slot: usize) -> String {
    let n_dof = model.dofs();
    if slot < 2 * n_dof {
        let name = &model.dof_names()[slot / 2];
        if slot.is_multiple_of(2) {
            format!("theta_{name}")
        } else {
            format!("omega_{name}")
        }
    } else {
        model
            .muscles()
            .get(slot - 2 * n_dof)
            .map_or_else(|| format!("slot {slot}"), |m| format!("p_{}", m.name))
    }
}

/// Runs `sim` with `options` and returns the trace on the uniform output grid.
pub fn simulate(sim: &Simulation, options: &SolverOptions) -> Result<Trace, SimError> {
    let model = &sim.model;
    let n = model.state_len();
    check_run(sim)?;
    let count = (sim.end_time / sim.output_interval * (1.0 + 1e-12)).floor() as usize + 1;
    let mut trace = Trace::with_capacity(n, count);
    let mut y = [0.0; MAX_STATE];
    y[..n].copy_from_slice(&sim.initial_state[..n]);
    let mut stepper = Stepper::new(options, n, absolute_tolerances(model, options))?;
    let switches = sim.schedule.switches();
    let mut sink = GridSink {
        dt: sim.output_interval,
        next: 0,
        count,
        segment: 0,
        trace: &mut trace,
    };
    let mut valves = [ValveState::Block; MAX_MUSCLES];
    for (index, switch) in switches.iter().enumerate() {
        let t0 = switch.time;
        if t0 >= sim.end_time && index > 0 {
            break;
        }
        let t1 = switches
            .get(index + 1)
            .map_or(sim.end_time, |s| s.time.min(sim.end_time));
        let end = if t1 >= sim.end_time {
            SegmentEnd::Closed
        } else {
            SegmentEnd::Open
        };
        valves[..model.muscle_count()].copy_from_slice(&switch.states[..model.muscle_count()]);
        sink.segment = index;
        let system = Segment {
            model,
            valves: &valves[..model.muscle_count()],
        };
        let result = stepper.integrate(&system, (t0, t1), &mut y[..n], &mut sink, end);
        result.map_err(|f| failure(model, f, &y[..n], options.max_steps))?;
        if end == SegmentEnd::Closed {
            break;
        }
    }
    trace.stats = stepper.stats();
    Ok(trace)
}

/// The run's end, output interval and initial state must be finite (and the first two > 0).
fn check_run(sim: &Simulation) -> Result<(), SimError> {
    let (model, n) = (&sim.model, sim.model.state_len());
    if !(sim.end_time.is_finite() && sim.end_time > 0.0) {
        return Err(SimError::Invalid(format!(
            "end time {} s must be finite and > 0",
            sim.end_time
        )));
    }
    if !(sim.output_interval.is_finite() && sim.output_interval > 0.0) {
        return Err(SimError::Invalid(format!(
            "output interval {} s must be finite and > 0",
            sim.output_interval
        )));
    }
    if let Some(i) = sim.initial_state[..n].iter().position(|v| !v.is_finite()) {
        return Err(SimError::Invalid(format!(
            "initial state {} is not finite",
            slot_name(model, i)
        )));
    }
    Ok(())
}

/// The absolute tolerance of each state slot: angles, rates and pressures.
fn absolute_tolerances(model: &Model, options: &SolverOptions) -> Vec<f64> {
    let n = model.state_len();
    let mut atol = vec![0.0; n];
    for k in 0..model.dofs() {
        atol[model.angle_index(k)] = options.atol_angle;
        atol[model.rate_index(k)] = options.atol_rate;
    }
    for i in 0..model.muscle_count() {
        atol[model.pressure_index(i)] = options.atol_pressure;
    }
    atol
}

/// The integrator of a run ([`Method`]).
enum Stepper {
    Adaptive(Box<Dopri5>),
    Fixed(Box<Rk4>),
    Stiff(Box<Rodas4>),
    Auto(Box<Dopri5>, Box<Rodas4>),
}

impl Stepper {
    /// The integrator of `options` for `n` states with absolute tolerances `atol`.
    fn new(options: &SolverOptions, n: usize, atol: Vec<f64>) -> Result<Self, SimError> {
        let tolerances = Tolerances {
            rtol: options.rtol,
            atol,
        };
        let rodas = || {
            let mut r = Rodas4::new(n, tolerances.clone());
            r.max_step = options.max_step;
            r.max_steps = options.max_steps;
            Box::new(r)
        };
        Ok(match options.method {
            Method::Dopri5 => {
                let mut d = Dopri5::new(n, tolerances.clone());
                d.max_step = options.max_step;
                d.max_steps = options.max_steps;
                Stepper::Adaptive(Box::new(d))
            }
            Method::Rk4 { step } => {
                if !(step.is_finite() && step > 0.0) {
                    return Err(SimError::Invalid(format!(
                        "fixed step {step} s must be finite and > 0"
                    )));
                }
                let mut r = Rk4::new(n, step);
                r.max_steps = options.max_steps;
                Stepper::Fixed(Box::new(r))
            }
            Method::Rodas4 => Stepper::Stiff(rodas()),
            Method::Auto => {
                let mut d = Dopri5::new(n, tolerances.clone());
                d.max_step = options.max_step;
                d.max_steps = options.max_steps;
                d.detect_stiffness = true;
                Stepper::Auto(Box::new(d), rodas())
            }
        })
    }

    /// Integrates `sys` over the segment `(t0, t1)`; the automatic method finishes with
    /// RODAS4 where the explicit one finds the problem stiff or runs out of steps.
    fn integrate<S: OdeSystem>(
        &mut self,
        system: &S,
        (t0, t1): (f64, f64),
        y: &mut [f64],
        sink: &mut dyn Sink,
        end: SegmentEnd,
    ) -> Result<(), StepFailure> {
        match self {
            Stepper::Adaptive(d) => d.integrate(system, t0, t1, y, sink, end),
            Stepper::Fixed(r) => r.integrate(system, t0, t1, y, sink, end),
            Stepper::Stiff(r) => r.integrate(system, t0, t1, y, sink, end),
            Stepper::Auto(d, r) => {
                match d.integrate(system, t0, t1, y, sink, end) {
                    // the explicit method stopped at `time` with y there and the sink served
                    // up to it: RODAS4 finishes the segment
                    Err(StepFailure::Stiff { time }) | Err(StepFailure::TooManySteps { time }) => {
                        r.integrate(system, time, t1, y, sink, end)
                    }
                    other => other,
                }
            }
        }
    }

    /// The counts of the run.
    fn stats(&self) -> Stats {
        match self {
            Stepper::Adaptive(d) => d.stats,
            Stepper::Fixed(r) => r.stats,
            Stepper::Stiff(r) => r.stats,
            Stepper::Auto(d, r) => d.stats.plus(r.stats),
        }
    }
}

fn failure(model: &Model, f: StepFailure, y: &[f64], max_steps: usize) -> SimError {
    let state = describe_state(model, y);
    match f {
        StepFailure::StepSizeTooSmall { time, step } => {
            SimError::StepSizeTooSmall { time, step, state }
        }
        StepFailure::TooManySteps { time } | StepFailure::Stiff { time } => {
            SimError::TooManySteps {
                time,
                max_steps,
                state,
            }
        }
        StepFailure::NonFinite { time, slot } => SimError::NonFinite {
            time,
            slot: slot_name(model, slot),
            state,
        },
    }
}
