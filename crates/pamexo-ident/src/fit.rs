//! Seeded multi-start fitting of a force law to a force map, and the statistics of the fit.

use crate::data::ForceMap;
use crate::laws::Law;
use crate::linalg::{spd_inverse, symmetric_eigenvalues};
use crate::lm::{self, LmOptions, Problem, Termination};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

/// From this many points on, the starts run on every core.
const PARALLEL_POINTS: usize = 5_000;

/// Condition number of the scaled normal matrix above which a fit is reported ill-conditioned.
pub const ILL_CONDITIONED: f64 = 1e10;

/// Options of a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Number of starts (the paper: 10).
    pub starts: usize,
    /// Seed of the start generator.
    pub seed: u64,
    /// Solver tolerances (the paper: 1e-12).
    pub lm: LmOptions,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            starts: 10,
            seed: 1,
            lm: LmOptions::default(),
        }
    }
}

/// A law that cannot be fitted to a map.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitError {
    /// The map cannot determine some parameters.
    #[error("{law}: not identifiable from this map: {reason}")]
    NotIdentifiable {
        /// Law name.
        law: &'static str,
        /// Which parameters and why.
        reason: String,
    },
    /// The law needs the nominal length.
    #[error("{law}: needs the muscle's nominal length: add `# nominal_length_m = ...` to the data or pass --nominal-length-m")]
    NeedsLength {
        /// Law name.
        law: &'static str,
    },
    /// No start converged to a finite cost.
    #[error("{law}: no start converged to a finite cost")]
    Failed {
        /// Law name.
        law: &'static str,
    },
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Name.
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// Value.
    pub value: f64,
    /// Standard error from the Jacobian at the optimum (None when singular).
    pub standard_error: Option<f64>,
    /// 95 % confidence interval (Student t with n_active - p degrees of freedom).
    pub ci95: Option<(f64, f64)>,
}

/// The result of fitting one law.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    /// The law.
    pub law: Law,
    /// Nominal length used (m), if any.
    pub nominal_length: f64,
    /// Parameters with uncertainty.
    pub estimates: Vec<Estimate>,
    /// Correlation matrix of the estimates (row-major), when not singular.
    pub correlation: Option<Vec<f64>>,
    /// 0.5 · sum of squared residuals of the objective, N².
    pub cost: f64,
    /// Root-mean-square error of the clamped prediction, N.
    pub rmse: f64,
    /// Largest absolute error, N.
    pub max_error: f64,
    /// Pearson correlation of measured and predicted forces.
    pub r: f64,
    /// Coefficient of determination 1 - SSE/SST.
    pub r2: f64,
    /// Akaike information criterion n ln(SSE/n) + 2 p.
    pub aic: f64,
    /// Number of points.
    pub points: usize,
    /// Points that carry information at the optimum (non-zero Jacobian row).
    pub active_points: usize,
    /// Points with zero measured force.
    pub zero_force_points: usize,
    /// Zero-force points the fitted law also predicts slack (clamped at 0).
    pub zero_force_predicted_slack: usize,
    /// Starts run.
    pub starts: usize,
    /// Starts that reached the best cost (within 1e-6 relative).
    pub starts_at_best: usize,
    /// Condition number of the column-scaled JᵀJ at the optimum.
    pub condition_number: f64,
    /// Whether the condition number exceeds [`ILL_CONDITIONED`] or JᵀJ is singular.
    pub ill_conditioned: bool,
    /// LM iterations of the best start.
    pub iterations: usize,
    /// Residual evaluations over all starts.
    pub evaluations: usize,
    /// Why the best start stopped.
    pub termination: Termination,
    /// Parameters that ended on one of their physical bounds (their intervals are not reliable).
    pub at_bounds: Vec<&'static str>,
    /// Predicted (clamped) force at every point, N, in map order.
    pub predicted: Vec<f64>,
}

impl FitResult {
    /// Parameter values in order.
    pub fn values(&self) -> Vec<f64> {
        self.estimates.iter().map(|e| e.value).collect()
    }
}

