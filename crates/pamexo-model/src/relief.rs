//! The pressure relief valve of a muscle (ISO 4414:2010, 5.4.5: a pneumatic system shall be
//! protected against pressures above the maximum working pressure of any part).
//!
//! A direct-acting relief valve on each muscle port vents to atmosphere once the chamber rises
//! above its cracking pressure. Its poppet opens in proportion to the overpressure (a spring
//! with a linear rate), so the open flow area is
//!
//! A(P) = A_full · clamp((P - P_crack) / ΔP_full, 0, 1),
//!
//! with P_crack the cracking pressure (Pa abs), ΔP_full the overpressure at full lift (Pa) and
//! A_full the fully open effective area (m²). The flow through A(P) is the orifice law of
//! Eqs. (1)-(2) from the chamber to atmosphere. It acts in parallel with the directional valve,
//! whatever that valve's state, so trapped air (a blocked valve) is relieved too.

use crate::error::{positive, ModelError};
use crate::gas::Gas;
use crate::orifice::{FlowLaw, Regularisation, Restriction};

/// The relief valve of every muscle (one setting for all).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReliefValve {
    /// Cracking pressure P_crack, Pa abs.
    pub cracking: f64,
    /// Overpressure ΔP_full above cracking at which the valve is fully open, Pa.
    pub full_lift: f64,
    /// Fully open effective area A_full, m².
    pub area: f64,
}

impl ReliefValve {
    /// Checks the setting against the atmosphere (Pa abs).
    pub fn check(&self, atmosphere: f64) -> Result<(), ModelError> {
        if !(self.cracking.is_finite() && self.cracking > atmosphere) {
            return Err(ModelError::range(
                "relief.cracking",
                self.cracking,
                format!("must be finite and above the atmosphere ({atmosphere} Pa)"),
            ));
        }
        positive("relief.full_lift", self.full_lift)?;
        positive("relief.area", self.area)
    }
}

/// A relief valve compiled for the model's gas and temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CompiledRelief {
    pub valve: ReliefValve,
    restriction: Restriction,
}

impl CompiledRelief {
    pub fn new(valve: ReliefValve, gas: &Gas, temperature: f64, reg: Regularisation) -> Self {
        let restriction = Restriction::new(
            &FlowLaw::Orifice {
                effective_area: valve.area,
            },
            gas,
            temperature,
            reg,
        );
        CompiledRelief { valve, restriction }
    }

    /// Mass flow out of a chamber at `pressure` to `atmosphere` (both Pa abs), kg/s (>= 0).
    #[inline]
    pub fn outflow(&self, pressure: f64, atmosphere: f64) -> f64 {
        let lift = ((pressure - self.valve.cracking) / self.valve.full_lift).clamp(0.0, 1.0);
        if lift <= 0.0 {
            return 0.0;
        }
        lift * self.restriction.mass_flow(pressure, atmosphere).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relief() -> CompiledRelief {
        CompiledRelief::new(
            ReliefValve {
                cracking: 6e5,
                full_lift: 300.0,
                area: 0.5e-6,
            },
            &Gas::default(),
            293.15,
            Regularisation::default(),
        )
    }

    #[test]
    fn closed_below_cracking_proportional_in_the_band_full_above() {
        let r = relief();
        assert_eq!(r.outflow(5.99e5, 1e5), 0.0);
        assert_eq!(r.outflow(6e5, 1e5), 0.0);
        let half = r.outflow(6e5 + 150.0, 1e5);
        let full = r.outflow(6e5 + 300.0, 1e5);
        assert!((half / full - 0.5).abs() < 1e-3, "{half} {full}");
        // beyond full lift the area stays A_full: the flow grows only with the pressure (choked)
        let beyond = r.outflow(7e5, 1e5);
        assert!((beyond / full - 7e5 / (6e5 + 300.0)).abs() < 1e-6);
    }

    #[test]
    fn settings_are_checked() {
        let bad = ReliefValve {
            cracking: 0.9e5,
            full_lift: 300.0,
            area: 1e-6,
        };
        assert!(bad
            .check(1e5)
            .unwrap_err()
            .to_string()
            .contains("relief.cracking"));
    }
}
