//! Levenberg-Marquardt for small nonlinear least-squares problems, min 0.5 |r(z)|², with an
//! analytic Jacobian: Marquardt's diagonal scaling (the running maximum of diag(JᵀJ), as in
//! MINPACK's lmder) and Nielsen's damping update (H. B. Nielsen, "Damping parameter in Marquardt's
//! method", IMM DTU, 1999). Normal equations are solved by Cholesky, which is safe at these sizes
//! (<= a dozen parameters) because the damping keeps the system positive definite.
#![allow(clippy::needless_range_loop)] // index loops mirror the normal equations

use crate::linalg::{cholesky, cholesky_solve};

/// Initial damping relative to the largest scaled diagonal of JᵀJ.
const LAMBDA0: f64 = 1e-3;

/// A least-squares problem.
pub trait Problem {
    /// Number of unknowns.
    fn n_params(&self) -> usize;
    /// Number of residuals.
    fn n_residuals(&self) -> usize;
    /// Residuals r(z) and, when asked, the Jacobian dr/dz, row-major (residual i, parameter j
    /// at `i * n + j`). Both at once, because they share most of their work.
    fn evaluate(&self, z: &[f64], r: &mut [f64], jac: Option<&mut [f64]>);
}

/// Stopping rules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Stop when an accepted step lowers the cost by less than `ftol` relative.
    pub ftol: f64,
    /// Stop when the step is shorter than `xtol` relative to |z|.
    pub xtol: f64,
    /// Stop when the largest scaled gradient component is below `gtol`.
    pub gtol: f64,
    /// Iteration budget.
    pub max_iterations: usize,
}

