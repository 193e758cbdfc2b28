//! Integrators for `dy/dt = f(t, y)` with dense output onto a caller's time grid.
//!
//! * [`dopri5`]: Dormand-Prince 5(4) with Hairer's step control and Shampine's continuous
//!   extension; adaptive and error-controlled (the default).
//! * [`rk4`]: classical fixed-step Runge-Kutta 4 with cubic Hermite output, for real-time use:
//!   the same work every step.
//! * [`rodas4`]: the L-stable Rosenbrock method RODAS4 for stiff segments (the exact flow law).
//! * [`Method::Auto`]: DOPRI5 with Hairer's stiffness test; a segment that turns stiff is
//!   finished by RODAS4, and the next segment starts explicit again.
//!
//! Both integrate one segment `[t0, t1]` of a piecewise-constant problem at a time and land
//! exactly on `t1`; both write into preallocated workspaces, so a step allocates nothing.

pub mod dopri5;
pub mod rk4;
pub mod rodas4;

/// An ODE system `dy/dt = f(t, y)`.
pub trait OdeSystem {
    /// Dimension of the state.
    fn len(&self) -> usize;
    /// Whether the state is empty.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Writes f(t, y) into `dy`. Must not allocate.
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]);
}

/// Receives the solution at the times it asks for.
pub trait Sink {
    /// The next time at which the sink wants the solution, if any.
    fn next_time(&self) -> Option<f64>;
    /// The solution at the time last returned by [`Sink::next_time`].
    fn emit(&mut self, t: f64, y: &[f64]);
}

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Adaptive Dormand-Prince 5(4).
    Dopri5,
    /// Fixed-step RK4 with the given step, s.
    Rk4 {
        /// Step size, s (> 0).
        step: f64,
    },
    /// The stiff method RODAS4 throughout.
    Rodas4,
    /// DOPRI5, switching to RODAS4 for the rest of a segment that turns stiff.
    Auto,
}

/// Counters of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Accepted steps.
    pub accepted_steps: usize,
    /// Rejected steps (error too large or non-finite trial).
    pub rejected_steps: usize,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Schedule segments integrated.
    pub segments: usize,
}

impl Stats {
    /// The counters of two integrators added up.
    pub fn plus(self, o: Stats) -> Stats {
        Stats {
            accepted_steps: self.accepted_steps + o.accepted_steps,
            rejected_steps: self.rejected_steps + o.rejected_steps,
            rhs_evaluations: self.rhs_evaluations + o.rhs_evaluations,
            segments: self.segments.max(o.segments),
        }
    }
}

/// Tolerances of an adaptive method: per-slot scale `atol_i + rtol · |y_i|`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance (dimensionless).
    pub rtol: f64,
    /// Absolute tolerance per slot, in the slot's unit.
    pub atol: Vec<f64>,
}

/// How a segment hands outputs to the sink: outputs at times in `[t0, t1)`, or in `[t0, t1]`
/// for the last segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentEnd {
    /// `t1` belongs to the next segment.
    Open,
    /// `t1` is emitted by this segment (the run's end).
    Closed,
}

/// Relative slack when deciding that an output time coincides with a segment's end.
pub(crate) const TIME_SLACK: f64 = 1e-12;

/// True when the sink's next time falls inside the step `[t, t_end)` (or `[t, t_end]`).
#[inline]
pub(crate) fn wants(sink: &dyn Sink, t_end: f64, end: SegmentEnd) -> Option<f64> {
    let tn = sink.next_time()?;
    let slack = TIME_SLACK * t_end.abs().max(1.0);
    let inside = match end {
        SegmentEnd::Open => tn < t_end - slack,
        SegmentEnd::Closed => tn <= t_end + slack,
    };
    inside.then_some(tn)
}

