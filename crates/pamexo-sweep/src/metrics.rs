//! Per-run metrics: numbers read off a run's trace (or off the paper's experiments) that a sweep
//! table holds, one column each. A metric is named by a short text, which is also its column:
//!
//! | text | value |
//! |---|---|
//! | `min:<column>`, `max:<column>`, `mean:<column>`, `final:<column>` | over the trace |
//! | `range:<column>` | max - min (the reached range of an angle) |
//! | `peak_abs:<column>` | the largest magnitude (peak torque) |
//! | `segment_end:<column>[k]` | the value at the last output time of valve segment k (0 = the initial one) |
//! | `paper:<row id>[i]` | pamexo's value of the paper's row, input i (a reproduction file's experiments) |
//! | `trend:<trend id>` | 1 when the paper's trend holds, else 0 |
//!
//! Trace columns are those of `pamexo simulate` (`theta_fe_deg`, `torque_fe_n_m`,
//! `p_fe_ext_bar_abs`, ...); only the columns that a metric needs are computed.

use pamexo_repro::{rows, Measurements, Setup};
use pamexo_scenario::Scenario;
use pamexo_sim::{Column, Trace};

/// A statistic over one trace column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stat {
    /// Smallest value.
    Min,
    /// Largest value.
    Max,
    /// Mean over the output times.
    Mean,
    /// The last value.
    Final,
    /// Max - min.
    Range,
    /// Largest magnitude.
    PeakAbs,
}

/// One metric.
#[derive(Debug, Clone, PartialEq)]
pub enum Metric {
    /// A statistic of a column.
    Stat {
        /// Which.
        stat: Stat,
        /// The trace column.
        column: String,
    },
    /// A column's value at the end of a valve segment.
    SegmentEnd {
        /// The trace column.
        column: String,
        /// Segment index (0 = before the first switch).
        segment: usize,
    },
    /// A row of the paper's results.
    Paper {
        /// Row id.
        id: String,
        /// Input index.
        index: usize,
    },
    /// A trend of the paper's results (1 holds, 0 not).
    Trend {
        /// Trend id.
        id: String,
    },
}

/// Splits `name[k]` into (name, k).
fn indexed(text: &str) -> Result<(&str, usize), String> {
    let open = text
        .rfind('[')
        .filter(|_| text.ends_with(']'))
        .ok_or_else(|| format!("{text:?}: expected an index in brackets, e.g. {text}[0]"))?;
    let index = text[open + 1..text.len() - 1]
        .parse()
        .map_err(|_| format!("{text:?}: the index must be a whole number"))?;
    Ok((&text[..open], index))
}

impl Metric {
    /// Parses a metric's text.
    pub fn parse(text: &str) -> Result<Metric, String> {
        let (kind, rest) = text.split_once(':').ok_or_else(|| {
            format!("metric {text:?}: expected kind:argument (min, max, mean, final, range, peak_abs, segment_end, paper, trend)")
        })?;
        let stat = |stat| Metric::Stat {
            stat,
            column: rest.to_string(),
        };
        let m = match kind {
            "min" => stat(Stat::Min),
            "max" => stat(Stat::Max),
            "mean" => stat(Stat::Mean),
            "final" => stat(Stat::Final),
            "range" => stat(Stat::Range),
            "peak_abs" => stat(Stat::PeakAbs),
            "segment_end" => {
                let (column, segment) = indexed(rest).map_err(|e| format!("metric {e}"))?;
                Metric::SegmentEnd {
                    column: column.to_string(),
                    segment,
                }
            }
            "paper" => {
                let (id, index) = indexed(rest).map_err(|e| format!("metric {e}"))?;
                Metric::Paper {
                    id: id.to_string(),
                    index,
                }
            }
            "trend" => Metric::Trend {
                id: rest.to_string(),
            },
            other => {
                return Err(format!(
                    "metric {text:?}: unknown kind {other:?} (min, max, mean, final, range, peak_abs, segment_end, paper, trend)"
                ))
            }
        };
        Ok(m)
    }

