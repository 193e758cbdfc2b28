//! RODAS4: the stiffly accurate, L-stable Rosenbrock method of order 4 (embedded order 3) with
//! six stages of Hairer and Wanner, "Solving Ordinary Differential Equations II", 2nd ed.,
//! Sect. VI.4 (code RODAS), in the formulation
//!
//! G = I / (h γ) - J,   Y_i = y + Σ_{j<i} a_ij K_j,
//! G K_i = f(Y_i) + Σ_{j<i} (c_ij / h) K_j,   y_1 = y + Σ m_j K_j,   err = K_6,
//!
//! for an autonomous right-hand side (a segment of a piecewise-constant problem). The Jacobian J
//! is formed by forward differences (the state has at most 8 slots) once per step and kept when
//! a step is rejected; G is factored by LU with partial pivoting. Output between steps is the
//! cubic Hermite interpolant of y and f at both ends (order 4 like the method). It is made for
//! the stiff cases the explicit method cannot take: the exact flow law near equilibrium, where
//! the flow's slope is unbounded.

#![allow(clippy::needless_range_loop)] // the stage loops read like the method's tableau

use super::{
    begin_segment, emit_step, hermite, next_step, non_finite, OdeSystem, SegmentEnd, Sink, Stats,
    Tolerances,
};
use crate::integrate::dopri5::StepFailure;

const GAMMA: f64 = 0.25;
/// a_ij, row-wise below the diagonal.
const A: [[f64; 5]; 6] = [
    [0.0; 5],
    [1.544, 0.0, 0.0, 0.0, 0.0],
    [
        0.946_678_528_081_582_6,
        0.255_701_169_898_328_4,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.314_825_187_068_521,
        2.896_124_015_972_201,
        0.998_641_913_997_781_7,
        0.0,
        0.0,
    ],
    [
        1.221_224_509_226_641,
        6.019_134_481_288_629,
        12.537_083_329_320_87,
        -0.687_886_036_105_895,
        0.0,
    ],
    [
        1.221_224_509_226_641,
        6.019_134_481_288_629,
        12.537_083_329_320_87,
        -0.687_886_036_105_895,
        1.0,
    ],
];
/// c_ij, row-wise below the diagonal.
const C: [[f64; 5]; 6] = [
    [0.0; 5],
    [-5.6688, 0.0, 0.0, 0.0, 0.0],
    [
        -2.430_093_356_833_875,
        -0.206_359_915_709_191_5,
        0.0,
        0.0,
        0.0,
    ],
    [
        -0.107_352_905_815_137_5,
        -9.594_562_251_023_355,
        -20.470_286_148_096_16,
        0.0,
        0.0,
    ],
    [
        7.496_443_313_967_647,
        -10.246_804_314_643_52,
        -33.999_903_528_199_05,
        11.708_908_932_061_6,
        0.0,
    ],
    [
        8.083_246_795_921_522,
        -7.981_132_988_064_893,
        -31.521_594_328_743_71,
        16.319_305_431_231_36,
        -6.058_818_238_834_054,
    ],
];
/// m_j: the new solution.
const M: [f64; 6] = [
    1.221_224_509_226_641,
    6.019_134_481_288_629,
    12.537_083_329_320_87,
    -0.687_886_036_105_895,
    1.0,
    1.0,
];

const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 6.0;

/// The RODAS4 integrator with its workspace.
#[derive(Debug, Clone)]
pub struct Rodas4 {
    tol: Tolerances,
    /// Largest step, s.
    pub max_step: f64,
    /// Step budget per segment.
    pub max_steps: usize,
    k: [Vec<f64>; 6],
    f0: Vec<f64>,
    f1: Vec<f64>,
    ys: Vec<f64>,
    rhs: Vec<f64>,
    y_new: Vec<f64>,
    out: Vec<f64>,
    jac: Vec<f64>,
    lu: Vec<f64>,
    piv: Vec<usize>,
    /// Run counters.
    pub stats: Stats,
}

impl Rodas4 {
    /// An integrator for systems of dimension `n` with tolerances `tol`.
    pub fn new(n: usize, tol: Tolerances) -> Self {
        let v = || vec![0.0; n];
        Rodas4 {
            tol,
            max_step: f64::INFINITY,
            max_steps: 1_000_000,
            k: [v(), v(), v(), v(), v(), v()],
            f0: v(),
            f1: v(),
            ys: v(),
            rhs: v(),
            y_new: v(),
            out: v(),
            jac: vec![0.0; n * n],
            lu: vec![0.0; n * n],
            piv: vec![0; n],
            stats: Stats::default(),
        }
    }

