//! Reproduction of the paper's Sect. 7 with pamexo: the experiments and their readings
//! ([`experiments`]), one function per paper row ([`rows`]), the paper's numbers and the
//! tolerance rules ([`paper`]), the figures with the paper's values marked ([`outcome`]), the
//! global calibration ([`calibrate`]), the evidence for the rows still missed ([`evidence`]),
//! and the report files ([`report`]).

pub mod calibrate;
pub mod evidence;
pub mod experiments;
pub mod figures;
pub mod outcome;
pub mod paper;
pub mod report;
pub mod rows;

pub use experiments::{Measurements, Setup};
pub use outcome::{run_all, Outcome};
pub use paper::{PaperResult, PaperResults};
