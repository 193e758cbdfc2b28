//! Calibration of scenario parameters by weighted least squares: the parameters are scenario
//! keys (dotted paths) with physical bounds, the targets either the rows of a results file like
//! `paper-results.toml` (through the paper's experiments) or the columns of a recorded trace.
//! Levenberg-Marquardt (`pamexo_ident::lm`) on logistic-transformed parameters with a
//! forward-difference Jacobian; uncertainty from the Jacobian at the optimum.

use crate::experiments::{run_all, Setup};
use crate::paper::PaperResults;
use pamexo_ident::linalg::{spd_inverse, symmetric_eigenvalues};
use pamexo_ident::lm::{self, LmOptions, Problem};
use pamexo_scenario::{parse, set_value};
use pamexo_sim::simulate;
use std::cell::RefCell;

/// Which experiments a parameter applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// The physical parameter set shared by every experiment (or the one scenario of a trace).
    All,
    /// The mode-2 experiments only (a device knob: the valve openings).
    Mode2,
}

/// A parameter to calibrate.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Scenario key, e.g. `joints.fe.bearing_damping_n_m_s_per_rad`.
    pub key: String,
    /// Lower bound (in the key's unit).
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Scope.
    pub scope: Scope,
}

impl Parameter {
    /// Parses `key:lo:hi` or `mode2:key:lo:hi`.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let parts: Vec<&str> = spec.split(':').collect();
        let (scope, rest) = match parts.as_slice() {
            ["mode2", rest @ ..] => (Scope::Mode2, rest),
            rest => (Scope::All, rest),
        };
        let [key, lo, hi] = rest else {
            return Err(format!(
                "--param {spec:?}: expected key:lo:hi or mode2:key:lo:hi"
            ));
        };
        let num = |v: &str| {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("--param {spec:?}: {v:?} is not a number"))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if lo >= hi {
            return Err(format!(
                "--param {spec:?}: the lower bound {lo} must be below the upper bound {hi}"
            ));
        }
        Ok(Parameter {
            key: key.to_string(),
            lo,
            hi,
            scope,
        })
    }
}

/// The default parameter set for calibrating `wrist-paper` against the paper, with physical
/// bounds (docs/reproduction.md): the braid of a 10 mm muscle wound at 15 to 30 degrees
/// (B = L0 / cos alpha0, n = B sin alpha0 / (pi D0) with D0 of 8 to 12 mm), up to 20 ml of
/// tubing, bearing damping 0.01 to 5 N m s/rad, and valve openings of 0.02 to 5 mm² (10 mm² for
/// mode 2). The inertias stay at their physical estimate (hand and front part, 3e-3 kg m²): left
/// free, the fit drives them to opposite bounds (1e-2 for fe, 1e-3 for ru) to bend the ratio of
/// the two angles, which the physics cannot give (docs/reproduction.md).
pub fn default_parameters() -> Vec<Parameter> {
    let p = |key: &str, lo: f64, hi: f64, scope: Scope| Parameter {
        key: key.into(),
        lo,
        hi,
        scope,
    };
    vec![
        p("muscle.thread_length_m", 0.2588, 0.2887, Scope::All),
        p("muscle.turns", 1.8, 6.0, Scope::All),
        p("muscle.mount_contraction_percent", 0.0, 18.0, Scope::All),
        p("muscle.dead_volume_ml", 0.0, 20.0, Scope::All),
        p(
            "joints.fe.bearing_damping_n_m_s_per_rad",
            0.01,
            5.0,
            Scope::All,
        ),
        p(
            "joints.ru.bearing_damping_n_m_s_per_rad",
            0.01,
            5.0,
            Scope::All,
        ),
        p("valves.charge_effective_area_mm2", 0.02, 5.0, Scope::All),
        p("valves.discharge_effective_area_mm2", 0.02, 5.0, Scope::All),
        p("valves.charge_effective_area_mm2", 0.02, 10.0, Scope::Mode2),
        p(
            "valves.discharge_effective_area_mm2",
            0.02,
            10.0,
            Scope::Mode2,
        ),
    ]
}

/// One target's residual at the optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetResidual {
    /// What it is (row id and index, or column and time).
    pub name: String,
    /// Measured / paper value.
    pub target: f64,
    /// Model value.
    pub model: f64,
    /// Weighted residual (|r| <= 1: within tolerance for paper rows).
    pub weighted: f64,
}

