//! The search's shared types, below the calibration and its evidence: a calibrated
//! [`Parameter`] and its box, the paper rows' residuals of a measurement, and a
//! [`Candidate`] with the [`Score`] it is ranked by.

use crate::experiments::Measurements;
use crate::outcome::Outcome;
use crate::paper::PaperResults;
use pamexo_scenario::keys;
use pamexo_scenario::spec::ScenarioSpec;

/// A parameter to calibrate: a scenario key and its bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Scenario key, e.g. `joints.fe.bearing_damping_n_m_s_per_rad`.
    pub key: String,
    /// Lower bound (in the key's unit).
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

impl Parameter {
    /// Parses `key:lo:hi`.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let parts: Vec<&str> = spec.split(':').collect();
        let [key, lo, hi] = parts.as_slice() else {
            return Err(format!("--param {spec:?}: expected key:lo:hi"));
        };
        let num = |v: &str, what: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!("--param {spec:?}: the {what} bound {v:?} is not a finite number")
                })
        };
        let (lo, hi) = (num(lo, "lower")?, num(hi, "upper")?);
        if lo >= hi {
            return Err(format!(
                "--param {spec:?}: the lower bound {lo} must be below the upper bound {hi}"
            ));
        }
        Ok(Parameter {
            key: key.to_string(),
            lo,
            hi,
        })
    }

    /// Checks that the key exists in `spec` and holds a number.
    pub fn check(&self, spec: &ScenarioSpec) -> Result<f64, String> {
        keys::get_f64(spec, &self.key).map_err(|e| format!("--param {}: {e}", self.key))
    }
}

/// One target's residual.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetResidual {
    /// What it is (row id and index, or column and time).
    pub name: String,
    /// Measured / paper value.
    pub target: f64,
    /// Model value.
    pub model: f64,
    /// Scaled residual (|r| <= 1: within tolerance for paper rows).
    pub weighted: f64,
}

/// Residuals of the paper's value rows for a measurement (NaN where pamexo has no value).
pub fn paper_residuals(paper: &PaperResults, m: &Measurements) -> Vec<TargetResidual> {
    residuals_of(paper, &Outcome::rows(paper, m))
}

/// The value rows' residuals of computed rows, in the order of [`PaperResults::value_names`].
pub(crate) fn residuals_of(paper: &PaperResults, out: &Outcome) -> Vec<TargetResidual> {
    let mut res = Vec::new();
    for r in paper.result.iter().filter(|r| !r.is_trend()) {
        let ours = out.values.get(&r.id);
        for (i, &p) in r.values.iter().enumerate() {
            let v = ours.and_then(|o| o.get(i)).copied().unwrap_or(f64::NAN);
            res.push(TargetResidual {
                name: crate::paper::value_name(&r.id, i),
                target: p,
                model: v,
                weighted: r.scaled_residual(p, v),
            });
        }
    }
    res
}

/// The score by which candidates are ranked: a set that keeps every experiment within the
/// paper's 4 N·m first (a constraint, not a row to trade), then more of the paper's trends
/// holding (its statements of how the device behaves), then more rows within tolerance, then
/// the lower cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// No experiment exceeds 4 N·m ([`crate::experiments::TORQUE_LIMIT_N_M`]).
    pub torque_held: bool,
    /// Value rows within tolerance.
    pub within: usize,
    /// Trends that hold.
    pub trends: usize,
    /// 0.5 |objective vector|².
    pub cost: f64,
}

impl Score {
    /// The ranking of the evolution's selection: rows, trends, cost, without the torque limit
    /// (a set over the limit may hold physics that the knob polish brings under it).
    pub(crate) fn explores_better(&self, other: &Score) -> bool {
        let key = |s: &Score| (s.within, s.trends);
        key(self) > key(other) || (key(self) == key(other) && self.cost < other.cost)
    }

    pub(crate) fn better_than(&self, other: &Score) -> bool {
        let key = |s: &Score| (s.torque_held, s.trends, s.within);
        key(self) > key(other) || (key(self) == key(other) && self.cost < other.cost)
    }
}

/// A candidate of the paper calibration: values and their evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Parameter values.
    pub values: Vec<f64>,
    /// Its score.
    pub score: Score,
    /// The scaled residual of every value row (NaN when the experiments failed).
    pub rows: Vec<f64>,
}
