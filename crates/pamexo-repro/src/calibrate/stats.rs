//! The statistics of a calibrated point: the parameters' standard errors and correlations from
//! the Jacobian at the optimum, through the logistic map that keeps each inside its box.

use super::*;

/// A problem that reports each of its evaluations.
pub(super) struct CountingProblem<'a, P: Problem> {
    pub(super) inner: &'a P,
    pub(super) report: &'a (dyn Fn(Option<Score>) + Sync),
}

impl<P: Problem> Problem for CountingProblem<'_, P> {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }
    fn n_residuals(&self) -> usize {
        self.inner.n_residuals()
    }
    fn evaluate(&self, z: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        let with_jac = jac.is_some();
        self.inner.evaluate(z, r, jac);
        let columns = if with_jac { self.inner.n_params() } else { 0 };
        for _ in 0..=columns {
            (self.report)(None);
        }
    }
}

/// Standard errors, correlations and the condition number from the objective's Jacobian at
/// `values` (in the parameters' own units).
pub(super) fn statistics<P: Problem + ParamMap>(
    problem: &P,
    values: &[f64],
    cost: f64,
) -> (Option<Vec<f64>>, Option<Vec<f64>>, f64) {
    let z = problem.to_z(values);
    let n = problem.n_params();
    let m = problem.n_residuals();
    let mut r = vec![0.0; m];
    let mut jz = vec![0.0; m * n];
    problem.evaluate(&z, &mut r, Some(&mut jz));
    let d: Vec<f64> = (0..n).map(|a| problem.dtheta_dz(&z, a)).collect();
    let mut jtj = vec![0.0; n * n];
    for a in 0..n {
        for b in 0..n {
            let v: f64 = (0..m).map(|i| jz[i * n + a] * jz[i * n + b]).sum();
            jtj[a * n + b] = v / (d[a] * d[b]);
        }
    }
    let diag: Vec<f64> = (0..n).map(|i| jtj[i * n + i]).collect();
    let scaled: Vec<f64> = (0..n * n)
        .map(|k| jtj[k] / (diag[k / n] * diag[k % n]).sqrt().max(1e-300))
        .collect();
    let eig = symmetric_eigenvalues(&scaled, n);
    let condition = if eig[0] > 0.0 {
        eig[n - 1] / eig[0]
    } else {
        f64::INFINITY
    };
    let dof = m.saturating_sub(n).max(1);
    let sigma2 = 2.0 * cost / dof as f64;
    let Some(inv) = spd_inverse(&jtj, n).filter(|_| condition < 1e14) else {
        return (None, None, condition);
    };
    let se = (0..n).map(|i| (sigma2 * inv[i * n + i]).sqrt()).collect();
    let corr = (0..n * n)
        .map(|k| inv[k] / (inv[(k / n) * n + k / n] * inv[(k % n) * n + k % n]).sqrt())
        .collect();
    (Some(se), Some(corr), condition)
}

/// The box's logistic map: unknown z to value lo + (hi - lo) / (1 + e^-z).
pub(super) fn logistic(params: &[Parameter], z: &[f64]) -> Vec<f64> {
    params
        .iter()
        .zip(z)
        .map(|(p, z)| p.lo + (p.hi - p.lo) / (1.0 + (-z).exp()))
        .collect()
}

/// Its inverse, for values moved just inside the box (a start on a bound has no finite z).
pub(super) fn logit(params: &[Parameter], values: &[f64]) -> Vec<f64> {
    params
        .iter()
        .zip(values)
        .map(|(p, v)| {
            let margin = 1e-4 * (p.hi - p.lo);
            let v = v.clamp(p.lo + margin, p.hi - margin);
            ((v - p.lo) / (p.hi - v)).ln()
        })
        .collect()
}

pub(super) fn logistic_slope(p: &Parameter, z: f64) -> f64 {
    let s = 1.0 / (1.0 + (-z).exp());
    (p.hi - p.lo) * s * (1.0 - s)
}

pub(super) fn estimates(
    params: &[Parameter],
    initial: &[f64],
    values: &[f64],
    se: Option<&[f64]>,
) -> Vec<Estimate> {
    params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let range = p.hi - p.lo;
            Estimate {
                parameter: p.clone(),
                initial: initial[i],
                value: values[i],
                standard_error: se.map(|s| s[i]).filter(|v| v.is_finite()),
                at_bound: values[i] - p.lo < 1e-3 * range || p.hi - values[i] < 1e-3 * range,
            }
        })
        .collect()
}