impl Default for LmOptions {
    /// The paper's setting (Sect. 7.1: "10^-12 squared error") for the cost and step tolerances.
    fn default() -> Self {
        LmOptions {
            ftol: 1e-12,
            xtol: 1e-12,
            gtol: 1e-12,
            max_iterations: 2000,
        }
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// Relative cost reduction below ftol.
    Cost,
    /// Step below xtol.
    Step,
    /// Gradient below gtol.
    Gradient,
    /// Iteration budget used up.
    MaxIterations,
    /// No step could lower the cost (damping overflow).
    Stalled,
}

/// The result of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct LmResult {
    /// The solution.
    pub z: Vec<f64>,
    /// 0.5 |r|² at the solution.
    pub cost: f64,
    /// Iterations (Jacobian evaluations).
    pub iterations: usize,
    /// Residual evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

fn half_norm2(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// Minimises 0.5 |r(z)|² from `z0`.
pub fn solve(problem: &dyn Problem, z0: &[f64], options: &LmOptions) -> LmResult {
    let n = problem.n_params();
    let m = problem.n_residuals();
    let mut z = z0.to_vec();
    let mut r = vec![0.0; m];
    let mut r_new = vec![0.0; m];
    let mut jac = vec![0.0; m * n];
    let mut jac_new = vec![0.0; m * n];
    let mut jtj = vec![0.0; n * n];
    let mut g = vec![0.0f64; n];
    let mut scale = vec![0.0f64; n];
    let mut a = vec![0.0; n * n];
    let mut step = vec![0.0; n];
    let mut z_new = vec![0.0; n];
    problem.evaluate(&z, &mut r, Some(&mut jac));
    let mut evaluations = 1;
    let mut cost = half_norm2(&r);
    if !cost.is_finite() {
        return finish(z, cost, 0, evaluations, Termination::Stalled);
    }
    let mut lambda = -1.0;
    let mut nu = 2.0;
    for iteration in 1..=options.max_iterations {
        // JᵀJ and Jᵀr, accumulated row by row (cache-friendly), lower triangle then mirrored
        normal_equations(&jac, &r, n, &mut jtj, &mut g);
        for i in 0..n {
            scale[i] = scale[i].max(jtj[i * n + i]).max(1e-300);
        }
        let gmax = (0..n)
            .map(|i| g[i].abs() / scale[i].sqrt())
            .fold(0.0, f64::max);
        if gmax <= options.gtol * (2.0 * cost).sqrt().max(1e-300) || cost == 0.0 {
            return finish(z, cost, iteration, evaluations, Termination::Gradient);
        }
        if lambda < 0.0 {
            lambda = LAMBDA0
                * (0..n)
                    .map(|i| jtj[i * n + i] / scale[i])
                    .fold(0.0, f64::max)
                    .max(1e-12);
        }
        loop {
            a.copy_from_slice(&jtj);
            for i in 0..n {
                a[i * n + i] += lambda * scale[i];
            }
            let ok = cholesky(&mut a, n);
            if ok {
                for i in 0..n {
                    step[i] = -g[i];
                }
                cholesky_solve(&a, n, &mut step);
                for i in 0..n {
                    z_new[i] = z[i] + step[i];
                }
                problem.evaluate(&z_new, &mut r_new, Some(&mut jac_new));
                evaluations += 1;
                let cost_new = half_norm2(&r_new);
                // predicted reduction of the quadratic model: -(g·s + 0.5 sᵀ JᵀJ s)
                let pred = predicted_reduction(&jtj, &g, &step);
                let rho = if pred > 0.0 {
                    (cost - cost_new) / pred
                } else {
                    -1.0
                };
                if cost_new.is_finite() && rho > 1e-4 {
                    let reduction = cost - cost_new;
                    z.copy_from_slice(&z_new);
                    std::mem::swap(&mut r, &mut r_new);
                    std::mem::swap(&mut jac, &mut jac_new);
                    cost = cost_new;
                    lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                    nu = 2.0;
                    let znorm = z.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let snorm = step.iter().map(|v| v * v).sum::<f64>().sqrt();
                    if reduction <= options.ftol * cost.max(1e-300) {
                        return finish(z, cost, iteration, evaluations, Termination::Cost);
                    }
                    if snorm <= options.xtol * (znorm + options.xtol) {
                        return finish(z, cost, iteration, evaluations, Termination::Step);
                    }
                    break;
                }
            }
            lambda *= nu;
            nu *= 2.0;
            if !lambda.is_finite() || lambda > 1e30 {
                return finish(z, cost, iteration, evaluations, Termination::Stalled);
            }
        }
    }
    finish(
        z,
        cost,
        options.max_iterations,
        evaluations,
        Termination::MaxIterations,
    )
}

/// The result of [`solve`] at `z`.
fn finish(
    z: Vec<f64>,
    cost: f64,
    iterations: usize,
    evaluations: usize,
    termination: Termination,
) -> LmResult {
    LmResult {
        z,
        cost,
        iterations,
        evaluations,
        termination,
    }
}

/// JᵀJ and Jᵀr of the `n`-column Jacobian `jac` and residuals `r`, accumulated row by row
/// (cache-friendly), the lower triangle then mirrored.
fn normal_equations(jac: &[f64], r: &[f64], n: usize, jtj: &mut [f64], g: &mut [f64]) {
    g.iter_mut().for_each(|v| *v = 0.0);
    jtj.iter_mut().for_each(|v| *v = 0.0);
    for (k, rk) in r.iter().enumerate() {
        let row = &jac[k * n..(k + 1) * n];
        for i in 0..n {
            let ji = row[i];
            if ji == 0.0 {
                continue;
            }
            g[i] += ji * rk;
            for j in 0..=i {
                jtj[i * n + j] += ji * row[j];
            }
        }
    }
    for i in 0..n {
        for j in 0..i {
            jtj[j * n + i] = jtj[i * n + j];
        }
    }
}

/// The reduction of the quadratic model that step `s` predicts: -(g·s + 0.5 sᵀ JᵀJ s).
fn predicted_reduction(jtj: &[f64], g: &[f64], s: &[f64]) -> f64 {
    let n = s.len();
    let mut pred = 0.0;
    for i in 0..n {
        let mut js = 0.0;
        for j in 0..n {
            js += jtj[i * n + j] * s[j];
        }
        pred -= g[i] * s[i] + 0.5 * s[i] * js;
    }
    pred
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: r = (10 (z1 - z0²), 1 - z0).
    struct Rosenbrock;
    impl Problem for Rosenbrock {
        fn n_params(&self) -> usize {
            2
        }
        fn n_residuals(&self) -> usize {
            2
        }
        fn evaluate(&self, z: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
            r[0] = 10.0 * (z[1] - z[0] * z[0]);
            r[1] = 1.0 - z[0];
            if let Some(j) = jac {
                j.copy_from_slice(&[-20.0 * z[0], 10.0, -1.0, 0.0]);
            }
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let res = solve(&Rosenbrock, &[-1.2, 1.0], &LmOptions::default());
        assert!(
            (res.z[0] - 1.0).abs() < 1e-8 && (res.z[1] - 1.0).abs() < 1e-8,
            "{res:?}"
        );
        assert!(res.cost < 1e-20);
    }

    /// Exponential decay fit with a known answer: y = 3 exp(-0.7 t).
    struct Decay(Vec<(f64, f64)>);
    impl Problem for Decay {
        fn n_params(&self) -> usize {
            2
        }
        fn n_residuals(&self) -> usize {
            self.0.len()
        }
        fn evaluate(&self, z: &[f64], r: &mut [f64], mut jac: Option<&mut [f64]>) {
            for (k, (t, y)) in self.0.iter().enumerate() {
                let e = (-z[1] * t).exp();
                r[k] = z[0] * e - y;
                if let Some(j) = jac.as_deref_mut() {
                    j[2 * k] = e;
                    j[2 * k + 1] = -z[0] * t * e;
                }
            }
        }
    }

    #[test]
    fn recovers_exact_decay_parameters() {
        let data = (0..20).map(|i| {
            let t = i as f64 * 0.25;
            (t, 3.0 * (-0.7 * t).exp())
        });
        let res = solve(&Decay(data.collect()), &[1.0, 0.1], &LmOptions::default());
        assert!(
            (res.z[0] - 3.0).abs() < 1e-9 && (res.z[1] - 0.7).abs() < 1e-9,
            "{res:?}"
        );
    }
}