/// The clamped least-squares problem of one law on one map.
///
/// Residual of point i: `law(theta) - F_i` where F_i > 0 (the muscle pulls there, so the clamp
/// is inactive at the truth and the law keeps its gradient), `max(law(theta), 0) - F_i` where
/// F_i = 0 (slack points count only when the law predicts a pull).
struct FitProblem<'a> {
    law: Law,
    l0: f64,
    points: &'a [(f64, f64, f64)],
}

/// Most parameters of any law (fixed-size scratch arrays, no allocation per evaluation).
const MAX_PARAMS: usize = 8;

impl FitProblem<'_> {
    fn theta(&self, z: &[f64]) -> [f64; MAX_PARAMS] {
        let mut t = [0.0; MAX_PARAMS];
        self.law.to_theta(z, self.l0, &mut t[..self.law.len()]);
        t
    }

    /// Whether point i contributes its gradient at theta, and the law's force there.
    fn active(&self, theta: &[f64], i: usize) -> (bool, f64) {
        let (eps, p, f) = self.points[i];
        let model = self.law.force(theta, self.l0, eps, p);
        (f > 0.0 || model > 0.0, model)
    }
}

impl Problem for FitProblem<'_> {
    fn n_params(&self) -> usize {
        self.law.len()
    }
    fn n_residuals(&self) -> usize {
        self.points.len()
    }
    fn evaluate(&self, z: &[f64], r: &mut [f64], mut jac: Option<&mut [f64]>) {
        let n = self.law.len();
        let theta = self.theta(z);
        let theta = &theta[..n];
        let mut d = [0.0; MAX_PARAMS];
        self.law.dtheta_dz(z, self.l0, &mut d[..n]);
        let mut g = [0.0; MAX_PARAMS];
        let law = self.law.compile(theta, self.l0);
        for (i, ri) in r.iter_mut().enumerate() {
            let (eps, p, f) = self.points[i];
            let model = law.force_and_gradient(eps, p, &mut g[..n]);
            let active = f > 0.0 || model > 0.0;
            *ri = if active { model } else { 0.0 } - f;
            if let Some(jac) = jac.as_deref_mut() {
                let row = &mut jac[i * n..(i + 1) * n];
                for j in 0..n {
                    row[j] = if active { g[j] * d[j] } else { 0.0 };
                }
            }
        }
    }
}

fn check_identifiable(map: &ForceMap, law: Law) -> Result<(), FitError> {
    let name = law.name();
    let pressures = map.pressure_levels();
    let contractions = map.contraction_levels();
    let pulling = map.points.iter().filter(|p| p.force > 0.0).count();
    let structural = match law {
        Law::Sarosi if pressures.len() < 2 => Err(FitError::NotIdentifiable {
            law: name,
            reason: format!(
                "a single pressure level ({} kPa): a and b multiply the same function exp(c eps), and e and f the same constant, so neither pair can be told apart; measure at two or more pressures",
                pressures[0] / 1e3
            ),
        }),
        Law::Sarosi if contractions.len() < 3 => Err(FitError::NotIdentifiable {
            law: name,
            reason: format!(
                "{} contraction level(s): c (the exponential's rate) and the linear terms d, e, f cannot be separated; measure at three or more contractions",
                contractions.len()
            ),
        }),
        Law::ChouHannaford | Law::TonduLopez if contractions.len() < law.len() => Err(FitError::NotIdentifiable {
            law: name,
            reason: format!(
                "{} contraction level(s): the force is linear in P, so its {} geometric parameters need at least {} contractions",
                contractions.len(),
                law.len(),
                law.len()
            ),
        }),
        _ => Ok(()),
    };
    structural?;
    if map.points.len() < law.len() || pulling < law.len() {
        return Err(FitError::NotIdentifiable {
            law: name,
            reason: format!(
                "{} points ({} with a non-zero force) for {} coefficients; at least {} non-zero points are needed",
                map.points.len(),
                pulling,
                law.len(),
                law.len()
            ),
        });
    }
    Ok(())
}

