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

/// Margins of the trend criteria as scaled residuals (<= 0: the criterion holds there).
fn trend_margins(m: &Measurements) -> Vec<f64> {
    let mut out = Vec::new();
    for r in &m.mode1 {
        let (f, u) = (&r.fe, &r.ru);
        let d = f.p0 - f.active_end_discharge;
        let c = f.active_end_charge - f.active_end_discharge;
        // Fig. 19: d >= c - tie at 1.5 s, d > c + tie otherwise
        out.push(if rows::fig19_is_tie(r.ta) {
            (c - TIE_BAR - d) / TIE_BAR
        } else {
            (c + TIE_BAR - d) / TIE_BAR
        });
        // Fig. 18: radial/ulnar pressures within 0.15 bar of flexion/extension ones
        for (a, b) in [
            (f.active_end_discharge, u.active_end_discharge),
            (f.active_end_charge, u.active_end_charge),
            (f.blocked_end_discharge, u.blocked_end_discharge),
            (f.blocked_end_charge, u.blocked_end_charge),
        ] {
            out.push((a - b).abs() / TIE_BAR - 1.0);
        }
    }
    // Sect. 7.4: the largest mode-2 torque in 2.7-3.3 N m, and no experiment above 4 N m
    out.push((rows::mode2_max_torque(m) - 3.0).abs() / 0.3 - 1.0);
    out
}

/// Weight of the 4 N·m limit's hinge in the objective: a set over the limit costs up to this
/// many misses, so the polish pulls a strong set under it.
const TORQUE_WEIGHT: f64 = 3.0;

/// Weight of the plain residual beside its hinge.
const PLAIN_WEIGHT: f64 = 0.1;
/// Smoothing of the hinge (in units of the tolerance).
const HINGE_SMOOTHING: f64 = 0.05;
/// Steepness of the hinge: a row 0.3 outside its band costs half a miss.
const HINGE_SCALE: f64 = 3.0;
/// Where the hinge starts, a little inside the band (|r| = 0.95), so that the optimum does not
/// sit on the edge.
const HINGE_START: f64 = 0.95;
/// Residual used for a value pamexo could not compute.
const MISSING: f64 = 10.0;

/// Smooth max(x, 0).
fn hinge(x: f64) -> f64 {
    0.5 * (x + (x * x + HINGE_SMOOTHING * HINGE_SMOOTHING).sqrt())
}

/// The bounded loss in least-squares form, v² = x² / (1 + x²): about x² near 0 and tending to
/// 1 far out, so a row far outside its band costs about one "miss" and cannot drag the rest
/// (the sum over the hinges is a smooth count of the misses).
fn bounded(x: f64) -> f64 {
    x / (1.0 + x * x).sqrt()
}

/// The least-squares vector of the objective: per row the bounded hinge on |r| - 0.95 and a
/// bounded plain term (at most 0.1, so the count comes first); per trend margin a bounded
/// hinge.
fn objective_vector(rows: &[TargetResidual], margins: &[f64], torque: f64, out: &mut Vec<f64>) {
    out.clear();
    for t in rows {
        let r = if t.weighted.is_finite() {
            t.weighted
        } else {
            MISSING
        };
        out.push(bounded(HINGE_SCALE * hinge(r.abs() - HINGE_START)));
        out.push(PLAIN_WEIGHT * bounded(r / 3.0));
    }
    for &g in margins {
        out.push(bounded(
            HINGE_SCALE * hinge(if g.is_finite() { g + 0.05 } else { MISSING }),
        ));
    }
    let over = (torque - TORQUE_LIMIT_N_M) / 0.3;
    out.push(
        TORQUE_WEIGHT
            * bounded(
                HINGE_SCALE
                    * hinge(if over.is_finite() {
                        over + 0.05
                    } else {
                        MISSING
                    }),
            ),
    );
}

/// Evaluates the paper objective at parameter values.
pub struct PaperObjective<'a> {
    base: &'a ScenarioSpec,
    params: &'a [Parameter],
    paper: &'a PaperResults,
    error: Mutex<Option<String>>,
    groups: Vec<Vec<crate::experiments::Group>>,
}

impl<'a> PaperObjective<'a> {
    /// The objective of `params` on `base` (a reproduction spec) against `paper`.
    pub fn new(base: &'a ScenarioSpec, params: &'a [Parameter], paper: &'a PaperResults) -> Self {
        PaperObjective {
            base,
            params,
            paper,
            error: Mutex::new(None),
            groups: params.iter().map(|p| affected_groups(&p.key)).collect(),
        }
    }

