//! Calibration of scenario keys against the paper's rows (a global search) or a recorded trace
//! (a local fit).
//!
//! - Parameters are scenario keys (dotted paths, set through [`pamexo_scenario::keys`]) with
//!   physical bounds; the default box and the generic start are one table ([`DEFAULT_BOX`]),
//!   documented in docs/reproduction.md.
//! - Objective: every row's scaled residual r (|r| <= 1 is within tolerance) enters as a steep
//!   hinge on |r| - 0.95 under a bounded loss (a smooth count of the misses) and as a small
//!   bounded multiple of r; the trend criteria enter as hinges on their margins. Candidates are
//!   ranked by rows within, then trends, then the objective ([`Score`]).
//! - Global search ([`calibrate_paper`]): a seeded Latin hypercube plus the generic start seeds a
//!   differential evolution; the best candidates get grids over the experiment knobs and a
//!   Levenberg-Marquardt polish (`pamexo_ident::lm`) on logistic-transformed parameters, whose
//!   forward-difference columns re-run only the experiment groups a key moves. Everything runs
//!   on all cores, and the result is the same whatever the thread count (each task is
//!   deterministic and the best is chosen by a total order).

use crate::candidate::residuals_of;
pub use crate::candidate::{paper_residuals, Candidate, Parameter, Score, TargetResidual};
use crate::experiments::{affected_groups, Measurements, Setup, TORQUE_LIMIT_N_M};
use crate::outcome::Outcome;
use crate::paper::PaperResults;
use crate::rows::{self, TIE_BAR};
use pamexo_ident::linalg::{spd_inverse, symmetric_eigenvalues};
use pamexo_ident::lm::{self, LmOptions, Problem};
use pamexo_scenario::spec::ScenarioSpec;
use pamexo_scenario::{compile, keys};
use pamexo_sim::simulate;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::Mutex;

mod knobs;
mod objective;
mod stats;
mod trace;

use knobs::*;
pub use objective::PaperObjective;
use stats::*;
pub use trace::{calibrate_trace, column_scale, trace_residuals, RecordedTrace};

/// The default box for calibrating the wrist against the paper and its generic start
/// (docs/reproduction.md): (key, lower bound, upper bound, start). The box holds every free
/// parameter of the physical set and the knobs of each experiment, each within a physical range;
/// the start is a DMSP-10-250-like muscle as measured, mid-range damping, the inertia estimate,
/// openings of 0.4 mm² (mode 1) and 2 mm² (mode 2) and a 1 s hold. Nothing in it is tuned to the
/// paper.
pub const DEFAULT_BOX: &[(&str, f64, f64, f64)] = &[
    // the muscle: strength (an unknown of the device), geometry
    ("muscle.force_scale", 0.1, 1.5, 1.0),
    ("muscle.rest_length_m", 0.10, 0.30, 0.25),
    ("muscle.rest_braid_angle_deg", 15.0, 30.0, 20.0),
    ("muscle.rest_diameter_mm", 8.0, 12.0, 10.0),
    ("muscle.mount_contraction_percent", 0.0, 15.0, 10.0),
    ("muscle.dead_volume_ml", 0.0, 20.0, 5.0),
    // the joints
    ("joints.fe.bearing_damping_n_m_s_per_rad", 0.01, 5.0, 0.5),
    ("joints.ru.bearing_damping_n_m_s_per_rad", 0.01, 5.0, 0.5),
    ("joints.fe.inertia_kg_m2", 1.5e-3, 6.0e-3, 3.0e-3),
    ("joints.ru.inertia_kg_m2", 1.5e-3, 6.0e-3, 3.0e-3),
    // the mode-1 openings
    ("valves.charge_effective_area_mm2", 0.02, 2.0, 0.4),
    ("valves.discharge_effective_area_mm2", 0.02, 2.0, 0.4),
    // knobs of each experiment
    ("schedule.hold_time_s", 0.5, 3.0, 1.0),
    (
        "reproduction.mode2_0p5hz.charge_effective_area_mm2",
        0.05,
        20.0,
        2.0,
    ),
    (
        "reproduction.mode2_0p5hz.discharge_effective_area_mm2",
        0.05,
        20.0,
        2.0,
    ),
    (
        "reproduction.mode2_5hz.charge_effective_area_mm2",
        0.05,
        20.0,
        2.0,
    ),
    (
        "reproduction.mode2_5hz.discharge_effective_area_mm2",
        0.05,
        20.0,
        2.0,
    ),
    (
        "reproduction.mode2_15hz.charge_effective_area_mm2",
        0.05,
        20.0,
        2.0,
    ),
    (
        "reproduction.mode2_15hz.discharge_effective_area_mm2",
        0.05,
        20.0,
        2.0,
    ),
];