impl FitResult {
    /// The estimates whose 95 % interval leaves the law's physical range (its bounds, e.g. a
    /// negative radius), in words: such a parameter is not determined by the map even when the
    /// fit converged.
    pub fn intervals_outside_bounds(&self) -> Vec<String> {
        let Some(bounds) = self.law.bounds(self.nominal_length) else {
            return Vec::new();
        };
        self.estimates
            .iter()
            .zip(bounds)
            .filter_map(|(e, (lo, hi))| {
                let (a, b) = e.ci95?;
                (a < lo || b > hi).then(|| {
                    format!(
                        "{} 95 % interval [{a:.4}, {b:.4}] {} leaves its physical range [{lo}, {hi}]",
                        e.name, e.unit
                    )
                })
            })
            .collect()
    }
}

/// The start points (reported units) that [`fit`] uses for `law` on `map`: drawn from a
/// ChaCha8 generator seeded by `options.seed` and the law, so they are the same on every machine.
pub fn start_points(map: &ForceMap, law: Law, options: &FitOptions) -> Vec<Vec<f64>> {
    let l0 = map.nominal_length.unwrap_or(1.0);
    let points: Vec<(f64, f64, f64)> = map
        .points
        .iter()
        .map(|p| (p.contraction, p.pressure, p.force))
        .collect();
    let mut rng =
        ChaCha8Rng::seed_from_u64(options.seed ^ (law as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    (0..options.starts.max(1))
        .map(|_| law.start(&points, l0, &mut rng))
        .collect()
}

/// Fits `law` to `map`.
pub fn fit(map: &ForceMap, law: Law, options: &FitOptions) -> Result<FitResult, FitError> {
    let l0 = match (law.needs_length(), map.nominal_length) {
        (true, None) => return Err(FitError::NeedsLength { law: law.name() }),
        (_, Some(l)) => l,
        (false, None) => 1.0,
    };
    check_identifiable(map, law)?;
    let points: Vec<(f64, f64, f64)> = map
        .points
        .iter()
        .map(|p| (p.contraction, p.pressure, p.force))
        .collect();
    let problem = FitProblem {
        law,
        l0,
        points: &points,
    };
    let n = law.len();
    let run = |theta0: &Vec<f64>| {
        let mut z0 = vec![0.0; n];
        law.to_z(theta0, l0, &mut z0);
        lm::solve(&problem, &z0, &options.lm)
    };
    let starts = start_points(map, law, options);
    // the starts are independent: on every core for a large map (the order, and so the result,
    // is the same either way); a small map's starts take less than the threads' hand-over
    let solved: Vec<_> = if points.len() >= PARALLEL_POINTS {
        use rayon::prelude::*;
        starts.par_iter().map(run).collect()
    } else {
        starts.iter().map(run).collect()
    };
    let runs: Vec<_> = solved
        .into_iter()
        .filter(|res| res.cost.is_finite() && res.z.iter().all(|v| v.is_finite()))
        .collect();
    let best_i = (0..runs.len())
        .min_by(|&a, &b| runs[a].cost.total_cmp(&runs[b].cost))
        .ok_or(FitError::Failed { law: law.name() })?;
    let best = &runs[best_i];
    let evaluations = runs.iter().map(|r| r.evaluations).sum();
    let starts_at_best = runs
        .iter()
        .filter(|r| r.cost <= best.cost * (1.0 + 1e-6) + 1e-12)
        .count();
    let theta = problem.theta(&best.z);
    let theta = &theta[..n];
    let mut result = statistics(
        map,
        law,
        l0,
        &problem,
        theta,
        best,
        options.starts.max(1),
        starts_at_best,
    );
    result.evaluations = evaluations;
    Ok(result)
}

/// The normal matrix JᵀJ of the active points (reported units), the predictions (clamped at
/// zero), how many points are active, and how many zero-force points the model predicts slack.
fn normal_matrix(
    law: Law,
    l0: f64,
    problem: &FitProblem,
    theta: &[f64],
) -> (Vec<f64>, Vec<f64>, usize, usize) {
    let n = law.len();
    let mut jtj = vec![0.0; n * n];
    let mut g = vec![0.0; n];
    let mut active_points = 0usize;
    let mut predicted = Vec::with_capacity(problem.points.len());
    let mut slack_zero = 0;
    for (i, &(eps, p, f)) in problem.points.iter().enumerate() {
        let (active, model) = problem.active(theta, i);
        predicted.push(model.max(0.0));
        if f == 0.0 && model <= 0.0 {
            slack_zero += 1;
        }
        if active {
            active_points += 1;
            law.gradient(theta, l0, eps, p, &mut g);
            for a in 0..n {
                for b in 0..n {
                    jtj[a * n + b] += g[a] * g[b];
                }
            }
        }
    }
    (jtj, predicted, active_points, slack_zero)
}

/// Goodness of fit of `predicted` against `forces` with `n` parameters.
struct Goodness {
    sse: f64,
    sst: f64,
    r: f64,
    max_error: f64,
    rmse: f64,
    aic: f64,
}

fn goodness(predicted: &[f64], forces: &[f64], n: usize) -> Goodness {
    let m = forces.len();
    let sse: f64 = predicted
        .iter()
        .zip(forces)
        .map(|(a, b)| (a - b) * (a - b))
        .sum();
    let mean = forces.iter().sum::<f64>() / m as f64;
    let sst: f64 = forces.iter().map(|f| (f - mean) * (f - mean)).sum();
    let pmean = predicted.iter().sum::<f64>() / m as f64;
    let cov_fp: f64 = predicted
        .iter()
        .zip(forces)
        .map(|(a, b)| (a - pmean) * (b - mean))
        .sum();
    let var_p: f64 = predicted.iter().map(|a| (a - pmean) * (a - pmean)).sum();
    let max_error = predicted
        .iter()
        .zip(forces)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    Goodness {
        sse,
        sst,
        r: cov_fp / (var_p * sst).sqrt(),
        max_error,
        rmse: (sse / m as f64).sqrt(),
        aic: m as f64 * (sse / m as f64).max(1e-300).ln() + 2.0 * n as f64,
    }
}

/// Condition number of the column-scaled normal matrix (infinite when singular).
fn scaled_condition(jtj: &[f64], n: usize) -> f64 {
    let diag: Vec<f64> = (0..n).map(|i| jtj[i * n + i]).collect();
    let mut scaled = vec![0.0; n * n];
    for a in 0..n {
        for b in 0..n {
            scaled[a * n + b] = jtj[a * n + b] / (diag[a] * diag[b]).sqrt().max(1e-300);
        }
    }
    let eig = symmetric_eigenvalues(&scaled, n);
    if eig[0] > 0.0 {
        eig[n - 1] / eig[0]
    } else {
        f64::INFINITY
    }
}

/// Each parameter's estimate with its standard error and 95 % interval (Student's t on
/// `dof` degrees of freedom, variance `sse / dof`), and the correlation matrix, from the
/// inverse normal matrix when it exists.
fn estimates(
    law: Law,
    theta: &[f64],
    inverse: Option<Vec<f64>>,
    dof: usize,
    sse: f64,
) -> (Vec<Estimate>, Option<Vec<f64>>) {
    let n = law.len();
    let sigma2 = if dof > 0 { sse / dof as f64 } else { f64::NAN };
    let t = if dof > 0 {
        student_t_975(dof as f64)
    } else {
        f64::NAN
    };
    let estimates = law
        .params()
        .iter()
        .enumerate()
        .map(|(i, (name, unit))| {
            let se = inverse
                .as_ref()
                .map(|inv| (sigma2 * inv[i * n + i]).sqrt())
                .filter(|s| s.is_finite());
            Estimate {
                name,
                unit,
                value: theta[i],
                standard_error: se,
                ci95: se.map(|s| (theta[i] - t * s, theta[i] + t * s)),
            }
        })
        .collect();
    let correlation = inverse.map(|inv| {
        let mut c = vec![0.0; n * n];
        for a in 0..n {
            for b in 0..n {
                c[a * n + b] = inv[a * n + b] / (inv[a * n + a] * inv[b * n + b]).sqrt();
            }
        }
        c
    });
    (estimates, correlation)
}

#[allow(clippy::too_many_arguments)]
fn statistics(
    map: &ForceMap,
    law: Law,
    l0: f64,
    problem: &FitProblem,
    theta: &[f64],
    best: &lm::LmResult,
    starts: usize,
    starts_at_best: usize,
) -> FitResult {
    let n = law.len();
    let (jtj, predicted, active_points, slack_zero) = normal_matrix(law, l0, problem, theta);
    let forces: Vec<f64> = problem.points.iter().map(|q| q.2).collect();
    let fit = goodness(&predicted, &forces, n);
    let condition_number = scaled_condition(&jtj, n);
    let dof = active_points.saturating_sub(n);
    let inverse = spd_inverse(&jtj, n).filter(|_| dof > 0 && condition_number.is_finite());
    let (estimates, correlation) = estimates(law, theta, inverse, dof, fit.sse);
    FitResult {
        law,
        nominal_length: l0,
        estimates,
        ill_conditioned: correlation.is_none() || condition_number > ILL_CONDITIONED,
        correlation,
        cost: best.cost,
        rmse: fit.rmse,
        max_error: fit.max_error,
        r: fit.r,
        r2: 1.0 - fit.sse / fit.sst,
        aic: fit.aic,
        points: problem.points.len(),
        active_points,
        zero_force_points: map.zero_force_points(),
        zero_force_predicted_slack: slack_zero,
        starts,
        starts_at_best,
        condition_number,
        iterations: best.iterations,
        evaluations: best.evaluations,
        termination: best.termination,
        at_bounds: law.at_bounds(theta, l0),
        predicted,
    }
}

/// Standard normal quantile (Acklam's rational approximation, relative error < 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239e0,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838e0,
        -2.549732539343734e0,
        4.374664141464968e0,
        2.938163982698783e0,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996e0,
        3.754408661907416e0,
    ];
    let pl = 0.02425;
    if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -normal_quantile(1.0 - p)
    }
}

