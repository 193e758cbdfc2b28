//! `pamexo.PlantBatch`: many supervised plants stepped together (the vector environment), their
//! actions and observations as NumPy arrays.

use super::*;

/// N simulated plants stepped in one call, in parallel, without the GIL (`pamexo.gym`'s
/// vector environment; one plant is its single environment).
#[pyclass(module = "pamexo._native", name = "PlantBatch", unsendable)]
pub(super) struct PyPlantBatch {
    pub(super) steppers: Vec<pamexo_therapy::stepper::Stepper>,
    pub(super) profile: pamexo_therapy::Profile,
    pub(super) period: f64,
    pub(super) dofs: usize,
    pub(super) muscles: usize,
}

/// How a batch's actions are read.
#[derive(Clone, Copy)]
pub(super) enum Action {
    /// A valve state per muscle: 0 exhaust, 1 block, 2 charge.
    Valves,
    /// A pressure set-point per muscle, bar abs, held by [`towards`] every period.
    Pressure(f64),
}

impl PyPlantBatch {
    /// One step of one plant under its action row.
    pub(super) fn step_one(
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
    pub(super) fn new(
        scenarios: Vec<PyRef<'_, PyScenario>>,
        profile: &str,
        period_ms: f64,
    ) -> PyResult<Self> {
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
    pub(super) fn observation_size(&self) -> usize {
        2 * self.dofs + self.muscles + 2
    }

    /// The muscles, in action order.
    pub(super) fn muscles(&self) -> Vec<String> {
        self.steppers[0].muscles()
    }

    /// Plant `index` started again from `scenario` (same DOFs and muscles); its observation.
    pub(super) fn reset<'py>(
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
    pub(super) fn step<'py>(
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
    pub(super) fn build(
        &self,
        scenario: &PyScenario,
    ) -> PyResult<pamexo_therapy::stepper::Stepper> {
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
