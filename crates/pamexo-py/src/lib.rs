//! `pamexo._native`: the Rust side of the Python package. The Python package (`python/pamexo`)
//! wraps these in its documented API; everything here takes and returns plain Python values and
//! NumPy arrays, and releases the GIL while Rust works.
//!
//! Errors become Python exceptions with the Rust message unchanged (file, line, key path):
//! `TypeError` for a value of the wrong type, `ValueError` for anything else a user gave, and
//! `RuntimeError` for a run that failed.

use numpy::IntoPyArray;
use pamexo_model::ValveState;
use pamexo_scenario::{compile, keys, parse, presets};
use pamexo_sweep::design::{Design, DesignSpec};
use pamexo_sweep::{metrics, summary, RunOptions, Runner};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

pyo3::create_exception!(
    _native,
    LinkError,
    PyRuntimeError,
    "The link to a device failed: `cause`, `time_s`, whether the supervisor `tripped`, the \
     `reaction` in force and whether the device acknowledged the safe state \
     (`safe_state_confirmed`; None when nothing had moved yet)."
);

/// A user's error: TypeError when the message says a type was wrong, ValueError otherwise.
fn user_error(message: impl Into<String>) -> PyErr {
    let message = message.into();
    if message.contains("invalid type") {
        PyTypeError::new_err(message)
    } else {
        PyValueError::new_err(message)
    }
}

/// The names of the built-in presets.
#[pyfunction]
fn presets_list() -> Vec<String> {
    presets::names().into_iter().map(String::from).collect()
}

/// A scenario: its document (the text with every comment, edited in place by `set`) and its
/// compiled form (compiled from the spec that each `set` edits, without parsing the text
/// again).
#[pyclass(module = "pamexo._native", name = "Scenario")]
#[derive(Clone)]
struct PyScenario {
    doc: toml_edit::DocumentMut,
    origin: String,
    compiled: pamexo_scenario::Scenario,
}

/// A Python value as a TOML value (bool, int, float, str, list/tuple, dict).
fn to_toml(value: &Bound<'_, PyAny>, key: &str) -> PyResult<toml_edit::Value> {
    let numpy_bool = matches!(
        value.get_type().name()?.to_string().as_str(),
        "bool_" | "bool"
    );
    if value.is_instance_of::<PyBool>() || numpy_bool {
        return Ok(toml_edit::Value::from(value.is_truthy()?));
    }
    // Python ints and NumPy integers (anything with __index__ that is not a float)
    if value.is_instance_of::<PyInt>()
        || (!value.is_instance_of::<PyFloat>() && value.hasattr("__index__")?)
    {
        return integer(value, key).map(toml_edit::Value::from);
    }
    let finite = |v: f64| {
        if v.is_finite() {
            Ok(toml_edit::Value::from(v))
        } else {
            Err(PyValueError::new_err(format!(
                "key {key}: {v} is not a finite number"
            )))
        }
    };
    if value.is_instance_of::<PyFloat>() {
        return finite(value.extract()?);
    }
    if value.is_instance_of::<PyString>() {
        return Ok(toml_edit::Value::from(value.extract::<String>()?));
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let mut array = toml_edit::Array::new();
        for item in value.try_iter()? {
            array.push(to_toml(&item?, key)?);
        }
        return Ok(toml_edit::Value::Array(array));
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        let mut table = toml_edit::InlineTable::new();
        for (k, v) in dict.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("key {key}: table keys must be str")))?;
            table.insert(&k, to_toml(&v, key)?);
        }
        return Ok(toml_edit::Value::InlineTable(table));
    }
    // NumPy scalars and other numbers
    if let Ok(v) = value.extract::<f64>() {
        return finite(v);
    }
    Err(PyTypeError::new_err(format!(
        "key {key}: a {} cannot be a scenario value (expected a number, str, bool, list or dict)",
        value.get_type().name()?
    )))
}

/// An integer value of `key`, refused by name when it does not fit in 64 bits.
fn integer(value: &Bound<'_, PyAny>, key: &str) -> PyResult<i64> {
    let index = value.call_method0("__index__")?;
    index.extract::<i64>().map_err(|_| {
        PyValueError::new_err(format!(
            "key {key}: {index} does not fit in a 64-bit integer (expected -9223372036854775808 to 9223372036854775807)"
        ))
    })
}

