//! The result of a run: the state on a uniform grid, and the derived columns of a trace file.

use crate::integrate::Stats;
use crate::schedule::Schedule;
use pamexo_model::{Model, BAR};

/// States on the output grid.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    stride: usize,
    /// Output times, s.
    pub times: Vec<f64>,
    states: Vec<f64>,
    /// Index of the schedule switch in effect at each output time.
    pub segments: Vec<usize>,
    /// Integrator counters.
    pub stats: Stats,
}

/// One named column of a trace, with its unit in the name.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Column name; the suffix is the unit (`_deg`, `_bar_abs`, `_n`, ...).
    pub name: String,
    /// Values, one per output time.
    pub values: Vec<f64>,
}

impl Trace {
    pub(crate) fn with_capacity(stride: usize, rows: usize) -> Self {
        Trace {
            stride,
            times: Vec::with_capacity(rows),
            states: Vec::with_capacity(rows * stride),
            segments: Vec::with_capacity(rows),
            stats: Stats::default(),
        }
    }

    pub(crate) fn push(&mut self, t: f64, y: &[f64], segment: usize) {
        self.times.push(t);
        self.states.extend_from_slice(&y[..self.stride]);
        self.segments.push(segment);
    }

    /// Number of output times.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether the trace is empty.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The state at row `row` (layout of [`Model`]).
    pub fn state(&self, row: usize) -> &[f64] {
        &self.states[row * self.stride..(row + 1) * self.stride]
    }

    /// The series of state slot `slot`.
    pub fn slot(&self, slot: usize) -> Vec<f64> {
        (0..self.len()).map(|r| self.state(r)[slot]).collect()
    }

    /// Every column of a trace file, in order: time; per DOF angle, rate, torque and force
    /// difference (torque / radius); per muscle pressure, force, contraction, volume, mass flow
    /// and valve state (+1 charge, 0 block, -1 exhaust).
    pub fn columns(&self, model: &Model, schedule: &Schedule) -> Vec<Column> {
        let rows = self.len();
        let mut cols = vec![Column {
            name: "time_s".into(),
            values: self.times.clone(),
        }];
        let observations: Vec<_> = (0..rows)
            .map(|r| {
                let states = &schedule.switches()[self.segments[r]].states;
                model.observe(&states[..model.muscle_count()], self.state(r))
            })
            .collect();
        for (k, name) in model.dof_names().iter().enumerate() {
            let radius = model.joints()[k].radius;
            let a = model.angle_index(k);
            let w = model.rate_index(k);
            cols.push(Column {
                name: format!("theta_{name}_deg"),
                values: (0..rows).map(|r| self.state(r)[a].to_degrees()).collect(),
            });
            cols.push(Column {
                name: format!("omega_{name}_deg_per_s"),
                values: (0..rows).map(|r| self.state(r)[w].to_degrees()).collect(),
            });
            cols.push(Column {
                name: format!("torque_{name}_n_m"),
                values: observations.iter().map(|o| o.torque[k]).collect(),
            });
            cols.push(Column {
                name: format!("force_difference_{name}_n"),
                values: observations.iter().map(|o| o.torque[k] / radius).collect(),
            });
        }
        for (i, m) in model.muscles().iter().enumerate() {
            let p = model.pressure_index(i);
            let n = &m.name;
            cols.push(Column {
                name: format!("p_{n}_bar_abs"),
                values: (0..rows).map(|r| self.state(r)[p] / BAR).collect(),
            });
            cols.push(Column {
                name: format!("force_{n}_n"),
                values: observations.iter().map(|o| o.force[i]).collect(),
            });
            cols.push(Column {
                name: format!("contraction_{n}_percent"),
                values: observations
                    .iter()
                    .map(|o| 100.0 * o.contraction[i])
                    .collect(),
            });
            cols.push(Column {
                name: format!("volume_{n}_ml"),
                values: observations.iter().map(|o| 1e6 * o.volume[i]).collect(),
            });
            cols.push(Column {
                name: format!("mdot_{n}_g_per_s"),
                values: observations.iter().map(|o| 1e3 * o.mass_flow[i]).collect(),
            });
            cols.push(Column {
                name: format!("valve_{n}_state"),
                values: (0..rows)
                    .map(|r| schedule.switches()[self.segments[r]].states[i].code() as f64)
                    .collect(),
            });
        }
        cols
    }

    /// Whether the volume guard of the model acted at any output time.
    pub fn volume_guard_active(&self, model: &Model, schedule: &Schedule) -> bool {
        (0..self.len()).any(|r| {
            let states = &schedule.switches()[self.segments[r]].states;
            model
                .observe(&states[..model.muscle_count()], self.state(r))
                .volume_guarded
                .iter()
                .any(|g| *g)
        })
    }
}