    fn setup(&self, values: &[f64]) -> Result<Setup, String> {
        let spec = apply(self.base, self.params, values)?;
        Ok(Setup::unchecked(spec))
    }

    /// Every experiment at `values`.
    pub fn measure(&self, values: &[f64]) -> Result<Measurements, String> {
        Measurements::run(&self.setup(values)?, false)
    }

    /// The score, the objective vector and the value rows' scaled residuals of a measurement.
    fn assess(&self, m: &Measurements, vector: &mut Vec<f64>) -> (Score, Vec<TargetResidual>) {
        let outcome = Outcome::rows(self.paper, m);
        let rows = residuals_of(self.paper, &outcome);
        objective_vector(&rows, &trend_margins(m), m.largest_torque(), vector);
        let score = Score {
            torque_held: m.holds_torque_limit(),
            within: rows.iter().filter(|r| r.weighted.abs() <= 1.0).count(),
            trends: outcome.trends.values().filter(|t| t.0).count(),
            cost: 0.5 * vector.iter().map(|v| v * v).sum::<f64>(),
        };
        (score, rows)
    }

    /// The score and objective vector of a measurement.
    pub fn score(&self, m: &Measurements, vector: &mut Vec<f64>) -> Score {
        self.assess(m, vector).0
    }

    /// The score at `values` (a failed simulation scores as nothing within).
    pub fn evaluate(&self, values: &[f64]) -> Candidate {
        let mut v = Vec::new();
        let (score, rows) = match self.measure(values) {
            Ok(m) => {
                let (score, rows) = self.assess(&m, &mut v);
                (score, rows.iter().map(|t| t.weighted).collect())
            }
            Err(e) => {
                self.error.lock().expect("not poisoned").get_or_insert(e);
                let failed = Score {
                    torque_held: false,
                    within: 0,
                    trends: 0,
                    cost: f64::INFINITY,
                };
                (failed, vec![f64::NAN; self.paper.value_count()])
            }
        };
        Candidate {
            values: values.to_vec(),
            score,
            rows,
        }
    }

    fn theta(&self, z: &[f64]) -> Vec<f64> {
        logistic(self.params, z)
    }

    fn zeta(&self, values: &[f64]) -> Vec<f64> {
        logit(self.params, values)
    }

    /// Length of the objective vector: two entries per value row, and the trend margins (per
    /// mode-1 timing one for Fig. 19 and four for Fig. 18, one for the mode-2 torque range, one
    /// for the 4 N·m limit).
    fn n_vector(&self) -> usize {
        2 * self.paper.value_count() + 5 * crate::experiments::TIMINGS.len() + 2
    }

    fn fill(&self, m: Result<Measurements, String>, r: &mut [f64]) -> Option<Measurements> {
        let mut v = Vec::with_capacity(r.len());
        match m {
            Ok(m) => {
                self.score(&m, &mut v);
                if v.len() == r.len() {
                    r.copy_from_slice(&v);
                    return Some(m);
                }
                r.iter_mut().for_each(|x| *x = MISSING);
                Some(m)
            }
            Err(e) => {
                self.error.lock().expect("not poisoned").get_or_insert(e);
                r.iter_mut().for_each(|x| *x = MISSING);
                None
            }
        }
    }
}

/// Step of the forward differences in the transformed parameters.
const FD_STEP: f64 = 1e-3;

impl Problem for PaperObjective<'_> {
    fn n_params(&self) -> usize {
        self.params.len()
    }
    fn n_residuals(&self) -> usize {
        self.n_vector()
    }
    fn evaluate(&self, z: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        let base = self.fill(self.measure(&self.theta(z)), r);
        let (Some(jac), Some(base)) = (jac, base) else {
            return;
        };
        let n = self.params.len();
        let m = r.len();
        let columns: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map(|j| {
                let mut zp = z.to_vec();
                zp[j] += FD_STEP;
                let mut rp = vec![0.0; m];
                let mut meas = base.clone();
                let moved = self
                    .setup(&self.theta(&zp))
                    .and_then(|s| meas.update(&s, &self.groups[j], false).map(|_| meas));
                self.fill(moved, &mut rp);
                rp
            })
            .collect();
        for (j, rp) in columns.iter().enumerate() {
            for i in 0..m {
                jac[i * n + j] = (rp[i] - r[i]) / FD_STEP;
            }
        }
    }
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

/// Points per axis of the knob grids.
const KNOB_GRID: usize = 9;

