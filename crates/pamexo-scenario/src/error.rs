//! Errors of reading and checking an input file (a scenario here; the therapy crate's protocols,
//! requests and profiles too): each names where (file), which key, the value and what is
//! allowed. One type for every input, so that a caller (the console's form, the CLI) reads
//! every file's error the same way.

use thiserror::Error;

/// An input that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InputError {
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

impl InputError {
    /// A [`InputError::Parse`] at the serde key path `key`; the document itself (a syntax
    /// error, whose path is empty or `.`) is named `(document)`.
    pub fn parse(origin: &str, key: String, message: &str) -> InputError {
        InputError::Parse {
            origin: origin.to_string(),
            key: if key.is_empty() || key == "." {
                "(document)".into()
            } else {
                key
            },
            message: message.to_string(),
        }
    }

    /// The key path of the error, if it has one.
    pub fn key(&self) -> Option<&str> {
        match self {
            InputError::Read { .. } => None,
            InputError::Parse { key, .. } | InputError::Field { key, .. } => Some(key),
        }
    }
}

/// A scenario that cannot be used.
pub type ScenarioError = InputError;

/// Deserialises TOML `text` into `T`; a wrong type, a missing or unknown key is a
/// [`InputError::Parse`] that names the key path (`(document)` for a syntax error) and the
/// parser's message with its line and column.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
) -> Result<T, InputError> {
    serde_path_to_error::deserialize(toml::Deserializer::new(text)).map_err(|e| {
        let key = e.path().to_string();
        InputError::parse(origin, key, e.into_inner().to_string().trim())
    })
}
