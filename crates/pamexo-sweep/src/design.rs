//! Designs: which scenario keys vary over which values, and the points they give.
//!
//! - `grid`: the full factorial of each key's `values` (the first key varies slowest).
//! - `random`: `samples` independent draws of every key from its distribution.
//! - `lhs`: a Latin hypercube of `samples` points: each key's probability range cut into
//!   `samples` equal strata, one draw in each, the strata permuted independently per key.
//!
//! Distributions: a list of `values` (a uniform choice in `random`, stratified over the list's
//! order in `lhs`), `uniform` (low, high), `log_uniform` (0 < low < high) and `normal` (mean,
//! sd), optionally truncated to [low, high]. The points depend only on the design and its seed.

use rand::{seq::SliceRandom, Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use statrs::distribution::{ContinuousCDF, Normal};

/// The most runs one design may ask for.
pub const MAX_RUNS: usize = 10_000_000;

/// The design kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Full factorial of listed values.
    Grid,
    /// Independent random draws.
    Random,
    /// Latin hypercube.
    Lhs,
}

/// The names of the continuous distributions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistributionName {
    /// Uniform on [low, high].
    Uniform,
    /// Uniform in log on [low, high], 0 < low.
    LogUniform,
    /// Normal (mean, sd), optionally truncated to [low, high].
    Normal,
}

/// `[[design.parameter]]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterSpec {
    /// The scenario key path (`joints.fe.wrist_stiffness_n_m_per_rad`).
    pub key: String,
    /// The values of a grid, or a list to draw from.
    pub values: Option<Vec<f64>>,
    /// A continuous distribution (random and lhs designs).
    pub distribution: Option<DistributionName>,
    /// Lower bound (uniform, log_uniform; truncation of normal).
    pub low: Option<f64>,
    /// Upper bound (uniform, log_uniform; truncation of normal).
    pub high: Option<f64>,
    /// Mean of a normal distribution.
    pub mean: Option<f64>,
    /// Standard deviation of a normal distribution.
    pub sd: Option<f64>,
}

/// `[design]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSpec {
    /// grid, random or lhs.
    pub kind: Kind,
    /// Number of points (random, lhs).
    pub samples: Option<u64>,
    /// Seed of the draws (random, lhs; default 1).
    #[serde(default = "one")]
    pub seed: u64,
    /// The varied keys.
    #[serde(rename = "parameter")]
    pub parameters: Vec<ParameterSpec>,
}

fn one() -> u64 {
    1
}

/// A checked distribution of one key.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// A finite list.
    Values(Vec<f64>),
    /// Uniform on [low, high].
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// Log-uniform on [low, high].
    LogUniform {
        /// Lower bound (> 0).
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// Normal, truncated to [low, high] (infinite bounds when not given).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
        /// Lower truncation.
        low: f64,
        /// Upper truncation.
        high: f64,
    },
}

impl Distribution {
    /// The value at probability `u` in [0, 1) (the inverse of the cumulative distribution).
    pub fn quantile(&self, u: f64) -> f64 {
        match self {
            Distribution::Values(v) => v[((u * v.len() as f64) as usize).min(v.len() - 1)],
            Distribution::Uniform { low, high } => low + u * (high - low),
            Distribution::LogUniform { low, high } => (low.ln() + u * (high / low).ln()).exp(),
            Distribution::Normal {
                mean,
                sd,
                low,
                high,
            } => {
                let n = Normal::new(*mean, *sd).expect("checked: sd > 0");
                let (a, b) = (n.cdf(*low), n.cdf(*high));
                // keep away from 0 and 1, where the inverse is infinite
                let p = (a + u * (b - a)).clamp(1e-300, 1.0 - 1e-16);
                n.inverse_cdf(p).clamp(*low, *high)
            }
        }
    }
}

/// A checked design.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// The kind.
    pub kind: Kind,
    /// Points of a random or lhs design.
    pub samples: usize,
    /// Seed.
    pub seed: u64,
    /// (key, distribution) per varied key.
    pub parameters: Vec<(String, Distribution)>,
}

