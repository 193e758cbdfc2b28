//! The pneumatic artificial muscle: contraction (Eq. 4), volume (Eq. 7) and force laws (Eq. 3
//! and the geometric laws it is compared with).
//!
//! Lengths in m, volumes in m³, pressures in Pa (the force laws take the GAUGE pressure),
//! forces in N, contraction as a fraction (0 = rest length, positive when shorter).

use std::f64::consts::PI;

/// Geometry of a McKibben muscle modelled as a zero-wall-thickness cylinder wound by a braid of
/// thread length B with n turns (paper Fig. 8, Eq. 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Rest length L0, unpressurised and unloaded, m (Eq. 4).
    pub rest_length: f64,
    /// Thread length B of one braid fibre, m. Must exceed every length the muscle takes.
    pub thread_length: f64,
    /// Number of turns n of one fibre around the muscle, dimensionless.
    pub turns: f64,
    /// Dead volume of fittings and tubing between valve and muscle, m³ (default 0).
    pub dead_volume: f64,
}

impl Geometry {
    /// A geometry from rest length L0 (m), inner diameter D0 at rest (m) and braid angle
    /// alpha0 at rest (rad, to the long axis): B = L0 / cos(alpha0),
    /// n = B sin(alpha0) / (pi D0).
    pub fn from_rest_shape(rest_length: f64, rest_diameter: f64, rest_braid_angle: f64) -> Self {
        let b = rest_length / rest_braid_angle.cos();
        Geometry {
            rest_length,
            thread_length: b,
            turns: b * rest_braid_angle.sin() / (PI * rest_diameter),
            dead_volume: 0.0,
        }
    }

    /// Eq. (4): contraction eps = (L0 - L) / L0 of a muscle of length `length` (m).
    #[inline]
    pub fn contraction(&self, length: f64) -> f64 {
        (self.rest_length - length) / self.rest_length
    }

    /// Length L = L0 (1 - eps) at contraction `eps`, m.
    #[inline]
    pub fn length(&self, contraction: f64) -> f64 {
        self.rest_length * (1.0 - contraction)
    }

    /// Eq. (7) with cos(alpha) = L / B, plus the dead volume:
    /// V(L) = L (B² - L²) / (4 pi n²) + V_dead, m³. Valid for 0 < L < B.
    #[inline]
    pub fn volume(&self, length: f64) -> f64 {
        let b2 = self.thread_length * self.thread_length;
        length * (b2 - length * length) / (4.0 * PI * self.turns * self.turns) + self.dead_volume
    }

    /// dV/dL = (B² - 3 L²) / (4 pi n²), m² (derivative of Eq. 7).
    #[inline]
    pub fn volume_slope(&self, length: f64) -> f64 {
        let b2 = self.thread_length * self.thread_length;
        (b2 - 3.0 * length * length) / (4.0 * PI * self.turns * self.turns)
    }

    /// Braid angle alpha = acos(L / B) at length `length`, rad.
    pub fn braid_angle(&self, length: f64) -> f64 {
        (length / self.thread_length).clamp(-1.0, 1.0).acos()
    }

    /// Contraction at which the geometric (Chou-Hannaford) force vanishes: 3 L² = B², i.e.
    /// L = B / sqrt(3) (braid angle 54.7 degrees).
    pub fn max_geometric_contraction(&self) -> f64 {
        self.contraction(self.thread_length / 3f64.sqrt())
    }
}

/// Coefficients of Sarosi's force law, Eq. (3), in SI: P in Pa gauge, eps as a fraction.
///
/// F(eps, P) = (a P + b) exp(c eps) + d P eps + e P + f.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SarosiCoefficients {
    /// a, N/Pa.
    pub a: f64,
    /// b, N.
    pub b: f64,
    /// c, dimensionless (per unit contraction).
    pub c: f64,
    /// d, N/Pa (per unit contraction).
    pub d: f64,
    /// e, N/Pa.
    pub e: f64,
    /// f, N.
    pub f: f64,
}

impl SarosiCoefficients {
    /// Converts coefficients given with a pressure unit of `pa_per_unit` pascal (1e5 for bar,
    /// 1e3 for kPa) and a contraction unit of `fraction_per_unit` (0.01 for percent, 1 for a
    /// fraction) to SI.
    pub fn from_units(raw: [f64; 6], pa_per_unit: f64, fraction_per_unit: f64) -> Self {
        let [a, b, c, d, e, f] = raw;
        SarosiCoefficients {
            a: a / pa_per_unit,
            b,
            c: c / fraction_per_unit,
            d: d / (pa_per_unit * fraction_per_unit),
            e: e / pa_per_unit,
            f,
        }
    }