/// The start that every integrator shares: counts the segment; a segment of zero length hands
/// `y` at `t1` to the sink when it closes the run and returns `None`; any other evaluates
/// f(t0, y) into `f0` and returns the span.
#[allow(clippy::too_many_arguments)]
pub(crate) fn begin_segment<S: OdeSystem>(
    sys: &S,
    stats: &mut Stats,
    t0: f64,
    t1: f64,
    y: &[f64],
    f0: &mut [f64],
    sink: &mut dyn Sink,
    end: SegmentEnd,
) -> Option<f64> {
    stats.segments += 1;
    let span = t1 - t0;
    if span <= 0.0 {
        empty_segment(sink, t1, y, end);
        return None;
    }
    sys.rhs(t0, y, f0);
    stats.rhs_evaluations += 1;
    Some(span)
}

/// The output of an accepted step that every integrator shares: the sink gets each time it
/// wants inside the step of size `h` from `t` to `t_new` (`t_new` too when the step is the
/// `last` of a segment that closes the run). `fill(theta, out)` writes the step's continuous
/// extension at theta = (t_out - t) / h into `out`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn emit_step(
    sink: &mut dyn Sink,
    t: f64,
    h: f64,
    t_new: f64,
    last: bool,
    end: SegmentEnd,
    out: &mut [f64],
    mut fill: impl FnMut(f64, &mut [f64]),
) {
    let step_end = if last { end } else { SegmentEnd::Open };
    while let Some(tn) = wants(sink, t_new, step_end) {
        fill(((tn - t) / h).clamp(0.0, 1.0), out);
        sink.emit(tn, out);
    }
}

/// Whether the sink wants any time inside the step (see [`emit_step`]): DOPRI5 then prepares
/// its dense output.
#[inline]
pub(crate) fn step_wants(sink: &dyn Sink, t_new: f64, last: bool, end: SegmentEnd) -> bool {
    let step_end = if last { end } else { SegmentEnd::Open };
    wants(sink, t_new, step_end).is_some()
}

/// A segment of zero length: the sink gets `y` at `t1` when the segment closes the run.
pub(crate) fn empty_segment(sink: &mut dyn Sink, t1: f64, y: &[f64], end: SegmentEnd) {
    if end == SegmentEnd::Closed {
        while wants(sink, t1, end).is_some() {
            sink.emit(t1, y);
        }
    }
}

/// Cubic Hermite interpolation at `theta` in [0, 1] of a step of size `h` from (`y0`, `f0`) to
/// (`y1`, `f1`), into `out`.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn hermite(
    out: &mut [f64],
    theta: f64,
    h: f64,
    y0: &[f64],
    f0: &[f64],
    y1: &[f64],
    f1: &[f64],
) {
    let h00 = (1.0 + 2.0 * theta) * (1.0 - theta) * (1.0 - theta);
    let h10 = theta * (1.0 - theta) * (1.0 - theta);
    let h01 = theta * theta * (3.0 - 2.0 * theta);
    let h11 = theta * theta * (theta - 1.0);
    for (i, o) in out.iter_mut().enumerate() {
        *o = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i];
    }
}

/// The adaptive methods' step bookkeeping before a trial step from `t` of size `h`: the budget
/// (`steps` counts the trials), the last step landing exactly on `t1`, the smallest step the
/// time's precision allows. Returns the step to try and whether it is the segment's last.
pub(crate) fn next_step(
    t: f64,
    h: f64,
    t1: f64,
    steps: &mut usize,
    max_steps: usize,
) -> Result<(f64, bool), dopri5::StepFailure> {
    if *steps >= max_steps {
        return Err(dopri5::StepFailure::TooManySteps { time: t });
    }
    *steps += 1;
    let last = t + 1.01 * h >= t1;
    let h = if last { t1 - t } else { h };
    if h <= 1e-14 * t.abs().max(1.0) {
        return Err(dopri5::StepFailure::StepSizeTooSmall { time: t, step: h });
    }
    Ok((h, last))
}

/// The failure of a rejected trial whose error is not finite once the step has shrunk to
/// `1e-10` of the segment: the first non-finite slot of `y_new`.
pub(crate) fn non_finite(
    err: f64,
    h: f64,
    span: f64,
    t: f64,
    y_new: &[f64],
) -> Option<dopri5::StepFailure> {
    (!err.is_finite() && h <= 1e-10 * span).then(|| dopri5::StepFailure::NonFinite {
        time: t,
        slot: y_new.iter().position(|v| !v.is_finite()).unwrap_or(0),
    })
}
