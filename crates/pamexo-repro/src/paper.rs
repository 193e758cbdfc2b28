//! The paper's reported numbers (`data/paper-results.toml`, version 2) and what "within
//! tolerance" means for each (pamexo's rule, docs/reproduction.md): pressures ±0.15 bar; angles, forces and torques ±10 % of the paper's value
//! or ±0.5 degree, ±0.3 N, ±0.02 N·m, whichever is larger; the two controller errors and the
//! Eq. (11)-(8) difference within a factor of 1.5.

use serde::Deserialize;

/// The shipped copy of the paper's results.
pub const PAPER_RESULTS: &str = include_str!("../../../data/paper-results.toml");

/// One row of the results file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct PaperResult {
    /// Identifier, e.g. `mode1.active.p_end_discharge`.
    pub id: String,
    /// Figure(s) it comes from.
    pub figure: String,
    /// What it is.
    pub what: String,
    /// Unit (`bar_abs`, `deg`, `N`, `N_m`), absent for trends.
    #[serde(default)]
    pub unit: Option<String>,
    /// Name of the `[common]` list the values run over.
    #[serde(default)]
    pub input: Option<String>,
    /// The values (absent for trends).
    #[serde(default)]
    pub values: Vec<f64>,
    /// `value` (default) or `trend`.
    #[serde(default)]
    pub kind: Option<String>,
    /// Note.
    #[serde(default)]
    pub note: Option<String>,
    /// For trends: the criterion that decides them.
    #[serde(default)]
    pub criterion: Option<String>,
}

impl PaperResult {
    /// Whether this row is a qualitative trend.
    pub fn is_trend(&self) -> bool {
        self.kind.as_deref() == Some("trend")
    }

    /// Rows judged by a factor of 1.5 rather than an absolute band.
    pub fn is_factor(&self) -> bool {
        self.id.starts_with("control.") || self.id.contains("eq11_vs_eq8")
    }

    /// Tolerance band (absolute, in the row's unit) for the paper's value `paper`, or None for
    /// factor rows.
    pub fn tolerance(&self, paper: f64) -> Option<f64> {
        if self.is_factor() {
            return None;
        }
        let floor = match self.unit.as_deref() {
            Some("bar_abs") => return Some(0.15),
            Some("deg") => 0.5,
            Some("N") => 0.3,
            Some("N_m") => 0.02,
            _ => 0.0,
        };
        Some((0.1 * paper.abs()).max(floor))
    }

    /// Whether `ours` is within tolerance of `paper`.
    pub fn within(&self, paper: f64, ours: f64) -> bool {
        if !ours.is_finite() {
            return false;
        }
        match self.tolerance(paper) {
            Some(t) => (ours - paper).abs() <= t,
            None => ours > 0.0 && ours <= 1.5 * paper && ours >= paper / 1.5,
        }
    }

    /// A dimensionless residual: (ours - paper) / tolerance, or ln(ours / paper) / ln 1.5 for
    /// factor rows, so that |r| <= 1 is "within".
    pub fn scaled_residual(&self, paper: f64, ours: f64) -> f64 {
        match self.tolerance(paper) {
            Some(t) => (ours - paper) / t,
            None => (ours.max(1e-12) / paper).ln() / 1.5f64.ln(),
        }
    }
}

/// The name of value `index` of row `id`: `id[index]`.
pub fn value_name(id: &str, index: usize) -> String {
    format!("{id}[{index}]")
}

/// The whole results file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct PaperResults {
    /// Format version (2: exact definitions of every row).
    pub version: u32,
    /// Shared inputs.
    pub common: Common,
    /// The rows.
    pub result: Vec<PaperResult>,
}

/// `[common]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Common {
    /// P_init, bar abs.
    pub p_init_bar_abs: f64,
    /// Atmosphere, bar abs.
    pub atmosphere_bar_abs: f64,
    /// Mode-1 actuation timings, s.
    pub mode1_timings_s: Vec<f64>,
    /// Mode-2 frequencies, Hz.
    pub mode2_frequencies_hz: Vec<f64>,
}

impl PaperResults {
    /// Parses a results file.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let r: Self = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        if r.version != 2 {
            return Err(format!(
                "{origin}: version = {}: pamexo reads version 2 (exact row definitions)",
                r.version
            ));
        }
        for row in &r.result {
            if let Some(v) = row.values.iter().find(|v| !v.is_finite()) {
                return Err(format!(
                    "{origin}: result {}: value {v} is not finite",
                    row.id
                ));
            }
        }
        Ok(r)
    }

    /// The name of every value, `id[index]`, in file order.
    pub fn value_names(&self) -> Vec<String> {
        self.result
            .iter()
            .filter(|r| !r.is_trend())
            .flat_map(|r| (0..r.values.len()).map(move |i| value_name(&r.id, i)))
            .collect()
    }

    /// The number of values (not trends).
    pub fn value_count(&self) -> usize {
        self.result.iter().map(|r| r.values.len()).sum()
    }

    /// The shipped copy.
    pub fn shipped() -> Self {
        Self::parse(PAPER_RESULTS, "paper-results.toml").expect("the shipped results file parses")
    }
}
