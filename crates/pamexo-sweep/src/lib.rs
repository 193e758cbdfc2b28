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

pub mod design;
pub mod metrics;
pub mod run;
pub mod summary;
pub mod sweep;
pub mod table;

pub use design::{Design, Distribution, Kind};
pub use metrics::Metric;
pub use run::{RunOptions, Runner};
pub use sweep::{Sweep, SweepError};
pub use table::{Format, Row, Table};
