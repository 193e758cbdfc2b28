//! Errors of model construction.

use thiserror::Error;

/// A model parameter outside its physical range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// A parameter lies outside its allowed range.
    #[error("{field} = {value}: {allowed}")]
    OutOfRange {
        /// Path of the offending field inside the model (SI units).
        field: String,
        /// The value given.
        value: f64,
        /// What is allowed, in words.
        allowed: String,
    },
    /// The model's structure is not supported (too many muscles or DOFs, none at all, ...).
    #[error("{0}")]
    Structure(String),
}

impl ModelError {
    pub(crate) fn range(field: impl Into<String>, value: f64, allowed: impl Into<String>) -> Self {
        ModelError::OutOfRange {
            field: field.into(),
            value,
            allowed: allowed.into(),
        }
    }
}

/// Checks `value > 0` and finite.
pub(crate) fn positive(field: &str, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ModelError::range(field, value, "must be finite and > 0"))
    }
}

/// Checks `value >= 0` and finite.
pub(crate) fn non_negative(field: &str, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::range(field, value, "must be finite and >= 0"))
    }
}