/// The parameters of [`DEFAULT_BOX`].
pub fn default_parameters() -> Vec<Parameter> {
    DEFAULT_BOX
        .iter()
        .map(|&(key, lo, hi, _)| Parameter {
            key: key.into(),
            lo,
            hi,
        })
        .collect()
}

/// The generic start of [`DEFAULT_BOX`]: (key, value).
pub fn generic_start() -> Vec<(&'static str, f64)> {
    DEFAULT_BOX.iter().map(|&(key, _, _, v)| (key, v)).collect()
}

/// `spec` with every parameter set to its value (one typed update).
pub fn apply(
    spec: &ScenarioSpec,
    params: &[Parameter],
    values: &[f64],
) -> Result<ScenarioSpec, String> {
    let pairs: Vec<(&str, f64)> = params
        .iter()
        .map(|p| p.key.as_str())
        .zip(values.iter().copied())
        .collect();
    keys::set_many_f64(spec, &pairs)
}

/// The values of the parameters in `spec`.
pub fn current(spec: &ScenarioSpec, params: &[Parameter]) -> Result<Vec<f64>, String> {
    params.iter().map(|p| p.check(spec)).collect()
}

/// Settings of the global search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalOptions {
    /// Latin-hypercube samples of the box (the generic start is added to them): the first
    /// population of the differential evolution.
    pub samples: usize,
    /// Generations of differential evolution (DE/rand/1/bin).
    pub generations: usize,
    /// How many of the evolution's best are polished (knob grids, LM, knob grids again). The
    /// default 2 keeps one start per core on two cores; on the paper, the 6 further starts of a
    /// polish of 8 doubled the time and none of them beat the best of the first 2.
    pub polish: usize,
    /// LM iteration budget per polished start.
    pub max_iterations: usize,
    /// Seed of the sampling.
    pub seed: u64,
    /// Relative tolerance of the simulations during the search.
    pub rtol: f64,
}

impl Default for GlobalOptions {
    fn default() -> Self {
        GlobalOptions {
            samples: 60,
            generations: 60,
            polish: 2,
            max_iterations: 10,
            seed: 1,
            rtol: 1e-8,
        }
    }
}

/// What the search reports while it runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Phase: "sampling", "evolving" or "polishing".
    pub phase: &'static str,
    /// Evaluations (full experiment sets) done so far in this phase.
    pub done: usize,
    /// Of how many (for the polish, an upper bound).
    pub total: usize,
    /// The best score so far.
    pub best: Option<Score>,
}

/// `samples` points of a Latin hypercube in the box, seeded: each parameter's range is cut
/// into `samples` equal strata, one point per stratum, strata shuffled per parameter.
pub fn latin_hypercube(params: &[Parameter], samples: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut columns: Vec<Vec<f64>> = Vec::new();
    for p in params {
        let mut strata: Vec<usize> = (0..samples).collect();
        for i in (1..samples).rev() {
            strata.swap(i, rng.gen_range(0..=i));
        }
        columns.push(
            strata
                .iter()
                .map(|&s| {
                    let u = (s as f64 + rng.gen::<f64>()) / samples as f64;
                    p.lo + u * (p.hi - p.lo)
                })
                .collect(),
        );
    }
    (0..samples)
        .map(|i| columns.iter().map(|c| c[i]).collect())
        .collect()
}