/// A TOML value as a Python object.
fn to_python(py: Python<'_>, value: &toml::Value) -> PyResult<Py<PyAny>> {
    Ok(match value {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any().unbind(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any().unbind(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any().unbind(),
        toml::Value::Array(a) => {
            let list = PyList::empty(py);
            for v in a {
                list.append(to_python(py, v)?)?;
            }
            list.into_any().unbind()
        }
        toml::Value::Table(t) => {
            let dict = PyDict::new(py);
            for (k, v) in t {
                dict.set_item(k, to_python(py, v)?)?;
            }
            dict.into_any().unbind()
        }
    })
}

impl PyScenario {
    /// Sets each (key, TOML value) in the spec, compiles once, then writes them into the
    /// document; nothing changes when one is refused.
    fn apply(&mut self, pairs: Vec<(String, toml_edit::Value)>) -> PyResult<()> {
        let plain: Vec<(&str, toml::Value)> = pairs
            .iter()
            .map(|(k, v)| (k.as_str(), keys::plain(v)))
            .collect();
        let spec = keys::set_many(&self.compiled.spec, &plain).map_err(user_error)?;
        let what: Vec<String> = pairs
            .iter()
            .map(|(k, v)| format!("{k} = {}", v.to_string().trim()))
            .collect();
        let origin = format!("{} with {}", self.origin, what.join(", "));
        let compiled = compile(spec, &origin).map_err(|e| user_error(e.to_string()))?;
        // one key edits the document in place (a refusal leaves it as it was); several edit
        // a copy, so that none is written when one is refused
        let mut copy = (pairs.len() > 1).then(|| self.doc.clone());
        let doc = copy.as_mut().unwrap_or(&mut self.doc);
        for (key, value) in pairs {
            keys::set_in_document(doc, &key, value, None).map_err(user_error)?;
        }
        if let Some(doc) = copy {
            self.doc = doc;
        }
        self.compiled = compiled;
        Ok(())
    }

    /// `value` as the TOML value of `key`: a whole float where the key holds an integer
    /// (`solver.max_steps = 5000.0`) is that integer.
    fn toml_value(&self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<toml_edit::Value> {
        let v = to_toml(value, key)?;
        // only a whole float asks for the key's type (which reads the whole spec)
        if let Some(i) = v.as_float().and_then(keys::whole) {
            if let Ok(toml::Value::Integer(_)) = keys::get(&self.compiled.spec, key) {
                return Ok(toml_edit::Value::from(i));
            }
        }
        Ok(v)
    }

    fn from_text(text: String, origin: String) -> PyResult<Self> {
        let compiled = parse(&text, &origin).map_err(|e| user_error(e.to_string()))?;
        let doc = text
            .parse()
            .map_err(|e| user_error(format!("{origin}: not valid TOML: {e}")))?;
        Ok(PyScenario {
            doc,
            origin,
            compiled,
        })
    }
}

#[pymethods]
impl PyScenario {
    /// A built-in preset (`pamexo.presets()` lists them).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        let text = presets::text(name).ok_or_else(|| {
            PyValueError::new_err(format!(
                "no preset named {name:?}; presets: {}",
                presets::names().join(", ")
            ))
        })?;
        Self::from_text(text, format!("preset {name}"))
    }

    /// A scenario from TOML text (`Scenario(text, origin)`, as `from_toml`).
    #[new]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn new(text: String, origin: &str) -> PyResult<Self> {
        Self::from_text(text, origin.to_string())
    }

    /// A scenario from TOML text; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(text: String, origin: &str) -> PyResult<Self> {
        Self::from_text(text, origin.to_string())
    }

    /// A scenario file.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(&path)
            .map_err(|e| PyValueError::new_err(format!("{origin}: cannot read it: {e}")))?;
        Self::from_text(text, origin)
    }

    /// A copy of this scenario with the wrist of patient `profile` (a built-in profile name or
    /// a profile file): Eq. (11)'s stiffness and damping of each joint, and the profile's
    /// passive wrist over both angles as the `[passive]` table when it has one. Plans and
    /// sessions build their plant the same way.
    fn with_patient(&self, profile: &str) -> PyResult<Self> {
        let p = pamexo_therapy::Profile::load(profile).map_err(therapy_error)?;
        let text = pamexo_therapy::profile::patient_scenario(&self.doc.to_string(), &p)
            .map_err(|e| user_error(format!("{}: {e}", self.origin)))?;
        Self::from_text(text, format!("{} with patient {}", self.origin, p.name))
    }

    /// Sets `key` (a dotted path, any documented key, defaults included) to `value`; the text
    /// keeps its comments. A refused value leaves the scenario as it was.
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let value = self.toml_value(key, value)?;
        self.apply(vec![(key.to_string(), value)])
    }

    /// Sets several keys at once: a dict key -> value, or (key, value) pairs. They are checked
    /// together and compiled once; when one is refused, none is set.
    fn set_many(&mut self, values: &Bound<'_, PyAny>) -> PyResult<()> {
        let items: Vec<(String, Bound<'_, PyAny>)> = if let Ok(d) = values.cast::<PyDict>() {
            d.iter()
                .map(|(k, v)| Ok((k.extract::<String>()?, v)))
                .collect::<PyResult<_>>()?
        } else {
            values
                .try_iter()
                .map_err(|_| {
                    PyTypeError::new_err("set_many: expected a dict or (key, value) pairs")
                })?
                .map(|item| item?.extract::<(String, Bound<'_, PyAny>)>())
                .collect::<PyResult<_>>()
                .map_err(|_| {
                    PyTypeError::new_err("set_many: expected a dict or (key, value) pairs")
                })?
        };
        let pairs = items
            .iter()
            .map(|(k, v)| Ok((k.clone(), self.toml_value(k, v)?)))
            .collect::<PyResult<Vec<_>>>()?;
        self.apply(pairs)
    }

    /// Pickling and copying: a scenario is its text and where it came from.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, PyAny>, (String, String)) {
        let me = slf.borrow();
        (
            slf.get_type().into_any(),
            (me.doc.to_string(), me.origin.clone()),
        )
    }

    /// The value of `key` (its default when the text leaves it out; None for an optional key
    /// that is not set).
    fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
        match keys::get(&self.compiled.spec, key) {
            Ok(v) => to_python(py, &v),
            Err(e) => {
                // an optional key left unset is absent from the spec: tell it from a wrong key
                match keys::set(&self.compiled.spec, key, toml::Value::Boolean(false)) {
                    Err(m) if m.contains("unknown field") || m.contains("no such key") => {
                        Err(PyValueError::new_err(e))
                    }
                    _ => Ok(py.None()),
                }
            }
        }
    }

    /// The scenario as TOML text (comments kept).
    fn to_toml(&self) -> String {
        self.doc.to_string()
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.compiled.name.clone()
    }

    /// The names of the trace columns a run of this scenario has.
    fn columns(&self) -> Vec<String> {
        metrics::column_names(&self.compiled)
    }

    fn __repr__(&self) -> String {
        format!("Scenario({:?} from {})", self.compiled.name, self.origin)
    }
}

