//! `pamexo.Scenario` and `pamexo.simulate`: a scenario parsed, read and edited through its typed key
//! paths (each value converted between Python and TOML with its key in any error), and one run
//! with its trace as NumPy columns.

use super::*;

/// A scenario: its document (the text with every comment, edited in place by `set`) and its
/// compiled form (compiled from the spec that each `set` edits, without parsing the text
/// again).
#[pyclass(module = "pamexo._native", name = "Scenario")]
#[derive(Clone)]
pub(super) struct PyScenario {
    pub(super) doc: toml_edit::DocumentMut,
    pub(super) origin: String,
    pub(super) compiled: pamexo_scenario::Scenario,
}

/// A Python value as a TOML value (bool, int, float, str, list/tuple, dict).
pub(super) fn to_toml(value: &Bound<'_, PyAny>, key: &str) -> PyResult<toml_edit::Value> {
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
pub(super) fn integer(value: &Bound<'_, PyAny>, key: &str) -> PyResult<i64> {
    let index = value.call_method0("__index__")?;
    index.extract::<i64>().map_err(|_| {
        PyValueError::new_err(format!(
            "key {key}: {index} does not fit in a 64-bit integer (expected -9223372036854775808 to 9223372036854775807)"
        ))
    })
}

/// A TOML value as a Python object.
pub(super) fn to_python(py: Python<'_>, value: &toml::Value) -> PyResult<Py<PyAny>> {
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
    pub(super) fn apply(&mut self, pairs: Vec<(String, toml_edit::Value)>) -> PyResult<()> {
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
    pub(super) fn toml_value(
        &self,
        key: &str,
        value: &Bound<'_, PyAny>,
    ) -> PyResult<toml_edit::Value> {
        let v = to_toml(value, key)?;
        // only a whole float asks for the key's type (which reads the whole spec)
        if let Some(i) = v.as_float().and_then(keys::whole) {
            if let Ok(toml::Value::Integer(_)) = keys::get(&self.compiled.spec, key) {
                return Ok(toml_edit::Value::from(i));
            }
        }
        Ok(v)
    }

    pub(super) fn from_text(text: String, origin: String) -> PyResult<Self> {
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
    pub(super) fn preset(name: &str) -> PyResult<Self> {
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
    pub(super) fn new(text: String, origin: &str) -> PyResult<Self> {
        Self::from_text(text, origin.to_string())
    }

    /// A scenario from TOML text; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    pub(super) fn from_toml(text: String, origin: &str) -> PyResult<Self> {
        Self::from_text(text, origin.to_string())
    }

    /// A scenario file.
    #[staticmethod]
    pub(super) fn load(path: std::path::PathBuf) -> PyResult<Self> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(&path)
            .map_err(|e| PyValueError::new_err(format!("{origin}: cannot read it: {e}")))?;
        Self::from_text(text, origin)
    }

    /// A copy of this scenario with the wrist of patient `profile` (a built-in profile name or
    /// a profile file): Eq. (11)'s stiffness and damping of each joint, and the profile's
    /// passive wrist over both angles as the `[passive]` table when it has one. Plans and
    /// sessions build their plant the same way.
    pub(super) fn with_patient(&self, profile: &str) -> PyResult<Self> {
        let p = pamexo_therapy::Profile::load(profile).map_err(therapy_error)?;
        let text = pamexo_therapy::profile::patient_scenario(&self.doc.to_string(), &p)
            .map_err(|e| user_error(format!("{}: {e}", self.origin)))?;
        Self::from_text(text, format!("{} with patient {}", self.origin, p.name))
    }

    /// Sets `key` (a dotted path, any documented key, defaults included) to `value`; the text
    /// keeps its comments. A refused value leaves the scenario as it was.
    pub(super) fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let value = self.toml_value(key, value)?;
        self.apply(vec![(key.to_string(), value)])
    }

    /// Sets several keys at once: a dict key -> value, or (key, value) pairs. They are checked
    /// together and compiled once; when one is refused, none is set.
    pub(super) fn set_many(&mut self, values: &Bound<'_, PyAny>) -> PyResult<()> {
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
    pub(super) fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, PyAny>, (String, String)) {
        let me = slf.borrow();
        (
            slf.get_type().into_any(),
            (me.doc.to_string(), me.origin.clone()),
        )
    }

    /// The value of `key` (its default when the text leaves it out; None for an optional key
    /// that is not set).
    pub(super) fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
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
    pub(super) fn to_toml(&self) -> String {
        self.doc.to_string()
    }

    /// The scenario's name.
    #[getter]
    pub(super) fn name(&self) -> String {
        self.compiled.name.clone()
    }

    /// The names of the trace columns a run of this scenario has.
    pub(super) fn columns(&self) -> Vec<String> {
        metrics::column_names(&self.compiled)
    }

    pub(super) fn __repr__(&self) -> String {
        format!("Scenario({:?} from {})", self.compiled.name, self.origin)
    }
}

/// A finished run kept for its summary, which is computed only when asked for.
#[pyclass(module = "pamexo._native", name = "Run")]
pub(super) struct PyRun {
    pub(super) scenario: pamexo_scenario::Scenario,
    pub(super) trace: pamexo_sim::Trace,
    pub(super) columns: Option<Vec<String>>,
}

#[pymethods]
impl PyRun {
    /// The summary as JSON text: per kept column its extremes and final value, the integrator's
    /// counters, the switches and the warnings (`pamexo simulate --summary`).
    pub(super) fn summary_json(&self, py: Python<'_>) -> String {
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
pub(super) fn keep_fn(columns: &Option<Vec<String>>) -> impl Fn(&str) -> bool + '_ {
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
pub(super) fn simulate<'py>(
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
