//! Scenario files for pamexo: the TOML format ([`spec`]), its checks and the compilation into a
//! [`pamexo_sim::Simulation`] ([`mod@compile`]), and the built-in presets ([`presets`]).
//!
//! The flow is one way: text -> [`spec::ScenarioSpec`] (raw, as written) -> [`Scenario`]
//! (checked, SI, compiled model). The solver never sees TOML. The reference of every key is
//! `docs/scenario.md`.

pub mod compile;
pub mod error;
pub mod keys;
pub mod presets;
pub mod spec;

pub use compile::{compile, locate, parse, SafetyValves, Scenario};
pub use error::ScenarioError;
pub use keys::{set_raw, set_value};

/// Reads a scenario from a file path, or a built-in preset when no such file exists.
/// Returns the scenario and the text it came from.
pub fn load(arg: &str) -> Result<(Scenario, String), ScenarioError> {
    let path = std::path::Path::new(arg);
    if path.exists() {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Read {
            origin: arg.to_string(),
            message: e.to_string(),
        })?;
        let scenario = parse(&text, arg)?;
        Ok((scenario, text))
    } else if let Some(text) = presets::text(arg) {
        let scenario = parse(&text, &format!("preset {arg}"))?;
        Ok((scenario, text))
    } else {
        Err(ScenarioError::Read {
            origin: arg.to_string(),
            message: format!(
                "no such file, and no such preset (presets: {})",
                presets::names().join(", ")
            ),
        })
    }
}