/// Grid search of the experiment knobs among `params`, the physical set held at `values`:
/// each mode-2 frequency's two openings on a 9 x 9 log-spaced grid over their boxes (each
/// point re-runs only that frequency), then the hold time on 9 points. A point is kept when
/// it scores better ([`Score`]). Returns the values and the count of evaluations.
fn grid_knobs(
    objective: &PaperObjective,
    values: &[f64],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Result<(Vec<f64>, usize), String> {
    let params = objective.params;
    let mut best_values = values.to_vec();
    let mut base = objective.measure(values)?;
    let mut v = Vec::new();
    let mut best = objective.score(&base, &mut v);
    let mut evaluations = 1;
    for axis in knob_axes(params, false) {
        let points = grid_points(params, &axis, &best_values);
        let groups = &objective.groups[axis[0]];
        let scored = score_moved(objective, &base, groups, &points, report);
        evaluations += points.len();
        for (p, r) in points.into_iter().zip(scored) {
            if let Some((s, m)) = r {
                if s.better_than(&best) {
                    (best, best_values, base) = (s, p, m);
                }
            }
        }
    }
    Ok((best_values, evaluations))
}

/// The experiment knobs among `params`, as axes (one or two keys that move the same
/// experiments): each mode-2 frequency's two openings, the hold time, and with `mode1` the two
/// mode-1 openings (too costly for a grid: they move every mode-1 experiment).
fn knob_axes(params: &[Parameter], mode1: bool) -> Vec<Vec<usize>> {
    let find = |key: String| params.iter().position(|p| p.key == key);
    let pair = |table: &str| -> Option<Vec<usize>> {
        let c = find(format!("{table}.charge_effective_area_mm2"))?;
        let d = find(format!("{table}.discharge_effective_area_mm2"))?;
        Some(vec![c, d])
    };
    let mut axes: Vec<Vec<usize>> = ["mode2_0p5hz", "mode2_5hz", "mode2_15hz"]
        .iter()
        .filter_map(|t| pair(&format!("reproduction.{t}")))
        .collect();
    if let Some(h) = find("schedule.hold_time_s".into()) {
        axes.push(vec![h]);
    }
    if mode1 {
        axes.extend(pair("valves"));
    }
    axes
}

/// The knobs' unit coordinate: log-scaled for openings (their boxes span decades), linear for
/// the hold; and back.
fn knob_unit(p: &Parameter, x: f64) -> f64 {
    if p.lo > 0.0 && p.key.ends_with("_mm2") {
        (x / p.lo).ln() / (p.hi / p.lo).ln()
    } else {
        (x - p.lo) / (p.hi - p.lo)
    }
}

fn knob_value(p: &Parameter, u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    if p.lo > 0.0 && p.key.ends_with("_mm2") {
        p.lo * (p.hi / p.lo).powf(u)
    } else {
        p.lo + u * (p.hi - p.lo)
    }
}

/// Halvings of the compass step in [`polish_knobs`]: from half a grid spacing down to 1/128 of
/// one (1/1024 of the box: 2.4 ms of hold, a factor 1.006 on a mode-2 opening).
const KNOB_HALVINGS: usize = 6;

/// Bounded local polish of the experiment knobs ([`knob_axes`] with the mode-1 openings), the
/// physical set held at `values`: per axis, a compass search in the knob's unit coordinate
/// ([`knob_unit`]), clamped to the box. Each round evaluates the 2 x (axis keys) points one step
/// away (in parallel, each re-running only the axis's experiments) and moves to the best when it
/// scores better ([`Score`]; the first in order among equals); otherwise the step halves, from
/// half a grid spacing, [`KNOB_HALVINGS`] times. Deterministic for any thread count. Returns the
/// values and the count of evaluations.
fn polish_knobs(
    objective: &PaperObjective,
    values: &[f64],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Result<(Vec<f64>, usize), String> {
    let params = objective.params;
    let mut current = values.to_vec();
    let mut base = objective.measure(values)?;
    let mut v = Vec::new();
    let mut best = objective.score(&base, &mut v);
    let mut evaluations = 1;
    for axis in knob_axes(params, true) {
        let groups = &objective.groups[axis[0]];
        let mut step = 0.5 / (KNOB_GRID - 1) as f64;
        let mut halvings = 0;
        while halvings <= KNOB_HALVINGS {
            let points: Vec<Vec<f64>> = axis
                .iter()
                .flat_map(|&j| [-step, step].map(|d| (j, d)))
                .filter_map(|(j, d)| {
                    let mut w = current.clone();
                    w[j] = knob_value(&params[j], knob_unit(&params[j], current[j]) + d);
                    (w[j] != current[j]).then_some(w)
                })
                .collect();
            let scored = score_moved(objective, &base, groups, &points, report);
            evaluations += points.len();
            let mut moved = false;
            for (p, r) in points.into_iter().zip(scored) {
                if let Some((s, m)) = r {
                    if s.better_than(&best) {
                        (best, current, base, moved) = (s, p, m, true);
                    }
                }
            }
            if !moved {
                step *= 0.5;
                halvings += 1;
            }
        }
    }
    Ok((current, evaluations))
}

/// The score of each of `points` (in order, in parallel), re-running only `groups` from the
/// measurement `base`; None where a point fails to simulate.
fn score_moved(
    objective: &PaperObjective,
    base: &Measurements,
    groups: &[crate::experiments::Group],
    points: &[Vec<f64>],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Vec<Option<(Score, Measurements)>> {
    points
        .par_iter()
        .map(|p| {
            let setup = objective.setup(p).ok()?;
            let mut m = base.clone();
            m.update(&setup, groups, false).ok()?;
            let mut v = Vec::new();
            let s = objective.score(&m, &mut v);
            report(Some(s));
            Some((s, m))
        })
        .collect()
}

/// The experiment knobs on their grids ([`grid_knobs`]), then polished ([`polish_knobs`]).
fn tune_knobs(
    objective: &PaperObjective,
    values: &[f64],
    report: &(dyn Fn(Option<Score>) + Sync),
) -> Result<(Vec<f64>, usize), String> {
    let (gridded, n1) = grid_knobs(objective, values, report)?;
    let (polished, n2) = polish_knobs(objective, &gridded, report)?;
    Ok((polished, n1 + n2))
}

/// The grid of one knob axis (one or two parameters), the others at `values`: log-spaced for
/// openings, linear for the hold.
fn grid_points(params: &[Parameter], axis: &[usize], values: &[f64]) -> Vec<Vec<f64>> {
    let ticks = |p: &Parameter| -> Vec<f64> {
        (0..KNOB_GRID)
            .map(|i| knob_value(p, i as f64 / (KNOB_GRID - 1) as f64))
            .collect()
    };
    let mut out = vec![values.to_vec()];
    for &j in axis {
        out = out
            .iter()
            .flat_map(|v| {
                ticks(&params[j]).into_iter().map(move |t| {
                    let mut w = v.clone();
                    w[j] = t;
                    w
                })
            })
            .collect();
    }
    out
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

/// A problem that reports each of its evaluations.
struct CountingProblem<'a, P: Problem> {
    inner: &'a P,
    report: &'a (dyn Fn(Option<Score>) + Sync),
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

/// Standard errors, correlations and the condition number from the objective's Jacobian at
/// `values` (in the parameters' own units).
fn statistics<P: Problem + ParamMap>(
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

/// The logistic map between a problem's parameters and its unknowns.
trait ParamMap {
    fn to_z(&self, values: &[f64]) -> Vec<f64>;
    fn dtheta_dz(&self, z: &[f64], a: usize) -> f64;
}

/// The box's logistic map: unknown z to value lo + (hi - lo) / (1 + e^-z).
fn logistic(params: &[Parameter], z: &[f64]) -> Vec<f64> {
    params
        .iter()
        .zip(z)
        .map(|(p, z)| p.lo + (p.hi - p.lo) / (1.0 + (-z).exp()))
        .collect()
}

/// Its inverse, for values moved just inside the box (a start on a bound has no finite z).
fn logit(params: &[Parameter], values: &[f64]) -> Vec<f64> {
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

fn logistic_slope(p: &Parameter, z: f64) -> f64 {
    let s = 1.0 / (1.0 + (-z).exp());
    (p.hi - p.lo) * s * (1.0 - s)
}

impl ParamMap for PaperObjective<'_> {
    fn to_z(&self, values: &[f64]) -> Vec<f64> {
        self.zeta(values)
    }
    fn dtheta_dz(&self, z: &[f64], a: usize) -> f64 {
        logistic_slope(&self.params[a], z[a])
    }
}

fn estimates(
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
struct TraceProblem<'a> {
    base: &'a ScenarioSpec,
    params: &'a [Parameter],
    trace: &'a RecordedTrace,
    m: usize,
    error: Mutex<Option<String>>,
}

impl TraceProblem<'_> {
    fn theta(&self, z: &[f64]) -> Vec<f64> {
        logistic(self.params, z)
    }
    fn eval(&self, z: &[f64], r: &mut [f64]) {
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
