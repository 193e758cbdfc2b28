//! Scenario files for pamexo: the TOML format ([`spec`]), its checks and the compilation into a
//! [`pamexo_sim::Simulation`] ([`mod@compile`]), and the built-in presets ([`presets`]).
//!
//! The flow is one way: text -> [`spec::ScenarioSpec`] (raw, as written) -> [`Scenario`]
//! (checked, SI, compiled model). The solver never sees TOML. The reference of every key is
//! `docs/scenario.md`.

pub mod compile;
pub mod error;
pub mod presets;
pub mod spec;

pub use compile::{compile, locate, parse, Scenario};
pub use error::ScenarioError;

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

/// Replaces the value of the key at `key` (a dotted path such as `joints.fe.inertia_kg_m2`) in a
/// scenario text, keeping the line's comment, or appending `comment` as the new one when given.
/// The key must be written as its own `key = value` line.
pub fn set_value(
    text: &str,
    key: &str,
    value: f64,
    comment: Option<&str>,
) -> Result<String, String> {
    set_raw(text, key, &toml_float(value), comment)
}

/// Like [`set_value`] with the value given as a TOML literal (`3`, `"fe"`, `["fe_ext"]`).
pub fn set_raw(
    text: &str,
    key: &str,
    literal: &str,
    comment: Option<&str>,
) -> Result<String, String> {
    let leaf = key.rsplit('.').next().unwrap_or(key);
    let line_no = locate(text, key).ok_or_else(|| format!("key {key} not found"))?;
    let mut out = String::with_capacity(text.len() + 64);
    let mut found = false;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        let trimmed = line.trim_start();
        let is_key = trimmed.split('=').next().map(str::trim) == Some(leaf);
        if i + 1 == line_no && is_key {
            let indent = &line[..line.len() - trimmed.len()];
            let old_comment = trimmed
                .find('#')
                .map(|c| trimmed[c..].trim_end().to_string());
            let comment = comment.map(|c| format!("# {c}")).or(old_comment);
            let value = format!("{leaf} = {literal}");
            let body = match comment {
                Some(c) => format!("{value:<41} {c}"),
                None => value,
            };
            out.push_str(indent);
            out.push_str(&body);
            out.push('\n');
            found = true;
        } else {
            out.push_str(line);
        }
    }
    if found {
        Ok(out)
    } else {
        Err(format!("key {key} is not written as its own line"))
    }
}

/// A float as TOML accepts it (always with a decimal point or exponent).
fn toml_float(v: f64) -> String {
    let s = format!("{v}");
    if s.contains(['.', 'e', 'E']) || !v.is_finite() {
        s
    } else {
        format!("{s}.0")
    }
}
