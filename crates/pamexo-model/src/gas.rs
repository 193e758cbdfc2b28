//! Ideal-gas constants and the flow constants derived from them.
//!
//! The paper's copy lost the digits of Eqs. (1)-(2); `docs/model.md` restores them from gamma and R:
//! b* = (2/(gamma+1))^(gamma/(gamma-1)) = 0.5283,
//! k_s = sqrt(gamma/R · (2/(gamma+1))^((gamma+1)/(gamma-1))) = 0.0404 s·sqrt(K)/m,
//! k_u = sqrt(2 gamma / (R (gamma-1))) = 0.156 s·sqrt(K)/m.
//! Deriving all three from the same gamma and R makes the two branches meet exactly at b*.

/// Properties of the working gas (air by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gas {
    /// Specific gas constant R, J/(kg·K). Air: 287.
    pub gas_constant: f64,
    /// Ratio of specific heats gamma, dimensionless. Air: 1.4.
    pub gamma: f64,
}

impl Default for Gas {
    fn default() -> Self {
        Gas {
            gas_constant: 287.0,
            gamma: 1.4,
        }
    }
}

impl Gas {
    /// Critical pressure ratio b* = (2/(gamma+1))^(gamma/(gamma-1)) of an ideal nozzle
    /// (dimensionless; 0.5283 for air).
    pub fn critical_ratio(&self) -> f64 {
        let g = self.gamma;
        (2.0 / (g + 1.0)).powf(g / (g - 1.0))
    }

    /// Sonic flow constant k_s = sqrt(gamma/R · (2/(gamma+1))^((gamma+1)/(gamma-1))),
    /// in s·sqrt(K)/m (0.0404 for air), Eq. (1).
    pub fn sonic_constant(&self) -> f64 {
        let g = self.gamma;
        (g / self.gas_constant * (2.0 / (g + 1.0)).powf((g + 1.0) / (g - 1.0))).sqrt()
    }

    /// Subsonic flow constant k_u = sqrt(2 gamma / (R (gamma - 1))), in s·sqrt(K)/m
    /// (0.156 for air), Eq. (2).
    pub fn subsonic_constant(&self) -> f64 {
        let g = self.gamma;
        (2.0 * g / (self.gas_constant * (g - 1.0))).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn air_constants_match_the_restored_digits() {
        let air = Gas::default();
        assert!((air.critical_ratio() - 0.5283).abs() < 1e-4);
        assert!((air.sonic_constant() - 0.0404).abs() < 1e-4);
        assert!((air.subsonic_constant() - 0.156).abs() < 1e-3);
    }
}
