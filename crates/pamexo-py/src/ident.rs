//! Force-law identification from Python: a force map fitted (`identify`), a law's force at given
//! pressures and contractions, and the shipped DMSP-10-250 map.

use super::*;

/// Fits force laws to a force map given as CSV text (`source` names it in messages). Returns
/// the fit document as JSON text (the fit.json of `pamexo identify`) and the reader's notices.
#[pyfunction]
#[pyo3(signature = (csv_text, source, laws, starts = 10, seed = 1, nominal_length_m = None))]
pub(super) fn identify(
    py: Python<'_>,
    csv_text: &str,
    source: &str,
    laws: Vec<String>,
    starts: usize,
    seed: u64,
    nominal_length_m: Option<f64>,
) -> PyResult<(String, Vec<String>)> {
    use pamexo_ident::{fit, FitOptions, Law};
    let laws = laws
        .iter()
        .map(|l| {
            Law::from_name(l).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "law {l:?}: expected sarosi, chou-hannaford or tondu-lopez"
                ))
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    if starts == 0 || starts > 100_000 {
        return Err(PyValueError::new_err(format!(
            "starts {starts}: expected 1 to 100000"
        )));
    }
    let map = pamexo_ident::data::ForceMap::parse(csv_text, source, nominal_length_m)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let options = FitOptions {
        starts,
        seed,
        ..FitOptions::default()
    };
    let results = py
        .detach(|| {
            laws.iter()
                .map(|&law| fit(&map, law, &options))
                .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| PyValueError::new_err(format!("{source}: {e}")))?;
    let json = pamexo_ident::json::fit_json(&map, &results, &options).to_string();
    Ok((json, map.notices.clone()))
}

/// The force (N) of a fitted law at gauge pressures (kPa) and contractions (fractions):
/// `coefficients` in the order and units of the fit's report, `nominal_length_m` the muscle's
/// rest length (Chou-Hannaford needs it). Unclamped: a law may predict a push at large
/// contraction and low pressure, which a muscle cannot give (0 is what it gives).
#[pyfunction]
pub(super) fn law_force(
    law: &str,
    coefficients: Vec<f64>,
    nominal_length_m: f64,
    pressure_kpa: Vec<f64>,
    contraction: Vec<f64>,
) -> PyResult<Vec<f64>> {
    let l = pamexo_ident::laws::Law::from_name(law).ok_or_else(|| {
        PyValueError::new_err(format!(
            "law {law:?}: expected sarosi, chou-hannaford or tondu-lopez"
        ))
    })?;
    if pressure_kpa.len() != contraction.len() {
        return Err(PyValueError::new_err(format!(
            "{} pressures for {} contractions: expected one of each per point",
            pressure_kpa.len(),
            contraction.len()
        )));
    }
    let expected = l.len();
    if coefficients.len() != expected {
        return Err(PyValueError::new_err(format!(
            "{law}: {} coefficients, expected {expected}",
            coefficients.len()
        )));
    }
    if !(nominal_length_m.is_finite() && nominal_length_m > 0.0) {
        return Err(PyValueError::new_err(format!(
            "nominal_length_m = {nominal_length_m}: expected a positive length in m"
        )));
    }
    Ok(pressure_kpa
        .iter()
        .zip(&contraction)
        .map(|(p, e)| l.force(&coefficients, nominal_length_m, *e, p * 1e3))
        .collect())
}

/// The built-in DMSP-10-250 force map as CSV text.
#[pyfunction]
pub(super) fn builtin_force_map() -> &'static str {
    pamexo_ident::data::BUILTIN_CSV
}
