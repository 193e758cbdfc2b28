//! Therapy on a PAM-driven wrist exoskeleton: patient profiles ([`profile`]), requests and the
//! planner that turns them into simulated, ranked settings of mode 1 or mode 2 ([`planner`]), a
//! safety supervisor that sits between the schedule or controller and the valves ([`supervisor`]),
//! a plant interface with a simulated plant and fault injection ([`plant`]), and supervised
//! session runs of therapy protocols ([`session`]) paced, on hardware, by a fixed-period
//! scheduler with deadline accounting ([`realtime`]).
//!
//! The torque on the wrist must never exceed the profile's limit (4 N·m by default, the paper's
//! Sect. 2), and no muscle may pull harder than [`DEVICE_FORCE_LIMIT_N`], the force the paper's
//! stress analysis checked the U-shaped joints for.
//!
//! # Example
//!
//! A plant stepped through the supervisor (what Python's `pamexo.Plant` does): the command
//! passes while it is safe.
//!
//! ```
//! use pamexo_model::ValveState::{Block, Exhaust};
//! use pamexo_therapy::stepper::Stepper;
//! use pamexo_therapy::Profile;
//!
//! let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
//! let mut plant = Stepper::simulated(&scenario, Profile::load("passive").unwrap(), 1e-3).unwrap();
//! let step = plant.step(&[Exhaust, Block, Block, Block], 0.1).unwrap();
//! assert!(step.events.is_empty() && step.breaches.is_empty());
//! assert!(step.sensors.angle[0] < 0.0); // flexing
//! ```

pub mod envelope;
pub mod error;
pub mod ledger;
pub mod link;
pub mod planner;
pub mod plant;
pub mod preflight;
pub mod profile;
pub mod realtime;
pub mod record;
pub mod sensors;
pub mod session;
pub mod stepper;
pub mod supervisor;
pub mod vent;

pub use error::{InputError, TherapyError};

/// The wrist's muscles, in the order of protocol files and traces.
pub const MUSCLES: [&str; 4] = ["fe_ext", "fe_flex", "ru_uln", "ru_rad"];
pub use profile::Profile;

/// The device's own force limit per muscle, N: the paper's stress analysis loads the U-shaped
/// joint with 300 N (66.5 MPa against the 70 MPa yield of PLA+, Sect. 2.2).
pub const DEVICE_FORCE_LIMIT_N: f64 = 300.0;

/// The largest leak of the device's fault model, m² (0.7 mm²): the effective area of a leak
/// from one muscle to atmosphere that the supervisor is shown to hold on every built-in profile
/// and on a wrist without stiffness with a 1 N·m limit, in any muscle, at any phase and at
/// every period (`examples/leak_limits.rs` computes it: the least is 0.71 to 0.84 mm², the
/// stiff profile's flexor leaking during a hold, where the wrist's own stiffness swings it
/// back faster than any valve can brake; docs/therapy.md, "Leaks"). A hose that comes off its
/// fitting (about 5 to 13 mm², the bore of a 2.5 to 4 mm hose) is larger: the device's fault model
/// assumes hoses secured at both ends, and a protocol's `leak` fault is accepted up to this
/// size only.
pub const MAX_LEAK_AREA: f64 = MAX_LEAK_MM2 * 1e-6;

/// [`MAX_LEAK_AREA`] in mm², as protocol files give it.
pub const MAX_LEAK_MM2: f64 = 0.7;

/// How far above the profile's largest pressure a muscle may go before it counts as a breach,
/// Pa (5 mbar): a muscle charged to its supply rises a little above it when the joint
/// compresses it; the relief valves (cracking at the largest pressure, fully open 3 mbar above)
/// keep it within this margin.
pub const PRESSURE_MARGIN_PA: f64 = 500.0;

/// Share of the torque limit kept free (2 %): plans stay within 98 % of the limit and the
/// supervisor trips above 99 %, so the last 1 % absorbs what a fault the model does not see
/// (a leak below the detection floor) adds within one period.
pub const TORQUE_GUARD: f64 = 0.02;