/// The result of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Parameters with their start, value and uncertainty.
    pub estimates: Vec<Estimate>,
    /// Correlation matrix (row-major), when not singular.
    pub correlation: Option<Vec<f64>>,
    /// Condition number of the column-scaled JᵀJ at the optimum.
    pub condition_number: f64,
    /// Residuals at the optimum.
    pub residuals: Vec<TargetResidual>,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Cost at the optimum.
    pub cost: f64,
    /// Score at the optimum (paper targets).
    pub score: Option<Score>,
    /// LM iterations of the best start.
    pub iterations: usize,
    /// Full evaluations in all.
    pub evaluations: usize,
    /// The calibrated spec (the caller's solver settings).
    pub spec: ScenarioSpec,
    /// Every polished start: its sample score and its final score.
    pub starts: Vec<(Score, Score)>,
    /// The candidates the search kept: every sampled and evolved set and the polished results
    /// (not the knob-grid points and LM steps in between).
    pub history: Vec<Candidate>,
    /// What the search shows about the rows the best set misses (paper targets).
    pub summary: Option<crate::evidence::SearchSummary>,
}

/// A calibrated parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The parameter.
    pub parameter: Parameter,
    /// Starting value (the generic start).
    pub initial: f64,
    /// Calibrated value.
    pub value: f64,
    /// Standard error from the Jacobian of the objective, when it allows one.
    pub standard_error: Option<f64>,
    /// Whether the value sits on a bound (within 0.1 % of the range).
    pub at_bound: bool,
}

/// The same spec with the solver's rtol set to `rtol`.
fn with_rtol(spec: &ScenarioSpec, rtol: f64) -> ScenarioSpec {
    let mut s = spec.clone();
    s.solver.rtol = rtol;
    s
}