    /// The trace column it reads, if any.
    pub fn column(&self) -> Option<&str> {
        match self {
            Metric::Stat { column, .. } | Metric::SegmentEnd { column, .. } => Some(column),
            _ => None,
        }
    }

    /// Whether it needs the paper's experiments.
    pub fn needs_experiments(&self) -> bool {
        matches!(self, Metric::Paper { .. } | Metric::Trend { .. })
    }
}

/// The default metrics of a scenario: per DOF the reached range, extremes and final value of the
/// angle and the peak torque; per muscle the largest pressure.
pub fn standard(scenario: &Scenario) -> Vec<String> {
    let model = &scenario.simulation.model;
    let mut out = Vec::new();
    for d in model.dof_names() {
        for stat in ["range", "min", "max", "final"] {
            out.push(format!("{stat}:theta_{d}_deg"));
        }
        out.push(format!("peak_abs:torque_{d}_n_m"));
    }
    for m in model.muscles() {
        out.push(format!("max:p_{}_bar_abs", m.name));
    }
    out
}

/// The names of the trace columns of `scenario`.
pub fn column_names(scenario: &Scenario) -> Vec<String> {
    let sim = &scenario.simulation;
    Trace::default()
        .columns_where(&sim.model, &sim.schedule, &|_| true)
        .into_iter()
        .map(|c| c.name)
        .collect()
}

/// Checks that each metric can be read off `scenario`'s runs: its column exists, its paper row
/// or trend is known and the scenario is a reproduction file when one is needed.
pub fn check(metrics: &[Metric], texts: &[String], scenario: &Scenario) -> Result<(), String> {
    let names = column_names(scenario);
    let paper = pamexo_repro::PaperResults::shipped();
    // whether the paper's results have `id` as a trend (true) or a value row (false)
    let known = |id: &str, trend: bool| {
        paper
            .result
            .iter()
            .any(|r| r.id == id && r.is_trend() == trend)
    };
    for (m, text) in metrics.iter().zip(texts) {
        if let Some(c) = m.column() {
            if !names.iter().any(|n| n == c) {
                return Err(format!(
                    "metric {text:?}: no trace column {c:?} (columns: {})",
                    names.join(", ")
                ));
            }
        }
        match m {
            Metric::Paper { id, .. } if !known(id, false) => {
                return Err(format!(
                    "metric {text:?}: {id:?} is not a row of the paper's results"
                ))
            }
            Metric::Trend { id } if !known(id, true) => {
                return Err(format!(
                    "metric {text:?}: {id:?} is not a trend of the paper's results"
                ))
            }
            _ => {}
        }
    }
    if metrics.iter().any(Metric::needs_experiments) {
        Setup::from_spec(scenario.spec.clone(), &scenario.name)
            .map_err(|e| format!("paper and trend metrics need a reproduction file: {e}"))?;
    }
    Ok(())
}

/// Where a column's value at an output time comes from, for the columns a sweep reads without
/// building them (the same arithmetic as [`Trace::columns`], so the same numbers).
#[derive(Debug, Clone, Copy)]
enum Source {
    /// An angle slot, in degrees.
    Angle(usize),
    /// A pressure slot, in bar.
    Pressure(usize),
    /// The joint torque of a DOF, N·m.
    Torque(usize),
    /// The force difference of a DOF (torque / radius), N.
    ForceDifference(usize, f64),
}

fn source(model: &pamexo_model::Model, name: &str) -> Option<Source> {
    for (k, d) in model.dof_names().iter().enumerate() {
        if name == format!("theta_{d}_deg") || name == format!("omega_{d}_deg_per_s") {
            let slot = if name.starts_with("theta") {
                model.angle_index(k)
            } else {
                model.rate_index(k)
            };
            return Some(Source::Angle(slot));
        }
        if name == format!("torque_{d}_n_m") {
            return Some(Source::Torque(k));
        }
        if name == format!("force_difference_{d}_n") {
            return Some(Source::ForceDifference(k, model.joints()[k].radius));
        }
    }
    model
        .muscles()
        .iter()
        .position(|m| name == format!("p_{}_bar_abs", m.name))
        .map(|i| Source::Pressure(model.pressure_index(i)))
}