/// A calibrated parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The parameter.
    pub parameter: Parameter,
    /// Starting value.
    pub initial: f64,
    /// Calibrated value.
    pub value: f64,
    /// Standard error, when the Jacobian allows one.
    pub standard_error: Option<f64>,
    /// Whether the value sits on a bound (within 0.1 % of the range).
    pub at_bound: bool,
}

/// The result of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Parameters.
    pub estimates: Vec<Estimate>,
    /// Correlation matrix (row-major), when not singular.
    pub correlation: Option<Vec<f64>>,
    /// Condition number of the column-scaled JᵀJ.
    pub condition_number: f64,
    /// Residuals at the optimum.
    pub residuals: Vec<TargetResidual>,
    /// Residuals at the start.
    pub initial_cost: f64,
    /// 0.5 |r|² at the optimum.
    pub cost: f64,
    /// LM iterations.
    pub iterations: usize,
    /// The setup with the calibrated values.
    pub setup: Setup,
}

/// Residuals of a setup, with their names and values.
pub type Evaluation = Vec<TargetResidual>;

/// Applies parameter values to a setup.
pub fn apply(setup: &Setup, params: &[Parameter], values: &[f64]) -> Result<Setup, String> {
    let mut s = setup.clone();
    for (p, v) in params.iter().zip(values) {
        match p.scope {
            Scope::All => s.base = set_value(&s.base, &p.key, *v, None)?,
            Scope::Mode2 => {
                s.mode2_overrides.retain(|(k, _)| k != &p.key);
                s.mode2_overrides.push((p.key.clone(), *v));
            }
        }
    }
    Ok(s)
}

/// Current values of the parameters in a setup.
pub fn current(setup: &Setup, params: &[Parameter]) -> Result<Vec<f64>, String> {
    params
        .iter()
        .map(|p| {
            if p.scope == Scope::Mode2 {
                if let Some((_, v)) = setup.mode2_overrides.iter().find(|(k, _)| k == &p.key) {
                    return Ok(*v);
                }
            }
            let line = pamexo_scenario::locate(&setup.base, &p.key)
                .ok_or_else(|| format!("key {} not in the scenario", p.key))?;
            let text = setup.base.lines().nth(line - 1).unwrap_or("");
            let value = text
                .split('=')
                .nth(1)
                .map(|v| v.split('#').next().unwrap_or("").trim())
                .unwrap_or("");
            value
                .parse::<f64>()
                .map_err(|_| format!("key {} (line {line}) is not a number: {value:?}", p.key))
        })
        .collect()
}

/// Paper rows left out of the default calibration because no model in which the joint comes to
/// rest where the muscle forces balance (Eq. 8 with a contraction-dependent force law) can meet
/// them together with the others (docs/reproduction.md): the blocked muscle's pressure drop (it
/// needs a volume change 5 times what a braid gives for the travel), the radial/ulnar angles
/// (the paper's angles scale with r, force balance makes them scale with 1/r), the Eq. (11) - (8)
/// difference (needs a far stiffer muscle than the measured map) and the force difference at
/// the limits (zero at a force balance). They are still reported.
pub const DEFAULT_EXCLUDED: &[&str] = &[
    "mode1.blocked.p_min",
    "mode1.ru.angle_end_discharge",
    "mode1.fe.eq11_vs_eq8_max_steady_state_error",
    "mode2.fe.min_force_difference_at_limits_0p5hz",
];

/// Residuals of the paper's value rows, weighted by the report's tolerance; the controller rows
/// (they depend on the controller design, not on the plant) and the ids in `exclude` are left
/// out.
pub fn paper_residuals<'a>(
    paper: &'a PaperResults,
    exclude: &'a [String],
) -> impl Fn(&Setup) -> Result<Evaluation, String> + 'a {
    move |setup: &Setup| {
        let outcome = run_all(setup, &mut |_| {})?;
        let mut out = Vec::new();
        for r in paper
            .result
            .iter()
            .filter(|r| !r.is_trend() && !r.id.starts_with("control.") && !exclude.contains(&r.id))
        {
            let ours = outcome
                .values
                .get(&r.id)
                .ok_or_else(|| format!("no pamexo value for {}", r.id))?;
            for (i, &p) in r.values.iter().enumerate() {
                let v = ours.get(i).copied().unwrap_or(f64::NAN);
                out.push(TargetResidual {
                    name: format!("{}[{i}]", r.id),
                    target: p,
                    model: v,
                    weighted: r.scaled_residual(p, v),
                });
            }
        }
        Ok(out)
    }
}

