//! `pamexo.Plant`: the wrist stepped through the supervisor one period at a time, on the simulated
//! plant or a valve terminal over Modbus/TCP, with its observations, valve commands and errors.

use super::*;

/// Where a [`PyPlant`]'s plant is.
#[derive(Clone)]
pub(super) enum Source {
    /// The scenario's simulated plant.
    Simulated,
    /// A valve terminal over Modbus/TCP.
    Device(Box<pamexo_hil::Device>),
}

/// A plant stepped through the supervisor (Gymnasium style; `pamexo.Plant` wraps it).
#[pyclass(module = "pamexo._native", name = "Plant", unsendable)]
pub(super) struct PyPlant {
    pub(super) scenario: pamexo_scenario::Scenario,
    pub(super) profile: pamexo_therapy::Profile,
    pub(super) period: f64,
    pub(super) source: Source,
    pub(super) stepper: pamexo_therapy::stepper::Stepper,
    /// What the real-time requests of `over_device` got.
    pub(super) realtime_notes: Vec<String>,
}

/// The stepper of a plant source.
pub(super) fn build_stepper(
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
pub(super) fn load_device(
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

pub(super) fn valve_state(item: &Bound<'_, PyAny>, muscle: &str) -> PyResult<ValveState> {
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
pub(super) fn therapy_error(e: pamexo_therapy::TherapyError) -> PyErr {
    link_error(e, None)
}

pub(super) fn link_error(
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
    pub(super) fn observation<'py>(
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
    pub(super) fn new(scenario: &PyScenario, profile: &str, period_ms: f64) -> PyResult<Self> {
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
    pub(super) fn over_device(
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
    pub(super) fn realtime_notes(&self) -> Vec<String> {
        self.realtime_notes.clone()
    }

    /// Starts again: the simulated plant from the scenario's initial state; a device
    /// reconnected (and checked) with a new supervisor, its plant as it is. Returns the first
    /// observation.
    pub(super) fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.stepper = build_stepper(&self.scenario, &self.profile, self.period, &self.source)?;
        let s = self.stepper.sensors();
        self.observation(py, &s)
    }

    /// The muscles, in command order.
    pub(super) fn muscles(&self) -> Vec<String> {
        self.stepper.muscles()
    }

    /// Proposes `command` (a list in muscle order or a dict muscle -> state; states "charge",
    /// "block", "exhaust" or 1, 0, -1) for `dt` s, a whole number of supervisor periods.
    /// Returns (observation, info); info holds the valves applied, the supervisor's events, the
    /// breaches that started, the reaction in force and whether the supply is shut off.
    pub(super) fn step<'py>(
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
pub(super) fn observation_row(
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
pub(super) fn towards(
    setpoints: &[f64],
    s: &pamexo_therapy::plant::Sensors,
    band: f64,
) -> Vec<ValveState> {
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