/// The running statistics of one metric over the rows.
#[derive(Debug, Clone, Copy)]
struct Accumulator {
    min: f64,
    max: f64,
    sum: f64,
    last: f64,
    peak: f64,
    segment_end: f64,
}

impl Accumulator {
    fn new() -> Self {
        Accumulator {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            sum: 0.0,
            last: f64::NAN,
            peak: 0.0,
            segment_end: f64::NAN,
        }
    }

    fn add(&mut self, v: f64, in_segment: bool) {
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.sum += v;
        self.last = v;
        self.peak = self.peak.max(v.abs());
        if in_segment {
            self.segment_end = v;
        }
    }

    fn value(&self, metric: &Metric, rows: usize) -> f64 {
        match metric {
            Metric::Stat { stat, .. } => match stat {
                Stat::Min => self.min,
                Stat::Max => self.max,
                Stat::Mean => self.sum / rows as f64,
                Stat::Final => self.last,
                Stat::Range => self.max - self.min,
                Stat::PeakAbs => self.peak,
            },
            Metric::SegmentEnd { .. } => self.segment_end,
            _ => f64::NAN,
        }
    }
}

/// How one metric reads its value at a row.
#[derive(Debug, Clone, Copy)]
enum Reader {
    /// Straight from the state or the torques.
    Source(Source),
    /// From a built column (its index).
    Column(usize),
    /// Not a trace metric.
    None,
}

/// The trace's value of every trace metric (NaN for the paper's). Angles, pressures and
/// torques are read row by row without building their columns; other columns are built.
pub fn evaluate_trace(metrics: &[Metric], scenario: &Scenario, trace: &Trace) -> Vec<f64> {
    let sim = &scenario.simulation;
    let model = &sim.model;
    let sources: Vec<Option<Source>> = metrics
        .iter()
        .map(|m| m.column().and_then(|c| source(model, c)))
        .collect();
    let built: Vec<&str> = metrics
        .iter()
        .zip(&sources)
        .filter(|(_, s)| s.is_none())
        .filter_map(|(m, _)| m.column())
        .collect();
    let columns: Vec<Column> = if built.is_empty() {
        Vec::new()
    } else {
        trace.columns_where(model, &sim.schedule, &|n| built.contains(&n))
    };
    let readers: Vec<Reader> = metrics
        .iter()
        .zip(&sources)
        .map(|(m, s)| match (s, m.column()) {
            (Some(s), _) => Reader::Source(*s),
            (None, Some(c)) => columns
                .iter()
                .position(|x| x.name == c)
                .map_or(Reader::None, Reader::Column),
            (None, None) => Reader::None,
        })
        .collect();
    let segments: Vec<Option<usize>> = metrics
        .iter()
        .map(|m| match m {
            Metric::SegmentEnd { segment, .. } => Some(*segment),
            _ => None,
        })
        .collect();
    let needs_torque = sources
        .iter()
        .any(|s| matches!(s, Some(Source::Torque(_) | Source::ForceDifference(..))));
    let mut acc = vec![Accumulator::new(); metrics.len()];
    let mut torque = [0.0; pamexo_model::MAX_DOF];
    for r in 0..trace.len() {
        let y = trace.state(r);
        if needs_torque {
            torque = model.torques(y);
        }
        let segment = Some(trace.segments[r]);
        for ((a, reader), seg) in acc.iter_mut().zip(&readers).zip(&segments) {
            let v = match *reader {
                Reader::Source(Source::Angle(slot)) => y[slot].to_degrees(),
                Reader::Source(Source::Pressure(slot)) => y[slot] / pamexo_model::BAR,
                Reader::Source(Source::Torque(k)) => torque[k],
                Reader::Source(Source::ForceDifference(k, radius)) => torque[k] / radius,
                Reader::Column(i) => columns[i].values[r],
                Reader::None => continue,
            };
            a.add(v, *seg == segment);
        }
    }
    metrics
        .iter()
        .zip(&acc)
        .map(|(m, a)| {
            if trace.is_empty() {
                f64::NAN
            } else {
                a.value(m, trace.len())
            }
        })
        .collect()
}

