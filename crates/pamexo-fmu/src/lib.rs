//! FMI 2.0 co-simulation export of a pamexo scenario, so Simulink, OpenModelica, FMPy and
//! other FMI importers can run the same compiled model as `pamexo simulate`.
//!
//! - [`vars`]: the FMU's variables (valve inputs, outputs, every numeric scenario key as a
//!   parameter).
//! - [`description`]: `modelDescription.xml` and the `.fmu` archive.
//! - [`instance`]: one instance: parameters applied, state, the co-simulation step.
//! - [`ffi`]: the C interface of FMI 2.0 (`fmi2Instantiate`, `fmi2DoStep`, ...), exported by
//!   this crate's cdylib, which is the FMU's binary.
//!
//! Co-simulation, not model exchange: the plant is stiff where a muscle is nearly empty and its
//! valves switch discontinuously; with co-simulation the FMU steps with pamexo's own solver
//! (DOPRI5 with RODAS4 where a segment turns stiff) and its tolerances, so an importer gets the
//! accuracy of `pamexo simulate` whatever its own integrator. FMI 2.0, not 3.0: it is what
//! FMPy, OpenModelica and Simulink's FMU block all import.
//!
//! # Example
//!
//! The model description of a preset's FMU (`pamexo fmu` writes it with the binary into the
//! `.fmu` archive, [`write_fmu`]):
//!
//! ```
//! let text = pamexo_scenario::presets::text("wrist-paper").unwrap();
//! let scenario = pamexo_scenario::parse(&text, "wrist-paper").unwrap();
//! let xml = pamexo_fmu::model_description(&scenario, &text).unwrap();
//! assert!(xml.contains(r#"name="valve_fe_ext""#) && xml.contains(r#"name="theta_fe""#));
//! assert!(xml.contains(&pamexo_fmu::guid(&text)));
//! ```

pub mod description;
pub mod ffi;
pub mod instance;
pub mod vars;

pub use description::{guid, model_description, write_fmu, MODEL_IDENTIFIER};
pub use instance::Instance;
