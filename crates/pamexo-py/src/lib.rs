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

mod batch;
mod device;
mod ident;
mod plant;
mod scenario;
mod sweep;

use batch::*;
use device::*;
use ident::*;
use plant::*;
use scenario::*;
use sweep::*;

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