/// Fills the paper metrics of `values` by running the paper's experiments on `scenario`.
pub fn evaluate_paper(
    metrics: &[Metric],
    scenario: &Scenario,
    values: &mut [f64],
) -> Result<(), String> {
    let setup = Setup::from_spec(scenario.spec.clone(), &scenario.name)?;
    let m = Measurements::run(&setup, false)?;
    for (metric, v) in metrics.iter().zip(values.iter_mut()) {
        match metric {
            Metric::Paper { id, index } => {
                *v = rows::value(id, &m)
                    .and_then(|r| r.get(*index).copied())
                    .unwrap_or(f64::NAN)
            }
            Metric::Trend { id } => {
                *v = rows::trend(id, &m).map_or(f64::NAN, |(holds, _)| f64::from(u8::from(holds)))
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_texts_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!(
            Metric::parse("range:theta_fe_deg").unwrap(),
            Metric::Stat {
                stat: Stat::Range,
                column: "theta_fe_deg".into()
            }
        );
        assert_eq!(
            Metric::parse("segment_end:p_fe_ext_bar_abs[2]").unwrap(),
            Metric::SegmentEnd {
                column: "p_fe_ext_bar_abs".into(),
                segment: 2
            }
        );
        assert_eq!(
            Metric::parse("paper:mode1.fe.angle_end_discharge[3]").unwrap(),
            Metric::Paper {
                id: "mode1.fe.angle_end_discharge".into(),
                index: 3
            }
        );
        assert!(Metric::parse("theta")
            .unwrap_err()
            .contains("kind:argument"));
        assert!(Metric::parse("median:x")
            .unwrap_err()
            .contains("unknown kind"));
        assert!(Metric::parse("paper:x[a]")
            .unwrap_err()
            .contains("whole number"));
        assert!(Metric::parse("segment_end:x")
            .unwrap_err()
            .contains("index"));
    }

    #[test]
    fn every_metric_read_row_by_row_equals_the_one_of_the_built_column() {
        let scenario = pamexo_scenario::parse(
            &pamexo_scenario::presets::text("wrist-paper-ta0.3").unwrap(),
            "t",
        )
        .unwrap();
        let sim = &scenario.simulation;
        let trace = pamexo_sim::simulate(sim, &scenario.solver).unwrap();
        let columns = trace.columns(&sim.model, &sim.schedule);
        let mut texts = Vec::new();
        for c in columns.iter().skip(1) {
            for kind in ["min", "max", "mean", "final", "range", "peak_abs"] {
                texts.push(format!("{kind}:{}", c.name));
            }
            texts.push(format!("segment_end:{}[1]", c.name));
        }
        let metrics: Vec<Metric> = texts.iter().map(|t| Metric::parse(t).unwrap()).collect();
        let got = evaluate_trace(&metrics, &scenario, &trace);
        for ((text, m), g) in texts.iter().zip(&metrics).zip(&got) {
            let v = &columns
                .iter()
                .find(|c| Some(c.name.as_str()) == m.column())
                .unwrap()
                .values;
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(*x), b.max(*x))
                });
            let expected = match m {
                Metric::Stat { stat, .. } => match stat {
                    Stat::Min => lo,
                    Stat::Max => hi,
                    Stat::Mean => v.iter().sum::<f64>() / v.len() as f64,
                    Stat::Final => v[v.len() - 1],
                    Stat::Range => hi - lo,
                    Stat::PeakAbs => v.iter().fold(0.0f64, |a, x| a.max(x.abs())),
                },
                Metric::SegmentEnd { segment, .. } => {
                    v[trace.segments.iter().rposition(|s| s == segment).unwrap()]
                }
                _ => unreachable!(),
            };
            assert_eq!(*g, expected, "{text}");
        }
    }
}