/// Global calibration of `params` of the reproduction spec `base` against `paper`: a Latin
/// hypercube plus the generic start (the values in `base`), the best `polish` of them
/// polished by LM; the best result by [`Score`].
pub fn calibrate_paper(
    base: &ScenarioSpec,
    params: &[Parameter],
    paper: &PaperResults,
    options: &GlobalOptions,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Result<Calibration, String> {
    check_box(base, params)?;
    let initial = current(base, params)?;
    let tight = with_rtol(base, options.rtol);
    let objective = PaperObjective::new(&tight, params, paper);
    let mut samples = vec![initial.clone()];
    samples.extend(latin_hypercube(params, options.samples, options.seed));
    let done = Mutex::new((0usize, None::<Score>));
    let report = |phase, total, s: Option<Score>| {
        let mut d = done.lock().expect("not poisoned");
        d.0 += 1;
        if let Some(s) = s {
            if d.1.is_none_or(|b| s.better_than(&b)) {
                d.1 = Some(s);
            }
        }
        progress(&Progress {
            phase,
            done: d.0,
            total,
            best: d.1,
        });
    };
    let n_samples = samples.len();
    let mut population: Vec<Candidate> = samples
        .par_iter()
        .map(|v| {
            let c = objective.evaluate(v);
            report("sampling", n_samples, Some(c.score));
            c
        })
        .collect();
    let first_score = population[0].score;
    *done.lock().expect("not poisoned") = (0, None);
    let n_evolve = options.generations * population.len();
    let mut history = population.clone();
    evolve(
        &objective,
        &mut population,
        options,
        &|s| report("evolving", n_evolve, s),
        &mut history,
    );
    // the polish starts: the best of the evolved population by the evolution's own ranking
    // (count alone); the polish steps and the final choice put the 4 N m limit first
    let mut scored: Vec<(usize, Candidate)> = population.into_iter().enumerate().collect();
    scored.sort_by(|a, b| explore_rank(&a.1.score, &b.1.score).then(a.0.cmp(&b.0)));
    let lm_options = LmOptions {
        ftol: 1e-6,
        xtol: 1e-6,
        gtol: 1e-8,
        max_iterations: options.max_iterations,
    };
    *done.lock().expect("not poisoned") = (0, None);
    let n_polish = options.polish.min(scored.len()).max(1);
    // the LM steps, two grid passes of three 9 x 9 grids and the hold, two compass polishes of
    // five axes (an estimate: a compass search stops when its step is small enough)
    let budget = n_polish
        * ((options.max_iterations + 1) * (params.len() + 2)
            + 8 * KNOB_GRID * KNOB_GRID
            + 2 * 5 * 4 * (KNOB_HALVINGS + 4));
    let polished: Vec<(Score, Candidate, usize, usize)> = scored[..n_polish]
        .par_iter()
        .map(|(_, start)| {
            let counting = |s| report("polishing", budget, s);
            polish_start(&objective, start, &lm_options, &counting)
        })
        .collect();
    if let Some(e) = objective.error.lock().expect("not poisoned").clone() {
        if polished.iter().all(|p| !p.1.score.cost.is_finite()) {
            return Err(e);
        }
    }
    let best = polished
        .iter()
        .enumerate()
        .min_by(|a, b| rank(&a.1 .1.score, &b.1 .1.score).then(a.0.cmp(&b.0)))
        .map(|(_, p)| p.clone())
        .expect("at least one start is polished");
    let evaluations = n_samples + n_evolve + polished.iter().map(|p| p.3).sum::<usize>();
    let m = objective.measure(&best.1.values)?;
    let residuals = paper_residuals(paper, &m);
    let stats = statistics(&objective, &best.1.values, best.1.score.cost);
    let history: Vec<Candidate> = history
        .into_iter()
        .chain(polished.iter().map(|p| p.1.clone()))
        .collect();
    let summary = crate::evidence::summarize(paper, &history, &best.1);
    Ok(Calibration {
        estimates: estimates(params, &initial, &best.1.values, stats.0.as_deref()),
        correlation: stats.1,
        condition_number: stats.2,
        residuals,
        initial_cost: first_score.cost,
        cost: best.1.score.cost,
        score: Some(best.1.score),
        iterations: best.2,
        evaluations,
        spec: apply(base, params, &best.1.values)?,
        starts: polished.iter().map(|p| (p.0, p.1.score)).collect(),
        history,
        summary: Some(summary),
    })
}

/// The better of two candidates by [`Score`] (`a` when neither is).
fn better(a: Candidate, b: Candidate) -> Candidate {
    if b.score.better_than(&a.score) {
        b
    } else {
        a
    }
}

/// One polished start: the experiment knobs on grids and polished (each moves only its own
/// experiments), then LM on everything under the bounded (count-like) loss, then the knobs
/// again for the moved physical set; each pass kept only when it scores better. Returns the
/// start's score, the result, the LM iterations and the evaluations.
fn polish_start(
    objective: &PaperObjective,
    start: &Candidate,
    lm_options: &LmOptions,
    counting: &(dyn Fn(Option<Score>) + Sync),
) -> (Score, Candidate, usize, usize) {
    let (knobs, evaluations_1) =
        tune_knobs(objective, &start.values, counting).unwrap_or((start.values.clone(), 0));
    let from = better(start.clone(), objective.evaluate(&knobs));
    let counted = CountingProblem {
        inner: objective,
        report: counting,
    };
    let res = lm::solve(&counted, &objective.zeta(&from.values), lm_options);
    // LM minimises the cost; keep the earlier point when it scored better by count
    let best = better(from, objective.evaluate(&objective.theta(&res.z)));
    let (knobs, evaluations_3) =
        tune_knobs(objective, &best.values, counting).unwrap_or((best.values.clone(), 0));
    let best = better(best, objective.evaluate(&knobs));
    (
        start.score,
        best,
        res.iterations,
        res.evaluations + evaluations_1 + evaluations_3,
    )
}

/// Differential evolution (DE/rand/1/bin, F = 0.6, CR = 0.9) in the box's unit cube: each
/// generation draws every trial from the seeded generator first (in order), evaluates them in
/// parallel and keeps a trial when it scores better than its parent, so the result does not
/// depend on the thread count.
fn evolve(
    objective: &PaperObjective,
    population: &mut [Candidate],
    options: &GlobalOptions,
    report: &(dyn Fn(Option<Score>) + Sync),
    history: &mut Vec<Candidate>,
) {
    const F: f64 = 0.6;
    const CR: f64 = 0.9;
    let np = population.len();
    if np < 4 {
        return;
    }
    let params = objective.params;
    let n = params.len();
    let unit = |v: &[f64]| -> Vec<f64> {
        params
            .iter()
            .zip(v)
            .map(|(p, x)| (x - p.lo) / (p.hi - p.lo))
            .collect()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0xD1FF_E5E5);
    for _ in 0..options.generations {
        let trials: Vec<Vec<f64>> = (0..np)
            .map(|i| {
                let pick = |rng: &mut ChaCha8Rng, not: &[usize]| loop {
                    let k = rng.gen_range(0..np);
                    if !not.contains(&k) {
                        return k;
                    }
                };
                let a = pick(&mut rng, &[i]);
                let b = pick(&mut rng, &[i, a]);
                let c = pick(&mut rng, &[i, a, b]);
                let (x, ua, ub, uc) = (
                    unit(&population[i].values),
                    unit(&population[a].values),
                    unit(&population[b].values),
                    unit(&population[c].values),
                );
                let forced = rng.gen_range(0..n);
                (0..n)
                    .map(|j| {
                        let cross = j == forced || rng.gen::<f64>() < CR;
                        let mut u = if cross {
                            ua[j] + F * (ub[j] - uc[j])
                        } else {
                            x[j]
                        };
                        // bounce back inside the box, between the parent and the bound
                        if u < 0.0 {
                            u = 0.5 * x[j];
                        } else if u > 1.0 {
                            u = 0.5 * (1.0 + x[j]);
                        }
                        params[j].lo + u * (params[j].hi - params[j].lo)
                    })
                    .collect()
            })
            .collect();
        let scored: Vec<Candidate> = trials
            .par_iter()
            .map(|t| {
                let c = objective.evaluate(t);
                report(Some(c.score));
                c
            })
            .collect();
        for (parent, trial) in population.iter_mut().zip(scored) {
            history.push(trial.clone());
            if trial.score.explores_better(&parent.score) {
                *parent = trial;
            }
        }
    }
}

/// Ascending order by the evolution's ranking ([`Score::explores_better`]).
fn explore_rank(a: &Score, b: &Score) -> std::cmp::Ordering {
    order_by(a, b, Score::explores_better)
}

/// Ascending order: the better score first.
fn rank(a: &Score, b: &Score) -> std::cmp::Ordering {
    order_by(a, b, Score::better_than)
}

/// The order of `better`: Less when `a` is better, Greater when `b` is, else Equal.
fn order_by(a: &Score, b: &Score, better: fn(&Score, &Score) -> bool) -> std::cmp::Ordering {
    if better(a, b) {
        std::cmp::Ordering::Less
    } else if better(b, a) {
        std::cmp::Ordering::Greater
    } else {
        std::cmp::Ordering::Equal
    }
}

/// Checks a parameter box against a spec: finite bounds with lo < hi, no key twice, every key
/// a number of the scenario, and its start inside the box.
pub fn check_box(spec: &ScenarioSpec, params: &[Parameter]) -> Result<(), String> {
    if params.is_empty() {
        return Err("no parameters to calibrate".into());
    }
    for (i, p) in params.iter().enumerate() {
        if !(p.lo.is_finite() && p.hi.is_finite() && p.lo < p.hi) {
            return Err(format!(
                "{}: the bounds [{}, {}] must be finite with lo < hi",
                p.key, p.lo, p.hi
            ));
        }
        if params[..i].iter().any(|q| q.key == p.key) {
            return Err(format!("{}: given twice", p.key));
        }
        let v = p.check(spec)?;
        if !(p.lo <= v && v <= p.hi) {
            return Err(format!(
                "{}: its start {v} (in the scenario) lies outside the bounds [{}, {}]",
                p.key, p.lo, p.hi
            ));
        }
    }
    Ok(())
}

/// The logistic map between a problem's parameters and its unknowns.
trait ParamMap {
    fn to_z(&self, values: &[f64]) -> Vec<f64>;
    fn dtheta_dz(&self, z: &[f64], a: usize) -> f64;
}
