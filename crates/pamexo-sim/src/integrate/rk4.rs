//! Classical fixed-step Runge-Kutta 4 (Kutta 1901) for real-time use: every step costs four
//! right-hand-side evaluations plus one at its end for the output (reused as the next step's
//! first stage), so the work per unit of simulated time is known in advance. A segment
//! `[t0, t1]` is cut into `ceil((t1 - t0) / h)` equal steps, so it lands exactly on `t1`.
//! Output between steps is the cubic Hermite interpolant of the step's ends (third order).
//! Stability: for the joint's mechanical pole -B/I the step must satisfy h < 2.78 I / B.

#![allow(clippy::needless_range_loop)] // the stage loops read like the Butcher tableau

use super::dopri5::StepFailure;
use super::{begin_segment, emit_step, hermite, OdeSystem, SegmentEnd, Sink, Stats};

/// The fixed-step RK4 integrator with its workspace.
#[derive(Debug, Clone)]
pub struct Rk4 {
    /// Nominal step, s.
    pub step: f64,
    /// Most steps in one call of [`Rk4::integrate`] (a segment); more is refused before the
    /// first step.
    pub max_steps: usize,
    k: [Vec<f64>; 4],
    f_end: Vec<f64>,
    y_stage: Vec<f64>,
    y_new: Vec<f64>,
    out: Vec<f64>,
    /// Run counters.
    pub stats: Stats,
}

impl Rk4 {
    /// An integrator for dimension `n` and step `step` (s).
    pub fn new(n: usize, step: f64) -> Self {
        let v = || vec![0.0; n];
        Rk4 {
            step,
            max_steps: usize::MAX,
            k: [v(), v(), v(), v()],
            f_end: v(),
            y_stage: v(),
            y_new: v(),
            out: v(),
            stats: Stats::default(),
        }
    }

    /// One RK4 step of size `h` from `(t, y)` into `self.y_new`; `k[0]` must hold f(t, y).
    #[inline]
    pub fn step_once<S: OdeSystem>(&mut self, sys: &S, t: f64, h: f64, y: &[f64]) {
        let n = sys.len();
        let [k1, k2, k3, k4] = &mut self.k;
        let ys = &mut self.y_stage;
        for i in 0..n {
            ys[i] = y[i] + 0.5 * h * k1[i];
        }
        sys.rhs(t + 0.5 * h, ys, k2);
        for i in 0..n {
            ys[i] = y[i] + 0.5 * h * k2[i];
        }
        sys.rhs(t + 0.5 * h, ys, k3);
        for i in 0..n {
            ys[i] = y[i] + h * k3[i];
        }
        sys.rhs(t + h, ys, k4);
        for i in 0..n {
            self.y_new[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.stats.rhs_evaluations += 3;
    }

    /// Integrates from `t0` to exactly `t1` with equal steps no longer than `self.step`.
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
        let wanted = ((span / self.step) - 1e-9).ceil().max(1.0);
        if wanted.is_nan() || wanted > self.max_steps as f64 {
            return Err(StepFailure::TooManySteps { time: t0 });
        }
        let steps = wanted as usize;
        let h = span / steps as f64;
        for s in 0..steps {
            let t = t0 + s as f64 * h;
            let last = s + 1 == steps;
            let t_new = if last { t1 } else { t0 + (s + 1) as f64 * h };
            self.step_once(sys, t, h, y);
            sys.rhs(t_new, &self.y_new, &mut self.f_end);
            self.stats.rhs_evaluations += 1;
            if let Some(slot) = self.y_new[..n].iter().position(|v| !v.is_finite()) {
                return Err(StepFailure::NonFinite { time: t, slot });
            }
            self.stats.accepted_steps += 1;
            let (f0, y1, f1) = (&self.k[0], &self.y_new, &self.f_end);
            emit_step(sink, t, h, t_new, last, end, &mut self.out, |theta, out| {
                hermite(&mut out[..n], theta, h, y, f0, y1, f1);
            });
            y[..n].copy_from_slice(&self.y_new[..n]);
            std::mem::swap(&mut self.k[0], &mut self.f_end);
        }
        Ok(())
    }
}
