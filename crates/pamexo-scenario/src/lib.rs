//! Scenario files for pamexo: the TOML format ([`spec`]), its checks and the compilation into a
//! [`pamexo_sim::Simulation`] ([`mod@compile`]), and the built-in presets ([`presets`]).
//!
//! The flow is one way: text -> [`spec::ScenarioSpec`] (raw, as written) -> [`Scenario`]
//! (checked, SI, compiled model). The solver never sees TOML. The reference of every key is
//! `docs/scenario.md`.
//!
//! # Example
//!
//! A preset, one key set by its path (the text keeps its comments), compiled and checked:
//!
//! ```
//! let text = pamexo_scenario::presets::text("wrist-paper").unwrap();
//! let text = pamexo_scenario::set_value(&text, "joints.fe.wrist_stiffness_n_m_per_rad", 3.0, None).unwrap();
//! let scenario = pamexo_scenario::parse(&text, "my scenario").unwrap();
//! assert_eq!(scenario.simulation.model.joints()[0].wrist_stiffness, 3.0);
//! // a value outside its range is refused with the key, the line and the range
//! let bad = pamexo_scenario::set_value(&text, "joints.fe.inertia_kg_m2", -1.0, None).unwrap();
//! let e = pamexo_scenario::parse(&bad, "bad.toml").unwrap_err().to_string();
//! assert!(e.contains("joints.fe.inertia_kg_m2") && e.contains("bad.toml"));
//! ```

pub mod compile;
pub mod error;
pub mod keys;
pub mod presets;
pub mod spec;

pub use compile::{compile, locate, parse, SafetyValves, Scenario};
pub use error::{InputError, ScenarioError};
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