/// A recorded trace: times and measured columns named like pamexo's trace columns.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTrace {
    /// Times, s.
    pub times: Vec<f64>,
    /// (column name, values).
    pub columns: Vec<(String, Vec<f64>)>,
}

impl RecordedTrace {
    /// Parses CSV text: a `time_s` column and any columns of `pamexo simulate`'s trace.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (_, header) = lines.next().ok_or_else(|| format!("{origin}: no header"))?;
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let ti = names
            .iter()
            .position(|n| n == "time_s")
            .ok_or_else(|| format!("{origin}: no time_s column"))?;
        let mut times = Vec::new();
        let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        for (n, l) in lines {
            let cells: Vec<&str> = l.split(',').collect();
            if cells.len() != names.len() {
                return Err(format!(
                    "{origin}:{}: {} cells, expected {}",
                    n + 1,
                    cells.len(),
                    names.len()
                ));
            }
            for (j, c) in cells.iter().enumerate() {
                let v: f64 = c
                    .trim()
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| {
                        format!(
                            "{origin}:{}: {}: {c:?} is not a finite number",
                            n + 1,
                            names[j]
                        )
                    })?;
                cols[j].push(v);
            }
            times.push(cols[ti][cols[ti].len() - 1]);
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

/// Residuals of one scenario (the setup's base text) against a recorded trace.
pub fn trace_residuals(
    trace: &RecordedTrace,
) -> impl Fn(&Setup) -> Result<Evaluation, String> + '_ {
    move |setup: &Setup| {
        let s = parse(&setup.base, "calibration").map_err(|e| e.to_string())?;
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
                let i = (x.floor() as usize).min(c.values.len() - 1);
                let j = (i + 1).min(c.values.len() - 1);
                let w = (x - i as f64).clamp(0.0, 1.0);
                let m = c.values[i] * (1.0 - w) + c.values[j] * w;
                out.push(TargetResidual {
                    name: format!("{name}@{t}"),
                    target: *v,
                    model: m,
                    weighted: (m - v) / column_scale(name),
                });
            }
        }
        Ok(out)
    }
}

struct CalProblem<'a, F: Fn(&Setup) -> Result<Evaluation, String>> {
    setup: &'a Setup,
    params: &'a [Parameter],
    residuals: F,
    m: usize,
    error: RefCell<Option<String>>,
}

impl<F: Fn(&Setup) -> Result<Evaluation, String>> CalProblem<'_, F> {
    fn theta(&self, z: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(z)
            .map(|(p, z)| p.lo + (p.hi - p.lo) / (1.0 + (-z).exp()))
            .collect()
    }

    fn eval(&self, z: &[f64], r: &mut [f64]) {
        let result =
            apply(self.setup, self.params, &self.theta(z)).and_then(|s| (self.residuals)(&s));
        match result {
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
                *self.error.borrow_mut() = Some(e);
                r.iter_mut().for_each(|v| *v = 1e6);
            }
        }
    }
}

impl<F: Fn(&Setup) -> Result<Evaluation, String>> Problem for CalProblem<'_, F> {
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
            let mut zp = z.to_vec();
            let mut rp = vec![0.0; self.m];
            for j in 0..n {
                let h = 1e-4 * (1.0 + z[j].abs());
                zp[j] = z[j] + h;
                self.eval(&zp, &mut rp);
                for i in 0..self.m {
                    jac[i * n + j] = (rp[i] - r[i]) / h;
                }
                zp[j] = z[j];
            }
        }
    }
}