/// A finished run kept for its summary, which is computed only when asked for.
#[pyclass(module = "pamexo._native", name = "Run")]
struct PyRun {
    scenario: pamexo_scenario::Scenario,
    trace: pamexo_sim::Trace,
    columns: Option<Vec<String>>,
}

#[pymethods]
impl PyRun {
    /// The summary as JSON text: per kept column its extremes and final value, the integrator's
    /// counters, the switches and the warnings (`pamexo simulate --summary`).
    fn summary_json(&self, py: Python<'_>) -> String {
        py.detach(|| {
            let s = &self.scenario;
            let sim = &s.simulation;
            let keep = keep_fn(&self.columns);
            let cols = self.trace.columns_where(&sim.model, &sim.schedule, &keep);
            let warnings = summary::warnings(s, &self.trace);
            summary::summary(s, &self.trace, &cols, &warnings).to_string()
        })
    }
}

/// Keeps `time_s` and the named columns (every column for None).
fn keep_fn(columns: &Option<Vec<String>>) -> impl Fn(&str) -> bool + '_ {
    move |n: &str| {
        columns
            .as_ref()
            .is_none_or(|c| n == "time_s" || c.iter().any(|x| x == n))
    }
}

/// Runs a scenario. Returns (columns as a dict of NumPy arrays, the run for its summary, the
/// Rust time in seconds: integration and columns). `columns` None keeps every column.
#[pyfunction]
#[pyo3(signature = (scenario, columns = None))]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    columns: Option<Vec<String>>,
) -> PyResult<(Bound<'py, PyDict>, PyRun, f64)> {
    let s = &scenario.compiled;
    if let Some(cols) = &columns {
        let names = metrics::column_names(s);
        if let Some(bad) = cols.iter().find(|c| !names.contains(c)) {
            return Err(PyValueError::new_err(format!(
                "columns: no column {bad:?} (columns: {})",
                names.join(", ")
            )));
        }
    }
    let (trace, trace_columns, seconds) = py
        .detach(|| -> Result<_, String> {
            let started = std::time::Instant::now();
            let sim = &s.simulation;
            let trace =
                pamexo_sim::simulate(sim, &s.solver).map_err(|e| format!("{}: {e}", s.name))?;
            let cols = trace.columns_where(&sim.model, &sim.schedule, &keep_fn(&columns));
            let seconds = started.elapsed().as_secs_f64();
            summary::check_finite(&s.name, &trace, &cols)?;
            Ok((trace, cols, seconds))
        })
        .map_err(PyRuntimeError::new_err)?;
    let dict = PyDict::new(py);
    for c in trace_columns {
        dict.set_item(c.name, c.values.into_pyarray(py))?;
    }
    let run = PyRun {
        scenario: s.clone(),
        trace,
        columns,
    };
    Ok((dict, run, seconds))
}

/// The points of a design given as JSON (`{"kind", "samples", "seed", "parameter": [...]}`, the
/// sweep file's `[design]`).
#[pyfunction]
fn design_points(py: Python<'_>, design_json: &str) -> PyResult<(Vec<String>, Vec<Vec<f64>>)> {
    let spec: DesignSpec = serde_json::from_str(design_json)
        .map_err(|e| PyValueError::new_err(format!("design: {e}")))?;
    let design = Design::from_spec(&spec).map_err(PyValueError::new_err)?;
    let points = py.detach(|| design.points().to_rows());
    Ok((design.keys(), points))
}

/// The standard metrics of a scenario.
#[pyfunction]
fn standard_metrics(scenario: &PyScenario) -> Vec<String> {
    metrics::standard(&scenario.compiled)
}

