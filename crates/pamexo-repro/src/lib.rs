//! Reproduction of the paper's Sect. 7 with pamexo: the experiments ([`experiments`]), the
//! paper's numbers and the tolerance rules ([`paper`]), calibration of scenario parameters by
//! weighted least squares ([`calibrate`]), and the report ([`report`]).

pub mod calibrate;
pub mod experiments;
pub mod figures;
pub mod paper;
pub mod report;

pub use experiments::{run_all, Outcome, Setup};
pub use paper::{PaperResult, PaperResults};