    /// The inverse of [`SarosiCoefficients::from_units`].
    pub fn to_units(&self, pa_per_unit: f64, fraction_per_unit: f64) -> [f64; 6] {
        [
            self.a * pa_per_unit,
            self.b,
            self.c * fraction_per_unit,
            self.d * pa_per_unit * fraction_per_unit,
            self.e * pa_per_unit,
            self.f,
        ]
    }

    /// Eq. (3) without the clamp (N) and its gradient with respect to (a, b, c, d, e, f) in SI:
    /// (P e^{c eps}, e^{c eps}, (a P + b) eps e^{c eps}, P eps, P, 1). One exponential.
    #[inline]
    pub fn raw_force_and_gradient(&self, contraction: f64, gauge_pressure: f64) -> (f64, [f64; 6]) {
        let p = gauge_pressure;
        let ex = (self.c * contraction).exp();
        let lead = self.a * p + self.b;
        let force = lead * ex + self.d * p * contraction + self.e * p + self.f;
        (
            force,
            [p * ex, ex, lead * contraction * ex, p * contraction, p, 1.0],
        )
    }

    /// Eq. (3) solved for the gauge pressure (Pa) that gives `force` (N) at `contraction`:
    /// Eq. (3) is affine in P, F = P (a e^{c eps} + d eps + e) + b e^{c eps} + f, so
    /// P = (F - b e^{c eps} - f) / (a e^{c eps} + d eps + e). None where the slope dF/dP <= 0
    /// (no pressure makes the muscle pull harder there).
    pub fn pressure_for_force(&self, contraction: f64, force: f64) -> Option<f64> {
        let ex = (self.c * contraction).exp();
        let slope = self.a * ex + self.d * contraction + self.e;
        (slope > 0.0).then(|| (force - self.b * ex - self.f) / slope)
    }

    /// Eq. (3) without the clamp, N.
    #[inline]
    pub fn raw_force(&self, contraction: f64, gauge_pressure: f64) -> f64 {
        let p = gauge_pressure;
        (self.a * p + self.b) * (self.c * contraction).exp()
            + self.d * p * contraction
            + self.e * p
            + self.f
    }
}

/// Parameters of the Tondu-Lopez law, `F = pi r0² P [a (1 - k eps)² - b]`,
/// a = 3 / tan²(alpha0), b = 1 / sin²(alpha0) (Tondu and Lopez, IEEE Control Systems 2000).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TonduLopezParameters {
    /// Initial inner radius r0, m.
    pub rest_radius: f64,
    /// Initial braid angle alpha0, rad.
    pub rest_braid_angle: f64,
    /// Correction factor k for the end effects, dimensionless (1 = ideal cylinder).
    pub k: f64,
}

impl TonduLopezParameters {
    /// The law without the clamp, N.
    #[inline]
    pub fn raw_force(&self, contraction: f64, gauge_pressure: f64) -> f64 {
        let (s, c) = self.rest_braid_angle.sin_cos();
        let a = 3.0 * c * c / (s * s);
        let b = 1.0 / (s * s);
        let x = 1.0 - self.k * contraction;
        PI * self.rest_radius * self.rest_radius * gauge_pressure * (a * x * x - b)
    }
}

/// The static force law of a muscle. A muscle cannot push: every variant is clamped at zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ForceLaw {
    /// Sarosi, Eq. (3): F = max((a P + b) exp(c eps) + d P eps + e P + f, 0).
    Sarosi(SarosiCoefficients),
    /// Chou and Hannaford (IEEE Trans. Robot. Autom. 1996), the virtual work of Eq. (7):
    /// F = max(P_gauge (3 L² - B²) / (4 pi n²), 0) = max(-P_gauge dV/dL, 0), from the geometry.
    ChouHannaford,
    /// Tondu and Lopez: F = max(pi r0² P [a (1 - k eps)² - b], 0).
    TonduLopez(TonduLopezParameters),
}

impl ForceLaw {
    /// Force of the law before the clamp, N (may be negative), for `geometry`, contraction `eps`
    /// and gauge pressure (Pa).
    #[inline]
    pub fn raw_force(&self, geometry: &Geometry, contraction: f64, gauge_pressure: f64) -> f64 {
        match self {
            ForceLaw::Sarosi(c) => c.raw_force(contraction, gauge_pressure),
            ForceLaw::ChouHannaford => {
                -gauge_pressure * geometry.volume_slope(geometry.length(contraction))
            }
            ForceLaw::TonduLopez(p) => p.raw_force(contraction, gauge_pressure),
        }
    }

    /// The muscle's tensile force, N, clamped at zero: F = max(raw, 0).
    #[inline]
    pub fn force(&self, geometry: &Geometry, contraction: f64, gauge_pressure: f64) -> f64 {
        self.raw_force(geometry, contraction, gauge_pressure)
            .max(0.0)
    }

    /// Short lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            ForceLaw::Sarosi(_) => "sarosi",
            ForceLaw::ChouHannaford => "chou-hannaford",
            ForceLaw::TonduLopez(_) => "tondu-lopez",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> Geometry {
        Geometry::from_rest_shape(0.25, 0.01, 20f64.to_radians())
    }

