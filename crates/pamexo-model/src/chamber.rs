//! Pressure dynamics of a muscle chamber, Eqs. (5)-(6) of the paper, written once with a
//! polytropic index k (`docs/model.md`):
//!
//! dP/dt = k · R T / V · m_dot - k · P / V · dV/dt   [Pa/s]
//!
//! with P the absolute pressure (Pa), V the volume (m³), m_dot the net mass flow into the
//! chamber (kg/s), R (J/(kg·K)) and T (K) constant. k = gamma reproduces Eq. (5) (adiabatic
//! charging), k = 1 Eq. (6) (isothermal discharging).

use crate::valve::ValveState;

/// Polytropic indices by flow situation (dimensionless).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolytropicIndices {
    /// While air flows in (m_dot > 0): gamma in the paper, Eq. (5).
    pub charging: f64,
    /// While air flows out (m_dot < 0): 1 in the paper, Eq. (6).
    pub discharging: f64,
    /// While the valve is blocked (m_dot = 0): 1 by default (slow motion, isothermal).
    pub blocked: f64,
}

impl PolytropicIndices {
    /// The paper's choice for `gamma`, with an isothermal blocked chamber.
    pub fn paper(gamma: f64) -> Self {
        PolytropicIndices {
            charging: gamma,
            discharging: 1.0,
            blocked: 1.0,
        }
    }

    /// The index in effect for a valve state and a mass flow into the chamber (kg/s).
    /// A flowing valve whose flow is exactly zero (at equilibrium) counts as blocked.
    #[inline]
    pub fn select(&self, state: ValveState, mass_flow_in: f64) -> f64 {
        match state {
            ValveState::Block => self.blocked,
            _ if mass_flow_in > 0.0 => self.charging,
            _ if mass_flow_in < 0.0 => self.discharging,
            _ => self.blocked,
        }
    }
}

/// Eqs. (5)-(6): rate of change of the absolute pressure, Pa/s.
///
/// `k` polytropic index, `rt` = R·T (J/kg), `volume` m³ (> 0), `mass_flow_in` kg/s,
/// `pressure` Pa abs, `volume_rate` m³/s.
#[inline]
pub fn pressure_rate(
    k: f64,
    rt: f64,
    volume: f64,
    mass_flow_in: f64,
    pressure: f64,
    volume_rate: f64,
) -> f64 {
    k * (rt * mass_flow_in - pressure * volume_rate) / volume
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isothermal_fill_of_a_fixed_volume() {
        // 1 g/s into 1 l at 293.15 K, k = 1: dP/dt = 287 · 293.15 · 1e-3 / 1e-3 = 84134 Pa/s
        let rate = pressure_rate(1.0, 287.0 * 293.15, 1e-3, 1e-3, 2e5, 0.0);
        assert!((rate - 84_134.05).abs() < 1e-6);
    }

    #[test]
    fn adiabatic_compression_without_flow() {
        // dP/P = -k dV/V: P = 5e5, V = 2e-5, dV/dt = -1e-6 m³/s, k = 1.4 -> 35000 Pa/s
        let rate = pressure_rate(1.4, 287.0 * 293.15, 2e-5, 0.0, 5e5, -1e-6);
        assert!((rate - 35_000.0).abs() < 1e-9);
    }

    #[test]
    fn index_follows_the_flow_direction() {
        let k = PolytropicIndices::paper(1.4);
        assert_eq!(k.select(ValveState::Charge, 1e-4), 1.4);
        assert_eq!(k.select(ValveState::Exhaust, -1e-4), 1.0);
        // flow reversed through the charging path (muscle above supply) is a discharge
        assert_eq!(k.select(ValveState::Charge, -1e-4), 1.0);
        assert_eq!(k.select(ValveState::Block, 0.0), 1.0);
    }
}