impl Design {
    /// Checks a written design; errors name the parameter's key and the field.
    pub fn from_spec(spec: &DesignSpec) -> Result<Design, String> {
        if spec.parameters.is_empty() {
            return Err("design.parameter: at least one parameter is needed".into());
        }
        let mut parameters = Vec::new();
        for (i, p) in spec.parameters.iter().enumerate() {
            let at = format!("design.parameter[{i}] (key {:?})", p.key);
            if parameters.iter().any(|(k, _)| k == &p.key) {
                return Err(format!("{at}: the key is given twice"));
            }
            parameters.push((p.key.clone(), distribution(p, spec.kind, &at)?));
        }
        let samples = match (spec.kind, spec.samples) {
            (Kind::Grid, Some(_)) => {
                return Err(
                    "design.samples: a grid has no samples (its size is the product of the value lists)"
                        .into(),
                )
            }
            (Kind::Grid, None) => parameters.iter().try_fold(1usize, |n, (k, d)| {
                let Distribution::Values(v) = d else {
                    unreachable!("checked above")
                };
                n.checked_mul(v.len())
                    .filter(|n| *n <= MAX_RUNS)
                    .ok_or_else(|| format!("design: the grid has more than {MAX_RUNS} points (at key {k:?})"))
            })?,
            (_, None) => return Err("design.samples: missing (the number of points)".into()),
            (_, Some(n)) if n == 0 || n > MAX_RUNS as u64 => {
                return Err(format!(
                    "design.samples: {n}, expected 1 to {MAX_RUNS}"
                ))
            }
            (_, Some(n)) => n as usize,
        };
        Ok(Design {
            kind: spec.kind,
            samples,
            seed: spec.seed,
            parameters,
        })
    }

    /// The keys, in order.
    pub fn keys(&self) -> Vec<String> {
        self.parameters.iter().map(|(k, _)| k.clone()).collect()
    }

    /// The points, one value per key in the order of [`Design::keys`]: a grid's and a random
    /// design's are made one at a time when asked for; a Latin hypercube's columns are drawn
    /// here.
    pub fn points(&self) -> Points {
        let source = match self.kind {
            Kind::Grid => Source::Grid(
                self.parameters
                    .iter()
                    .map(|(_, d)| match d {
                        Distribution::Values(v) => v.clone(),
                        _ => unreachable!("a grid holds value lists"),
                    })
                    .collect(),
            ),
            Kind::Random => Source::Random {
                seed: self.seed,
                distributions: self.parameters.iter().map(|(_, d)| d.clone()).collect(),
            },
            Kind::Lhs => {
                let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
                let n = self.samples;
                Source::Columns(
                    self.parameters
                        .iter()
                        .map(|(_, d)| {
                            let mut strata: Vec<usize> = (0..n).collect();
                            strata.shuffle(&mut rng);
                            strata
                                .into_iter()
                                .map(|s| d.quantile((s as f64 + rng.gen::<f64>()) / n as f64))
                                .collect()
                        })
                        .collect(),
                )
            }
        };
        Points {
            len: self.samples,
            source,
        }
    }
}

/// A design's points, one at a time ([`Points::point`]). A grid's point is its index written
/// in the mixed radix of the value lists, and a random design's is read from the seeded
/// stream at the point's own position, so neither holds a table of its points: a design of ten
/// million points is checked and run without one. A Latin hypercube's strata are joint over
/// all points, so it keeps its columns (8 bytes per value). Points given as rows (Python) are
/// kept as they are.
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    len: usize,
    source: Source,
}

#[derive(Debug, Clone, PartialEq)]
enum Source {
    /// The value list of each key; the last key varies fastest.
    Grid(Vec<Vec<f64>>),
    /// Each value is the quantile of one `f64` of the seeded ChaCha8 stream, point after point
    /// and key after key.
    Random {
        seed: u64,
        distributions: Vec<Distribution>,
    },
    /// One column of values per key.
    Columns(Vec<Vec<f64>>),
    /// One row per point.
    Rows(Vec<Vec<f64>>),
}

