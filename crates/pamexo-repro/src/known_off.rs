//! Where the shipped `wrist-paper` plant is known to be off the paper: the measured factors,
//! read from the shipped calibration's report ([`crate::evidence::SHIPPED_CALIBRATION`]: each
//! row's model value against the paper's), so a warning quotes what the reproduction measured
//! and follows the shipped file when it is regenerated.

use serde::Deserialize;

#[derive(Deserialize)]
struct Report {
    residuals: Vec<Residual>,
}

#[derive(Deserialize)]
struct Residual {
    target: String,
    model: f64,
    value: f64,
}

/// The docs section that explains the misses.
pub const SECTION: &str = "docs/reproduction.md, \"Why the 11 rows are out of reach\"";

/// The smallest and largest model / paper ratio of the rows whose id starts with `prefix` in
/// the shipped calibration's report, where the paper's value is not zero.
pub fn ratio(prefix: &str) -> Option<(f64, f64)> {
    let report: Report = serde_json::from_str(crate::evidence::SHIPPED_CALIBRATION).ok()?;
    report
        .residuals
        .iter()
        .filter(|r| r.target.starts_with(prefix) && r.value != 0.0)
        .map(|r| r.model / r.value)
        .fold(None, |acc: Option<(f64, f64)>, x| {
            Some(acc.map_or((x, x), |(lo, hi)| (lo.min(x), hi.max(x))))
        })
}

/// The warning for a run that moves the radial/ulnar DOF of the shipped plant, or `None` when
/// the shipped report meets the paper's radial/ulnar angles (within a factor 1.5).
pub fn radial_ulnar_warning() -> Option<String> {
    let (lo, hi) = ratio("mode1.ru.angle_end_discharge")?;
    if lo > 1.0 / 1.5 && hi < 1.5 {
        return None;
    }
    Some(format!(
        "radial/ulnar: the calibrated wrist-paper plant moves this joint {lo:.1} to {hi:.1} times the paper's mode-1 angles (Fig. 18; {SECTION}); its radial/ulnar angles are the model's, not a measured device's"
    ))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shipped_report_gives_the_radial_ulnar_factor() {
        let (lo, hi) = super::ratio("mode1.ru.angle_end_discharge").unwrap();
        assert!(lo > 1.0 && hi >= lo, "{lo} {hi}");
        let w = super::radial_ulnar_warning().unwrap();
        assert!(w.contains("times the paper's"), "{w}");
        assert!(super::ratio("no.such.row").is_none());
    }
}
