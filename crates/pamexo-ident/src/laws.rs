//! The force laws that can be identified, with their parameters in the units reported, bound
//! transforms for the optimiser, analytic gradients and start points.
//!
//! Forces come from `pamexo_model::muscle` (one place per equation); the gradients here are the
//! derivatives of those same formulas and are checked against finite differences in the tests.

use pamexo_model::muscle::TonduLopezParameters;
use pamexo_model::{ForceLaw, Geometry, SarosiCoefficients};
use rand::Rng;
use std::f64::consts::PI;

/// Pascal per bar.
const BAR: f64 = 1e5;

/// A law to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Law {
    /// Eq. (3): F = (a P + b) exp(c eps) + d P eps + e P + f, P in bar gauge and eps in %.
    Sarosi,
    /// Chou-Hannaford: F = P (3 L² - B²) / (4 pi n²), L = L0 (1 - eps); fits B (m) and n
    /// within [`Law::bounds`].
    ChouHannaford,
    /// Tondu-Lopez: F = pi r0² P [a (1 - k eps)² - b], a = 3/tan²(alpha0), b = 1/sin²(alpha0);
    /// fits r0 (m), alpha0 (deg) and k within [`Law::bounds`].
    TonduLopez,
}

/// One parameter: name and unit.
pub type ParamInfo = (&'static str, &'static str);