/// Runs `points` of `keys` on `base` with `metrics` (None: the standard set) on `threads`
/// workers (None: every core). Every point is checked first. Returns (a dict of NumPy
/// columns: run, keys, metrics, rhs_evaluations; the status of each row).
#[pyfunction]
#[pyo3(signature = (base, keys, points, metrics = None, threads = None, first = 0))]
fn sweep_points<'py>(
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
fn check_sweep(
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

/// Fits force laws to a force map given as CSV text (`source` names it in messages). Returns
/// the fit document as JSON text (the fit.json of `pamexo identify`) and the reader's notices.
#[pyfunction]
#[pyo3(signature = (csv_text, source, laws, starts = 10, seed = 1, nominal_length_m = None))]
fn identify(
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

/// Where a [`PyPlant`]'s plant is.
#[derive(Clone)]
enum Source {
    /// The scenario's simulated plant.
    Simulated,
    /// A valve terminal over Modbus/TCP.
    Device(Box<pamexo_hil::Device>),
}

/// A plant stepped through the supervisor (Gymnasium style; `pamexo.Plant` wraps it).
#[pyclass(module = "pamexo._native", name = "Plant", unsendable)]
struct PyPlant {
    scenario: pamexo_scenario::Scenario,
    profile: pamexo_therapy::Profile,
    period: f64,
    source: Source,
    stepper: pamexo_therapy::stepper::Stepper,
    /// What the real-time requests of `over_device` got.
    realtime_notes: Vec<String>,
}

/// The stepper of a plant source.
fn build_stepper(
    scenario: &pamexo_scenario::Scenario,
    profile: &pamexo_therapy::Profile,
    period: f64,
    source: &Source,
) -> PyResult<pamexo_therapy::stepper::Stepper> {
    match source {
        Source::Simulated => {
            pamexo_therapy::stepper::Stepper::simulated(scenario, profile.clone(), period)
        }
        Source::Device(d) => pamexo_hil::supervised(
            (**d).clone(),
            scenario.simulation.model.clone(),
            &scenario.safety,
            profile,
            period,
        ),
    }
    .map_err(therapy_error)
}

/// The device file `device` (or `example`) checked against the scenario's muscles and DOFs,
/// at `address` when given.
fn load_device(
    scenario: &pamexo_scenario::Scenario,
    device: &str,
    address: Option<&str>,
) -> PyResult<pamexo_hil::Device> {
    let mut d = pamexo_hil::Device::load_for(device, &scenario.simulation.model)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(a) = address {
        d.address = pamexo_hil::device::parse_address(a)
            .map_err(|m| PyValueError::new_err(format!("address {m}")))?;
    }
    Ok(d)
}

/// The simulated plant of a scenario behind a Modbus/TCP server (`pamexo.DeviceSim`).
#[pyclass(module = "pamexo._native", name = "DeviceSim", unsendable)]
struct PyDeviceSim {
    sim: Option<pamexo_hil::DeviceSim>,
    address: String,
}

#[pymethods]
impl PyDeviceSim {
    /// Serves the plant of `scenario` (at rest, at atmosphere) with the register map of `device`
    /// on `listen` (port 0: any free port; see `address`).
    #[new]
    #[pyo3(signature = (scenario, device = "example", listen = "127.0.0.1:0", noise_bar = 0.0, latency_ms = 0.0, drop_rate = 0.0, faults = Vec::new(), seed = 1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        scenario: &PyScenario,
        device: &str,
        listen: &str,
        noise_bar: f64,
        latency_ms: f64,
        drop_rate: f64,
        faults: Vec<String>,
        seed: u64,
    ) -> PyResult<Self> {
        let d = load_device(&scenario.compiled, device, None)?;
        let listen = pamexo_hil::device::parse_address(listen)
            .map_err(|m| PyValueError::new_err(format!("listen {m}")))?;
        for (name, v, hi) in [
            ("noise_bar", noise_bar, 10.0),
            ("latency_ms", latency_ms, 10_000.0),
            ("drop_rate", drop_rate, 1.0),
        ] {
            if !(v.is_finite() && (0.0..hi).contains(&v)) {
                return Err(PyValueError::new_err(format!(
                    "{name} = {v}: must lie in [0, {hi})"
                )));
            }
        }
        let faults = faults
            .iter()
            .map(|f| pamexo_hil::LinkFault::parse(f).map_err(PyValueError::new_err))
            .collect::<PyResult<Vec<_>>>()?;
        let options = pamexo_hil::SimOptions {
            pressure_noise: noise_bar * 1e5,
            latency: latency_ms * 1e-3,
            drop_rate,
            seed,
            faults,
        };
        let plant = pamexo_therapy::plant::SimulatedPlant::at_rest(&scenario.compiled, vec![]);
        let sim = pamexo_hil::DeviceSim::start(d, plant, listen, options)
            .map_err(|e| PyValueError::new_err(format!("listen {listen}: {e}")))?;
        let address = sim.address().to_string();
        Ok(PyDeviceSim {
            sim: Some(sim),
            address,
        })
    }

    /// Where it listens, HOST:PORT.
    #[getter]
    fn address(&self) -> String {
        self.address.clone()
    }

    /// What the terminal did so far: (plant time s, what).
    fn events(&self) -> Vec<(f64, String)> {
        self.sim
            .as_ref()
            .map(|s| s.events().into_iter().map(|e| (e.time, e.what)).collect())
            .unwrap_or_default()
    }

    /// Stops serving (also when the object is collected).
    fn stop(&mut self) {
        if let Some(s) = self.sim.take() {
            s.stop();
        }
    }
}

fn valve_state(item: &Bound<'_, PyAny>, muscle: &str) -> PyResult<ValveState> {
    if let Ok(code) = item.extract::<i64>() {
        return match code {
            1 => Ok(ValveState::Charge),
            0 => Ok(ValveState::Block),
            -1 => Ok(ValveState::Exhaust),
            _ => Err(PyValueError::new_err(format!(
                "command[{muscle}]: {code}, expected 1 (charge), 0 (block) or -1 (exhaust)"
            ))),
        };
    }
    let name: String = item.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "command[{muscle}]: expected \"charge\", \"block\", \"exhaust\" or 1, 0, -1"
        ))
    })?;
    [ValveState::Charge, ValveState::Block, ValveState::Exhaust]
        .into_iter()
        .find(|v| v.name() == name)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "command[{muscle}]: {name:?}, expected \"charge\", \"block\" or \"exhaust\""
            ))
        })
}