impl Points {
    /// Points given row by row (each of one length: the caller checks it).
    pub fn from_rows(rows: Vec<Vec<f64>>) -> Points {
        Points {
            len: rows.len(),
            source: Source::Rows(rows),
        }
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Point `i` (below [`Points::len`]), one value per key.
    pub fn point(&self, i: usize) -> Vec<f64> {
        match &self.source {
            Source::Grid(lists) => {
                let mut rest = i;
                let mut point = vec![0.0; lists.len()];
                for (j, list) in lists.iter().enumerate().rev() {
                    point[j] = list[rest % list.len()];
                    rest /= list.len();
                }
                point
            }
            Source::Random {
                seed,
                distributions,
            } => {
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                // every value takes one u64 of the stream: two of its 32-bit words
                rng.set_word_pos(2 * (i as u128) * distributions.len() as u128);
                distributions
                    .iter()
                    .map(|d| d.quantile(rng.gen::<f64>()))
                    .collect()
            }
            Source::Columns(columns) => columns.iter().map(|c| c[i]).collect(),
            Source::Rows(rows) => rows[i].clone(),
        }
    }

    /// Every point as a row.
    pub fn to_rows(&self) -> Vec<Vec<f64>> {
        (0..self.len).map(|i| self.point(i)).collect()
    }
}

fn finite(at: &str, name: &str, v: Option<f64>) -> Result<Option<f64>, String> {
    match v {
        Some(x) if !x.is_finite() => Err(format!("{at}: {name} = {x}, expected a finite number")),
        other => Ok(other),
    }
}

/// Refuses the first field of `names` that was given: it does not apply to the distribution.
fn not_given(at: &str, names: &[(&str, bool)]) -> Result<(), String> {
    match names.iter().find(|(_, given)| *given) {
        Some((n, _)) => Err(format!("{at}: {n} does not apply here")),
        None => Ok(()),
    }
}

fn distribution(p: &ParameterSpec, kind: Kind, at: &str) -> Result<Distribution, String> {
    let low = finite(at, "low", p.low)?;
    let high = finite(at, "high", p.high)?;
    let mean = finite(at, "mean", p.mean)?;
    let sd = finite(at, "sd", p.sd)?;
    match (&p.values, p.distribution) {
        (Some(_), Some(_)) => Err(format!(
            "{at}: give either values or a distribution, not both"
        )),
        (Some(v), None) => {
            not_given(
                at,
                &[
                    ("low", low.is_some()),
                    ("high", high.is_some()),
                    ("mean", mean.is_some()),
                    ("sd", sd.is_some()),
                ],
            )?;
            if v.is_empty() {
                return Err(format!("{at}: values is empty"));
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(format!("{at}: values holds {x}, expected finite numbers"));
            }
            Ok(Distribution::Values(v.clone()))
        }
        (None, None) => Err(format!(
            "{at}: missing values (a list) or distribution (uniform, log_uniform, normal)"
        )),
        (None, Some(_)) if kind == Kind::Grid => Err(format!(
            "{at}: a grid takes a list of values, not a distribution"
        )),
        (None, Some(name)) => continuous(name, low, high, mean, sd, at),
    }
}

fn continuous(
    name: DistributionName,
    low: Option<f64>,
    high: Option<f64>,
    mean: Option<f64>,
    sd: Option<f64>,
    at: &str,
) -> Result<Distribution, String> {
    let bounds = |positive: bool| -> Result<(f64, f64), String> {
        let (Some(lo), Some(hi)) = (low, high) else {
            return Err(format!("{at}: low and high are both needed"));
        };
        if lo >= hi {
            return Err(format!("{at}: low = {lo} must be below high = {hi}"));
        }
        if positive && lo <= 0.0 {
            return Err(format!("{at}: low = {lo}, expected > 0 for log_uniform"));
        }
        Ok((lo, hi))
    };
    match name {
        DistributionName::Uniform => {
            not_given(at, &[("mean", mean.is_some()), ("sd", sd.is_some())])?;
            let (low, high) = bounds(false)?;
            Ok(Distribution::Uniform { low, high })
        }
        DistributionName::LogUniform => {
            not_given(at, &[("mean", mean.is_some()), ("sd", sd.is_some())])?;
            let (low, high) = bounds(true)?;
            Ok(Distribution::LogUniform { low, high })
        }
        DistributionName::Normal => {
            let (Some(mean), Some(sd)) = (mean, sd) else {
                return Err(format!("{at}: a normal distribution needs mean and sd"));
            };
            if sd <= 0.0 {
                return Err(format!("{at}: sd = {sd}, expected > 0"));
            }
            let (low, high) = (
                low.unwrap_or(f64::NEG_INFINITY),
                high.unwrap_or(f64::INFINITY),
            );
            if low >= high || high < mean - 8.0 * sd || low > mean + 8.0 * sd {
                return Err(format!(
                    "{at}: the truncation [{low}, {high}] leaves no probability around mean {mean}, sd {sd}"
                ));
            }
            Ok(Distribution::Normal {
                mean,
                sd,
                low,
                high,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: Kind, samples: Option<u64>, params: Vec<ParameterSpec>) -> DesignSpec {
        DesignSpec {
            kind,
            samples,
            seed: 3,
            parameters: params,
        }
    }

    fn values(key: &str, v: &[f64]) -> ParameterSpec {
        ParameterSpec {
            key: key.into(),
            values: Some(v.to_vec()),
            distribution: None,
            low: None,
            high: None,
            mean: None,
            sd: None,
        }
    }

    fn uniform(key: &str, low: f64, high: f64) -> ParameterSpec {
        ParameterSpec {
            distribution: Some(DistributionName::Uniform),
            values: None,
            low: Some(low),
            high: Some(high),
            ..values(key, &[])
        }
    }

    #[test]
    fn a_grid_is_the_full_factorial_with_the_first_key_slowest() {
        let d = Design::from_spec(&spec(
            Kind::Grid,
            None,
            vec![values("a", &[1.0, 2.0]), values("b", &[10.0, 20.0, 30.0])],
        ))
        .unwrap();
        let p = d.points().to_rows();
        assert_eq!(p.len(), 6);
        assert_eq!(p[0], vec![1.0, 10.0]);
        assert_eq!(p[2], vec![1.0, 30.0]);
        assert_eq!(p[3], vec![2.0, 10.0]);
        assert_eq!(p[5], vec![2.0, 30.0]);
    }

    #[test]
    fn a_random_point_made_alone_is_the_one_the_stream_gives_in_order() {
        let d = Design::from_spec(&spec(
            Kind::Random,
            Some(300),
            vec![
                uniform("a", 0.0, 1.0),
                uniform("b", 10.0, 20.0),
                uniform("c", -1.0, 1.0),
            ],
        ))
        .unwrap();
        // the stream drawn in order, point after point and key after key
        let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
        let in_order: Vec<Vec<f64>> = (0..300)
            .map(|_| {
                d.parameters
                    .iter()
                    .map(|(_, dist)| dist.quantile(rng.gen::<f64>()))
                    .collect()
            })
            .collect();
        let points = d.points();
        assert_eq!(points.len(), 300);
        for i in [299, 0, 7, 150, 21] {
            assert_eq!(points.point(i), in_order[i], "point {i}");
        }
        assert_eq!(points.to_rows(), in_order);
    }

    #[test]
    fn a_latin_hypercube_puts_one_point_in_every_stratum_of_every_key() {
        let n = 50;
        let d = Design::from_spec(&spec(
            Kind::Lhs,
            Some(n),
            vec![uniform("a", 0.0, 1.0), uniform("b", 10.0, 20.0)],
        ))
        .unwrap();
        let p = d.points().to_rows();
        for (j, (lo, hi)) in [(0.0, 1.0), (10.0, 20.0)].iter().enumerate() {
            let mut strata: Vec<usize> = p
                .iter()
                .map(|x| ((x[j] - lo) / (hi - lo) * n as f64) as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..n as usize).collect::<Vec<_>>());
        }
        // the same seed gives the same points; another seed others
        assert_eq!(p, d.points().to_rows());
        let other = Design {
            seed: 4,
            ..d.clone()
        };
        assert_ne!(p, other.points().to_rows());
    }

    #[test]
    fn a_truncated_normal_stays_in_its_bounds_and_has_its_mean() {
        let d = Distribution::Normal {
            mean: 1.0,
            sd: 0.1,
            low: 0.9,
            high: f64::INFINITY,
        };
        assert!((d.quantile(0.0) - 0.9).abs() < 1e-9);
        let n = Distribution::Normal {
            mean: 1.0,
            sd: 0.1,
            low: f64::NEG_INFINITY,
            high: f64::INFINITY,
        };
        assert!((n.quantile(0.5) - 1.0).abs() < 1e-12);
        assert!((n.quantile(0.841_344_746) - 1.1).abs() < 1e-6);
    }

    #[test]
    fn bad_designs_are_refused_with_the_parameter_and_field() {
        let e = |s: DesignSpec| Design::from_spec(&s).unwrap_err();
        assert!(e(spec(Kind::Grid, Some(3), vec![values("a", &[1.0])])).contains("design.samples"));
        assert!(e(spec(Kind::Grid, None, vec![uniform("a", 0.0, 1.0)])).contains("\"a\""));
        assert!(e(spec(Kind::Lhs, None, vec![uniform("a", 0.0, 1.0)])).contains("samples"));
        assert!(e(spec(Kind::Lhs, Some(5), vec![uniform("a", 1.0, 1.0)])).contains("low = 1"));
        assert!(e(spec(Kind::Random, Some(5), vec![values("a", &[])])).contains("empty"));
        assert!(e(spec(Kind::Random, Some(5), vec![values("a", &[f64::NAN])])).contains("NaN"));
        assert!(e(spec(
            Kind::Random,
            Some(5),
            vec![values("a", &[1.0]), values("a", &[2.0])]
        ))
        .contains("twice"));
        let big: Vec<f64> = (0..10_000).map(f64::from).collect();
        assert!(e(spec(
            Kind::Grid,
            None,
            vec![values("a", &big), values("b", &big)]
        ))
        .contains("more than"));
    }
}
