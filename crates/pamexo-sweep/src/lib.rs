//! Many runs of one scenario, and the files they leave.
//!
//! - [`design`]: which keys vary over which values (grid, random, Latin hypercube), and the
//!   points.
//! - [`metrics`]: the numbers read off each run (extremes, ranges, segment-end values, peak
//!   torque, the paper's rows and trends).
//! - [`run`]: setting a point's keys on the base scenario (typed key paths), integrating and
//!   reading the metrics, in parallel and in point order.
//! - [`sweep`]: the sweep file (`pamexo sweep`), which ties a base, a design and metrics.
//! - [`table`]: the results table and the trace as CSV (shortest round-trip numbers) or Parquet.
//! - [`summary`]: the JSON summary of one run (`pamexo simulate --summary`, Python's
//!   `Result.summary`).
//!
//! # Example
//!
//! A grid over the patient's wrist stiffness, two metrics per run:
//!
//! ```
//! use pamexo_sweep::{RunOptions, Runner};
//!
//! let (base, _) = pamexo_scenario::load("wrist-paper-ta0.3").unwrap();
//! let keys = vec!["joints.fe.wrist_stiffness_n_m_per_rad".to_string()];
//! let metrics = vec!["range:theta_fe_deg".to_string(), "peak_abs:torque_fe_n_m".to_string()];
//! let runner = Runner::new(base.spec, "example", keys, Some(metrics)).unwrap();
//! let points = pamexo_sweep::Points::from_rows(vec![vec![0.0], vec![3.0]]);
//! runner.check(&points).unwrap();
//! let table = runner.run(&points, 0, &RunOptions::default()).unwrap();
//! assert!(table.rows[1].metrics[0] < table.rows[0].metrics[0]); // a stiffer wrist moves less
//! ```

pub mod design;
pub mod metrics;
pub mod read;
pub mod report;
pub mod run;
pub mod summary;
pub mod sweep;
pub mod table;

pub use design::{Design, Distribution, Kind, Points};
pub use metrics::Metric;
pub use run::{RunOptions, Runner};
pub use sweep::{Sweep, SweepError};
pub use table::{Format, Row, Table};