    #[inline]
    fn scale(&self, i: usize, a: f64, b: f64) -> f64 {
        self.tol.atol[i] + self.tol.rtol * a.abs().max(b.abs())
    }

    /// J = ∂f/∂y at (t, y) by forward differences; `f0` holds f(t, y).
    fn jacobian<S: OdeSystem>(&mut self, sys: &S, t: f64, y: &[f64], n: usize) {
        self.ys[..n].copy_from_slice(&y[..n]);
        for j in 0..n {
            let scale = self.tol.atol[j] / self.tol.rtol.max(1e-14);
            let d = f64::EPSILON.sqrt() * y[j].abs().max(scale).max(1e-300);
            self.ys[j] = y[j] + d;
            sys.rhs(t, &self.ys, &mut self.f1);
            let d = self.ys[j] - y[j];
            for i in 0..n {
                self.jac[i * n + j] = (self.f1[i] - self.f0[i]) / d;
            }
            self.ys[j] = y[j];
        }
        self.stats.rhs_evaluations += n;
    }

    /// Factors G = I / (h γ) - J; false when singular.
    fn factor(&mut self, h: f64, n: usize) -> bool {
        let d = 1.0 / (h * GAMMA);
        for i in 0..n {
            for j in 0..n {
                self.lu[i * n + j] = -self.jac[i * n + j] + if i == j { d } else { 0.0 };
            }
        }
        for c in 0..n {
            let p = (c..n)
                .max_by(|a, b| {
                    self.lu[a * n + c]
                        .abs()
                        .total_cmp(&self.lu[b * n + c].abs())
                })
                .unwrap_or(c);
            let pivot = self.lu[p * n + c];
            if !(pivot.abs() > 0.0 && pivot.is_finite()) {
                return false;
            }
            self.piv[c] = p;
            if p != c {
                for j in 0..n {
                    self.lu.swap(c * n + j, p * n + j);
                }
            }
            for r in c + 1..n {
                let f = self.lu[r * n + c] / self.lu[c * n + c];
                self.lu[r * n + c] = f;
                for j in c + 1..n {
                    self.lu[r * n + j] -= f * self.lu[c * n + j];
                }
            }
        }
        true
    }

    /// Solves G x = b in place.
    fn solve(&self, b: &mut [f64], n: usize) {
        for c in 0..n {
            b.swap(c, self.piv[c]);
        }
        for r in 0..n {
            for j in 0..r {
                b[r] -= self.lu[r * n + j] * b[j];
            }
        }
        for r in (0..n).rev() {
            for j in r + 1..n {
                b[r] -= self.lu[r * n + j] * b[j];
            }
            b[r] /= self.lu[r * n + r];
        }
    }

    /// The six stages and the new solution of a step of size `h` from `y`; the error norm.
    fn step<S: OdeSystem>(&mut self, sys: &S, t: f64, h: f64, y: &[f64], n: usize) -> f64 {
        for i in 0..6 {
            for s in 0..n {
                let mut v = y[s];
                for j in 0..i {
                    v += A[i][j] * self.k[j][s];
                }
                self.ys[s] = v;
            }
            if i == 0 {
                self.rhs[..n].copy_from_slice(&self.f0[..n]);
            } else {
                sys.rhs(t, &self.ys, &mut self.rhs);
                self.stats.rhs_evaluations += 1;
            }
            for s in 0..n {
                let mut v = self.rhs[s];
                for j in 0..i {
                    v += C[i][j] / h * self.k[j][s];
                }
                self.rhs[s] = v;
            }
            let mut x = std::mem::take(&mut self.rhs);
            self.solve(&mut x, n);
            self.k[i][..n].copy_from_slice(&x[..n]);
            self.rhs = x;
        }
        let mut err = 0.0;
        for s in 0..n {
            let mut v = y[s];
            for j in 0..6 {
                v += M[j] * self.k[j][s];
            }
            self.y_new[s] = v;
            let sk = self.scale(s, y[s], v);
            err += (self.k[5][s] / sk).powi(2);
        }
        let err = (err / n as f64).sqrt();
        if err.is_finite() {
            err
        } else {
            f64::INFINITY
        }
    }