/// A therapy error: [`LinkError`] for a failed link (`failure` says what the supervisor did
/// after it, when it ran), ValueError otherwise.
fn therapy_error(e: pamexo_therapy::TherapyError) -> PyErr {
    link_error(e, None)
}

fn link_error(
    e: pamexo_therapy::TherapyError,
    failure: Option<&pamexo_therapy::stepper::LinkFailure>,
) -> PyErr {
    let pamexo_therapy::TherapyError::Device(message) = e else {
        return PyValueError::new_err(e.to_string());
    };
    let err = LinkError::new_err(message.clone());
    Python::attach(|py| {
        let v = err.value(py);
        let set = || -> PyResult<()> {
            v.setattr(
                "cause",
                failure.map_or(message.as_str(), |f| f.cause.as_str()),
            )?;
            v.setattr("time_s", failure.map(|f| f.time))?;
            v.setattr("tripped", failure.is_some())?;
            v.setattr(
                "reaction",
                failure.and_then(|f| f.reaction.map(|r| r.name())),
            )?;
            v.setattr(
                "safe_state_confirmed",
                failure.map(|f| f.safe_state_confirmed),
            )?;
            Ok(())
        };
        set().map_or_else(|e| e, |()| err.clone_ref(py))
    })
}

impl PyPlant {
    fn observation<'py>(
        &self,
        py: Python<'py>,
        s: &pamexo_therapy::plant::Sensors,
    ) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.scenario.simulation.model;
        let (nd, nm) = (m.dofs(), m.muscle_count());
        let d = PyDict::new(py);
        d.set_item("time_s", s.time)?;
        let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
        d.set_item("angle_deg", deg(&s.angle[..nd]).into_pyarray(py))?;
        d.set_item("rate_deg_per_s", deg(&s.rate[..nd]).into_pyarray(py))?;
        let bar: Vec<f64> = s.pressure[..nm].iter().map(|p| p / 1e5).collect();
        d.set_item("pressure_bar_abs", bar.into_pyarray(py))?;
        d.set_item("supply_bar_abs", s.supply / 1e5)?;
        Ok(d)
    }
}

#[pymethods]
impl PyPlant {
    /// The simulated plant of `scenario`, supervised every `period_ms` against the limits of
    /// `profile` (a built-in profile name or a profile file).
    #[new]
    #[pyo3(signature = (scenario, profile = "passive", period_ms = 1.0))]
    fn new(scenario: &PyScenario, profile: &str, period_ms: f64) -> PyResult<Self> {
        let profile = pamexo_therapy::Profile::load(profile).map_err(therapy_error)?;
        let period = period_ms * 1e-3;
        let stepper = build_stepper(&scenario.compiled, &profile, period, &Source::Simulated)?;
        Ok(PyPlant {
            scenario: scenario.compiled.clone(),
            profile,
            period,
            source: Source::Simulated,
            stepper,
            realtime_notes: Vec::new(),
        })
    }

