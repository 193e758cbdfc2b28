//! Reproduction of the paper's Sect. 7 with pamexo: the experiments and their readings
//! ([`experiments`]), one function per paper row ([`rows`]), the paper's numbers and the
//! tolerance rules ([`paper`]), the figures with the paper's values marked ([`outcome`]), the
//! global calibration ([`calibrate`], its candidates and their ranking in [`candidate`]), the evidence for the rows still missed ([`evidence`],
//! and the computed demonstrations of the stated reasons, [`arguments`]), and the report files
//! ([`report`]).
//!
//! # Example
//!
//! The paper's rows computed on the shipped reproduction file, without the figures:
//!
//! ```
//! use pamexo_repro::{Measurements, Outcome, PaperResults, Setup};
//!
//! let paper = PaperResults::shipped();
//! let m = Measurements::run(&Setup::shipped(), false).unwrap();
//! let rows = Outcome::rows(&paper, &m);
//! let angle = rows.values["mode1.fe.angle_end_discharge"][0]; // t_a = 1.5 s; the paper: -9.45
//! assert!((angle + 9.45).abs() < 0.945);
//! ```

pub mod arguments;
pub mod calibrate;
pub mod candidate;
pub mod evidence;
pub mod experiments;
pub mod figures;
pub mod known_off;
pub mod outcome;
pub mod paper;
pub mod report;
pub mod rows;

pub use experiments::{Measurements, Setup};
pub use outcome::{run_all, run_measured, Outcome};
pub use paper::{PaperResult, PaperResults};