    /// Integrates `sys` from `t0` to exactly `t1`, advancing `y` in place and handing the
    /// solution at the sink's times to `sink`.
    pub fn integrate<S: OdeSystem>(
        &mut self,
        sys: &S,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        sink: &mut dyn Sink,
        end: SegmentEnd,
    ) -> Result<(), StepFailure> {
        let n = sys.len();
        let Some(span) = begin_segment(sys, &mut self.stats, t0, t1, y, &mut self.f0, sink, end)
        else {
            return Ok(());
        };
        let mut h = (1e-4 * span).max(1e-7).min(self.max_step).min(span);
        let mut t = t0;
        let mut steps = 0usize;
        let mut fresh_jacobian = false;
        loop {
            let (h_try, last) = next_step(t, h, t1, &mut steps, self.max_steps)?;
            h = h_try;
            if !fresh_jacobian {
                self.jacobian(sys, t, y, n);
                fresh_jacobian = true;
            }
            let err = if self.factor(h, n) {
                self.step(sys, t, h, y, n)
            } else {
                f64::INFINITY
            };
            if err <= 1.0 {
                self.stats.accepted_steps += 1;
                let t_new = if last { t1 } else { t + h };
                sys.rhs(t_new, &self.y_new, &mut self.f1);
                self.stats.rhs_evaluations += 1;
                let (f0, y1, f1) = (&self.f0, &self.y_new, &self.f1);
                emit_step(sink, t, h, t_new, last, end, &mut self.out, |theta, out| {
                    hermite(&mut out[..n], theta, h, y, f0, y1, f1);
                });
                y[..n].copy_from_slice(&self.y_new[..n]);
                std::mem::swap(&mut self.f0, &mut self.f1);
                fresh_jacobian = false;
                if last {
                    return Ok(());
                }
                t = t_new;
                let fac = (SAFETY * err.max(1e-10).powf(-0.25)).clamp(FAC_MIN, FAC_MAX);
                h = (h * fac).min(self.max_step);
            } else {
                self.stats.rejected_steps += 1;
                if let Some(failure) = non_finite(err, h, span, t, &self.y_new[..n]) {
                    return Err(failure);
                }
                let fac = if err.is_finite() {
                    (SAFETY * err.powf(-0.25)).clamp(FAC_MIN, 1.0)
                } else {
                    0.1
                };
                h *= fac;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Robertson;
    impl OdeSystem for Robertson {
        fn len(&self) -> usize {
            3
        }
        fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = -0.04 * y[0] + 1e4 * y[1] * y[2];
            dy[1] = 0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] * y[1];
            dy[2] = 3e7 * y[1] * y[1];
        }
    }

    struct Decay(f64);
    impl OdeSystem for Decay {
        fn len(&self) -> usize {
            1
        }
        fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = -self.0 * y[0];
        }
    }

    struct Grid(Vec<f64>, Vec<(f64, Vec<f64>)>);
    impl Sink for Grid {
        fn next_time(&self) -> Option<f64> {
            self.0.get(self.1.len()).copied()
        }
        fn emit(&mut self, t: f64, y: &[f64]) {
            self.1.push((t, y.to_vec()));
        }
    }

    #[test]
    fn robertson_stiff_benchmark_in_few_steps() {
        // Hairer-Wanner's reference at t = 40: y1 = 0.7158270687, y3 = 0.2841637457
        let mut r = Rodas4::new(
            3,
            Tolerances {
                rtol: 1e-8,
                atol: vec![1e-12; 3],
            },
        );
        let mut y = [1.0, 0.0, 0.0];
        let mut sink = Grid(vec![40.0], Vec::new());
        r.integrate(&Robertson, 0.0, 40.0, &mut y, &mut sink, SegmentEnd::Closed)
            .unwrap();
        assert!((y[0] - 0.715_827_068_7).abs() < 1e-7, "{y:?}");
        assert!((y[2] - 0.284_163_745_7).abs() < 1e-7, "{y:?}");
        assert!(r.stats.accepted_steps < 400, "{:?}", r.stats);
        assert_eq!(sink.1.len(), 1);
    }

    #[test]
    fn fourth_order_on_a_stiff_decay_and_dense_output() {
        let sys = Decay(1e4);
        for rtol in [1e-4, 1e-8] {
            let mut r = Rodas4::new(
                1,
                Tolerances {
                    rtol,
                    atol: vec![1e-14],
                },
            );
            let mut y = [1.0];
            let times: Vec<f64> = (0..=10).map(|i| i as f64 * 1e-4).collect();
            let mut sink = Grid(times, Vec::new());
            r.integrate(&sys, 0.0, 1e-3, &mut y, &mut sink, SegmentEnd::Closed)
                .unwrap();
            for (t, v) in &sink.1 {
                let exact = (-1e4 * t).exp();
                assert!(
                    (v[0] - exact).abs() < 200.0 * rtol,
                    "{rtol}: {t} {} {exact}",
                    v[0]
                );
            }
        }
    }
}
