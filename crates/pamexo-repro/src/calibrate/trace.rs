//! Calibration against a recorded trace: the trace's columns, their scales, the residuals of a
//! simulated run against them and the least-squares fit ([`calibrate_trace`]).

use super::*;

/// A recorded trace: times and measured columns named like pamexo's trace columns.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTrace {
    /// Times, s.
    pub times: Vec<f64>,
    /// (column name, values).
    pub columns: Vec<(String, Vec<f64>)>,
}

impl RecordedTrace {
    /// Parses CSV text: a `time_s` column and any columns of `pamexo simulate`'s trace. Lines
    /// starting with `#` are comments.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let mut reader = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(text.trim_start_matches('\u{feff}').as_bytes());
        let names: Vec<String> = reader
            .headers()
            .map_err(|e| format!("{origin}: {e}"))?
            .iter()
            .map(str::to_string)
            .collect();
        let ti = names
            .iter()
            .position(|n| n == "time_s")
            .ok_or_else(|| format!("{origin}: no time_s column (columns: {})", names.join(", ")))?;
        let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        for record in reader.records() {
            let record = record.map_err(|e| format!("{origin}: {e}"))?;
            let line = record.position().map_or(0, |p| p.line());
            for (j, c) in record.iter().enumerate() {
                let v: f64 = c
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| {
                        format!(
                            "{origin}:{line}: {}: {c:?} is not a finite number",
                            names[j]
                        )
                    })?;
                cols[j].push(v);
            }
        }
        let times = cols[ti].clone();
        if times.is_empty() {
            return Err(format!("{origin}: no data rows"));
        }
        let columns = names
            .into_iter()
            .zip(cols)
            .enumerate()
            .filter(|(j, _)| *j != ti)
            .map(|(_, c)| c)
            .collect();
        Ok(RecordedTrace { times, columns })
    }
}

/// The weight scale of a trace column, from its unit suffix.
pub fn column_scale(name: &str) -> f64 {
    if name.ends_with("_bar_abs") {
        0.01
    } else if name.ends_with("_deg") || name.ends_with("_deg_per_s") {
        0.05
    } else if name.ends_with("_n_m") {
        0.01
    } else if name.ends_with("_n") {
        0.5
    } else {
        1.0
    }
}

/// Residuals of one scenario against a recorded trace.
pub fn trace_residuals(
    spec: &ScenarioSpec,
    trace: &RecordedTrace,
) -> Result<Vec<TargetResidual>, String> {
    let s = compile(spec.clone(), "calibration").map_err(|e| e.to_string())?;
    let sim = simulate(&s.simulation, &s.solver).map_err(|e| e.to_string())?;
    let cols = sim.columns(&s.simulation.model, &s.simulation.schedule);
    let dt = s.simulation.output_interval;
    let mut out = Vec::new();
    for (name, values) in &trace.columns {
        let c = cols
            .iter()
            .find(|c| &c.name == name)
            .ok_or_else(|| format!("the model has no column {name}"))?;
        for (t, v) in trace.times.iter().zip(values) {
            // linear interpolation on the model's uniform grid
            let x = t / dt;
            let i = (x.floor().max(0.0) as usize).min(c.values.len() - 1);
            let j = (i + 1).min(c.values.len() - 1);
            let w = (x - i as f64).clamp(0.0, 1.0);
            let m = c.values[i] * (1.0 - w) + c.values[j] * w;
            out.push(TargetResidual {
                name: format!("{name}@{t:.6}"),
                target: *v,
                model: m,
                weighted: (m - v) / column_scale(name),
            });
        }
    }
    Ok(out)
}

/// Least squares of one scenario against a recorded trace.
pub(super) struct TraceProblem<'a> {
    pub(super) base: &'a ScenarioSpec,
    pub(super) params: &'a [Parameter],
    pub(super) trace: &'a RecordedTrace,
    pub(super) m: usize,
    pub(super) error: Mutex<Option<String>>,
}

