//! The range checks of compilation: each value against its allowed range, refused with its key
//! path, and the bounds the checks saw (`key_bounds`).

use super::*;

/// Builds field errors for one origin.
pub(super) struct Checker<'a> {
    pub(super) origin: &'a str,
    /// Where each range check's bounds are recorded, when asked ([`key_bounds`]).
    pub(super) bounds: Option<&'a std::cell::RefCell<Vec<KeyBound>>>,
}

/// The range a key was checked against when a scenario compiled: what an FMU declares as a
/// parameter's min and max. Open ends are given as the bound itself.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyBound {
    /// The dotted key.
    pub key: String,
    /// Its least allowed value (−inf: none).
    pub min: f64,
    /// Its largest allowed value (+inf: none).
    pub max: f64,
}

/// Compiles `spec` as [`compile`] does and returns, with the scenario, the range of every key
/// that was checked against one (in check order; a key checked twice keeps its tighter range).
pub fn key_bounds(
    spec: ScenarioSpec,
    origin: &str,
) -> Result<(Scenario, Vec<KeyBound>), ScenarioError> {
    let cell = std::cell::RefCell::new(Vec::new());
    let scenario = compile_checked(
        spec,
        &Checker {
            origin,
            bounds: Some(&cell),
        },
    )?;
    Ok((scenario, cell.into_inner()))
}

/// A number as a reader wants it in a message: `1e-14` and `1e308`, not 14 zeros or 309
/// digits; ordinary magnitudes as written (`0.25`, `1500`).
pub fn readable(v: f64) -> String {
    let a = v.abs();
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

impl Checker<'_> {
    pub(super) fn err(
        &self,
        key: impl Into<String>,
        value: impl ToString,
        allowed: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Field {
            origin: self.origin.to_string(),
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// `lo < v` (or `lo <= v` when `lo_incl`) and `v < hi` (or `<=`), finite.
    pub(super) fn range(
        &self,
        key: &str,
        v: f64,
        lo: (f64, bool),
        hi: (f64, bool),
        unit: &str,
    ) -> Result<f64, ScenarioError> {
        if let Some(b) = self.bounds {
            record(&mut b.borrow_mut(), key, lo.0, hi.0);
        }
        let lo_ok = if lo.1 { v >= lo.0 } else { v > lo.0 };
        let hi_ok = if hi.1 { v <= hi.0 } else { v < hi.0 };
        if v.is_finite() && lo_ok && hi_ok {
            Ok(v)
        } else {
            let l = if lo.1 { "[" } else { "(" };
            let h = if hi.1 { "]" } else { ")" };
            let hi_s = if hi.0.is_infinite() {
                "inf".to_string()
            } else {
                readable(hi.0)
            };
            Err(self.err(
                key,
                readable(v),
                format!(
                    "must lie in {l}{}, {hi_s}{h}{}",
                    readable(lo.0),
                    if unit.is_empty() {
                        String::new()
                    } else {
                        format!(" {unit}")
                    }
                ),
            ))
        }
    }

    pub(super) fn positive(&self, key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
        self.range(key, v, (0.0, false), (f64::INFINITY, false), unit)
    }

    pub(super) fn non_negative(&self, key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
        self.range(key, v, (0.0, true), (f64::INFINITY, false), unit)
    }

    /// The bounds of a check that is not [`Checker::range`]'s, for [`key_bounds`].
    pub(super) fn note(&self, key: &str, min: f64, max: f64) {
        if let Some(b) = self.bounds {
            record(&mut b.borrow_mut(), key, min, max);
        }
    }

    /// A time (s): 0 where `zero` allows it, else at least [`MIN_TIME_S`], and at most `max`.
    pub(super) fn time(
        &self,
        key: &str,
        v: f64,
        zero: bool,
        max: f64,
    ) -> Result<f64, ScenarioError> {
        self.note(key, if zero { 0.0 } else { MIN_TIME_S }, max);
        if v.is_finite() && ((zero && v == 0.0) || (MIN_TIME_S..=max).contains(&v)) {
            return Ok(v);
        }
        Err(self.err(
            key,
            readable(v),
            format!(
                "must be {}{MIN_TIME_S:e} s (a microsecond, far below any valve's response) to {max} s",
                if zero { "0 or " } else { "" }
            ),
        ))
    }

    pub(super) fn required(
        &self,
        key: &str,
        v: Option<f64>,
        why: &str,
    ) -> Result<f64, ScenarioError> {
        v.ok_or_else(|| self.err(key, "(missing)", format!("required {why}")))
    }
}

/// A key's range into `bounds`, the tighter where the key is there already.
pub(super) fn record(bounds: &mut Vec<KeyBound>, key: &str, min: f64, max: f64) {
    match bounds.iter_mut().find(|b| b.key == key) {
        Some(b) => {
            b.min = b.min.max(min);
            b.max = b.max.min(max);
        }
        None => bounds.push(KeyBound {
            key: key.to_string(),
            min,
            max,
        }),
    }
}