    #[test]
    fn contraction_and_length_are_inverse() {
        let g = geometry();
        assert_eq!(g.contraction(0.25), 0.0);
        assert!((g.contraction(0.2) - 0.2).abs() < 1e-15);
        assert!((g.length(g.contraction(0.21)) - 0.21).abs() < 1e-15);
    }

    #[test]
    fn volume_at_rest_is_the_cylinder() {
        // V(L0) = pi D0² / 4 · L0 = pi · 1e-4 / 4 · 0.25 = 1.963495e-5 m³
        let g = geometry();
        assert!((g.volume(0.25) - 1.963495e-5).abs() < 1e-10);
        assert!((g.braid_angle(0.25).to_degrees() - 20.0).abs() < 1e-9);
    }

    #[test]
    fn volume_slope_is_the_derivative_of_the_volume() {
        let g = geometry();
        for l in [0.2, 0.22, 0.25] {
            let h = 1e-7;
            let numeric = (g.volume(l + h) - g.volume(l - h)) / (2.0 * h);
            assert!((numeric - g.volume_slope(l)).abs() < 1e-9 * g.volume_slope(l).abs());
        }
    }

    #[test]
    fn dead_volume_adds_a_constant() {
        let mut g = geometry();
        let v = g.volume(0.23);
        g.dead_volume = 5e-6;
        assert!((g.volume(0.23) - v - 5e-6).abs() < 1e-18);
        assert_eq!(
            Geometry {
                dead_volume: 0.0,
                ..g
            }
            .volume_slope(0.23),
            g.volume_slope(0.23)
        );
    }

    #[test]
    fn chou_hannaford_at_a_hand_computed_point() {
        // B = 1 m, n = 1/sqrt(pi) so 4 pi n² = 4; L = 0.8: 3·0.64 - 1 = 0.92; P = 2e5
        // F = 2e5 · 0.92 / 4 = 46000 N
        let g = Geometry {
            rest_length: 0.9,
            thread_length: 1.0,
            turns: 1.0 / PI.sqrt(),
            dead_volume: 0.0,
        };
        let eps = g.contraction(0.8);
        let f = ForceLaw::ChouHannaford.force(&g, eps, 2e5);
        assert!((f - 46_000.0).abs() < 1e-6);
        // beyond 54.7 degrees it would push: clamped
        let slack = g.contraction(0.5);
        assert_eq!(ForceLaw::ChouHannaford.force(&g, slack, 2e5), 0.0);
        assert!(ForceLaw::ChouHannaford.raw_force(&g, slack, 2e5) < 0.0);
    }

    #[test]
    fn sarosi_at_a_hand_computed_point_and_unit_conversion() {
        // raw coefficients with P in bar and eps in %:
        // a=1, b=2, c=-0.1, d=0.5, e=3, f=-4 at P = 2 bar, eps = 10 %
        // (2 + 2) e^-1 + 0.5·2·10 + 6 - 4 = 4·0.3678794 + 10 + 2 = 13.4715178
        let c = SarosiCoefficients::from_units([1.0, 2.0, -0.1, 0.5, 3.0, -4.0], 1e5, 0.01);
        let f = ForceLaw::Sarosi(c).force(&geometry(), 0.10, 2e5);
        assert!((f - 13.471_517_6).abs() < 1e-6, "f = {f}");
        let back = c.to_units(1e5, 0.01);
        for (x, y) in back.iter().zip([1.0, 2.0, -0.1, 0.5, 3.0, -4.0]) {
            assert!((x - y).abs() < 1e-12);
        }
        // the inverse gives the pressure back
        let p = c.pressure_for_force(0.10, c.raw_force(0.10, 2e5)).unwrap();
        assert!((p - 2e5).abs() < 1e-6, "p = {p}");
        // clamped at zero
        let neg = SarosiCoefficients::from_units([0.0, 0.0, 0.0, 0.0, 0.0, -1.0], 1e5, 0.01);
        assert_eq!(ForceLaw::Sarosi(neg).force(&geometry(), 0.1, 1e5), 0.0);
    }

    #[test]
    fn tondu_lopez_at_rest_matches_its_closed_form() {
        // eps = 0, k = 1: F = pi r0² P (3 cot² a0 - 1/sin² a0); a0 = 30 deg:
        // 3·3 - 4 = 5 -> F = pi · 25e-6 · 3e5 · 5 = 117.81 N
        let p = TonduLopezParameters {
            rest_radius: 0.005,
            rest_braid_angle: 30f64.to_radians(),
            k: 1.0,
        };
        let f = ForceLaw::TonduLopez(p).force(&geometry(), 0.0, 3e5);
        assert!((f - 117.809_724_5).abs() < 1e-6, "f = {f}");
    }
}