impl Law {
    /// All laws, in report order.
    pub const ALL: [Law; 3] = [Law::Sarosi, Law::ChouHannaford, Law::TonduLopez];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Law::Sarosi => "sarosi",
            Law::ChouHannaford => "chou-hannaford",
            Law::TonduLopez => "tondu-lopez",
        }
    }

    /// Parses a command-line name.
    pub fn from_name(name: &str) -> Option<Law> {
        Law::ALL.into_iter().find(|l| l.name() == name)
    }

    /// Parameters and their units, in order.
    pub fn params(self) -> &'static [ParamInfo] {
        match self {
            Law::Sarosi => &[
                ("a", "N/bar"),
                ("b", "N"),
                ("c", "1/%"),
                ("d", "N/(bar %)"),
                ("e", "N/bar"),
                ("f", "N"),
            ],
            Law::ChouHannaford => &[("thread_length", "m"), ("turns", "-")],
            Law::TonduLopez => &[
                ("rest_radius", "m"),
                ("rest_braid_angle", "deg"),
                ("k", "-"),
            ],
        }
    }

    /// Number of parameters.
    pub fn len(self) -> usize {
        self.params().len()
    }

    /// Whether the law has no parameters (never).
    pub fn is_empty(self) -> bool {
        false
    }

    /// Whether the law needs the nominal length L0.
    pub fn needs_length(self) -> bool {
        self == Law::ChouHannaford
    }

    /// The model's force law for parameters `theta` (reported units) and nominal length `l0`
    /// (m); the geometry is returned for the geometric law.
    pub fn model_law(self, theta: &[f64], l0: f64) -> (ForceLaw, Geometry) {
        let dummy = Geometry {
            rest_length: l0,
            thread_length: 2.0 * l0,
            turns: 1.0,
            dead_volume: 0.0,
        };
        match self {
            Law::Sarosi => {
                let c = SarosiCoefficients::from_units(
                    [theta[0], theta[1], theta[2], theta[3], theta[4], theta[5]],
                    BAR,
                    0.01,
                );
                (ForceLaw::Sarosi(c), dummy)
            }
            Law::ChouHannaford => (
                ForceLaw::ChouHannaford,
                Geometry {
                    rest_length: l0,
                    thread_length: theta[0],
                    turns: theta[1],
                    dead_volume: 0.0,
                },
            ),
            Law::TonduLopez => (
                ForceLaw::TonduLopez(TonduLopezParameters {
                    rest_radius: theta[0],
                    rest_braid_angle: theta[1].to_radians(),
                    k: theta[2],
                }),
                dummy,
            ),
        }
    }

    /// Unclamped force (N) at contraction `eps` (fraction) and gauge pressure `p` (Pa).
    pub fn force(self, theta: &[f64], l0: f64, eps: f64, p: f64) -> f64 {
        let (law, geometry) = self.model_law(theta, l0);
        law.raw_force(&geometry, eps, p)
    }

    /// Gradient of [`Law::force`] with respect to `theta` (reported units) into `g`.
    pub fn gradient(self, theta: &[f64], l0: f64, eps: f64, p: f64, g: &mut [f64]) {
        self.force_and_gradient(theta, l0, eps, p, g);
    }

    /// [`Law::force`] and, into `g`, its gradient with respect to `theta` (reported units).
    pub fn force_and_gradient(
        self,
        theta: &[f64],
        l0: f64,
        eps: f64,
        p: f64,
        g: &mut [f64],
    ) -> f64 {
        self.compile(theta, l0).force_and_gradient(eps, p, g)
    }

    /// The law at fixed parameters, with the model's law built once for many points.
    pub fn compile(self, theta: &[f64], l0: f64) -> Compiled<'_> {
        let (model, geometry) = self.model_law(theta, l0);
        Compiled {
            law: self,
            theta,
            l0,
            model,
            geometry,
        }
    }

    /// Physical bounds (lo, hi) of each parameter, in reported units; None for an unbounded
    /// law. Chou-Hannaford: L0 < B < 3 L0, 0.5 < n < 20. Tondu-Lopez: 1 mm < r0 < 30 mm,
    /// 5 < alpha0 < 60 degrees (McKibben braids are wound at 15-35 degrees), 0.1 < k < 5.
    pub fn bounds(self, l0: f64) -> Option<Vec<(f64, f64)>> {
        match self {
            Law::Sarosi => None,
            Law::ChouHannaford => Some(vec![(l0, 3.0 * l0), (0.5, 20.0)]),
            Law::TonduLopez => Some(vec![(1e-3, 30e-3), (5.0, 60.0), (0.1, 5.0)]),
        }
    }

    /// Optimiser coordinates z to parameters theta: identity for Sarosi, a logistic map into the
    /// open bounds otherwise, theta = lo + (hi - lo) / (1 + exp(-z)).
    pub fn to_theta(self, z: &[f64], l0: f64, theta: &mut [f64]) {
        match self.bounds(l0) {
            None => theta.copy_from_slice(z),
            Some(b) => {
                for i in 0..theta.len() {
                    let (lo, hi) = b[i];
                    theta[i] = lo + (hi - lo) / (1.0 + (-z[i]).exp());
                }
            }
        }
    }

    /// d theta_i / d z_i (the transforms are per-coordinate).
    pub fn dtheta_dz(self, z: &[f64], l0: f64, d: &mut [f64]) {
        match self.bounds(l0) {
            None => d.iter_mut().for_each(|v| *v = 1.0),
            Some(b) => {
                for i in 0..d.len() {
                    let (lo, hi) = b[i];
                    let s = 1.0 / (1.0 + (-z[i]).exp());
                    d[i] = (hi - lo) * s * (1.0 - s);
                }
            }
        }
    }

    /// Parameters theta to optimiser coordinates z (theta strictly inside the bounds; values on
    /// or outside a bound are pulled just inside).
    pub fn to_z(self, theta: &[f64], l0: f64, z: &mut [f64]) {
        match self.bounds(l0) {
            None => z.copy_from_slice(theta),
            Some(b) => {
                for i in 0..z.len() {
                    let (lo, hi) = b[i];
                    let s = ((theta[i] - lo) / (hi - lo)).clamp(1e-9, 1.0 - 1e-9);
                    z[i] = (s / (1.0 - s)).ln();
                }
            }
        }
    }

    /// Names of the parameters that sit within 1e-6 (relative to the range) of a bound.
    pub fn at_bounds(self, theta: &[f64], l0: f64) -> Vec<&'static str> {
        let Some(b) = self.bounds(l0) else {
            return Vec::new();
        };
        self.params()
            .iter()
            .zip(theta)
            .zip(b)
            .filter(|((_, t), (lo, hi))| {
                let tol = 1e-6 * (hi - lo);
                **t - lo < tol || hi - **t < tol
            })
            .map(|((p, _), _)| p.0)
            .collect()
    }

    /// A start point drawn from `rng` for the map `points` ((eps, p Pa, F N)).
    pub fn start(self, points: &[(f64, f64, f64)], l0: f64, rng: &mut impl Rng) -> Vec<f64> {
        match self {
            Law::Sarosi => {
                // draw c, then the five coefficients that enter linearly by least squares on the
                // points where the muscle pulls
                let c = rng.gen_range(-1.0..-0.01);
                sarosi_linear_start(points, c).unwrap_or_else(|| vec![0.0, 10.0, c, 0.0, 50.0, 0.0])
            }
            Law::ChouHannaford => {
                let alpha: f64 = rng.gen_range(10.0f64..40.0).to_radians();
                let d0 = rng.gen_range(0.004..0.03);
                let g = Geometry::from_rest_shape(l0, d0, alpha);
                vec![g.thread_length, g.turns]
            }
            Law::TonduLopez => vec![
                rng.gen_range(0.002..0.015),
                rng.gen_range(10.0..40.0),
                rng.gen_range(0.5..2.0),
            ],
        }
    }
}

