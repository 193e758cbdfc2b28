//! Errors of the therapy crate: each names where, which key, the value and what is allowed.

use thiserror::Error;

pub use pamexo_scenario::InputError;

/// A therapy input or run that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TherapyError {
    /// A file or built-in text that cannot be used (unreadable, not TOML, a wrong, missing or
    /// unknown key, a value out of range): the same type as a scenario's errors.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A simulation failed.
    #[error("{0}")]
    Run(String),
    /// A protocol or plan that the supervisor could not keep inside the patient's limits
    /// without any fault: the message names the exercise, the limit and the margin.
    #[error("{0}")]
    Unsafe(String),
    /// A hardware link failed (a lost connection, a timeout, a register error): the message
    /// names the device, the request and the cause.
    #[error("{0}")]
    Device(String),
    /// A stop from outside (a signal) ended the work before it finished; the signal's name.
    #[error("interrupted by {0}")]
    Interrupted(String),
}

pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
) -> Result<T, TherapyError> {
    Ok(pamexo_scenario::error::parse_toml(text, origin)?)
}

/// Range checks that name the origin.
pub(crate) struct Check<'a> {
    pub origin: &'a str,
}

impl Check<'_> {
    pub fn err(&self, key: &str, value: impl ToString, allowed: impl Into<String>) -> TherapyError {
        TherapyError::Input(InputError::Field {
            origin: self.origin.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.into(),
        })
    }

    /// `lo < v <= hi` (or `lo <= v` when `lo_incl`).
    pub fn range(
        &self,
        key: &str,
        v: f64,
        lo: f64,
        lo_incl: bool,
        hi: f64,
        unit: &str,
    ) -> Result<f64, TherapyError> {
        let ok = v.is_finite() && (if lo_incl { v >= lo } else { v > lo }) && v <= hi;
        if ok {
            Ok(v)
        } else {
            Err(self.err(
                key,
                v,
                format!(
                    "must lie in {}{lo}, {hi}] {unit}",
                    if lo_incl { "[" } else { "(" }
                ),
            ))
        }
    }
}

/// The text a command-line argument stands for: the file it names, or else the built-in text
/// `builtin` gives for it. Returns the text, its origin for messages, and whether it was a file.
pub(crate) fn read_arg(
    arg: &str,
    builtin: impl Fn(&str) -> Option<&'static str>,
    builtins: &str,
) -> Result<(String, String, bool), TherapyError> {
    if std::path::Path::new(arg).exists() {
        let text = std::fs::read_to_string(arg).map_err(|e| InputError::Read {
            origin: arg.into(),
            message: e.to_string(),
        })?;
        Ok((text, arg.to_string(), true))
    } else if let Some(t) = builtin(arg) {
        Ok((t.to_string(), format!("built-in {arg}"), false))
    } else {
        Err(InputError::Read {
            origin: arg.into(),
            message: format!("no such file (or {builtins})"),
        }
        .into())
    }
}