impl TraceProblem<'_> {
    pub(super) fn theta(&self, z: &[f64]) -> Vec<f64> {
        logistic(self.params, z)
    }
    pub(super) fn eval(&self, z: &[f64], r: &mut [f64]) {
        let res = apply(self.base, self.params, &self.theta(z))
            .and_then(|s| trace_residuals(&s, self.trace));
        match res {
            Ok(e) if e.len() == r.len() => {
                for (ri, t) in r.iter_mut().zip(&e) {
                    *ri = if t.weighted.is_finite() {
                        t.weighted
                    } else {
                        1e6
                    };
                }
            }
            Ok(_) => r.iter_mut().for_each(|v| *v = 1e6),
            Err(e) => {
                self.error.lock().expect("not poisoned").get_or_insert(e);
                r.iter_mut().for_each(|v| *v = 1e6);
            }
        }
    }
}

impl Problem for TraceProblem<'_> {
    fn n_params(&self) -> usize {
        self.params.len()
    }
    fn n_residuals(&self) -> usize {
        self.m
    }
    fn evaluate(&self, z: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        self.eval(z, r);
        if let Some(jac) = jac {
            let n = self.params.len();
            let cols: Vec<Vec<f64>> = (0..n)
                .into_par_iter()
                .map(|j| {
                    let mut zp = z.to_vec();
                    let h = 1e-4 * (1.0 + z[j].abs());
                    zp[j] += h;
                    let mut rp = vec![0.0; self.m];
                    self.eval(&zp, &mut rp);
                    rp.iter().zip(r.iter()).map(|(a, b)| (a - b) / h).collect()
                })
                .collect();
            for (j, c) in cols.iter().enumerate() {
                for i in 0..self.m {
                    jac[i * n + j] = c[i];
                }
            }
        }
    }
}

impl ParamMap for TraceProblem<'_> {
    fn to_z(&self, values: &[f64]) -> Vec<f64> {
        logit(self.params, values)
    }
    fn dtheta_dz(&self, z: &[f64], a: usize) -> f64 {
        logistic_slope(&self.params[a], z[a])
    }
}

/// Calibrates `params` of the scenario `base` against a recorded trace by LM from the values
/// in `base` (simulations at rtol 1e-9, so that the finite differences are clean).
pub fn calibrate_trace(
    base: &ScenarioSpec,
    params: &[Parameter],
    trace: &RecordedTrace,
    max_iterations: usize,
) -> Result<Calibration, String> {
    check_box(base, params)?;
    let tight = with_rtol(base, 1e-9);
    let initial = current(base, params)?;
    let first = trace_residuals(&tight, trace)?;
    let m = first.len();
    if m < params.len() {
        return Err(format!("{m} targets for {} parameters", params.len()));
    }
    let problem = TraceProblem {
        base: &tight,
        params,
        trace,
        m,
        error: Mutex::new(None),
    };
    let options = LmOptions {
        ftol: 1e-8,
        xtol: 1e-8,
        gtol: 1e-8,
        max_iterations,
    };
    let res = lm::solve(&problem, &problem.to_z(&initial), &options);
    if let Some(e) = problem.error.lock().expect("not poisoned").clone() {
        return Err(e);
    }
    let values = problem.theta(&res.z);
    let stats = statistics(&problem, &values, res.cost);
    let spec = apply(base, params, &values)?;
    Ok(Calibration {
        estimates: estimates(params, &initial, &values, stats.0.as_deref()),
        correlation: stats.1,
        condition_number: stats.2,
        residuals: trace_residuals(&apply(&tight, params, &values)?, trace)?,
        initial_cost: 0.5 * first.iter().map(|t| t.weighted * t.weighted).sum::<f64>(),
        cost: res.cost,
        score: None,
        iterations: res.iterations,
        evaluations: res.evaluations,
        spec,
        starts: Vec::new(),
        history: Vec::new(),
        summary: None,
    })
}
