//! Running many variants of one base scenario: each point sets the design's keys on the base
//! (through the typed key paths of `pamexo_scenario::keys`), compiles, integrates and reads the
//! metrics. Points run in parallel on a rayon pool; the table lists them in point order, so the
//! result does not depend on the thread count.

use crate::design::Points;
use crate::metrics::{self, Metric};
use crate::table::{Row, Table};
use pamexo_scenario::spec::ScenarioSpec;
use pamexo_scenario::{compile, keys, Scenario};
use pamexo_sim::simulate;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The error of a check that a signal stopped.
pub const INTERRUPTED: &str = "interrupted while checking the design";

/// A base scenario, the varied keys and the metrics: everything but the points.
#[derive(Debug, Clone)]
pub struct Runner {
    base: ScenarioSpec,
    origin: String,
    keys: Vec<String>,
    metric_texts: Vec<String>,
    metrics: Vec<Metric>,
}

/// How to run.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Worker threads (None: every core).
    pub threads: Option<usize>,
    /// Set to stop: points not yet started are left out of the table.
    pub stop: Option<&'a AtomicBool>,
    /// Called after each finished point with the count finished so far.
    pub progress: Option<&'a (dyn Fn(usize) + Sync)>,
}

impl Runner {
    /// A runner over `base` (compiled once to check it); `metrics` None takes
    /// [`metrics::standard`]. Refuses an unknown metric, a column the scenario lacks or a key
    /// the scenario format does not have.
    pub fn new(
        base: ScenarioSpec,
        origin: &str,
        keys: Vec<String>,
        metrics: Option<Vec<String>>,
    ) -> Result<Runner, String> {
        let scenario = compile(base.clone(), origin).map_err(|e| e.to_string())?;
        let metric_texts = metrics.unwrap_or_else(|| metrics::standard(&scenario));
        let parsed = metric_texts
            .iter()
            .map(|t| Metric::parse(t))
            .collect::<Result<Vec<_>, _>>()?;
        metrics::check(&parsed, &metric_texts, &scenario)?;
        if let Some(k) = keys
            .iter()
            .enumerate()
            .find_map(|(i, k)| keys[..i].contains(k).then_some(k))
        {
            return Err(format!("key {k} is swept twice"));
        }
        Ok(Runner {
            base,
            origin: origin.to_string(),
            keys,
            metric_texts,
            metrics: parsed,
        })
    }

    /// The scenario of one point, compiled (range checks included).
    pub fn scenario(&self, point: &[f64]) -> Result<Scenario, String> {
        let pairs: Vec<(&str, f64)> = self
            .keys
            .iter()
            .map(String::as_str)
            .zip(point.iter().copied())
            .collect();
        let spec = keys::set_many_f64(&self.base, &pairs)?;
        compile(spec, &self.origin).map_err(|e| e.to_string())
    }

    /// Checks every point before anything runs: the first one that does not compile is
    /// refused with its index, its values and the scenario's message (key, value, range).
    pub fn check(&self, points: &Points) -> Result<(), String> {
        self.check_until(points, &|| false)
    }

    /// As [`Runner::check`], but it gives up as soon as `stop` says so (a signal), with the
    /// error [`INTERRUPTED`]; `stop` is asked once per point, from every thread.
    pub fn check_until(
        &self,
        points: &Points,
        stop: &(dyn Fn() -> bool + Sync),
    ) -> Result<(), String> {
        // the first bad point in order, as a file reader expects it; once `stop` says so, every
        // point left answers at once. Each point is made when its turn comes.
        let bad = (0..points.len()).into_par_iter().find_map_first(|i| {
            if stop() {
                return Some(None);
            }
            self.scenario(&points.point(i)).err().map(|e| Some((i, e)))
        });
        match bad {
            Some(None) => Err(INTERRUPTED.into()),
            Some(Some((i, e))) => Err(format!(
                "point {i} ({}): {e}",
                self.describe(&points.point(i))
            )),
            None => Ok(()),
        }
    }

    fn describe(&self, point: &[f64]) -> String {
        self.keys
            .iter()
            .zip(point)
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Runs one point: its metrics, or the failure as the row's status.
    pub fn run_point(&self, run: u64, point: &[f64]) -> Row {
        let mut row = Row {
            run,
            values: point.to_vec(),
            metrics: vec![f64::NAN; self.metrics.len()],
            status: String::from("ok"),
            rhs_evaluations: 0,
        };
        let outcome = self.scenario(point).and_then(|s| {
            let trace = simulate(&s.simulation, &s.solver).map_err(|e| e.to_string())?;
            row.rhs_evaluations = trace.stats.rhs_evaluations as u64;
            row.metrics = metrics::evaluate_trace(&self.metrics, &s, &trace);
            if self.metrics.iter().any(Metric::needs_experiments) {
                metrics::evaluate_paper(&self.metrics, &s, &mut row.metrics)?;
            }
            Ok(())
        });
        if let Err(e) = outcome {
            row.status = e;
        }
        row
    }

    /// Runs `points` (numbered from `first`), in parallel; the rows come in point order. With a
    /// stop flag set midway, the table holds the points that finished.
    pub fn run(&self, points: &Points, first: u64, options: &RunOptions) -> Result<Table, String> {
        let done = AtomicUsize::new(0);
        let work = || -> Vec<Option<Row>> {
            (0..points.len())
                .into_par_iter()
                .map(|i| {
                    if options.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                        return None;
                    }
                    let row = self.run_point(first + i as u64, &points.point(i));
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    if let Some(progress) = options.progress {
                        progress(n);
                    }
                    Some(row)
                })
                .collect()
        };
        let rows = match options.threads {
            None => work(),
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| format!("cannot start {n} worker threads: {e}"))?
                .install(work),
        };
        Ok(Table {
            keys: self.keys.clone(),
            metrics: self.metric_texts.clone(),
            rows: rows.into_iter().flatten().collect(),
        })
    }
}
