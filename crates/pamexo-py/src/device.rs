//! `pamexo.DeviceSim`: the device simulator behind a real Modbus/TCP server, run from Python.

use super::*;

/// The simulated plant of a scenario behind a Modbus/TCP server (`pamexo.DeviceSim`).
#[pyclass(module = "pamexo._native", name = "DeviceSim", unsendable)]
pub(super) struct PyDeviceSim {
    pub(super) sim: Option<pamexo_hil::DeviceSim>,
    pub(super) address: String,
}

#[pymethods]
impl PyDeviceSim {
    /// Serves the plant of `scenario` (at rest, at atmosphere) with the register map of `device`
    /// on `listen` (port 0: any free port; see `address`).
    #[new]
    #[pyo3(signature = (scenario, device = "example", listen = "127.0.0.1:0", noise_bar = 0.0, latency_ms = 0.0, drop_rate = 0.0, faults = Vec::new(), seed = 1))]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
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
    pub(super) fn address(&self) -> String {
        self.address.clone()
    }

    /// What the terminal did so far: (plant time s, what).
    pub(super) fn events(&self) -> Vec<(f64, String)> {
        self.sim
            .as_ref()
            .map(|s| s.events().into_iter().map(|e| (e.time, e.what)).collect())
            .unwrap_or_default()
    }

    /// Stops serving (also when the object is collected).
    pub(super) fn stop(&mut self) {
        if let Some(s) = self.sim.take() {
            s.stop();
        }
    }
}
