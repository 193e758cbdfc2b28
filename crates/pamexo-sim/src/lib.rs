//! Simulation of pamexo models: integrators, valve schedules and operation modes, runs and traces.
//!
//! The flow is `Model` (immutable, from `pamexo-model`) + [`Schedule`] + initial state +
//! [`SolverOptions`] -> [`simulate`] -> [`Trace`]. The schedule is piecewise constant; the
//! integrator runs each constant piece as its own segment and stops exactly at every switch, so
//! no step ever straddles a discontinuity of the right-hand side.
//!
//! # Example
//!
//! A scenario's compiled simulation (here the shipped preset, through `pamexo-scenario`),
//! integrated and read as named columns:
//!
//! ```
//! let (scenario, _) = pamexo_scenario::load("wrist-paper-ta0.3").unwrap();
//! let sim = &scenario.simulation;
//! let trace = pamexo_sim::simulate(sim, &scenario.solver).unwrap();
//! let columns = trace.columns(&sim.model, &sim.schedule);
//! let theta = &columns.iter().find(|c| c.name == "theta_fe_deg").unwrap().values;
//! assert!(theta.iter().cloned().fold(f64::MAX, f64::min) < -2.0); // the wrist flexes
//! ```

pub mod control;
pub mod error;
pub mod integrate;
pub mod run;
pub mod schedule;
pub mod trace;

pub use error::SimError;
pub use integrate::{Method, OdeSystem, Sink, Stats};
pub use run::{simulate, Simulation, SolverOptions};
pub use schedule::{Schedule, ScheduleError};
pub use trace::{Column, Trace};
