//! Identification of muscle force laws from measured force maps (paper Sect. 7.1, Fig. 16).
//!
//! [`data`] reads a force map (CSV with units in the column names), [`laws`] holds the laws
//! that can be fitted (Sarosi's Eq. (3), Chou-Hannaford, Tondu-Lopez) with analytic gradients,
//! [`lm`] is a Levenberg-Marquardt solver and [`mod@fit`] runs the seeded multi-start fit and its
//! statistics (standard errors, 95 % intervals, R, R², AIC, conditioning).
//!
//! Real maps hold many zero forces where the muscle is slack. The fitted model is the clamped law
//! F = max(model, 0): a zero measurement where the model is negative has zero residual and zero
//! gradient (the muscle is slack in both), one where the model is positive pulls it down. So
//! slack points neither bias the fit upwards (as fitting the unclamped law to zeros would) nor are
//! thrown away.
//!
//! # Example
//!
//! The Sarosi law (the paper's Eq. 3) fitted to the shipped DMSP-10-250 force map:
//!
//! ```
//! use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
//! use pamexo_ident::{fit, FitOptions, Law};
//!
//! let map = ForceMap::parse(BUILTIN_CSV, "dmsp-10-250", None).unwrap();
//! let r = fit(&map, Law::Sarosi, &FitOptions::default()).unwrap();
//! assert!(r.r2 > 0.999);
//! for e in &r.estimates {
//!     println!("{} = {} {} (95 %: {:?})", e.name, e.value, e.unit, e.ci95);
//! }
//! ```

pub mod data;
pub mod fit;
pub mod json;
pub mod laws;
pub mod linalg;
pub mod lm;

pub use data::{DataError, ForceMap, Point};
pub use fit::FitError;
pub use fit::{fit, FitOptions, FitResult};
pub use laws::Law;
