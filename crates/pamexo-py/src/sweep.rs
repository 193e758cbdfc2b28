//! Sweeps from Python: a design's points, the standard metrics, the points run on threads, a
//! sweep file's check and its report.

use super::*;

/// The points of a design given as JSON (`{"kind", "samples", "seed", "parameter": [...]}`, the
/// sweep file's `[design]`).
#[pyfunction]
pub(super) fn design_points(
    py: Python<'_>,
    design_json: &str,
) -> PyResult<(Vec<String>, Vec<Vec<f64>>)> {
    let spec: DesignSpec = serde_json::from_str(design_json)
        .map_err(|e| PyValueError::new_err(format!("design: {e}")))?;
    let design = Design::from_spec(&spec).map_err(PyValueError::new_err)?;
    let points = py.detach(|| design.points().to_rows());
    Ok((design.keys(), points))
}

/// The standard metrics of a scenario.
#[pyfunction]
pub(super) fn standard_metrics(scenario: &PyScenario) -> Vec<String> {
    metrics::standard(&scenario.compiled)
}

/// Runs `points` of `keys` on `base` with `metrics` (None: the standard set) on `threads`
/// workers (None: every core). Every point is checked first. Returns (a dict of NumPy
/// columns: run, keys, metrics, rhs_evaluations; the status of each row).
#[pyfunction]
#[pyo3(signature = (base, keys, points, metrics = None, threads = None, first = 0))]
pub(super) fn sweep_points<'py>(
    py: Python<'py>,
    base: &PyScenario,
    keys: Vec<String>,
    points: Vec<Vec<f64>>,
    metrics: Option<Vec<String>>,
    threads: Option<usize>,
    first: u64,
) -> PyResult<(Bound<'py, PyDict>, Vec<String>)> {
    if let Some(bad) = points.iter().position(|p| p.len() != keys.len()) {
        return Err(PyValueError::new_err(format!(
            "point {bad} has {} values for {} keys",
            points[bad].len(),
            keys.len()
        )));
    }
    if threads == Some(0) {
        return Err(PyValueError::new_err("n_jobs: expected at least 1"));
    }
    let runner =
        Runner::new(base.compiled.spec.clone(), &base.origin, keys, metrics).map_err(user_error)?;
    let points = pamexo_sweep::Points::from_rows(points);
    let table = py
        .detach(|| -> Result<_, String> {
            runner.check(&points)?;
            runner.run(
                &points,
                first,
                &RunOptions {
                    threads,
                    ..RunOptions::default()
                },
            )
        })
        .map_err(user_error)?;
    let dict = PyDict::new(py);
    let run: Vec<u64> = table.rows.iter().map(|r| r.run).collect();
    dict.set_item("run", run.into_pyarray(py))?;
    for (name, values) in table.numeric_columns() {
        dict.set_item(name, values.into_pyarray(py))?;
    }
    let rhs: Vec<u64> = table.rows.iter().map(|r| r.rhs_evaluations).collect();
    dict.set_item("rhs_evaluations", rhs.into_pyarray(py))?;
    let status = table.rows.into_iter().map(|r| r.status).collect();
    Ok((dict, status))
}

/// Checks a sweep without running it: the metrics against the base and every point against
/// the scenario's ranges (the first bad point is named with its values and the key).
#[pyfunction]
#[pyo3(signature = (base, keys, points, metrics = None))]
pub(super) fn check_sweep(
    py: Python<'_>,
    base: &PyScenario,
    keys: Vec<String>,
    points: Vec<Vec<f64>>,
    metrics: Option<Vec<String>>,
) -> PyResult<()> {
    let runner =
        Runner::new(base.compiled.spec.clone(), &base.origin, keys, metrics).map_err(user_error)?;
    let points = pamexo_sweep::Points::from_rows(points);
    py.detach(|| runner.check(&points)).map_err(user_error)
}

/// Writes a sweep's report into `out_dir` (created; an existing non-empty folder is refused):
/// histograms, scatters, the keys ranked by influence, `influence.csv` and `index.html`.
/// `rows[i]`: run i's key values, then its metric values.
#[pyfunction]
#[pyo3(signature = (keys, metric_names, rows, status, out_dir, grid = false))]
pub(super) fn sweep_report(
    py: Python<'_>,
    keys: Vec<String>,
    metric_names: Vec<String>,
    rows: Vec<Vec<f64>>,
    status: Vec<String>,
    out_dir: std::path::PathBuf,
    grid: bool,
) -> PyResult<()> {
    let n = status.len();
    let width = keys.len() + metric_names.len();
    if rows.len() != n {
        return Err(PyValueError::new_err(format!(
            "{} rows and {n} statuses: expected one of each per run",
            rows.len()
        )));
    }
    if let Some(i) = rows.iter().position(|r| r.len() != width) {
        return Err(PyValueError::new_err(format!(
            "run {i}: {} values, expected {} keys and {} metrics",
            rows[i].len(),
            keys.len(),
            metric_names.len()
        )));
    }
    if out_dir.exists() && std::fs::read_dir(&out_dir).map_or(true, |mut d| d.next().is_some()) {
        return Err(PyValueError::new_err(format!(
            "{}: exists and is not empty; give a new folder",
            out_dir.display()
        )));
    }
    let k = keys.len();
    let rows = rows
        .into_iter()
        .zip(status)
        .enumerate()
        .map(|(i, (r, status))| pamexo_sweep::Row {
            run: i as u64,
            values: r[..k].to_vec(),
            metrics: r[k..].to_vec(),
            status,
            rhs_evaluations: 0,
        })
        .collect();
    let table = pamexo_sweep::Table {
        keys,
        metrics: metric_names,
        rows,
    };
    py.detach(|| {
        std::fs::create_dir_all(&out_dir)?;
        pamexo_sweep::report::write_report(&out_dir, "Sweep", &table, grid)
    })
    .map_err(|e| PyRuntimeError::new_err(format!("{}: {e}", out_dir.display())))
}
