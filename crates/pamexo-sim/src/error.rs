//! Errors of a simulation run.

use thiserror::Error;

/// Why an integration stopped.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// The adaptive step fell below the smallest step representable near `time`.
    #[error("integrator failed at t = {time} s: step size {step:e} s too small (tolerances too tight or the model is singular here); state: {state}")]
    StepSizeTooSmall {
        /// Time of the failure, s.
        time: f64,
        /// The step that was too small, s.
        step: f64,
        /// The state at the failure, each slot named with its unit.
        state: String,
    },
    /// The step budget of one segment was used up.
    #[error("integrator failed at t = {time} s: more than {max_steps} steps in one schedule segment; state: {state}")]
    TooManySteps {
        /// Time of the failure, s.
        time: f64,
        /// The step budget.
        max_steps: usize,
        /// The state at the failure.
        state: String,
    },
    /// The right-hand side or the state became NaN or infinite.
    #[error("integrator failed at t = {time} s: the state became non-finite (NaN or infinite) in {slot}; state: {state}")]
    NonFinite {
        /// Time of the failure, s.
        time: f64,
        /// The first offending slot.
        slot: String,
        /// The state at the failure.
        state: String,
    },
    /// The run's description is inconsistent.
    #[error("{0}")]
    Invalid(String),
}