    /// The valve terminal of `device` (a device file or `example`, at `address` when given) over
    /// Modbus/TCP, with the scenario's model as the supervisor's nominal model; connected and
    /// checked before anything moves, every period paced by the clock.
    /// `fifo` (1-99), `lock_memory` and `cpu` ask for the real-time settings of `pamexo
    /// session` for the calling thread, which steps the plant; what the kernel refuses is
    /// said in `realtime_notes`.
    #[staticmethod]
    #[pyo3(signature = (scenario, device = "example", address = None, profile = "passive", period_ms = 1.0, fifo = None, lock_memory = false, cpu = None))]
    #[allow(clippy::too_many_arguments)]
    fn over_device(
        scenario: &PyScenario,
        device: &str,
        address: Option<&str>,
        profile: &str,
        period_ms: f64,
        fifo: Option<i32>,
        lock_memory: bool,
        cpu: Option<usize>,
    ) -> PyResult<Self> {
        if let Some(p) = fifo.filter(|p| !(1..=99).contains(p)) {
            return Err(PyValueError::new_err(format!(
                "fifo = {p}: expected a SCHED_FIFO priority from 1 to 99"
            )));
        }
        let notes = pamexo_therapy::realtime::prepare(fifo, lock_memory, cpu).notes;
        let profile = pamexo_therapy::Profile::load(profile).map_err(therapy_error)?;
        let period = period_ms * 1e-3;
        let source = Source::Device(Box::new(load_device(&scenario.compiled, device, address)?));
        let stepper = build_stepper(&scenario.compiled, &profile, period, &source)?;
        Ok(PyPlant {
            scenario: scenario.compiled.clone(),
            profile,
            period,
            source,
            stepper,
            realtime_notes: notes,
        })
    }

    /// What the real-time requests (`fifo`, `lock_memory`, `cpu`) got, one line each.
    #[getter]
    fn realtime_notes(&self) -> Vec<String> {
        self.realtime_notes.clone()
    }

    /// Starts again: the simulated plant from the scenario's initial state; a device
    /// reconnected (and checked) with a new supervisor, its plant as it is. Returns the first
    /// observation.
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.stepper = build_stepper(&self.scenario, &self.profile, self.period, &self.source)?;
        let s = self.stepper.sensors();
        self.observation(py, &s)
    }

    /// The muscles, in command order.
    fn muscles(&self) -> Vec<String> {
        self.stepper.muscles()
    }

    /// Proposes `command` (a list in muscle order or a dict muscle -> state; states "charge",
    /// "block", "exhaust" or 1, 0, -1) for `dt` s, a whole number of supervisor periods.
    /// Returns (observation, info); info holds the valves applied, the supervisor's events, the
    /// breaches that started, the reaction in force and whether the supply is shut off.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        command: &Bound<'py, PyAny>,
        dt: f64,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let names = self.stepper.muscles();
        let states: Vec<ValveState> = if let Ok(d) = command.cast::<PyDict>() {
            if let Some(k) = d
                .keys()
                .iter()
                .find(|k| k.extract::<String>().map_or(true, |k| !names.contains(&k)))
            {
                return Err(PyValueError::new_err(format!(
                    "command: unknown muscle {k} (muscles: {})",
                    names.join(", ")
                )));
            }
            names
                .iter()
                .map(|n| match d.get_item(n)? {
                    Some(v) => valve_state(&v, n),
                    None => Err(PyValueError::new_err(format!("command: no state for {n}"))),
                })
                .collect::<PyResult<_>>()?
        } else {
            let items: Vec<Bound<'py, PyAny>> = command
                .try_iter()
                .map_err(|_| PyTypeError::new_err("command: expected a list or a dict"))?
                .collect::<PyResult<_>>()?;
            if items.len() != names.len() {
                return Err(PyValueError::new_err(format!(
                    "command: {} states for {} muscles ({})",
                    items.len(),
                    names.len(),
                    names.join(", ")
                )));
            }
            items
                .iter()
                .zip(&names)
                .map(|(v, n)| valve_state(v, n))
                .collect::<PyResult<_>>()?
        };
        // a device's periods take wall time: other Python threads run meanwhile
        let stepper = &mut self.stepper;
        let outcome = match py.detach(|| stepper.step(&states, dt)) {
            Ok(o) => o,
            Err(e) => return Err(link_error(e, self.stepper.link_failure())),
        };
        let obs = self.observation(py, &outcome.sensors)?;
        let info = PyDict::new(py);
        let applied: Vec<&str> = outcome.applied[..names.len()]
            .iter()
            .map(|v| v.name())
            .collect();
        info.set_item("applied", applied)?;
        let events = PyList::empty(py);
        for e in &outcome.events {
            let d = PyDict::new(py);
            d.set_item("time_s", e.time)?;
            d.set_item("kind", e.kind.name())?;
            d.set_item("cause", &e.cause)?;
            d.set_item("reaction", e.reaction.name())?;
            events.append(d)?;
        }
        info.set_item("events", events)?;
        let breaches = PyList::empty(py);
        for b in &outcome.breaches {
            let d = PyDict::new(py);
            d.set_item("limit", &b.name)?;
            d.set_item("value_limit", b.limit)?;
            d.set_item("start_s", b.start)?;
            d.set_item("excused_by_spasm", b.excused)?;
            breaches.append(d)?;
        }
        info.set_item("breaches", breaches)?;
        info.set_item("reaction", outcome.reaction.map(|r| r.name()))?;
        info.set_item("shut_off", outcome.shut_off)?;
        Ok((obs, info))
    }
}

