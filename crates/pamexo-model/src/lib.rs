//! Pure physics of joints driven by pneumatic artificial muscles (PAMs).
//!
//! The equations are those of the wrist exoskeleton paper (`Development of an exoskeleton for
//! wrist-joint rehabilitation`, Sect. 3) with the conventions of the project's `docs/model.md`:
//!
//! | module | element | paper |
//! |---|---|---|
//! | [`gas`] | ideal-gas constants, derived flow constants | Eqs. (1)-(2) constants |
//! | [`orifice`] | mass flow through a restriction (C·A orifice, ISO 6358) | Eqs. (1)-(2) |
//! | [`valve`] | 5/3 directional valve state, one-way flow control valve | Sect. 2.3, 3.1 |
//! | [`chamber`] | pressure dynamics of a muscle chamber | Eqs. (5)-(6) |
//! | [`muscle`] | contraction, volume and force laws | Eqs. (3), (4), (7) |
//! | [`joint`] | rotational joint dynamics | Eqs. (8), (11) |
//! | [`passive`] | the patient's passive wrist moment over both angles | beyond Eq. (11): Formica et al. 2012, Delp et al. 1996 |
//! | [`relief`] | pressure relief valve on each muscle | ISO 4414, 5.4.5 |
//! | [`model`] | compiled, immutable [`Model`] and the right-hand side | all of the above |
//!
//! Everything here is SI: Pa (absolute unless a name says gauge), m, m³, kg, s, K, N, N·m, rad.
//! Nothing allocates in the right-hand side ([`Model::rhs`]); the model holds no mutable state.
//!
//! # Example
//!
//! The paper's orifice law (Eqs. 1-2) for 0.4 mm² between a 6 bar supply and a muscle at 1 bar:
//! choked flow, `m_dot = k_s C A p_u / sqrt(T)`.
//!
//! ```
//! use pamexo_model::orifice::{FlowLaw, Regularisation, Restriction};
//! use pamexo_model::Gas;
//!
//! let law = FlowLaw::Orifice { effective_area: 0.4e-6 };
//! let orifice = Restriction::new(&law, &Gas::default(), 293.15, Regularisation::default());
//! let m_dot = orifice.mass_flow(6e5, 1e5); // kg/s, from the supply into the muscle
//! let expected = Gas::default().sonic_constant() * 0.4e-6 * 6e5 / 293.15f64.sqrt();
//! assert!((m_dot - expected).abs() < 1e-15);
//! ```

pub mod chamber;
pub mod error;
pub mod gas;
pub mod joint;
pub mod model;
pub mod muscle;
pub mod orifice;
pub mod passive;
pub mod relief;
pub mod valve;

pub use error::ModelError;
pub use gas::Gas;
pub use joint::Joint;
pub use model::{
    Environment, Model, MuscleSpec, Observation, Polytropic, MAX_DOF, MAX_MUSCLES, MAX_STATE,
};
pub use muscle::{ForceLaw, Geometry, SarosiCoefficients};
pub use orifice::{FlowLaw, Regularisation};
pub use passive::{EndRange, PassiveWrist, Side};
pub use relief::ReliefValve;
pub use valve::{FlowControlValve, ValveState};

/// One bar in pascal.
pub const BAR: f64 = 1.0e5;
