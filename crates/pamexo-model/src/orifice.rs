//! Mass flow through a pneumatic restriction: the paper's orifice law (Eqs. 1-2) and ISO 6358.
//!
//! Both laws are written as `m_dot = G · p_u · phi(r)`, with p_u the upstream absolute pressure
//! (Pa), r = p_d / p_u the pressure ratio and G a gain fixed at compile time (the temperature is
//! constant in this model). Flow goes from the higher to the lower pressure; [`Restriction::mass_flow`]
//! returns it signed.
//!
//! # Regularisation near equilibrium
//! As r -> 1 both subsonic branches have an infinite slope d m_dot / d r, which makes the ODE
//! non-Lipschitz and stalls adaptive solvers as a chamber approaches its source pressure.
//! [`Regularisation::Linear`] replaces phi above a ratio r_lin (default 0.9999) by the straight line
//! that matches phi(r_lin) and is zero at r = 1: phi(r) = phi(r_lin) (1 - r) / (1 - r_lin).
//! It is continuous, changes the flow only within 0.01 % of equilibrium and can be switched off.

use crate::gas::Gas;

/// Reference density of ISO 8778 standard air, kg/m³ (293.15 K, 1 bar abs, 65 % RH).
pub const ISO_RHO0: f64 = 1.185;
/// Reference temperature of ISO 6358 / ISO 8778, K.
pub const ISO_T0: f64 = 293.15;

/// A restriction's flow law, with its SI parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FlowLaw {
    /// The paper's Eqs. (1)-(2): sonic for r <= b*,
    /// `m_dot = k_s · CA · p_u / sqrt(T_u)`; subsonic for r > b*,
    /// `m_dot = k_u · CA · p_u / sqrt(T_u) · r^(1/gamma) · sqrt(1 - r^((gamma-1)/gamma))`.
    Orifice {
        /// Effective area C·A (discharge coefficient times area), m².
        effective_area: f64,
    },
    /// ISO 6358: `m_dot = C · p_u · rho0 · sqrt(T0 / T_u)` for r <= b and
    /// `... · sqrt(1 - ((r - b) / (1 - b))²)` for r > b.
    Iso6358 {
        /// Sonic conductance C, m³/(s·Pa).
        sonic_conductance: f64,
        /// Critical pressure ratio b, dimensionless, 0 <= b < 1.
        critical_ratio: f64,
    },
}

/// How the subsonic branch is treated near r = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regularisation {
    /// The exact law (infinite slope at r = 1).
    Off,
    /// Linear in (1 - r) above `ratio` (0 < ratio < 1), matching the exact law at `ratio`.
    Linear {
        /// The ratio r_lin above which the law is linear.
        ratio: f64,
    },
}

impl Default for Regularisation {
    fn default() -> Self {
        Regularisation::Linear { ratio: 0.9999 }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Orifice {
        b_star: f64,
        k_s: f64,
        k_u: f64,
        gm1_over_gamma: f64,
    },
    Iso {
        b: f64,
    },
}

/// A compiled restriction: a [`FlowLaw`] with the gas, the temperature and the regularisation
/// folded into constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Restriction {
    gain: f64,
    shape: Shape,
    r_lin: f64,
    lin_slope: f64,
}

impl Restriction {
    /// Compiles `law` for `gas` at the upstream temperature `temperature` (K).
    pub fn new(law: &FlowLaw, gas: &Gas, temperature: f64, regularisation: Regularisation) -> Self {
        let (gain, shape) = match *law {
            FlowLaw::Orifice { effective_area } => (
                effective_area / temperature.sqrt(),
                Shape::Orifice {
                    b_star: gas.critical_ratio(),
                    k_s: gas.sonic_constant(),
                    k_u: gas.subsonic_constant(),
                    gm1_over_gamma: (gas.gamma - 1.0) / gas.gamma,
                },
            ),
            FlowLaw::Iso6358 {
                sonic_conductance,
                critical_ratio,
            } => (
                sonic_conductance * ISO_RHO0 * (ISO_T0 / temperature).sqrt(),
                Shape::Iso { b: critical_ratio },
            ),
        };
        let mut restriction = Restriction {
            gain,
            shape,
            r_lin: 1.0,
            lin_slope: 0.0,
        };
        if let Regularisation::Linear { ratio } = regularisation {
            restriction.lin_slope = restriction.exact_shape(ratio) / (1.0 - ratio);
            restriction.r_lin = ratio;
        }
        restriction
    }

    /// The exact dimensionless law phi(r), 0 <= r <= 1 (for the orifice it carries k_s / k_u,
    /// in s·sqrt(K)/m).
    fn exact_shape(&self, r: f64) -> f64 {
        match self.shape {
            Shape::Orifice {
                b_star,
                k_s,
                k_u,
                gm1_over_gamma,
            } => {
                if r <= b_star {
                    k_s
                } else {
                    // u = r^((gamma-1)/gamma); r^(1/gamma) = r / u since 1/gamma = 1 - (gamma-1)/gamma
                    let u = (gm1_over_gamma * r.ln()).exp();
                    k_u * (r / u) * (1.0 - u).max(0.0).sqrt()
                }
            }
            Shape::Iso { b } => {
                if r <= b {
                    1.0
                } else {
                    let x = (r - b) / (1.0 - b);
                    (1.0 - x * x).max(0.0).sqrt()
                }
            }
        }
    }

    /// phi(r) with the regularisation applied.
    #[inline]
    fn shape(&self, r: f64) -> f64 {
        if r > self.r_lin {
            self.lin_slope * (1.0 - r)
        } else {
            self.exact_shape(r)
        }
    }

