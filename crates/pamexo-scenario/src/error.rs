//! Errors of reading and checking a scenario: each names where (file), which key, the value and
//! what is allowed.

use thiserror::Error;

/// A scenario that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{origin}: cannot read: {message}")]
    Read {
        /// File or preset name.
        origin: String,
        /// The reason.
        message: String,
    },
    /// The file is not valid TOML or has a key of the wrong type, a missing key or an unknown key.
    #[error("{origin}: {key}:\n{message}")]
    Parse {
        /// File or preset name.
        origin: String,
        /// Dotted key path (`joints.fe.inertia_kg_m2`), or `(document)`.
        key: String,
        /// What the parser said, with the line and column.
        message: String,
    },
    /// A key's value is outside its allowed range.
    #[error("{origin}: {key} = {value}: {allowed}")]
    Field {
        /// File or preset name.
        origin: String,
        /// Dotted key path.
        key: String,
        /// The value as given.
        value: String,
        /// The allowed range or values.
        allowed: String,
    },
}

impl ScenarioError {
    /// The key path of the error, if it has one.
    pub fn key(&self) -> Option<&str> {
        match self {
            ScenarioError::Read { .. } => None,
            ScenarioError::Parse { key, .. } | ScenarioError::Field { key, .. } => Some(key),
        }
    }
}