/// The observation vector of a plant (`pamexo.gym`): angles (deg) and rates (deg/s) per DOF,
/// pressures per muscle (bar abs), the supply (bar abs), and 1.0 once the supervisor tripped.
fn observation_row(
    s: &pamexo_therapy::plant::Sensors,
    nd: usize,
    nm: usize,
    tripped: bool,
) -> impl Iterator<Item = f64> + '_ {
    let deg = |v: &f64| v.to_degrees();
    s.angle[..nd]
        .iter()
        .map(deg)
        .chain(s.rate[..nd].iter().map(deg))
        .chain(s.pressure[..nm].iter().map(|p| p / 1e5))
        .chain([s.supply / 1e5, f64::from(u8::from(tripped))])
}

/// One period's valves that hold each muscle's pressure near its set-point (bar abs): charge
/// below it by more than `band`, exhaust above it by more than `band`, block between.
fn towards(setpoints: &[f64], s: &pamexo_therapy::plant::Sensors, band: f64) -> Vec<ValveState> {
    setpoints
        .iter()
        .zip(&s.pressure)
        .map(|(&sp, &p)| match p / 1e5 - sp {
            e if e < -band => ValveState::Charge,
            e if e > band => ValveState::Exhaust,
            _ => ValveState::Block,
        })
        .collect()
}

/// N simulated plants stepped in one call, in parallel, without the GIL (`pamexo.gym`'s
/// vector environment; one plant is its single environment).
#[pyclass(module = "pamexo._native", name = "PlantBatch", unsendable)]
struct PyPlantBatch {
    steppers: Vec<pamexo_therapy::stepper::Stepper>,
    profile: pamexo_therapy::Profile,
    period: f64,
    dofs: usize,
    muscles: usize,
}

/// How a batch's actions are read.
#[derive(Clone, Copy)]
enum Action {
    /// A valve state per muscle: 0 exhaust, 1 block, 2 charge.
    Valves,
    /// A pressure set-point per muscle, bar abs, held by [`towards`] every period.
    Pressure(f64),
}

impl PyPlantBatch {
    /// One step of one plant under its action row.
    fn step_one(
        stepper: &mut pamexo_therapy::stepper::Stepper,
        row: &[f64],
        action: Action,
        dt: f64,
    ) -> Result<(bool, usize), pamexo_therapy::TherapyError> {
        let (out, breaches) = match action {
            Action::Valves => {
                let states: Vec<ValveState> = row
                    .iter()
                    .map(|&a| match a.round() as i64 {
                        0 => ValveState::Exhaust,
                        1 => ValveState::Block,
                        _ => ValveState::Charge,
                    })
                    .collect();
                let out = stepper.step(&states, dt)?;
                let n = out.breaches.len();
                (out, n)
            }
            Action::Pressure(band) => {
                let period = stepper.period();
                let periods = (dt / period).round().max(1.0) as usize;
                let (mut last, mut n) = (None, 0);
                for _ in 0..periods {
                    let states = towards(row, &stepper.sensors(), band);
                    let out = stepper.step(&states, period)?;
                    n += out.breaches.len();
                    last = Some(out);
                }
                (last.expect("at least one period"), n)
            }
        };
        Ok((out.reaction.is_some(), breaches))
    }
}

#[pymethods]
impl PyPlantBatch {
    /// One simulated plant per scenario (they must share their DOFs and muscles), each
    /// supervised every `period_ms` against `profile`.
    #[new]
    #[pyo3(signature = (scenarios, profile = "passive", period_ms = 1.0))]
    fn new(scenarios: Vec<PyRef<'_, PyScenario>>, profile: &str, period_ms: f64) -> PyResult<Self> {
        let first = scenarios
            .first()
            .ok_or_else(|| PyValueError::new_err("scenarios: expected at least one"))?;
        let m = &first.compiled.simulation.model;
        let (dofs, muscles) = (m.dofs(), m.muscle_count());
        let profile = pamexo_therapy::Profile::load(profile).map_err(therapy_error)?;
        let mut batch = PyPlantBatch {
            steppers: Vec::with_capacity(scenarios.len()),
            profile,
            period: period_ms * 1e-3,
            dofs,
            muscles,
        };
        for s in &scenarios {
            let stepper = batch.build(s)?;
            batch.steppers.push(stepper);
        }
        Ok(batch)
    }

    /// The length of one observation row.
    #[getter]
    fn observation_size(&self) -> usize {
        2 * self.dofs + self.muscles + 2
    }

    /// The muscles, in action order.
    fn muscles(&self) -> Vec<String> {
        self.steppers[0].muscles()
    }