    /// Signed mass flow (kg/s) from side `a` to side `b`, absolute pressures in Pa.
    /// Positive when p_a > p_b; zero when they are equal.
    #[inline]
    pub fn mass_flow(&self, p_a: f64, p_b: f64) -> f64 {
        if p_a >= p_b {
            if p_a <= 0.0 {
                return 0.0;
            }
            self.gain * p_a * self.shape(p_b / p_a)
        } else {
            if p_b <= 0.0 {
                return 0.0;
            }
            -self.gain * p_b * self.shape(p_a / p_b)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: f64 = 293.15;

    fn orifice(reg: Regularisation) -> Restriction {
        Restriction::new(
            &FlowLaw::Orifice {
                effective_area: 1e-6,
            },
            &Gas::default(),
            T,
            reg,
        )
    }

    #[test]
    fn sonic_orifice_flow_at_a_hand_computed_point() {
        // 6 bar into 1 bar: r = 0.1667 < b*, m = 0.0404184 · 1e-6 · 6e5 / sqrt(293.15) = 1.41640e-3
        let m = orifice(Regularisation::Off).mass_flow(6e5, 1e5);
        let expected = Gas::default().sonic_constant() * 1e-6 * 6e5 / T.sqrt();
        assert!((m - expected).abs() < 1e-15);
        assert!((m - 1.41640e-3).abs() < 1e-8, "m = {m}");
    }

    #[test]
    fn subsonic_orifice_flow_at_a_hand_computed_point() {
        // r = 0.8: 0.156 · 1e-6 · 5e5 / sqrt(293.15) · 0.8^(1/1.4) · sqrt(1 - 0.8^(0.4/1.4))
        let m = orifice(Regularisation::Off).mass_flow(5e5, 4e5);
        let g = Gas::default();
        let r: f64 = 0.8;
        let expected = g.subsonic_constant() * 1e-6 * 5e5 / T.sqrt()
            * r.powf(1.0 / 1.4)
            * (1.0 - r.powf(0.4 / 1.4)).sqrt();
        assert!((m - expected).abs() < 1e-15 * expected.max(1.0));
        // the same number worked by hand: 0.156174·1e-6·5e5/17.1216·0.852665·0.248527 = 9.6646e-4
        assert!((m - 9.6646e-4).abs() < 1e-8, "m = {m}");
    }

    #[test]
    fn both_orifice_branches_meet_at_the_critical_ratio() {
        let r = orifice(Regularisation::Off);
        let b = Gas::default().critical_ratio();
        let below = r.mass_flow(1e5, 1e5 * b * (1.0 - 1e-12));
        let above = r.mass_flow(1e5, 1e5 * b * (1.0 + 1e-12));
        assert!((below - above).abs() < 1e-9 * below, "{below} vs {above}");
    }

    #[test]
    fn iso_branches_meet_at_b_and_flow_vanishes_at_equal_pressures() {
        let r = Restriction::new(
            &FlowLaw::Iso6358 {
                sonic_conductance: 1e-9,
                critical_ratio: 0.3,
            },
            &Gas::default(),
            T,
            Regularisation::Off,
        );
        let below = r.mass_flow(6e5, 6e5 * 0.3 * (1.0 - 1e-12));
        let above = r.mass_flow(6e5, 6e5 * 0.3 * (1.0 + 1e-12));
        assert!((below - above).abs() < 1e-9 * below);
        // sonic value by hand: 1e-9 · 6e5 · 1.185 · 1 = 7.11e-4 kg/s
        assert!((below - 7.11e-4).abs() < 1e-9);
        assert_eq!(r.mass_flow(6e5, 6e5), 0.0);
    }

    #[test]
    fn flow_changes_sign_when_the_pressures_swap() {
        for reg in [Regularisation::Off, Regularisation::default()] {
            let r = orifice(reg);
            for (a, b) in [(6e5, 1e5), (5e5, 4.9e5), (2e5, 1.9999e5)] {
                let forward = r.mass_flow(a, b);
                let backward = r.mass_flow(b, a);
                assert!(forward > 0.0);
                assert_eq!(forward, -backward);
            }
        }
    }

    #[test]
    fn regularisation_is_continuous_and_only_acts_near_equilibrium() {
        let exact = orifice(Regularisation::Off);
        let reg = orifice(Regularisation::default());
        // identical below r_lin
        for r in [0.1, 0.5, 0.9, 0.9998] {
            assert_eq!(exact.mass_flow(1e5, 1e5 * r), reg.mass_flow(1e5, 1e5 * r));
        }
        // continuous at r_lin: across +-1e-12 the exact law itself changes by about
        // 1e-12 / (1 - r_lin) = 1e-8 of its value (its slope is steep there)
        let at = 0.9999;
        let a = reg.mass_flow(1e5, 1e5 * (at - 1e-12));
        let b = reg.mass_flow(1e5, 1e5 * (at + 1e-12));
        assert!((a - b).abs() < 1e-7 * a, "{a} vs {b}");
        // above r_lin it is below the exact law (the exact one is concave there) and never
        // more than the exact flow at r_lin
        for r in [0.99991, 0.99995, 0.99999] {
            let e = exact.mass_flow(1e5, 1e5 * r);
            let g = reg.mass_flow(1e5, 1e5 * r);
            assert!(g <= e && g > 0.0, "r = {r}: {g} vs {e}");
            assert!(e <= exact.mass_flow(1e5, 1e5 * at));
        }
        assert_eq!(reg.mass_flow(1e5, 1e5), 0.0);
    }
}