/// A law at fixed parameters (see [`Law::compile`]).
#[derive(Debug, Clone, Copy)]
pub struct Compiled<'a> {
    law: Law,
    theta: &'a [f64],
    l0: f64,
    model: ForceLaw,
    geometry: Geometry,
}

impl Compiled<'_> {
    /// The unclamped force (N) at contraction `eps` and gauge pressure `p` (Pa), and into `g`
    /// its gradient with respect to theta (reported units).
    #[inline]
    pub fn force_and_gradient(&self, eps: f64, p: f64, g: &mut [f64]) -> f64 {
        let (theta, l0) = (self.theta, self.l0);
        match self.law {
            Law::Sarosi => {
                // Eq. (3) and its SI gradient from the model; chain rule to bar and percent:
                // a_SI = a / 1e5, c_SI = 100 c, d_SI = d / 1e3, e_SI = e / 1e5
                let ForceLaw::Sarosi(c) = self.model else {
                    unreachable!("Law::Sarosi compiles to ForceLaw::Sarosi")
                };
                let (force, si) = c.raw_force_and_gradient(eps, p);
                const UNIT: [f64; 6] = [1.0 / BAR, 1.0, 100.0, 1.0 / (BAR * 0.01), 1.0 / BAR, 1.0];
                for i in 0..6 {
                    g[i] = si[i] * UNIT[i];
                }
                force
            }
            Law::ChouHannaford => {
                let force = self.model.raw_force(&self.geometry, eps, p);
                let (b, n) = (theta[0], theta[1]);
                let l = l0 * (1.0 - eps);
                let q = 4.0 * PI * n * n;
                g[0] = -2.0 * b * p / q;
                g[1] = -2.0 * p * (3.0 * l * l - b * b) / (q * n);
                force
            }
            Law::TonduLopez => {
                let force = self.model.raw_force(&self.geometry, eps, p);
                let (r0, alpha, k) = (theta[0], theta[1].to_radians(), theta[2]);
                let (s, c) = alpha.sin_cos();
                let cot = c / s;
                let csc2 = 1.0 / (s * s);
                let a = 3.0 * cot * cot;
                let b = csc2;
                let x = 1.0 - k * eps;
                let area = PI * r0 * r0 * p;
                g[0] = 2.0 * PI * r0 * p * (a * x * x - b);
                let da = -6.0 * cot * csc2;
                let db = -2.0 * csc2 * cot;
                g[1] = area * (x * x * da - db) * PI / 180.0;
                g[2] = area * a * 2.0 * x * (-eps);
                force
            }
        }
    }
}

