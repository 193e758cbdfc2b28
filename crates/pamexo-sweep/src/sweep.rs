//! The sweep file of `pamexo sweep` (reference: docs/sweeps.md):
//!
//! ```toml
//! [sweep]
//! base = "wrist-paper"            # a preset, or a scenario file (relative to this file)
//! metrics = ["range:theta_fe_deg", "peak_abs:torque_fe_n_m"]   # optional: a standard set
//!
//! [design]
//! kind = "lhs"                    # grid | random | lhs
//! samples = 200
//! seed = 1
//!
//! [[design.parameter]]
//! key = "joints.fe.wrist_stiffness_n_m_per_rad"
//! distribution = "uniform"
//! low = 0.0
//! high = 3.0
//! ```
//!
//! Everything is checked before the first run: the file's keys and types, the design, the
//! metrics against the base scenario's columns, and every point against the scenario's ranges.
//! Errors name the file, the line and the key.

use crate::design::{Design, DesignSpec, Points};
use crate::run::{RunOptions, Runner};
use crate::table::Table;
use serde::Deserialize;
use std::path::Path;

/// `[sweep]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepMeta {
    /// A preset name or a scenario file, relative to the sweep file.
    pub base: String,
    /// Metric texts (docs/sweeps.md); the standard set when not given.
    pub metrics: Option<Vec<String>>,
}

/// A sweep file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// `[sweep]`.
    pub sweep: SweepMeta,
    /// `[design]`.
    pub design: DesignSpec,
}

/// A refused sweep file: the file, the line (when known) and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}{}: {message}", line.map(|l| format!(": line {l}")).unwrap_or_default())]
pub struct SweepError {
    /// The file.
    pub origin: String,
    /// 1-based line.
    pub line: Option<usize>,
    /// The message.
    pub message: String,
}

/// A checked sweep: the runner (base, keys, metrics) and the design's points.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Base, keys and metrics.
    pub runner: Runner,
    /// The design.
    pub design: Design,
    /// Its points.
    pub points: Points,
}

/// The 1-based line of the first line of `text` that `matches` accepts, after skipping
/// `skip` earlier matches.
fn line_of(text: &str, skip: usize, matches: &dyn Fn(&str) -> bool) -> Option<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| matches(l.trim_start()))
        .nth(skip)
        .map(|(i, _)| i + 1)
}

/// The line a design message is about: its parameter's header, or the `[design]` table.
fn design_line(text: &str, message: &str) -> Option<usize> {
    let index = message
        .strip_prefix("design.parameter[")
        .and_then(|r| r.split_once(']'))
        .and_then(|(i, _)| i.parse::<usize>().ok());
    let field = message
        .strip_prefix("design.")
        .and_then(|r| r.split_once(':'))
        .map(|(f, _)| f)
        .filter(|f| !f.starts_with("parameter"));
    match (index, field) {
        (Some(i), _) => line_of(text, i, &|l| l.starts_with("[[design.parameter]]")),
        (None, Some(f)) => line_of(text, 0, &|l| l.starts_with(f))
            .or_else(|| line_of(text, 0, &|l| l.starts_with("[design]"))),
        (None, None) => line_of(text, 0, &|l| l.starts_with("[design]")),
    }
}

impl Sweep {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<Sweep, SweepError> {
        Sweep::load_until(path, &|| false)
    }

    /// As [`Sweep::load`], giving up with [`crate::run::INTERRUPTED`] as soon as `stop` says
    /// so while the design's points are checked (a signal during a long check).
    pub fn load_until(path: &Path, stop: &(dyn Fn() -> bool + Sync)) -> Result<Sweep, SweepError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SweepError {
            origin: origin.clone(),
            line: None,
            message: format!("cannot read it: {e}"),
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Sweep::from_text_until(&text, &origin, dir, stop)
    }

    /// Checks a sweep file's text; `dir` resolves a relative base file.
    pub fn from_text(text: &str, origin: &str, dir: &Path) -> Result<Sweep, SweepError> {
        Sweep::from_text_until(text, origin, dir, &|| false)
    }

