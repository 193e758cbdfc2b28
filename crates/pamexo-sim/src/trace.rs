//! The result of a run: the state on a uniform grid, and the derived columns of a trace file.

use crate::integrate::Stats;
use crate::schedule::Schedule;
use pamexo_model::{Model, BAR};

/// The trace column of DOF `dof`'s angle.
fn angle_column(dof: &str) -> String {
    format!("theta_{dof}_deg")
}

/// The trace column of DOF `dof`'s rate.
fn rate_column(dof: &str) -> String {
    format!("omega_{dof}_deg_per_s")
}

/// The trace column of muscle `muscle`'s pressure.
fn pressure_column(muscle: &str) -> String {
    format!("p_{muscle}_bar_abs")
}

/// The trace column that holds state slot `slot` of `model` (see [`Trace::columns`]).
pub fn state_column(model: &Model, slot: usize) -> Option<String> {
    let dofs = model.dof_names();
    (0..dofs.len())
        .find_map(|k| {
            if model.angle_index(k) == slot {
                Some(angle_column(&dofs[k]))
            } else {
                (model.rate_index(k) == slot).then(|| rate_column(&dofs[k]))
            }
        })
        .or_else(|| {
            (0..model.muscle_count())
                .find(|&i| model.pressure_index(i) == slot)
                .map(|i| pressure_column(&model.muscles()[i].name))
        })
}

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

    /// The first non-finite state value, as (row, slot), in one pass over the states.
    pub fn first_non_finite(&self) -> Option<(usize, usize)> {
        let i = self.states.iter().position(|v| !v.is_finite())?;
        Some((i / self.stride, i % self.stride))
    }

    /// The series of state slot `slot`.
    pub fn slot(&self, slot: usize) -> Vec<f64> {
        (0..self.len()).map(|r| self.state(r)[slot]).collect()
    }

    /// Every column of a trace file, in order: time; per DOF angle, rate, torque and force
    /// difference (torque / radius); per muscle pressure, force, contraction, volume, mass flow
    /// and valve state (+1 charge, 0 block, -1 exhaust).
    pub fn columns(&self, model: &Model, schedule: &Schedule) -> Vec<Column> {
        self.columns_where(model, schedule, &|_| true)
    }

    /// The columns of [`Trace::columns`] whose names `keep` accepts, in the same order; the
    /// muscle observations are computed only when a kept column needs them.
    pub fn columns_where(
        &self,
        model: &Model,
        schedule: &Schedule,
        keep: &dyn Fn(&str) -> bool,
    ) -> Vec<Column> {
        let rows = self.len();
        let mut cols = Vec::new();
        let mut add = |name: String, values: &dyn Fn() -> Vec<f64>| {
            if keep(&name) {
                cols.push(Column {
                    name,
                    values: values(),
                });
            }
        };
        add("time_s".into(), &|| self.times.clone());
        let observed = |name: &str| {
            !(name == "time_s"
                || name.starts_with("theta_")
                || name.starts_with("omega_")
                || name.starts_with("p_")
                || name.starts_with("valve_"))
        };
        let wants_torque = model
            .dof_names()
            .iter()
            .flat_map(|d| [format!("torque_{d}_n_m"), format!("force_difference_{d}_n")])
            .any(|c| keep(&c));
        let any_observed = model
            .muscles()
            .iter()
            .flat_map(|m| {
                let n = &m.name;
                [
                    format!("force_{n}_n"),
                    format!("contraction_{n}_percent"),
                    format!("volume_{n}_ml"),
                    format!("mdot_{n}_g_per_s"),
                ]
            })
            .any(|c| observed(&c) && keep(&c));
        let observations: Vec<_> = if any_observed {
            (0..rows)
                .map(|r| {
                    let states = &schedule.switches()[self.segments[r]].states;
                    model.observe(&states[..model.muscle_count()], self.state(r))
                })
                .collect()
        } else {
            Vec::new()
        };
        let obs = &observations;
        // torques alone need no flows: the cheaper path when no muscle column is kept
        let torques: Vec<[f64; pamexo_model::MAX_DOF]> = if any_observed {
            observations.iter().map(|o| o.torque).collect()
        } else if wants_torque {
            (0..rows).map(|r| model.torques(self.state(r))).collect()
        } else {
            Vec::new()
        };
        let torques = &torques;
        for (k, name) in model.dof_names().iter().enumerate() {
            let radius = model.joints()[k].radius;
            let a = model.angle_index(k);
            let w = model.rate_index(k);
            add(angle_column(name), &|| {
                (0..rows).map(|r| self.state(r)[a].to_degrees()).collect()
            });
            add(rate_column(name), &|| {
                (0..rows).map(|r| self.state(r)[w].to_degrees()).collect()
            });
            add(format!("torque_{name}_n_m"), &|| {
                torques.iter().map(|q| q[k]).collect()
            });
            add(format!("force_difference_{name}_n"), &|| {
                torques.iter().map(|q| q[k] / radius).collect()
            });
        }
        for (i, m) in model.muscles().iter().enumerate() {
            let p = model.pressure_index(i);
            let n = &m.name;
            add(pressure_column(n), &|| {
                (0..rows).map(|r| self.state(r)[p] / BAR).collect()
            });
            add(format!("force_{n}_n"), &|| {
                obs.iter().map(|o| o.force[i]).collect()
            });
            add(format!("contraction_{n}_percent"), &|| {
                obs.iter().map(|o| 100.0 * o.contraction[i]).collect()
            });
            add(format!("volume_{n}_ml"), &|| {
                obs.iter().map(|o| 1e6 * o.volume[i]).collect()
            });
            add(format!("mdot_{n}_g_per_s"), &|| {
                obs.iter().map(|o| 1e3 * o.mass_flow[i]).collect()
            });
            add(format!("valve_{n}_state"), &|| {
                (0..rows)
                    .map(|r| schedule.switches()[self.segments[r]].states[i].code() as f64)
                    .collect()
            });
        }
        cols
    }

    /// Whether the volume guard of the model acted at any output time.
    pub fn volume_guard_active(&self, model: &Model) -> bool {
        model.volume_guarded_anywhere(self.states.chunks_exact(self.stride))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_non_finite_value_is_found_by_row_and_slot() {
        let mut t = Trace::with_capacity(3, 4);
        t.push(0.0, &[1.0, 2.0, 3.0, 99.0], 0);
        t.push(0.1, &[1.0, 2.0, 3.0, f64::NAN], 0); // past the stride: not kept
        assert_eq!(t.first_non_finite(), None);
        t.push(0.2, &[1.0, f64::INFINITY, f64::NAN], 0);
        t.push(0.3, &[f64::NAN, 2.0, 3.0], 0);
        assert_eq!(t.first_non_finite(), Some((2, 1)));
    }
}