/// Linear least squares for a, b, d, e, f of Eq. (3) at fixed c, on the points with F > 0.
fn sarosi_linear_start(points: &[(f64, f64, f64)], c: f64) -> Option<Vec<f64>> {
    const N: usize = 5;
    let mut ata = [0.0; N * N];
    let mut atb = [0.0; N];
    let mut count = 0;
    for &(eps, p, f) in points.iter().filter(|q| q.2 > 0.0) {
        let (pu, eu) = (p / BAR, 100.0 * eps);
        let ex = (c * eu).exp();
        let row = [pu * ex, ex, pu * eu, pu, 1.0];
        for i in 0..N {
            atb[i] += row[i] * f;
            for j in 0..N {
                ata[i * N + j] += row[i] * row[j];
            }
        }
        count += 1;
    }
    if count < N {
        return None;
    }
    // a little ridge keeps collinear starts solvable
    let tr: f64 = (0..N).map(|i| ata[i * N + i]).sum::<f64>() / N as f64;
    for i in 0..N {
        ata[i * N + i] += 1e-10 * tr;
    }
    if !crate::linalg::cholesky(&mut ata, N) {
        return None;
    }
    crate::linalg::cholesky_solve(&ata, N, &mut atb);
    Some(vec![atb[0], atb[1], c, atb[2], atb[3], atb[4]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradients_match_finite_differences_of_the_model_forces() {
        let cases: [(Law, Vec<f64>); 3] = [
            (Law::Sarosi, vec![-2.4, 164.9, -0.43, -2.9, 91.4, -200.7]),
            (Law::ChouHannaford, vec![0.27, 2.9]),
            (Law::TonduLopez, vec![0.006, 25.0, 1.3]),
        ];
        for (law, theta) in cases {
            for (eps, p) in [(0.05, 3e5), (0.15, 5.5e5), (0.0, 1e5)] {
                let mut g = vec![0.0; law.len()];
                law.gradient(&theta, 0.25, eps, p, &mut g);
                for i in 0..law.len() {
                    let h = 1e-6 * theta[i].abs().max(1e-3);
                    let mut up = theta.clone();
                    up[i] += h;
                    let mut dn = theta.clone();
                    dn[i] -= h;
                    let fd =
                        (law.force(&up, 0.25, eps, p) - law.force(&dn, 0.25, eps, p)) / (2.0 * h);
                    let tol = 1e-6 * fd.abs().max(1.0);
                    assert!(
                        (fd - g[i]).abs() < tol,
                        "{law:?} param {i} at ({eps}, {p}): {fd} vs {}",
                        g[i]
                    );
                }
            }
        }
    }

    #[test]
    fn transforms_round_trip_and_respect_bounds() {
        for (law, theta) in [
            (Law::ChouHannaford, vec![0.27, 2.9]),
            (Law::TonduLopez, vec![0.006, 25.0, 1.3]),
        ] {
            let mut z = vec![0.0; law.len()];
            law.to_z(&theta, 0.25, &mut z);
            let mut back = vec![0.0; law.len()];
            law.to_theta(&z, 0.25, &mut back);
            for (a, b) in theta.iter().zip(&back) {
                assert!((a - b).abs() < 1e-12 * a.abs());
            }
            for zz in [-30.0, 30.0] {
                let mut far = vec![0.0; law.len()];
                law.to_theta(&vec![zz; law.len()], 0.25, &mut far);
                for (v, (lo, hi)) in far.iter().zip(law.bounds(0.25).unwrap()) {
                    assert!(*v >= lo && *v <= hi);
                }
                assert_eq!(law.at_bounds(&far, 0.25).len(), law.len());
            }
            assert!(law.at_bounds(&theta, 0.25).is_empty());
        }
    }
}