/// Calibrates `params` of `setup` so that `residuals` are least in the weighted sense.
/// Simulations run with rtol 1e-9 so that the finite-difference Jacobian is clean.
pub fn calibrate<F: Fn(&Setup) -> Result<Evaluation, String>>(
    setup: &Setup,
    params: &[Parameter],
    residuals: F,
    max_iterations: usize,
) -> Result<Calibration, String> {
    let mut tight = setup.clone();
    tight.base = set_value(&tight.base, "solver.rtol", 1e-9, None)?;
    let mut initial = current(&tight, params)?;
    for (p, v) in params.iter().zip(initial.iter_mut()) {
        if !(p.lo <= *v && *v <= p.hi) {
            return Err(format!(
                "{}: its current value {v} is outside the bounds [{}, {}]",
                p.key, p.lo, p.hi
            ));
        }
        // a start on a bound (e.g. a previous calibration) moves just inside it
        let margin = 1e-4 * (p.hi - p.lo);
        *v = v.clamp(p.lo + margin, p.hi - margin);
    }
    let tight = apply(&tight, params, &initial)?;
    let first = residuals(&tight)?;
    let m = first.len();
    if m < params.len() {
        return Err(format!("{m} targets for {} parameters", params.len()));
    }
    let problem = CalProblem {
        setup: &tight,
        params,
        residuals,
        m,
        error: RefCell::new(None),
    };
    let z0: Vec<f64> = params
        .iter()
        .zip(&initial)
        .map(|(p, v)| ((v - p.lo) / (p.hi - v)).ln())
        .collect();
    let options = LmOptions {
        ftol: 1e-8,
        xtol: 1e-8,
        gtol: 1e-8,
        max_iterations,
    };
    let res = lm::solve(&problem, &z0, &options);
    if let Some(e) = problem.error.borrow().clone() {
        return Err(e);
    }
    let theta = problem.theta(&res.z);
    let calibrated = apply(&tight, params, &theta)?;
    let final_eval = (problem.residuals)(&calibrated)?;
    // Jacobian in the parameters' own units, at the optimum
    let n = params.len();
    let mut r = vec![0.0; m];
    let mut jz = vec![0.0; m * n];
    problem.evaluate(&res.z, &mut r, Some(&mut jz));
    let mut jtj = vec![0.0; n * n];
    for a in 0..n {
        let s = 1.0 / (1.0 + (-res.z[a]).exp());
        let da = (params[a].hi - params[a].lo) * s * (1.0 - s);
        for b in 0..n {
            let s2 = 1.0 / (1.0 + (-res.z[b]).exp());
            let db = (params[b].hi - params[b].lo) * s2 * (1.0 - s2);
            let v: f64 = (0..m).map(|i| jz[i * n + a] * jz[i * n + b]).sum();
            jtj[a * n + b] = v / (da * db);
        }
    }
    let diag: Vec<f64> = (0..n).map(|i| jtj[i * n + i]).collect();
    let scaled: Vec<f64> = (0..n * n)
        .map(|k| jtj[k] / (diag[k / n] * diag[k % n]).sqrt().max(1e-300))
        .collect();
    let eig = symmetric_eigenvalues(&scaled, n);
    let condition_number = if eig[0] > 0.0 {
        eig[n - 1] / eig[0]
    } else {
        f64::INFINITY
    };
    let dof = m.saturating_sub(n).max(1);
    let sigma2 = 2.0 * res.cost / dof as f64;
    let inverse = spd_inverse(&jtj, n).filter(|_| condition_number < 1e14);
    let estimates = params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let range = p.hi - p.lo;
            Estimate {
                parameter: p.clone(),
                initial: initial[i],
                value: theta[i],
                standard_error: inverse
                    .as_ref()
                    .map(|inv| (sigma2 * inv[i * n + i]).sqrt())
                    .filter(|v| v.is_finite()),
                at_bound: theta[i] - p.lo < 1e-3 * range || p.hi - theta[i] < 1e-3 * range,
            }
        })
        .collect();
    let correlation = inverse.map(|inv| {
        (0..n * n)
            .map(|k| inv[k] / (inv[(k / n) * n + k / n] * inv[(k % n) * n + k % n]).sqrt())
            .collect()
    });
    let initial_cost = 0.5 * first.iter().map(|t| t.weighted * t.weighted).sum::<f64>();
    // the calibrated values on the caller's setup, with its own solver tolerance
    let out_setup = apply(setup, params, &theta)?;
    Ok(Calibration {
        estimates,
        correlation,
        condition_number,
        residuals: final_eval,
        initial_cost,
        cost: res.cost,
        iterations: res.iterations,
        setup: out_setup,
    })
}
