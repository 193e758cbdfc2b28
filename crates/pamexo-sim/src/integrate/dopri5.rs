//! Dormand-Prince 5(4) (Dormand and Prince, J. Comput. Appl. Math. 6, 1980) with the step
//! control and the initial-step heuristic of Hairer, Nørsett and Wanner, "Solving Ordinary
//! Differential Equations I", 2nd ed., Sect. II.4 and II.6 (code DOPRI5), and Shampine's
//! fourth-order continuous extension (Math. Comp. 46, 1986) for output between steps.

#![allow(clippy::needless_range_loop)] // the stage loops read like the Butcher tableau

use super::{
    begin_segment, emit_step, next_step, non_finite, step_wants, OdeSystem, SegmentEnd, Sink,
    Stats, Tolerances,
};

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Safety factor of the step-size prediction.
const SAFETY: f64 = 0.9;
/// Largest step decrease (h_new >= h / FAC_DOWN) and increase (h_new <= FAC_UP h).
const FAC_DOWN: f64 = 5.0;
const FAC_UP: f64 = 10.0;
/// Lund stabilisation exponent (Hairer's beta).
const BETA: f64 = 0.04;

/// Why a step sequence failed (the caller adds the state's names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepFailure {
    /// The step shrank below what the time's precision allows.
    StepSizeTooSmall {
        /// Time reached, s.
        time: f64,
        /// The step, s.
        step: f64,
    },
    /// The segment needed more than the step budget.
    TooManySteps {
        /// Time reached, s.
        time: f64,
    },
    /// The problem turned stiff (Hairer's test: h·|λ| > 3.25 on 15 accepted steps), reported
    /// only when stiffness detection is on.
    Stiff {
        /// Time reached, s.
        time: f64,
    },
    /// A non-finite value appeared that no step reduction could remove.
    NonFinite {
        /// Time reached, s.
        time: f64,
        /// First non-finite slot.
        slot: usize,
    },
}

/// The Dormand-Prince 5(4) integrator with its workspace.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    tol: Tolerances,
    /// Largest step, s.
    pub max_step: f64,
    /// Step budget per segment.
    pub max_steps: usize,
    /// Stop with [`StepFailure::Stiff`] when the problem turns stiff (for the automatic
    /// choice of method).
    pub detect_stiffness: bool,
    k: [Vec<f64>; 7],
    y_stage: Vec<f64>,
    y_new: Vec<f64>,
    dense: [Vec<f64>; 5],
    out: Vec<f64>,
    /// Run counters.
    pub stats: Stats,
}

impl Dopri5 {
    /// An integrator for systems of dimension `n` with tolerances `tol` (its `atol` has `n`
    /// entries).
    pub fn new(n: usize, tol: Tolerances) -> Self {
        let v = || vec![0.0; n];
        Dopri5 {
            tol,
            max_step: f64::INFINITY,
            max_steps: 1_000_000,
            detect_stiffness: false,
            k: [v(), v(), v(), v(), v(), v(), v()],
            y_stage: v(),
            y_new: v(),
            dense: [v(), v(), v(), v(), v()],
            out: v(),
            stats: Stats::default(),
        }
    }

    #[inline]
    fn scale(&self, i: usize, a: f64, b: f64) -> f64 {
        self.tol.atol[i] + self.tol.rtol * a.abs().max(b.abs())
    }

