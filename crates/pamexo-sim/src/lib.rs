//! Simulation of pamexo models: integrators, valve schedules and operation modes, runs and traces.
//!
//! The flow is `Model` (immutable, from `pamexo-model`) + [`Schedule`] + initial state +
//! [`SolverOptions`] -> [`simulate`] -> [`Trace`]. The schedule is piecewise constant; the
//! integrator runs each constant piece as its own segment and stops exactly at every switch, so
//! no step ever straddles a discontinuity of the right-hand side.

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