    /// As [`Sweep::from_text`], stopped by `stop` as [`Sweep::load_until`] is.
    pub fn from_text_until(
        text: &str,
        origin: &str,
        dir: &Path,
        stop: &(dyn Fn() -> bool + Sync),
    ) -> Result<Sweep, SweepError> {
        let fail = |line: Option<usize>, message: String| SweepError {
            origin: origin.to_string(),
            line,
            message,
        };
        let spec: SweepSpec = serde_path_to_error::deserialize(toml::Deserializer::new(text))
            .map_err(|e| {
                let key = e.path().to_string();
                let inner = e.into_inner();
                let line = inner
                    .span()
                    .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
                let message = inner.message().trim().to_string();
                fail(line, format!("key {key}: {message}"))
            })?;
        let design = Design::from_spec(&spec.design).map_err(|m| fail(design_line(text, &m), m))?;
        let base_line = line_of(text, 0, &|l| l.starts_with("base"));
        let candidate = dir.join(&spec.sweep.base);
        let base_arg = if candidate.exists() {
            candidate.display().to_string()
        } else {
            spec.sweep.base.clone()
        };
        let (scenario, _) = pamexo_scenario::load(&base_arg)
            .map_err(|e| fail(base_line, format!("sweep.base: {e}")))?;
        let metrics_line = line_of(text, 0, &|l| l.starts_with("metrics"));
        let runner = Runner::new(
            scenario.spec,
            &format!("{origin} (base {})", spec.sweep.base),
            design.keys(),
            spec.sweep.metrics.clone(),
        )
        .map_err(|m| {
            let line = if m.starts_with("metric") {
                metrics_line
            } else {
                line_of(text, 0, &|l| l.starts_with("[design]"))
            };
            fail(line, m)
        })?;
        let points = design.points();
        runner.check_until(&points, stop).map_err(|m| {
            // the scenario's message follows the point's description
            let reason = m.split_once("): ").map_or(m.as_str(), |(_, r)| r);
            let key_line = design
                .keys()
                .iter()
                .position(|k| reason.contains(k.as_str()))
                .and_then(|i| line_of(text, i, &|l| l.starts_with("[[design.parameter]]")));
            fail(key_line, m)
        })?;
        Ok(Sweep {
            runner,
            design,
            points,
        })
    }

    /// Runs every point.
    pub fn run(&self, options: &RunOptions) -> Result<Table, String> {
        self.runner.run(&self.points, 0, options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[sweep]
base = "wrist-paper-ta0.3"
metrics = ["range:theta_fe_deg", "peak_abs:torque_fe_n_m", "segment_end:p_fe_ext_bar_abs[1]"]

[design]
kind = "grid"

[[design.parameter]]
key = "joints.fe.wrist_stiffness_n_m_per_rad"
values = [0.0, 3.0]

[[design.parameter]]
key = "joints.fe.bearing_damping_n_m_s_per_rad"
values = [0.5, 1.0, 2.0]
"#;

    fn err(text: &str) -> SweepError {
        Sweep::from_text(text, "s.toml", Path::new(".")).unwrap_err()
    }

    #[test]
    fn a_grid_sweep_runs_in_point_order_on_any_thread_count() {
        let s = Sweep::from_text(GOOD, "s.toml", Path::new(".")).unwrap();
        assert_eq!(s.points.len(), 6);
        let one = s
            .run(&RunOptions {
                threads: Some(1),
                ..RunOptions::default()
            })
            .unwrap();
        let two = s
            .run(&RunOptions {
                threads: Some(2),
                ..RunOptions::default()
            })
            .unwrap();
        assert_eq!(one, two);
        assert!(one.rows.iter().all(|r| r.status == "ok"));
        // a stiffer wrist moves less; more damping too
        let range = |i: usize| one.rows[i].metrics[0];
        assert!(range(3) < range(0), "{} vs {}", range(3), range(0));
        assert!(range(2) < range(0));
        // the exhausted muscle ends its discharge segment near atmosphere... or above it
        assert!(one.rows[0].metrics[2] >= 1.0 && one.rows[0].metrics[2] < 6.0);
    }

    #[test]
    fn refusals_name_the_file_the_line_and_the_key() {
        let e = err(&GOOD.replace("kind = \"grid\"", "kind = \"grid\"\nsamples = 4"));
        assert_eq!(e.line, Some(8), "{e}");
        assert!(
            e.to_string().starts_with("s.toml: line 8: design.samples"),
            "{e}"
        );

        let e = err(&GOOD.replace("values = [0.5, 1.0, 2.0]", "values = [0.5, \"x\"]"));
        assert!(e.to_string().contains("design.parameter"), "{e}");
        assert_eq!(e.line, Some(15), "{e}");

        let e = err(&GOOD.replace("range:theta_fe_deg", "range:theta_xx_deg"));
        assert_eq!(e.line, Some(4), "{e}");
        assert!(
            e.message.contains("no trace column \"theta_xx_deg\""),
            "{e}"
        );

        let e = err(&GOOD.replace("values = [0.5, 1.0, 2.0]", "values = [0.5, -1.0]"));
        assert!(e.message.contains("point 1"), "{e}");
        assert!(
            e.message
                .contains("joints.fe.bearing_damping_n_m_s_per_rad"),
            "{e}"
        );
        assert_eq!(e.line, Some(13), "{e}");

        let e = err(&GOOD.replace("wrist-paper-ta0.3", "no-such-preset"));
        assert_eq!(e.line, Some(3), "{e}");

        let e = err(&GOOD.replace("[sweep]", "[sweep]\nthreads = 3"));
        assert!(e.message.contains("threads"), "{e}");

        let e = err(&GOOD.replace(
            "key = \"joints.fe.wrist_stiffness_n_m_per_rad\"",
            "key = \"joints.fe.no_such_key\"",
        ));
        assert!(e.message.contains("no_such_key"), "{e}");
    }
}