/// The 97.5 % quantile of Student's t with `nu` degrees of freedom (two-sided 95 %), by the
/// Cornish-Fisher expansion in 1/nu (Abramowitz and Stegun 26.7.5) above 20 degrees of freedom,
/// tabulated values (to 6 decimals) up to 20.
pub fn student_t_975(nu: f64) -> f64 {
    const SMALL: [f64; 20] = [
        12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912, 2.364624, 2.306004, 2.262157,
        2.228139, 2.200985, 2.178813, 2.160369, 2.144787, 2.131450, 2.119905, 2.109816, 2.100922,
        2.093024, 2.085963,
    ];
    if nu < 20.5 {
        return SMALL[(nu.round().max(1.0) as usize) - 1];
    }
    let z = normal_quantile(0.975);
    let z2 = z * z;
    let g1 = (z2 + 1.0) * z / 4.0;
    let g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
    let g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
    let g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
    z + g1 / nu + g2 / (nu * nu) + g3 / nu.powi(3) + g4 / nu.powi(4)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_tables() {
        assert!((normal_quantile(0.975) - 1.959963985).abs() < 1e-8);
        // t tables: nu = 5: 2.570582, 21: 2.079614, 25: 2.059539, 30: 2.042272, 100: 1.983972
        for (nu, t) in [
            (5.0, 2.570582),
            (21.0, 2.079614),
            (25.0, 2.059539),
            (30.0, 2.042272),
            (100.0, 1.983972),
        ] {
            assert!(
                (student_t_975(nu) - t).abs() < 2e-5,
                "nu = {nu}: {}",
                student_t_975(nu)
            );
        }
    }
}