    /// Hairer's initial step guess; `k[0]` must hold f(t0, y).
    fn initial_step<S: OdeSystem>(&mut self, sys: &S, t0: f64, y: &[f64], span: f64) -> f64 {
        let n = sys.len();
        let (mut d0, mut d1) = (0.0, 0.0);
        for i in 0..n {
            let sk = self.scale(i, y[i], y[i]);
            d0 += (y[i] / sk).powi(2);
            d1 += (self.k[0][i] / sk).powi(2);
        }
        let (d0, d1) = ((d0 / n as f64).sqrt(), (d1 / n as f64).sqrt());
        let mut h0 = if d0 < 1e-10 || d1 < 1e-10 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        h0 = h0.min(self.max_step).min(span);
        for i in 0..n {
            self.y_stage[i] = y[i] + h0 * self.k[0][i];
        }
        sys.rhs(t0 + h0, &self.y_stage, &mut self.k[1]);
        self.stats.rhs_evaluations += 1;
        let mut d2 = 0.0;
        for i in 0..n {
            let sk = self.scale(i, y[i], y[i]);
            d2 += ((self.k[1][i] - self.k[0][i]) / sk).powi(2);
        }
        let d2 = (d2 / n as f64).sqrt() / h0;
        let dm = d1.max(d2);
        let h1 = if !dm.is_finite() {
            h0 * 1e-3
        } else if dm <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / dm).powf(0.2)
        };
        (100.0 * h0).min(h1).min(self.max_step).min(span)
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
        let Some(span) = begin_segment(sys, &mut self.stats, t0, t1, y, &mut self.k[0], sink, end)
        else {
            return Ok(());
        };
        let mut h = self.initial_step(sys, t0, y, span);
        let mut t = t0;
        let mut fac_old: f64 = 1e-4;
        let mut rejected_last = false;
        let mut steps = 0usize;
        let (mut stiff_steps, mut calm_steps) = (0usize, 0usize);
        loop {
            let (h_try, last) = next_step(t, h, t1, &mut steps, self.max_steps)?;
            h = h_try;
            self.stage(sys, t, h, y, n);
            // error estimate
            let mut err = 0.0;
            for i in 0..n {
                let e = h
                    * (E1 * self.k[0][i]
                        + E3 * self.k[2][i]
                        + E4 * self.k[3][i]
                        + E5 * self.k[4][i]
                        + E6 * self.k[5][i]
                        + E7 * self.k[6][i]);
                let sk = self.scale(i, y[i], self.y_new[i]);
                err += (e / sk).powi(2);
            }
            let mut err = (err / n as f64).sqrt();
            if !err.is_finite() {
                err = f64::INFINITY;
            }
            let fac11 = err.powf(0.2 - 0.75 * BETA);
            if err <= 1.0 {
                // accepted
                self.stats.accepted_steps += 1;
                if self.detect_stiffness && self.stiff_step(h, n) {
                    stiff_steps += 1;
                    calm_steps = 0;
                    if stiff_steps >= 15 {
                        return Err(StepFailure::Stiff { time: t });
                    }
                } else {
                    calm_steps += 1;
                    if calm_steps >= 6 {
                        stiff_steps = 0;
                    }
                }
                let t_new = if last { t1 } else { t + h };
                if step_wants(sink, t_new, last, end) {
                    self.prepare_dense(h, y, n);
                    let dense = &self.dense;
                    emit_step(sink, t, h, t_new, last, end, &mut self.out, |theta, out| {
                        interpolate(dense, theta, &mut out[..n]);
                    });
                }
                y[..n].copy_from_slice(&self.y_new[..n]);
                self.k.swap(0, 6); // FSAL: f(t+h, y_new) is the next k1
                if last {
                    return Ok(());
                }
                t = t_new;
                let mut fac = fac11 / fac_old.powf(BETA);
                fac = (fac / SAFETY).clamp(1.0 / FAC_UP, FAC_DOWN);
                let mut h_new = (h / fac).min(self.max_step);
                if rejected_last {
                    h_new = h_new.min(h);
                }
                fac_old = err.max(1e-4);
                rejected_last = false;
                h = h_new;
            } else {
                self.stats.rejected_steps += 1;
                if let Some(failure) = non_finite(err, h, span, t, &self.y_new[..n]) {
                    return Err(failure);
                }
                let shrink = if err.is_finite() {
                    FAC_DOWN.min(fac11 / SAFETY)
                } else {
                    10.0
                };
                h /= shrink;
                rejected_last = true;
            }
        }
    }

    /// Hairer's stiffness test on the step just computed: h·|λ| > 3.25 with |λ| estimated from
    /// the last two stages, |f(y_new) - f(Y6)| / |y_new - Y6| (Hairer, Nørsett and Wanner I,
    /// Sect. IV.2, code DOPRI5).
    fn stiff_step(&self, h: f64, n: usize) -> bool {
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..n {
            num += (self.k[6][i] - self.k[5][i]).powi(2);
            den += (self.y_new[i] - self.y_stage[i]).powi(2);
        }
        den > 0.0 && h * (num / den).sqrt() > 3.25
    }

    /// Computes the stages k2..k7 and the fifth-order solution `y_new` of a step of size `h`.
    #[inline]
    fn stage<S: OdeSystem>(&mut self, sys: &S, t: f64, h: f64, y: &[f64], n: usize) {
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let ys = &mut self.y_stage;
        for i in 0..n {
            ys[i] = y[i] + h * A21 * k1[i];
        }
        sys.rhs(t + C2 * h, ys, k2);
        for i in 0..n {
            ys[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        sys.rhs(t + C3 * h, ys, k3);
        for i in 0..n {
            ys[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        sys.rhs(t + C4 * h, ys, k4);
        for i in 0..n {
            ys[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        sys.rhs(t + C5 * h, ys, k5);
        for i in 0..n {
            ys[i] =
                y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        sys.rhs(t + h, ys, k6);
        let yn = &mut self.y_new;
        for i in 0..n {
            yn[i] =
                y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        }
        sys.rhs(t + h, yn, k7);
        self.stats.rhs_evaluations += 6;
    }

    /// Coefficients of Shampine's continuous extension for the step just computed.
    fn prepare_dense(&mut self, h: f64, y: &[f64], n: usize) {
        let k = &self.k;
        let [r1, r2, r3, r4, r5] = &mut self.dense;
        for i in 0..n {
            let dy = self.y_new[i] - y[i];
            let bspl = h * k[0][i] - dy;
            r1[i] = y[i];
            r2[i] = dy;
            r3[i] = bspl;
            r4[i] = dy - h * k[6][i] - bspl;
            r5[i] = h
                * (D1 * k[0][i]
                    + D3 * k[2][i]
                    + D4 * k[3][i]
                    + D5 * k[4][i]
                    + D6 * k[5][i]
                    + D7 * k[6][i]);
        }
    }
}

/// The continuous extension of the step whose coefficients `dense` holds, at `theta` in
/// [0, 1], into `out` (Hairer, Nørsett and Wanner I, Sect. II.6, code DOPRI5).
#[inline]
fn interpolate(dense: &[Vec<f64>; 5], theta: f64, out: &mut [f64]) {
    let [r1, r2, r3, r4, r5] = dense;
    let th1 = 1.0 - theta;
    for (i, o) in out.iter_mut().enumerate() {
        *o = r1[i] + theta * (r2[i] + th1 * (r3[i] + theta * (r4[i] + th1 * r5[i])));
    }
}