    /// Plant `index` started again from `scenario` (same DOFs and muscles); its observation.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        scenario: PyRef<'_, PyScenario>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        if index >= self.steppers.len() {
            return Err(PyValueError::new_err(format!(
                "index {index}: the batch has {} plants",
                self.steppers.len()
            )));
        }
        self.steppers[index] = self.build(&scenario)?;
        let s = self.steppers[index].sensors();
        let row: Vec<f64> = observation_row(&s, self.dofs, self.muscles, false).collect();
        Ok(row.into_pyarray(py))
    }

    /// Steps every plant `dt` s (whole periods) under its row of `actions` (N × muscles):
    /// valve codes 0 exhaust, 1 block, 2 charge, or with `pressure_band_bar` given, pressure
    /// set-points in bar abs. Returns (observations N × size, tripped N, new breaches N,
    /// plant times N).
    #[pyo3(signature = (actions, dt, pressure_band_bar = None))]
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: numpy::PyReadonlyArray2<'py, f64>,
        dt: f64,
        pressure_band_bar: Option<f64>,
    ) -> PyResult<(
        Bound<'py, numpy::PyArray2<f64>>,
        Bound<'py, numpy::PyArray1<bool>>,
        Bound<'py, numpy::PyArray1<u64>>,
        Bound<'py, numpy::PyArray1<f64>>,
    )> {
        use numpy::PyArrayMethods;
        use rayon::prelude::*;
        let a = actions.as_array();
        let (n, nm) = (self.steppers.len(), self.muscles);
        if a.shape() != [n, nm] {
            return Err(PyValueError::new_err(format!(
                "actions: shape {:?}, expected ({n}, {nm}): one row per plant, one column per muscle",
                a.shape()
            )));
        }
        if let Some(bad) = a.iter().find(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "actions: {bad} is not a finite number"
            )));
        }
        let action = pressure_band_bar.map_or(Action::Valves, Action::Pressure);
        let rows: Vec<Vec<f64>> = a.outer_iter().map(|r| r.to_vec()).collect();
        let results = py.detach(|| {
            self.steppers
                .par_iter_mut()
                .zip(rows.par_iter())
                .map(|(st, row)| Self::step_one(st, row, action, dt))
                .collect::<Vec<_>>()
        });
        let size = self.observation_size();
        let mut obs = Vec::with_capacity(n * size);
        let (mut tripped, mut breaches, mut times) = (Vec::new(), Vec::new(), Vec::new());
        for (st, r) in self.steppers.iter().zip(results) {
            let (trip, b) = r.map_err(therapy_error)?;
            let s = st.sensors();
            obs.extend(observation_row(&s, self.dofs, nm, trip));
            tripped.push(trip);
            breaches.push(b as u64);
            times.push(s.time);
        }
        Ok((
            obs.into_pyarray(py).reshape([n, size])?,
            tripped.into_pyarray(py),
            breaches.into_pyarray(py),
            times.into_pyarray(py),
        ))
    }
}

impl PyPlantBatch {
    /// A stepper for `scenario`, refused when its DOFs or muscles differ from the batch's.
    fn build(&self, scenario: &PyScenario) -> PyResult<pamexo_therapy::stepper::Stepper> {
        let m = &scenario.compiled.simulation.model;
        if (m.dofs(), m.muscle_count()) != (self.dofs, self.muscles) {
            return Err(PyValueError::new_err(format!(
                "scenario {}: {} DOFs and {} muscles, the batch has {} and {}",
                scenario.compiled.name,
                m.dofs(),
                m.muscle_count(),
                self.dofs,
                self.muscles
            )));
        }
        build_stepper(
            &scenario.compiled,
            &self.profile,
            self.period,
            &Source::Simulated,
        )
    }
}

/// The force (N) of a fitted law at gauge pressures (kPa) and contractions (fractions):
/// `coefficients` in the order and units of the fit's report, `nominal_length_m` the muscle's
/// rest length (Chou-Hannaford needs it). Unclamped: a law may predict a push at large
/// contraction and low pressure, which a muscle cannot give (0 is what it gives).
#[pyfunction]
fn law_force(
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

/// Writes a sweep's report into `out_dir` (created; an existing non-empty folder is refused):
/// histograms, scatters, the keys ranked by influence, `influence.csv` and `index.html`.
/// `rows[i]`: run i's key values, then its metric values.
#[pyfunction]
#[pyo3(signature = (keys, metric_names, rows, status, out_dir, grid = false))]
fn sweep_report(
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

/// The built-in DMSP-10-250 force map as CSV text.
#[pyfunction]
fn builtin_force_map() -> &'static str {
    pamexo_ident::data::BUILTIN_CSV
}

/// The Rust side of the Python package `pamexo`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<PyPlant>()?;
    m.add_class::<PyPlantBatch>()?;
    m.add_class::<PyDeviceSim>()?;
    m.add_class::<PyRun>()?;
    m.add("LinkError", m.py().get_type::<LinkError>())?;
    m.add_function(wrap_pyfunction!(presets_list, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(design_points, m)?)?;
    m.add_function(wrap_pyfunction!(standard_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_points, m)?)?;
    m.add_function(wrap_pyfunction!(check_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(identify, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_force_map, m)?)?;
    m.add_function(wrap_pyfunction!(law_force, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_report, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
